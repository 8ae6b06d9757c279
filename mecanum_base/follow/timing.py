"""
The fastest schedule along a path that the wheels and the floor allow. Pure numpy.

Frames. The path is base_link's pose (x, y, yaw) in one fixed frame; twists and
accelerations of the body in base_link (REP 103). The path's parameter s and its grid are
path.py's: the arc length in (x, y, k yaw), so the yaw is part of the curve.

Along the path, with x = sdot^2 and u = sddot, the body's twist is g(s) sdot and its
acceleration over the floor linear in (u, x):
    twist   v = g sdot,  g = (R^T p', yaw')                         (R = R(yaw(s)))
    accel   a = R^T (p' u + p'' x),  alpha = yaw' u + yaw'' x,  wz^2 = yaw'^2 x
a is the acceleration the floor sees (R^T d/dt of the world-frame velocity = dv/dt + w x v
in base_link): a base that turns while it drives has its share of the traction there, and
the yaw's rate and acceleration theirs of the wheels' (g) and of the traction (alpha). So
every bound is a row  A u + B x <= C:
  (a) wheels: |J g| sdot <= max_wheel_speed (eq. 4-7's inverse kinematics of the tangent)
      and (b) the body velocity limits: x <= x_max(s);
  (c) the traction polytope (traction.py) on the centre of mass's (a_x, a_y, alpha), load
      transfer included, and the driver's acceleration limits on d(g sdot)/dt if set (the
      driver limits the change of cmd_vel in base_link: that is what it bounds).
The fastest schedule is a forward-backward pass over the nodes (TOPP-RA's, with u held over
each interval, x_{i+1} = x_i + 2 ds_i u_i): backward, the largest x_i from which the rest
can still stop at the end (a two-variable linear programme per node, solved in closed form
from its constraint pairs; x_i = 0 at a corner the base stops at); forward, the largest
u_i that stays in those sets, from the start's speed (0, or the base's when it is moving).
The backward sets do not depend on the start, so the rest of a path is re-timed from any
state (`Schedule.rest_from`) by a forward pass alone. It converges with the resolution
(test_follow shows it). A timed path (`retime`) keeps its own timing, slowed by one factor
where it asks for more than the bounds give.
"""

from dataclasses import dataclass, field, replace
import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.follow.path import distinct, Grid, PathError, unwrap_yaw
from mecanum_base.follow.traction import Traction
import numpy as np

# The bounds, by the name the node reports.
WHEEL_SPEED, VELOCITY, ACCELERATION, TRACTION, TIMING = (
    'wheel_speed', 'velocity', 'acceleration', 'traction', 'timing')
BOUNDS = (WHEEL_SPEED, VELOCITY, ACCELERATION, TRACTION, TIMING)
# The smoothing's samples, as fractions of its window w, over [-w, w]: the mean of the mean
# (box * box, a triangle of weights), by the midpoint rule.
WINDOW = 2.0 * ((np.arange(17) + 0.5) / 17 - 0.5)
WEIGHTS = (1.0 - np.abs(WINDOW)) / np.sum(1.0 - np.abs(WINDOW))


@dataclass(frozen=True)
class Reference:
    """Where the schedule is: pose, twist in the fixed frame, and s along the path."""

    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float
    s: float


@dataclass(frozen=True)
class Bounds:
    """What limits the schedule: kinematics, wheel speed, body limits (0 off), traction."""

    kinematics: MecanumKinematics
    max_wheel_speed: float
    max_velocity: tuple = (0.0, 0.0, 0.0)
    max_acceleration: tuple = (0.0, 0.0, 0.0)
    traction: Traction = None

    def with_traction(self, traction):
        """Return these bounds on another floor (a Traction, or None)."""
        return replace(self, traction=traction)


@dataclass
class Rows:
    """Per node: x_vel (the velocity bounds) and its bound's name; the rows A u + B x <= C."""

    x_vel: np.ndarray
    vel_name: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    names: np.ndarray
    _upper: list = field(default=None, init=False, repr=False, compare=False)

    def upper(self):
        """Per node the rows bounding u from above as (p, r) lists: u <= p - r x (cached)."""
        if self._upper is None:
            up = self.A > 0
            with np.errstate(divide='ignore', invalid='ignore'):
                p = np.where(up, self.C / np.where(up, self.A, 1.0), 0.0)
                r = np.where(up, self.B / np.where(up, self.A, 1.0), 0.0)
            self._upper = [(p[i, up[i]].tolist(), r[i, up[i]].tolist())
                           for i in range(len(self.A))]
        return self._upper


