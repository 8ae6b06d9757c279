"""
Kinematics against the paper, in the paper's own frame, through the one frame mapping.

The paper ("Mathematical Modeling of Omnidirectional Mobile Robot") has x to the RIGHT and
y FORWARD; the package works in the ROS frame (x forward, y left). The paper-frame matrices
below are written from the paper's equations (eq. 4-7 and eq. 9), the independent
reference; everything else comes from mecanum_base.core.kinematics.
"""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.kinematics import (desaturate, MecanumKinematics, NULL_DIRECTION,
                                          paper_to_ros, ros_to_paper)
from mecanum_base.core.params import SCALE_RANGE
import numpy as np
import pytest

EPS = np.finfo(float).eps

# Geometry of the examples: r, a, b, k = a + b.
R, A, B = 0.05, 0.2, 0.15
K = A + B


def paper_inverse(r, k):
    """Paper eq. 4-7, paper frame: r * w = J_p (vx, vy, w), wheels 1 FR, 2 FL, 3 RL, 4 RR."""
    return np.array([
        [-1.0, 1.0, k],
        [1.0, 1.0, -k],
        [-1.0, 1.0, -k],
        [1.0, 1.0, k],
    ]) / r


def paper_forward(r, k):
    """Paper eq. 9, paper frame: (vx, vy, w) = J+_p w."""
    return (r / 4.0) * np.array([
        [-1.0, 1.0, -1.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [1.0 / k, -1.0 / k, -1.0 / k, 1.0 / k],
    ])


def ros_to_paper_matrix():
    """Return the package's frame mapping as a matrix P: paper twist = P @ ROS twist."""
    return np.array([ros_to_paper(*e) for e in np.eye(3)]).T


geometry = st.tuples(st.floats(0.01, 1.0), st.floats(0.01, 2.0), st.floats(0.01, 2.0))
speed = st.floats(-10.0, 10.0, allow_nan=False)
twists = st.tuples(speed, speed, speed)


def close(a, b, scale):
    """Equal to a few ulps of the magnitudes involved."""
    return np.allclose(a, b, rtol=0.0, atol=16 * EPS * max(scale, 1e-300))


def test_frame_mapping():
    # paper (vx, vy, w) = ROS (-vy, vx, wz), and back.
    assert ros_to_paper(1.0, 2.0, 3.0) == (-2.0, 1.0, 3.0)
    assert paper_to_ros(*ros_to_paper(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert ros_to_paper(*paper_to_ros(4.0, 5.0, 6.0)) == (4.0, 5.0, 6.0)
    np.testing.assert_array_equal(ros_to_paper_matrix(),
                                  [[0, -1, 0], [1, 0, 0], [0, 0, 1]])


@pytest.mark.parametrize('paper_twist, r_times_w', [
    ((0.5, 0.0, 0.0), lambda m, n, p: [-m, m, -m, m]),        # [m, 0, 0]: to the right
    ((-0.3, 0.0, 0.0), lambda m, n, p: [-m, m, -m, m]),
    ((0.0, 0.7, 0.0), lambda m, n, p: [n, n, n, n]),           # [0, n, 0]: forward
    ((0.0, -0.2, 0.0), lambda m, n, p: [n, n, n, n]),
    ((0.0, 0.0, 1.3), lambda m, n, p: [p * K, -p * K, -p * K, p * K]),  # rotation p (ccw)
    ((0.0, 0.0, -0.4), lambda m, n, p: [p * K, -p * K, -p * K, p * K]),
])
def test_paper_worked_examples(paper_twist, r_times_w):
    kin = MecanumKinematics(R, A, B)
    m, n, p = paper_twist
    w = kin.inverse(*paper_to_ros(*paper_twist))
    expected = np.array(r_times_w(m, n, p)) / R
    assert close(w, expected, np.max(np.abs(expected)))
    # and back: the forward kinematics recovers the paper's twist
    back = ros_to_paper(*kin.forward(w))
    assert close(back, paper_twist, max(map(abs, paper_twist)))


def test_rotation_is_counter_clockwise():
    """Positive wz (ccw, REP 103): the right wheels (1, 4) forward, the left (2, 3) back."""
    w = MecanumKinematics(R, A, B).inverse(0.0, 0.0, 1.0)
    assert w[0] > 0 and w[3] > 0 and w[1] < 0 and w[2] < 0


def test_ros_frame_contract_formulas():
    """INTERFACE.md's formulas, ROS frame, at one twist with no symmetry."""
    kin = MecanumKinematics(R, A, B)
    vx, vy, wz = 0.3, -0.2, 0.7
    w = kin.inverse(vx, vy, wz)
    expected = [(vx + vy + K * wz) / R, (vx - vy - K * wz) / R,
                (vx + vy - K * wz) / R, (vx - vy + K * wz) / R]
    assert close(w, expected, 20.0)


@given(geometry)
def test_matrices_equal_the_papers_mapped(g):
    r, a, b = g
    kin = MecanumKinematics(r, a, b)
    k = a + b
    p = ros_to_paper_matrix()
    # w = J_p (P v_ros)  and  v_ros = P^-1 J+_p w
    j_expected = paper_inverse(r, k) @ p
    jp_expected = np.linalg.inv(p) @ paper_forward(r, k)
    assert close(kin.J, j_expected, np.max(np.abs(j_expected)))
    assert close(kin.J_pinv, jp_expected, np.max(np.abs(jp_expected)))
    # J+ is the least-squares inverse (Moore-Penrose) of J
    pinv = np.linalg.pinv(kin.J)
    assert np.allclose(kin.J_pinv, pinv, rtol=1e-12, atol=1e-12 * np.max(np.abs(pinv)))


@given(geometry)
def test_pinv_times_j_is_identity(g):
    kin = MecanumKinematics(*g)
    assert close(kin.J_pinv @ kin.J, np.eye(3), 1.0 + max(g[1] + g[2], 1 / (g[1] + g[2])))


@given(geometry, twists)
def test_forward_after_inverse_is_identity(g, v):
    kin = MecanumKinematics(*g)
    back = kin.forward(kin.inverse(*v))
    k = g[1] + g[2]
    assert close(back, v, max(map(abs, v)) * (1.0 + k + 1.0 / k))


@given(geometry, twists)
def test_slip_is_zero_for_any_body_twist(g, v):
    kin = MecanumKinematics(*g)
    w = kin.inverse(*v)
    assert abs(kin.slip(w)) <= 16 * EPS * max(np.max(np.abs(w)), 1e-300)


@given(geometry, twists, st.floats(-50.0, 50.0))
def test_slip_is_the_null_component(g, v, c):
    kin = MecanumKinematics(*g)
    assert np.linalg.norm(NULL_DIRECTION) == pytest.approx(1.0, abs=EPS)
    w = kin.inverse(*v) + c * NULL_DIRECTION
    scale = np.max(np.abs(w))
    # (relative to the scale, and a few units of the last place where c is subnormal)
    assert abs(kin.slip(w) - c) <= 16 * EPS * scale + 16 * np.finfo(float).smallest_subnormal
    # the null direction moves the body not at all
    k = g[1] + g[2]
    assert close(kin.forward(w), v, scale * g[0] * (1.0 + 1.0 / k))


def test_slip_known_value():
    # (1, 1, -1, -1) itself: component 2 along the unit (1, 1, -1, -1) / 2
    assert MecanumKinematics(R, A, B).slip([1.0, 1.0, -1.0, -1.0]) == 2.0


@given(geometry, twists, st.floats(0.1, 100.0))
def test_desaturate_keeps_direction_and_bounds_every_wheel(g, v, max_speed):
    kin = MecanumKinematics(*g)
    w = kin.inverse(*v)
    scaled, scale = desaturate(w, max_speed)
    assert 0.0 < scale <= 1.0
    assert np.all(np.abs(scaled) <= max_speed)
    peak = np.max(np.abs(w))
    if peak <= max_speed:
        assert scale == 1.0 and np.array_equal(scaled, w)
    else:
        assert np.max(np.abs(scaled)) == pytest.approx(max_speed, rel=4 * EPS)
    # the body's motion is the original one, slowed down: parallel, same sense
    original = np.asarray(v)
    moved = kin.forward(scaled)
    norm = np.linalg.norm(original)
    assume(norm > 1e-6)
    cosine = moved @ original / (np.linalg.norm(moved) * norm)
    assert cosine == pytest.approx(1.0, abs=1e-12)
    assert close(moved, original * scale, norm * (1.0 + 1.0 / (g[1] + g[2])))


def test_desaturate_example():
    w, scale = desaturate([60.0, -30.0, 15.0, 0.0], 30.0)
    assert scale == 0.5
    np.testing.assert_array_equal(w, [30.0, -15.0, 7.5, 0.0])


@settings(max_examples=examples(300))
@given(st.lists(st.floats(-1e6, 1e6), min_size=4, max_size=4), st.floats(1e-3, 1e3))
def test_desaturate_bound_is_exact(w, max_speed):
    scaled, _ = desaturate(w, max_speed)
    assert np.all(np.abs(scaled) <= max_speed)


@pytest.mark.parametrize('r, a, b', [(0.0, 0.2, 0.1), (-1.0, 0.2, 0.1), (0.05, 0.0, 0.0),
                                     (math.nan, 0.2, 0.1), (0.05, math.inf, 0.1)])
def test_bad_geometry_refused(r, a, b):
    with pytest.raises(ValueError):
        MecanumKinematics(r, a, b)


# Calibrated kinematics: effective radii, lateral and rotation factors.
factor = st.floats(*SCALE_RANGE)
factors = st.tuples(st.tuples(factor, factor, factor, factor), factor, factor)


def test_factors_at_one_are_the_nominal_model_bit_for_bit():
    nominal = MecanumKinematics(R, A, B)
    ones = MecanumKinematics(R, A, B, [1.0, 1.0, 1.0, 1.0], 1.0, 1.0)
    assert np.array_equal(nominal.J, ones.J) and np.array_equal(nominal.J_pinv, ones.J_pinv)


@given(geometry, factors, twists)
def test_calibrated_forward_after_inverse_is_identity(g, f, v):
    kin = MecanumKinematics(*g, *f)
    back = kin.forward(kin.inverse(*v))
    k = g[1] + g[2]
    # As the nominal bound, but each product of a forward and an inverse entry carries the
    # ratio of two factors (at most 2 / 0.5 = 4) and four more roundings (x 2).
    assert close(back, v, 8.0 * max(map(abs, v)) * (1.0 + k + 1.0 / k))


@given(geometry, factors, twists)
def test_calibrated_inverse_after_forward_is_identity_on_its_range(g, f, v):
    kin = MecanumKinematics(*g, *f)
    w = kin.inverse(*v)
    k = g[1] + g[2]
    bound = 8.0 * np.max(np.abs(w)) * (1.0 + k + 1.0 / k)
    assert close(kin.inverse(*kin.forward(w)), w, bound)
    assert abs(kin.slip(w)) <= 8 * 16 * EPS * max(np.max(np.abs(w)), 1e-300)


@given(geometry, factors, st.lists(st.floats(-50.0, 50.0), min_size=4, max_size=4))
def test_calibrated_forward_is_the_rim_speed_model(g, f, w):
    """Wheel i rolls at radius r s_i; sideways and rotation come out lateral, rotation x."""
    scales, lateral, rotation = f
    kin = MecanumKinematics(*g, *f)
    rim = MecanumKinematics(*g).forward(np.multiply(scales, w))
    expected = rim * [1.0, lateral, rotation]
    assert close(kin.forward(w), expected, 8.0 * g[0] * 50.0 * (1.0 + 1.0 / (g[1] + g[2])))


@given(geometry, factors, twists, st.floats(-50.0, 50.0))
def test_calibrated_null_direction_moves_nothing(g, f, v, c):
    kin = MecanumKinematics(*g, *f)
    null = NULL_DIRECTION / np.asarray(f[0])
    w = kin.inverse(*v) + c * null
    scale = np.max(np.abs(w))
    assert abs(kin.slip(w) - c) <= 8 * 16 * EPS * scale
    k = g[1] + g[2]
    assert close(kin.forward(w), v, 8.0 * scale * g[0] * (1.0 + 1.0 / k))


@pytest.mark.parametrize('scales, lateral, rotation', [
    ([1.0, 1.0, 1.0], 1.0, 1.0), ([1.0, 1.0, 0.0, 1.0], 1.0, 1.0),
    ([1.0, 1.0, math.nan, 1.0], 1.0, 1.0), ([1.0] * 4, -1.0, 1.0), ([1.0] * 4, 1.0, math.inf)])
def test_bad_factors_refused(scales, lateral, rotation):
    with pytest.raises(ValueError):
        MecanumKinematics(R, A, B, scales, lateral, rotation)
