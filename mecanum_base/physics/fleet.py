"""
A fleet of simulated bases on one clock: N SimulatedBase stepped together. Pure numpy.

Frames: each base's own, as SimulatedBase's (its true pose on the floor, where its
`initial_pose` puts it at the start). Row i of every array the fleet gives is base i (the
robot axis): feedback as (N, 4) arrays in wheel order, poses and twists as (N, 3).

The bases do not collide or touch each other: each rolls on the same flat floor as if it
were alone. Each SimulatedBase keeps its own state; every feedback period the fleet steps
the bases whose body model (rigid_body, roller_contact) is on a fast path together, as
arrays over the robot axis: at the start of the period it gathers their states into
arrays, steps them all at once with numpy's elementwise operations, in the scalar code's
order (SimulatedBase._rolling_steps and _fixed_steps, Odometry.integrate), and hands each
its state back at the end. A base whose step fails a fast-path check (an ESC would
saturate, a contact slide, a roller start or stop rolling) takes that step on its own
general path and the rest of the period on its own; it rejoins at the next period if its
mode allows. Every base so gets bit for bit what it would alone (tested), and the physics
cost per base falls as N grows (bench/fleet.py). The paper model's bases, and any mode
fewer than MIN_BATCH bases are in, step one by one.

One base is the N = 1 case: a Fleet of one steps and reports exactly what its one
SimulatedBase does, bit for bit (mecanum_sim always runs a Fleet). The bases share the
clock, so `physics_rate` and `feedback_rate` are the fleet's (SHARED); every other model
parameter may be each base's own.

np.sin and np.cos give math.sin's and math.cos's floats on this machine (the equality
tests hold the arrays to it).
"""

from collections import namedtuple
import math

from mecanum_base.physics.simulated_base import NAMES, SimulatedBase
import numpy as np

SHARED = ('physics_rate', 'feedback_rate')
# Fewer bases in a mode than this step on their own: an array operation costs about as
# much as a scalar one up to some ten elements, and a batched step has some 70 of them.
MIN_BATCH = 8
PER_ROBOT = tuple(n for n in NAMES if n not in SHARED)  # a base's own values, if given

Feedback = namedtuple('Feedback', 'positions velocities efforts')
Feedback.__doc__ = """What every base's encoders report, (N, 4) each: rad, rad/s, N m."""
Counts = namedtuple('Counts', 'saturated_steps slip_steps')
Counts.__doc__ = """Each base's counts since its start: steps saturated (N,), slid (N, 4)."""


