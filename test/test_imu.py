"""
The IMU model alone (physics/imu.py): against motions whose readings are known exactly.

Each test hands the model the steps of a motion written out here (a spin, a ramp, an arc)
as the pose integrates them, and compares its readings with the rigid-body kinematics of
that motion; the bounds are the step's own (the frame turns by the last step's wz h) and
rounding. The noise is checked against its parameters over many bases at once, with
bounds from the sampling distributions (five standard deviations).
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.physics.fleet import Fleet
from mecanum_base.physics.fleet_process import FleetProcess
from mecanum_base.physics.imu import covariances, GRAVITY, Imu, ImuConfig, Readings
import numpy as np
import pytest

H = 1e-3  # the default physics step [s]
EPS = np.finfo(float).eps
QUIET = {'imu_gyro_noise': 0.0, 'imu_gyro_bias': 0.0, 'imu_gyro_bias_walk': 0.0,
         'imu_accel_noise': 0.0, 'imu_accel_bias': 0.0, 'imu_accel_bias_walk': 0.0}


def params(**over):
    """Return a base's parameters as the schema gives them (the IMU's and what it reads)."""
    p = {'imu_rate': 200.0, 'imu_pose': [0.0, 0.0, 0.0, 0.0], 'imu_gyro_noise': 4.887e-5,
         'imu_gyro_bias': 8.727e-3, 'imu_gyro_bias_walk': 1.5e-6,
         'imu_accel_noise': 6.865e-4, 'imu_accel_bias': 0.1961,
         'imu_accel_bias_walk': 2.5e-5, 'imu_orientation': False, 'noise_seed': 0,
         'dynamics_model': 'paper', 'center_of_mass': [0.0, 0.0, 0.1]}
    p.update(over)
    return p


def constant(twist, steps, n=1):
    """Return the moves of a constant base_link twist: (steps, 3, n)."""
    return np.broadcast_to(np.asarray(twist, dtype=float)[None, :, None] * H,
                           (steps, 3, n)).copy()


def imu_of(p, twist=(0.0, 0.0, 0.0), n=1, yaw=0.0):
    imu = Imu(H)
    for _ in range(n):
        imu.add(p, twist, yaw)
    return imu


def turned(yaw, v):
    """Express a base_link vector (x, y) in imu_link (its yaw in base_link)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * v[0] + s * v[1], -s * v[0] + c * v[1]


def test_at_rest_it_reads_gravity_on_z_and_no_rate():
    imu = imu_of(params(**QUIET))
    r = imu.take(0.0, constant((0, 0, 0), 1000))
    assert len(r) == 200
    assert np.all(r.angular_velocity == 0.0)
    assert np.all(r.linear_acceleration == [0.0, 0.0, GRAVITY])
    # samples every 5 steps, stamped at the end of their interval
    assert np.allclose(r.time, H * 5 * np.arange(1, 201), rtol=0, atol=1e-12)
    assert np.all(np.isnan(r.yaw))


@pytest.mark.parametrize('pose', [[0.3, -0.1, 0.05, 0.0], [-0.2, 0.25, 0.0, 0.7]])
@pytest.mark.parametrize('wz', [0.8, -3.0])
def test_a_spin_reads_the_yaw_rate_and_the_centripetal_force_at_its_offset(pose, wz):
    """About base_link's origin: w_z = the yaw rate, f = -wz^2 p (towards the axis)."""
    imu = imu_of(params(imu_pose=pose, **QUIET), (0, 0, wz))
    r = imu.take(0.0, constant((0, 0, wz), 400))
    assert np.all(np.abs(r.angular_velocity[:, 2] - wz) <= 8 * EPS * abs(wz))
    assert np.all(r.angular_velocity[:, :2] == 0.0)
    fx, fy = turned(pose[3], (-wz * wz * pose[0], -wz * wz * pose[1]))
    bound = 64 * EPS * wz * wz * math.hypot(pose[0], pose[1]) / (abs(wz) * H)
    assert np.all(np.abs(r.linear_acceleration[:, 0] - fx) <= bound)
    assert np.all(np.abs(r.linear_acceleration[:, 1] - fy) <= bound)
    assert np.all(r.linear_acceleration[:, 2] == GRAVITY)


