"""
Odometry: the SE(2) integration against closed forms, and WheelOdometry's two paths.

For a constant body twist the robot moves on a circle (or a line), so the exact pose is
known in closed form; the integration is exact for a constant twist, so the only error
allowed is floating-point rounding, bounded here by a few ulps per step.
"""

import cmath
import math

from hypothesis import given, settings
from hypothesis import strategies as st
from mecanum_base.kinematics import MecanumKinematics, NULL_DIRECTION
from mecanum_base.odometry import Odometry, se2_exp, WheelOdometry, wrap_angle
import numpy as np
import pytest

EPS = np.finfo(float).eps


def closed_form(vx, vy, wz, t, x0=0.0, y0=0.0, yaw0=0.0):
    """Pose after t seconds of the constant body twist, from the pose (x0, y0, yaw0)."""
    th = wz * t
    if wz == 0.0:
        dx, dy = vx * t, vy * t
    else:
        dx = (vx * math.sin(th) - vy * (1.0 - math.cos(th))) / wz
        dy = (vx * (1.0 - math.cos(th)) + vy * math.sin(th)) / wz
    c, s = math.cos(yaw0), math.sin(yaw0)
    return x0 + c * dx - s * dy, y0 + s * dx + c * dy, yaw0 + th


def angle_diff(a, b):
    """Smallest signed difference between two angles."""
    return wrap_angle(a - b)


def step_tol(n, size):
    """Bound the rounding of n integration steps on poses of this size: ulps per step."""
    return 8 * EPS * n * max(size, 1.0)


speed = st.floats(-2.0, 2.0)
nonzero_rate = st.floats(0.05, 3.0).flatmap(lambda w: st.sampled_from([w, -w]))


@settings(max_examples=200, deadline=None)  # loops of up to 400 steps
@given(speed, speed, nonzero_rate, st.floats(0.001, 0.2), st.integers(1, 400))
def test_constant_twist_follows_the_circle(vx, vy, wz, dt, n):
    odo = Odometry()
    radius = math.hypot(vx, vy) / abs(wz)
    # centre of the circle in odom: the instantaneous centre of rotation at the start
    cx, cy = -vy / wz, vx / wz
    size = radius + math.hypot(cx, cy)
    for i in range(1, n + 1):
        odo.update_from_twist(vx, vy, wz, dt)
        assert math.hypot(odo.x - cx, odo.y - cy) == pytest.approx(
            radius, abs=step_tol(i, size))
    x, y, yaw = closed_form(vx, vy, wz, n * dt)
    assert odo.x == pytest.approx(x, abs=step_tol(n, size))
    assert odo.y == pytest.approx(y, abs=step_tol(n, size))
    assert angle_diff(odo.yaw, yaw) == pytest.approx(0.0, abs=step_tol(n, abs(yaw)))
    assert (odo.vx, odo.vy, odo.wz) == (vx, vy, wz)


@settings(deadline=None)
@given(speed, speed, st.floats(0.001, 0.5), st.integers(1, 300))
def test_straight_line(vx, vy, dt, n):
    odo = Odometry()
    for _ in range(n):
        odo.update_from_twist(vx, vy, 0.0, dt)
    t = n * dt
    assert odo.yaw == 0.0
    assert odo.x == pytest.approx(vx * t, abs=step_tol(n, abs(vx * t)))
    assert odo.y == pytest.approx(vy * t, abs=step_tol(n, abs(vy * t)))


@settings(deadline=None)
@given(st.floats(-5.0, 5.0), st.floats(0.001, 0.5), st.integers(1, 300))
def test_pure_rotation(wz, dt, n):
    odo = Odometry()
    for _ in range(n):
        odo.update_from_twist(0.0, 0.0, wz, dt)
    assert (odo.x, odo.y) == (0.0, 0.0)
    assert -math.pi <= odo.yaw < math.pi
    assert angle_diff(odo.yaw, wz * n * dt) == pytest.approx(0.0, abs=step_tol(n, 4.0))