class Fleet:
    """N SimulatedBase on one clock; parameters of each as SimulatedBase's, by name."""

    def __init__(self, robots, min_batch=MIN_BATCH):
        """
        robots: one {parameter: value} per base (defaults from the schema).

        min_batch: the fewest bases in one mode that step together as arrays.
        """
        if not robots:
            raise ValueError('a fleet of no bases')
        self.min_batch = min_batch
        self.bases = [SimulatedBase(**p) for p in robots]
        self._check_shared()
        self._table, self._table_key = None, ()

    def __len__(self):
        """Return the number of bases."""
        return len(self.bases)

    def _check_shared(self):
        first = self.bases[0].p
        for base in self.bases[1:]:
            for name in SHARED:
                if base.p[name] != first[name]:
                    raise ValueError('%s must be the same for every base of a fleet (one '
                                     'clock): %r and %r' % (name, first[name], base.p[name]))

    def configure(self, i, **params):
        """
        Give base i new parameter values; return the names whose value changed.

        A value equal to the current one changes nothing (the model is not rebuilt); a
        changed one reconfigures that base's model, its state and pose carrying on
        (SimulatedBase.configure). A shared value must be set on every base alike.
        """
        base = self.bases[i]
        changed = {n: v for n, v in params.items() if not _same(base.p.get(n), v)}
        if changed:
            base.configure(**changed)
        return sorted(changed)

    def configure_all(self, **params):
        """Give every base the same new values (a shared parameter); return what changed."""
        changed = set()
        for i in range(len(self.bases)):
            changed.update(self.configure(i, **params))
        self._check_shared()
        return sorted(changed)

    # Time ------------------------------------------------------------------------------

    @property
    def time(self):
        """Return the simulated time since the start [s] (the first base's)."""
        return self.bases[0].time

    @property
    def h(self):
        """Return the physics step [s]."""
        return self.bases[0].h

    @property
    def period_steps(self):
        """Return the physics steps in one feedback period."""
        return self.bases[0].period_steps

    # Stepping --------------------------------------------------------------------------

    def set_setpoint(self, i, w):
        """Command base i's four ESCs [rad/s], wheel order."""
        self.bases[i].set_setpoint(w)

    def stop(self, i):
        """Set base i's ESC setpoints to zero (their failsafe)."""
        self.bases[i].set_setpoint((0.0, 0.0, 0.0, 0.0))

    def advance(self):
        """
        Run one feedback period of physics steps on every base.

        One base: its own advance. More: the bodies in the rolling mode step together as
        arrays (`_Rolling`), those in the fixed mode too (`_Fixed`), when at least
        min_batch are; every other base on its own.
        """
        if len(self.bases) == 1:
            self.bases[0].advance()
            return
        table = self._fast_table()
        batches = {'rolling': ([], []), 'fixed': ([], [])}
        row = 0
        for base in self.bases:
            body = base.body
            if body is not None:
                if body.mode == 'rolling' or (
                        body.mode == 'fixed' and table['fixed_batch'][row]):
                    picks, members = batches[body.mode]
                    picks.append(row)
                    members.append(base)
                else:
                    base.advance()
                row += 1
            else:
                base.advance()
        for mode, batch in (('rolling', _Rolling), ('fixed', _Fixed)):
            picks, members = batches[mode]
            if len(members) >= self.min_batch:
                batch(table, picks, members).run(self.period_steps)
            else:
                for base in members:
                    base.advance()

    def _fast_table(self):
        """Return the bases' constants of the fast paths, rebuilt when a model was."""
        key = [(b.body, b.esc_gains) for b in self.bases]
        if len(key) != len(self._table_key) or any(
                a[0] is not b[0] or a[1] is not b[1] for a, b in zip(key, self._table_key)):
            self._table, self._table_key = _fast_table(self.bases), key
        return self._table

    # Outputs ---------------------------------------------------------------------------

    def feedback(self):
        """Return every base's encoder report (SimulatedBase.feedback) as a Feedback."""
        if len(self.bases) == 1:
            q, qd, u = self.bases[0].feedback()
            return Feedback(q[None], qd[None], u[None])
        rows = [base.feedback() for base in self.bases]
        return Feedback(*(np.array(column) for column in zip(*rows)))

    def poses(self):
        """Return the true poses, (N, 3): x, y [m] and yaw [rad] on the floor."""
        return np.array([(b.pose.x, b.pose.y, b.pose.yaw) for b in self.bases])

    def twists(self):
        """Return the true body twists in each base_link, (N, 3): vx, vy [m/s], wz [rad/s]."""
        return np.array([b.twist for b in self.bases])

    def counts(self):
        """Return each base's steps saturated (N,) and each contact's steps slid (N, 4)."""
        return Counts(np.array([b.saturated_steps for b in self.bases]),
                      np.array([b.slip_steps for b in self.bases]))

    def take_slip_peaks(self):
        """
        Return each contact's largest |slip speed| along its roller axis since the last call.

        (N, 4) [m/s]: the peak over the steps that slid and the slip of now; the peaks
        start again from zero.
        """
        peaks = []
        for b in self.bases:
            peaks.append(np.maximum(b.slip_peak, np.abs(b.slip_speed)))
            b.slip_peak = np.zeros(4)
        return np.array(peaks)


