"""
The ESC's speed loop: a PI law with torque saturation and anti-windup. Pure numpy.

Each physics step every ESC samples its wheel's speed w, and with the setpoint s and its
integrator z (a torque) holds the torque u over the step h:
    e = s - w,   z+ = z + ki h e,   u = kp e + z+                                 (PI)
While |u| <= max_wheel_torque that is all (`pi_step`, the fast paths' form: on arrays of
any shape, so over the wheels and the robot axis, or on plain floats). A torque beyond the
limit is clipped, and its integrator holds while its error would push it further
(conditional integration, `esc_step`: the general step's form).
"""

import numpy as np


def pi_step(setpoint, speed, z, kp, ki_h):
    """Return (z+, u) of the unsaturated PI law (module docstring); ki_h = ki h."""
    e = setpoint - speed
    z_next = z + ki_h * e
    return z_next, kp * e + z_next


def esc_step(setpoint, speed, z, kp, ki_h, limit):
    """
    Return (z+, u, clipped) of the PI law with saturation and anti-windup (numpy arrays).

    Anti-windup by conditional integration: where a torque is beyond the limit and its
    error would push it further, that integrator holds; a torque still beyond the limit
    then is clipped (clipped: whether any was).
    """
    z_next, u = pi_step(setpoint, speed, z, kp, ki_h)
    beyond = np.abs(u) > limit
    if not beyond.any():
        return z_next, u, False
    e = setpoint - speed
    z_next = np.where(beyond & (e * u > 0.0), z, z_next)
    u = kp * e + z_next
    clipped = bool(np.any(np.abs(u) > limit))
    return z_next, (np.clip(u, -limit, limit) if clipped else u), clipped


def pi_matrices(kp, ki_h, n=4):
    """
    Return the PI law's linear maps: (z+, u) = Z (s, w, z) and U (s, w, z), n wheels.

    The unsaturated law is linear in (setpoint, speed, integrator): its matrices are the
    law itself applied to the unit vectors (the paper model's closed loop over a period is
    built from them).
    """
    eye, zero = np.eye(n), np.zeros((n, n))
    cols = [pi_step(*(eye[:, [k]] if j == i else zero[:, [k]] for j in range(3)), kp, ki_h)
            for i in range(3) for k in range(n)]
    return (np.hstack([c[0] for c in cols]), np.hstack([c[1] for c in cols]))
