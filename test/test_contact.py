"""
Unit and property tests of the body models, rigid_body and roller_contact (pure numpy).

The figures are the issue's: derived from Newton-Euler in base_link here, independently of
contact.py's matrices, and bounded by the time step's error where the step has one.
"""

import math

from hypothesis import assume, given, settings, strategies as st
from lanes import examples
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME, SIM
from mecanum_base.physics.checks import combination_refusals
from mecanum_base.physics.contact import GRAVITY, MAX_CONDITION, solve_box
from mecanum_base.physics.simulated_base import MODELS, SimulatedBase
import numpy as np
import pytest

EPS = np.finfo(float).eps
D = {name: p.default for name, p in BY_NAME.items()}
NULL = np.array([1.0, 1.0, -1.0, -1.0])
ARC = {'half_track_width': 0.15, 'half_wheelbase': 0.1, 'rolling_resistance': 0.0}  # k 0.25


def _body(model='roller_contact', **kw):
    names = ('mass', 'inertia_z', 'wheel_inertia', 'viscous_friction', 'wheel_radius',
             'half_track_width', 'half_wheelbase', 'friction_coefficient',
             'rolling_resistance', 'center_of_mass', 'actual_wheel_radius_scale',
             'actual_roller_angle')
    p = {n: kw.pop(n, D[n]) for n in names}
    h = kw.pop('h', 1.0 / D['physics_rate'])
    assert not kw
    return MODELS[model](h, **p)


def _settle(sim, seconds):
    sim.advance(int(round(seconds / sim.h)))


# The geometry --------------------------------------------------------------------------

def test_rolling_constraint_is_the_papers_inverse_kinematics():
    # With c = 0 and true radii r, sigma = 0 says w = J v (eq. 4-7) and nothing else.
    body = _body(center_of_mass=[0.0, 0.0, 0.3])
    kin = MecanumKinematics(D['wheel_radius'], D['half_track_width'], D['half_wheelbase'])
    assert np.allclose(body.G, kin.J, rtol=0, atol=8 * EPS * np.max(np.abs(kin.J)))
    # The slip of wheels turning in the null mode with the body still: r w / sqrt2 each.
    body.set_state((0.0, 0.0, 0.0), NULL)
    assert np.allclose(body.W.T @ body.nu, -D['wheel_radius'] * NULL * math.sqrt(0.5),
                       rtol=0, atol=4 * EPS)


@settings(deadline=None)  # a loaded machine: no wall-time limit per example
@given(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.0, 0.5),
       st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_normal_loads_balance_weight_and_the_moments_of_the_inertial_force(cx, cy, hc, ax, ay):
    body = _body(center_of_mass=[cx, cy, hc])
    N = body.loads((ax, ay))
    m, p = D['mass'], body.points
    if np.all(N > 0):  # no wheel lifted: the three equilibrium equations hold
        scale = 16 * EPS * m * GRAVITY
        assert N.sum() == pytest.approx(m * GRAVITY, abs=scale)
        # moments about the floor point under base_link's origin (x, y axes)
        assert N @ p[:, 0] == pytest.approx(m * (GRAVITY * cx - ax * hc), abs=scale)
        assert N @ p[:, 1] == pytest.approx(m * (GRAVITY * cy - ay * hc), abs=scale)
        # least-norm share: nothing in the warp mode (1, -1, 1, -1)
        assert N @ np.array([1.0, -1.0, 1.0, -1.0]) == pytest.approx(0.0, abs=scale)
    assert np.all(N >= 0)


# rigid_body ------------------------------------------------------------------------------