class _Batch:
    """
    Bases in one fast-path mode, stepped together: column j of every array is bases[j].

    Each step is SimulatedBase's fast-path step written on arrays over the robot axis (the
    last): every operation the scalar code's, elementwise and in its order, with each base's
    own constants (ReducedForm, ESC gains) as columns, so each column gets exactly the
    floats its base would. A base whose step fails a check (an ESC would saturate, a contact
    slide, a roller start or stop rolling) leaves before that step: its state goes back to
    it, and it takes that step on the general path and the rest of the period on its own
    (SimulatedBase.advance). The pose is integrated at the end (or on leaving) from each
    step's displacement, as Odometry.integrate does, step by step.
    """

    STATE = ('Z', 'S', 'q', 'N', 'W', 'SW', 'U')

    def __init__(self, table, picks, bases):
        self.bases = bases
        every = len(picks) == len(table['m'])
        # C order, the robot axis innermost (what _in_order's sums need)
        self.c = {k: np.ascontiguousarray(v[..., picks])
                  if isinstance(v, np.ndarray) and not every else v for k, v in table.items()}
        self.h = table['h']
        self.S = _columns([b.setpoint for b in bases])
        self.Z = _columns([b.z for b in bases])
        self.q = _columns([b.q for b in bases])
        self.pose = [b.pose for b in bases]
        self.SW = np.zeros_like(self.Z)
        self.U = self.W = self.N = None
        self.moves = []          # (ux, uy, theta) of each step taken, each (B,)
        self.done = 0

    def run(self, n):
        """Take n steps on every base still in the batch; hand every base its state back."""
        with np.errstate(invalid='ignore', divide='ignore'):
            while self.done < n and self.bases:
                self._step(n)
            if self.bases and self.done:
                self._hand_back(range(len(self.bases)), *self._poses())

    def _esc_and_loads(self):
        """
        Run the ESCs' PI law on the wheel speeds W: (integrators, torques, unsaturated, loads).

        As SimulatedBase's fast paths: y = z + ki h e, u = kp e + y, e = s - w; the loads
        from the last step's acceleration (= body.loads()) where any base has load transfer.
        """
        c = self.c
        e = self.S - self.W
        y = self.Z + c['ki_h'] * e
        u = c['kp'] * e + y
        return y, u, np.abs(u) <= c['tmax'], self._loads() if c['any_transfer'] else self.N

    def _lifted(self, N, accel):
        """Give a base with a wheel that would lift its loads as body.loads does."""
        if N.min() < 0.0:
            for j in np.flatnonzero((N < 0.0).any(axis=0)).tolist():
                N[:, j] = self.bases[j].body.loads(
                    self._load_accel([float(a[j]) for a in accel]))
        return N

    def _checked(self, ok, n, new):
        """
        Send the bases whose step failed a check (ok, 4 x B) off; return new of the rest.

        new: the step's new arrays, all bases; None when no base is left.
        """
        if ok.all():
            return new
        keep = ok.all(axis=0)
        self._leave(np.flatnonzero(~keep).tolist(), n)
        if not keep.any():
            return None
        return [a[..., keep] for a in new]

    def _poses(self):
        """Every base's pose after the steps taken: Odometry.integrate's floats, in arrays."""
        ux, uy, th = (np.array(m) for m in zip(*self.moves))        # (steps, B)
        # se2_exp: sin(t)/t and sin(t/2) sinc(t/2), the series where |t| < 1e-4
        sinc = np.where(np.abs(th) < 1e-4, 1.0 - th * th / 6.0, np.sin(th) / th)
        half = 0.5 * th
        cc = np.sin(half) * np.where(np.abs(half) < 1e-4, 1.0 - half * half / 6.0,
                                     np.sin(half) / half)
        dx, dy = sinc * ux - cc * uy, cc * ux + sinc * uy
        yaw = [np.array([p.yaw for p in self.pose])]
        for t in th:  # wrap_angle(yaw + theta), step by step
            yaw.append((yaw[-1] + t + math.pi) % (2.0 * math.pi) - math.pi)
        yaws = np.array(yaw[:-1])
        c, s = np.cos(yaws), np.sin(yaws)
        # x += c dx - s dy, y += s dx + c dy, step by step (accumulate adds in order)
        x = np.add.accumulate(np.vstack([[p.x for p in self.pose], c * dx - s * dy]))[-1]
        y = np.add.accumulate(np.vstack([[p.y for p in self.pose], s * dx + c * dy]))[-1]
        return x.tolist(), y.tolist(), yaw[-1].tolist()

    def _leave(self, out, n):
        """Bases `out` fail this step's checks: back to them, the general step, on alone."""
        for j in out:
            self._send_off(j)
            self.bases[j].step()
            if n - self.done > 1:
                self.bases[j].advance(n - self.done - 1)
        gone = set(out)
        keep = [j for j in range(len(self.bases)) if j not in gone]
        self.bases = [self.bases[j] for j in keep]
        self.pose = [self.pose[j] for j in keep]
        self.c = {k: np.ascontiguousarray(v[..., keep]) if isinstance(v, np.ndarray) else v
                  for k, v in self.c.items()}
        self.moves = [tuple(a[keep] for a in m) for m in self.moves]
        for name in self.STATE:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, a[..., keep])

    def _send_off(self, j):
        """Hand bases[j] its state and pose after the steps taken (Odometry.integrate)."""
        if self.done:
            self._hand_back([j])
            for ux, uy, th in self.moves:
                self.bases[j].pose.integrate(float(ux[j]), float(uy[j]), float(th[j]))

    def _hand_back(self, columns, x=None, y=None, yaw=None):
        """Hand the state after the steps taken back to bases[j] for j in columns."""
        nu, accel, sums = self._nu_accel_sums()
        q = (self.q + self.h * sums).T.copy()
        nu, accel, z, u = nu.T.copy(), accel.T.copy(), self.Z.T.copy(), self.U.T.copy()
        for j in columns:
            self.bases[j].take_fast_steps(
                self.done, nu[j], accel[j], q[j], z[j], u[j],
                None if x is None else (x[j], y[j], yaw[j]))