def rows(grid, bounds):
    """Return the Rows of every node of grid (a path.Grid) under bounds."""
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
    return Rows(x_vel, vel_name, A, B, C, np.array(names, dtype=object))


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


def _reach(rw, i, ds, k_next):
    """Return the largest x at node i (rows rw) from which ds on reaches x <= k_next."""
    two = 2.0 * ds
    a = np.concatenate([rw.A[i], [two, -two, 0.0, 0.0]])
    b = np.concatenate([rw.B[i], [1.0, -1.0, 1.0, -1.0]])
    c = np.concatenate([rw.C[i], [k_next, 0.0, rw.x_vel[i], 0.0]])
    return _max_x(a, b, c)


def _static_x(rw, ds):
    """
    Per node the largest x its own rows allow on an interval of ds (`_max_x`, all at once).

    The rows A u + B x <= C, x <= x_vel, x >= 0 and x + 2 ds u >= 0 (the speed stays real):
    everything of `_reach` but the next node's bound.
    """
    n = len(ds)
    two = 2.0 * ds[:, None]
    a = np.hstack([rw.A[:n], -two, np.zeros((n, 2))])
    b = np.hstack([rw.B[:n], -np.ones((n, 1)), np.ones((n, 1)), -np.ones((n, 1))])
    c = np.hstack([rw.C[:n], np.zeros((n, 1)), rw.x_vel[:n, None], np.zeros((n, 1))])
    scale = np.abs(a).max(axis=1, keepdims=True)
    flat = np.abs(a) <= 1e-12 * scale
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        best = np.where(flat & (b > 0), c / np.where(b > 0, b, 1.0), np.inf).min(axis=1)
        lo, hi = (a < 0) & ~flat, (a > 0) & ~flat
        D = b[:, :, None] * a[:, None, :] - b[:, None, :] * a[:, :, None]
        E = c[:, :, None] * a[:, None, :] - c[:, None, :] * a[:, :, None]
        ok = lo[:, :, None] & hi[:, None, :] & (D > 1e-300)
        pair = np.where(ok, E / np.where(ok, D, 1.0), np.inf)
        pair = np.where(np.isnan(pair), np.inf, pair)
    return np.maximum(np.minimum(best, pair.min(axis=(1, 2))), 0.0)


def _backward(rw, ds, stop):
    """
    Return K: per node, the largest x from which the rest can still stop at the end.

    K_i = min(the node's own bound, the next node's through each row bounding u from below):
    a row a u + b x <= c with a < 0 needs u >= (c - b x) / a, and x + 2 ds u <= K_(i+1) then
    x (1 - 2 ds b / a) <= K_(i+1) - 2 ds c / a (`_reach`'s programme, solved pair by pair).
    """
    n = len(ds) + 1
    own = _static_x(rw, ds)
    A, B, C = rw.A[:n - 1], rw.B[:n - 1], rw.C[:n - 1]
    scale = np.abs(A).max(axis=1, keepdims=True) if A.shape[1] else np.zeros((n - 1, 1))
    lo = (A < -1e-12 * scale)
    with np.errstate(divide='ignore', invalid='ignore'):
        alpha = np.where(lo, 1.0 - 2.0 * ds[:, None] * B / np.where(lo, A, 1.0), 0.0)
        beta = np.where(lo, 2.0 * ds[:, None] * C / np.where(lo, A, 1.0), 0.0)
    use = alpha > 0.0
    # the next node's bound reaches node i through each row: x <= (K - beta) / alpha (with
    # no row bounding u from below, none: the speed may drop at once)
    rows_of = [(list(beta[i, use[i]]), list(alpha[i, use[i]])) for i in range(n - 1)]
    own = own.tolist()
    stops = np.asarray(stop, dtype=bool).tolist()
    K = [0.0] * n
    for i in range(n - 2, -1, -1):
        if stops[i]:
            continue
        k_next = K[i + 1]
        x = own[i]
        for bt, al in zip(*rows_of[i]):
            v = (k_next - bt) / al
            if v < x:
                x = v
        K[i] = x if x > 0.0 else 0.0
    return np.array(K)


