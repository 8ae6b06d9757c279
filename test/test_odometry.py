"""
Odometry: the SE(2) integration against closed forms (the wheel feedback: test_feedback).

For a constant body twist the robot moves on a circle (or a line), so the exact pose is
known in closed form; the integration is exact for a constant twist, so the only error
allowed is floating-point rounding, bounded here by a few ulps per step.
"""

import cmath
import math

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.odometry import Odometry, se2_exp, wrap_angle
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


@settings(max_examples=examples(200), deadline=None)  # loops of up to 400 steps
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
