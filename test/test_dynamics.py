"""Unit and property tests of the dynamic model and the simulated base (pure numpy)."""

import math

from hypothesis import example, given, settings, strategies as st
from lanes import examples
from mecanum_base.core.kinematics import MecanumKinematics, NULL_DIRECTION
from mecanum_base.physics.paper import expm, kinetic_energy, mass_matrix, WheelDynamics
from mecanum_base.physics.simulated_base import SimulatedBase
import numpy as np
import pytest

EPS = np.finfo(float).eps

geometry = st.fixed_dictionaries({
    'mass': st.floats(0.5, 200.0), 'inertia_z': st.floats(0.01, 50.0),
    'wheel_inertia': st.floats(1e-4, 0.1), 'wheel_radius': st.floats(0.02, 0.3),
    'half_track_width': st.floats(0.05, 1.0), 'half_wheelbase': st.floats(0.05, 1.0)})


def _M(g):
    return mass_matrix(g['mass'], g['inertia_z'], g['wheel_inertia'], g['wheel_radius'],
                       g['half_track_width'], g['half_wheelbase'])


def _body_and_wheel_energy(g, qd):
    """Paper eq. 12 through the forward kinematics: 1/2 m |v|^2 + 1/2 Iz wz^2 + 1/2 Iw |qd|^2."""
    kin = MecanumKinematics(g['wheel_radius'], g['half_track_width'], g['half_wheelbase'])
    vx, vy, wz = kin.forward(qd)
    return 0.5 * (g['mass'] * (vx * vx + vy * vy) + g['inertia_z'] * wz * wz
                  + g['wheel_inertia'] * float(np.dot(qd, qd)))


@given(geometry)
def test_mass_matrix_is_the_hessian_of_the_kinetic_energy(g):
    # The energy is quadratic, so the central second difference with unit steps is exact
    # up to rounding of the four energies (each ~ |M|).
    E = np.eye(4)
    T = _body_and_wheel_energy
    H = np.array([[(T(g, E[i] + E[j]) - T(g, E[i] - E[j]) - T(g, E[j] - E[i])
                    + T(g, -E[i] - E[j])) / 4.0 for j in range(4)] for i in range(4)])
    M = _M(g)
    assert np.allclose(M, H, rtol=0, atol=64 * EPS * np.max(np.abs(M)))
    qd = np.array([0.3, -1.2, 2.0, 0.7])
    assert kinetic_energy(M, qd) == pytest.approx(T(g, qd), rel=1e-12)


@given(geometry)
def test_mass_matrix_is_symmetric_positive_definite_with_the_modal_inertias(g):
    M = _M(g)
    assert np.array_equal(M, M.T)
    r, k = g['wheel_radius'], g['half_track_width'] + g['half_wheelbase']
    # Modes (1,1,1,1) forward, (1,-1,1,-1) sideways, (1,-1,-1,1) rotation, (1,1,-1,-1) null.
    expected = sorted([g['wheel_inertia'] + g['mass'] * r * r / 4.0] * 2
                      + [g['wheel_inertia'] + g['inertia_z'] * r * r / (4.0 * k * k),
                         g['wheel_inertia']])
    eig = np.linalg.eigvalsh(M)
    assert np.all(eig > 0)
    # A symmetric eigensolver is backward stable: errors ~ eps * |M|, not relative.
    assert np.allclose(sorted(eig), expected, rtol=0, atol=64 * EPS * max(expected))


