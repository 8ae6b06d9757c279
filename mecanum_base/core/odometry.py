"""
Planar pose integration on SE(2), exact for a constant body twist. Pure Python or numpy.

The one odometry integrator: feedback.FeedbackPath integrates its Odometry from wheel
feedback, or in open loop from the twists command.CommandPath commanded (handed on by the
node); it is the pose's one writer.

Frames: ROS. The pose (x, y, yaw) is that of base_link in odom; a displacement
(dx, dy, dyaw) is in base_link at the start of the interval.
"""

import math

from mecanum_base.core.arrays import ARRAYS, compile_function, FLOATS
import numpy as np


def sinc(t, xp=FLOATS):
    """sin(t)/t, exact to double precision also near t = 0 (the series below 1e-4)."""
    return xp.where(abs(t) < 1e-4, lambda: 1.0 - t * t / 6.0, lambda: xp.sin(t) / t)


def se2_exp(ux, uy, theta, xp=FLOATS):
    """
    Displacement in the start frame after moving with a constant body twist.

    (ux, uy, theta) = twist * dt. This is the SE(2) exponential: the robot follows the arc,
    not the chord, so a constant twist integrates without error whatever dt is. Written
    with sin(t)/t and (1 - cos t)/t = sin(t/2) * sinc(t/2), which lose nothing as t -> 0.
    Plain floats by default; xp (core.arrays) for arrays or a traced law.
    """
    s = sinc(theta, xp)
    half = 0.5 * theta
    c = xp.sin(half) * sinc(half, xp)
    return s * ux - c * uy, c * ux + s * uy


def wrap_angle(a):
    """Angle in [-pi, pi) (floats and arrays alike)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _turned(c, s, dx, dy):
    """(dx, dy) turned by the angle whose cosine and sine are c, s."""
    return c * dx - s * dy, s * dx + c * dy


def pose_step(x, y, yaw, ux, uy, theta, xp=FLOATS):
    """
    Return the pose (x, y, yaw) after a body displacement (ux, uy, theta) = twist * dt.

    The SE(2) step: se2_exp in the start frame, turned into the odom frame by yaw, the yaw
    wrapped. Plain floats by default; xp for arrays (any shape) or a traced law.
    """
    dx, dy = se2_exp(ux, uy, theta, xp)
    tx, ty = _turned(xp.cos(yaw), xp.sin(yaw), dx, dy)
    return x + tx, y + ty, wrap_angle(yaw + theta)


# pose_step on plain floats, written out (core.arrays): what Odometry integrates with
_pose_step = compile_function(
    lambda xp, *pose_and_move: pose_step(*pose_and_move, xp=xp), 6, 'pose_step')


def pose_steps(x, y, yaw, ux, uy, theta):
    """
    pose_step step after step along the rows of (steps, N) displacements: the final pose.

    The same floats as pose_step on each row in turn, with the elementwise parts (se2_exp,
    the cosines) over all the steps at once: only the yaw and the sums go step by step.
    """
    dx, dy = se2_exp(ux, uy, theta, ARRAYS)
    yaws = [np.asarray(yaw, dtype=float)]
    for t in theta:
        yaws.append(wrap_angle(yaws[-1] + t))
    before = np.array(yaws[:-1])
    tx, ty = _turned(np.cos(before), np.sin(before), dx, dy)
    # x + t_0 + t_1 + ..., in order (accumulate adds row by row)
    x = np.add.accumulate(np.vstack([np.reshape(x, (1, -1)), tx]))[-1]
    y = np.add.accumulate(np.vstack([np.reshape(y, (1, -1)), ty]))[-1]
    return x, y, yaws[-1]


def yaw_of_quaternion(x, y, z, w):
    """Yaw (rad, about z) of a unit quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw):
    """Return the unit quaternion (x, y, z, w) of the rotation by yaw (rad) about z."""
    half = 0.5 * yaw
    return 0.0, 0.0, math.sin(half), math.cos(half)


class Odometry:
    """Pose of the base in the odometry frame, integrated one interval at a time."""

    def __init__(self):
        self.reset()

    def reset(self, x=0.0, y=0.0, yaw=0.0):
        """Pose back to (x, y, yaw) (default zero), twist to zero."""
        self.x, self.y, self.yaw = float(x), float(y), wrap_angle(float(yaw))
        self.vx = self.vy = self.wz = 0.0

    def integrate(self, ux, uy, theta):
        """Add a body displacement (ux, uy, theta) = twist * dt, integrated on the arc."""
        self.x, self.y, self.yaw = _pose_step(self.x, self.y, self.yaw, ux, uy, theta)

    def update(self, displacement, twist):
        """Integrate one interval: its body displacement and the twist at its end."""
        self.integrate(*displacement)
        self.vx, self.vy, self.wz = twist

    def update_from_twist(self, vx, vy, wz, dt):
        """Integrate a constant body twist held for dt seconds."""
        self.integrate(vx * dt, vy * dt, wz * dt)
        self.vx, self.vy, self.wz = vx, vy, wz

    @property
    def quaternion(self):
        """(x, y, z, w) of the yaw rotation."""
        return quaternion_of_yaw(self.yaw)
