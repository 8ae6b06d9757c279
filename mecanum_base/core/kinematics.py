"""
Kinematics of the four-Mecanum-wheel O-rectangle base (paper eq. 1-11). Pure numpy.

Frames. The paper has x to the RIGHT and y FORWARD; ROS (REP 103) has x forward, y left.
A body twist maps as  paper (vx, vy, w) = ROS (-vy, vx, wz) (`ros_to_paper`,
`paper_to_ros`); J and J+ below are the paper's matrices with that mapping applied, and
test_kinematics checks them against the paper's own, mapped. Everything else here is in
the ROS frame.

Wheels, in this order everywhere: 1 front-right, 2 front-left, 3 rear-left, 4 rear-right.
A wheel's speed is positive when that wheel alone would push the robot forward.
"""

import math

import numpy as np

# The direction of wheel space that moves the body not at all (the null space of J+).
NULL_DIRECTION = np.array([1.0, 1.0, -1.0, -1.0]) / 2.0


def ros_to_paper(vx, vy, wz):
    """ROS body twist (x fwd, y left) -> the paper's (x right, y fwd)."""
    return -vy, vx, wz


def paper_to_ros(vx_p, vy_p, w):
    """Paper body twist (x right, y fwd) -> ROS (x fwd, y left)."""
    return vy_p, -vx_p, w


class MecanumKinematics:
    """
    Inverse and forward kinematics for wheel radius r, half track a, half wheelbase b.

    Calibrated, ROS frame: wheel i rolls at the effective radius
    r_i = r * wheel_radius_scale[i]; sideways travel comes out lateral_scale times, and
    rotation rotation_scale times, what the nominal model predicts (roller slip, an
    effective k that is not a + b). With every factor 1 this is the paper's model exactly.
    Forward:  v = G J+ S w,  G = diag(1, lateral_scale, rotation_scale), S = diag(scales);
    inverse:  w = S^-1 J G^-1 v. Since J+ J = I, forward(inverse(v)) = v for every v, and
    inverse(forward(w)) = w for w in the range of the inverse (the calibrated rolling
    constraint); the fourth direction, S^-1 (1, 1, -1, -1), moves the body not at all.
    """

    def __init__(self, wheel_radius, half_track_width, half_wheelbase,
                 wheel_radius_scale=(1.0, 1.0, 1.0, 1.0), lateral_scale=1.0,
                 rotation_scale=1.0):
        r, a, b = float(wheel_radius), float(half_track_width), float(half_wheelbase)
        if not (r > 0 and a >= 0 and b >= 0 and a + b > 0) or not all(
                math.isfinite(v) for v in (r, a, b)):
            raise ValueError('need wheel_radius > 0, a >= 0, b >= 0, a + b > 0 (got %r, %r, %r)'
                             % (r, a, b))
        s = np.array(wheel_radius_scale, dtype=float).reshape(-1)
        g = np.array([1.0, lateral_scale, rotation_scale], dtype=float)
        if s.shape != (4,) or not (np.all(np.isfinite(s)) and np.all(s > 0)
                                   and np.all(np.isfinite(g)) and np.all(g > 0)):
            raise ValueError('need 4 wheel_radius_scale factors and lateral_scale, '
                             'rotation_scale, all finite and > 0 (got %r, %r, %r)'
                             % (wheel_radius_scale, lateral_scale, rotation_scale))
        self.wheel_radius = r
        self.half_track_width = a
        self.half_wheelbase = b
        self.wheel_radius_scale = tuple(s.tolist())
        self.lateral_scale = float(g[1])
        self.rotation_scale = float(g[2])
        k = self.k = a + b
        # Inverse kinematics, ROS frame (paper eq. 4-7 through ros_to_paper), calibrated:
        #   w = J @ (vx, vy, wz),  J = S^-1 J_nominal G^-1  (the factors at 1 change nothing)
        self.J = (np.array([
            [1.0, 1.0, k],
            [1.0, -1.0, -k],
            [1.0, 1.0, -k],
            [1.0, -1.0, k],
        ]) / r) / s[:, None] / g[None, :]
        # Forward kinematics, ROS frame (paper eq. 8-11): the least-squares inverse J+ of the
        # nominal J, calibrated:  J+ = G J+_nominal S.
        self.J_pinv = ((r / 4.0) * np.array([
            [1.0, 1.0, 1.0, 1.0],
            [1.0, -1.0, 1.0, -1.0],
            [1.0 / k, -1.0 / k, -1.0 / k, 1.0 / k],
        ])) * s[None, :] * g[:, None]
        # slip's weights: the null direction applied to the rim speeds S w, in plain floats
        self._slip_weights = tuple(float(c) for c in NULL_DIRECTION * s)
        # The same two matrices as rows of Python floats, for the driver's per-message paths
        # (a 3x4 product in plain floats is several times faster than numpy's on one vector).
        self._J_rows = tuple(tuple(float(c) for c in row) for row in self.J)
        self._J_pinv_rows = tuple(tuple(float(c) for c in row) for row in self.J_pinv)

    def inverse(self, vx, vy, wz):
        """Body twist (m/s, m/s, rad/s) -> four wheel speeds (rad/s), ndarray. Paper eq. 4-7."""
        return self.J @ (vx, vy, wz)

    def forward(self, w):
        """
        Four wheel speeds (rad/s) -> body twist (vx, vy, wz), ndarray. Paper eq. 8-11.

        The same map takes four wheel angle increments (rad) to the body's displacement.
        """
        return self.J_pinv @ w

    def wheel_speeds(self, vx, vy, wz):
        """`inverse` in plain floats: a list of the four wheel speeds (rad/s). Paper eq. 4-7."""
        return [j0 * vx + j1 * vy + j2 * wz for j0, j1, j2 in self._J_rows]

    def body_twist(self, w):
        """`forward` in plain floats: (vx, vy, wz) of four wheel speeds. Paper eq. 8-11."""
        w1, w2, w3, w4 = w
        return tuple(p1 * w1 + p2 * w2 + p3 * w3 + p4 * w4
                     for p1, p2, p3, p4 in self._J_pinv_rows)

    def slip(self, w):
        """
        Component along the null direction (1, 1, -1, -1)/2 of the wheels' rim speeds, rad/s.

        The rim speeds are S w (the effective radii, relative to wheel_radius). Wheels that
        roll without slip on a rigid body give zero; anything else is slip or an
        inconsistency between the four measurements.
        """
        n1, n2, n3, n4 = self._slip_weights
        w1, w2, w3, w4 = w
        return float(n1 * w1 + n2 * w2 + n3 * w3 + n4 * w4)  # NULL_DIRECTION . (S w)


def desaturate(w, max_wheel_speed):
    """
    Scale four wheel speeds together so none exceeds max_wheel_speed.

    Returns (speeds as a list of floats, scale) with scale <= 1; scaling all four by one
    factor keeps the direction of the body's motion (vx : vy : wz) and only slows it down.
    Plain floats: it runs once per wheel command.
    """
    w = [float(x) for x in w]
    peak = max(map(abs, w))
    if peak <= max_wheel_speed:
        return w, 1.0
    scale = max_wheel_speed / peak
    # w * (max / peak) can land one ulp above max: clip that ulp, so the bound holds exactly
    # (the direction changes by at most one ulp).
    return [min(max(x * scale, -max_wheel_speed), max_wheel_speed) for x in w], scale
