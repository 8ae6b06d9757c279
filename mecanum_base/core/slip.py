"""
Slip seen from an IMU: the wheels' motion against the IMU's. Pure Python, no ROS.

A base whose four wheels slide together stays kinematically consistent: its wheel speeds
alone cannot see the slide (the slip residual, kinematics.slip, sees one wheel's). An IMU
on the body measures what the body did: its gyro the yaw rate, its accelerometer the
acceleration (the specific force; in the plane, with the floor level, the inertial
acceleration). SlipDetector compares the two, one wheel feedback interval at a time, times
passed in (the messages' stamps, ns):

- Yaw: the gyro's integral over the interval against the wheels' rotation (the interval's
  displacement): e_yaw = (gyro - bias) - wheels [rad/s].
- Translation: the velocity the IMU's point gained over the interval, inertial, in
  base_link axes (the accelerometer's integral: each reading the mean over the period
  before its stamp, as physics/imu.py's) against what the wheels say it gained: dv +
  w_g z x v dt (the body's axes turn under v at the gyro's rate w_g) + the lever arm of the
  IMU's offset p, dw z x p - w_g w p dt. Their difference, summed over the intervals with
  the body's turn (e taken at each interval's middle), is the slide: d = the wheels'
  velocity minus the body's [m/s], in base_link.
- The wheels' own residual (kinematics.slip, rad/s): one wheel slipping against the others.

Each is weighed against its own scatter, learned while the wheels and the IMU agree (and
the biases of the gyro and the accelerometer with it): per interval, e has scatter
sigma_e; d, which forgets what disagreed over LEAK while they agree (a bias left over, a
velocity error of the IMU's own), sigma_e / sqrt(1 - exp(-2 dt / LEAK)). A sample read
at another point of its period tau (an instantaneous one, the two clocks' offset) shifts
the velocity compared by up to da tau, da the change of acceleration across the compared
span, and the yaw by dw tau; that is allowed beside the scatter. A slip starts when a
disagreement is beyond ON sigmas (after WARM seconds of learning); it lasts until the
interval's disagreements have been within OFF sigmas for END seconds (a base sliding
freely has the friction's acceleration the wheels do not have, so a slide that goes on is
never quiet); then the wheels have the floor again, and d is zero. While it lasts, the
pose takes the gyro's rotation and the body's displacement: its velocity, the wheels' less
d, integrated over the interval by trapezoids, in place of the wheels' (`imu` and
`wheels` return that correction of the pose); the twist the gyro's yaw rate and the
wheels' velocity less d (`twist`). SlipCovariance grows the odometry's covariances with
what was detected.

What it cannot see: a base held against an obstacle while its wheels turn at a constant
speed (no acceleration either way after the onset: the slide ends for the detector); and a
slide slower than the threshold (ON sigma_d of a velocity, ON sigma of a yaw rate).

Frames: base_link (REP 103); the IMU's axes turned by imu_pose's yaw from base_link's, its
origin at imu_pose's (x, y). Without IMU samples (none yet, or none for the timeout) each
interval is judged by the wheels' residual alone, at once.
"""

from collections import deque
from dataclasses import dataclass
import math

from mecanum_base.core.odometry import se2_exp

ON = 5.0     # sigmas beyond which a disagreement is a slip (Gaussian: 6e-7 a sample)
OFF = 3.0    # sigmas within which an interval is quiet
END = 0.03   # s of quiet intervals that end a slip (a regrip's snap is over)
LEAK = 0.1   # s over which the velocity disagreement is forgotten while they agree
LEARN = 10.0  # s over which biases and scatter are learned (a running mean at first)
WARM = 0.5   # s of learning (agreement) before a slip can be said
TINY = 1e-9  # the smallest scatter taken (rounding: a noiseless feed)


@dataclass
class ImuSample:
    """One IMU reading: stamp (ns), gyro z [rad/s], specific force x, y [m/s^2], IMU axes."""

    stamp_ns: int = 0
    gyro_z: float = 0.0
    accel_x: float = 0.0
    accel_y: float = 0.0


