"""
The tracking law: a command from a schedule and a measured pose, within the floor. Pure.

Frames. Poses of base_link (x, y, yaw) in the path's fixed frame; a Reference's twist in that
frame (world); a command's twist in base_link (REP 103).

The law. The reference r(t) (the schedule's, its timing smoothed: it lies on the path)
gives the feedforward, and the base's error from it the feedback:
    v = R(yaw)^T (pdot_r + k_p (p_r - p)),   wz = wz_r + k_yaw wrap(yaw_r - yaw)
with the pose predicted over the command's latency and the reference taken at then: on a
base that moves as it is told a moment later, the feedforward is that of where the base
will be, and the feedback sees only what the model does not know (the base's lag behind
it is then none, and a lag's chord across a curve no push). The feedback's share along the
path (catching up a lag) is limited to what the floor has left beyond the schedule's use
of it; a larger lag is not chased: the follower re-times the rest of the path from where
the base is (follower.py). The base's projection onto the path (s_b, the nearest point in
(x, y, k yaw), searched from the reference's own s) gives the cross- and along-track
errors. With both gains 0 (open loop) the feedforward alone is sent.

Within the floor (`within_traction`). What the rollers must pass is the body's acceleration
over the floor, a = dv/dt + w x v in base_link (a command held steady in base_link while the
base turns is a rotating velocity over the floor): the command's change from the last one,
and its distance from the body's measured twist (what the speed loops will close in
SLIP_HORIZON), are kept inside the unmargined traction polytope at the centre of mass.
"""

from dataclasses import dataclass, replace
import math
from typing import Optional

from mecanum_base.core.odometry import wrap_angle
from mecanum_base.follow.timing import Reference, reference
from mecanum_base.follow.traction import com_acceleration
import numpy as np

_MAX_PREDICTION = 0.1  # s: a pose older than this by its stamp is taken as it is (clocks off)
SLIP_HORIZON = 0.2  # s: the command is never further from the body's twist than this allows
_PROJECTION_STEPS = 4  # Newton steps of the projection onto the path (each exact on a line)


@dataclass(frozen=True)
class Pose:
    """
    A pose of base_link, stamp_ns when it came (the caller's clock, for pose_timeout).

    With its twist (base_link; None if the source has none) and the time it was measured
    (its header stamp), it is predicted to now.
    """

    x: float
    y: float
    yaw: float
    stamp_ns: int
    vx: Optional[float] = None
    vy: Optional[float] = None
    wz: Optional[float] = None
    measured_ns: Optional[int] = None

    @property
    def twist(self):
        """Return the body velocity (vx, vy, wz), or None without one."""
        return None if self.vx is None else (self.vx, self.vy, self.wz)


@dataclass(frozen=True)
class Tracked:
    """
    One step of the law: the body twist wanted, and where the base is against the path.

    reference: the clock's; s_base the base's projection onto the path; cross_track [m,
    + left of the path], along_track [m, + ahead of the reference].
    """

    twist: tuple
    reference: Reference
    s_base: float
    cross_track: float
    along_track: float


def predicted(pose, now_ns, latency):
    """Move the pose on with its twist from when it was measured to now + latency [s]."""
    since = pose.measured_ns if pose.measured_ns is not None else pose.stamp_ns
    age = (now_ns - since) * 1e-9
    if not 0.0 <= age <= _MAX_PREDICTION:
        age = 0.0
    dt = age + latency
    if pose.vx is None:  # no twist: taken as it is
        return pose
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return replace(pose, x=pose.x + (c * pose.vx - s * pose.vy) * dt,
                   y=pose.y + (s * pose.vx + c * pose.vy) * dt, yaw=pose.yaw + pose.wz * dt)


def path_point(schedule, s):
    """Return the path's pose q(s) and unit tangent q'(s) (in (x, y, k yaw)) at s."""
    sch = schedule
    s = min(max(s, sch.s[0]), sch.s[-1])
    j = int(np.clip(np.searchsorted(sch.s, s, side='right') - 1, 0, len(sch.s) - 2))
    return sch.q[j] + (s - sch.s[j]) * sch.d[j], sch.d[j]


def project(schedule, pose, s_guess, k):
    """
    Return s of the nearest point of the path to pose, searched from s_guess.

    Newton steps along the segment's direction in (x, y, k yaw), each exact on a straight
    piece; from the reference's own s they stay on its branch where the path crosses itself.
    """
    s = float(s_guess)
    w = np.array([1.0, 1.0, k * k])
    p = np.array([pose.x, pose.y, pose.yaw])
    for _ in range(_PROJECTION_STEPS):
        q, d = path_point(schedule, s)
        diff = p - q
        diff[2] = wrap_angle(diff[2])
        step = float(np.sum(w * diff * d))
        s_new = min(max(s + step, schedule.s[0]), schedule.s[-1])
        if abs(s_new - s) <= 1e-9:
            break
        s = s_new
    return s