@settings(deadline=None)
@given(speed, speed, st.floats(-3.0, 3.0), st.floats(0.01, 5.0), st.integers(2, 500))
def test_one_big_step_equals_many_small_steps(vx, vy, wz, t, n):
    big, small = Odometry(), Odometry()
    big.update_from_twist(vx, vy, wz, t)
    for _ in range(n):
        small.update_from_twist(vx, vy, wz, t / n)
    size = math.hypot(vx, vy) * t
    assert small.x == pytest.approx(big.x, abs=step_tol(n, size))
    assert small.y == pytest.approx(big.y, abs=step_tol(n, size))
    assert angle_diff(small.yaw, big.yaw) == pytest.approx(0.0, abs=step_tol(n, abs(wz * t)))


def _series(t):
    """sin(t)/t and (1 - cos t)/t by their Taylor series: exact in floats for |t| <= 1e-3."""
    t2 = t * t
    sinc = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0))
    cosc = t / 2.0 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
    return sinc, cosc


@pytest.mark.parametrize('theta', [1e-9, -1e-9, 3e-8, 1e-7, 1e-6, -5e-6, 9.99e-5, 1e-4,
                                   1.0001e-4, 3e-4, -7e-4, 1e-3])
def test_small_angle_limit_without_loss(theta):
    ux, uy = 0.7, -0.3
    sinc, cosc = _series(theta)
    dx, dy = se2_exp(ux, uy, theta)
    assert dx == pytest.approx(sinc * ux - cosc * uy, rel=4 * EPS)
    assert dy == pytest.approx(cosc * ux + sinc * uy, rel=4 * EPS)
    # the lateral offset of an arc is ux * theta / 2 to first order: kept to full precision
    # even where 1 - cos(theta) would cancel to nothing
    _, dy0 = se2_exp(1.0, 0.0, theta)
    assert dy0 == pytest.approx(theta / 2.0, rel=theta * theta / 12.0 + 4 * EPS)


@given(st.floats(1e-9, 1e-3), st.sampled_from([1, -1]))
def test_small_angle_matches_series(theta, sign):
    theta *= sign
    sinc, cosc = _series(theta)
    dx, dy = se2_exp(1.0, 1.0, theta)
    assert dx == pytest.approx(sinc - cosc, rel=8 * EPS)
    assert dy == pytest.approx(cosc + sinc, rel=8 * EPS)


def test_zero_twist_is_no_motion():
    assert se2_exp(0.0, 0.0, 0.0) == (0.0, 0.0)
    assert se2_exp(1.0, 2.0, 0.0) == (1.0, 2.0)


def test_euler_drifts_where_the_exponential_does_not():
    """
    Half a circle at 100 Hz: on the closed form exactly, where Euler is off by |v| dt.

    Euler (as ros2_controllers' mecanum_drive_controller integrates) steps along the tangent
    at the start of each interval, so its path is the chord polygon turned by half a step:
    off the arc by |exact displacement| * wz dt / 2, which is |v| dt after half a turn.
    """
    vx, vy, wz, dt = 1.0, 0.3, 1.0, 0.01
    n = int(round(math.pi / wz / dt))
    dt = math.pi / wz / n  # exactly half a revolution
    odo = Odometry()
    ex = ey = eyaw = 0.0
    for _ in range(n):
        odo.update_from_twist(vx, vy, wz, dt)
        ex += (vx * math.cos(eyaw) - vy * math.sin(eyaw)) * dt
        ey += (vx * math.sin(eyaw) + vy * math.cos(eyaw)) * dt
        eyaw += wz * dt
    x, y, _ = closed_form(vx, vy, wz, n * dt)
    ours = math.hypot(odo.x - x, odo.y - y)
    euler = math.hypot(ex - x, ey - y)
    assert ours < step_tol(n, 2.0)
    # Exactly (v, complex): Euler sums v dt e^(i k th), k < n, th = wz dt, n th = pi, to
    # -2 v dt / (e^(i th) - 1); the arc is -2 v / (i wz). Their difference has the length
    # 2 |v| dt |1 / (e^(i th) - 1) - 1 / (i th)| = |v| dt (1 + th^2 / 72 + ...).
    th = wz * dt
    gap = 1.0 / (cmath.exp(1j * th) - 1.0) - 1.0 / (1j * th)
    exact = 2.0 * math.hypot(vx, vy) * dt * abs(gap)
    assert euler == pytest.approx(exact, abs=step_tol(n, 2.0 * math.hypot(vx, vy) / wz))
    assert euler > 1e9 * ours


