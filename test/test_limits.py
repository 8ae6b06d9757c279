"""Body velocity and acceleration limits: per axis, and the direction of motion kept."""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from mecanum_base.core.limits import TwistLimiter
import numpy as np
import pytest

# |s * v| <= lim holds to the rounding of s = lim / |v| and of the product: two ulps.
ULPS = 1.0 + 4 * np.finfo(float).eps

speed = st.floats(-10.0, 10.0)
twists = st.tuples(speed, speed, speed)
limit = st.one_of(st.just(0.0), st.just(math.inf), st.floats(0.01, 5.0))
limits = st.tuples(limit, limit, limit)


def parallel(a, b):
    """Whether a is b scaled by a factor in [0, 1]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    nb = np.linalg.norm(b)
    if nb == 0.0:
        return np.linalg.norm(a) == 0.0
    s = a @ b / (nb * nb)
    return -1e-12 <= s <= 1.0 + 1e-12 and np.allclose(a, s * b, rtol=0, atol=1e-12 * nb)


def test_off_by_default():
    lim = TwistLimiter()
    v, limited = lim.limit((3.0, -2.0, 9.0), (0.0, 0.0, 0.0), 0.02)
    assert tuple(v) == (3.0, -2.0, 9.0) and not limited
    assert not lim.active  # the driver skips an inactive limiter
    assert TwistLimiter(max_acceleration=(0.0, 0.0, 1.0)).active
    assert not TwistLimiter(max_velocity=(0.0, float('inf'), 0.0)).active


@given(twists, limits)
def test_velocity_limits_per_axis_keep_direction(target, max_v):
    lim = TwistLimiter(max_velocity=max_v)
    v, limited = lim.limit(target, (0.0, 0.0, 0.0), 0.02)
    for c, m in zip(v, max_v):
        if 0.0 < m < math.inf:
            assert abs(c) <= m * ULPS
    assert parallel(v, target)
    within = all(not (0.0 < m < math.inf) or abs(t) <= m for t, m in zip(target, max_v))
    assert limited == (not within)
    if within:
        assert tuple(v) == tuple(target)
    else:  # scaled as little as possible: one axis sits on its limit
        assert any(0.0 < m < math.inf and abs(c) == pytest.approx(m, rel=1e-12)
                   for c, m in zip(v, max_v))


def test_velocity_limit_example():
    lim = TwistLimiter(max_velocity=(0.2, 0.1, 0.0))
    v, limited = lim.limit((0.4, 0.4, 1.0), (0.0, 0.0, 0.0), 0.02)
    assert limited
    assert v == pytest.approx([0.1, 0.1, 0.25], abs=1e-15)  # y bites: all scaled by 1/4


@given(twists, twists, limits, st.floats(0.001, 0.1))
def test_acceleration_limits_change_along_the_difference(target, previous, max_a, dt):
    lim = TwistLimiter(max_acceleration=max_a)
    v, limited = lim.limit(target, previous, dt)
    dv = np.subtract(v, previous)
    for d, a in zip(dv, max_a):
        if 0.0 < a < math.inf:
            assert abs(d) <= a * dt * ULPS + 1e-15
    assert parallel(dv, np.subtract(target, previous))


@settings(deadline=None)  # up to a few hundred steps; timing is not what is tested
@given(twists, st.tuples(st.floats(0.5, 5.0), st.floats(0.5, 5.0), st.floats(0.5, 5.0)),
       st.floats(0.005, 0.05))
def test_acceleration_ramp_reaches_the_target(target, max_a, dt):
    lim = TwistLimiter(max_acceleration=max_a)
    # the slowest axis sets the time: the ramp is a straight line in twist space
    t_needed = max(abs(t) / a for t, a in zip(target, max_a))
    assume(t_needed > 2 * dt)
    v = (0.0, 0.0, 0.0)
    steps = 0
    while True:
        v_next, limited = lim.limit(target, v, dt)
        steps += 1
        assert parallel(v_next, target)  # from rest: on the way, always the same direction
        v = v_next
        if not limited:
            break
        assert steps < 10 * t_needed / dt + 10
    assert tuple(v) == pytest.approx(target, abs=1e-12)
    assert steps == math.ceil(t_needed / dt - 1e-9) or steps == math.ceil(t_needed / dt) + 1


def test_no_time_no_change():
    lim = TwistLimiter(max_acceleration=(1.0, 0.0, 0.0))
    v, limited = lim.limit((1.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.0)
    assert tuple(v) == (0.5, 0.0, 0.0) and limited
    v, limited = lim.limit((0.5, 0.0, 0.0), (0.5, 0.0, 0.0), 0.0)
    assert tuple(v) == (0.5, 0.0, 0.0) and not limited


def test_both_limits():
    lim = TwistLimiter(max_velocity=(0.5, 0.0, 0.0), max_acceleration=(1.0, 0.0, 0.0))
    v = (0.0, 0.0, 0.0)
    for _ in range(100):
        v, _ = lim.limit((2.0, 1.0, 0.0), v, 0.01)
    assert v == pytest.approx([0.5, 0.25, 0.0], abs=1e-12)