def errors(schedule, pose, s):
    """Return (cross, distance) of pose from the path point at s: [m, + left], [m]."""
    q, d = path_point(schedule, s)
    ex, ey = pose.x - q[0], pose.y - q[1]
    norm = math.hypot(d[0], d[1])
    if norm <= 1e-9:  # a spin in place: the whole distance is off the path
        return math.hypot(ex, ey), math.hypot(ex, ey)
    tx, ty = d[0] / norm, d[1] / norm
    return tx * ey - ty * ex, math.hypot(ex, ey)


def track(schedule, t, pose, gains, k, window=0.0, spare=math.inf, slack=0.0):
    """
    One step of the law (the module's): Tracked, for the reference of time t [s].

    gains (k_p, k_yaw); window the reference's smoothing [s]. A lag along the path is closed
    no faster than spare times the path's speed there (what the floor has left beyond the
    schedule's use of it) plus k_p slack [m] (a lag below slack is closed at the full gain).
    """
    k_p, k_yaw = gains
    ref = reference(schedule, t, window)
    s_b = project(schedule, pose, ref.s, k)
    cross, _ = errors(schedule, pose, s_b)
    if k_p == 0.0 and k_yaw == 0.0:  # open loop: the feedforward alone
        return Tracked(_body((ref.vx, ref.vy, ref.wz), pose.yaw), ref, s_b, cross,
                       s_b - ref.s)
    speed = math.sqrt(ref.vx ** 2 + ref.vy ** 2 + (k * ref.wz) ** 2)
    if speed > 1e-9:
        tangent = np.array([ref.vx, ref.vy, ref.wz]) / speed
    else:
        _, tangent = path_point(schedule, ref.s)
    fb = np.array([k_p * (ref.x - pose.x), k_p * (ref.y - pose.y),
                   k_yaw * wrap_angle(ref.yaw - pose.yaw)])
    metric = np.array([1.0, 1.0, k * k])
    catch_up = float(np.sum(metric * fb * tangent))  # [m/s of (x, y, k yaw)] along the path
    if math.isfinite(spare) and catch_up > spare * speed + k_p * slack:
        fb += (spare * speed + k_p * slack - catch_up) * tangent
    world = (ref.vx + fb[0], ref.vy + fb[1], ref.wz + fb[2])
    return Tracked(_body(world, pose.yaw), ref, s_b, cross, s_b - ref.s)


def _body(world, yaw):
    """Return a fixed-frame twist in base_link at yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy, wz = world
    return (c * vx + s * vy, -s * vx + c * vy, wz)


def floor_acceleration(change, rate, twist):
    """
    Return base_link's acceleration over the floor (a_x, a_y, alpha) for a change of twist.

    change [twist] over 1/rate [s], while moving at twist: dv/dt + w x v, in base_link.
    """
    dvx, dvy, dwz = (c * rate for c in change)
    vx, vy, wz = twist
    return (dvx - wz * vy, dvy + wz * vx, dwz)


def largest_share(traction, change, rate, twist):
    """
    Return the largest s in [0, 1] whose change s * change keeps the floor within traction.

    The centre of mass's acceleration over the floor (floor_acceleration, com_acceleration)
    against the unmargined polytope. If even no change is outside it (the motion itself
    asks too much: its w x v), the s that is least outside.
    """
    G, e = traction.rows()
    e = e / traction.margin
    com = traction.center_of_mass
    wz = twist[2]

    def q(share):
        ax, ay, alpha = floor_acceleration([share * c for c in change], rate, twist)
        cx, cy = com_acceleration((ax, ay), alpha, wz, com)
        return np.array([cx, cy, alpha])

    q0, q1 = q(0.0), q(1.0) - q(0.0)
    g0, g1 = G @ q0 - e, G @ q1
    if np.all(g0 <= 0.0):
        up = g1 > 0.0
        if not up.any():
            return 1.0
        return float(min(1.0, max(0.0, np.min(-g0[up] / g1[up]))))
    # least outside: the max of lines g0 + s g1 is convex; its minimum over [0, 1] is at an
    # end or where two lines cross
    cands = [0.0, 1.0]
    for i in range(len(g0)):
        for j in range(i + 1, len(g0)):
            if g1[i] != g1[j]:
                s = (g0[j] - g0[i]) / (g1[i] - g1[j])
                if 0.0 < s < 1.0:
                    cands.append(float(s))
    return min(cands, key=lambda s: float(np.max(g0 + s * g1)))


def within_traction(traction, twist, last, dt, measured=None):
    """
    Return the command kept within what the floor can follow (the module's last part).

    twist the wanted command, last the last one sent dt [s] ago; measured the body's
    twist (None if the pose source has none).
    """
    if traction is None:
        return twist
    if measured is not None:
        change = [a - b for a, b in zip(twist, measured)]
        s = largest_share(traction, change, 1.0 / SLIP_HORIZON, measured)
        twist = tuple(b + c * s for b, c in zip(measured, change))
    if last is None or dt <= 0.0:
        return twist
    change = [a - b for a, b in zip(twist, last)]
    s = largest_share(traction, change, 1.0 / dt, last)
    return tuple(b + c * s for b, c in zip(last, change))
