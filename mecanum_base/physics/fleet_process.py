"""
A Fleet stepped in a process of its own, a few feedback periods ahead of the node's publishing.

mecanum_sim as fast as it can (real_time_factor 0, owning /clock) spends each feedback
period on the physics and on publishing its feedback, and rclpy's publish holds Python's
GIL: in one process the two cannot overlap. FleetProcess moves the fleet into a worker
process (multiprocessing, spawned: a fresh interpreter with numpy and this package, no
rclpy, no DDS) that steps it in batches of `batch` feedback periods and sends each period's
outputs back as float64 bytes, while the node publishes the last batch: on two cores the
node then runs at the slower of the two rather than at their sum (bench/sim.py).

What the node sees is what the fleet would give in its own process, bit for bit (the floats
travel as their bytes): the time, each base's feedback, true pose and twist, per period.
The worker computes a batch per credit, and starts with `ahead` of them; the node grants one
as it starts taking each batch, so the worker is at most `ahead` batches past the one the
node takes. What the node asks (a setpoint, a stop, new parameter values) goes with the next
credit and takes effect as that credit's batch starts: asked while the node takes batch j,
from batch j + 1 + ahead on, at most (ahead + 1) * batch periods after the period taken
(64 with the defaults), whatever the two processes' speeds. take_back() ends the worker and
returns the Fleet as the worker left it, after the periods already sent, which the node
still takes (queued).

The worker ends by itself when the node's end of the pipe closes (the node exited or was
killed) and ignores SIGINT (the node's Ctrl-C ends both: the node, then the worker on EOF).
"""

import collections
import multiprocessing
import pickle
import signal
import traceback

from mecanum_base.physics.fleet import Counts, Feedback, FleetInterface
from mecanum_base.physics.imu import Readings
import numpy as np

_ROWS, _FLEET, _ERROR = b'R', b'F', b'E'  # what the worker sends, its first byte
PER_ROBOT = 4 + 4 + 4 + 3 + 3  # q, qd, u, pose (x, y, yaw), twist (vx, vy, wz)
_ALIVE_CHECK = 1.0  # how often a wait for the worker looks whether it still lives [s]


def period_row(fleet):
    """
    Return the fleet's outputs of one period as one row of floats.

    The time, then every base's positions, every base's velocities, efforts, true poses,
    twists: the floats of Fleet.feedback, poses and twists, in their order.
    """
    columns = [[], [], [], [], []]
    for base in fleet.bases:
        pose = base.pose
        for column, values in zip(columns, base.feedback()):
            column += values.tolist()
        columns[3] += (pose.x, pose.y, pose.yaw)
        columns[4] += base.twist.tolist()
    return [fleet.time] + columns[0] + columns[1] + columns[2] + columns[3] + columns[4]


def counts_row(fleet):
    """
    Return the counts and slip peaks (taken: reset) of every base as one float64 row.

    Then the IMU readings since the last (taken), Readings.rows() flattened.
    """
    c = fleet.counts()
    return np.concatenate((c.saturated_steps, c.slip_steps.ravel(),
                           fleet.take_slip_peaks().ravel(), [fleet.h, fleet.period_steps],
                           fleet.take_imu().rows().ravel()))