def test_a_spin_about_base_link_of_a_body_off_centre_is_the_same_at_the_imu():
    """
    A centre of mass off base_link: the reference point moves, the IMU's point does not care.

    The model's acceleration of c in a steady spin is the step's (the frame turns by
    theta = wz h): -wz^2 c sin(theta)/theta + wz (1 - cos theta)/h z x c, off the
    continuous -wz^2 c by at most wz^2 |c| (theta/2 + theta^2/6).
    """
    wz, pose, com = 2.0, [0.1, 0.05, 0.0, 0.0], [0.04, -0.03, 0.1]
    imu = imu_of(params(imu_pose=pose, dynamics_model='rigid_body', center_of_mass=com,
                        **QUIET), (0, 0, wz))
    r = imu.take(0.0, constant((0, 0, wz), 100))
    theta = wz * H
    bound = wz * wz * math.hypot(com[0], com[1]) * (theta / 2 + theta ** 2 / 6) + 1e-9
    assert np.all(np.abs(r.linear_acceleration[:, 0] + wz * wz * pose[0]) <= bound)
    assert np.all(np.abs(r.linear_acceleration[:, 1] + wz * wz * pose[1]) <= bound)


@pytest.mark.parametrize('yaw', [0.0, 0.5, -2.0])
def test_a_ramp_reads_its_acceleration(yaw):
    """From rest at a = (0.7, -0.4) m/s^2 without turning: f = a at every point, + g."""
    a = np.array([0.7, -0.4])
    steps = 1000
    v = a[None] * (H * np.arange(1, steps + 1))[:, None]                # after each step
    moves = np.zeros((steps, 3, 1))
    moves[:, :2, 0] = v * H
    imu = imu_of(params(imu_pose=[0.2, 0.1, 0.0, yaw], **QUIET))
    r = imu.take(0.0, moves)
    fx, fy = turned(yaw, a)
    # the velocities v = move / h carry rounding of |v| eps, differenced over h
    bound = 8 * EPS * np.max(np.abs(v)) / H
    assert np.all(np.abs(r.linear_acceleration[:, 0] - fx) <= bound)
    assert np.all(np.abs(r.linear_acceleration[:, 1] - fy) <= bound)
    assert np.all(r.angular_velocity == 0.0)


@settings(max_examples=examples(60), deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-4.0, 4.0),
       st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi))
def test_a_steady_arc_reads_its_centripetal_force_at_any_point(vx, vy, wz, px, py, yaw):
    """
    A constant twist (v, wz) of base_link: the point p accelerates by wz z x v - wz^2 p.

    The model's step turns the frame by theta = wz h: its acceleration of base_link is
    ((1 - cos theta) v + sin theta z x v) / h, off wz z x v by at most
    |wz| |v| (|theta| / 2 + theta^2 / 6); the lever arm's -wz^2 p is exact.
    """
    imu = imu_of(params(imu_pose=[px, py, 0.0, yaw], **QUIET), (vx, vy, wz))
    r = imu.take(0.0, constant((vx, vy, wz), 50))
    ax, ay = -wz * vy - wz * wz * px, wz * vx - wz * wz * py
    fx, fy = turned(yaw, (ax, ay))
    theta = abs(wz) * H
    speed = math.hypot(vx, vy)
    bound = abs(wz) * speed * (theta / 2 + theta ** 2 / 6) + 1e-10 * (1 + speed / H)
    assert np.all(np.abs(r.linear_acceleration[:, 0] - fx) <= bound)
    assert np.all(np.abs(r.linear_acceleration[:, 1] - fy) <= bound)
    assert np.all(np.abs(r.angular_velocity[:, 2] - wz) <= 1e-12 * (1 + abs(wz)))


def test_the_angular_acceleration_reaches_an_offset_point():
    """Spun up from rest at alpha: f = alpha (-p_y, p_x) - wz^2 p, at each step's end."""
    alpha, p = 5.0, (0.2, -0.1)
    steps = 200
    w = alpha * H * np.arange(1, steps + 1)
    moves = np.zeros((steps, 3, 1))
    moves[:, 2, 0] = w * H
    imu = imu_of(params(imu_pose=[p[0], p[1], 0.0, 0.0], imu_rate=1000.0, **QUIET))
    r = imu.take(0.0, moves)
    assert len(r) == steps
    fx = -alpha * p[1] - w * w * p[0]
    fy = alpha * p[0] - w * w * p[1]
    bound = 1e-10
    assert np.all(np.abs(r.linear_acceleration[:, 0] - fx) <= bound)
    assert np.all(np.abs(r.linear_acceleration[:, 1] - fy) <= bound)


