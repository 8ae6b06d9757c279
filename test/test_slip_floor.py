"""
The floor's mu estimated while driving (follow/floor_estimate.py).

Its readings are the traction polytope (follow/traction.py) read backwards: on the polytope's
boundary at mu the reading is mu; the least friction that gives the accelerations of four
sliding rollers is their mu. On the simulated base (roller_contact at a known mu, an ideal
IMU: the body's true acceleration) the estimate converges on the floor's mu to within the
polytope's own error (the rolling resistance it leaves out: c_rr / mu, traction.py), and its
bounds hold the floor's mu; a floor that turns worse lowers it; the wheels alone give a
lower estimate, never above the floor. The follower's traction limit (TractionLimit) takes
a worse floor at once and a better one slowly.
"""

import math

from hypothesis import given, settings, strategies as st
from lanes import examples
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.slip import Motion
from mecanum_base.follow.floor_estimate import (FloorEstimate, HOLD, MODEL, RETIME, RISE_TIME,
                                                TractionLimit)
from mecanum_base.follow.traction import Traction
from mecanum_base.physics.simulated_base import SimulatedBase
import numpy as np
import pytest
from slip_runs import drive, PATH

GEOMETRY = ('half_track_width', 'half_wheelbase', 'mass', 'inertia_z', 'center_of_mass')
D = {n: BY_NAME[n].default for n in GEOMETRY}
C_RR = BY_NAME['rolling_resistance'].default


def estimate(**kw):
    return FloorEstimate(**{**D, **kw})


@settings(max_examples=examples(60), deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.05, 1.5),
       st.floats(0.0, 0.2), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_on_the_polytope_s_boundary_the_reading_is_its_mu(ax, ay, alpha, mu, h, cx, cy):
    """needed(q) = mu for q on Traction(mu)'s boundary (scale: the largest s q inside)."""
    q = np.array([ax, ay, 10.0 * alpha])
    if not np.any(q):
        return
    com = (cx, cy, h)
    traction = Traction(D['half_track_width'], D['half_wheelbase'], D['mass'],
                        D['inertia_z'], com, mu)
    s = traction.scale(q)
    floor = estimate(center_of_mass=com)
    if not math.isfinite(s) or min(traction.loads(s * q)) <= 0.0:
        return
    assert floor.needed(s * q) == pytest.approx(mu, rel=1e-9)
    assert floor.least(s * q) <= floor.needed(s * q) + 1e-12


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.sampled_from((-1.0, 1.0)), min_size=4, max_size=4), st.floats(0.05, 1.5),
       st.floats(0.0, 0.2))
def test_four_sliding_rollers_read_their_mu(signs, mu, h):
    """
    All four rollers slide: lambda_i = mu N_i sign_i; the body's q from them; least(q) = mu.

    (The loads with their transfer depend on q: solved as the fixed point, linear in q.) The
    signs of the null direction n = (1, 1, -1, -1), either way, are a squeeze that moves
    nothing: no reading.
    """
    if abs(sum(s * n for s, n in zip(signs, (1.0, 1.0, -1.0, -1.0)))) == 4.0:
        return
    traction = Traction(D['half_track_width'], D['half_wheelbase'], D['mass'],
                        D['inertia_z'], (0.0, 0.0, h), mu)
    M = np.array([D['mass'], D['mass'], D['inertia_z']])
    # q = S mu sign (n0 + n_q q) / M  ->  (I - S mu sign n_q / M) q = S mu sign n0 / M
    Sg = traction.S * (mu * np.array(signs))[None, :]
    q = np.linalg.solve(np.eye(3) - (Sg @ traction.n_q) / M[:, None], (Sg @ traction.n0) / M)
    if min(traction.loads(q)) <= 0.0:
        return
    assert estimate(center_of_mass=[0.0, 0.0, h]).least(q) == pytest.approx(mu, rel=1e-9)


@pytest.fixture(scope='module', params=[0.2, 0.3, 0.5])
def floor_run(request):
    """Drive the demo's path on roller_contact at mu, the estimate fed the detector's intervals."""
    mu = request.param
    floor, moves = estimate(), []

    def judged(m, sim):
        if floor.update(m):
            moves.append((m.t_ns, floor.estimate))
    drive(PATH, mu=mu, noise=(0.015, 0.001), bias=(0.2, -0.15, 0.009), on_motion=judged)
    return mu, floor, moves


def test_the_estimate_converges_on_a_known_floor(floor_run):
    mu, floor, moves = floor_run
    assert floor.slips >= 3 and len(moves) >= 3
    # the polytope leaves out rolling resistance: it moves the bound by about c_rr / mu
    assert floor.estimate == pytest.approx(mu, rel=C_RR / mu + 0.02)
    assert floor.low <= mu <= floor.high
    assert C_RR / mu <= MODEL          # the bounds' model allowance covers it


