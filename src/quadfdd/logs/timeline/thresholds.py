"""Default thresholds of segment selection (see `quadfdd.logs.timeline.segments`); plain numbers, no imports, so the
command line can show them without loading numpy."""

import math

#: mean normalised motor command (0..1) above which the vehicle counts as airborne (ground idle is below)
MIN_THROTTLE = 0.15
#: largest tilt from level of a steady sample (rad): 30°
MAX_TILT = math.radians(30.0)
#: largest magnitude of each body rate of a steady sample (rad/s)
MAX_RATE = 1.0
#: steady flight a segment must hold (s)
MIN_DURATION = 5.0
#: seconds dropped at the start of each flight (take-off, climb)
SKIP_START = 2.0
