"""The simulator: the full and prior models, the controller, faults and the closed loop on a `quadfdd.vehicle`."""