def _serve(conn, fleet, batch, ahead):
    """
    Step the fleet in the worker: one batch of `batch` periods per credit, each sent when done.

    What the node asks comes with a credit, and is applied as that credit's batch starts:
    the first `ahead` batches are free of any, so what comes with the credit the node grants
    as it takes batch j takes effect from batch j + ahead on, however the two processes run.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends us by closing its end
    credits = collections.deque([()] * ahead)  # the asks of each credit not yet used
    try:
        while True:
            while not credits or conn.poll():
                what, ops = conn.recv()
                if what == 'return':
                    for asked in list(credits) + [ops]:
                        _apply(fleet, asked)
                    conn.send_bytes(_FLEET + pickle.dumps(fleet))
                    return
                credits.append(ops)
            _apply(fleet, credits.popleft())
            rows = []
            for _ in range(batch):
                fleet.advance()
                rows += period_row(fleet)
            rows = np.concatenate((rows, counts_row(fleet)))
            conn.send_bytes(_ROWS + rows.tobytes())
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the node is gone
    except Exception:  # noqa: BLE001 - the node raises it with the worker's traceback
        try:
            conn.send_bytes(_ERROR + traceback.format_exc().encode())
        except OSError:
            pass


def _apply(fleet, ops):
    """Apply what the node asked: ('setpoint', i, w) and ('configure', i, {name: value})."""
    for name, i, value in ops:
        if name == 'setpoint':
            fleet.set_setpoint(i, value)
        else:
            fleet.configure(i, **value)


class WorkerError(RuntimeError):
    """The worker process failed: its traceback, or that it died."""


class FleetProcess(FleetInterface):
    """A Fleet in a worker process: the node's view of it, one period at a time."""

    separate = True

    def __init__(self, fleet, batch=16, ahead=3):
        """Move `fleet` into a new worker process (it is pickled: this one no longer steps)."""
        self.n = len(fleet)
        self.batch = batch
        self._row = 1 + PER_ROBOT * self.n
        self._h, self._period_steps = fleet.h, fleet.period_steps
        c = fleet.counts()
        self._saturated, self._slip = c.saturated_steps.copy(), c.slip_steps.copy()
        self._peaks = np.zeros((self.n, 4))
        self._time = fleet.time
        # the period taken (none before the first advance: fleet.feedback() here would draw
        # its noise, which the worker's first period draws)
        self._feedback = self._poses = self._twists = None
        self._imu_rows = np.zeros((0, Readings.FIELDS))  # the IMU readings of the batch
        self._imu_times = np.zeros(0)  # their times
        self._imu_next = 0           # the first of them not yet taken
        self._imu_taken = []         # those of the periods taken, for take_imu
        self._rows = None    # the batch being taken, (batch, row)
        self._k = batch      # the next row of it
        self._queue = []     # batches received, not yet taken
        self._ops = {}       # what the node asked since the last credit, by (name, base)
        self._returning = False
        context = multiprocessing.get_context('spawn')
        self._conn, child = context.Pipe(duplex=True)
        self._process = context.Process(target=_serve, args=(child, fleet, batch, ahead),
                                        name='mecanum_sim physics', daemon=True)
        self._process.start()
        child.close()

    def __len__(self):
        """Return the number of bases."""
        return self.n

    # What the node asks ------------------------------------------------------------------

    def set_setpoint(self, i, w):
        """Command base i's ESCs [rad/s]: sent with the next credit, the last one wins."""
        self._ops['setpoint', i] = [float(x) for x in w]

    def configure(self, i, **params):
        """
        Give base i new parameter values (sent with the next credit, merged till then).

        Returns the names given: which of them change a value, the worker finds.
        """
        self._ops.setdefault(('configure', i), {}).update(params)
        return sorted(params)

    # Time and outputs --------------------------------------------------------------------

    @property
    def time(self):
        """Return the simulated time of the period last taken [s]."""
        return self._time

    @property
    def h(self):
        """Return the physics step [s], as the last batch had it."""
        return self._h

    @property
    def period_steps(self):
        """Return the physics steps in one feedback period, as the last batch had it."""
        return self._period_steps

    def advance(self):
        """Take the next period the worker computed (waiting for it if need be)."""
        if self._k == self.batch:
            if not self._queue:
                if self._returning:
                    raise WorkerError('take_back: no periods left to take')
                self._receive()
            self._take(self._queue.pop(0))
        row = self._rows[self._k]
        self._k += 1
        self._time = float(row[0])
        n = self.n
        self._feedback = Feedback(*(row[1 + 4 * n * j:1 + 4 * n * (j + 1)].reshape(n, 4)
                                    for j in range(3)))
        self._poses = row[1 + 12 * n:1 + 15 * n].reshape(n, 3)
        self._twists = row[1 + 15 * n:1 + 18 * n].reshape(n, 3)
        # the batch's IMU readings up to this period's end (within half a step: rounding)
        until = int(np.searchsorted(self._imu_times, self._time + 0.5 * self._h, 'right'))
        if until > self._imu_next:
            self._imu_taken.append(Readings.from_rows(self._imu_rows[self._imu_next:until]))
            self._imu_next = until

    def queued(self):
        """Return how many periods have come from the worker and are not taken yet."""
        return (self.batch - self._k) + self.batch * len(self._queue)

    def feedback(self):
        """Return the taken period's encoder reports, as Fleet.feedback."""
        return self._feedback

    def poses(self):
        """Return the taken period's true poses, (N, 3), as Fleet.poses."""
        return self._poses

    def twists(self):
        """Return the taken period's true twists, (N, 3), as Fleet.twists."""
        return self._twists

    def take_imu(self):
        """Return the IMU readings of the periods taken since the last call, as Fleet.take_imu."""
        taken, self._imu_taken = self._imu_taken, []
        return Readings.join(taken)

    def counts(self):
        """Return the counts as of the last batch received, as Fleet.counts."""
        return Counts(self._saturated.copy(), self._slip.copy())

    def take_slip_peaks(self):
        """Return each contact's largest |slip speed| since the last call [m/s], (N, 4)."""
        peaks, self._peaks = self._peaks, np.zeros((self.n, 4))
        return peaks

    # The worker --------------------------------------------------------------------------

    def take_back(self):
        """
        End the worker; return the Fleet as it left it.

        The periods it sent before are queued here, still to be taken (advance, queued):
        the Fleet's time is the last of them.
        """
        self._send('return')  # with what was asked since the last credit
        self._returning = True
        while True:
            tag, payload = self._recv()
            if tag == _FLEET:
                break
            self._queue.append(payload)
        self._process.join(5.0)
        self._conn.close()
        return pickle.loads(payload)

    def close(self):
        """End the worker, its fleet with it: it ends when its end of the pipe closes."""
        self._conn.close()
        self._process.join(5.0)
        if self._process.is_alive():  # stuck: not to outlive the node
            self._process.kill()
            self._process.join()

    def _send(self, what):
        ops = [(name, i, value) for (name, i), value in self._ops.items()]
        self._ops = {}
        try:
            self._conn.send((what, ops))
        except OSError as e:  # found dead while sending: the same end as while receiving
            self._process.join(1.0)
            raise WorkerError('the physics process died (exit code %s; %s)'
                              % (self._process.exitcode, e.strerror or e)) from None

    def _receive(self):
        """Wait for the next batch; grant one more."""
        tag, payload = self._recv()
        self._queue.append(payload)
        self._send('credit')

    def _recv(self):
        try:
            # A worker that dies before it took its end of the pipe leaves no EOF here.
            while not self._conn.poll(_ALIVE_CHECK):
                if not self._process.is_alive():
                    raise EOFError
            data = self._conn.recv_bytes()
        except (EOFError, OSError):
            self._process.join(1.0)  # its exit code, once reaped (None before)
            raise WorkerError('the physics process died (exit code %s)'
                              % self._process.exitcode) from None
        tag, payload = data[:1], data[1:]
        if tag == _ERROR:
            raise WorkerError('the physics process failed:\n' + payload.decode())
        return tag, payload

    def _take(self, payload):
        """Start taking a batch: its rows, and the counts after it."""
        n, rows = self.n, np.frombuffer(payload, dtype=float)
        self._rows = rows[:self.batch * self._row].reshape(self.batch, self._row)
        tail = rows[self.batch * self._row:]
        self._saturated = tail[:n].astype(int)
        self._slip = tail[n:5 * n].reshape(n, 4).astype(int)
        np.maximum(self._peaks, tail[5 * n:9 * n].reshape(n, 4), out=self._peaks)
        self._h, self._period_steps = float(tail[9 * n]), int(tail[9 * n + 1])
        self._imu_rows = tail[9 * n + 2:].reshape(-1, Readings.FIELDS)
        self._imu_times, self._imu_next = self._imu_rows[:, 1], 0
        self._k = 0
