"""
Path following on the model: the fastest schedule, and the tracking law. Pure numpy.

The schedule is the fastest the base and the floor allow; time is passed in (integer ns).

Frames. The path and the pose are base_link's pose (x, y, yaw) in one fixed frame (odom,
or a motion capture's); twists and accelerations of the body in base_link (REP 103).

The path is the polyline through its poses in (x, y, k yaw), k = a + b: its parameter s is
the arc length of that curve, so a spin in place has a length (k times the angle: the
wheels' travel) and a diagonal is as long as it is. Segments longer than `resolution` are
cut into equal pieces; at each given pose the tangent q' and the curvature q'' are those
of the turn between its two segments, taken over half of each but at most half a
resolution either side (a corner keeps its turn within one resolution,
so a right angle is driven through at a speed that goes to zero with the resolution; a
smooth path sampled finer than the resolution keeps its own curvature).

Timing (`plan`). Along the path, with x = sdot^2 and u = sddot, the body's twist is
g(s) sdot and its acceleration linear in (u, x):
    twist   v = g sdot,  g = (R^T p', yaw')                         (R = R(yaw(s)))
    accel   a = R^T (p' u + p'' x),  alpha = yaw' u + yaw'' x,  wz^2 = yaw'^2 x
so every bound is a row  A u + B x <= C:
  (a) wheels: |J g| sdot <= max_wheel_speed (eq. 4-7's inverse kinematics of the tangent)
      and (b) the body velocity limits: x <= x_max(s);
  (c) the traction polytope (traction.py) on the centre of mass's (a_x, a_y, alpha), load
      transfer included, and the driver's acceleration limits on d(g sdot)/dt if set.
The fastest schedule is a forward-backward pass over the nodes (TOPP-RA's, with u held over
each interval, x_{i+1} = x_i + 2 ds_i u_i): backward, the largest x_i from which the rest
can still stop at the end (a two-variable linear programme per node, solved in closed form
from its constraint pairs); forward, the largest u_i that stays in those sets. It converges
with the resolution (test_follow shows it). A timed path (`retime`) keeps its own timing,
slowed by one factor where it asks for more than the bounds give.

Tracking (`Follower`): the feedforward twist of the reference, plus feedback on the pose
error in the body frame:  v = R(yaw)^T (pdot_ref + k_p (p_ref - p)),
wz = wz_ref + k_yaw wrap(yaw_ref - yaw).
"""

from collections import namedtuple
from dataclasses import dataclass
import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import wrap_angle
from mecanum_base.follow.traction import Traction
import numpy as np

# The bounds, by the name the node reports.
WHEEL_SPEED, VELOCITY, ACCELERATION, TRACTION, TIMING = (
    'wheel_speed', 'velocity', 'acceleration', 'traction', 'timing')
BOUNDS = (WHEEL_SPEED, VELOCITY, ACCELERATION, TRACTION, TIMING)

# A pose of base_link: stamp_ns when it came (the caller's clock, for pose_timeout); with its
# twist (base_link; None if the source has none) and the time it was measured (its header
# stamp), it is predicted to now.
Pose = namedtuple('Pose', 'x y yaw stamp_ns vx vy wz measured_ns',
                  defaults=(None, None, None, None))
_MAX_PREDICTION = 0.1  # s: a pose older than this by its stamp is taken as it is (clocks off)
_STOP_TIME = 0.1  # s: about how long the wheels' speed loops take to stop the base
_SLIP_HORIZON = 0.2  # s: the command is never further from the body's twist than this allows
Reference = namedtuple('Reference', 'x y yaw vx vy wz s')  # pose, world-frame twist, s
Command = namedtuple('Command', 'twist state reason reference cross_track along_track '
                                'progress')


@dataclass(frozen=True)
class Bounds:
    """What limits the schedule: kinematics, wheel speed, body limits (0 off), traction."""

    kinematics: MecanumKinematics
    max_wheel_speed: float
    max_velocity: tuple = (0.0, 0.0, 0.0)
    max_acceleration: tuple = (0.0, 0.0, 0.0)
    traction: Traction = None


class PathError(ValueError):
    """A path that cannot be followed; its kind names it in /diagnostics."""

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