@dataclass
class Motion:
    """
    One wheel feedback interval, judged: what the floor estimate reads.

    accel (a_x, a_y, alpha): base_link's acceleration, inertial, in base_link axes, measured
    by the IMU (imu True) or, without one, the wheels'; wheel_accel the wheels'; yaw_rate
    the gyro's (bias removed; the wheels' without an IMU) [rad/s]; accel_std
    one interval's scatter of the IMU's against the wheels' [m/s^2] (0 without an IMU);
    slipping: within a slip (from its onset to its end); sliding: the disagreement beyond
    ON sigmas in this interval itself; slip_velocity d [m/s] and yaw_rate_error (gyro -
    wheels) [rad/s] as detected; sigma_slide and sigma_yaw_rate the scatter they are weighed
    against (sigma_d [m/s], the gyro's against the wheels' [rad/s]; 0 without an IMU);
    residual the wheels' slip residual [rad/s].
    """

    t_ns: int
    dt: float
    accel: tuple
    wheel_accel: tuple
    yaw_rate: float
    accel_std: float
    slipping: bool
    onset: bool
    imu: bool
    sliding: bool = False
    slip_velocity: tuple = (0.0, 0.0)
    yaw_rate_error: float = 0.0
    sigma_slide: float = 0.0
    sigma_yaw_rate: float = 0.0
    residual: float = 0.0


class _Learned:
    """A mean and a mean square, learned over LEARN seconds (a running mean at first)."""

    __slots__ = ('mean', 'square', 'n')

    def __init__(self):
        self.mean = self.square = 0.0
        self.n = 0

    def add(self, x, dt):
        self.n += 1
        k = max(1.0 / self.n, dt / LEARN)
        self.mean += (x - self.mean) * k
        self.square += (x * x - self.square) * k


