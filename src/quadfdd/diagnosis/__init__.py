"""The double-granularity procedure (paper Section 4.4, Fig. 2): coarse detection and diagnosis, fine diagnosis.

`DoubleGranularityFDD` and the parts it is composed of (each with its own parameters)."""

from quadfdd.diagnosis.alarm import AlarmRule
from quadfdd.diagnosis.calibrator import Calibrator
from quadfdd.diagnosis.namer import Namer
from quadfdd.diagnosis.pipeline import DoubleGranularityFDD
from quadfdd.diagnosis.result import Diagnosis
from quadfdd.diagnosis.run_window import RunWindow
from quadfdd.diagnosis.stages import StageVariables

__all__ = ["AlarmRule", "Calibrator", "Diagnosis", "DoubleGranularityFDD", "Namer", "RunWindow", "StageVariables"]