def clean(points, stamps=None):
    """
    Check a path: (x, y, yaw) rows and their stamps (ns, or None) -> (points, stamps, notes).

    Raises PathError('not_finite') on a NaN or infinite value. Drops a pose equal to the one
    before it (a note 'repeated_poses'); stamps that are not all non-zero and increasing
    make the path geometric (stamps None; a note 'stamps_not_increasing' if some were set).
    notes: [(kind, message)], what the node warns about.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        bad = int(np.argmax(~np.all(np.isfinite(pts), axis=1)))
        raise PathError('not_finite', 'path pose %d is not finite: %s' % (bad, pts[bad]))
    notes = []
    if len(pts) > 1:
        same = np.all(np.abs(np.diff(pts, axis=0)) <= 1e-9, axis=1)
        if same.any():
            notes.append(('repeated_poses', 'path: %d poses repeat the one before; dropped'
                          % int(same.sum())))
            keep = np.concatenate([[True], ~same])
            pts = pts[keep]
            stamps = None if stamps is None else np.asarray(stamps)[keep]
    if stamps is not None:
        st = np.asarray(stamps, dtype=np.int64)
        if len(st) < 2 or not np.any(st != 0):
            stamps = None
        elif np.any(st == 0) or np.any(np.diff(st) <= 0):
            where = int(np.argmax((np.diff(st) <= 0) | (st[1:] == 0))) + 1
            notes.append(('stamps_not_increasing', 'path stamps do not all increase (pose %d '
                          'is not later than the one before): timed as a geometric path'
                          % where))
            stamps = None
        else:
            stamps = st
    return pts, stamps, notes


class _Grid:
    """The path cut to the resolution: nodes s, poses q, tangents q', curvatures q''."""

    def __init__(self, points, k, resolution, times=None):
        q = np.array(points, dtype=float).reshape(-1, 3)
        q[:, 2] = q[0, 2] + np.concatenate([[0.0], np.cumsum(wrap_angle_array(
            np.diff(q[:, 2])))])                                  # yaw unwrapped
        metric = np.array([1.0, 1.0, k])
        seg = np.diff(q, axis=0)
        length = np.linalg.norm(seg * metric, axis=1)
        pieces = np.maximum(1, np.ceil(length / resolution - 1e-9)).astype(int)
        start = np.repeat(np.arange(len(seg)), pieces)
        frac = np.concatenate([np.arange(n) / n for n in pieces])
        self.q = np.vstack([q[start] + frac[:, None] * seg[start], q[-1:]])
        if times is not None:
            t = np.asarray(times, dtype=float)
            self.times = np.concatenate([t[start] + frac * np.diff(t)[start], t[-1:]])
        ds = np.linalg.norm(np.diff(self.q, axis=0) * metric, axis=1)
        self.ds = ds
        self.s = np.concatenate([[0.0], np.cumsum(ds)])
        d = np.diff(self.q, axis=0) / ds[:, None]                 # segment directions
        n = len(self.q)
        dq, ddq = d[np.minimum(np.arange(n), n - 2)].copy(), np.zeros((n, 3))
        if len(seg) > 1:
            # at the given poses the turn between their segments, taken over half of each
            # (at most half a resolution): q' the mean direction, q'' the turn over that
            vertex = np.cumsum(pieces)[:-1]
            u = seg / length[:, None]
            w = np.minimum(length, resolution)
            span = w[:-1] + w[1:]
            dq[vertex] = (w[:-1, None] * u[:-1] + w[1:, None] * u[1:]) / span[:, None]
            ddq[vertex] = 2.0 * (u[1:] - u[:-1]) / span[:, None]
        self.d, self.dq, self.ddq = d, dq, ddq
        self.length = float(self.s[-1])