@dataclass
class Timing:
    """
    What re-times the rest of a geometric path: its grid, its bounds' rows, the backward K.

    Kept by its Schedule (`Schedule.rest_from`); made by `plan`.
    """

    grid: Grid
    bounds: Bounds
    rows: Rows
    K: np.ndarray
    window: float = 0.0


@dataclass
class Schedule:
    """
    The timed path, node by node and interval by interval.

    Per node i the pose q, tangent dq/ds, s and the time t; per interval i (node i to i+1)
    the direction d, the speed v0 = sdot at its start, the acceleration acc = sddot and the
    bound that limits it. length [m of (x, y, k yaw)], duration [s], top_speed [m/s].
    timing: what re-times its rest (None for a timed path, which keeps its own timing);
    s_start where its first node lies on timing's grid (a rest re-timed starts there);
    past: the schedule it went on from (a path re-sent while the base drives) and that
    one's time at this one's start: before its start (t < 0) it is that one's motion.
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
    timing: Timing = None
    s_start: float = 0.0    # where its first node lies on timing's grid [m]
    past: tuple = None      # (schedule, its time at this one's start): what it went on from

    @property
    def duration(self):
        """Return the planned time [s]."""
        return float(self.t[-1])

    @property
    def start_speed(self):
        """Return sdot at the start (0: from rest)."""
        return float(self.v0[0]) if len(self.v0) else 0.0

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

    def progress(self, t):
        """
        Return (s, sdot) at time t [s] since the start: where along the path, how fast.

        After the end at the end, at rest. Before the start (t < 0) the motion of the
        schedule it went on from (`past`), else the first interval's motion backwards, at
        its acceleration, back to rest at most (from rest: at rest at s = 0); s is then
        negative, along the start's tangent (`pose`).
        """
        s, sd, _ = self.progresses(np.array([float(t)]))
        return float(s[0]), float(sd[0])

    def progresses(self, ts):
        """Return (s, sdot, sddot) at the times ts (an array; `progress` for each)."""
        ts = np.asarray(ts, dtype=float)
        if len(self.t) < 2:
            return np.full(ts.shape, float(self.s[-1])), np.zeros(ts.shape), np.zeros(ts.shape)
        v, a = float(self.v0[0]), float(self.acc[0])
        tb = np.maximum(ts, -v / a) if a > 0.0 else ts
        i = np.clip(np.searchsorted(self.t, ts, side='right') - 1, 0, len(self.t) - 2)
        tau = ts - self.t[i]
        s = np.clip(self.s[i] + self.v0[i] * tau + 0.5 * self.acc[i] * tau * tau,
                    self.s[0], self.s[-1])
        sd = np.maximum(self.v0[i] + self.acc[i] * tau, 0.0)
        u = self.acc[i].copy()
        before, after = ts < 0.0, ts >= self.t[-1]
        s = np.where(before, v * tb + 0.5 * a * tb * tb, s)
        sd = np.where(before, np.maximum(v + a * tb, 0.0), sd)
        u = np.where(before, np.where(tb > ts, 0.0, a), u)
        s = np.where(after, self.s[-1], s)
        sd, u = np.where(after, 0.0, sd), np.where(after, 0.0, u)
        if self.past is not None and before.any():
            old, t0 = self.past
            s_old, sd_old, u_old = old.progresses(t0 + ts[before])
            s[before] = s_old - old.progress(t0)[0]
            sd[before], u[before] = sd_old, u_old
        return s, sd, u

    def going_on_from(self, old, t0, window):
        """Return this schedule going on from old at old's time t0 (see `past`)."""
        if old.past is not None and t0 > window:  # its past is out of the window's reach
            old = replace(old, past=None)
        return replace(self, past=(old, float(t0)))

    def pose(self, s, sdot=0.0):
        """
        Return the Reference on the path at s, moving along it at sdot.

        The pose q(s) on the polyline of the nodes, the twist q'(s) sdot with the tangent
        interpolated between the nodes; s < 0 lies on the start's tangent line.
        """
        if len(self.t) < 2:
            x, y, yaw = self.q[-1]
            return Reference(x, y, yaw, 0.0, 0.0, 0.0, float(self.s[-1]))
        if s < self.s[0]:
            x, y, yaw = self.q[0] + self.dq[0] * (s - self.s[0])
            vx, vy, wz = self.dq[0] * sdot
            return Reference(x, y, yaw, vx, vy, wz, s)
        s = min(s, self.s[-1])
        j = int(np.clip(np.searchsorted(self.s, s, side='right') - 1, 0, len(self.s) - 2))
        f = (s - self.s[j]) / (self.s[j + 1] - self.s[j])
        x, y, yaw = self.q[j] + (s - self.s[j]) * self.d[j]
        tangent = (1.0 - f) * self.dq[j] + f * self.dq[j + 1]
        vx, vy, wz = tangent * sdot
        return Reference(x, y, yaw, vx, vy, wz, s)

    def at(self, t):
        """Return the Reference at time t [s] since the start (the last pose after the end)."""
        return self.pose(*self.progress(t))

    def time_at(self, s):
        """Return the time [s] at which the schedule is at s (clipped to the path)."""
        if len(self.t) < 2:
            return 0.0
        s = min(max(s, self.s[0]), self.s[-1])
        i = int(np.clip(np.searchsorted(self.s, s, side='right') - 1, 0, len(self.s) - 2))
        v, a, ds = self.v0[i], self.acc[i], s - self.s[i]
        if abs(a) > 1e-12:
            tau = (-v + math.sqrt(max(v * v + 2.0 * a * ds, 0.0))) / a
        else:
            tau = ds / v if v > 0 else 0.0
        return float(self.t[i] + min(max(tau, 0.0), self.t[i + 1] - self.t[i]))

    def rest_from(self, s, speed, bounds=None):
        """
        Re-time the rest of the path from s [m along it] at speed sdot: a new Schedule.

        The fastest the bounds allow from that state (bounds: this path's, or others, a
        floor found worse or better): the start speed is lowered to what the rest can still
        take. None for a timed path (it keeps its own timing), or with nothing left.
        """
        tm = self.timing
        if tm is None:
            return None
        s_abs = float(s) + self.s_start
        if bounds is not None and bounds is not tm.bounds:
            tm = _timing(tm.grid, bounds, tm.window, (s_abs, speed, None))
        return _rest(tm, s_abs, speed)


