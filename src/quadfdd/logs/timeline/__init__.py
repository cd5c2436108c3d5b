"""A log's time line: resampling onto one time base (`timebase`) and the steady, airborne segments on it
(`segments`, with their default `thresholds`)."""
