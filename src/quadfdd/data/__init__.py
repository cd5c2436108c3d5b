"""Datasets on disk (Parquet/CSV), a flight log as a dataset, the Tennessee Eastman benchmark data.
"""