def _rest(tm, s_abs, speed, past=None):
    """Return the schedule of tm's grid from s_abs [m] at sdot speed (None: nothing left)."""
    grid, rw, K = tm.grid, tm.rows, tm.K
    s_abs = min(max(float(s_abs), 0.0), grid.length)
    i = int(np.clip(np.searchsorted(grid.s, s_abs, side='right') - 1, 0, len(grid.s) - 2))
    ds0 = grid.s[i + 1] - s_abs
    if ds0 <= 1e-9 * max(grid.ds[i], 1e-12):  # at a node: start from it
        i += 1
        if i >= len(grid.s) - 1:
            return None
        ds0 = grid.ds[i]
        s_abs = grid.s[i]
    q0 = grid.q[i] + (s_abs - grid.s[i]) * grid.d[i]
    f = (s_abs - grid.s[i]) / grid.ds[i]
    dq0 = (1.0 - f) * grid.dq[i] + f * grid.dq[i + 1] if not grid.stop[i + 1] else grid.d[i]
    k0 = _reach(rw, i, ds0, K[i + 1])
    # node 0 is s_abs on interval i (its rows node i's), then nodes i+1..
    x0 = min(max(float(speed), 0.0) ** 2, k0)
    ds = np.concatenate([[ds0], grid.ds[i + 1:]])
    Kt = np.concatenate([[k0], K[i + 1:]])
    q = np.vstack([q0, grid.q[i + 1:]])
    dq = np.vstack([dq0, grid.dq[i + 1:]])
    d = grid.d[i:]
    stop = np.concatenate([[False], grid.stop[i + 1:]])
    out = _forward(rw, ds, Kt, x0, q, dq, d, grid.length - s_abs, stop, tm.window, i)
    out.timing, out.s_start, out.past = tm, s_abs, past
    return out