class _Rolling(_Batch):
    """SimulatedBase._rolling_steps on arrays (mode 'rolling')."""

    STATE = _Batch.STATE + ('V', 'A', 'o', 'cos', 'sin')
    SIGN = np.array([[1.0], [-1.0]])

    def __init__(self, table, picks, bases):
        super().__init__(table, picks, bases)
        self.V = _columns([b.body.nu[:3] for b in bases])           # vx, vy, wz
        self.A = _columns([b.body.accel for b in bases])            # ax, ay
        self.o = _columns([b.body.rolling_sign for b in bases])
        c, (vx, vy, wz) = self.c, self.V
        self.N = self._loads()
        self.W = c['Gx'] * vx + c['Gy'] * vy + c['Gw'] * wz          # w = G v
        th = wz * self.h
        self.cos, self.sin = np.cos(th), np.sin(th)

    @staticmethod
    def _load_accel(accel):
        return accel

    def _loads(self):
        c = self.c
        return self._lifted(c['n0'] + c['nx'] * self.A[0] + c['ny'] * self.A[1], self.A)

    def _step(self, n):
        c, h, V, w = self.c, self.h, self.V, self.W
        y, u, ok, N = self._esc_and_loads()  # the ESCs on w = G v (the last step's w+)
        # rolling resistance at its bound, against the rolling: f_i = -c_rr N_i o_i
        f = c['neg_crr'] * N * self.o
        q = u - c['d'] * w
        # the frame turns by wz h: Mb (v_rot - v), (c - 1) (vx, vy) + s (vy, -vx)
        dr = (self.cos - 1.0) * V[:2] + self.sin * V[1::-1] * self.SIGN
        # H^T f + G^T q, its terms summed in order (_in_order)
        r = _in_order(c['C'] * np.concatenate((f, q)), axis=1)
        r *= h
        r[:2] += c['m'] * dr
        dv = _in_order(c['M_v_inv'] * r, axis=1)
        nv = V + dv
        wr = _in_order(c['GH'] * nv[:, None], axis=0)   # w+ = G v+, rho+ = H v+, in order
        wn = wr[:4]
        ok &= wr[4:] * self.o > c['rolling_floor']     # a roller would stop rolling
        # a contact would slide: Lambda_i = k_i (Iw (w_i - w+_i) + h (u_i - d w+_i + t_i f_i))
        lam = c['k'] * (c['iw'] * (w - wn) + h * (u - c['d'] * wn + c['t'] * f))
        ok &= np.abs(lam) <= c['cap_h'] * N + c['no_cap']
        new = self._checked(ok, n, (nv, dv, y, u, wn, dr, N))
        if new is None:
            return
        nv, dv, self.Z, self.U, self.W, dr, self.N = new
        self.A = (dv[:2] - dr) / h
        self.V = nv
        move = (nv + nv[2] * self.c['com']) * h
        self.moves.append(tuple(move))
        self.cos, self.sin = np.cos(move[2]), np.sin(move[2])   # the next step's turn
        self.SW += self.W
        self.done += 1

    def _nu_accel_sums(self):
        return np.concatenate((self.V, self.W)), self.A, self.SW


