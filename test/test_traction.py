"""
The traction polytope (traction.py) against the simulated base's contact model (contact.py).

The body model is driven with the wheel torques that give an acceleration q exactly while
every contact sticks; at the polytope's bound no contact slides, 20 % beyond it one does.
Rolling resistance, which the polytope leaves out, moves the bound by c_rr / mu either way.
"""

import math

from hypothesis import given, settings, strategies as st
from lanes import examples
from mecanum_base.core.params import BY_NAME
from mecanum_base.follow.traction import com_acceleration, Traction
from mecanum_base.physics.contact import GRAVITY
from mecanum_base.physics.roller_contact import RollerContact
import numpy as np
import pytest

D = {name: p.default for name, p in BY_NAME.items()}
NAMES = ('mass', 'inertia_z', 'wheel_inertia', 'viscous_friction', 'wheel_radius',
         'half_track_width', 'half_wheelbase', 'friction_coefficient', 'rolling_resistance',
         'center_of_mass', 'actual_wheel_radius_scale')


def _pair(mu=0.3, com=(0.0, 0.0, 0.1), margin=1.0, rolling_resistance=0.0, a=None, b=None):
    p = {n: D[n] for n in NAMES}
    p.update(friction_coefficient=mu, center_of_mass=list(com),
             rolling_resistance=rolling_resistance)
    if a is not None:
        p.update(half_track_width=a, half_wheelbase=b)
    body = RollerContact(1.0 / D['physics_rate'], **p)
    traction = Traction(p['half_track_width'], p['half_wheelbase'], p['mass'],
                        p['inertia_z'], com, mu, margin)
    return body, traction


def _drive(body, q, steps=30, twist=(0.0, 0.0, 0.0)):
    """
    Step the body with the torques for centre-of-mass acceleration q; return slid, q seen.

    u_i = Iw (w+_i - w_i)/h + d w+_i - (W lambda + T phi)_i (contact.py's viscous friction
    is implicit; the wheel rows of its W and T), where the body's rows hold, with rolling
    resistance phi_i = -c_rr N_i sign(rho_i) at its bound on a rolling roller (0 on one
    that does not roll: static, the motion needs none of it), and the speed loops give no
    torque along n:
        W_body lambda = (m a, Iz alpha) - T_body phi,   n . (W_wheel lambda + T_wheel phi) = 0
    (without rolling resistance lambda = the polytope's forces). With those torques the
    stick solution of contact.py's step is exactly q. The loads start as those of q (a
    steady acceleration: the load transfer of the last step's).
    """
    h = body.h
    body.set_state(twist, np.zeros(4))
    body.roll()
    body.accel[:] = q[:2]  # the loads of a steady acceleration (contact.py: the last step's)
    slid, seen = False, []
    mass = np.array([body.mass, body.mass, body.m_diag[2]])
    n = np.array([1.0, 1.0, -1.0, -1.0])
    A = np.vstack([body.W[:3], n @ body.W[3:]])
    for _ in range(steps):
        nu_rot = body._rotated(body.nu)
        v_next = nu_rot[:3] + h * np.asarray(q)
        w, w_next = body.nu[3:], body.G @ v_next
        rho = body.T.T @ np.concatenate([v_next, w_next])
        rolls = np.abs(rho) > 1e-9 * (1.0 + np.abs(v_next).max())
        phi = -body.c_rr * body.loads(q[:2]) * np.sign(rho) * rolls
        lam = np.linalg.solve(A, np.concatenate([mass * q - body.T[:3] @ phi,
                                                 [-n @ (body.T[3:] @ phi)]]))
        u = body.wheel_inertia * (w_next - w) / h + body.viscous_friction * w_next - \
            body.W[3:] @ lam - body.T[3:] @ phi
        body.step(u)
        slid = slid or bool(body.sliding.any())
        seen.append(((body.nu[:3] - nu_rot[:3]) / h).copy())
    return slid, np.array(seen)


def test_sections_are_the_closed_forms():
    mu, g = 0.3, GRAVITY
    _, flat = _pair(mu, com=(0.0, 0.0, 0.0))
    assert flat.scale((1.0, 0.0, 0.0)) == pytest.approx(mu * g / math.sqrt(2), rel=1e-12)
    assert flat.scale((0.0, 1.0, 0.0)) == pytest.approx(mu * g / math.sqrt(2), rel=1e-12)
    diagonal = flat.scale((1.0, 1.0, 0.0)) * math.sqrt(2)  # |a| along the diagonal
    assert diagonal == pytest.approx(mu * g / 2, rel=1e-12)
    for ax in np.linspace(-1, 1, 9):  # |a_x| + |a_y| <= mu g / sqrt2 everywhere
        s = flat.scale((ax, 1 - abs(ax), 0.0))
        assert s == pytest.approx(mu * g / math.sqrt(2), rel=1e-12)
    h, a, b = 0.1, D['half_track_width'], D['half_wheelbase']
    _, raised = _pair(mu, com=(0.0, 0.0, h))
    assert raised.scale((1.0, 0.0, 0.0)) == pytest.approx(
        mu * g / (math.sqrt(2) + mu * h / b), rel=1e-12)
    assert raised.scale((0.0, -1.0, 0.0)) == pytest.approx(
        mu * g / (math.sqrt(2) + mu * h / a), rel=1e-12)
    # a pure spin: every roller carries Iz alpha / (2 sqrt2 k) of the torque
    k, iz, m = a + b, D['inertia_z'], D['mass']
    assert flat.scale((0.0, 0.0, 1.0)) == pytest.approx(
        mu * m * g / 4 * 2 * math.sqrt(2) * k / iz, rel=1e-12)
    # the margin scales the whole polytope
    _, margined = _pair(mu, com=(0.0, 0.0, h), margin=0.8)
    assert margined.scale((0.3, -0.7, 2.0)) == pytest.approx(
        0.8 * raised.scale((0.3, -0.7, 2.0)), rel=1e-12)