def _arc_torque_discrete(sim, vx, wz):
    """
    Steady torques of the time-stepped rigid_body on the arc (vx, 0, wz), c = 0.

    Steady, v+ = v: G^T (u - d w) = Mb (v - v_rot)/h, v_rot = R(-wz h) v, so
    G^T (u - d w) = m vx/h (1 - cos wz h, sin wz h, 0); G = J and the torque has no null
    component (the ESCs' errors lie in the range of J), so u - d w = (J^T)^+ of that:
    r/4 (x (1,1,1,1) + y (1,-1,1,-1)).
    """
    h, r, m, d = sim.h, sim.p['wheel_radius'], sim.p['mass'], sim.p['viscous_friction']
    w = sim.kinematics.inverse(vx, 0.0, wz)
    th = wz * h
    fx, fy = m * vx * (1.0 - math.cos(th)) / h, m * vx * math.sin(th) / h
    return d * w + r / 4.0 * (fx * np.ones(4) + fy * np.array([1.0, -1.0, 1.0, -1.0]))


def test_steady_arc_torques_rigid_body_and_paper():
    vx, wz = 0.5, 1.0
    r, m, d = D['wheel_radius'], D['mass'], D['viscous_friction']
    issue = d * np.array([15.0, 5.0, 5.0, 15.0]) + r * m * wz * vx / 4 * np.array([1, -1, 1, -1])
    assert np.allclose(issue, [0.2125, -0.0125, 0.1125, 0.0875], rtol=0, atol=1e-15)
    rigid, paper = (SimulatedBase(dynamics_model=model, **ARC)
                    for model in ('rigid_body', 'paper'))
    for sim in (rigid, paper):
        sim.set_setpoint(sim.kinematics.inverse(vx, 0.0, wz))
        # The PI loops' slowest mode is the translation's, inertia Iw + m r^2/4: it decays as
        # exp(-(d + kp) t / (2 (Iw + m r^2/4))), e^-20 a second; 20 s leaves round-off.
        _settle(sim, 20.0)
    assert sim.saturated_steps == 0
    assert np.allclose(paper.u, d * np.array([15.0, 5.0, 5.0, 15.0]), rtol=0, atol=1e-12)
    assert np.allclose(rigid.u, _arc_torque_discrete(rigid, vx, wz), rtol=0, atol=1e-12)
    # The step's error: v_rot loses (1 - cos wz h) vx of vx, a force m vx wz^2 h/2 forward,
    # r/4 of it at each wheel; sin(wz h)/h = wz (1 - (wz h)^2/6).
    h = rigid.h
    bound = r / 4 * m * vx * (wz * wz * h / 2 + wz ** 3 * h * h / 6) + 1e-12
    assert np.all(np.abs(rigid.u - issue) <= bound), (rigid.u, issue, bound)
    assert np.allclose(rigid.twist, (vx, 0.0, wz), rtol=0, atol=1e-12)


def test_null_mode_is_refused_motion_in_rigid_body_and_scrubs_in_roller_contact():
    rigid = SimulatedBase(dynamics_model='rigid_body')
    roller = SimulatedBase(dynamics_model='roller_contact')
    for sim in (rigid, roller):
        sim.set_setpoint(5.0 * NULL)
        _settle(sim, 2.0)
    # rigid_body: the wheels cannot turn in it; the ESCs wind up to their limit, all internal.
    # Zero but for rounding: each step's projection leaves a few ulps of the speed change
    # h tmax/Iw that the torques would give a free wheel.
    n = rigid.steps
    leak = 4 * EPS * n * rigid.h * D['max_wheel_torque'] / D['wheel_inertia']
    assert np.max(np.abs(rigid.qd)) <= leak and np.max(np.abs(rigid.twist)) <= leak
    # (the integrators hold one increment ki h e short of the limit: conditional integration)
    assert np.allclose(np.abs(rigid.u), D['max_wheel_torque'], rtol=0,
                       atol=D['esc_ki'] * rigid.h * 5.0)
    assert max(abs(rigid.pose.x), abs(rigid.pose.y), abs(rigid.pose.yaw)) <= leak * 2.0
    # roller_contact: the wheels turn at the setpoint, every roller sliding along its axis,
    # and the body stays where it was (the four friction forces cancel by symmetry).
    assert np.allclose(roller.qd, 5.0 * NULL, rtol=1e-6)
    assert np.all(roller.body.sliding)
    assert np.allclose(np.abs(roller.slip_speed), D['wheel_radius'] * 5.0 * math.sqrt(0.5),
                       rtol=1e-6)
    assert np.max(np.abs(roller.twist)) < 1e-12
    # Each wheel holds the friction torque r mu N / sqrt2 (s_ix = 1/sqrt2), the rolling
    # resistance of its rollers, which roll at r w/sqrt2 (t_ix = -+1/sqrt2), r c_rr N / sqrt2,
    # and d w.
    N = D['mass'] * GRAVITY / 4
    expected = D['wheel_radius'] * (D['friction_coefficient'] + D['rolling_resistance']) * \
        N * math.sqrt(0.5) + D['viscous_friction'] * 5.0
    assert np.allclose(np.abs(roller.u), expected, rtol=1e-6)


