"""
Odometry calibration by least squares: fit the calibrated kinematics to a run.

Pure numpy. Frames: ROS (REP 103/105). A run is the wheels' angles q_n (rad, wheel order
front-right, front-left, rear-left, rear-right) at times t_n, and a reference pose
(x, y, yaw) of base_link in a fixed frame (the sim's ground truth, motion capture).

The model is the one the driver integrates (kinematics.MecanumKinematics, calibrated; paper
eq. 8-11 with the factors): the body displacement of one feedback interval is
u_n = G J+ S (q_n - q_{n-1}), integrated on the arc (odometry.Odometry, SE(2) exponential).
The run is cut into windows of about `window` seconds; for each, the driver's odometry with
factors p = (s_1..s_4, lateral_scale, rotation_scale) predicts the pose at the window's end
in base_link at its start, and the reference gives the same relative pose. The fit is the
p that minimises the sum over windows of |dx|^2 + |dy|^2 + (k dyaw)^2 (the heading weighted
by k = a + b: a rotation's travel at the wheels, so all three residuals are metres), by
Gauss-Newton from the starting factors. Windows telescope the wheel increments, so encoder
ticks enter once per window end, not once per sample.

Identifiability: with G's first entry 1, the factors are determined once the run holds
forward, sideways and rotating motion (the three pointwise products of J+'s rows are
independent, so only S = I fits all three); a run without one of them is refused.

Slip is not a kinematic parameter. A window in which the wheels slip (the driver's slip
residual, kinematics.slip: the null-mode part (1, 1, -1, -1) of the rim speeds, beyond
SLIP_FRACTION of the wheels' rms speed plus SLIP_FLOOR in one of its intervals) is left out
of the fit and counted (Fit.slipping); the slip residual is taken with a fit's factors,
so a miscalibrated base's own null-mode part (a percent of the speed per percent of radius
error) is fitted away, not mistaken for slip, and the fit is repeated until the windows left
out do not change. A fit whose residual does not fall to EXPLAINED of what it started from
(nor below RESIDUAL_FLOOR) is not explained by the kinematics (Fit.explained is False): the
odometry errors of the run are something the factors cannot represent.
"""

from dataclasses import dataclass
import math

from mecanum_base.core.joints import joint_indices
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry, pose_steps, wrap_angle
from mecanum_base.core.params import SCALE_RANGE
import numpy as np

# What a run must hold to determine the factors (each a refusal below).
MIN_DURATION = 5.0         # s of wheel data inside the reference's span
MIN_WINDOWS = 12           # windows of the fit: twice the six unknowns
MIN_MOVEMENT = 0.01        # m (and rad): less, and the reference never moved
MIN_TRAVEL = 0.1           # m of forward and of sideways travel, summed over windows
MIN_ROTATION = 0.5         # rad of rotation, summed over windows
# Of the fit's Jacobian: beyond it the factors are not determined. (Not the body's bound of
# physics.contact.MAX_CONDITION: another matrix, and double precision has more room here.)
JACOBIAN_MAX_CONDITION = 1e8
GAP_FACTOR = 3.0           # an interval this many times the median one is a gap (Run)
# A roller that slides puts tens of percent of the wheel speed into the null mode; rolling
# wheels with the fitted factors leave the ESC loops' transients there, 1-2 % in the
# roller_contact model: an interval beyond 3 % of the window's rms wheel speed (plus 0.02
# rad/s, a standing base's noise) is slip.
SLIP_FRACTION = 0.03
SLIP_FLOOR = 0.02          # rad/s
# A calibration error is a model error the factors represent: fitted, the residual falls to
# the noise (to 1e-12 on an exact run, tenfold and more on the sim's wheels 3 % off). One
# that does not fall to half is not a calibration error (slip, a wrong reference).
EXPLAINED = 0.5
RESIDUAL_FLOOR = 1e-4      # m rms: below it a run is explained whatever it started from


class CalibrationError(ValueError):
    """The data cannot support the fit; the message says why."""


