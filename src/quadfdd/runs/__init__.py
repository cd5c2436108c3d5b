"""The paper's double-granularity procedure on simulated or exported runs (`DoubleGranularityFDD`), its
baselines, and the Monte-Carlo evaluation.
"""
