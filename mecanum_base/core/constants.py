"""Physical constants, each defined once. Pure Python."""

GRAVITY = 9.80665  # standard gravity [m/s^2] (ISO 80000-3)