class _Fixed(_Batch):
    """SimulatedBase._fixed_steps on arrays (mode 'fixed')."""

    STATE = _Batch.STATE + ('vx', 'ax')

    def __init__(self, table, picks, bases):
        super().__init__(table, picks, bases)
        self.vx = np.array([b.body.nu[0] for b in bases])
        self.ax = np.array([b.body.accel[0] for b in bases])
        self.N = self._loads()
        self.W = self.vx * self.c['inv_r']
        self.zero = np.zeros(len(bases))
        self.all_roller = bool(self.c['roller'].all())

    @staticmethod
    def _load_accel(accel):
        return (accel[0], 0.0)

    def _loads(self):
        return self._lifted(self.c['n0'] + self.c['nx'] * self.ax, (self.ax,))

    def _step(self, n):
        c, h, vx, w = self.c, self.h, self.vx, self.W
        k = c['inv_r']
        y, u, ok, N = self._esc_and_loads()
        uk = u * k
        nvx = (c['m_fixed'] * vx + h * _in_order(uk)) / c['m_fixed_h']
        wn = nvx * k
        Fx = (c['iw'] * (w - wn) + h * (u - c['d'] * wn)) * k
        front = _in_order(c['arm'] * Fx) / c['track']
        # |t . F| = |-sy Fx + sx Fy| <= c_rr N h;  |s . F| = |sx Fx + sy Fy| <= mu N h
        syF, tN = c['sy'] * Fx, c['cap_t'] * N
        lo, hi = (syF - tN) / c['sx'], (syF + tN) / c['sx']
        if c['any_roller']:
            sN, sxF = c['cap_s'] * N, c['sx'] * Fx
            c1, c2 = (-sN - sxF) / c['sy'], (sN - sxF) / c['sy']
            lo_s, hi_s = np.maximum(lo, np.minimum(c1, c2)), np.minimum(hi, np.maximum(c1, c2))
            if self.all_roller:
                lo, hi = lo_s, hi_s
            else:
                lo, hi = np.where(c['roller'], lo_s, lo), np.where(c['roller'], hi_s, hi)
        ok &= ~(lo > hi)
        ok &= (lo[0] + lo[1] <= front) & (front <= hi[0] + hi[1]) \
            & (lo[2] + lo[3] <= -front) & (-front <= hi[2] + hi[3])
        new = self._checked(ok, n, (vx, nvx, y, u, wn, N))
        if new is None:
            return
        vx, nvx, self.Z, self.U, self.W, self.N = new
        self.ax = (nvx - vx) / h
        self.vx = nvx
        zero = self.zero[:len(nvx)]
        self.moves.append((nvx * h, zero, zero))
        self.SW += nvx
        self.done += 1

    def _nu_accel_sums(self):
        z = np.zeros((2, len(self.vx)))
        return (np.concatenate((self.vx[None], z, self.W)), np.concatenate(
            (self.ax[None], z[:1])), self.SW * self.c['inv_r'])