def test_actual_wheel_radius_scale_curves_a_straight_command():
    scale = [1.02, 1.0, 1.0, 0.99]
    v = 0.3
    rigid = SimulatedBase(dynamics_model='rigid_body', actual_wheel_radius_scale=scale,
                          rolling_resistance=0.0)
    paper = SimulatedBase(actual_wheel_radius_scale=scale)
    sp = rigid.kinematics.inverse(v, 0.0, 0.0)
    for sim in (rigid, paper):
        sim.set_setpoint(sp)
        _settle(sim, 6.0)
    # rigid_body: the wheels roll on radii r_i, so w = G v, G = diag(r/r_i) J, and the ESCs
    # cannot meet four setpoints with three velocities. Their integrators settle only where
    # the error no longer moves the body, G^T (sp - G v) = 0: v = G^+ sp, least squares; the
    # rest of the error winds up torque in the null mode, internal force.
    G = np.diag(1.0 / np.array(scale)) @ rigid.kinematics.J
    expected = np.linalg.lstsq(G, sp, rcond=None)[0]
    assert rigid.saturated_steps == 0
    assert np.allclose(rigid.twist, expected, rtol=0, atol=1e-9)
    assert expected[2] > 1e-3  # it curves to the left: the right-hand wheels roll further
    # paper: the wheels turn as commanded, the body as the true radii roll them: eq. 8-11 with
    # r_i in place of r.
    true = MecanumKinematics(1.0, D['half_track_width'], D['half_wheelbase']).J_pinv @ (
        D['wheel_radius'] * np.array(scale) * sp)
    assert np.allclose(paper.twist, true, rtol=0, atol=1e-9)
    # To first order in the radii's errors the two agree.
    assert np.allclose(expected, true, rtol=0, atol=v * 0.02 ** 2 * 10)


# roller_contact --------------------------------------------------------------------------

SETPOINTS = ((0.3, 0.0, 0.0), (0.0, -0.3, 0.0), (0.0, 0.0, 0.8), (0.2, 0.15, 0.4),
             (1.5, 0.5, -2.0), (0.0, 0.0, 0.0))


# Heights low enough that no wheel lifts under the fifth setpoint's torque-limited
# acceleration (about 14 m/s^2: N_front = m/4 (g - a h/b) > 0 needs h < 0.1 m); a lifted
# wheel slides whatever mu is.
@pytest.mark.parametrize('com', [[0.0, 0.0, 0.0], [0.03, -0.02, 0.05]])
def test_roller_contact_with_huge_friction_is_rigid_body(com):
    kw = {'center_of_mass': com, 'actual_wheel_radius_scale': [1.01, 0.99, 1.0, 1.0]}
    rigid = SimulatedBase(dynamics_model='rigid_body', **kw)
    roller = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=1e6, **kw)
    for twist in SETPOINTS:
        for sim in (rigid, roller):
            sim.set_setpoint(sim.kinematics.inverse(*twist))
            _settle(sim, 0.5)
    assert rigid.saturated_steps > 0  # ESC saturation included (the fifth setpoint)
    assert not roller.slip_steps.any()
    # The same steps, on paths that differ only in rounding (the contact check): a few ulps
    # of each state per step, in loops whose modes decay.
    n = rigid.steps
    for a, b in ((rigid.qd, roller.qd), (rigid.z, roller.z), (rigid.u, roller.u),
                 (rigid.twist, roller.twist), (rigid.q, roller.q)):
        assert np.allclose(a, b, rtol=0, atol=8 * EPS * n * max(1.0, np.max(np.abs(a))))
    for k in ('x', 'y', 'yaw'):
        assert getattr(rigid.pose, k) == pytest.approx(getattr(roller.pose, k),
                                                       abs=8 * EPS * n * 10)


