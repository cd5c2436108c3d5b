"""The modules every step of the data flow speaks: errors, the column contract, the estimator contract,
JSON of results and how a result shows in a notebook, progress, threads, terminal escaping, memory bounds,
model bundles and atomic output.
"""
