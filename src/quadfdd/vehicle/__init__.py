"""The vehicle: what a quadrotor is (airframe geometry, physical parameters and presets, the motor lag,
the stand's sensors).

Below both the simulator (`quadfdd.plant`) and the log readers (`quadfdd.logs`): a reader describes the
vehicle that flew a log without importing the simulator.
"""
