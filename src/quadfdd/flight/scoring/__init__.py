"""The one causal flight scorer (`scorer`) and its parts: the operating envelope, the rules over
samples, the explanations, the plausibility check, the verdict and the notes.
"""