def test_the_gyro_integrates_to_the_heading_turned():
    """The mean of wz over a sample is the turn over it: the sum of z rates T = the yaw."""
    rng = np.random.default_rng(3)
    moves = np.zeros((997, 3, 1))
    moves[:, 2, 0] = rng.uniform(-2, 2, 997) * H
    imu = imu_of(params(**QUIET))
    r = imu.take(0.0, moves)
    T = 5 * H
    turned_by = moves[:len(r) * 5, 2, 0].sum()
    assert abs(r.angular_velocity[:, 2].sum() * T - turned_by) <= 1e-13


def test_the_samples_do_not_depend_on_how_the_steps_come():
    """Steps in one call, in periods, in odd chunks: the same readings, bit for bit."""
    rng = np.random.default_rng(7)
    moves = rng.normal(0.0, 1e-3, (600, 3, 1))
    p = params(imu_pose=[0.1, 0.2, 0.0, 0.3], imu_orientation=True)
    whole = imu_of(p).take(0.0, moves)
    for chunk in (10, 3, 7, 1):
        imu, parts = imu_of(p), []
        for i in range(0, 600, chunk):
            parts.append(imu.take(i * H, moves[i:i + chunk]).rows())
        rows = np.concatenate(parts)
        assert rows.shape == whole.rows().shape
        assert np.array_equal(rows[:, 2:], whole.rows()[:, 2:], equal_nan=True), chunk
        assert np.allclose(rows[:, 1], whole.rows()[:, 1], rtol=0, atol=1e-12)


def test_each_base_reads_what_it_would_alone():
    """Bases side by side (the robot axis): each exactly as alone, seeds and rates its own."""
    rng = np.random.default_rng(11)
    moves = rng.normal(0.0, 1e-3, (300, 3, 3))
    ps = [params(noise_seed=1), params(noise_seed=2, imu_rate=300.0,
                                       imu_pose=[0.1, 0, 0, 1.0]),
          params(noise_seed=1, dynamics_model='roller_contact', center_of_mass=[0.02, 0, 0.1])]
    imu = Imu(H)
    for p in ps:
        imu.add(p)
    together = imu.take(0.0, moves)
    for i, p in enumerate(ps):
        alone = imu_of(p).take(0.0, moves[:, :, i:i + 1])
        mine = together.of_robot(i)
        assert np.array_equal(mine.rows()[:, 1:], alone.rows()[:, 1:], equal_nan=True)
    assert len(together.of_robot(1)) == 300 // 3  # 300 Hz: every 3 steps (333.3 Hz)


def test_the_same_seed_gives_the_same_readings_and_another_seed_others():
    moves = constant((0.1, 0, 0.2), 200)
    a = imu_of(params(noise_seed=5)).take(0.0, moves).rows()
    b = imu_of(params(noise_seed=5)).take(0.0, moves).rows()
    c = imu_of(params(noise_seed=6)).take(0.0, moves).rows()
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(a, c, equal_nan=True)


def _errors(p, samples, n):
    """Return readings minus the truth at rest, (samples, 6, n), of n bases (seeds 0..n-1)."""
    imu = Imu(H)
    for i in range(n):
        imu.add(dict(p, noise_seed=i))
    steps = samples * 5
    r = imu.take(0.0, constant((0, 0, 0), steps, n))
    e = np.column_stack((r.angular_velocity, r.linear_acceleration - [0, 0, GRAVITY]))
    return e.reshape(samples, n, 6).transpose(0, 2, 1)


