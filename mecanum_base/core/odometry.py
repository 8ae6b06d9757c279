"""
Planar pose integration on SE(2), exact for a constant body twist. Pure Python.

The one odometry integrator: feedback.FeedbackPath integrates its Odometry from wheel
feedback, or in open loop from the twists command.CommandPath commanded (handed on by the
node); it is the pose's one writer.

Frames: ROS. The pose (x, y, yaw) is that of base_link in odom; a displacement
(dx, dy, dyaw) is in base_link at the start of the interval.
"""

import math


def _sinc(t):
    """sin(t)/t, exact to double precision also near t = 0."""
    return 1.0 - t * t / 6.0 if abs(t) < 1e-4 else math.sin(t) / t


def se2_exp(ux, uy, theta):
    """
    Displacement in the start frame after moving with a constant body twist.

    (ux, uy, theta) = twist * dt. This is the SE(2) exponential: the robot follows the arc,
    not the chord, so a constant twist integrates without error whatever dt is. Written
    with sin(t)/t and (1 - cos t)/t = sin(t/2) * sinc(t/2), which lose nothing as t -> 0.
    """
    s = _sinc(theta)
    c = math.sin(0.5 * theta) * _sinc(0.5 * theta)
    return s * ux - c * uy, c * ux + s * uy


def wrap_angle(a):
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of_quaternion(x, y, z, w):
    """Yaw (rad, about z) of a unit quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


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
        dx, dy = se2_exp(ux, uy, theta)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self.x += c * dx - s * dy
        self.y += s * dx + c * dy
        self.yaw = wrap_angle(self.yaw + theta)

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
        return 0.0, 0.0, math.sin(0.5 * self.yaw), math.cos(0.5 * self.yaw)