@dataclass
class Fit:
    """Result of a fit: the factors, how well they explain the run, and their sensitivity."""

    wheel_radius_scale: tuple
    lateral_scale: float
    rotation_scale: float
    rms_before: float          # m, windows' residual rms with the starting factors
    rms_after: float           # m, with the fitted factors
    windows: int
    iterations: int
    covariance_unit: np.ndarray  # (J^T J)^-1 at the fit: factor covariance per unit residual
    slipping: int = 0          # windows left out: the wheels slipped in them

    @property
    def explained(self):
        """Whether the factors explain the run: the residual fell to EXPLAINED (or the floor)."""
        return self.rms_after <= max(EXPLAINED * self.rms_before, RESIDUAL_FLOOR)

    @property
    def factors(self):
        """Return the six fitted factors as an array (s_1..s_4, lateral, rotation)."""
        return np.array(list(self.wheel_radius_scale) + [self.lateral_scale,
                                                         self.rotation_scale])

    def parameters(self):
        """Return the driver's parameters, {name: value}."""
        return {'wheel_radius_scale': [float(s) for s in self.wheel_radius_scale],
                'lateral_scale': float(self.lateral_scale),
                'rotation_scale': float(self.rotation_scale)}


def wheel_positions(names, positions, joint_names):
    """
    Pick the four joints' positions out of a JointState's names and positions, wheel order.

    Raises CalibrationError when a joint is missing or repeated, or there are no positions.
    """
    names = list(names)
    order, why = joint_indices(names, joint_names)
    if order is None:
        raise CalibrationError('wheel_states joints %s do not match wheel_joint_names %s (%s)'
                               % (names, list(joint_names), why))
    if len(positions) != len(names):
        raise CalibrationError('wheel_states with %d names but %d positions (the fit needs '
                               'wheel positions)' % (len(names), len(positions)))
    return [float(positions[i]) for i in order]


def relative_pose(p0, p1):
    """Pose p1 = (x, y, yaw) seen from base_link at p0: (dx, dy, dyaw), dyaw in [-pi, pi)."""
    c, s = math.cos(p0[2]), math.sin(p0[2])
    ex, ey = p1[0] - p0[0], p1[1] - p0[1]
    return c * ex + s * ey, -s * ex + c * ey, wrap_angle(p1[2] - p0[2])


def integrate(kinematics, dq):
    """Integrate the driver's odometry over wheel increments dq (n x 4): end pose, start frame."""
    odo = Odometry()
    for u in np.asarray(dq, dtype=float) @ kinematics.J_pinv.T:
        odo.integrate(*u)
    return odo.x, odo.y, odo.yaw


def integrate_windows(kinematics, increments):
    """
    Integrate the driver's odometry over each window's increments at once: (windows x 3).

    increments: one (n x 4) array of wheel increments per window. The windows of one length
    go through odometry.pose_steps together, the window the array axis: the same floats as
    integrate, window by window, without a Python step per interval and window.
    """
    out = np.zeros((len(increments), 3))
    by_length = {}
    for i, dq in enumerate(increments):
        by_length.setdefault(len(dq), []).append(i)
    for n, which in by_length.items():
        if n == 0:
            continue  # no interval: the start pose
        u = np.stack([np.asarray(increments[i], dtype=float) @ kinematics.J_pinv.T
                      for i in which], axis=1)  # (n, windows, 3)
        start = np.zeros(len(which))
        out[which] = np.column_stack(pose_steps(start, start, start,
                                                u[..., 0], u[..., 1], u[..., 2]))
    return out


def interpolate_poses(t_ns, ref_t_ns, ref_poses):
    """
    Interpolate the reference at times t_ns (linear; yaw unwrapped); which are usable.

    Times are integer ns; a stamp that equals a reference stamp gets that pose exactly.
    Usable: inside the reference's span and not inside a gap of it (lost messages: an
    interval over GAP_FACTOR times its median one), where a straight line between the poses
    either side would stand for a motion that may have turned (the wheel samples there are
    left out, so the windows do not span the gap).
    """
    ref_t = np.asarray(ref_t_ns, dtype=np.int64)
    ref = np.asarray(ref_poses, dtype=float).reshape(-1, 3).copy()
    order = np.argsort(ref_t, kind='stable')
    ref_t, ref = ref_t[order], ref[order]
    keep = np.concatenate(([True], np.diff(ref_t) > 0))  # one pose per stamp
    ref_t, ref = ref_t[keep], ref[keep]
    ref[:, 2] = np.unwrap(ref[:, 2])
    t = np.asarray(t_ns, dtype=np.int64)
    inside = (t >= ref_t[0]) & (t <= ref_t[-1])
    if len(ref_t) > 2:
        after = np.clip(np.searchsorted(ref_t, t), 1, len(ref_t) - 1)  # ref_t[after] >= t
        span = ref_t[after] - ref_t[after - 1]
        exact = ref_t[after - 1] == t
        exact |= ref_t[after] == t
        inside &= exact | (span <= GAP_FACTOR * float(np.median(np.diff(ref_t))))
    base = ref_t[0]  # interpolate in ns since the first reference: exact in float64
    x = (t - base).astype(float)
    xp = (ref_t - base).astype(float)
    out = np.column_stack([np.interp(x, xp, ref[:, i]) for i in range(3)])
    return out, inside


class Run:
    """
    A run prepared for the fit: wheel angles and the reference at the same instants, windows.

    Refuses (CalibrationError) a run that cannot determine the factors.
    """

    def __init__(self, t_ns, positions, ref_t_ns, ref_poses, window=0.5, velocities=None):
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        q = np.asarray(positions, dtype=float).reshape(-1, 4) if len(t) else np.zeros((0, 4))
        if len(t) < 2:
            raise CalibrationError('no wheel_states with positions in the recording')
        if len(ref_t_ns) == 0:
            raise CalibrationError('no reference poses in the recording')
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(np.asarray(ref_poses, float)))):
            raise CalibrationError('the recording holds NaN or infinite wheel or reference '
                                   'values')
        w = None if velocities is None else np.asarray(velocities, dtype=float).reshape(-1, 4)
        if w is not None and (len(w) != len(t) or not np.all(np.isfinite(w))):
            w = None  # speeds only where every sample has them, finite: else from positions
        order = np.argsort(t, kind='stable')
        t, q = t[order], q[order]
        keep = np.concatenate(([True], np.diff(t) > 0))
        t, q = t[keep], q[keep]
        ref, inside = interpolate_poses(t, ref_t_ns, ref_poses)
        t, q, ref = t[inside], q[inside], ref[inside]
        self.w = None if w is None else w[order][keep][inside]
        duration = (t[-1] - t[0]) * 1e-9 if len(t) > 1 else 0.0
        if duration < MIN_DURATION:
            raise CalibrationError(
                "too short: %.2f s of wheel_states inside the reference's time span, the fit "
                'needs %.0f s' % (duration, MIN_DURATION))
        moved = np.max(np.hypot(ref[:, 0] - ref[0, 0], ref[:, 1] - ref[0, 1]))
        turned = np.max(np.abs(ref[:, 2] - ref[0, 2]))
        if moved < MIN_MOVEMENT and turned < MIN_MOVEMENT:
            raise CalibrationError(
                'the reference never moves (%.4f m, %.4f rad at most): is it the right topic, '
                'and did the robot drive?' % (moved, turned))
        # Windows: runs of consecutive samples, about `window` seconds each, never across a
        # gap in the wheel data (lost messages): over a gap the odometry would take one arc
        # where the motion may have changed, a model error the fit would take for a factor.
        # A gap is an interval over GAP_FACTOR times the median one (one or two lost
        # messages are kept: the driver integrates them so too).
        dt = np.diff(t)
        gap = GAP_FACTOR * float(np.median(dt)) if len(dt) else 0.0
        windows, a = [], 0
        for i in range(1, len(t)):
            if dt[i - 1] > gap:
                if i - 1 > a:
                    windows.append((a, i - 1))
                a = i
            elif (t[i] - t[a]) * 1e-9 >= window or i == len(t) - 1:
                windows.append((a, i))
                a = i
        self.t_ns, self.q, self.ref, self.windows = t, q, ref, windows
        self.gaps = int(np.count_nonzero(dt > gap))
        self.window = window
        self.targets = np.array([relative_pose(ref[a], ref[b]) for a, b in windows]).reshape(
            -1, 3)
        self._check('')

    def _check(self, why):
        """Refuse windows that cannot determine the factors; why: what left some out."""
        travel = np.sum(np.abs(self.targets), axis=0)
        if len(self.targets) < MIN_WINDOWS:
            raise CalibrationError('too short: %d windows of %.2f s%s, the fit needs %d'
                                   % (len(self.targets), self.window, why, MIN_WINDOWS))
        if travel[2] < MIN_ROTATION:
            raise CalibrationError(
                'no rotation: the reference turned %.3f rad in all%s, the fit needs %.1f rad '
                'to determine rotation_scale' % (travel[2], why, MIN_ROTATION))
        for axis, name in ((0, 'forward'), (1, 'sideways')):
            if travel[axis] < MIN_TRAVEL:
                raise CalibrationError(
                    'no %s motion: %.3f m in all%s, the fit needs %.1f m' % (
                        name, travel[axis], why, MIN_TRAVEL))

    def slipping(self, kinematics):
        """
        Mark the windows in which the wheels slip, with these kinematics (boolean per window).

        The slip residual of the wheel speeds against SLIP_FRACTION of the window's rms speed
        plus SLIP_FLOOR: of each sample's own speeds where the run has them (the largest in
        the window), else of the window's mean speeds from its positions (one encoder count
        over a window is a speed of milliradians per second, over one interval it is not).
        """
        out = []
        for a, b in self.windows:
            if self.w is not None:
                speeds = self.w[a + 1:b + 1]
            else:
                mean = (self.q[b] - self.q[a]) / ((self.t_ns[b] - self.t_ns[a]) * 1e-9)
                speeds = mean.reshape(1, 4)
            slip = max(abs(kinematics.slip(v)) for v in speeds)
            limit = SLIP_FRACTION * math.sqrt(float(np.mean(speeds * speeds))) + SLIP_FLOOR
            out.append(slip > limit)
        return np.array(out, dtype=bool)

    def without(self, left_out, why):
        """Return this run without the windows marked left_out (refused as a Run would be)."""
        run = object.__new__(Run)
        run.__dict__.update(self.__dict__)
        keep = ~np.asarray(left_out, dtype=bool)
        run.windows = [w for w, k in zip(self.windows, keep) if k]
        run.targets = self.targets[keep]
        run._check(why)
        return run

    def window_increments(self, a, b):
        """Wheel increments (n x 4) of the intervals from sample a to sample b."""
        return np.diff(self.q[a:b + 1], axis=0)

    def predictions(self, kinematics):
        """Predict every window's relative pose (windows x 3) with the driver's odometry."""
        return integrate_windows(kinematics, [self.window_increments(a, b)
                                              for a, b in self.windows])

    def residuals(self, kinematics):
        """Return each window's residual, dx, dy and k dyaw in m, flattened."""
        e = self.predictions(kinematics) - self.targets
        e[:, 2] = [wrap_angle(v) for v in e[:, 2]]
        e[:, 2] *= kinematics.k
        return e.reshape(-1)


def _kinematics(geometry, p):
    return MecanumKinematics(*geometry, p[:4], p[4], p[5])


def fit(run, wheel_radius, half_track_width, half_wheelbase,
        start=(1.0, 1.0, 1.0, 1.0, 1.0, 1.0), max_iterations=30, max_rounds=5):
    """
    Fit the six factors to a Run, leaving out the windows in which the wheels slip; a Fit.

    start: the factors to start from and to report `rms_before` with (the driver's). The
    first fit takes every window; slip is then judged with its kinematics, the slipping
    windows left out and the fit repeated, until they stay the same (at most max_rounds
    fits). Refused (CalibrationError) when what is left does not determine the factors.
    """
    geometry = (wheel_radius, half_track_width, half_wheelbase)
    left_out = np.zeros(len(run.windows), dtype=bool)  # the first fit takes every window
    for _ in range(max_rounds):
        kept = run.without(left_out, ', the wheels slipping in %d of %d' % (
            np.count_nonzero(left_out), len(run.windows))) if left_out.any() else run
        result = _gauss_newton(kept, geometry, start, max_iterations)
        again = run.slipping(_kinematics(geometry, result.factors))
        if np.array_equal(again, left_out):
            break
        left_out = again
    result.slipping = int(np.count_nonzero(left_out))
    return result


def _gauss_newton(run, geometry, start, max_iterations):
    """
    Fit the six factors to the run's windows by Gauss-Newton; returns a Fit.

    The Jacobian is by central differences of the driver's own odometry; the iteration
    stops when a step changes no factor by more than 1e-13.
    """
    p = np.array(start, dtype=float)
    r = run.residuals(_kinematics(geometry, p))
    rms_before = math.sqrt(np.mean(r * r))
    h = 1e-6
    jac = None
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        jac = np.empty((len(r), 6))
        for j in range(6):
            dp = np.zeros(6)
            dp[j] = h
            jac[:, j] = (run.residuals(_kinematics(geometry, p + dp))
                         - run.residuals(_kinematics(geometry, p - dp))) / (2 * h)
        sv = np.linalg.svd(jac, compute_uv=False)
        if not sv[-1] > sv[0] / JACOBIAN_MAX_CONDITION:
            raise CalibrationError('the run does not determine the six factors (condition '
                                   'number %.3g): drive forward, sideways and rotating'
                                   % (sv[0] / max(sv[-1], 1e-300)))
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        p_new = p + step
        if not np.all((p_new > 0.1) & (p_new < 10.0)):
            raise CalibrationError('the fit diverged (factors %s): the reference does not '
                                   'follow these wheels' % np.round(p_new, 4).tolist())
        p = p_new
        r = run.residuals(_kinematics(geometry, p))
        if np.max(np.abs(step)) < 1e-13:
            break
    lo, hi = SCALE_RANGE
    if not np.all((p >= lo) & (p <= hi)):
        raise CalibrationError('fitted factors %s are outside [%g, %g], the range the driver '
                               'accepts: check wheel_radius, half_track_width, half_wheelbase'
                               % (np.round(p, 4).tolist(), lo, hi))
    return Fit(tuple(p[:4].tolist()), float(p[4]), float(p[5]), rms_before,
               math.sqrt(np.mean(r * r)), len(run.targets), iterations,
               np.linalg.inv(jac.T @ jac))


def segment_errors(run, kinematics, segments):
    """
    Odometry error over each segment: [(name, m, rad, position error m, heading error rad)].

    m and rad: how far the reference moved and turned over the segment.

    segments: (name, start ns, end ns); a segment with fewer than two samples is left out.
    """
    rows = []
    for name, start, end in segments:
        idx = np.nonzero((run.t_ns >= start) & (run.t_ns <= end))[0]
        if len(idx) < 2:
            continue
        a, b = idx[0], idx[-1]
        truth = relative_pose(run.ref[a], run.ref[b])
        odo = integrate(kinematics, np.diff(run.q[a:b + 1], axis=0))
        turned = abs(run.ref[b, 2] - run.ref[a, 2])  # unwrapped: a full turn is 2 pi
        rows.append((name, math.hypot(truth[0], truth[1]), turned,
                     math.hypot(odo[0] - truth[0], odo[1] - truth[1]),
                     wrap_angle(odo[2] - truth[2])))
    return rows


def segments_from_commands(t_ns, twists, end_ns):
    """
    Segments of a run from its commands: one per run of equal non-zero twists.

    Named by what moves: straight (vx), sideways (vy), rotation (wz), or combined.
    """
    segments = []
    for i, (t, v) in enumerate(zip(t_ns, twists)):
        v = tuple(float(c) for c in v)
        if segments and segments[-1][3] == v:
            continue
        if segments:
            segments[-1][2] = t
        segments.append([_motion_name(v), t, end_ns, v])
    return [(n, a, b) for n, a, b, v in segments if any(v)]


def _motion_name(v):
    moving = [abs(c) > 1e-9 for c in v]
    if sum(moving) != 1:
        return 'combined'
    return ('straight', 'sideways', 'rotation')[moving.index(True)]


def error_table(before, after):
    """Text table of the per-segment errors before and after the fit."""
    lines = ['%-10s %7s %7s | %11s %11s | %11s %11s' % (
        'segment', 'dist m', 'turn', 'before mm', 'before mrad', 'after mm', 'after mrad')]
    for (name, dist, turn, e0, a0), (_, _, _, e1, a1) in zip(before, after):
        lines.append('%-10s %7.3f %7.3f | %11.2f %11.2f | %11.2f %11.2f' % (
            name, dist, turn, e0 * 1e3, a0 * 1e3, e1 * 1e3, a1 * 1e3))
    return '\n'.join(lines)


def parameter_file(fit, source):
    """Return the driver's parameter file (YAML text) for the fitted factors."""
    p = fit.parameters()
    return (
        '# mecanum_calibrate: fitted from %s (%d windows; residual rms %.3g m before, '
        '%.3g m after).\n'
        '# Load after the main file: --ros-args --params-file mecanum_base.yaml '
        '--params-file THIS\n'
        '/**:\n'
        '  ros__parameters:\n'
        '    wheel_radius_scale: [%s]\n'
        '    lateral_scale: %r\n'
        '    rotation_scale: %r\n' % (
            source, fit.windows, fit.rms_before, fit.rms_after,
            ', '.join(repr(s) for s in p['wheel_radius_scale']), p['lateral_scale'],
            p['rotation_scale']))
