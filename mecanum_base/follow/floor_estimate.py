"""
The floor's friction, estimated while driving: traction.py's polytope read backwards. Numpy.

Traction(mu) says which centre-of-mass accelerations q = (a_x, a_y, alpha) need no slip:
|lambda_i(q)| <= mu N_i(q) at every wheel, lambda = L (m a, Iz alpha) the roller forces
with no squeeze of the chassis (n . lambda = 0, which the speed loops keep while every
roller sticks), N the loads with their transfer. Read backwards, an acceleration q says
something of mu:

- held without slip: mu >= needed(q) = max_i |lambda_i(q)| / N_i(q) (the polytope's own
  reading: while every roller sticks the forces are L's);
- measured while sliding: mu >= least(q) = min over the squeeze c of
  max_i |lambda_i(q) - c n_i| / N_i(q), the least friction that can give q whatever the
  forces' null part; where every roller slides, |lambda_i| = mu N_i at all four and
  least(q) = mu exactly; where some stick it is below mu.

FloorEstimate takes the detector's judged intervals (slip.Motion) one by one:

- Each slip gives a reading m: with an IMU, the largest least(q) of the IMU's acceleration
  over the slip, averaged over HOLD (the slide's own acceleration: the floor's friction at
  work); without one, needed(q) of the wheels' acceleration held over HOLD before its onset
  (what the floor still gave when the wheels parted). The estimate becomes m; the bounds
  m - k sigma and m (1 + MODEL) + k sigma (sigma: the IMU's scatter carried through the
  reading; MODEL the reading's own error: the rolling resistance the polytope leaves out,
  about c_rr / mu).
- Each HOLD without slip: its mean acceleration says mu >= needed(q) - k sigma: the lower
  bound rises to it; beyond the estimate, the estimate rises with it (the floor is better
  than the last slip said), beyond the upper bound that bound is gone (a new floor).

Before the first slip there is no estimate (None: only the lower bound); the upper bound is
infinite until a slip. What the wheels alone cannot see (no IMU): a slide of all four
wheels together keeps them consistent, so no onset is seen and the accelerations they claim
while it lasts are taken as held: the lower bound can then be above the floor's mu.
"""

import math

from mecanum_base.follow.traction import Traction

HOLD = 0.05     # s: an acceleration held (or slid) this long is a reading
SIGMAS = 3.0    # the bounds' width in sigmas of a reading
MODEL = 0.05    # the reading's own relative error (rolling resistance left out: c_rr / mu)
NULL = (1.0, 1.0, -1.0, -1.0)