def wrap_angle_array(a):
    """Angles in [-pi, pi), elementwise (odometry.wrap_angle on arrays)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def _rows(grid, bounds):
    """
    Per node: x_max (the velocity bounds), its bound's name, and the rows A u + B x <= C.

    Returns x_vel (n,), vel_name (n,), A, B, C (n, r) and the row names (r,).
    """
    with np.errstate(over='ignore', divide='ignore'):  # a bound that never binds is inf
        return _rows_of(grid, bounds)


def _rows_of(grid, bounds):
    kin = bounds.kinematics
    yaw = grid.q[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)

    def body(v):  # R^T v, for world-frame (n, 2)
        return np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]])

    p1, p2 = grid.dq[:, :2], grid.ddq[:, :2]
    y1, y2 = grid.dq[:, 2], grid.ddq[:, 2]
    g = np.column_stack([body(p1), y1])                         # twist per unit sdot
    wheels = np.abs(g @ kin.J.T).max(axis=1)
    big = np.inf
    x_wheel = np.where(wheels > 0, (bounds.max_wheel_speed / np.maximum(wheels, 1e-300)) ** 2,
                       big)
    x_body = np.full(len(g), big)
    for axis, lim in enumerate(bounds.max_velocity):
        if 0.0 < lim < math.inf:
            gk = np.abs(g[:, axis])
            x_body = np.minimum(x_body, np.where(gk > 0, (lim / np.maximum(gk, 1e-300)) ** 2,
                                                 big))
    x_vel = np.minimum(x_wheel, x_body)
    vel_name = np.where(x_wheel <= x_body, WHEEL_SPEED, VELOCITY)
    A, B, C, names = [], [], [], []
    if bounds.traction is not None:
        tr = bounds.traction
        cx, cy, _ = tr.center_of_mass
        a_u = body(p1) + y1[:, None] * np.array([-cy, cx])
        a_x = body(p2) + y2[:, None] * np.array([-cy, cx]) - (y1 ** 2)[:, None] * \
            np.array([cx, cy])
        qu = np.column_stack([a_u, y1])
        qx = np.column_stack([a_x, y2])
        G, e = tr.rows()
        A.append(qu @ G.T)
        B.append(qx @ G.T)
        C.append(np.broadcast_to(e, (len(g), len(e))))
        names += [TRACTION] * len(e)
    # d(g sdot)/dt = g u + g' x,  g' = d/ds (R^T p', yaw') = (R^T p'' - yaw' Jz R^T p', yaw'')
    bp1 = body(p1)
    g1 = np.column_stack([body(p2)[:, 0] + y1 * bp1[:, 1], body(p2)[:, 1] - y1 * bp1[:, 0], y2])
    for axis, lim in enumerate(bounds.max_acceleration):
        if 0.0 < lim < math.inf:
            for sign in (1.0, -1.0):
                A.append(sign * g[:, axis:axis + 1])
                B.append(sign * g1[:, axis:axis + 1])
                C.append(np.full((len(g), 1), lim))
                names.append(ACCELERATION)
    if A:
        A, B, C = np.hstack(A), np.hstack(B), np.hstack(C)
    else:
        A = B = C = np.zeros((len(g), 0))
    return x_vel, vel_name, A, B, C, np.array(names, dtype=object)


def _max_x(a, b, c):
    """
    Largest x of {(u, x): a u + b x <= c}, given that (0, 0) is in it.

    Each pair of a row bounding u from below (a < 0) and one from above (a > 0) meets where
    (c_j - b_j x)/a_j = (c_k - b_k x)/a_k; the set of x is the interval all pairs allow.
    """
    scale = np.abs(a).max() if a.size else 0.0
    flat = np.abs(a) <= 1e-12 * scale
    best = math.inf
    pos = flat & (b > 0)
    if pos.any():
        best = float(np.min(c[pos] / b[pos]))
    lo, hi = (a < 0) & ~flat, (a > 0) & ~flat
    if lo.any() and hi.any():
        aj, bj, cj = a[lo][:, None], b[lo][:, None], c[lo][:, None]
        ak, bk, ck = a[hi][None, :], b[hi][None, :], c[hi][None, :]
        D = bj * ak - bk * aj
        E = cj * ak - ck * aj
        m = D > 1e-300
        if m.any():
            with np.errstate(over='ignore'):
                best = min(best, float(np.min(E[m] / D[m])))
    return max(best, 0.0)


@dataclass
class Schedule:
    """
    The timed path, node by node and interval by interval.

    Per node i the pose q, tangent dq/ds, s and the time t; per interval i (node i to i+1)
    the direction d, the speed v0 = sdot at its start, the acceleration acc = sddot and the
    bound that limits it. length [m of (x, y, k yaw)], duration [s], top_speed [m/s].
    """

    q: np.ndarray
    dq: np.ndarray
    d: np.ndarray
    s: np.ndarray
    t: np.ndarray
    v0: np.ndarray
    acc: np.ndarray
    bound: np.ndarray
    length: float
    slowed: float = 1.0    # a timed path: the factor its timing was slowed by

    @property
    def duration(self):
        """Return the planned time [s]."""
        return float(self.t[-1])

    @property
    def top_speed(self):
        """Return the highest planned speed of base_link [m/s]."""
        speed = np.concatenate([self.v0, self.v0 + self.acc * np.diff(self.t)])
        xy = np.linalg.norm(self.dq[:, :2], axis=1)
        return float(np.max(np.abs(speed) * np.concatenate([xy[:-1], xy[1:]]))) \
            if len(speed) else 0.0

    def shares(self):
        """Return {bound: share of the planned time it limits}, largest first."""
        dt = np.diff(self.t)
        total = float(dt.sum())
        out = {}
        for name in BOUNDS:
            share = float(dt[self.bound == name].sum()) / total if total > 0 else 0.0
            if share > 0:
                out[name] = share
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def main_bound(self):
        """Return the bound that limits the most of the time ('' for an empty schedule)."""
        shares = self.shares()
        return next(iter(shares)) if shares else ''

    def interval(self, t):
        """Index of the interval that holds time t (clipped to the schedule)."""
        return int(np.clip(np.searchsorted(self.t, t, side='right') - 1, 0,
                           max(len(self.t) - 2, 0)))

    def then(self, other):
        """Return this schedule followed by other (which starts where this one ends)."""
        return Schedule(
            np.vstack([self.q, other.q[1:]]), np.vstack([self.dq, other.dq[1:]]),
            np.vstack([self.d, other.d]), np.concatenate([self.s, other.s[1:] + self.s[-1]]),
            np.concatenate([self.t, other.t[1:] + self.t[-1]]),
            np.concatenate([self.v0, other.v0]), np.concatenate([self.acc, other.acc]),
            np.concatenate([self.bound, other.bound]), self.length + other.length,
            max(self.slowed, other.slowed))

    def at(self, t):
        """Return the Reference at time t [s] since the start (the last pose after the end)."""
        if len(self.t) < 2 or t >= self.t[-1]:
            x, y, yaw = self.q[-1]
            return Reference(x, y, yaw, 0.0, 0.0, 0.0, self.length)
        t = max(t, 0.0)
        i = self.interval(t)
        tau = t - self.t[i]
        s = self.s[i] + self.v0[i] * tau + 0.5 * self.acc[i] * tau * tau
        sd = self.v0[i] + self.acc[i] * tau
        s = min(max(s, self.s[0]), self.s[-1])
        j = int(np.clip(np.searchsorted(self.s, s, side='right') - 1, 0, len(self.s) - 2))
        f = (s - self.s[j]) / (self.s[j + 1] - self.s[j])
        x, y, yaw = self.q[j] + (s - self.s[j]) * self.d[j]
        tangent = (1.0 - f) * self.dq[j] + f * self.dq[j + 1]
        vx, vy, wz = tangent * sd
        return Reference(x, y, yaw, vx, vy, wz, s)


def plan(points, bounds, resolution=0.01):
    """
    Time a geometric path as fast as the bounds allow: (x, y, yaw) rows -> Schedule.

    Starts and ends at rest; resolution [m of (x, y, k yaw)] is the longest interval. Poses
    on the one before them are left out; a path that does not move is a schedule of no
    duration (hold the pose).
    """
    pts = _distinct(points, bounds.kinematics.k)
    if len(pts) < 2:
        q = np.vstack([pts[-1], pts[-1]])
        zero = np.zeros(1)
        return Schedule(q, np.zeros((2, 3)), np.zeros((1, 3)), np.zeros(2), np.zeros(2), zero,
                        zero, np.array([''], dtype=object), 0.0)
    grid = _Grid(pts, bounds.kinematics.k, resolution)
    n = len(grid.q)
    x_vel, vel_name, A, B, C, names = _rows(grid, bounds)
    K = np.zeros(n)
    two_ds = 2.0 * grid.ds
    for i in range(n - 2, -1, -1):  # backward: the largest x_i that can still stop
        a = np.concatenate([A[i], [two_ds[i], -two_ds[i], 0.0, 0.0]])
        b = np.concatenate([B[i], [1.0, -1.0, 1.0, -1.0]])
        c = np.concatenate([C[i], [K[i + 1], 0.0, x_vel[i], 0.0]])
        K[i] = _max_x(a, b, c)
    x = np.zeros(n)
    u = np.zeros(n - 1)
    bound = np.empty(n - 1, dtype=object)
    for i in range(n - 1):  # forward: the largest u_i that stays inside
        up = A[i] > 0
        u_max = np.min((C[i][up] - B[i][up] * x[i]) / A[i][up]) if up.any() else math.inf
        u_i = min(u_max, (K[i + 1] - x[i]) / two_ds[i])
        x[i + 1] = min(max(x[i] + two_ds[i] * u_i, 0.0), K[i + 1])
        u[i] = (x[i + 1] - x[i]) / two_ds[i]
        bound[i] = _binding(A[i], B[i], C[i], names, u[i], x[i], x_vel[i], vel_name[i])
    sd = np.sqrt(x)
    dt = two_ds / np.maximum(sd[:-1] + sd[1:], 1e-300)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    acc = (sd[1:] - sd[:-1]) / dt
    return Schedule(grid.q, grid.dq, grid.d, grid.s, t, sd[:-1], acc, bound, grid.length)


def _distinct(points, k):
    """Return the poses less those on the one before them (no length in (x, y, k yaw))."""
    q = np.array(points, dtype=float).reshape(-1, 3)
    step = np.diff(q, axis=0)
    step[:, 2] = wrap_angle_array(step[:, 2]) * k
    keep = np.concatenate([[True], np.linalg.norm(step, axis=1) > 1e-12])
    return q[keep]


def _binding(a, b, c, names, u, x, x_vel, vel_name):
    """Name the bound nearest its limit on an interval: the largest share used."""
    best, name = math.sqrt(x / x_vel) if 0.0 < x_vel < math.inf else 0.0, vel_name
    if len(a):
        used = (a * u + b * x) / c
        j = int(np.argmax(used))
        if used[j] > best:
            best, name = used[j], names[j]
    return name


def retime(points, stamps_ns, bounds, resolution=0.01):
    """
    Follow a timed path: its own timing, slowed by one factor where the bounds need it.

    stamps_ns increasing; the factor (>= 1, the Schedule's slowed) where the path asks more
    than the bounds give.

    Between two poses the speed along the path is constant (the stamps say no more).
    """
    times = (np.asarray(stamps_ns, dtype=np.int64) - int(stamps_ns[0])) * 1e-9
    q = np.array(points, dtype=float).reshape(-1, 3)
    step = np.diff(q, axis=0)
    step[:, 2] = wrap_angle_array(step[:, 2]) * bounds.kinematics.k
    if len(q) < 2 or not np.all(np.linalg.norm(step, axis=1) > 1e-12):
        raise PathError('repeated_poses', 'a timed path whose poses do not all move on')
    grid = _Grid(q, bounds.kinematics.k, resolution, times)
    x_vel, _, A, B, C, _ = _rows(grid, bounds)
    dt = np.diff(grid.times)
    v = grid.ds / dt                                    # sdot on each interval
    sd = np.concatenate([[v[0]], 0.5 * (v[:-1] + v[1:]), [v[-1]]])
    u = np.concatenate([np.diff(v) / (0.5 * (dt[:-1] + dt[1:])), [0.0]]) if len(v) > 1 \
        else np.zeros(1)
    need = np.max(sd ** 2 / x_vel)
    if A.shape[1]:
        need = max(need, float(np.max((A[:-1] * u[:, None] + B[:-1] * (sd[:-1] ** 2)[:, None])
                                      / C[:-1])))
    factor = math.sqrt(max(1.0, need))  # u and x both scale by 1/factor^2
    t = grid.times * factor
    bound = np.full(len(v), TIMING if factor == 1.0 else TRACTION, dtype=object)
    return Schedule(grid.q, grid.dq, grid.d, grid.s, t, v / factor, np.zeros(len(v)), bound,
                    grid.length, factor)


# The smoothing window's samples, as fractions of it (a mean by the midpoint rule).
_WINDOW = (np.arange(9) + 0.5) / 9 - 0.5


class Follower:
    """
    The tracking law and its states: idle, following, holding, done, stopped (and why).

    gains: position_gain k_p [1/s], yaw_gain k_yaw [1/s]; goal_tolerance (m, rad);
    pose_timeout [s]. Time in integer ns, passed in.
    """

    IDLE, FOLLOWING, HOLDING, DONE, STOPPED = 'idle', 'following', 'holding', 'done', 'stopped'

    def __init__(self, position_gain, yaw_gain, goal_tolerance, pose_timeout, smoothing=0.0,
                 latency=0.0, traction=None):
        self.configure(position_gain, yaw_gain, goal_tolerance, pose_timeout, smoothing,
                       latency, traction)
        self.last_twist, self.last_ns = (0.0, 0.0, 0.0), None
        self.schedule = None
        self.start_ns = None
        self.finished_after = None  # seconds from the start to done, once done
        self.state, self.reason = self.IDLE, 'no path yet'

    def configure(self, position_gain, yaw_gain, goal_tolerance, pose_timeout, smoothing=0.0,
                  latency=0.0, traction=None):
        """
        Set the gains, the goal tolerance (position m, yaw rad), the pose timeout [s].

        smoothing [s]: the reference is the mean of the schedule over this window, centred
        (`reference`). latency [s]: how long a command takes to reach the wheels; the pose
        is predicted to then with its twist (from when it was measured), and compared with
        the reference of then. traction (a traction.Traction, or None): the command's change
        from one command to the next stays inside its polytope unscaled by the margin (the
        feedback never asks the floor for more than it gives: a slip does not run away).
        """
        self.traction = traction
        self.smoothing, self.latency = float(smoothing), float(latency)
        self.smooth_pose = True
        self.position_gain, self.yaw_gain = float(position_gain), float(yaw_gain)
        self.goal_tolerance = tuple(float(v) for v in goal_tolerance)
        self.pose_timeout_ns = round(float(pose_timeout) * 1e9)

    def start(self, schedule, now_ns):
        """Follow this schedule from now (replacing any other)."""
        self.schedule, self.start_ns = schedule, int(now_ns)
        self.finished_after = None
        if self.state not in (self.FOLLOWING, self.HOLDING):  # from rest
            self.last_twist, self.last_ns = (0.0, 0.0, 0.0), int(now_ns)
        self.state, self.reason = self.FOLLOWING, ''

    def stop(self, reason):
        """Stop: no schedule, zero twist; reason says why."""
        self.schedule = None
        self.state, self.reason = self.STOPPED, reason

    def elapsed(self, now_ns):
        """Return the time since the start of the schedule [s] (0 without one)."""
        return 0.0 if self.start_ns is None else (now_ns - self.start_ns) * 1e-9

    def reference(self, t):
        """
        Return the Reference at t [s]: the schedule's mean over the smoothing window.

        The mean of the pose over [t - w/2, t + w/2] (centred: no lag), whose rate is the mean
        of the twist: the time-optimal schedule's steps of acceleration become ramps of w,
        which the wheels' speed loops follow without overshoot, and a mean of accelerations
        inside the traction polytope is inside it (it is convex). Off the path by about
        (v w)^2 / (24 R) on a curve of radius R (0.4 mm at 1 m/s, w 0.1 s, R 1 m).
        """
        sched, w = self.schedule, self.smoothing
        if w <= 0.0:
            return sched.at(t)
        refs = [sched.at(t + w * f) for f in _WINDOW]
        mid = refs[len(refs) // 2]
        if not self.smooth_pose:
            vx, vy, wz = np.mean([(r.vx, r.vy, r.wz) for r in refs], axis=0).tolist()
            return mid._replace(vx=vx, vy=vy, wz=wz)
        mean = np.mean([(r.x, r.y, wrap_angle(r.yaw - mid.yaw), r.vx, r.vy, r.wz, r.s)
                        for r in refs], axis=0)
        x, y, dyaw, vx, vy, wz, s = mean.tolist()
        return Reference(x, y, mid.yaw + dyaw, vx, vy, wz, s)

    def _predicted(self, pose, now_ns):
        """Move the pose on with its twist from when it was measured to now + latency."""
        since = pose.measured_ns if pose.measured_ns is not None else pose.stamp_ns
        age = (now_ns - since) * 1e-9
        if not 0.0 <= age <= _MAX_PREDICTION:
            age = 0.0
        dt = age + self.latency
        if pose.vx is None:  # no twist: taken as it is
            return pose
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        return pose._replace(x=pose.x + (c * pose.vx - s * pose.vy) * dt,
                             y=pose.y + (s * pose.vx + c * pose.vy) * dt,
                             yaw=pose.yaw + pose.wz * dt)

    def update(self, pose, now_ns):
        """Return the Command now for the latest pose (a Pose, or None if none came)."""
        zero = (0.0, 0.0, 0.0)
        sched = self.schedule
        if sched is None or self.state == self.DONE:
            return Command(zero, self.state, self.reason, None, 0.0, 0.0,
                           1.0 if self.state == self.DONE else 0.0)
        if pose is None or now_ns - pose.stamp_ns > self.pose_timeout_ns:
            self.stop('pose_timeout')
            return Command(zero, self.state, self.reason, None, 0.0, 0.0, 0.0)
        pose = self._predicted(pose, now_ns)
        # the schedule starts half a smoothing window after the path: its mean starts at rest
        t = self.elapsed(now_ns) - 0.5 * self.smoothing + self.latency
        ref = self.reference(t)
        ex, ey = ref.x - pose.x, ref.y - pose.y
        eyaw = wrap_angle(ref.yaw - pose.yaw)
        tangent = sched.dq[sched.interval(t) if t < sched.duration else -1][:2]
        norm = math.hypot(*tangent)
        tx, ty = (tangent / norm) if norm > 1e-9 else (1.0, 0.0)
        along, cross = -(ex * tx + ey * ty), -(tx * ey - ty * ex)
        if norm <= 1e-9:  # a spin in place: the whole distance is off the path
            along, cross = 0.0, math.hypot(ex, ey)
        progress = ref.s / sched.length if sched.length > 0 else 1.0
        if t >= sched.duration + 0.5 * self.smoothing:  # the reference has come to rest
            pos_tol, yaw_tol = self.goal_tolerance
            # within tolerance, and slow enough to stop within it once the command is zero
            slow = pose.vx is None or (math.hypot(pose.vx, pose.vy) * _STOP_TIME <= pos_tol
                                       and abs(pose.wz) * _STOP_TIME <= yaw_tol)
            if math.hypot(ex, ey) <= pos_tol and abs(eyaw) <= yaw_tol and slow:
                self.state, self.reason = self.DONE, ''
                self.finished_after = self.elapsed(now_ns)
                return Command(zero, self.state, '', ref, cross, along, 1.0)
            self.state = self.HOLDING
        # v = R(yaw)^T (pdot_ref + k_p e), wz = wz_ref + k_yaw e_yaw
        wx, wy = ref.vx + self.position_gain * ex, ref.vy + self.position_gain * ey
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        twist = (c * wx + s * wy, -s * wx + c * wy, ref.wz + self.yaw_gain * eyaw)
        if not all(map(math.isfinite, twist)):
            twist = zero
        twist = self._within_traction(twist, pose, now_ns)
        return Command(twist, self.state, '', ref, cross, along, progress)

    def _within_traction(self, twist, pose, now_ns):
        """
        Keep the command within what the floor can follow.

        Its change from the last command inside the unmargined traction polytope, and, where
        the pose has its twist, its distance from that twist within what the floor closes in
        _SLIP_HORIZON (a slip ends: the wheels are not left spinning ahead of a body that
        cannot follow them).
        """
        if self.traction is not None and pose.vx is not None:
            dv = [(a - b) / _SLIP_HORIZON for a, b in zip(twist, (pose.vx, pose.vy, pose.wz))]
            s = self.traction.scale(dv) / self.traction.margin
            if s < 1.0:
                twist = tuple(b + (a - b) * s for a, b in zip(twist, (pose.vx, pose.vy, pose.wz)))
        last, last_ns = self.last_twist, self.last_ns
        self.last_twist, self.last_ns = twist, now_ns
        if self.traction is None or last_ns is None:
            return twist
        if now_ns <= last_ns:  # no time has passed: no change
            self.last_twist, self.last_ns = last, last_ns
            return last
        dt = (now_ns - last_ns) * 1e-9
        dv = [(a - b) / dt for a, b in zip(twist, last)]
        s = self.traction.scale(dv) / self.traction.margin
        if s < 1.0:
            twist = tuple(b + (a - b) * s for a, b in zip(twist, last))
            self.last_twist = twist
        return twist