def test_forces_and_loads_are_the_contact_models():
    body, traction = _pair(0.5, com=(0.02, -0.01, 0.12))
    for q in ((1.0, 0.0, 0.0), (0.3, -0.4, 2.0), (0.0, 0.0, -3.0)):
        assert np.allclose(traction.loads(q), body.loads(q[:2]), rtol=1e-12, atol=1e-9)
        lam = traction.forces(q)
        # Newton-Euler with the body rows of contact.py's W: (m a, Iz alpha) = W_body lambda
        assert np.allclose(body.W[:3] @ lam, [D['mass'] * q[0], D['mass'] * q[1],
                                              D['inertia_z'] * q[2]], rtol=1e-12, atol=1e-9)
        assert abs(lam @ [1.0, 1.0, -1.0, -1.0]) < 1e-9


@pytest.mark.parametrize('direction', [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                                       (1.0, 1.0, 0.0), (-0.5, 1.0, 0.0), (0.0, 0.0, 1.0),
                                       (0.6, -0.3, 4.0)])
@pytest.mark.parametrize('com', [(0.0, 0.0, 0.0), (0.0, 0.0, 0.1), (0.03, -0.02, 0.2)])
def test_at_the_bound_no_slip_beyond_it_slip(direction, com):
    body, traction = _pair(0.3, com=com)
    q = np.array(direction) * traction.scale(direction)
    slid, seen = _drive(body, 0.999 * q)
    assert not slid
    assert np.allclose(seen[-1], 0.999 * q, rtol=1e-6, atol=1e-9)  # it is that acceleration
    body, traction = _pair(0.3, com=com)
    assert _drive(body, 1.2 * q)[0]


@settings(deadline=None, max_examples=examples(40))
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.05, 1.0),
       st.floats(0.0, 0.3), st.floats(0.05, 0.4), st.floats(0.05, 0.4),
       st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-2.0, 2.0))
def test_the_bound_is_the_slip_limit_everywhere(ax, ay, alpha, mu, h, a, b, vx, vy, wz):
    direction = np.array([ax, ay, 5.0 * alpha])
    if np.linalg.norm(direction) < 1e-3:
        return
    body, traction = _pair(mu, com=(0.0, 0.0, h), a=a, b=b)
    q = direction * traction.scale(direction)
    assert not _drive(body, 0.999 * q, 10, (vx, vy, wz))[0]
    body, traction = _pair(mu, com=(0.0, 0.0, h), a=a, b=b)
    assert _drive(body, 1.2 * q, 10, (vx, vy, wz))[0]


@pytest.mark.parametrize('direction, twist, factor', [
    ((0.0, 1.0, 0.0), (0.0, 0.4, 0.0), -1.0),   # sideways, speeding up: a drag to balance
    ((1.0, -1.0, 0.0), (0.3, -0.3, 0.0), -1.0),  # the diagonal, speeding up
    ((0.0, -1.0, 0.0), (0.0, 0.4, 0.0), 1.0),   # sideways, braking: the drag helps
    ((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0),    # straight ahead: static, it passes force
])
def test_rolling_resistance_moves_the_bound_by_c_rr_over_mu(direction, twist, factor):
    """
    The bound leaves rolling resistance out; contact.py's moves it by c_rr / mu either way.

    Rolling rollers drag (their axial friction must balance it: less when speeding up, more
    when braking); rollers that do not roll (straight ahead) hold it as static friction,
    which the contact passes too. Centre of mass at the centre, on the floor: exactly.
    """
    mu, c_rr = 0.3, 0.03
    _, traction = _pair(mu, com=(0.0, 0.0, 0.0))
    q = np.array(direction) * traction.scale(direction) * (1.0 + factor * c_rr / mu)
    body, _ = _pair(mu, com=(0.0, 0.0, 0.0), rolling_resistance=c_rr)
    slid, seen = _drive(body, 0.999 * q, 30, twist)
    assert not slid
    assert np.allclose(seen[-1], 0.999 * q, rtol=1e-6, atol=1e-9)  # it is that acceleration
    body, _ = _pair(mu, com=(0.0, 0.0, 0.0), rolling_resistance=c_rr)
    assert _drive(body, 1.001 * q, 30, twist)[0]


def test_rolling_resistance_is_inside_the_margin():
    # the defaults' c_rr 0.01 on mu 0.3, moving: the margin 0.8 bound does not slip
    for direction in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (1.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        body, traction = _pair(0.3, com=(0.0, 0.0, 0.1), margin=0.8,
                               rolling_resistance=D['rolling_resistance'])
        q = np.array(direction) * traction.scale(direction)
        slid, seen = _drive(body, q, 30, (0.4, -0.3, 0.5))
        assert not slid
        assert np.allclose(seen[-1], q, rtol=1e-6, atol=1e-9)


def test_com_acceleration_of_an_offset_centre():
    # spinning at wz about base_link: the centre at c goes round, a_c = -wz^2 c
    assert com_acceleration((0.0, 0.0), 0.0, 2.0, (0.1, 0.05, 0.1)) == pytest.approx(
        (-0.4, -0.2))
    assert com_acceleration((1.0, 0.0), 3.0, 0.0, (0.1, 0.0, 0.1)) == pytest.approx((1.0, 0.3))