def _forward(rw, ds, K, x0, q, dq, d, length, stop=None, window=0.0, first=0):
    """
    Pass forward from x0: the largest u per interval inside the rows and K.

    Interval j's rows are rw's of node first + j (a rest re-timed from inside a grid).

    At each stop (a corner the base stops at) it rests 2 window [s]: the reference's
    smoothing over [t - window, t + window] (`reference`) then comes to rest at the vertex
    too, and leaves it along the next side only after (a mean that spans the corner would
    turn it at speed).
    """
    n = len(ds) + 1
    two_ds = 2.0 * ds
    rows_of = rw.upper()[first:first + n - 1]
    Kl, two = K.tolist(), two_ds.tolist()
    x = [0.0] * n
    x[0] = min(float(x0), Kl[0])
    for i in range(n - 1):  # forward: the largest u_i that stays inside
        xi = x[i]
        u_i = (Kl[i + 1] - xi) / two[i]
        for pk, rk in zip(*rows_of[i]):
            v = pk - rk * xi
            if v < u_i:
                u_i = v
        xn = xi + two[i] * u_i
        x[i + 1] = min(max(xn, 0.0), Kl[i + 1])
    x = np.array(x)
    u = (x[1:] - x[:-1]) / two_ds
    bound = _bindings(rw, u, x[:-1], first)
    sd = np.sqrt(x)
    dt = two_ds / np.maximum(sd[:-1] + sd[1:], 1e-300)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    acc = (sd[1:] - sd[:-1]) / dt
    s = np.concatenate([[0.0], np.cumsum(ds)])
    out = Schedule(q, dq, d, s, t, sd[:-1], acc, bound, float(length))
    if stop is not None and window > 0.0:
        at = np.nonzero(np.asarray(stop, dtype=bool)[1:-1] & (x[1:-1] == 0.0))[0] + 1
        if len(at):
            out = _dwell(out, at, 2.0 * window)
    return out


def _dwell(sch, nodes, dwell):
    """
    Return the schedule resting dwell [s] at each of the nodes `nodes` (at rest there).

    Each gets a twin right after it, dwell later, and a resting interval between them.
    """
    later = dwell * np.searchsorted(nodes, np.arange(len(sch.t)), side='left')
    t = sch.t + later
    after = nodes + 1
    return replace(
        sch, q=np.insert(sch.q, after, sch.q[nodes], axis=0),
        dq=np.insert(sch.dq, after, sch.dq[nodes], axis=0),
        s=np.insert(sch.s, after, sch.s[nodes]), t=np.insert(t, after, t[nodes] + dwell),
        d=np.insert(sch.d, nodes, sch.d[nodes], axis=0), v0=np.insert(sch.v0, nodes, 0.0),
        acc=np.insert(sch.acc, nodes, 0.0),
        bound=np.insert(sch.bound, nodes, sch.bound[nodes - 1]))


def _bindings(rw, u, x, first=0):
    """Name the bound nearest its limit on each interval: the largest share used."""
    n = len(u)
    sl = slice(first, first + n)
    x_vel = rw.x_vel[sl]
    with np.errstate(divide='ignore', invalid='ignore'):
        vel = np.where((x_vel > 0) & np.isfinite(x_vel), np.sqrt(x / x_vel), 0.0)
        out = np.array(rw.vel_name[sl], dtype=object)
        if rw.A.shape[1]:
            used = (rw.A[sl] * u[:, None] + rw.B[sl] * x[:, None]) / rw.C[sl]
            j = np.argmax(used, axis=1)
            top = used[np.arange(n), j]
            more = top > vel
            out[more] = rw.names[j[more]]
    return out


def _hold(pose):
    """Return a schedule of no duration at pose: hold it."""
    q = np.vstack([pose, pose])
    zero = np.zeros(1)
    return Schedule(q, np.zeros((2, 3)), np.zeros((1, 3)), np.zeros(2), np.zeros(2), zero,
                    zero, np.array([''], dtype=object), 0.0)