def test_white_noise_has_the_variance_of_its_density_over_a_sample():
    """sigma^2 = density^2 / T (T = 5 ms): the sample variance of M readings within 5 sd."""
    p = params(imu_gyro_bias=0.0, imu_gyro_bias_walk=0.0, imu_accel_bias=0.0,
               imu_accel_bias_walk=0.0)
    e = _errors(p, 50, 400)                          # 20000 readings per axis
    T = 5 * H
    for axis, density in enumerate([p['imu_gyro_noise']] * 3 + [p['imu_accel_noise']] * 3):
        x = e[:, axis].ravel()
        sigma2 = density ** 2 / T
        m = len(x)
        assert abs(x.mean()) <= 5 * math.sqrt(sigma2 / m)
        assert abs(x.var() / sigma2 - 1.0) <= 5 * math.sqrt(2.0 / (m - 1))


def test_the_turn_on_bias_spreads_over_bases_as_its_parameter():
    """Each base's bias b0 ~ N(0, sigma_b^2), held: over 2000 bases, its variance within 5 sd."""
    p = params(imu_gyro_noise=0.0, imu_gyro_bias_walk=0.0, imu_accel_noise=0.0,
               imu_accel_bias_walk=0.0)
    e = _errors(p, 3, 2000)
    assert np.all(e[0] == e[-1])                     # held
    for axis, sigma in enumerate([p['imu_gyro_bias']] * 3 + [p['imu_accel_bias']] * 3):
        b = e[0, axis]
        assert abs(b.var() / sigma ** 2 - 1.0) <= 5 * math.sqrt(2.0 / (len(b) - 1))