class SlipDetector:
    """
    Compare the wheels' motion with an IMU's, interval by interval (see the module).

    `wheels(t_ns, twist, displacement, residual)` after each wheel interval (its end stamp,
    the wheels' twist at its end, their displacement (ux, uy, dyaw) over it as the pose
    integrates it, the slip residual), `imu(sample)` per IMU
    sample; both return the correction (dx, dy, dyaw) to add to the pose (base_link, at
    the pose's heading) for the intervals they judged, or None. `motions` lists those
    intervals (Motion), `slipping` and `slip` (|d| plus the yaw error at the wheels' arm,
    m/s) say the newest. Configured by `configure`.
    """

    def __init__(self, kinematics, timeout_ns, imu=False, imu_pose=(0.0, 0.0, 0.0, 0.0)):
        self._imu_pose = None
        self.configure(kinematics, timeout_ns, imu, imu_pose)

    def configure(self, kinematics, timeout_ns, imu=False, imu_pose=(0.0, 0.0, 0.0, 0.0)):
        """
        Take the kinematics, the IMU's timeout (ns), whether one is expected, and its pose.

        From the kinematics: the wheels' arm k = a + b (a yaw rate error at the contacts, as
        a speed, in `slip`) and wheel_radius (the residual as a rim speed). imu: intervals
        wait for the IMU's samples (up to the timeout; without, each is judged at once by
        the wheels alone). imu_pose: [x, y, z, yaw] in base_link; a new one forgets what
        was learned.
        """
        x, y, _, yaw = (float(v) for v in imu_pose)
        pose = (x, y, math.cos(yaw), math.sin(yaw))
        self.arm, self.radius = kinematics.k, kinematics.wheel_radius
        self.timeout_ns = int(timeout_ns)
        self.expect_imu = bool(imu)
        if pose != self._imu_pose:
            self._imu_pose = pose
            self.forget()

    def forget(self):
        """Forget what was learned (biases, scatter) and the timeline."""
        self.bias = [_Learned(), _Learned(), _Learned()]     # accel x, y, gyro
        self.scatter = [_Learned(), _Learned(), _Learned()]  # e, yaw rate, residual
        self.learned_s = 0.0
        self.restart()

    def restart(self):
        """Start a new timeline (the clock went back): what was learned stays."""
        self._imu = deque(maxlen=256)      # (t, Fx, Fy, G, ax, ay, g): base_link axes
        self._pending = deque(maxlen=128)  # wheel intervals waiting for the IMU
        self._last = None                  # (t, twist) of the last wheel sample
        self.tau = 0.0                     # the IMU's sample period [s]
        self.d = [0.0, 0.0]                # the IMU point's slide [m/s]
        self.base_slip = (0.0, 0.0)        # base_link's, while slipping
        self._slide_was = (0.0, 0.0)       # base_link's slide at the last interval's end
        self._a_slow = [0.0, 0.0]          # the wheels' acceleration over LEAK
        self._a_last = [0.0, 0.0]
        self._quiet = 0.0
        self.slipping = False
        self.slip = 0.0
        self.yaw_rate_error = 0.0
        self.gyro = None                   # the newest gyro rate, bias removed [rad/s]
        self.motions = []

    # The IMU ---------------------------------------------------------------------------

    @property
    def imu_newest_ns(self):
        """Stamp of the newest IMU sample taken (ns), or None."""
        return self._imu[-1][0] if self._imu else None

    def imu(self, sample):
        """Take one IMU sample; return the pose correction of the intervals judged, or None."""
        t = sample.stamp_ns
        _, _, c, s = self._imu_pose
        ax = c * sample.accel_x - s * sample.accel_y
        ay = s * sample.accel_x + c * sample.accel_y
        g = sample.gyro_z
        h = self._imu
        self.gyro = g - self.bias[2].mean
        if h and t > h[-1][0] and t - h[-1][0] <= self.timeout_ns:
            t0, fx, fy, fg, ax0, ay0, g0 = h[-1]
            dt = (t - t0) * 1e-9
            self.tau = dt
            h.append((t, fx + dt * ax, fy + dt * ay, fg + dt * g, ax, ay, g))
        elif h and h[-1][0] - self.timeout_ns <= t <= h[-1][0]:
            return None  # not newer: already past
        else:  # the first, after a gap, or the clock went back: a new record
            h.clear()
            h.append((t, 0.0, 0.0, 0.0, ax, ay, g))
        self.motions = []
        return self._judge()

    def _at(self, t):
        """Return the IMU's integrals (Fx, Fy, G) and its gyro rate at t, or None."""
        h = self._imu
        if not h or t < h[0][0] or t > h[-1][0]:
            return None
        i = len(h) - 1
        while i > 0 and h[i - 1][0] > t:
            i -= 1
        b = h[i]
        if i == 0 or b[0] == t:
            return b[1], b[2], b[3], b[6]
        a = h[i - 1]
        u = (t - a[0]) * 1e-9
        f = (t - a[0]) / (b[0] - a[0])
        # within b's period its mean is read throughout; the rate between the two readings
        return a[1] + u * b[4], a[2] + u * b[5], a[3] + u * b[6], a[6] + f * (b[6] - a[6])

    # The wheels ------------------------------------------------------------------------

    def wheels(self, t_ns, twist, displacement, residual):
        """Take one wheel interval ending at t_ns; return the pose correction, or None."""
        last, self._last = self._last, (t_ns, tuple(twist))
        self.motions = []
        if last is None or t_ns <= last[0]:
            return None
        self._pending.append((last[0], t_ns, last[1], self._last[1], displacement, residual))
        return self._judge()

    def _judge(self):
        """Judge the waiting intervals the IMU covers (or, without it, the wheels alone)."""
        p, h = self._pending, self._imu
        out = None
        while p:
            t0, t1 = p[0][0], p[0][1]
            newest = h[-1][0] if h else None
            if newest is not None and t1 <= newest:
                ends = self._at(t0), self._at(t1)
            elif not self.expect_imu or self._last[0] - (
                    t1 if newest is None else newest) > self.timeout_ns:
                ends = None  # no IMU (none expected, or none for the timeout): the wheels
            else:
                break  # the IMU has not reached it yet
            c = self._interval(*p.popleft(), ends)
            if c is not None:
                out = c if out is None else (out[0] + c[0], out[1] + c[1], out[2] + c[2])
        return out

    def _interval(self, t0, t1, v0, v1, displacement, residual, ends):
        """Judge one interval (ends: the IMU's integrals at its ends, or None)."""
        dt = (t1 - t0) * 1e-9
        dyaw = displacement[2]
        vx0, vy0, w0 = v0
        vx1, vy1, w1 = v1
        wm, vxm, vym, dw = 0.5 * (w0 + w1), 0.5 * (vx0 + vx1), 0.5 * (vy0 + vy1), w1 - w0
        px, py, _, _ = self._imu_pose
        # the velocity the wheels say base_link gained, inertial, base_link axes
        bx_, by_ = vx1 - vx0 - wm * vym * dt, vy1 - vy0 + wm * vxm * dt
        wheel_accel = (bx_ / dt, by_ / dt, dw / dt)
        was = self.slipping
        scatter_r = math.sqrt(self.scatter[2].square) + TINY
        z_wheels = abs(residual) / scatter_r
        if ends is None or None in ends:
            return self._wheels_only(t1, dt, wheel_accel, wm, z_wheels, residual, was)
        (fx0, fy0, fg0, g0), (fx1, fy1, fg1, g1) = ends
        bx, by, bg = self.bias
        gyro = (fg1 - fg0) / dt - bg.mean                # the body's turn rate [rad/s]
        alpha = (g1 - g0) / dt
        # what the wheels say the IMU's point p gained, inertial, in axes turning with the
        # body (the gyro's rate): d u_w + w_g z x u_w dt, u_w = v_w + w_w z x p
        wx = vx1 - vx0 - gyro * vym * dt - dw * py - gyro * wm * px * dt
        wy = vy1 - vy0 + gyro * vxm * dt + dw * px - gyro * wm * py * dt
        raw_x, raw_y = fx1 - fx0 - wx, fy1 - fy0 - wy   # measured - wheels: slide and bias
        raw_g = fg1 - fg0 - dyaw
        e_x, e_y = raw_x - bx.mean * dt, raw_y - by.mean * dt
        yaw_error = raw_g / dt - bg.mean                 # gyro - wheels [rad/s]
        d = self.d
        # the body's axes turned by half the interval's turn, e taken there (its middle),
        # and by the other half
        c, s = math.cos(0.5 * gyro * dt), math.sin(0.5 * gyro * dt)
        hx, hy = c * d[0] + s * d[1] - e_x, -s * d[0] + c * d[1] - e_y
        d[0], d[1] = c * hx + s * hy, -s * hx + c * hy
        # base_link's acceleration, measured: the IMU point's less its lever arm
        ax_m = (fx1 - fx0) / dt - bx.mean + alpha * py + gyro * gyro * px
        ay_m = (fy1 - fy0) / dt - by.mean - alpha * px + gyro * gyro * py
        # the IMU's timing (module docstring): a change of what it measured, times tau
        tau = self.tau
        slow, last = self._a_slow, self._a_last
        mx, my = (fx1 - fx0) / dt - bx.mean, (fy1 - fy0) / dt - by.mean  # the IMU point's
        allow_d = math.hypot(mx - slow[0], my - slow[1]) * tau
        allow_e = math.hypot(mx - last[0], my - last[1]) * tau
        allow_g = abs(g1 - g0) * tau / dt
        k = 1.0 - math.exp(-dt / LEAK)
        slow[0] += (mx - slow[0]) * k
        slow[1] += (my - slow[1]) * k
        last[0], last[1] = mx, my
        sigma_e = math.sqrt(self.scatter[0].square) + TINY
        sigma_d = sigma_e / math.sqrt(1.0 - math.exp(-2.0 * dt / LEAK))
        sigma_g = math.sqrt(self.scatter[1].square) + TINY
        z_yaw = (abs(yaw_error) - allow_g) / sigma_g
        z = max((math.hypot(d[0], d[1]) - allow_d) / sigma_d, z_yaw, z_wheels)
        warm = self.learned_s >= WARM
        if not was:
            self.slipping = warm and z > ON
        else:
            quiet = max((math.hypot(e_x, e_y) - allow_e) / sigma_e, z_yaw, z_wheels) < OFF
            self._quiet = self._quiet + dt if quiet else 0.0
            if self._quiet >= END:
                self.slipping = False
        slipping = self.slipping
        # d is the IMU point's; base_link's is less the yaw rate's part at the lever arm
        dbx, dby = d[0] - yaw_error * py, d[1] + yaw_error * px
        self.base_slip = (dbx, dby) if slipping else (0.0, 0.0)
        correction = self._slid(displacement, dt, v0, v1, self._slide_was, (dbx, dby),
                                yaw_error) if slipping else None
        self._slide_was = (dbx, dby)
        self.yaw_rate_error = yaw_error if slipping else 0.0
        self.slip = math.sqrt(dbx * dbx + dby * dby + (yaw_error * self.arm) ** 2 + (
            residual * self.radius) ** 2) if slipping else 0.0
        self.motions.append(Motion(t1, dt, (ax_m, ay_m, alpha), wheel_accel, gyro, sigma_e / dt,
                                   slipping, slipping and not was, True,
                                   warm and z > ON, (dbx, dby), yaw_error, sigma_d, sigma_g,
                                   residual))
        if slipping:
            return correction
        if was:  # the wheels have the floor again
            d[0] = d[1] = 0.0
            self._slide_was = (0.0, 0.0)
            self._quiet = 0.0
            return correction
        keep = math.exp(-dt / LEAK)  # they agree: what disagreed is forgotten
        d[0] *= keep
        d[1] *= keep
        self._slide_was = (keep * dbx, keep * dby)
        if warm and z > OFF:
            return None  # not a slip yet, nor an agreement to learn from
        bx.add(raw_x / dt, dt)
        by.add(raw_y / dt, dt)
        bg.add(raw_g / dt, dt)
        sc = self.scatter
        sc[0].add(math.sqrt(0.5 * (e_x * e_x + e_y * e_y)), dt)
        sc[1].add(yaw_error, dt)
        sc[2].add(residual, dt)
        self.learned_s += dt
        return None

    @staticmethod
    def _slid(displacement, dt, v0, v1, slide0, slide1, yaw_error):
        """
        Return the pose's correction for a sliding interval (base_link, where the pose is).

        The body moved by its own velocity, the wheels' less the slide, taken linear over
        the interval (trapezoids: the floor's friction accelerates a sliding base smoothly;
        the wheels' own, spinning up or down, need not be); the pose took the wheels'
        displacement (their encoders' arc, in the axes at the start) and turned by theirs:
        the correction is the difference, in the axes the pose has then, and the yaw the
        gyro's less the wheels'. v0 and slide0 in base_link at the start, v1 and slide1 at
        the end (the body's axes, turned by the gyro).
        """
        c, s = math.cos(displacement[2]), math.sin(displacement[2])  # the wheels' turn
        u = yaw_error * dt                                           # the body's beyond
        cu, su = math.cos(u), math.sin(u)
        x0, y0 = v0[0] - slide0[0], v0[1] - slide0[1]                # the body's velocity
        x1, y1 = v1[0] - slide1[0], v1[1] - slide1[1]
        cx, cy = se2_exp(*displacement)
        # in the axes the pose has after the wheels' turn: their -turn from the start's
        bx = 0.5 * dt * (c * x0 + s * y0 + cu * x1 - su * y1) - (c * cx + s * cy)
        by = 0.5 * dt * (-s * x0 + c * y0 + su * x1 + cu * y1) - (-s * cx + c * cy)
        return bx, by, u

    def _wheels_only(self, t1, dt, wheel_accel, wz, z_wheels, residual, was):
        """Judge an interval without the IMU: the wheels' residual alone."""
        if not was:
            self.slipping = self.learned_s >= WARM and z_wheels > ON
        elif z_wheels < OFF:
            self._quiet += dt
            if self._quiet >= END:
                self.slipping = False
                self._quiet = 0.0
        else:
            self._quiet = 0.0
        self.d[0] = self.d[1] = 0.0
        self.base_slip = self._slide_was = (0.0, 0.0)
        self.yaw_rate_error = 0.0
        self.slip = abs(residual) * self.radius if self.slipping else 0.0
        self.motions.append(Motion(t1, dt, wheel_accel, wheel_accel, wz, 0.0, self.slipping,
                                   self.slipping and not was, False,
                                   self.learned_s >= WARM and z_wheels > ON,
                                   residual=residual))
        if not self.slipping and not was:
            self.scatter[2].add(residual, dt)
            self.learned_s += dt
        return None

    # What the odometry publishes --------------------------------------------------------

    def twist(self, vx, vy, wz):
        """Return the twist to publish: while slipping, the wheels' less d, the gyro's rate."""
        if not self.slipping:
            return vx, vy, wz
        gyro = wz + self.yaw_rate_error if self.gyro is None else self.gyro
        return vx - self.base_slip[0], vy - self.base_slip[1], gyro