def test_quaternion_and_wrap():
    odo = Odometry()
    odo.update_from_twist(0.0, 0.0, 1.0, 3.0)
    x, y, z, w = odo.quaternion
    assert (x, y) == (0.0, 0.0)
    assert z * z + w * w == pytest.approx(1.0, abs=2 * EPS)
    assert 2 * math.atan2(z, w) == pytest.approx(3.0, abs=4 * EPS)
    odo.update_from_twist(0.0, 0.0, 1.0, 1.0)  # 4 rad wraps to 4 - 2 pi
    assert odo.yaw == pytest.approx(4.0 - 2 * math.pi, abs=8 * EPS)
    odo.reset()
    assert (odo.x, odo.y, odo.yaw, odo.vx, odo.vy, odo.wz) == (0.0,) * 6


# WheelOdometry ---------------------------------------------------------------------------

KIN = MecanumKinematics(0.05, 0.2, 0.15)


def feed(odo, twist, times, positions=True, velocities=True, q0=None, slip=0.0):
    """Play wheel feedback consistent with a constant body twist at the given times."""
    w = KIN.inverse(*twist) + slip * NULL_DIRECTION
    q0 = np.zeros(4) if q0 is None else q0
    t0 = times[0]
    reasons = []
    for t in times:
        q = q0 + w * (t - t0)
        reasons.append(odo.update(t, list(q) if positions else None,
                                  list(w) if velocities else None))
    return reasons


def pose_of(odo):
    """(x, y, yaw) of a WheelOdometry."""
    return odo.pose.x, odo.pose.y, odo.pose.yaw


def assert_pose(odo, expected, n, size=2.0):
    """Pose equal to the expected one, to the rounding of n steps."""
    x, y, yaw = pose_of(odo)
    assert x == pytest.approx(expected[0], abs=step_tol(n, size))
    assert y == pytest.approx(expected[1], abs=step_tol(n, size))
    assert angle_diff(yaw, expected[2]) == pytest.approx(0.0, abs=step_tol(n, size))


@pytest.mark.parametrize('positions, velocities', [(True, True), (True, False), (False, True)])
def test_wheel_odometry_paths_match_the_closed_form(positions, velocities):
    twist = (0.4, -0.25, 0.8)
    times = [10.0 + 0.01 * i for i in range(301)]
    odo = WheelOdometry(KIN, max_gap=0.5)
    assert all(r is None for r in feed(odo, twist, times, positions, velocities))
    assert_pose(odo, closed_form(*twist, times[-1] - times[0]), 300)
    assert (odo.pose.vx, odo.pose.vy, odo.pose.wz) == pytest.approx(twist, abs=1e-12)
    assert odo.slip == pytest.approx(0.0, abs=1e-12)


def test_positions_path_uses_the_encoder_not_the_speeds():
    """Positions are what really turned: speeds that disagree do not move the pose."""
    twist = (0.3, 0.1, -0.5)
    w = KIN.inverse(*twist)
    odo = WheelOdometry(KIN)
    for i in range(101):
        t = 0.02 * i
        odo.update(t, list(w * t), list(3.0 * w))  # speeds three times too high
    assert_pose(odo, closed_form(*twist, 2.0), 100)
    # the reported twist is the measured speeds'
    assert (odo.pose.vx, odo.pose.vy, odo.pose.wz) == pytest.approx(
        [3 * c for c in twist], abs=1e-12)


def test_velocity_path_is_the_trapezoid():
    """Wheel speeds ramping linearly: the trapezoid gives the exact wheel displacement."""
    odo_v, odo_q = WheelOdometry(KIN), WheelOdometry(KIN)
    w_end = KIN.inverse(0.5, 0.2, 0.6)
    for i in range(51):
        t = 0.01 * i
        s = t / 0.5
        w = w_end * s
        q = w_end * (0.5 * s * s * 0.5)  # integral of w_end * t / 0.5
        odo_v.update(t, None, list(w))
        odo_q.update(t, list(q), None)
    assert_pose(odo_v, pose_of(odo_q), 50, size=1.0)