def _columns(rows):
    """Stack one row per base as the columns of a C-ordered array (the robot axis last)."""
    return np.ascontiguousarray(np.array(rows).T)


def _in_order(a, axis=0):
    """
    Sum a along an axis (not the last, the robot axis) in order: a[0] + a[1] + ...

    numpy's add.reduce over an outer axis of a C-ordered array adds in order, a slice at a
    time; over a single column (one base) it may sum pairwise, so that one is written out.
    """
    if a.shape[-1] > 1 and a.flags.c_contiguous:
        return np.add.reduce(a, axis=axis)
    a = np.moveaxis(a, axis, 0)
    out = a[0] + a[1]
    for term in a[2:]:
        out += term
    return out


def _fast_table(bases):
    """Each body model's constants of the fast paths as columns, a column each."""
    cols = []
    for base in (b for b in bases if b.body is not None):
        f, h = base.body.reduced, base.h
        kp, ki_h, tmax = base.esc_gains
        G, H, M = np.array(f.G), np.array(f.H), np.array(f.M_v_inv)
        axes = np.array(f.axes)
        roller = f.mu is not None
        cols.append({
            'Gx': G[:, 0],
            'Gy': G[:, 1],
            'Gw': G[:, 2],
            'GH': np.vstack([G, H]).T,
            'C': np.hstack([H.T, G.T]),
            'M_v_inv': M,
            't': np.array(f.wheel_t),
            'k': np.array(f.wheel_k),
            'n0': np.array(f.n0),
            'nx': np.array(f.n_ax),
            'ny': np.array(f.n_ay),
            'd': f.d,
            'iw': f.iw,
            'm': f.m,
            'kp': kp,
            'ki_h': ki_h,
            'tmax': tmax,
            'neg_crr': -f.c_rr,
            # the scalar code's checks skipped: a floor / cap every number passes
            'rolling_floor': np.full(4, 0.0 if f.c_rr else -math.inf),
            'cap_h': f.mu * h if roller else 0.0,
            'no_cap': 0.0 if roller else math.inf,
            'com': [f.cy, -f.cx, 0.0],
            'transfer': f.transfer,
            'inv_r': np.array(f.inv_r),
            'm_fixed': f.m_fixed,
            'm_fixed_h': f.m_fixed_h,
            'arm': np.array(f.arm_y),
            'track': f.track,
            'sx': axes[:, 0],
            'sy': axes[:, 1],
            'cap_s': f.mu * h if roller else math.inf,
            'cap_t': f.c_rr * h,
            'roller': roller,
            # the fixed path's bound along the roller axes needs sy != 0 (else: alone)
            'fixed_batch': not roller or bool(np.all(axes[:, 1] != 0.0)),
        })
    if not cols:
        return {}
    # the robot axis last: (..., B)
    table = {k: np.moveaxis(np.array([col[k] for col in cols]), 0, -1).copy()
             for k in cols[0]}
    table['h'] = bases[0].h
    table['any_transfer'] = bool(table['transfer'].any())
    table['any_roller'] = bool(table['roller'].any())
    return table


def _same(a, b):
    """Whether two parameter values are equal (a list and an array.array of it are)."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or hasattr(b, 'typecode'):
        try:
            return list(a) == list(b)
        except TypeError:
            return False
    return a == b and type(a) is type(b)