def test_the_bias_walks_as_its_parameter():
    """b_k - b_0 ~ N(0, sigma_w^2 k T): after 400 samples (2 s), over 2000 bases, within 5 sd."""
    p = params(imu_gyro_noise=0.0, imu_gyro_bias=0.0, imu_accel_noise=0.0,
               imu_accel_bias=0.0)
    k = 400
    e = _errors(p, k, 2000)
    T = 5 * H
    for axis, sigma in enumerate([p['imu_gyro_bias_walk']] * 3 + [p['imu_accel_bias_walk']] * 3):
        d = e[-1, axis] - e[0, axis]                 # k - 1 increments
        var = sigma ** 2 * (k - 1) * T
        assert abs(d.var() / var - 1.0) <= 5 * math.sqrt(2.0 / (len(d) - 1))
        # and it is a walk: increments independent, the half-way point has half the variance
        half = e[k // 2, axis] - e[0, axis]
        assert abs(half.var() / (sigma ** 2 * (k // 2) * T) - 1.0) <= 5 * math.sqrt(
            2.0 / (len(half) - 1))


def test_the_covariances_are_the_variances_of_a_reading():
    p = params()
    gyro, accel = covariances(p, H)
    T = 5 * H
    assert gyro[0] == gyro[4] == gyro[8] == pytest.approx(
        p['imu_gyro_noise'] ** 2 / T + p['imu_gyro_bias'] ** 2)
    assert accel[0] == pytest.approx(p['imu_accel_noise'] ** 2 / T + p['imu_accel_bias'] ** 2)
    assert sum(abs(v) for i, v in enumerate(gyro) if i % 4) == 0.0


def test_the_orientation_is_the_start_yaw_and_the_gyro_integrated():
    wz, yaw0, imu_yaw = 0.5, 1.0, 0.25
    p = params(imu_orientation=True, imu_pose=[0, 0, 0, imu_yaw])
    imu = imu_of(p, (0, 0, wz), yaw=yaw0)
    r = imu.take(0.0, constant((0, 0, wz), 2000))
    T = 5 * H
    expected = yaw0 + imu_yaw + np.cumsum(r.angular_velocity[:, 2]) * T
    assert np.allclose(r.yaw, (expected + math.pi) % (2 * math.pi) - math.pi, atol=1e-12)
    true = yaw0 + imu_yaw + wz * r.time
    t = r.time
    var = (p['imu_gyro_bias'] * t) ** 2 + p['imu_gyro_noise'] ** 2 * t + \
        p['imu_gyro_bias_walk'] ** 2 * t ** 3 / 3
    assert np.allclose(r.yaw_variance, var)
    # the error is the integrated bias, within what the variance says (5 sd at the end)
    err = (r.yaw - true + math.pi) % (2 * math.pi) - math.pi
    assert abs(err[-1]) <= 5 * math.sqrt(var[-1])


def test_rate_zero_reads_nothing_and_a_rate_is_whole_steps():
    assert len(imu_of(params(imu_rate=0.0)).take(0.0, constant((0, 0, 1), 100))) == 0
    assert ImuConfig.of(params(imu_rate=0.0), H).sample_steps == 0
    assert ImuConfig.of(params(imu_rate=300.0), H).sample_steps == 3
    assert ImuConfig.of(params(imu_rate=5000.0), H).sample_steps == 1   # at most every step


def test_reconfiguring_carries_the_state_on():
    """A new rate starts a sample; a new seed new noise; the motion's last step is kept."""
    p = params(**QUIET)
    imu = imu_of(p, (0, 0, 1.0))
    imu.take(0.0, constant((0, 0, 1.0), 7))
    imu.configure(0, dict(p, imu_rate=100.0))
    r = imu.take(7 * H, constant((0, 0, 1.0), 25))
    assert np.allclose(r.time, 7 * H + 10 * H * np.arange(1, 3))
    assert np.allclose(r.angular_velocity[:, 2], 1.0)
    imu.configure(0, dict(p, imu_rate=100.0, imu_pose=[0.1, 0, 0, 0]), 2 * H)  # new step
    r = imu.take(32 * H, constant((0, 0, 1.0), 10) * 2)
    assert len(r) == 2 and np.allclose(r.linear_acceleration[:, 0], -0.1)


def test_readings_travel_as_rows():
    r = imu_of(params(imu_orientation=True)).take(0.0, constant((0.2, 0, 0.1), 100))
    back = Readings.from_rows(np.frombuffer(r.rows().tobytes()))
    assert np.array_equal(back.rows(), r.rows(), equal_nan=True)


# Through the body models: the IMU on a simulated base, against the body's true motion ----

KIN = MecanumKinematics(0.05, 0.2, 0.15)
NO_NOISE = dict.fromkeys(QUIET, 0.0)


def fleet_of(*robots):
    """Return a Fleet of bases with the given parameters (the schema's defaults else)."""
    return Fleet([dict(r) for r in robots])


def drive(fleet, twist, periods, i=0):
    """Command base i's wheels for a body twist; return its true twists after each period."""
    fleet.set_setpoint(i, KIN.inverse(*twist))
    out = []
    for _ in range(periods):
        fleet.advance()
        out.append(fleet.twists()[i].copy())
    return np.array(out)


@pytest.mark.parametrize('model', ['rigid_body', 'roller_contact'])
def test_the_imu_reads_the_body_models_own_acceleration(model):
    """At the centre of mass, every step (imu_rate = physics_rate): the model's accel."""
    com = [0.03, -0.02, 0.1]
    f = fleet_of(dict(NO_NOISE, dynamics_model=model, friction_coefficient=0.3,
                      center_of_mass=com, imu_rate=1000.0, feedback_rate=1000.0,
                      imu_pose=[com[0], com[1], 0.0, 0.0]))
    f.set_setpoint(0, KIN.inverse(0.6, 0.4, 1.5))   # slides at mu 0.3: the general path too
    body, accel, speed = f.bases[0].body, [], []
    for _ in range(400):
        f.advance()
        accel.append(body.accel.copy())
        speed.append(np.abs(body.nu[:3]).max())
    r = f.take_imu()
    assert len(r) == 400
    # velocities rounded to eps |v| as displacements v h, differenced over h
    bound = 32 * EPS * (max(speed) + 1.0) / f.h
    assert np.max(np.abs(r.linear_acceleration[:, :2] - np.array(accel))) <= bound
    counts = f.counts()     # the general path too: torques saturated, (roller_contact) slid
    assert counts.saturated_steps.sum() > 0
    assert model == 'rigid_body' or counts.slip_steps.sum() > 0


def test_a_spin_reads_the_yaw_rate_and_the_centripetal_force_on_the_base():
    """rigid_body spun about its centre at 1.5 rad/s: gyro z = the true wz, f = -wz^2 p."""
    pose = [0.12, -0.08, 0.03, 0.4]
    f = fleet_of(dict(NO_NOISE, dynamics_model='rigid_body', imu_pose=pose,
                      center_of_mass=[0.0, 0.0, 0.1]))
    truth = drive(f, (0.0, 0.0, 1.5), 300)                        # 3 s: settled
    r = f.take_imu()
    late = r.time > 2.0 + 1e-9
    wz = truth[200:, 2]
    assert np.ptp(wz) <= 1e-6 and abs(wz.mean() - 1.5) <= 1e-3     # steady
    assert np.all(np.abs(r.angular_velocity[late, 2] - wz.mean()) <= 1e-6)
    fx, fy = turned(pose[3], (-wz.mean() ** 2 * pose[0], -wz.mean() ** 2 * pose[1]))
    # the model's step turns the frame by wz h: centripetal off by wz^2 |p| wz h / 2 at most
    # (its centre of mass is base_link's origin); wz varies by 1e-6 over the stretch
    bound = wz.mean() ** 2 * math.hypot(pose[0], pose[1]) * (wz.mean() * f.h) + 1e-5
    assert np.all(np.abs(r.linear_acceleration[late, 0] - fx) <= bound)
    assert np.all(np.abs(r.linear_acceleration[late, 1] - fy) <= bound)


def test_a_ramp_reads_the_acceleration_of_the_true_motion():
    """roller_contact pulling at its friction limit: the mean f_x = the true dv/dt, each period."""
    f = fleet_of(dict(NO_NOISE, dynamics_model='roller_contact', friction_coefficient=0.2))
    truth = drive(f, (1.0, 0.0, 0.0), 40)
    r = f.take_imu()
    dv = np.diff(truth[:, 0]) / 0.01                               # period by period
    means = r.linear_acceleration[:, 0].reshape(-1, 2).mean(axis=1)[1:]
    assert np.all(np.abs(truth[:, 1:]) == 0.0)                     # straight: no turn
    assert np.max(np.abs(means - dv)) <= 1e-9 * (1.0 + np.max(np.abs(dv)))
    assert dv.min() > 1.0                                          # it ramps, at 1.45 m/s^2


def test_the_accelerometer_sees_the_slide_the_wheels_do_not():
    """
    On mu 0.1 the base at 0.6 m/s is stopped: the wheels stop, the body slides on.

    The wheels' speeds say the base stopped within a few periods; the accelerometer reads the
    body decelerating by friction. Its bias (the defaults': 0.2 m/s^2 a sigma, larger than
    the errors that matter here) is taken out as a user would, from a second at rest before
    driving; its readings integrated from the speed at the stop then give the true speed as
    the base slides, within the errors left (5 sd): the estimate's, n T sd(mean of M), the
    walk's since the rest, and the white noise summed, sqrt(n) T sigma.
    """
    f = fleet_of({'dynamics_model': 'roller_contact', 'friction_coefficient': 0.1})
    for _ in range(100):                                           # 1 s at rest
        f.advance()
    rest = f.take_imu()
    M = len(rest)
    bias = rest.linear_acceleration[:, 0].mean()
    drive(f, (0.6, 0.0, 0.0), 600)                                 # gently up to speed
    f.take_imu()
    v0 = f.twists()[0, 0]
    assert abs(v0 - 0.6) < 0.01
    truth, wheels = [], []
    f.set_setpoint(0, (0.0, 0.0, 0.0, 0.0))
    for _ in range(60):
        f.advance()
        truth.append(f.twists()[0, 0])
        wheels.append(KIN.forward(f.feedback().velocities[0])[0])
    r = f.take_imu()
    truth, wheels = np.array(truth), np.array(wheels)
    sliding = truth > 0.05
    assert sliding[:20].all() and np.all(wheels[5:20] < 0.5 * truth[5:20])  # the wheels lag
    p = f.bases[0].p
    T = 0.005
    v_imu = v0 + np.cumsum(r.linear_acceleration[:, 0] - bias) * T  # the IMU's speed
    v_imu_period = v_imu[1::2]                                      # at each period's end
    white = p['imu_accel_noise'] / math.sqrt(T)                     # a reading's noise sd
    n = np.arange(1, len(v_imu_period) + 1) * 2
    since = f.time - 0.5                                            # from the rest's middle
    bias_sd = math.sqrt(white ** 2 / M + p['imu_accel_bias_walk'] ** 2 * since)
    bound = 5 * (n * T * bias_sd + np.sqrt(n) * T * white)
    slide = np.flatnonzero(sliding)
    assert np.all(np.abs(v_imu_period[slide] - truth[slide]) <= bound[slide])
    # the wheels are off by far more: they say it stopped
    assert np.all(np.abs(wheels[slide[5:]] - truth[slide[5:]]) > 10 * bound[slide[5:]])
    # and the deceleration read is the floor's: each locked wheel slides along its roller's
    # axis (mu N) and rolls across it (c_rr N), both at 45 degrees to x: (mu + c_rr) g / sqrt 2
    read = r.linear_acceleration[2:2 * len(slide) - 2, 0] - bias
    decel = (p['friction_coefficient'] + p['rolling_resistance']) * GRAVITY / math.sqrt(2.0)
    assert abs(read.mean() + decel) <= 5 * (bias_sd + white / math.sqrt(len(read)))


def test_each_base_of_a_fleet_reads_what_it_would_alone():
    """Bases stepped as arrays (the fast paths' batches): each base's readings bit for bit."""
    robots = [{'dynamics_model': 'roller_contact', 'noise_seed': i, 'friction_coefficient': 0.3,
               'imu_pose': [0.05 * i, 0.0, 0.0, 0.1 * i]} for i in range(10)]
    together = fleet_of(*robots)
    together.min_batch = 2
    for i in range(10):
        together.set_setpoint(i, KIN.inverse(0.3, 0.1 * i - 0.5, 0.5))
    for _ in range(60):
        together.advance()
    both = together.take_imu()
    for i, p in enumerate(robots):
        alone = fleet_of(p)
        alone.set_setpoint(0, KIN.inverse(0.3, 0.1 * i - 0.5, 0.5))
        for _ in range(60):
            alone.advance()
        mine, its = both.of_robot(i).rows(), alone.take_imu().rows()
        assert np.array_equal(mine[:, 1:], its[:, 1:], equal_nan=True), i


@pytest.mark.integration  # a process of its own
def test_the_physics_process_gives_the_fleets_readings_bit_for_bit():
    """The physics process (FleetProcess): the same readings, each in the period it ends in."""
    p = {'dynamics_model': 'rigid_body', 'imu_rate': 300.0, 'imu_orientation': True}
    here, moved = fleet_of(p, dict(p, noise_seed=4)), fleet_of(p, dict(p, noise_seed=4))
    for fleet in (here, moved):
        fleet.set_setpoint(0, KIN.inverse(0.2, 0.0, 1.0))   # before: the same motion
    there = FleetProcess(moved)
    try:
        for k in range(40):
            here.advance()
            there.advance()
            a, b = here.take_imu().rows(), there.take_imu().rows()
            # bit for bit, but the time: the sum of the steps in other batches (rounding);
            # the stamps in ns the same
            assert np.array_equal(a[:, 2:], b[:, 2:], equal_nan=True), k
            assert np.array_equal(a[:, 0], b[:, 0])
            assert np.array_equal(np.round(a[:, 1] * 1e9), np.round(b[:, 1] * 1e9)), k
            assert np.all(b[:, 1] <= there.time + 1e-9)
    finally:
        there.close()


def test_an_imu_turned_on_while_moving_reads_the_motion_from_its_first_reading():
    """Off (imu_rate 0) nothing is recorded; on at run time, its first reading is the spin's."""
    pose = [0.1, 0.0, 0.0, 0.0]
    f = fleet_of(dict(NO_NOISE, dynamics_model='rigid_body', imu_rate=0.0, imu_pose=pose))
    truth = drive(f, (0.0, 0.0, 1.5), 300)
    assert f.bases[0].moves is None and len(f.take_imu()) == 0
    t_on, wz = f.time, truth[-1, 2]
    assert f.configure(0, imu_rate=200.0) == ['imu_rate']
    f.advance()
    r = f.take_imu()
    assert np.allclose(r.time, t_on + 5e-3 * np.arange(1, 3), rtol=0, atol=1e-12)
    assert np.all(np.abs(r.angular_velocity[:, 2] - wz) <= 1e-6)
    # settled: the centripetal force at its point, off by wz^2 |p| wz h (the step's turn)
    bound = wz * wz * pose[0] * wz * f.h + 1e-5
    assert np.all(np.abs(r.linear_acceleration[:, 0] + wz * wz * pose[0]) <= bound)
    f.configure(0, imu_rate=0.0)
    assert f.bases[0].moves is None