def test_step_acceleration_is_traction_limited_at_zero_height():
    mu = D['friction_coefficient']
    sim = SimulatedBase(dynamics_model='roller_contact', center_of_mass=[0.0, 0.0, 0.0],
                        rolling_resistance=0.0)
    paper = SimulatedBase()
    for s in (sim, paper):
        s.set_setpoint(s.kinematics.inverse(2.0, 0.0, 0.0))
    # Each roller transmits at most mu N = mu m g/4 along s_i, whose forward part is 1/sqrt2.
    limit = mu * GRAVITY / math.sqrt(2.0)
    _settle(sim, 0.05)
    _settle(paper, 0.05)
    # The paper's model with its 2 N m ESCs (saturated so far: kp (40 - w) > 2): far beyond.
    assert paper.twist[0] / 0.05 > 2.0 * limit
    v0 = sim.twist[0]
    _settle(sim, 0.1)
    accel = (sim.twist[0] - v0) / 0.1
    assert accel == pytest.approx(limit, rel=0.03)
    assert np.all(sim.body.sliding)


def test_with_height_the_front_pair_slips_first_at_the_load_transfer_limit():
    mu, hc, b = 0.5, 0.2, D['half_wheelbase']
    body = _body(friction_coefficient=mu, center_of_mass=[0.0, 0.0, hc], rolling_resistance=0.0)
    # Equal torques rising slowly: the base accelerates forward, load moves to the rear.
    rate = 2.0  # N m/s
    a_prev = 0.0
    for k in range(1, 200000):
        u = rate * k * body.h * np.ones(4)
        body.step(u)
        if body.sliding.any():
            break
        a_prev = body.accel[0]
    assert list(body.sliding) == [True, True, False, False]
    # Sticking, each roller carries m a sqrt2/4; the front ones hold m (g - a hc/b)/4 mu.
    predicted = mu * GRAVITY / (math.sqrt(2.0) + mu * hc / b)
    # The loads lag a step behind the acceleration, which rises by da a step.
    da = body.accel[0] - a_prev
    assert a_prev <= predicted + abs(da) and predicted <= body.accel[0] + abs(da) + 1e-9
    assert a_prev == pytest.approx(predicted, abs=3 * abs(da) + 1e-9)


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
       st.lists(st.floats(-60.0, 60.0), min_size=4, max_size=4),
       st.floats(0.05, 2.0), st.floats(0.0, 0.3),
       st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=2))
def test_friction_only_dissipates(twist, wheels, mu, hc, cxy):
    body = _body(friction_coefficient=mu, rolling_resistance=0.0,
                 center_of_mass=cxy + [hc])
    body.set_state(twist, wheels)
    energy = body.energy
    for _ in range(300):  # no torque: the turn of the frame keeps |v|, D_M and friction take
        body.step(np.zeros(4))
        assert body.energy <= energy * (1 + 16 * EPS) + 1e-300
        energy = body.energy
    # ... and the impulses do negative work at each sliding contact.
    assert np.all(body.impulse * body.slip <= 1e-12)


@settings(max_examples=examples(100), deadline=None)
@given(st.integers(0, 2 ** 31), st.lists(st.floats(0.0, 2.0), min_size=4, max_size=4))
def test_box_solve_meets_the_kkt_conditions(seed, cap):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(4, 4))
    A = X @ X.T + 0.1 * np.eye(4)
    b = rng.normal(size=4) * 3
    cap = np.array(cap)
    lam, clamped = solve_box(A, b, cap)
    g = A @ lam + b
    tol = 1e-9 * (1 + np.max(np.abs(b)))
    assert np.all(np.abs(lam) <= cap + tol)
    for i in range(4):
        if clamped[i]:
            assert abs(abs(lam[i]) - cap[i]) <= tol and lam[i] * g[i] <= tol
        else:
            assert abs(g[i]) <= tol
    # and it is the minimum: no feasible point nearby does better
    f = 0.5 * lam @ A @ lam + b @ lam
    for _ in range(20):
        trial = np.clip(lam + rng.normal(size=4) * 0.1, -cap, cap)
        assert 0.5 * trial @ A @ trial + b @ trial >= f - tol


