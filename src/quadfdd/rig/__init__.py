"""The models against the measured Quanser hover rig (`quadfdd rig`)."""
