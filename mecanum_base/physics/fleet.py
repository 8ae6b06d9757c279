"""
A fleet of simulated bases on one clock: N SimulatedBase stepped together. Pure numpy.

Frames: each base's own, as SimulatedBase's (its true pose on the floor, where its
`initial_pose` puts it at the start). Row i of every array the fleet gives is base i (the
robot axis): feedback as (N, 4) arrays in wheel order, poses and twists as (N, 3).

The bases do not collide or touch each other: each rolls on the same flat floor as if it
were alone. Each SimulatedBase keeps its own state; every feedback period the fleet steps
the bases whose floor model (rigid_body, roller_contact) is in a fast mode together: the
mode's law (physics.contact's rolling_step, fixed_step, the ESC's pi_step in it) on arrays
whose columns are the bases, their constants a FastPath stacked over the robot axis; the
poses after the period by core.odometry.pose_steps. A base alone runs the same laws,
written out for one base (core.arrays), so a base whose step fails a check (an ESC would
saturate, a contact slide, a roller start or stop rolling) leaves the arrays before that
step, takes it on its own general path and the rest of the period on its own, and rejoins
at the next period if its mode allows. Every base so gets bit for bit what it would alone
(tested), and the physics cost per base falls as N grows (bench/fleet.py). The paper
model's bases, and any mode fewer than MIN_BATCH bases are in, step one by one.

One base is the N = 1 case: a Fleet of one steps and reports exactly what its one
SimulatedBase does, bit for bit (mecanum_sim always runs a Fleet). The bases share the
clock, so `physics_rate` and `feedback_rate` are the fleet's (SHARED); every other model
parameter may be each base's own.
"""

import abc
from collections import namedtuple

from mecanum_base.core.arrays import ARRAYS
from mecanum_base.core.odometry import pose_steps
from mecanum_base.physics.contact import FAST_STEPS, FastPath, FloorContact
from mecanum_base.physics.imu import Imu, Readings
from mecanum_base.physics.simulated_base import NAMES, SimulatedBase
import numpy as np

SHARED = ('physics_rate', 'feedback_rate')
# Fewer bases in a mode than this step on their own: an array operation costs about as
# much as a scalar one up to some ten elements, and a batched step has some 70 of them.
MIN_BATCH = 8
IMU_BATCH = 16  # feedback periods whose steps the IMUs take at once, at the most (cheaper)
IMU_KEPT = 64   # batches of readings kept for take_imu, at the most
PER_ROBOT = tuple(n for n in NAMES if n not in SHARED)  # a base's own values, if given

Feedback = namedtuple('Feedback', 'positions velocities efforts')
Feedback.__doc__ = """What every base's encoders report, (N, 4) each: rad, rad/s, N m."""
Counts = namedtuple('Counts', 'saturated_steps slip_steps')
Counts.__doc__ = """Each base's counts since its start: steps saturated (N,), slid (N, 4)."""


class FleetInterface(abc.ABC):
    """
    What mecanum_sim steps and reads: a Fleet here, or one in a process of its own.

    Fleet steps its bases in this process; fleet_process.FleetProcess in a worker process,
    a few periods ahead (`separate`). The node uses only what is here: the bases by index
    (set_setpoint, stop, configure), the clock (time, h, period_steps, advance) and each
    period's outputs (feedback, poses, twists, counts, take_slip_peaks, take_imu), arrays
    with the robot axis first; queued and close where the stepping is elsewhere.
    """

    separate = False   # whether the bases step in a process of their own

    @abc.abstractmethod
    def __len__(self):
        """Return the number of bases."""

    @abc.abstractmethod
    def set_setpoint(self, i, w):
        """Command base i's four ESCs [rad/s], wheel order."""

    def stop(self, i):
        """Set base i's ESC setpoints to zero (their failsafe)."""
        self.set_setpoint(i, (0.0, 0.0, 0.0, 0.0))

    @abc.abstractmethod
    def configure(self, i, **params):
        """Give base i new parameter values (SimulatedBase's names)."""

    @property
    @abc.abstractmethod
    def time(self):
        """Return the simulated time [s]."""

    @property
    @abc.abstractmethod
    def h(self):
        """Return the physics step [s]."""

    @property
    @abc.abstractmethod
    def period_steps(self):
        """Return the physics steps in one feedback period."""

    @abc.abstractmethod
    def advance(self):
        """Run (or take) one feedback period of every base."""

    @abc.abstractmethod
    def feedback(self):
        """Return every base's encoder report as a Feedback, (N, 4) each."""

    @abc.abstractmethod
    def poses(self):
        """Return the true poses, (N, 3): x, y [m] and yaw [rad] on the floor."""

    @abc.abstractmethod
    def twists(self):
        """Return the true body twists in each base_link, (N, 3): vx, vy [m/s], wz [rad/s]."""

    @abc.abstractmethod
    def counts(self):
        """Return each base's steps saturated (N,) and each contact's steps slid (N, 4)."""

    @abc.abstractmethod
    def take_slip_peaks(self):
        """Return each contact's largest |slip speed| since the last call [m/s], (N, 4)."""

    @abc.abstractmethod
    def take_imu(self):
        """Return the IMU readings of every base since the last call (imu.Readings)."""

    def queued(self):
        """Return how many periods were stepped ahead and are not taken yet."""
        return 0

    def close(self):
        """Release what the stepping holds (a process): nothing here."""