def test_any_dt_one_interval_equals_many():
    twist = (0.2, 0.3, 1.1)
    one, many = WheelOdometry(KIN, max_gap=10.0), WheelOdometry(KIN, max_gap=10.0)
    feed(one, twist, [0.0, 3.0])
    feed(many, twist, [3.0 * i / 997 for i in range(998)])
    assert_pose(many, pose_of(one), 997)
    assert_pose(one, closed_form(*twist, 3.0), 1)


def test_slip_residual_reported():
    odo = WheelOdometry(KIN)
    feed(odo, (0.2, 0.0, 0.0), [0.0, 0.01, 0.02], slip=0.7)
    assert odo.slip == pytest.approx(0.7, abs=1e-12)
    # slip moves the body not at all
    assert_pose(odo, closed_form(0.2, 0.0, 0.0, 0.02), 2)


def _stream(n=200, dt=0.01):
    return [5.0 + dt * i for i in range(n + 1)]


def _with_one_more(index, stamp_of, q_offset):
    """
    Play a stream of constant twist with one extra sample after sample `index`.

    The extra one has the stamp stamp_of(times) and positions off by q_offset: it must be
    refused as not increasing, leave the pose as it was, and the stream must end where the
    stream without it ends.
    """
    twist = (0.3, 0.2, 0.9)
    w = KIN.inverse(*twist)
    ref, odo = WheelOdometry(KIN), WheelOdometry(KIN)
    times = _stream()
    feed(ref, twist, times)
    for i, t in enumerate(times):
        assert odo.update(t, list(w * (t - times[0])), list(w)) is None
        if i == index:
            before = pose_of(odo)
            extra = stamp_of(times)
            q = w * (extra - times[0]) + q_offset
            assert odo.update(extra, list(q), list(w)) == WheelOdometry.STAMP_NOT_INCREASING
            assert pose_of(odo) == before
    assert_pose(odo, pose_of(ref), len(times))


def test_repeated_stamp_not_integrated():
    """The same stamp again, with other data: ignored, no jump."""
    _with_one_more(50, lambda times: times[50], 5.0)


def test_out_of_order_stamp_not_integrated():
    """One stale message (a stamp behind the last): dropped, the stream goes on unharmed."""
    _with_one_more(80, lambda times: times[75], 0.0)


def test_clock_going_back_restarts_without_jump():
    """The clock really went back (a restarted simulation): no jump, then on from there."""
    twist = (0.4, 0.0, 0.5)
    odo = WheelOdometry(KIN)
    feed(odo, twist, _stream(100))  # 5.0 .. 6.0 s
    before = pose_of(odo)
    # a new timeline from t = 0 with the wheel positions from zero again
    reasons = feed(odo, twist, [0.01 * i for i in range(101)])
    assert WheelOdometry.STAMP_NOT_INCREASING in reasons
    assert all(r in (None, WheelOdometry.STAMP_NOT_INCREASING) for r in reasons)
    # The first sample behind (t = 0) is taken for a stale one; the second (0.01) shows the
    # clock went back and starts the new interval: the pose goes on along the same circle
    # for the new timeline's 1 s less that first 0.01 s, to rounding.
    assert reasons[:2] == [WheelOdometry.STAMP_NOT_INCREASING] * 2
    assert all(r is None for r in reasons[2:])
    assert_pose(odo, closed_form(*twist, 0.99, *before), 200)


def test_gap_not_integrated():
    twist = (0.5, -0.1, 0.3)
    odo = WheelOdometry(KIN, max_gap=0.5)
    feed(odo, twist, [0.01 * i for i in range(101)])  # 0 .. 1 s
    at_1 = pose_of(odo)
    w = KIN.inverse(*twist)
    # a 2 s gap, then the wheels report on (they turned meanwhile): that interval is dropped
    q2 = w * 3.0
    assert odo.update(3.0, list(q2), list(w)) == WheelOdometry.FEEDBACK_GAP
    assert pose_of(odo) == at_1
    for i in range(1, 101):
        t = 3.0 + 0.01 * i
        assert odo.update(t, list(w * t), list(w)) is None
    # from 1 s on, only the 1 s after the gap: 2 s of motion in all
    assert_pose(odo, closed_form(*twist, 1.0, *at_1), 200)


