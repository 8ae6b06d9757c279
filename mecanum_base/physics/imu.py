"""
The simulated IMU: what a gyroscope and an accelerometer fixed to the body read. Pure numpy.

An IMU sits at imu_link, a fixed pose `imu_pose` [x, y, z, yaw] in base_link, and reads
every `imu_rate` (a whole number of physics steps, k) the mean over those k steps of

- the angular velocity of the body in imu_link: (0, 0, wz), the floor being flat;
- the specific force at its point p, in imu_link: the point's acceleration less gravity,
  so (0, 0, +g) at rest (REP 103, REP 145: z up, gravity read as +g on z).

Its input is each physics step's motion of base_link as the model moved it: the step's
displacement (ux, uy, theta) = (vx, vy, wz) h, in base_link at the start of the step, which
the true pose integrates (the robot axis last: arrays (steps, 3, N)). From it:

- the velocity of the model's reference point c (its centre of mass in rigid_body and
  roller_contact; base_link's origin in paper), v_c = v - wz z x c, and its acceleration as
  the model steps it, in base_link at the end of the step (the frame turns by the last
  step's wz h):  a = (v_c - R(-theta_prev) v_c,prev) / h  (contact.py's accel, the same
  floats up to rounding);
- the angular acceleration alpha = (wz - wz_prev) / h;
- the acceleration of the IMU's point, r = p - c (the lever arm; rigid body kinematics):
      a_p = a + alpha x r + w x (w x r) = a + alpha (-r_y, r_x) - wz^2 (r_x, r_y);
- the specific force f = a_p - g_vec = (a_p,x, a_p,y, +g), turned into imu_link (by -yaw of
  imu_pose), as is the angular velocity.

The mean of wz over a sample is the heading turned over it divided by its time, so the
gyro's z integrates to the true heading exactly (but for its noise).

Errors, per axis, each robot its own (`Readings` of many bases: the robot axis last):

    y = x + b + n,   n ~ N(0, sigma_n^2 / T) white,   b = b0 + sum of N(0, sigma_w^2 T)

sigma_n the noise density (imu_*_noise, per sqrt(Hz)), T = k h the sample interval (a
sample is the mean over T of a white noise of that density), b0 ~ N(0, sigma_b^2) the
turn-on bias drawn at the start (imu_*_bias), sigma_w the bias random walk (imu_*_bias_walk,
per sqrt(s)). The draws come from the base's noise_seed, a stream of its own (the wheel
noise's stream is not touched): the same seed gives the same readings, alone or in a fleet,
however the steps are handed in.

With imu_orientation the IMU also gives its orientation: roll and pitch zero (the floor is
flat), the yaw the true yaw of imu_link at the start plus the integral of its own gyro z
(an IMU's own attitude without a magnetometer: the true yaw with the gyro's errors
integrated), of variance sigma_b^2 t^2 + sigma_n^2 t + sigma_w^2 t^3 / 3 after t.
"""

from dataclasses import dataclass
import math

from mecanum_base.physics.contact import GRAVITY
import numpy as np

NAMES = ('imu_rate', 'imu_pose', 'imu_gyro_noise', 'imu_gyro_bias', 'imu_gyro_bias_walk',
         'imu_accel_noise', 'imu_accel_bias', 'imu_accel_bias_walk', 'imu_orientation')
STREAM = 1  # the IMU's noise: numpy's SeedSequence((noise_seed, STREAM)), the wheels' apart
_AXES = 6   # gyro x, y, z, accel x, y, z


@dataclass(frozen=True)
class ImuConfig:
    """One IMU as configured: from the base's parameters (`of`), the physics step known."""

    sample_steps: int        # physics steps per sample; 0: off
    interval: float          # T = sample_steps h [s]
    position: tuple          # p: x, y in base_link [m]
    yaw: float               # of imu_link in base_link [rad]
    reference: tuple         # c: the model's reference point, x, y in base_link [m]
    noise: tuple             # sigma_n per axis (gyro x y z, accel x y z), per sqrt(Hz)
    bias: tuple              # sigma_b per axis
    bias_walk: tuple         # sigma_w per axis, per sqrt(s)
    orientation: bool
    seed: int

    @classmethod
    def of(cls, p, h):
        """Build from a base's parameters {schema name: value} and the physics step h."""
        rate = p['imu_rate']
        k = 0 if rate <= 0.0 else max(1, int(round(1.0 / (h * rate))))
        x, y, _, yaw = (float(v) for v in p['imu_pose'])
        ref = (0.0, 0.0) if p['dynamics_model'] == 'paper' else tuple(
            float(v) for v in p['center_of_mass'][:2])

        def axes(name):
            return (float(p['imu_gyro_' + name]),) * 3 + (float(p['imu_accel_' + name]),) * 3
        return cls(k, k * h, (x, y), yaw, ref, axes('noise'), axes('bias'),
                   axes('bias_walk'), bool(p['imu_orientation']), int(p['noise_seed']))

    def variances(self):
        """Return each axis's variance of one sample about the truth at the start (6,)."""
        if not self.sample_steps:
            return np.zeros(_AXES)
        return np.square(self.noise) / self.interval + np.square(self.bias)