def reference(schedule, t, window=0.0):
    """
    Return the schedule's Reference at t [s]: its timing's mean over a window w [s], twice.

    The progress s(t) averaged over [t - w/2, t + w/2], and that average again (a triangle
    of weights over [t - w, t + w], centred: no lag), and its rate the same mean of sdot;
    the reference is the path's pose there (`Schedule.pose`). Only the timing is smoothed,
    never the geometry: the reference stays on the path, so feedback towards it only ever
    pulls the base onto the path (a mean of the poses cuts every curve by about
    (v w)^2 / (12 R): 10 mm RMS on the turning lemniscate at mu 0.3, which the feedback
    then tracked faithfully). The time-optimal schedule's steps of sddot become S-shaped
    ramps of 2 w whose jerk has no steps: the wheels' speed loops follow them without the
    overshoot that a step gives. Where the schedule's speed has a minimum (the tip of a
    curve) its mean is above it: `plan` lowers the schedule there until the smoothed
    reference keeps the bounds too (`_smoothed_use`).
    """
    if window <= 0.0:
        return schedule.at(t)
    s, sd, _ = schedule.progresses(t + window * WINDOW)
    return schedule.pose(float(WEIGHTS @ s), float(WEIGHTS @ sd))


def _smoothed_use(schedule, rw, window, nodes):
    """
    Return per node the largest share of its bounds the smoothed reference uses, and sdot.

    The reference of every 10 ms (`reference`): its s, sdot and sddot the means of the
    schedule's, its acceleration q' u + q'' x with x = sdot^2 at the node it is on, against
    that node's rows and velocity bound (a share of 1: at a bound); per node (of the grid
    whose s are `nodes`, the rows') the worst sample's share and its smoothed sdot.
    """
    step = min(0.01, 0.25 * window)
    ts = np.arange(-window, schedule.duration + window, step)
    s, sd, u = schedule.progresses(ts[:, None] + window * WINDOW[None, :])
    s, sd, u = s @ WEIGHTS, sd @ WEIGHTS, u @ WEIGHTS
    x = sd * sd
    j = np.clip(np.searchsorted(nodes, s, side='right') - 1, 0, len(nodes) - 2)
    with np.errstate(divide='ignore', invalid='ignore'):
        share = np.where(rw.x_vel[j] > 0, x / rw.x_vel[j], 0.0)
        if rw.A.shape[1]:
            used = rw.A[j] * u[:, None] + rw.B[j] * x[:, None]
            rel = np.where(rw.C[j] > 0, used / rw.C[j], np.where(used > 1e-12, np.inf, 0.0))
            share = np.maximum(share, rel.max(axis=1))
    worst = np.zeros(len(nodes))
    np.maximum.at(worst, j, share)
    speed = np.zeros(len(nodes))
    at = share >= worst[j]
    speed[j[at]] = sd[at]
    return worst, speed


_SMOOTHING_PASSES = 4    # at most this many re-timings for the smoothed reference
_SMOOTHING_SLACK = 1.03  # the share of its bounds the smoothed reference may use (the
#                          midpoint rule's error, the bounds' variation within an interval)


def _timing(grid, bounds, window=0.0, start=None):
    """
    Return the Timing of grid under bounds whose schedule, smoothed over window, keeps them.

    start: (s [m along the grid], sdot, past) the schedule will start from (`_rest`;
    past: what it goes on from, see Schedule.past), else from rest at the grid's start.
    Where the smoothed reference (`reference`) uses more than _SMOOTHING_SLACK of a node's
    bounds (share r, at its mean speed v), the node's speed is capped below the schedule's
    by 2 v (1 - 1 / sqrt r): at a minimum of the speed (the tip of a curve) the schedule's
    V of braking and accelerating then moves down, and its mean with it (by about half as
    much: the V narrows as it moves down). Timed again until it keeps them (at most
    _SMOOTHING_PASSES times: the lemniscates end within 1.03 of their bounds, 2-5 % slower
    than unsmoothed); the bounds checked are always the path's own, never the caps.
    """
    rw = rows(grid, bounds)
    K = _backward(rw, grid.ds, grid.stop)
    tm = Timing(grid, bounds, rw, K, window)
    if window <= 0.0:
        return tm
    s0, speed, past = start if start is not None else (0.0, 0.0, None)
    for _ in range(_SMOOTHING_PASSES):
        out = _rest(tm, s0, speed, past)
        if out is None:
            break
        nodes = grid.s - out.s_start
        share, mean = _smoothed_use(out, rw, window, nodes)
        over = (share > _SMOOTHING_SLACK) & (nodes >= 0.0)
        if not over.any():
            break
        v = np.concatenate([out.v0, [0.0]])[np.clip(np.searchsorted(out.s, nodes, side='left'),
                                                    0, len(out.s) - 1)]
        lower = v[over] - 2.0 * mean[over] * (1.0 - 1.0 / np.sqrt(share[over]))
        cap = tm.rows.x_vel.copy()
        cap[over] = np.minimum(cap[over], np.maximum(lower, 0.25 * v[over]) ** 2)
        capped = replace(tm.rows, x_vel=cap)
        tm = Timing(grid, bounds, capped, _backward(capped, grid.ds, grid.stop), window)
    return tm