@settings(max_examples=examples(40), deadline=None)
@given(st.sampled_from(['rigid_body', 'roller_contact']),
       st.one_of(st.lists(st.floats(-30.0, 30.0), min_size=4, max_size=4),
                 st.floats(-30.0, 30.0).map(lambda w: [w] * 4)),   # straight: 'fixed'
       st.floats(0.1, 1.5), st.floats(0.0, 0.3), st.sampled_from([0.0, 0.01, 0.3]),
       st.sampled_from([[45.0], [40.0], [44.0, 45.0, 47.0, 45.0]]),
       st.sampled_from([[1.0] * 4, [1.03, 1.0, 1.0, 1.0]]))
def test_fast_path_equals_general_path(model, setpoint, mu, hc, c_rr, angle, radii):
    kw = {'dynamics_model': model, 'friction_coefficient': mu, 'rolling_resistance': c_rr,
          'center_of_mass': [0.01, 0.0, hc], 'actual_roller_angle': angle,
          'actual_wheel_radius_scale': radii}
    fast, slow = SimulatedBase(**kw), SimulatedBase(**kw)
    for sim in (fast, slow):
        sim.set_setpoint(setpoint)
    for _ in range(30):
        fast.advance()
        for _ in range(slow.period_steps):
            slow.step()
    n = slow.steps
    for a, b in ((fast.qd, slow.qd), (fast.z, slow.z), (fast.u, slow.u), (fast.q, slow.q),
                 (fast.twist, slow.twist)):
        assert np.allclose(a, b, rtol=0, atol=8 * EPS * n * max(1.0, np.max(np.abs(b))))
    assert np.array_equal(fast.slip_steps, slow.slip_steps)
    assert fast.saturated_steps == slow.saturated_steps


def test_friction_at_its_limit_on_a_rolling_wheel_is_no_slip():
    # rolling resistance above mu (0.3 > 0.125): straight at 3 rad/s the friction of some
    # rollers sits at its bound while every wheel rolls on the body's motion (rim speed =
    # base speed); no slip is counted there, on the general path as on the fast one (the
    # general path counted it on two wheels: hypothesis found it)
    kw = {'dynamics_model': 'roller_contact', 'friction_coefficient': 0.125,
          'rolling_resistance': 0.3, 'center_of_mass': [0.01, 0.0, 0.0]}
    slow = SimulatedBase(**kw)
    slow.set_setpoint([3.0] * 4)
    for _ in range(30 * slow.period_steps):
        slow.step()
    r = slow.kinematics.wheel_radius
    assert slow.twist[0] == pytest.approx(r * slow.qd[0], rel=1e-12)
    assert list(slow.slip_steps) == [0, 0, 0, 0]


def test_switching_models_keeps_the_motion():
    sim = SimulatedBase()
    sim.set_setpoint(sim.kinematics.inverse(0.3, 0.1, 0.2))
    _settle(sim, 1.0)
    twist, pose = sim.twist.copy(), (sim.pose.x, sim.pose.y)
    sim.configure(dynamics_model='roller_contact')
    assert np.allclose(sim.twist, twist, rtol=0, atol=1e-12)
    assert (sim.pose.x, sim.pose.y) == pose
    _settle(sim, 1.0)
    sim.configure(dynamics_model='paper')
    _settle(sim, 3.0)
    assert np.allclose(sim.twist, (0.3, 0.1, 0.2), rtol=1e-3)


# Rolling resistance in the solve: the sustained slide ---------------------------------------