def covariances(p, h):
    """
    Return (angular velocity, linear acceleration) covariances of a base's IMU, 9 each.

    Diagonal, row-major: each axis's white noise over a sample and its turn-on bias
    (ImuConfig.variances): what one reading's error is known to be, the bias unknown.
    """
    v = ImuConfig.of(p, h).variances()
    return (np.diag(v[:3]).ravel().tolist(), np.diag(v[3:]).ravel().tolist())


@dataclass(frozen=True)
class Readings:
    """The samples taken over some steps, one row each (of any base), in time order."""

    robot: np.ndarray                 # (k,) int: the base's index
    time: np.ndarray                  # (k,) the end of the sample's interval [s]
    angular_velocity: np.ndarray      # (k, 3) in imu_link [rad/s]
    linear_acceleration: np.ndarray   # (k, 3) specific force in imu_link [m/s^2]
    yaw: np.ndarray                   # (k,) orientation's yaw [rad]; NaN: none given
    yaw_variance: np.ndarray          # (k,) its variance [rad^2]

    FIELDS = 10  # floats per row in `rows`

    @classmethod
    def none(cls):
        """Return no readings."""
        e = np.zeros(0)
        return cls(np.zeros(0, dtype=int), e, np.zeros((0, 3)), np.zeros((0, 3)), e, e)

    def __len__(self):
        return len(self.time)

    def rows(self):
        """Return the readings as one float64 array (k, FIELDS): their bytes travel."""
        return np.column_stack((self.robot, self.time, self.angular_velocity,
                                self.linear_acceleration, self.yaw, self.yaw_variance))

    @classmethod
    def from_rows(cls, rows):
        """Return the readings of `rows` (as rows() gives them)."""
        rows = np.asarray(rows, dtype=float).reshape(-1, cls.FIELDS)
        return cls(rows[:, 0].astype(int), rows[:, 1], rows[:, 2:5], rows[:, 5:8],
                   rows[:, 8], rows[:, 9])

    @classmethod
    def join(cls, parts):
        """Return the readings of several in one, in time order (each base's stays in order)."""
        parts = [r for r in parts if len(r)]
        if len(parts) <= 1:
            return parts[0] if parts else cls.none()
        joined = [np.concatenate(a) for a in zip(*(
            (r.robot, r.time, r.angular_velocity, r.linear_acceleration, r.yaw,
             r.yaw_variance) for r in parts))]
        order = np.argsort(joined[1], kind='stable')
        return cls(*(a[order] for a in joined))

    def of_robot(self, i):
        """Return the readings of base i."""
        keep = self.robot == i
        return Readings(*(a[keep] for a in (self.robot, self.time, self.angular_velocity,
                                            self.linear_acceleration, self.yaw,
                                            self.yaw_variance)))