@settings(deadline=None)  # builds a SimulatedBase per example: slow on a loaded machine
@given(geometry)
def test_null_direction_carries_only_wheel_inertia_and_does_not_move_the_body(g):
    M = _M(g)
    n = NULL_DIRECTION
    assert np.allclose(M @ n, g['wheel_inertia'] * n, rtol=0, atol=16 * EPS * np.max(M))
    kin = MecanumKinematics(g['wheel_radius'], g['half_track_width'], g['half_wheelbase'])
    assert np.allclose(kin.forward(n), 0.0, atol=1e-15)
    # A torque along n spins the wheels and leaves the body at rest.
    sim = SimulatedBase(**g, max_wheel_torque=1e6)
    sim.set_setpoint(5.0 * n)
    steps = 500
    sim.advance(steps)
    assert abs(sim.kinematics.slip(sim.qd)) > 1.0
    # Exactly zero but for rounding: each step's product leaks ~eps cond(M) of the null
    # speed into the body modes, through J+ (gain r/k at most).
    leak = steps * EPS * np.linalg.cond(M) * g['wheel_radius'] / min(
        g['half_track_width'] + g['half_wheelbase'], 1.0) * np.max(np.abs(sim.qd))
    assert np.all(np.abs(sim.twist) <= leak)
    T = steps * sim.h
    assert math.hypot(sim.pose.x, sim.pose.y) <= leak * T and abs(sim.pose.yaw) <= leak * T


def _defaults():
    return SimulatedBase()


def test_constant_torque_settles_at_u_over_d():
    sim = _defaults()
    dyn, d = sim.body.dynamics, sim.p['viscous_friction']
    u = np.array([0.02, -0.01, 0.005, 0.03])
    T = 20.0
    Ad, Bd = dyn.zoh(T)
    x = Ad @ np.zeros(8) + Bd @ u
    # qd(T) - u/d = -exp(-d M^-1 T) u/d, and d M^-1 is symmetric with its smallest
    # eigenvalue d / lambda_max(M): the error is at most exp(-d T / lambda_max) |u/d|_2.
    decay = math.exp(-d * T / np.linalg.eigvalsh(dyn.M)[-1])
    assert np.allclose(x[4:], u / d, rtol=0, atol=decay * np.linalg.norm(u / d) + 1e-12)


def test_zoh_step_matches_fine_rk4():
    sim = _defaults()
    dyn = sim.body.dynamics
    x0 = np.array([0.1, -0.2, 0.3, 0.0, 5.0, -3.0, 1.0, 8.0])
    u = np.array([1.5, -2.0, 0.3, 0.8])
    h = 0.01
    Ad, Bd = dyn.zoh(h)
    zoh = Ad @ x0 + Bd @ u

    def rk4(n):
        x = x0.copy()
        for _ in range(n):
            x = dyn.rk4_step(x, u, h / n)
        return x

    coarse, fine = rk4(50), rk4(100)
    # RK4's error at 100 substeps is about 1/16 of the coarse-fine difference.
    bound = np.abs(coarse - fine) / 15.0 * 2 + 1e3 * EPS * np.abs(fine)
    assert np.all(np.abs(zoh - fine) <= bound)


@given(st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4), st.floats(-4, 1.5))
def test_expm_matches_the_eigen_decomposition(diag, scale):
    rng = np.random.default_rng(len(diag))
    Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    w = np.array(diag) * 10.0 ** scale / 1e3
    A = Q @ np.diag(w) @ Q.T
    ref = Q @ np.diag(np.exp(w)) @ Q.T
    assert np.allclose(expm(A), ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))


