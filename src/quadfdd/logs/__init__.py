"""Flight logs: the readers (PX4 ULog, ArduPilot DataFlash, MAVLink telemetry, the measured rig), what a
reader decodes (`raw`), one time base for every role (`read`), its result (`flight_log`), the time line.
"""
