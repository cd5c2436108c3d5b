"""The double-granularity procedure (paper Section 4.4, Fig. 2): coarse detection and diagnosis, fine diagnosis."""

from quadfdd.diagnosis.pipeline import DoubleGranularityFDD
from quadfdd.diagnosis.result import Diagnosis

__all__ = ["DoubleGranularityFDD", "Diagnosis"]