def test_without_an_imu_the_estimate_is_the_floor_held_below_its_mu():
    """The wheels alone: the most the floor held (what they cannot see taken as held)."""
    for mu in (0.3, 0.5):
        floor = estimate()
        drive(PATH, mu=mu, imu=False, on_motion=lambda m, sim: floor.update(m))
        assert floor.slips >= 3
        assert 0.0 < floor.estimate <= mu * (1.0 + C_RR / mu)
        assert floor.low <= floor.estimate < floor.high


def test_a_worse_floor_lowers_the_estimate():
    """Drive at mu 0.5, then (the same base, the same estimate) 0.2: the slips there say so."""
    sim = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.5)
    floor = estimate()
    drive(PATH, sim=sim, on_motion=lambda m, sim: floor.update(m))
    assert floor.estimate == pytest.approx(0.5, rel=C_RR / 0.5 + 0.02)
    sim.configure(friction_coefficient=0.2)
    drive(PATH, sim=sim, on_motion=lambda m, sim: floor.update(m))
    assert floor.estimate == pytest.approx(0.2, rel=C_RR / 0.2 + 0.02)
    assert floor.low <= 0.2 <= floor.high


def motion(q, slipping=False, onset=False, imu=True, sliding=False, dt=0.01):
    return Motion(0, dt, tuple(q), tuple(q), 0.0, 0.0, slipping, onset, imu, sliding)


def test_a_better_floor_raises_the_estimate_and_lifts_its_bound():
    floor = estimate(center_of_mass=[0.0, 0.0, 0.0])
    slide = (0.3 * 9.80665 / math.sqrt(2.0), 0.0, 0.0)    # mu 0.3's forward limit, h = 0
    floor.update(motion(slide, True, True))
    for _ in range(5):
        floor.update(motion(slide, True, sliding=True))
    floor.update(motion((0.0, 0.0, 0.0)))
    assert floor.estimate == pytest.approx(0.3) and floor.high < 0.35
    held = (0.5 * 9.80665 / math.sqrt(2.0), 0.0, 0.0)    # then mu 0.5's, held
    n = int(round(HOLD / 0.01))
    for _ in range(n - 2):  # a window of HOLD is not full yet
        floor.update(motion(held))
        assert floor.estimate == pytest.approx(0.3)
    for _ in range(n):
        floor.update(motion(held))
    assert floor.estimate == pytest.approx(0.5) and floor.high == math.inf


def test_before_any_slip_there_is_no_estimate():
    floor = estimate()
    for _ in range(50):
        assert not floor.update(motion((1.0, 0.5, 0.0)))
    assert floor.estimate is None and floor.high == math.inf
    assert floor.low > 0.0


# The follower's traction limit ------------------------------------------------------------

def test_a_worse_floor_is_taken_at_once_and_never_above_the_coefficient():
    limit = TractionLimit(0.6)
    assert limit.used == 0.6
    assert limit.estimate(0.15, 1_000_000_000) == 0.15 and limit.used == 0.15
    assert limit.estimate(0.1, 1_010_000_000) == 0.1
    other = TractionLimit(0.6)
    assert other.estimate(0.9, 0) is None and other.used == 0.6   # believed: the lower
    for k in range(1, 2000):
        assert other.update(k * 20_000_000) is None
    assert other.used == 0.6


def test_without_adapt_traction_the_estimate_is_not_used():
    limit = TractionLimit(0.6, adapt=False)
    assert limit.estimate(0.15, 0) is None and limit.used == 0.6
    limit.configure(0.6, adapt=True)          # turned on: the estimate held is taken
    assert limit.used == 0.15


@settings(max_examples=examples(30), deadline=None)
@given(st.floats(0.05, 0.5), st.floats(1.05, 6.0), st.integers(5, 100))
def test_a_better_floor_is_trusted_slowly(low, ratio, period_ms):
    """After a drop to low, an estimate ratio times better: approached over RISE_TIME."""
    coefficient = low * ratio
    limit = TractionLimit(coefficient)
    limit.estimate(low, 0)
    assert limit.estimate(coefficient * 2.0, period_ms * 1_000_000) in (None, pytest.approx(
        low * (1 + RETIME), rel=0.5))
    t_ns, used, retimed = period_ms * 1_000_000, [limit.used], 0
    while t_ns < 10 * RISE_TIME * 1e9:
        t_ns += period_ms * 1_000_000
        new = limit.update(t_ns)
        if new is not None:
            retimed += 1
            # each re-timing a step of at least RETIME, but for the last, up to the target
            assert new >= used[-1] * (1 + RETIME) * (1 - 1e-12) or new == coefficient
            used.append(new)
        # never ahead of the exponential approach (but for its last 1 % of a step: arrived),
        # never above the coefficient
        approach = coefficient - (coefficient - low) * math.exp(-t_ns * 1e-9 / RISE_TIME)
        assert limit.used <= approach + 0.01 * RETIME * coefficient
        assert limit.used <= coefficient
    assert limit.used == coefficient
    assert retimed <= math.log(ratio) / math.log(1 + RETIME) + 2