def _straight_with_a_larger_wheel(rate, seconds):
    """Drive straight at 0.3 m/s, the front-right wheel 3 % larger, on the default floor."""
    sim = SimulatedBase(dynamics_model='roller_contact', physics_rate=rate,
                        actual_wheel_radius_scale=[1.03, 1.0, 1.0, 1.0])
    sim.set_setpoint(sim.kinematics.inverse(0.3, 0.0, 0.0))
    rolling = None
    while sim.time < seconds - 1e-9:
        sim.advance()
        if rolling is None and sim.time >= 10.0 - 1e-9:
            rolling = sim.twist[2]
    return sim, rolling


def test_sustained_slide_converges_in_the_step_and_drives_straight():
    # Until the ESCs' wound-up internal torque reaches the friction bound every roller rolls
    # (rolling resistance at c_rr N against it) and nothing slides: the ESCs' integrators
    # settle the body where the errors no longer move it, v = G^+ sp (least squares), as in
    # rigid_body. Then wheels 1 and 4 reach mu N: wheel 1 skids, its rim r_1 w faster than
    # the ground, and the three wheels of radius r roll without slip, both ways, within
    # their bounds: the base drives straight at r w, heading rate 0 (docs/simulation.md).
    runs = {rate: _straight_with_a_larger_wheel(rate, 17.0) for rate in (1000, 2000, 5000)}
    sim, rolling = runs[1000]
    G = sim.body.G
    expected = np.linalg.lstsq(G, sim.setpoint, rcond=None)[0]
    w0 = float(sim.setpoint[0])
    for rate, (sim, rolling_rate) in runs.items():
        assert rolling_rate == pytest.approx(expected[2], rel=1e-6), rate
        # wheel 4's friction at mu N too, but it rolls (sigma 0): only wheel 1 slides
        assert list(sim.body.sliding) == [True, False, False, False], rate
        # wheels 2-4 roll without slip either way: the body goes straight at r w_i
        assert abs(sim.twist[2]) < 1e-12 and abs(sim.twist[1]) < 1e-12
        assert np.allclose(sim.twist[0], D['wheel_radius'] * sim.qd[1:], rtol=1e-9, atol=0)
        r1 = 1.03 * D['wheel_radius']
        assert sim.body.slip[0] == pytest.approx(
            (D['wheel_radius'] * sim.qd[1] - r1 * sim.qd[0]) * math.sqrt(0.5), rel=1e-9)
        assert np.allclose(sim.qd, w0, rtol=1e-4)   # the ESCs settling at their setpoints
    # The heading the base ends with, which the slide's onset decides: within 2 % at
    # 1, 2 and 5 kHz (first order in the step: the differences shrink with it).
    yaw = {rate: sim.pose.yaw for rate, (sim, _) in runs.items()}
    assert yaw[1000] > 0.05
    for rate in (2000, 5000):
        assert yaw[rate] == pytest.approx(yaw[1000], rel=0.02)
    assert abs(yaw[5000] - yaw[2000]) < abs(yaw[2000] - yaw[1000])


# Stable over the schema ------------------------------------------------------------------

def _schema_float(name):
    """Draw from a parameter's whole accepted range: its corners, log-uniform in between."""
    lo, hi = BY_NAME[name].bounds
    inner = st.floats(math.log(max(lo, 1e-6)), math.log(hi)).map(math.exp)
    return st.one_of(st.sampled_from([lo, hi]), inner)


_SCALES = st.lists(st.one_of(st.sampled_from([0.5, 2.0]), st.floats(0.5, 2.0)),
                   min_size=4, max_size=4)
_COM = st.tuples(st.sampled_from([0.0, -100.0, 100.0]) | st.floats(-0.5, 0.5),
                 st.sampled_from([0.0, -100.0, 100.0]) | st.floats(-0.5, 0.5),
                 st.sampled_from([0.0, 100.0]) | st.floats(0.0, 1.0)).map(list)
_ANGLE = st.sampled_from([[10.0], [80.0], [45.0]]) | st.lists(
    st.floats(10.0, 80.0), min_size=4, max_size=4)
