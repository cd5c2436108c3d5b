"""The models against the measured Quanser hover rig (issue 12)."""