class Fleet(FleetInterface):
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
        # the IMUs: while any is on, each base records its steps' displacements, and the
        # IMUs take them in batches
        self.imu = Imu(self.h)
        for base in self.bases:
            self.imu.add(base.p, base.twist, base.pose.yaw)
        self._imu_time, self._imu_periods, self._imu_readings = self.time, 0, []
        self._imu_record()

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
            self._imu_take()  # the steps so far, as configured then
            base.configure(**changed)
            self.imu.configure(i, base.p, base.h)
            self._imu_record()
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

    def advance(self):
        """
        Run one feedback period of physics steps on every base.

        One base: its own advance. More: the floor models in each fast mode step together
        as arrays (`_Batch`) when at least min_batch are; every other base on its own.
        """
        self._imu_periods += 1
        if len(self.bases) == 1:
            self.bases[0].advance()
        else:
            self._advance_all()
        if self._imu_periods >= IMU_BATCH:
            self._imu_take()

    def _advance_all(self):
        table, columns = self._fast_table()
        batches = {mode: ([], []) for mode in FAST_STEPS}
        for base, column in zip(self.bases, columns):
            # (a floor of patches steps on its own: its mu may change in any step)
            mode = base.body.mode if column is not None and base.floor is None else None
            if mode in batches:
                batches[mode][0].append(column)
                batches[mode][1].append(base)
            else:
                base.advance()
        for mode, (picks, members) in batches.items():
            if len(members) >= self.min_batch:
                _Batch(mode, table, picks, members).run(self.period_steps)
            else:
                for base in members:
                    base.advance()

    def take_imu(self):
        """
        Return the IMU readings since the last call (imu.Readings, in time order).

        The IMUs take the steps in batches (of IMU_BATCH periods at most, and when asked);
        the readings of the last IMU_KEPT batches wait here to be taken.
        """
        self._imu_take()
        readings, self._imu_readings = Readings.join(self._imu_readings), []
        return readings

    def _imu_record(self):
        """Record the steps' displacements while any IMU is on; from the motion of now on."""
        on = self.imu.on()
        if on and self.bases[0].moves is None:
            self.imu.hold(np.array([b.twist for b in self.bases]).T)
            self._imu_time = self.time
        for base in self.bases:
            base.moves = [] if on else None

    def _imu_take(self):
        """Hand the IMUs the steps the bases took since the last time."""
        self._imu_periods = 0
        if not self.bases[0].moves:
            return
        moves = np.array([b.moves for b in self.bases])            # (N, steps, 3)
        for base in self.bases:
            base.moves = []
        readings = self.imu.take(self._imu_time, moves.transpose(1, 2, 0))
        self._imu_time = self.time
        if len(readings):
            self._imu_readings.append(readings)
            del self._imu_readings[:-IMU_KEPT]

    def _fast_table(self):
        """
        Return the floor models' FastPath stacked (a column each), and each base's column.

        Rebuilt when a model or its ESC gains were; a paper base has no column (None).
        """
        key = [(b.body, b.esc_gains) for b in self.bases]
        if len(key) != len(self._table_key) or any(
                a[0] is not b[0] or a[1] is not b[1] for a, b in zip(key, self._table_key)):
            floor = [b for b in self.bases if hasattr(b.body, 'fast_state')]
            table = FastPath.stack([b.body.constants(b.esc_gains) for b in floor]) \
                if floor else None
            columns, k = [], 0
            for b in self.bases:
                columns.append(k if hasattr(b.body, 'fast_state') else None)
                k += columns[-1] is not None
            self._table, self._table_key = (table, columns), key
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

    def body_states(self):
        """Return each base's BodyState after the last step (physics.body), a list."""
        return [b.body_state() for b in self.bases]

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