SCHEMA_BODY = st.fixed_dictionaries(dict(
    {n: _schema_float(n) for n in ('mass', 'inertia_z', 'wheel_inertia', 'viscous_friction',
                                   'wheel_radius', 'half_track_width', 'half_wheelbase',
                                   'friction_coefficient', 'physics_rate')},
    rolling_resistance=st.sampled_from([0.0, 1.0]) | st.floats(0.0, 1.0),
    center_of_mass=_COM, actual_wheel_radius_scale=_SCALES, actual_roller_angle=_ANGLE))


# A step's round-off: a few ulps, amplified by at most the condition number the schema
# accepts (params.body_ill_conditioned), relative to the energy there is.
ROUNDOFF = 64 * EPS * MAX_CONDITION


@settings(max_examples=examples(200), deadline=None)
@given(st.sampled_from(['rigid_body', 'roller_contact']), SCHEMA_BODY,
       st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7), st.floats(-3.0, 3.0))
def test_coasting_never_gains_energy_anywhere_in_the_schema(model, p, state, log_speed):
    # No torque: the frame's turn keeps |v|, viscous friction (implicit) and the contact
    # impulses (dissipative, whatever the loads) only take energy out; exactly so for each
    # step's exact solve, and to its round-off (ROUNDOFF).
    assume(not combination_refusals(dict(D, dynamics_model=model, **p), SIM))  # accepted
    rate = p.pop('physics_rate')
    body = _body(model, h=1.0 / rate, **p)
    speed = 10.0 ** log_speed
    body.set_state(np.array(state[:3]) * speed, np.array(state[3:]) * speed / p['wheel_radius'])
    if model == 'rigid_body':
        body.roll()
    start = energy = body.energy
    for _ in range(40):
        body.step(np.zeros(4))
        assert np.all(np.isfinite(body.nu))
        assert body.energy <= energy + ROUNDOFF * start, (energy, body.energy, start)
        energy = body.energy


@settings(max_examples=examples(60), deadline=None)
@given(st.sampled_from(['rigid_body', 'roller_contact']), SCHEMA_BODY,
       st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), st.floats(-2.0, 1.0))
def test_coasting_on_the_fast_paths_never_gains_energy(model, p, twist, log_speed):
    # The same through SimulatedBase (its fast paths, rolling and fixed), ESCs without gains.
    assume(not combination_refusals(dict(D, dynamics_model=model, esc_kp=0.0, esc_ki=0.0, **p),
                                    SIM))
    sim = SimulatedBase(dynamics_model=model, esc_kp=0.0, esc_ki=0.0, **p)
    sim.set_setpoint(np.zeros(4))
    speed = 10.0 ** log_speed
    sim.body.set_state(np.array(twist) * speed, sim.body.G @ (np.array(twist) * speed))
    sim.qd = sim.body.wheel_speeds.copy()
    start = energy = sim.energy
    for _ in range(20):
        sim.advance(5)
        assert np.all(np.isfinite(sim.body.nu))
        assert sim.energy <= energy + ROUNDOFF * start, (energy, sim.energy, start)
        energy = sim.energy


def test_esc_loop_bound_is_the_loops_stability():
    # The refusal's bound (params.esc_loop_unstable): the spectral radius of the ESC loop on
    # a free wheel, for each model's step, crosses 1 where the bound does.
    iw, d, ki, h = D['wheel_inertia'], D['viscous_friction'], D['esc_ki'], 1e-3
    for model in ('paper', 'roller_contact'):
        if model == 'paper':
            a = math.exp(-d * h / iw)
            beta = (1.0 - a) / d
        else:
            a, beta = iw / (iw + h * d), h / (iw + h * d)
        kp_edge = (1.0 + a) / beta - 0.5 * ki * h
        for kp, stable in ((0.99 * kp_edge, True), (1.01 * kp_edge, False)):
            P = kp + ki * h
            loop = np.array([[a - beta * P, beta], [-ki * h, 1.0]])
            assert (max(abs(np.linalg.eigvals(loop))) < 1.0) == stable
            p = dict(D, dynamics_model=model, esc_kp=kp, physics_rate=1.0 / h)
            refused = combination_refusals(p, SIM)
            assert bool(refused) != stable
            if not stable:
                names, text = refused[0]
                assert 'esc_kp' in names and 'physics_rate' in names
                assert text.startswith('parameter esc_kp, esc_ki, wheel_inertia')
                with pytest.raises(ValueError, match='refused'):
                    SimulatedBase(dynamics_model=model, esc_kp=kp, physics_rate=1.0 / h)
    # the defaults keep a margin of about 20 at 1 kHz
    assert not combination_refusals(D, SIM)


