"""The false-alarm budget a user states (`Calibrator`), the limits that meet it on held-out healthy
data (`peak_limits`: the runs' Gumbel tail, the flight-minutes' AR simulation) and the variation between
training flights.
"""