def test_expm_of_a_nilpotent_matrix_is_its_finite_series():
    N = np.array([[0.0, 3.0, 1.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    assert np.allclose(expm(N), np.eye(3) + N + N @ N / 2.0, rtol=0, atol=1e-14)


def _dissipation_over_step(dyn, x, u, h):
    """Exact integral over one step of d |qd(t)|^2 (Van Loan's block exponential)."""
    F = np.zeros((12, 12))
    F[:8, :8], F[:8, 8:] = dyn.A, dyn.B
    Q = np.zeros((12, 12))
    Q[4:8, 4:8] = dyn.viscous_friction * np.eye(4)
    E = expm(np.block([[-F.T, Q], [np.zeros((12, 12)), F]]) * h)
    gram = E[12:, 12:].T @ E[:12, 12:]
    z = np.concatenate([x, u])
    return float(z @ gram @ z)


def test_energy_balance_along_a_run():
    # dE/dt = u.qd - D_M |qd|^2: per held-torque step the input work is u.(q' - q) exactly.
    sim = _defaults()
    sim.set_setpoint(sim.kinematics.inverse(0.8, -0.4, 1.0))
    work = dissipated = 0.0
    x = np.concatenate([sim.q, sim.qd])
    for i in range(400):
        if i == 200:
            sim.set_setpoint([0.0, 0.0, 0.0, 0.0])
        q_before = sim.q.copy()
        sim.step()
        work += float(sim.u @ (sim.q - q_before))
        dissipated += _dissipation_over_step(sim.body.dynamics, x, sim.u, sim.h)
        x = np.concatenate([sim.q, sim.qd])
    assert sim.saturated_steps > 0  # the run includes saturated torques
    # Each step's work and dissipation are exact but for a few ulps of terms no larger
    # than the totals: 16 ulps per step of work + dissipated.
    scale = work + dissipated
    assert sim.energy == pytest.approx(work - dissipated, abs=16 * EPS * 400 * scale)


@settings(max_examples=examples(40), deadline=None)
@given(st.lists(st.floats(-40.0, 40.0), min_size=4, max_size=4),
       st.lists(st.floats(-40.0, 40.0), min_size=4, max_size=4))
@example([0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 20.0])  # anti-windup brings u back to the limit
def test_fast_path_equals_general_path(first, second):
    fast, slow = SimulatedBase(), SimulatedBase()
    n = fast.period_steps
    used = []
    step = fast.step
    fast.step = lambda: (used.append(1), step())
    p, beyond = slow.p, []  # steps whose PI torque, before anti-windup, is beyond the limit
    for setpoint in (first, second):
        for sim in (fast, slow):
            sim.set_setpoint(setpoint)
        for _ in range(30):
            fast.advance()
            for _ in range(n):
                e = slow.setpoint - slow.qd
                u = (p['esc_kp'] + p['esc_ki'] * slow.h) * e + slow.z
                beyond.append(np.any(np.abs(u) > p['max_wheel_torque']))
                slow.step()
    if not any(beyond):
        # Unsaturated: every period went the fast way. (saturated_steps counts clipped
        # torques only; a step in which the held integrator brings the torque back within
        # the limit is not linear either, and rightly takes the general path.)
        assert not used
    # The same linear steps, associated differently: a few ulps of the state per step,
    # carried on by a loop that does not amplify them (its modes decay).
    tol = 8 * EPS * 2 * 30 * n * (1.0 + np.max(np.abs(slow.q)))
    assert np.allclose(fast.q, slow.q, rtol=0, atol=tol)
    assert np.allclose(fast.qd, slow.qd, rtol=0, atol=tol)
    assert np.allclose(fast.z, slow.z, rtol=0, atol=tol)
    assert np.allclose(fast.u, slow.u, rtol=0, atol=tol)
    assert fast.saturated_steps == slow.saturated_steps
    assert fast.pose.x == pytest.approx(slow.pose.x, abs=tol)
    assert fast.pose.yaw == pytest.approx(slow.pose.yaw, abs=tol)


def test_fast_path_is_taken_when_unsaturated():
    sim = SimulatedBase()
    sim.step = None  # the general path would fail
    sim.set_setpoint(sim.kinematics.inverse(0.3, 0.1, 0.2))
    for _ in range(100):
        sim.advance()
    assert sim.saturated_steps == 0


def test_esc_saturates_and_does_not_wind_up():
    sim = SimulatedBase()
    tmax = sim.p['max_wheel_torque']
    target = np.full(4, 28.0)  # kp * 28 rad/s > tmax: saturated from the first step
    sim.set_setpoint(target)
    z_at_saturation, saturated = None, 0
    peak = 0.0
    for _ in range(3000):
        z_before = sim.z.copy()
        sim.step()
        assert np.all(np.abs(sim.u) <= tmax)
        if np.all(np.abs(sim.u) == tmax):
            saturated += 1
            z_at_saturation = z_before if z_at_saturation is None else z_at_saturation
            assert np.array_equal(sim.z, z_before)  # the integrators hold
        peak = max(peak, float(np.max(sim.qd)))
    assert saturated > 10
    # Without windup the overshoot is the unsaturated loop's from where saturation ends:
    # never more than the setpoint plus the linear loop's overshoot of the whole step.
    linear = SimulatedBase(max_wheel_torque=1e9)
    linear.set_setpoint(target)
    linear_peak = 0.0
    for _ in range(3000):
        linear.step()
        linear_peak = max(linear_peak, float(np.max(linear.qd)))
    assert peak <= linear_peak
    assert np.allclose(sim.qd, target, rtol=1e-3)


def test_pose_follows_the_arc_of_a_constant_twist():
    sim = SimulatedBase()
    v = (0.4, -0.2, 0.5)
    w = sim.kinematics.inverse(*v)
    sim.qd = w.copy()
    sim.z = sim.p['viscous_friction'] * w  # the torque that holds the speed
    sim.set_setpoint(w)
    T = 4.0
    n = int(round(T * sim.p['physics_rate']))
    sim.advance(n)
    # The held speed is an exact equilibrium (u = d w): only rounding, 8 ulps a step.
    assert np.allclose(sim.qd, w, rtol=0, atol=8 * EPS * n * np.max(np.abs(w)))
    vx, vy, wz = v
    th = wz * T  # closed form of the arc in odom
    x = (vx * math.sin(th) + vy * (math.cos(th) - 1.0)) / wz
    y = (vx * (1.0 - math.cos(th)) + vy * math.sin(th)) / wz
    tol = 8 * EPS * n * max(1.0, math.hypot(x, y), th)  # 8 ulps a step, as test_odometry
    assert (sim.pose.x, sim.pose.y) == pytest.approx((x, y), abs=tol)
    assert sim.pose.yaw == pytest.approx(th, abs=tol)


def test_encoder_quantization_and_seeded_noise():
    ticks = 1024
    a = SimulatedBase(encoder_ticks_per_rev=ticks, feedback_noise_std=0.1, noise_seed=7)
    b = SimulatedBase(encoder_ticks_per_rev=ticks, feedback_noise_std=0.1, noise_seed=7)
    for sim in (a, b):
        sim.set_setpoint([3.0, -2.0, 1.0, 5.0])
        sim.advance(777)
    pa, va, _ = a.feedback()
    pb, vb, _ = b.feedback()
    tick = 2 * math.pi / ticks
    assert np.all(np.abs(pa - a.q) <= tick / 2 + 1e-12)
    assert np.allclose(pa / tick, np.round(pa / tick), rtol=0, atol=1e-9)
    assert np.array_equal(va, vb) and not np.array_equal(va, a.qd)
    clean = SimulatedBase()
    p, v, _ = clean.feedback()
    assert np.array_equal(p, clean.q) and np.array_equal(v, clean.qd)


def test_reconfigure_keeps_the_state():
    sim = SimulatedBase()
    sim.set_setpoint([5.0, 5.0, 5.0, 5.0])
    sim.advance(300)
    q, x, t = sim.q.copy(), sim.pose.x, sim.time
    sim.configure(mass=20.0, physics_rate=500.0)
    assert np.array_equal(sim.q, q) and sim.pose.x == x and sim.time == pytest.approx(t)
    sim.advance()
    assert sim.time == pytest.approx(t + sim.period_steps / 500.0)
    with pytest.raises(TypeError):
        sim.configure(nonsense=1)
    assert isinstance(WheelDynamics(sim.body.M, 0.1).A, np.ndarray)