class FloorEstimate:
    """
    The floor's mu from the base's motion: `update(motion)` per judged interval.

    Geometry by the schema's names (traction.Traction's). estimate (None before a slip),
    low, high (inf before a slip), slips (readings taken so far).
    """

    def __init__(self, half_track_width, half_wheelbase, mass, inertia_z, center_of_mass):
        self.configure(half_track_width, half_wheelbase, mass, inertia_z, center_of_mass)
        self.reset()

    def configure(self, half_track_width, half_wheelbase, mass, inertia_z, center_of_mass):
        """Take new geometry (the readings so far stay)."""
        t = Traction(half_track_width, half_wheelbase, mass, inertia_z, center_of_mass, 1.0)
        # lambda = F q, N = n0 + n_q q: in plain floats (a reading per interval)
        self._F = tuple(tuple(float(v) for v in row) for row in t.F_q)
        self._n0 = tuple(float(v) for v in t.n0)
        self._nq = tuple(tuple(float(v) for v in row) for row in t.n_q)
        self._com = tuple(float(v) for v in center_of_mass)

    def reset(self):
        """Forget every reading: no estimate, no bounds."""
        self.estimate = None
        self.low = 0.0
        self.high = math.inf
        self.slips = 0
        self._held = []         # (dt, q, std) of the intervals held, over HOLD
        self._slip = []         # (reading, sigma) of the current slip's sliding intervals
        self._before = None     # the newest held reading (wheels only: an onset's)

    # The readings --------------------------------------------------------------------

    def _forces(self, q):
        F, n0, nq = self._F, self._n0, self._nq
        lam = [r[0] * q[0] + r[1] * q[1] + r[2] * q[2] for r in F]
        loads = [n0[i] + nq[i][0] * q[0] + nq[i][1] * q[1] + nq[i][2] * q[2]
                 for i in range(4)]
        return lam, loads

    def needed(self, q):
        """Return the polytope's reading of q: max |lambda_i| / N_i (inf if a wheel lifts)."""
        lam, loads = self._forces(q)
        if min(loads) <= 0.0:
            return math.inf
        return max(abs(f) / n for f, n in zip(lam, loads))

    def least(self, q):
        """Return the least mu that can give q, whatever the squeeze (module docstring)."""
        lam, loads = self._forces(q)
        if min(loads) <= 0.0:
            return math.inf
        ratio = [(f / n, s / n) for f, n, s in zip(lam, loads, NULL)]  # |a - c b|
        best = max(abs(a) for a, _ in ratio)
        # the minimum of a max of |a_i - c b_i| is where two of them meet (or one is zero)
        for i, (a, b) in enumerate(ratio):
            cands = [a / b]
            for a2, b2 in ratio[i + 1:]:
                for sign in (1.0, -1.0):
                    if b != sign * b2:
                        cands.append((a - sign * a2) / (b - sign * b2))
            for c in cands:
                best = min(best, max(abs(x - c * y) for x, y in ratio))
        return best

    def _sigma(self, q, std):
        """Return a reading's scatter: the acceleration's (std, per axis) through the slope."""
        if not std:
            return 0.0
        eps = max(std, 1e-6)
        base = self.needed(q)
        if not math.isfinite(base):
            return 0.0
        slope = math.hypot(self.needed((q[0] + eps, q[1], q[2])) - base,
                           self.needed((q[0], q[1] + eps, q[2])) - base) / eps
        return slope * std

    # Update --------------------------------------------------------------------------

    def update(self, motion):
        """
        Take one judged interval (slip.Motion); return True if the estimate moved.

        Held intervals read the wheels' acceleration (they agree with the IMU, with less
        noise); sliding ones with an IMU, the IMU's.
        """
        slid = motion.imu and motion.slipping
        ax, ay, alpha = motion.accel if slid else motion.wheel_accel
        cx, cy, _ = self._com
        wz2 = motion.yaw_rate * motion.yaw_rate
        # the centre of mass's acceleration (traction.com_acceleration's law)
        q = (ax - alpha * cy - wz2 * cx, ay + alpha * cx - wz2 * cy, alpha)
        before = self.estimate
        if motion.slipping:
            self._held = []
            if motion.onset:
                self._end_slip()
                if not motion.imu:  # wheels only: what was held before it
                    self._onset_without_imu(q)
            elif motion.imu and motion.sliding:  # the slide's own acceleration
                self._slip.append((self.least(q), self._sigma(q, motion.accel_std)))
            return self.estimate != before
        self._end_slip()
        w = self._held
        w.append((motion.dt, q, motion.accel_std))
        if sum(x[0] for x in w) >= HOLD - 1e-9:
            n = len(w)
            mean = tuple(sum(x[1][k] for x in w) / n for k in range(3))
            m = self.needed(mean)
            if math.isfinite(m):
                sigma = self._sigma(mean, math.sqrt(sum(x[2] ** 2 for x in w)) / n)
                self._before = (m, sigma)
                self._raise_low(m - SIGMAS * sigma)
            w.pop(0)
        return self.estimate != before

    def _end_slip(self):
        """End a slip (or the next began): take its reading, the largest of its slide's."""
        readings, self._slip = self._slip, []
        readings = [r for r in readings if math.isfinite(r[0])]
        if readings:
            m, sigma = max(readings)
            # the largest of n readings is biased up by about sigma sqrt(2 ln n)
            spread = sigma * math.sqrt(2.0 * math.log(len(readings))) if len(readings) > 1 else 0.0
            self._take_slip(m - spread, math.hypot(sigma, spread))

    def _onset_without_imu(self, q):
        """
        Take a slip the wheels saw: the estimate is the most the floor held (the lower bound).

        The acceleration they tried in the onset's interval (a freed wheel's spin-up in it)
        the floor could not give: the upper bound, if above the lower.
        """
        self.slips += 1
        if self.low > 0.0:  # (nothing held yet, a start from rest: no estimate)
            self.estimate = self.low
        high = self.needed(q)
        if math.isfinite(high) and high > self.low:
            self.high = high

    def _raise_low(self, low):
        if low <= self.low:
            return
        self.low = low
        if self.estimate is not None and low > self.estimate:
            self.estimate = low
        if low > self.high:
            self.high = math.inf

    def _take_slip(self, m, sigma):
        """Take a slip's reading m: the estimate, and bounds about it."""
        self.slips += 1
        self.estimate = m
        self.low = max(m * (1.0 - MODEL) - SIGMAS * sigma, 0.0)
        self.high = m * (1.0 + MODEL) + SIGMAS * sigma


