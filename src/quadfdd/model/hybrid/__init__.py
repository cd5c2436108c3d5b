"""The paper's hybrid model: the prior model plus one fitted linearizer per minor-effect term (terms,
characteristics, nonlinearity measure, sweep, fuzzy selector, linearizers, linear form, Table 3).
"""