# The rollers' effective angle -------------------------------------------------------------

@pytest.mark.parametrize('model', ['rigid_body', 'roller_contact'])
def test_roller_angle_shortens_sideways_and_rotation_not_forward(model):
    # On sigma = 0 with alpha the rollers' angle from the axle, r_i w_i = u_x + cot(alpha)
    # u_y at each contact (u the body's velocity there): forward is unchanged, sideways
    # comes out tan(alpha) of the command, rotation k / (a + b cot alpha) of it.
    alpha = 40.0
    a, b = D['half_track_width'], D['half_wheelbase']
    cot = 1.0 / math.tan(math.radians(alpha))
    expected = {(0.3, 0.0, 0.0): (0.3, 0.0, 0.0),
                (0.0, 0.3, 0.0): (0.0, 0.3 * math.tan(math.radians(alpha)), 0.0),
                (0.0, 0.0, 0.8): (0.0, 0.0, 0.8 * (a + b) / (a + b * cot))}
    assert expected[(0.0, 0.3, 0.0)][1] == pytest.approx(0.3 * 0.839, rel=1e-3)
    for command, truth in expected.items():
        sim = SimulatedBase(dynamics_model=model, actual_roller_angle=[alpha])
        sim.set_setpoint(sim.kinematics.inverse(*command))
        _settle(sim, 6.0)
        slid = sim.slip_steps.copy()   # (the setpoint step may slide roller_contact at first)
        _settle(sim, 1.0)
        assert np.array_equal(sim.slip_steps, slid)
        assert np.allclose(sim.twist, truth, rtol=0, atol=1e-9), (command, sim.twist)


def test_lateral_and_rotation_scale_represent_one_roller_angle_exactly():
    # The body's rolling constraint w = G v is the calibrated inverse kinematics with
    # lateral_scale tan(alpha), rotation_scale k / (a + b cot alpha) and the true radii:
    # exactly, for one angle at all four wheels; four different angles are not of that form.
    a, b, r = D['half_track_width'], D['half_wheelbase'], D['wheel_radius']
    scales = [1.03, 0.98, 1.0, 1.01]
    for alpha in (30.0, 40.0, 45.0, 55.0):
        t = math.tan(math.radians(alpha))
        body = _body(actual_roller_angle=[alpha], actual_wheel_radius_scale=scales,
                     center_of_mass=[0.0, 0.0, 0.1])
        kin = MecanumKinematics(r, a, b, scales, lateral_scale=t,
                                rotation_scale=(a + b) / (a + b / t))
        assert np.allclose(body.G, kin.J, rtol=1e-14, atol=0)
    body = _body(actual_roller_angle=[40.0, 45.0, 45.0, 45.0])
    ratios = body.G[:, 1] / body.G[:, 0]        # the lateral coefficient per wheel
    assert not np.allclose(np.abs(ratios), abs(ratios[1]))


def test_the_paper_model_refuses_another_roller_angle():
    with pytest.raises(ValueError, match='actual_roller_angle'):
        SimulatedBase(actual_roller_angle=[40.0])
    sim = SimulatedBase(dynamics_model='rigid_body', actual_roller_angle=[40.0])
    with pytest.raises(ValueError, match='paper model is its 45 degree rollers'):
        sim.configure(dynamics_model='paper')
    assert sim.p['dynamics_model'] == 'rigid_body'   # a refused set changes nothing