class Imu:
    """
    The IMUs of N bases on one clock, stepped together: arrays with the robot axis last.

    add() a base (its parameters, its motion and yaw now), configure() it anew, take() the
    steps of all: the readings of the samples they complete. Each base's state is a column
    of the arrays below; its noise comes from a generator of its own.
    """

    def __init__(self, h):
        self.h = h
        self.params, self.configs, self._rngs = [], [], []
        z = np.zeros
        self.move = z((3, 0))        # each base's last step (ux, uy, theta)
        self.phase = z(0, dtype=int)  # steps into the sample in progress
        self.sums = z((3, 0))        # theta, f_x, f_y summed over those
        self.unit_bias = z((_AXES, 0))  # the turn-on bias b0 = sigma_b * this
        self.walk = z((_AXES, 0))    # the bias's walk since the start
        self.yaw = z(0)              # the orientation: the start's yaw + the gyro's z, summed
        self.age = z(0)              # time since the start [s]
        self._build()

    def __len__(self):
        return len(self.configs)

    def add(self, p, twist=(0.0, 0.0, 0.0), yaw=0.0):
        """Add a base: its parameters, its base_link twist and true yaw now."""
        config = ImuConfig.of(p, self.h)
        self.params.append(dict(p))
        self.configs.append(config)
        self._rngs.append(None)
        col = np.asarray(twist, dtype=float)[:, None] * self.h
        self.move = np.hstack((self.move, col))
        self.phase = np.append(self.phase, 0)
        self.sums = np.hstack((self.sums, np.zeros((3, 1))))
        self.unit_bias = np.hstack((self.unit_bias, np.zeros((_AXES, 1))))
        self.walk = np.hstack((self.walk, np.zeros((_AXES, 1))))
        self.yaw = np.append(self.yaw, float(yaw) + config.yaw)
        self.age = np.append(self.age, 0.0)
        self._start_noise(len(self.configs) - 1)
        self._built = False  # laid out when next read: adding N bases is O(N), not O(N^2)

    def on(self):
        """Whether any of the IMUs reads (an imu_rate above 0)."""
        self._laid_out()
        return bool(self._k.any())

    def hold(self, twists):
        """Take the bases' motion now (base_link twists, (3, N)): the step before the next."""
        self.move = np.asarray(twists, dtype=float) * self.h

    def configure(self, i, p, h=None):
        """
        Give base i new parameters (and the fleet a new physics step h).

        A new noise_seed starts its noise again; a new sample interval starts a sample;
        the bias drawn and its walk carry on otherwise (scaled by a new imu_*_bias).
        """
        if h is not None and h != self.h:
            self.move *= h / self.h  # the same twist over the new step
            self.h = h
            for j, q in enumerate(self.params):
                self._set(j, ImuConfig.of(q, h))
        self.params[i] = dict(p)
        self._set(i, ImuConfig.of(p, self.h))
        self._build()

    def _set(self, i, config):
        old, self.configs[i] = self.configs[i], config
        if config.seed != old.seed:
            self._start_noise(i)
        if (config.sample_steps, config.interval) != (old.sample_steps, old.interval):
            self.phase[i], self.sums[:, i] = 0, 0.0
        self.yaw[i] += config.yaw - old.yaw

    def _start_noise(self, i):
        """Start base i's errors from its seed: the turn-on bias drawn, no walk yet."""
        rng = self._rngs[i] = np.random.default_rng((self.configs[i].seed, STREAM))
        self.unit_bias[:, i] = rng.standard_normal(_AXES)
        self.walk[:, i] = 0.0

    def _laid_out(self):
        """Lay the configurations out (`_build`) if a base was added since."""
        if not self._built:
            self._build()

    def _build(self):
        """Lay the configurations out as arrays over the robot axis."""
        self._built = True
        cfg = self.configs

        def cols(name, rows):
            return np.array([getattr(c, name) for c in cfg], dtype=float).reshape(
                len(cfg), rows).T.copy()
        self._k = np.array([c.sample_steps for c in cfg], dtype=int)
        self._ref = cols('reference', 2)
        self._arm = cols('position', 2) - self._ref
        yaw = np.array([c.yaw for c in cfg], dtype=float)
        self._cos, self._sin = np.cos(yaw), np.sin(yaw)
        self._noise, self._bias, self._bias_walk = (
            cols(n, _AXES) for n in ('noise', 'bias', 'bias_walk'))
        self._given = np.array([c.orientation for c in cfg], dtype=bool)

    def take(self, t0, moves):
        """
        Take the steps of every base since t0 [s]: moves (steps, 3, N), in step order.

        Returns the Readings of the samples completed in them.
        """
        self._laid_out()
        moves = np.asarray(moves, dtype=float)
        n = moves.shape[0]
        if n == 0 or not self._k.any():
            if n:
                self.move = moves[-1].copy()
            return Readings.none()
        theta, fx, fy = self._specific_force(moves)
        self.move = moves[-1].copy()
        on = self._k > 0
        groups = {}
        for j in np.flatnonzero(on).tolist():
            groups.setdefault((int(self._k[j]), int(self.phase[j])), []).append(j)
        every = len(groups) == 1 and on.all()
        out = []
        for (k, phase), cols in groups.items():
            pick = slice(None) if every else cols
            out.append(self._sample(t0, k, phase, np.array(cols), pick, theta[:, pick],
                                    fx[:, pick], fy[:, pick]))
        return Readings.join(out)

    def _specific_force(self, moves):
        """
        Per step and base: the turn theta and the specific force (f_x, f_y) in imu_link.

        moves (n, 3, N): each step's (ux, uy, theta), self.move the step before the first.
        Returns theta, f_x, f_y, each (n, N).
        """
        h = self.h
        prev = np.concatenate((self.move[None], moves[:-1]))          # the step before each
        cx, cy = self._ref
        rx, ry = self._arm                                            # the lever arm r
        w, wp = moves[:, 2] / h, prev[:, 2] / h                       # (n, N)
        # the reference point's velocity, v_c = v + wz z x c = (vx - wz c_y, vy + wz c_x)
        vcx, vcy = moves[:, 0] / h - w * cy, moves[:, 1] / h + w * cx
        pcx, pcy = prev[:, 0] / h - wp * cy, prev[:, 1] / h + wp * cx
        c, s = np.cos(prev[:, 2]), np.sin(prev[:, 2])
        ax = (vcx - (c * pcx + s * pcy)) / h                          # a = (v_c - R v_c,-)/h
        ay = (vcy - (c * pcy - s * pcx)) / h
        alpha = (w - wp) / h
        w2 = w * w
        apx = ax - alpha * ry - w2 * rx                               # a + alpha x r
        apy = ay + alpha * rx - w2 * ry                               # + w x (w x r)
        ci, si = self._cos, self._sin
        return moves[:, 2], ci * apx + si * apy, ci * apy - si * apx

    def _sample(self, t0, k, phase, cols, pick, theta, fx, fy):
        """Return the Readings of the bases `cols` (one sample interval k and phase)."""
        n = theta.shape[0]
        values = np.stack((theta, fx, fy), axis=1)                    # (n, 3, G)
        sums, ends, self.sums[:, pick] = _sample_sums(self.sums[:, pick], values, k, phase)
        self.phase[pick] = (phase + n) % k
        m = len(ends)
        if not m:
            return Readings.none()
        T = k * self.h
        G = len(cols)
        # errors: per base its own draws, (m, 12) each: the walk's increments, the noise
        rngs = self._rngs
        draws = np.stack([rngs[j].standard_normal((m, 2 * _AXES)) for j in cols.tolist()],
                         axis=2)
        walk = _running(self.walk[:, pick], self._bias_walk[:, pick] * math.sqrt(T)
                        * draws[:, :_AXES])                          # (m, 6, G)
        self.walk[:, pick] = walk[-1]
        read = self._bias[:, pick] * self.unit_bias[:, pick] + walk
        read += self._noise[:, pick] / math.sqrt(T) * draws[:, _AXES:]
        read[:, 2] += sums[:, 0] / T                                  # the mean wz
        read[:, 3] += sums[:, 1] / k                                  # the mean f_x, f_y
        read[:, 4] += sums[:, 2] / k
        read[:, 5] += GRAVITY
        # the orientation: the start's yaw plus the integral of the gyro's z
        yaws = _running(self.yaw[pick], read[:, 2] * T)               # (m, G)
        age = _running(self.age[pick], np.full((m, G), T))
        self.yaw[pick], self.age[pick] = yaws[-1], age[-1]
        given = self._given[pick]
        if given.any():
            var = (self._bias[2, pick] * age) ** 2 + self._noise[2, pick] ** 2 * age \
                + self._bias_walk[2, pick] ** 2 * age ** 3 / 3
            yaws = np.where(given, _wrap(yaws), np.nan).ravel()
            var = np.where(given, var, np.nan).ravel()
        else:
            yaws = var = np.full(m * G, np.nan)
        times = t0 + (ends + 1) * self.h                              # (m,)
        return Readings(np.tile(cols, m), np.repeat(times, G),
                        read[:, :3].transpose(0, 2, 1).reshape(-1, 3),
                        read[:, 3:].transpose(0, 2, 1).reshape(-1, 3), yaws, var)