class SlipCovariance:
    """
    The odometry's covariances grown by the slip detected (the model in docs/interface.md).

    Per judged interval (slip.Motion) of dt, while it slips, the pose takes the IMU's
    motion (or, without one, the wheels' still), whose errors add to the configured ones:

    - with the IMU, the slide d has the error sigma_slide (its scatter while they agreed),
      correlated over LEAK (d forgets at that rate): the position's variance grows by
      2 LEAK sigma_slide^2 dt (an integral of a noise of that correlation time); the
      heading takes the gyro, whose rate over an interval has the error sigma_yaw_rate,
      white (its bias is learned): the yaw's variance grows by (sigma_yaw_rate dt)^2;
    - from the wheels alone, one wheel's slip s gives the residual s / 2 and an error of
      r s / 4 on each axis of the twist (paper eq. 8-11's pseudo-inverse), alike through
      the slip: the position's standard deviation grows by u_v dt, u_v = r |residual| / 2,
      the yaw's by u_w dt, u_w = u_v / (a + b).

    A heading error moves the position as the base drives: every interval, the position's
    standard deviation grows by |v| sigma_yaw dt. The pose covariance's x, y and yaw are the
    configured ones plus these (until reset_odometry); the twist's, while it slips, plus
    the velocity's error then: sigma_slide^2 and one gyro sample's, 2 sigma_yaw_rate^2 (the
    IMU), or u_v^2 and u_w^2 (the wheels).
    """

    def __init__(self, kinematics):
        self.configure(kinematics)
        self.reset()

    def configure(self, kinematics):
        """Take the kinematics: the wheel radius and the arm a + b."""
        self.radius, self.arm = kinematics.wheel_radius, kinematics.k

    def reset(self):
        """Forget the growth (the pose was reset)."""
        self.var_xy = 0.0       # added to the pose's x and y variances [m^2]
        self.var_yaw = 0.0      # added to its yaw's [rad^2]
        self.twist_v = 0.0      # added to the twist's x and y, the newest interval [m^2/s^2]
        self.twist_w = 0.0      # added to its yaw rate's [rad^2/s^2]

    def add(self, motion, speed):
        """Take one judged interval; speed: the base's speed in the plane then [m/s]."""
        dt = motion.dt
        std = math.sqrt(self.var_xy) + speed * math.sqrt(self.var_yaw) * dt
        if not motion.slipping:
            self.var_xy = std * std
            self.twist_v = self.twist_w = 0.0
            return
        if motion.imu:
            v, g = motion.sigma_slide, motion.sigma_yaw_rate
            self.var_xy = std * std + 2.0 * LEAK * v * v * dt
            self.var_yaw += (g * dt) ** 2
            self.twist_v, self.twist_w = v * v, 2.0 * g * g
        else:
            u_v = 0.5 * self.radius * abs(motion.residual)
            u_w = u_v / self.arm
            self.var_xy = (std + u_v * dt) ** 2
            self.var_yaw = (math.sqrt(self.var_yaw) + u_w * dt) ** 2
            self.twist_v, self.twist_w = u_v * u_v, u_w * u_w

    def pose_covariance(self, diagonal):
        """Return the pose's 6x6 covariance (row-major, 36) of the configured diagonal."""
        g = self.var_xy
        return _covariance(diagonal, (g, g, 0.0, 0.0, 0.0, self.var_yaw))

    def twist_covariance(self, diagonal):
        """Return the twist's 6x6 covariance (row-major, 36) of the configured diagonal."""
        v = self.twist_v
        return _covariance(diagonal, (v, v, 0.0, 0.0, 0.0, self.twist_w))


def _covariance(diagonal, added):
    cov = [0.0] * 36
    for i, (v, a) in enumerate(zip(diagonal, added)):
        cov[7 * i] = float(v) + a
    return cov
