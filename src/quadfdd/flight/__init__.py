"""Flight logs and streams: the flight model (`FlightFDD`), its causal scorer and the scorer's parts
(envelope, rules over samples, explanations, verdict), the live monitor and fleets.
"""