def _sample_sums(carry, values, k, phase):
    """
    Sum the steps' values into samples of k steps, each in step order: (sums, ends, rest).

    carry (3, G): the sums of the sample in progress (phase steps into it); values
    (n, 3, G). Returns the completed samples' sums (m, 3, G), the index of the step ending
    each (m,), and the sums of the sample left in progress. Each sum is
    ((carry + v_a) + v_b) + ...: the floats of adding step by step, however the steps come.
    """
    n = len(values)
    first = k - phase - 1                                 # the step ending the current one
    if first >= n:                                        # it does not end here
        return np.zeros((0,) + carry.shape), np.zeros(0, dtype=int), \
            _in_order(np.concatenate((carry[None], values)))
    head = _in_order(np.concatenate((carry[None], values[:first + 1])))
    m = (n - first - 1) // k                              # whole samples after it
    body = values[first + 1:first + 1 + m * k].reshape((m, k) + carry.shape)
    sums = np.concatenate((head[None], _in_order(body, axis=1)))
    tail = values[first + 1 + m * k:]
    rest = _in_order(tail) if len(tail) else np.zeros_like(carry)
    return sums, first + k * np.arange(m + 1), rest


def _in_order(a, axis=0):
    """Sum a along axis 0 or 1 in order: a[0] + a[1] + ... (numpy may sum pairwise)."""
    if axis:
        out = a[:, 0].copy()
        for j in range(1, a.shape[1]):
            out += a[:, j]
        return out
    out = a[0].copy()
    for term in a[1:]:
        out += term
    return out


def _running(start, steps):
    """Return start + steps[0], (start + steps[0]) + steps[1], ...: a running sum, in order."""
    return np.add.accumulate(np.concatenate((start[None], steps)), axis=0)[1:]


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi
