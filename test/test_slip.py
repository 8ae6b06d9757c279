"""
Slip seen from an IMU (core/slip.py, through core/feedback.py's FeedbackPath).

On the simulated base (test/slip_runs.py: roller_contact, an ideal integrating IMU, noise
and biases of a MEMS part where asked): a slide of all four wheels, which the wheels' slip
residual cannot see, is seen and measured; on the demo's path the heading comes from the
gyro while the base slides; on a floor that never lets go nothing is ever said. Synthetic
streams (hypothesis): slides the wheel speeds cannot see, of any direction, size and time,
against noise and biases; the IMU early, late or gone.
"""

import math

from hypothesis import given, settings, strategies as st
from lanes import examples
from mecanum_base.core.feedback import FeedbackPath, Sample
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.slip import (END, ImuSample, LEAK, Motion, OFF, ON, SlipCovariance,
                                    SlipDetector, WARM)
from mecanum_base.physics.simulated_base import SimulatedBase
import pytest
from slip_runs import drive, GEOMETRY, JOINTS, PATH, STEP_NS

# A MEMS part's noise at 200 Hz (an accelerometer of 150 ug/sqrt(Hz), a gyro of
# 0.006 deg/s/sqrt(Hz), about 0.015 m/s^2 and 0.001 rad/s a sample), biases as left after
# a factory calibration (20 mg, 0.5 deg/s).
NOISE = (0.015, 0.001)
BIAS = (0.2, -0.15, 0.009)


@pytest.fixture(scope='module')
def demo_runs():
    """Drive the demo's path on mu 0.3 (its run (b)): the wheels alone, and with the IMU."""
    return (drive(PATH, mu=0.3, imu=False),
            drive(PATH, mu=0.3, noise=NOISE, bias=BIAS, seed=1))


@pytest.mark.parametrize('twist', [(0.3, 0.0, 0.0), (0.0, 0.3, 0.0), (0.2, 0.2, 0.0)])
def test_a_slide_of_all_four_wheels_is_seen_where_the_residual_is_not(twist):
    """
    A start and a stop on mu 0.3: the four wheels spin up together, the body lags.

    The centre of mass at the floor's height: no load transfer, so the four slide alike and
    the wheels stay kinematically consistent (the residual at rounding).
    """
    path = (('go', 1.0, twist), ('stop', 0.5, (0.0, 0.0, 0.0)))

    def sim():
        return SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.3,
                             center_of_mass=[0.0, 0.0, 0.0])
    alone, run = drive(path, imu=False, sim=sim()), drive(path, sim=sim())
    assert run.residual_peak < 1e-12         # invisible to the wheels' residual
    assert not any(m.slipping for m in alone.motions)
    slid = [m for m in run.motions if m.slipping]
    assert slid and all(m.imu for m in slid)
    # the slide measured is the true one: the wheels' velocity less the body's, to within
    # what the IMU's timing allows (its sample period times the largest change of the
    # acceleration it measured)
    true = dict(run.true_slip)
    allowed = run.accel_peak * STEP_NS * 1e-9
    errors = [math.hypot(m.slip_velocity[0] - true[m.t_ns][0],
                         m.slip_velocity[1] - true[m.t_ns][1]) for m in slid]
    assert max(errors) <= allowed
    peak = max(math.hypot(*true[m.t_ns][:2]) for m in slid)
    assert peak > 10 * allowed               # a slide, not the timing's allowance
    # the odometry it corrects stays with the base; the wheels alone ran ahead (and back)
    assert alone.worst > 0.005
    assert run.worst < alone.worst / 10
    assert not run.motions[-1].slipping      # the wheels have the floor again


def test_the_demo_path_takes_its_heading_from_the_gyro_while_it_slides(demo_runs):
    """The demo's run (b): 39.5 mrad of heading error from the wheels alone."""
    alone, run = demo_runs
    (e_alone, yaw_alone), (e, yaw) = alone.error(), run.error()
    assert abs(yaw_alone) > 0.035
    assert abs(yaw) <= 0.005                 # the target
    assert e <= e_alone / 3
    # the covariance model (slip.SlipCovariance): the error within 3 of its standard
    # deviations, which are below the wheels' own error (an EKF trusts the pose more than
    # the wheels alone would deserve, but no more than it is worth)
    grown = run.odometry.covariance
    assert 0.0 < e <= 3.0 * math.sqrt(grown.var_xy) < e_alone
    assert abs(yaw) <= 3.0 * math.sqrt(grown.var_yaw) < abs(yaw_alone)


def test_a_floor_that_holds_never_slips_and_nothing_is_corrected():
    """rigid_body never slides: with noise, biases, an IMU off centre and turned, no slip."""
    pose = (0.12, -0.05, 0.03, 1.2)
    alone = drive(PATH, model='rigid_body', imu=False)
    run = drive(PATH, model='rigid_body', noise=NOISE, bias=BIAS, imu_pose=pose, seed=2)
    assert run.motions and all(m.imu for m in run.motions[200:])
    assert not any(m.slipping for m in run.motions)
    assert run.odometry.covariance.var_xy == run.odometry.covariance.var_yaw == 0.0
    a, b = alone.odometry.pose, run.odometry.pose
    assert (a.x, a.y, a.yaw) == (b.x, b.y, b.yaw)


def test_the_biases_are_learned_while_the_wheels_agree():
    run = drive(PATH[:2], model='rigid_body', noise=NOISE, bias=BIAS, seed=3)
    bias = run.odometry.detector.bias
    # learned over LEARN (10 s) of 100 Hz intervals, each with two samples' noise over
    # 10 ms: a few times the noise over sqrt(the samples)
    n = 2 * 900
    assert abs(bias[0].mean - BIAS[0]) <= 4 * NOISE[0] / math.sqrt(n / 10)
    assert abs(bias[1].mean - BIAS[1]) <= 4 * NOISE[0] / math.sqrt(n / 10)
    assert abs(bias[2].mean - BIAS[2]) <= 4 * NOISE[1] / math.sqrt(n / 10)


# Synthetic streams ----------------------------------------------------------------------

KIN = MecanumKinematics(*GEOMETRY)
DT_NS = 2 * STEP_NS


class Stream:
    """Wheels and IMU of a base that drives with a constant twist, and slides as told."""

    def __init__(self, twist, slide, noise=(0.0, 0.0), bias=(0.0, 0.0, 0.0), seed=0,
                 imu_delay_ns=0, imu_until_ns=None):
        import numpy as np
        self.twist, self.slide = twist, slide
        self.noise, self.bias = noise, bias
        self.rng = np.random.default_rng(seed)
        self.delay, self.until = imu_delay_ns, imu_until_ns
        self.path = FeedbackPath(KIN, JOINTS, 500_000_000, 30.0, imu=True)
        self.q = [0.0] * 4
        self.queue = []

    def accel(self, t_ns, parts=50):
        """
        Return the IMU's reading at t_ns: the body's mean acceleration over the period before.

        The body: the wheels' twist less the slide, so a = d(v - dv)/dt + w x (v - dv) with
        v constant (physics/imu.py's reading: the mean over the period, stamped at its end).
        """
        vx, vy, wz = self.twist
        t0, t1 = (t_ns - STEP_NS) * 1e-9, t_ns * 1e-9
        mean = [0.0, 0.0]
        for k in range(parts):  # the slide's mean velocity (midpoints: piecewise linear)
            dv, _ = self.slide(t0 + (k + 0.5) * (t1 - t0) / parts)
            mean[0] += dv[0] / parts
            mean[1] += dv[1] / parts
        (x1, y1), _ = self.slide(t1)
        (x0, y0), _ = self.slide(t0)
        return (-(x1 - x0) / (t1 - t0) - wz * (vy - mean[1]),
                -(y1 - y0) / (t1 - t0) + wz * (vx - mean[0]))

    def run(self, seconds):
        """Feed `seconds` of it; return the motions judged and the odometry."""
        motions, n = [], int(round(seconds / (STEP_NS * 1e-9)))
        for i in range(1, n + 1):
            t = i * STEP_NS
            if self.until is None or t <= self.until:
                ax, ay = self.accel(t)
                wz = self.twist[2]
                self.queue.append((t + self.delay, ImuSample(
                    t, wz + self.bias[2] + self.rng.normal(0.0, self.noise[1]),
                    ax + self.bias[0] + self.rng.normal(0.0, self.noise[0]),
                    ay + self.bias[1] + self.rng.normal(0.0, self.noise[0]))))
            while self.queue and self.queue[0][0] <= t:
                self.path.imu(self.queue.pop(0)[1], t)
                motions += self.path.detector.motions
            if i % 2 == 0:
                w = KIN.wheel_speeds(*self.twist)
                self.q = [q + x * DT_NS * 1e-9 for q, x in zip(self.q, w)]
                self.path.update(Sample(t, JOINTS, self.q, w), t)
                motions += self.path.detector.motions
        return motions

    def flush(self):
        """Deliver the IMU samples still queued; return the motions they judged."""
        motions = []
        for _, sample in self.queue:
            self.path.imu(sample, sample.stamp_ns)
            motions += self.path.detector.motions
        self.queue = []
        return motions


def ramp(start, rate, duration, angle):
    """Return a slide growing at `rate` m/s^2 along `angle` for `duration`, then back."""
    c, s = math.cos(angle), math.sin(angle)

    def slide(t):
        u = t - start
        if u <= 0.0 or u >= 2.0 * duration:
            return (0.0, 0.0), (0.0, 0.0)
        v = rate * (u if u < duration else 2.0 * duration - u)
        a = rate if u < duration else -rate
        return (v * c, v * s), (a * c, a * s)
    return slide


def still(t):
    """No slide."""
    return (0.0, 0.0), (0.0, 0.0)


twists = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))


@settings(max_examples=examples(30), deadline=None, derandomize=True)
@given(twists, st.floats(0.5, 3.0), st.floats(0.05, 0.3), st.floats(-math.pi, math.pi),
       st.floats(0.0, 0.05), st.floats(0.0, 0.005), st.integers(0, 2 ** 16))
def test_a_slide_the_wheel_speeds_cannot_see_is_seen_and_measured(
        twist, rate, duration, angle, accel_noise, gyro_noise, seed):
    """All four wheels slide together (no residual): the IMU's acceleration disagrees."""
    stream = Stream(twist, ramp(1.5, rate, duration, angle), (accel_noise, gyro_noise),
                    (0.1, -0.05, 0.01), seed)
    motions = stream.run(1.5 + 2 * duration + 0.5)
    before = [m for m in motions if m.t_ns <= 1.5e9]
    assert not any(m.slipping for m in before)
    during = [m for m in motions if 1.5e9 < m.t_ns <= 1.5e9 + 2e9 * duration]
    peak = rate * duration
    # the slide's scatter: one interval's acceleration noise (two samples' over 10 ms, two
    # axes) through the leak: sigma_d = sigma_e / sqrt(1 - exp(-2 dt / LEAK))
    sigma_e = accel_noise * math.sqrt(2 * 0.005 ** 2 * 2) + 1e-9
    sigma_d = sigma_e / math.sqrt(1 - math.exp(-2 * 0.01 / LEAK))
    assert any(m.slipping for m in during) == (peak > (ON + 1) * sigma_d) or (
        abs(peak - ON * sigma_d) < 2 * sigma_d)  # (at the threshold: either)
    for m in during:
        if m.slipping:
            dv, _ = stream.slide(m.t_ns * 1e-9)
            assert math.hypot(m.slip_velocity[0] - dv[0], m.slip_velocity[1] - dv[1]) \
                <= (ON + 2) * sigma_d + 2 * rate * STEP_NS * 1e-9  # the reversal, timed
    after = [m for m in motions if m.t_ns > 1.5e9 + 2e9 * duration + 1e9 * END + 0.1e9]
    assert after and not any(m.slipping for m in after)


@settings(max_examples=examples(20), deadline=None, derandomize=True)
@given(twists, st.floats(0.0, 0.05), st.floats(0.0, 0.005), st.integers(0, 2 ** 16))
def test_an_imu_that_agrees_never_says_slip(twist, accel_noise, gyro_noise, seed):
    stream = Stream(twist, still, (accel_noise, gyro_noise), (0.3, 0.2, -0.02), seed)
    motions = stream.run(5.0)
    assert not any(m.slipping for m in motions)
    assert stream.path.covariance.var_xy == stream.path.covariance.var_yaw == 0.0


def test_the_heading_is_the_gyros_while_the_base_slides():
    """Wheels turning at 1 rad/s, the body at 0.7 (a spin that slides): the gyro's yaw."""
    stream = Stream((0.0, 0.0, 1.0), still)
    stream.run(1.0)
    p = stream.path
    yaw0 = p.pose.yaw
    # from now on the gyro says 0.7 rad/s
    stream.twist = (0.0, 0.0, 1.0)
    gyro = 0.7
    t = int(1.0e9)
    for i in range(1, 101):
        t += STEP_NS
        p.imu(ImuSample(t, gyro, 0.0, 0.0), t)
        if i % 2 == 0:
            w = KIN.wheel_speeds(0.0, 0.0, 1.0)
            stream.q = [q + x * DT_NS * 1e-9 for q, x in zip(stream.q, w)]
            p.update(Sample(t, JOINTS, stream.q, w), t)
    assert p.detector.slipping
    turned = math.remainder(p.pose.yaw - yaw0, 2 * math.pi)
    # the gyro's 0.35 rad over the 0.5 s, less the first interval (before it was seen)
    assert abs(turned - gyro * 0.5) <= (1.0 - gyro) * 0.02
    assert p.pose.wz == pytest.approx(gyro)
    assert p.covariance.var_yaw > 0.0 and p.covariance.twist_w > 0.0


@pytest.mark.parametrize('delay_ms', [0, 3, 30, 120])
def test_an_imu_late_gives_the_same(delay_ms):
    """The IMU's samples arrive late (a queue): the intervals wait for them."""
    slide = ramp(1.0, 2.0, 0.15, 0.5)
    ref = Stream((0.2, 0.1, 0.3), slide, (0.01, 0.001), seed=5)
    late = Stream((0.2, 0.1, 0.3), slide, (0.01, 0.001), seed=5,
                  imu_delay_ns=delay_ms * 1_000_000)
    a = ref.run(2.0) + ref.flush()
    b = late.run(2.0) + late.flush()
    assert any(m.slipping for m in a)
    assert [(m.t_ns, m.slipping, m.slip_velocity) for m in a] == \
        [(m.t_ns, m.slipping, m.slip_velocity) for m in b]
    # a correction moves the pose at its heading when it comes: late by the delay, turned
    # by the yaw rate times it
    pa, pb = ref.path.pose, late.path.pose
    turned = 0.3 * delay_ms * 1e-3
    slid = sum(math.hypot(*m.slip_velocity) * m.dt for m in a if m.slipping)
    allowed = slid * turned + 1e-5
    assert math.hypot(pa.x - pb.x, pa.y - pb.y) <= allowed
    assert pa.yaw == pytest.approx(pb.yaw, abs=1e-5)


def test_without_imu_samples_the_wheels_are_judged_alone():
    """The IMU stops: after its timeout each interval is judged at once, by the residual."""
    stream = Stream((0.3, 0.0, 0.0), still, imu_until_ns=int(1.0e9))
    motions = stream.run(2.0)
    late = [m for m in motions if m.t_ns > 1.6e9]
    assert late and not any(m.imu for m in late)
    det = stream.path.detector
    # one wheel slips: the residual (a rim speed of 0.05 m/s) says so
    assert det.slipping is False
    t = int(2.0e9)
    w = KIN.wheel_speeds(0.3, 0.0, 0.0)
    for k in range(1, 6):
        w_slip = list(w)
        w_slip[0] += 1.0
        stream.q = [q + x * DT_NS * 1e-9 for q, x in zip(stream.q, w_slip)]
        stream.path.update(Sample(t + k * DT_NS, JOINTS, stream.q, w_slip), t + k * DT_NS)
    assert det.slipping
    assert det.slip == pytest.approx(0.5 * GEOMETRY[0])   # |n . (1, 0, 0, 0)| r


def test_a_bad_imu_sample_is_dropped_and_changes_nothing():
    stream = Stream((0.3, 0.0, 0.0), still)
    stream.run(1.0)
    p = stream.path
    pose = (p.pose.x, p.pose.y, p.pose.yaw)
    newest = p.detector.imu_newest_ns
    assert p.imu(ImuSample(int(1.1e9), math.nan, 0.0, 0.0), int(1.1e9)) == \
        FeedbackPath.IMU_NOT_FINITE
    assert p.imu(ImuSample(int(1.1e9), 0.0, math.inf, 0.0), int(1.1e9)) == \
        FeedbackPath.IMU_NOT_FINITE
    assert (p.pose.x, p.pose.y, p.pose.yaw) == pose and p.detector.imu_newest_ns == newest