def go_on(grid, bounds, window, s, speed, past=None):
    """
    Time grid (a path.Grid) from s [m along it] at sdot speed, going on from past.

    The schedule a path sent while the base drives goes on with (`_timing`'s start); None
    if nothing of it is left.
    """
    return _rest(_timing(grid, bounds, window, (s, speed, past)), s, speed, past)


def plan(points, bounds, resolution=0.01, corner_tolerance=0.0, start_speed=0.0,
         smoothing=0.0):
    """
    Time a geometric path as fast as the bounds allow: (x, y, yaw) rows -> Schedule.

    Ends at rest; starts at rest, or at start_speed (sdot [m/s of (x, y, k yaw)], lowered
    to what the path can still take). resolution [m of (x, y, k yaw)] is the longest
    interval; corner_tolerance [m] how far a corner may be blended (path.py); smoothing
    [s] the window of the reference that will follow it (`reference`: the schedule is
    slowed where its mean would not keep the bounds). Poses on the one before them are
    left out; a path that does not move is a schedule of no duration (hold the pose).
    """
    pts = distinct(points, bounds.kinematics.k)
    if len(pts) < 2:
        return _hold(pts[-1])
    grid = Grid(pts, bounds.kinematics.k, resolution, corner_tolerance=corner_tolerance)
    tm = _timing(grid, bounds, smoothing)
    out = _forward(tm.rows, grid.ds, tm.K, float(start_speed) ** 2, grid.q, grid.dq, grid.d,
                   grid.length, grid.stop, smoothing)
    out.timing = tm
    return out


def retime(points, stamps_ns, bounds, resolution=0.01):
    """
    Follow a timed path: its own timing, slowed by one factor where the bounds need it.

    stamps_ns increasing; the factor (>= 1, the Schedule's slowed) where the path asks more
    than the bounds give.

    Between two poses the speed along the path is constant (the stamps say no more).
    """
    times = (np.asarray(stamps_ns, dtype=np.int64) - int(stamps_ns[0])) * 1e-9
    q = np.array(points, dtype=float).reshape(-1, 3)
    q[:, 2] = unwrap_yaw(q[:, 2])
    step = np.diff(q, axis=0) * (1.0, 1.0, bounds.kinematics.k)
    if len(q) < 2 or not np.all(np.linalg.norm(step, axis=1) > 1e-12):
        raise PathError('repeated_poses', 'a timed path whose poses do not all move on')
    grid = Grid(q, bounds.kinematics.k, resolution, times)
    rw = rows(grid, bounds)
    dt = np.diff(grid.times)
    v = grid.ds / dt                                    # sdot on each interval
    sd = np.concatenate([[v[0]], 0.5 * (v[:-1] + v[1:]), [v[-1]]])
    u = np.concatenate([np.diff(v) / (0.5 * (dt[:-1] + dt[1:])), [0.0]]) if len(v) > 1 \
        else np.zeros(1)
    need = np.max(sd ** 2 / rw.x_vel)
    if rw.A.shape[1]:
        need = max(need, float(np.max((rw.A[:-1] * u[:, None] + rw.B[:-1] *
                                       (sd[:-1] ** 2)[:, None]) / rw.C[:-1])))
    factor = math.sqrt(max(1.0, need))  # u and x both scale by 1/factor^2
    t = grid.times * factor
    bound = np.full(len(v), TIMING if factor == 1.0 else TRACTION, dtype=object)
    return Schedule(grid.q, grid.dq, grid.d, grid.s, t, v / factor, np.zeros(len(v)), bound,
                    grid.length, factor)