class _State:
    """A fast step's state by name (FAST_STATE), arrays with the robot axis last."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)


class _Batch:
    """
    Bases in one fast mode, stepped together: column j of every array is bases[j].

    Each step is the mode's law (physics.contact) on arrays over the robot axis, with each
    base's own constants as columns, so each column gets exactly the floats its base would
    alone. A base whose step fails a check leaves before that step: its state goes back to
    it, and it takes that step on the general path and the rest of the period on its own
    (SimulatedBase.advance). The poses are moved at the end (or on leaving) from each
    step's displacement (core.odometry.pose_steps).
    """

    def __init__(self, mode, table, picks, bases):
        self.law = FAST_STEPS[mode]
        self.bases = bases
        self.c = table if len(picks) == table.h.shape[-1] else table.columns(picks)
        self.s = FloorContact.fast_columns(bases)
        self.pose = np.array([(b.pose.x, b.pose.y, b.pose.yaw) for b in bases]).T
        self.q = np.array([b.q for b in bases]).T            # the wheel angles before
        self.SW = np.zeros((4, len(bases)))
        self.moves = []          # (ux, uy, theta) of each step taken, each (B,)
        self.done = 0

    def run(self, n):
        """Take n steps on every base still in the batch; hand every base its state back."""
        with np.errstate(invalid='ignore', divide='ignore'):
            while self.done < n and self.bases:
                self._step(n)
            if self.bases and self.done:
                self._hand_back(range(len(self.bases)), self._poses())

    def _step(self, n):
        ok, new, move = self.law(ARRAYS, self.c, _State(**self.s))
        if not ok.all():
            keep = ok
            self._leave(np.flatnonzero(~keep).tolist(), n)
            if not keep.any():
                return
            new = {k: v[..., keep] for k, v in new.items()}
            move = tuple(m[keep] for m in move)
        self.s.update(new)
        self.moves.append(move)
        self.SW += new['W']
        self.done += 1

    def _poses(self, columns=slice(None)):
        """Return the poses (3, B) of the bases (columns) after the steps taken."""
        x, y, yaw = self.pose[:, columns]
        if not self.moves:
            return np.array([x, y, yaw])
        ux, uy, theta = (np.array(m)[:, columns] for m in zip(*self.moves))  # (steps, B)
        return np.array(pose_steps(x, y, yaw, ux, uy, theta))

    def _leave(self, out, n):
        """Bases `out` fail this step's checks: back to them, the general step, on alone."""
        if self.done:
            self._hand_back(out, self._poses(out))
        for j in out:
            self.bases[j].step()
            if n - self.done > 1:
                self.bases[j].advance(n - self.done - 1)
        keep = np.ones(len(self.bases), dtype=bool)
        keep[out] = False
        self.bases = [b for b, k in zip(self.bases, keep) if k]
        self.c = self.c.columns(np.flatnonzero(keep))
        self.s = {k: v[..., keep] for k, v in self.s.items()}
        self.pose, self.SW, self.q = self.pose[:, keep], self.SW[:, keep], self.q[:, keep]
        self.moves = [tuple(a[keep] for a in m) for m in self.moves]

    def _hand_back(self, columns, poses):
        """Hand the state after the steps taken back to bases[j] for j in columns."""
        s = self.s
        q = self.q + self.c.h * self.SW
        rows = np.vstack([s['V'], s['W'], s['A'], s['Z'], s['U'], q]).T.copy()
        steps = np.array(self.moves) if self.moves else None          # (steps, 3, B)
        for j, pose in zip(columns, poses.T.tolist()):
            row, base = rows[j], self.bases[j]
            base.body.take(base, self.done, row[:7], row[7:9], row[9:13], row[13:17], pose,
                           row[17:])
            if base.moves is not None and steps is not None:
                base.moves.extend(map(tuple, steps[:, :, j].tolist()))


def _same(a, b):
    """Whether two parameter values are equal (a list and an array.array of it are)."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or hasattr(b, 'typecode'):
        try:
            return list(a) == list(b)
        except TypeError:
            return False
    return a == b and type(a) is type(b)