RISE_TIME = 5.0   # s: the time constant over which a better floor is trusted
RETIME = 0.05     # a rise re-times the rest of the path once the mu moved by this share


class TractionLimit:
    """
    The mu the follower times with: the lower of its traction_coefficient and the estimate.

    `estimate(mu, now_ns)` per estimate received (the driver's `traction`), `update(now_ns)`
    per control tick; each returns the mu to time with from now when it changed enough to
    re-time the rest of the path, else None. An estimate below the mu used is taken at once
    (the floor is worse: every moment at the old mu slides); one above is approached
    slowly, mu_used += (target - mu_used) (1 - exp(-dt / RISE_TIME)), and taken when it moved
    by RETIME of it (the floor may be better only here; a re-timing each tick would chase
    it), and when within 1 % of such a step of the target, the target. With adapt False
    (adapt_traction) the estimate is not used: the coefficient is.
    """

    def __init__(self, coefficient, adapt=True):
        self.estimated = None   # the newest estimate
        self.used = float(coefficient)
        self._rising = self.used
        self._t_ns = None
        self.configure(coefficient, adapt)

    def configure(self, coefficient, adapt=True):
        """Take a new traction_coefficient and adapt_traction: the mu used is the lower."""
        self.coefficient, self.adapt = float(coefficient), bool(adapt)
        target = self.target
        self.used = self._rising = target

    @property
    def target(self):
        """Return the mu to time with once trusted: the lower of the coefficient and estimate."""
        if not self.adapt or self.estimated is None:
            return self.coefficient
        return min(self.coefficient, self.estimated)

    def estimate(self, mu, now_ns):
        """Take an estimate of the floor's mu (finite, > 0); return a new mu to use, or None."""
        self.estimated = float(mu)
        if self.target < self.used:
            self.used = self._rising = self.target
            self._t_ns = now_ns
            return self.used
        return self.update(now_ns)

    def update(self, now_ns):
        """Let the mu used rise towards a better target; return it when re-timed, or None."""
        last, self._t_ns = self._t_ns, now_ns
        target = self.target
        if target <= self._rising or last is None or now_ns <= last:
            if target < self._rising:
                self.used = self._rising = target
                return target
            return None
        k = 1.0 - math.exp(-(now_ns - last) * 1e-9 / RISE_TIME)
        self._rising += (target - self._rising) * k
        if target - self._rising <= RETIME * self.used * 0.01:
            self._rising = target  # (an approach that never ends: arrived)
        if self._rising - self.used >= RETIME * self.used or (
                self._rising == target != self.used):
            self.used = self._rising
            return self.used
        return None
