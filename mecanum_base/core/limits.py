"""
Body velocity and acceleration limits that keep the direction of motion. Pure Python.

Frame: ROS base_link, twist (vx, vy, wz). A limit of 0 (or less, or inf) is off. When a
limit bites, the three axes are scaled by one common factor, so the robot slows down along
the path it was asked for instead of veering off it (a per-axis clamp would turn a
diagonal into a different diagonal).
"""

import math


def _scale_to(values, limits):
    """Largest s <= 1 with |s * v_i| <= limit_i on every axis that has a limit."""
    s = 1.0
    for v, lim in zip(values, limits):
        if 0.0 < lim < math.inf and abs(v) * s > lim:
            s = lim / abs(v)
    return s


class TwistLimiter:
    """Per-axis velocity and acceleration limits on a body twist, applied together."""

    def __init__(self, max_velocity=(0.0, 0.0, 0.0), max_acceleration=(0.0, 0.0, 0.0)):
        self.max_velocity = tuple(max_velocity)
        self.max_acceleration = tuple(max_acceleration)
        # Whether any limit is on: limit() with none on returns its target as it is.
        self.active = any(0.0 < lim < math.inf
                          for lim in self.max_velocity + self.max_acceleration)

    def limit(self, target, previous, dt):
        """
        Twist to command now, given the target, the last commanded twist and dt since it.

        Returns (twist, limited) where limited says whether a limit bit.
        """
        s_v = _scale_to(target, self.max_velocity)
        v = [t * s_v for t in target]
        s_a = 1.0
        if any(0.0 < a < math.inf for a in self.max_acceleration):
            dv = [a - b for a, b in zip(v, previous)]
            if dt > 0.0:
                s_a = _scale_to(dv, [a * dt for a in self.max_acceleration])
            elif any(dv):
                s_a = 0.0  # no time has passed: no change allowed
            v = [p + d * s_a for p, d in zip(previous, dv)]
        return v, (s_v < 1.0 or s_a < 1.0)