def test_an_imu_clock_that_went_back_starts_a_new_record():
    """A restarted simulation: both clocks go back; the IMU's samples are taken again."""
    det = SlipDetector(KIN, 500_000_000, imu=True)
    judged = []
    for t0 in (10 ** 10, 0):
        for i in range(1, 400):
            det.imu(ImuSample(t0 + i * STEP_NS))
            judged += det.motions
            if i % 2 == 0:
                det.wheels(t0 + i * STEP_NS, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
                judged += det.motions
    late = [m for m in judged if m.t_ns < 10 ** 10]
    assert len(late) >= 190 and all(m.imu for m in late)


def test_the_thresholds_are_as_documented():
    """The constants the docs quote (docs/interface.md's slip model)."""
    assert (ON, OFF, END, LEAK, WARM) == (5.0, 3.0, 0.03, 0.1, 0.5)


# The covariance model -------------------------------------------------------------------

def judged(slipping, imu, dt=0.01, sigma_slide=0.0, sigma_yaw_rate=0.0, residual=0.0):
    return Motion(0, dt, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, slipping, False, imu,
                  sigma_slide=sigma_slide, sigma_yaw_rate=sigma_yaw_rate, residual=residual)


def test_the_covariance_grows_with_a_slip_the_wheels_see():
    """One wheel's slip of 2 rad/s (residual 1): r / 4 of it on each axis, alike throughout."""
    cov = SlipCovariance(KIN)
    r, k = GEOMETRY[0], KIN.k
    for _ in range(10):
        cov.add(judged(True, False, residual=1.0), 0.0)
    u = 0.5 * r * 1.0
    assert math.sqrt(cov.var_xy) == pytest.approx(10 * u * 0.01)
    assert math.sqrt(cov.var_yaw) == pytest.approx(10 * u / k * 0.01)
    base = [0.001, 0.002, 1e6, 1e6, 1e6, 0.01]
    twist = cov.twist_covariance(base)
    assert twist[0] == pytest.approx(0.001 + u * u) and twist[7] == pytest.approx(0.002 + u * u)
    assert twist[35] == pytest.approx(0.01 + (u / k) ** 2)
    assert [twist[i] for i in (14, 21, 28)] == [1e6] * 3
    assert sum(twist) == pytest.approx(sum(twist[::7]))        # diagonal
    cov.add(judged(False, False), 0.0)                         # it ends: the twist's back
    assert cov.twist_covariance(base) == [v if i % 7 == 0 and i // 7 < 6 else 0.0
                                          for i, v in enumerate(
                                              [base[i // 7] if i % 7 == 0 else 0.0
                                               for i in range(36)])]
    grown = cov.var_xy
    assert cov.pose_covariance(base)[0] == pytest.approx(0.001 + grown)
    cov.reset()
    assert cov.pose_covariance(base)[::7] == base


def test_the_covariance_grows_with_a_slide_the_imu_sees_and_the_heading_spreads_it():
    cov = SlipCovariance(KIN)
    sigma_d, sigma_g = 0.002, 0.001
    for _ in range(20):
        cov.add(judged(True, True, sigma_slide=sigma_d, sigma_yaw_rate=sigma_g), 0.0)
    assert cov.var_xy == pytest.approx(20 * 2 * LEAK * sigma_d ** 2 * 0.01)
    assert cov.var_yaw == pytest.approx(20 * (sigma_g * 0.01) ** 2)
    assert cov.twist_v == sigma_d ** 2 and cov.twist_w == 2 * sigma_g ** 2
    # then 1 s at 0.5 m/s on the floor: the heading's error moves the position
    std_xy, std_yaw = math.sqrt(cov.var_xy), math.sqrt(cov.var_yaw)
    for _ in range(100):
        cov.add(judged(False, True), 0.5)
    assert math.sqrt(cov.var_xy) == pytest.approx(std_xy + 0.5 * std_yaw * 1.0)
    assert cov.var_yaw == pytest.approx(std_yaw ** 2) and cov.twist_v == cov.twist_w == 0.0
