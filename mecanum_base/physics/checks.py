"""
The checks across parameters: values each in its range that the physics cannot step together.

Each check takes {name: value} and returns why the combination is refused, or None; the
schema (core.params) words the refusal. They read the physics' own formulas (the ESC loop's
stability bound, the paper's inertia matrix, the body models' conditioning), so they live
here, above the schema, and the ROS glue and the simulated base call them.
"""

import math

from mecanum_base.core.params import BY_NAME, refusal
from mecanum_base.physics.contact import MAX_CONDITION, reduced_inertia_condition
from mecanum_base.physics.paper import mass_matrix
import numpy as np


def esc_loop_unstable(p):
    """
    Why the ESC speed loop cannot be stepped stably at this physics_rate, or None.

    The loop is stepped explicitly (the torque held over a step), so it has a stability
    bound in the step h = 1/physics_rate. Its fastest plant is a wheel alone: the paper's
    null mode, a sliding wheel in roller_contact, inertia Iw. The loop on it,
    w+ = a w + beta u, u = P (sp - w) + z, z+ = z + ki h (sp - w), P = kp + ki h, has the
    characteristic polynomial x^2 - (1 + a - beta P) x + a - beta P + beta ki h, whose roots
    lie inside the unit circle (Jury) iff beta (kp + ki h / 2) < 1 + a. The paper's model is
    stepped exactly: a = exp(-d h / Iw), beta = (1 - a) / d; the body models with viscous
    friction implicit: a = Iw / (Iw + h d), beta = h / (Iw + h d).
    """
    h, iw, d = 1.0 / p['physics_rate'], p['wheel_inertia'], p['viscous_friction']
    if p['dynamics_model'] == 'paper':
        a = math.exp(-d * h / iw)
        beta = -math.expm1(-d * h / iw) / d
    else:
        a, beta = iw / (iw + h * d), h / (iw + h * d)
    if beta * (p['esc_kp'] + 0.5 * p['esc_ki'] * h) < 1.0 + a:
        return None
    return ('the ESC loop is unstable at this step on a free wheel: needs beta (esc_kp + '
            'esc_ki h/2) < 1 + a (docs/simulation.md), a higher physics_rate or lower gains')


def paper_has_45_degree_rollers(p):
    """Why actual_roller_angle does not fit dynamics_model, or None."""
    if p['dynamics_model'] == 'paper' and any(a != 45.0 for a in p['actual_roller_angle']):
        return ('the paper model is its 45 degree rollers exactly: an actual_roller_angle '
                'other than 45 needs rigid_body or roller_contact')
    return None


def body_ill_conditioned(p):
    """
    Why the model cannot step these parameters accurately, or None.

    Every model: the paper's inertia matrix M (eq. 15-16, whose smallest eigenvalue is Iw,
    the null mode); the body models also their inertia on the rolling constraint and their
    contacts' Delassus matrix (contact.reduced_inertia_condition). Each Jacobi-scaled
    condition number at most contact.MAX_CONDITION.
    """
    M = mass_matrix(*(p[n] for n in BODY_INERTIA[:6]))
    d = [M[i][i] ** -0.5 for i in range(4)]
    eig = np.linalg.eigvalsh([[M[i][j] * d[i] * d[j] for j in range(4)] for i in range(4)])
    cond = float(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
    if p['dynamics_model'] != 'paper':
        cond = max(cond, reduced_inertia_condition(*(p[n] for n in BODY_INERTIA)))
    if cond <= MAX_CONDITION:
        return None
    return ('the base is too ill-conditioned to step in double precision (condition %.3g of '
            'its inertia, at most %g): too little inertia of the wheels, or about the centre '
            'of mass, for the rest, or the centre far from the wheels' % (cond, MAX_CONDITION))


# (mass_matrix's arguments first)
BODY_INERTIA = ('mass', 'inertia_z', 'wheel_inertia', 'wheel_radius', 'half_track_width',
                'half_wheelbase', 'center_of_mass', 'actual_wheel_radius_scale',
                'actual_roller_angle')

# Checks across parameters: (the names, the check of {name: value}); every name in a role.
COMBINATIONS = (
    (('esc_kp', 'esc_ki', 'wheel_inertia', 'viscous_friction', 'physics_rate',
      'dynamics_model'), esc_loop_unstable),
    (('actual_roller_angle', 'dynamics_model'), paper_has_45_degree_rollers),
    (BODY_INERTIA + ('dynamics_model',), body_ill_conditioned),
)


def combinations(role, touching=None):
    """List the role's cross-parameter checks (names, check), those naming one of touching."""
    return [(names, check) for names, check in COMBINATIONS
            if all(role in BY_NAME[n].nodes for n in names)
            and (touching is None or not touching.isdisjoint(names))]


def combination_refusals(values, role, touching=None):
    """
    Return the refusals of the cross-parameter checks of a role's {name: value}.

    All of them (or those naming one of touching: values needs only their names), as
    (names, text); the text in one wording with `refusal`: the names, their
    values, the reason.
    """
    out = []
    for names, check in combinations(role, touching):
        reason = check(values)
        if reason is not None:
            out.append((names, refusal(', '.join(names), tuple(values[n] for n in names),
                                       reason)))
    return out