def test_velocity_only_gap_and_back():
    twist = (0.5, 0.2, -0.4)
    odo = WheelOdometry(KIN, max_gap=0.5)
    feed(odo, twist, [0.01 * i for i in range(51)], positions=False)
    at = pose_of(odo)
    w = KIN.inverse(*twist)
    assert odo.update(2.0, None, list(w)) == WheelOdometry.FEEDBACK_GAP
    assert odo.update(1.9, None, list(w)) == WheelOdometry.STAMP_NOT_INCREASING
    assert pose_of(odo) == at
    for i in range(1, 51):
        assert odo.update(2.0 + 0.01 * i, None, list(w)) is None
    assert_pose(odo, closed_form(*twist, 0.5, *at), 100)


def test_overflowing_motion_not_integrated():
    """Finite feedback so large the motion overflows: refused, no inf, no jump."""
    twist = (0.2, 0.1, 0.3)
    w = KIN.inverse(*twist)
    odo = WheelOdometry(KIN)
    assert odo.update(0.0, list(w * 0.0), list(w)) is None
    assert odo.update(0.01, list(w * 0.01), list(w)) is None
    at = pose_of(odo)
    assert odo.update(0.02, [1e308, -1e308, 1e308, -1e308], list(w)) == \
        WheelOdometry.NOT_FINITE
    assert odo.update(0.03, [-1e308, 1e308, -1e308, 1e308], list(w)) == \
        WheelOdometry.NOT_FINITE
    assert pose_of(odo) == at
    assert odo.update(0.04, list(w * 0.01), list(w)) == WheelOdometry.NOT_FINITE
    assert odo.update(0.05, list(w * 0.02), list(w)) is None
    assert_pose(odo, closed_form(*twist, 0.01, *at), 3)
    assert all(math.isfinite(v) for v in pose_of(odo) + (odo.pose.vx, odo.slip))


@pytest.mark.parametrize('positions', [True, False])
def test_implausible_wheel_speeds_not_integrated(positions):
    """An encoder reset (positions back to 0 at speed) or absurd speeds: no jump."""
    twist = (0.2, 0.1, 0.3)
    w = KIN.inverse(*twist)
    odo = WheelOdometry(KIN, max_wheel_speed=300.0)
    q0 = 1000.0 if positions else 0.0
    times = [0.01 * i for i in range(11)]
    for t in times:
        assert odo.update(t, list(q0 + w * t) if positions else None, list(w)) is None
    at = pose_of(odo)
    if positions:  # the encoders restart from zero
        assert odo.update(0.11, list(w * 0.0), list(w)) == WheelOdometry.IMPLAUSIBLE
        assert odo.update(0.12, list(w * 0.01), list(w)) is None
    else:
        assert odo.update(0.11, None, list(w * 1000.0)) == WheelOdometry.IMPLAUSIBLE
        assert odo.update(0.12, None, list(w * 1000.0)) == WheelOdometry.IMPLAUSIBLE
        assert odo.update(0.13, None, list(w)) == WheelOdometry.IMPLAUSIBLE  # the mean
        assert odo.update(0.14, None, list(w)) is None
    assert_pose(odo, closed_form(*twist, 0.01, *at), 12)


def test_restart_starts_a_new_interval():
    twist = (0.2, 0.1, 0.3)
    w = KIN.inverse(*twist)
    odo = WheelOdometry(KIN)
    odo.update(0.0, list(w * 0.0), list(w))
    odo.update(0.01, list(w * 0.01), list(w))
    at = pose_of(odo)
    odo.restart()
    assert odo.update(0.02, list(w[::-1] * 0.02), list(w)) is None  # positions in another order
    assert pose_of(odo) == at
    odo.update(0.03, list(w[::-1] * 0.03), list(w[::-1]))
    assert odo.pose.x != at[0]
