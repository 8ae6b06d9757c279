"""
The base as bodies on a floor: rigid_body (no slip, exact) and roller_contact (slip). Numpy.

Frames. base_link (REP 103: x forward, y left, z up), the floor the plane z = 0 under it.
Wheel i touches the floor at p_i: 1 front-right (b, -a), 2 front-left (b, a), 3 rear-left
(-b, a), 4 rear-right (-b, -a); a = half_track_width, b = half_wheelbase, k = a + b.
Everything below is in base_link axes; the body's velocity is that of its centre of mass
c = center_of_mass (x, y in base_link, z its height above the floor).

Generalized velocity (7):  nu = (vx, vy, wz, w1, w2, w3, w4): the centre of mass's velocity
(vx, vy) and the yaw rate wz, in base_link axes, and the four wheel speeds (rad/s, positive
when the wheel alone would push forward). Mass matrix Mg = diag(m, m, Iz, Iw, Iw, Iw, Iw):
the paper's kinetic energy (eq. 12), with Iz taken about the centre of mass.

Contact. Wheel i's rollers turn about their own axles; at the floor, a roller's axis lies
along s_i (unit, in the floor plane) at the angle alpha_i from the wheel's axle
(actual_roller_angle), and it rolls across, along t_i = z x s_i:
    s_1 = s_3 = (sin a, cos a),   s_2 = s_4 = (sin a, -cos a)
(at 45 deg (1, 1)/sqrt2 and (1, -1)/sqrt2, as J(alpha) of the paper).
The velocity of the wheel's material at the contact relative to the floor is
    v_c,i = (vx, vy) + wz z x (p_i - c) - r_i w_i x_hat          (r_i the true radius)
and its two components are
    sigma_i = s_i . v_c,i = W_i . nu      slip along the roller axis: resisted by friction
    rho_i   = t_i . v_c,i = T_i . nu      the roller's own rolling: rolling resistance
W and T (7 x 4) are constant in base_link. With c = 0 and r_i = r, sqrt2 sigma = r J v - r w,
so sigma = 0 is the paper's inverse kinematics (eq. 4-7) as a constraint.

Forces (the floor on the wheel material at the contact, so on body and wheel), both dry
friction, set-valued where the speed is zero:
    along s_i, lambda_i, |lambda_i| <= mu N_i, against sigma_i if it slides (friction_coefficient)
    along t_i, phi_i, |phi_i| <= c_rr N_i, against rho_i if it rolls (rolling_resistance)
and at the wheel axles the ESC torques u and the viscous D_M w (eq. 17's D_M). The equations
of motion in these body-fixed velocities are Newton-Euler about the centre of mass:
    m (vdot + wz z x v) = sum of forces,   Iz wzdot = sum of moments about c,
    Iw wdot_i = u_i - d w_i + (torque of the floor force about the axle).
The term m wz z x v (centripetal: the velocity-product terms of Lagrange's equations in
body-frame velocities) is what the paper's reduction with the pseudoinverse drops (eq. 17;
its ref. [5]); `paper` keeps eq. 17 as written, these models keep the term.

Normal loads. Four supports under a rigid chassis are statically indeterminate; the load
share is the least-norm one (no load in the warp mode (1, -1, 1, -1)), with the moment of
the inertial force -m a at the height h of the centre of mass (load transfer):
    N_i = m (g/4 + x_i (g c_x - a_x h)/(4 b^2) + y_i (g c_y - a_y h)/(4 a^2)),  clipped at 0
a = the centre of mass's acceleration (inertial, in base_link axes) of the step before.

Time step h (velocity level, semi-implicit; the impulse method of rigid-body simulators):
 1. the frame turns by wz h: the body's velocity is turned by -wz h exactly (this is the
    centripetal term, integrated without changing |v|; it does no work);
 2. nu* = Mt^-1 (Mg nu + h Q), Q the ESC torques; Mt = Mg + h diag(0, 0, 0, d, d, d, d):
    viscous friction implicit (backward Euler on D_M w, which only takes energy out);
 3. contact impulses, both kinds together, x = (Lambda, Phi): nu+ = nu* + Mt^-1 C x with
    C = [W T] (W alone without rolling resistance), and per contact
    |Lambda_i| <= mu N_i h, |Phi_i| <= c_rr N_i h; inside a bound its speed (sigma+_i,
    rho+_i) is zero, at a bound the speed is opposite to the impulse: the convex box QP
    min 1/2 |y* + J x|^2, y = Mt^(1/2) nu, J = Mt^(-1/2) C (`BoxSolver`, solved exactly
    by an active set on projections). rigid_body: Lambda has no bound (sigma+ = 0, the
    Mt-orthogonal projection of nu* onto the constraint); roller_contact with a huge mu is
    therefore rigid_body exactly. With rolling resistance C has rank 6 (an axle's two
    wheels squeezing sideways against each other move nothing): the impulses are then not
    unique, the motion is.
 4. the pose and the wheel angles move with nu+ (the pose of base_link, whose twist is
    (v - wz z x c, wz)).
The impulses only take energy out: nu+^T Mg (nu+ - nu_rot) = -h d |w+|^2 + x . C^T nu+ <= 0,
since each impulse is zero or opposite its speed, so 1/2 |nu+|^2_Mg <= 1/2 |nu_rot|^2_Mg.

Reduced forms (the fast paths; `ReducedForm`, simulated_base's `_rolling_steps` and
`_fixed_steps`). While no roller slides along its axis, nu = E v, v = (vx, vy, wz),
E = [I; G], G (4 x 3) the wheel speeds of a rolling body (w = G v; with c = 0, r_i = r and
45 deg, G = J of eq. 4-7). If every roller rolls, each Phi_i is at its bound against its
rolling, and step 3 is v+ = v + M_v^-1 (Mb (v_rot - v) + h (H^T f + G^T (u - d w))),
M_v = E^T Mt E = Mb + (Iw + h d) G^T G: eq. 17 on the range of J plus the centripetal term
and rolling resistance. If no roller rolls or slides, the base rolls straight, vy = wz = 0,
w_i = vx / r_i. Each fast step checks that its mode still holds (a bound, a sign); the
first step that does not takes the general solve.
"""

import itertools
import math
from typing import NamedTuple, Tuple

import numpy as np

GRAVITY = 9.80665  # standard gravity [m/s^2]
SQRT1_2 = math.sqrt(0.5)
ROLLER_ANGLE = 45.0  # the paper's rollers [deg from the wheel's axle]


def roller_axes(actual_roller_angle):
    """
    Return s_i (4 x 2): the rollers' axes at the floor, angle alpha_i from the wheel's axle.

    s_1 = s_3 = (sin a, cos a), s_2 = s_4 = (sin a, -cos a): at 45 deg (1, +-1)/sqrt2, J(alpha)
    of the paper; one angle for all four wheels or one each.
    """
    alpha = np.broadcast_to(np.asarray(actual_roller_angle, dtype=float).reshape(-1), (4,))
    sx = np.where(alpha == ROLLER_ANGLE, SQRT1_2, np.sin(np.radians(alpha)))
    sy = np.where(alpha == ROLLER_ANGLE, SQRT1_2, np.cos(np.radians(alpha)))
    return np.column_stack([sx, sy * np.array([1.0, -1.0, 1.0, -1.0])])


# Largest condition number (Jacobi-scaled) of the reduced inertia M_v that the step keeps
# accurate in double precision; beyond it params refuses the parameters (a body of almost
# no inertia about its centre of mass on heavy wheels, far from them).
MAX_CONDITION = 1e6


def reduced_inertia_condition(mass, inertia_z, wheel_inertia, wheel_radius, half_track_width,
                              half_wheelbase, center_of_mass, actual_wheel_radius_scale,
                              actual_roller_angle):
    """
    Return the larger Jacobi-scaled condition number of M_v and of A_W.

    M_v = diag(m, m, Iz) + Iw G^T G is the body's inertia on sigma = 0 (the rolling
    constraint, w = G v), which the fast paths solve against; A_W = W^T Mg^-1 W the
    Delassus matrix of the four contacts, which the general step's solve inverts.
    """
    a, b = float(half_track_width), float(half_wheelbase)
    cx, cy = float(center_of_mass[0]), float(center_of_mass[1])
    s = roller_axes(actual_roller_angle)
    d = np.array([[b, -a], [b, a], [-b, a], [-b, -a]]) - (cx, cy)
    radii = float(wheel_radius) * np.asarray(actual_wheel_radius_scale, dtype=float)
    W_body = np.column_stack([s[:, 0], s[:, 1], -s[:, 0] * d[:, 1] + s[:, 1] * d[:, 0]])
    G = W_body / (radii * s[:, 0])[:, None]
    M_v = np.diag([mass, mass, inertia_z]) + wheel_inertia * G.T @ G
    A_W = (W_body / [mass, mass, inertia_z]) @ W_body.T + np.diag(
        (radii * s[:, 0]) ** 2 / wheel_inertia)
    out = 0.0
    for M in (M_v, A_W):
        scale = 1.0 / np.sqrt(np.diag(M))
        out = max(out, float(np.linalg.cond(M * scale[:, None] * scale[None, :])))
    return out


class BoxSolver:
    """
    Minimize 1/2 |y* + J L|^2 over |L_i| <= cap_i: the contact impulses L of one step.

    In contact.py y = Mt^(1/2) nu (Mt the step's mass matrix), J = Mt^(-1/2) (the contact
    directions) and y* the velocity before the impulses; y+ = y* + J L. It is the box QP
    min 1/2 L^T A L + b^T L with A = J^T J (the Delassus matrix) and b = J^T y*, whose KKT
    conditions with the gradient g = J^T y+ (the post-step contact speeds) are: g_i = 0
    where L_i is inside its bound, g_i <= 0 at +cap_i, g_i >= 0 at -cap_i.

    An active-set iteration (clamp the free unknown furthest beyond its bound; release a
    clamped one whose gradient pulls it inside) and, should it cycle, every pattern of free
    and clamped unknowns: the problem is convex, so a pattern that meets the conditions is a
    minimum, and one does. For a pattern, y+ is the orthogonal projection of y* + J_c L_c
    (the clamped impulses) off the span of the free columns J_f: the kinetic energy can only
    fall, however ill-conditioned J_f is. Where the free columns are dependent (contact.py's
    rolling resistance: a wheel pair's sideways squeeze moves nothing) L is not unique but
    y+ is; the free L_f is the least-norm one, and if it has an unknown beyond its bound,
    moving along the null space until one reaches it gives another solution with that
    unknown clamped, which the iteration finds. The columns are scaled to unit length and
    each free set's projector and pseudoinverse (SVD) computed once (J is constant in
    base_link). An infinite cap is no bound.
    """

    RANK_TOL = 1e-13  # singular values below this (of unit columns) are dependence

    def __init__(self, J, max_iter=None):
        J = np.asarray(J, dtype=float)
        n = self.n = J.shape[1]
        self.max_iter = 4 * n + 8 if max_iter is None else max_iter
        self.d = np.linalg.norm(J, axis=0)
        self.J = J / self.d
        self.sets = {}
        for free in itertools.product((False, True), repeat=n):
            idx, fixed = np.flatnonzero(free), np.flatnonzero(~np.array(free))
            if len(idx):
                U, sv, Vt = np.linalg.svd(self.J[:, idx], full_matrices=False)
                keep = sv > self.RANK_TOL * sv[0]
                Q = U[:, keep]
                pinv = (Vt[keep].T / sv[keep]) @ Q.T
                self.sets[free] = (idx, fixed, Q, pinv, self.J[:, fixed])

    def _solve(self, state, y_star, cap):
        """(L, y+) with the clamped unknowns at their bounds and the free ones solved for."""
        lam = state * cap
        free = tuple((state == 0).tolist())
        if not any(free):
            return lam, y_star + self.J @ lam
        idx, fixed, Q, pinv, J_c = self.sets[free]
        y = y_star + J_c @ lam[fixed]
        lam[idx] = -pinv @ y
        return lam, y - Q @ (Q.T @ y)

    def solve(self, y_star, cap, guess=None):
        """
        Return (L, clamped, y+); clamped[i] when L_i is at its bound.

        guess: a starting pattern (+1 / -1 at the bounds, 0 free), e.g. the last step's;
        by default the unknowns beyond their bounds in the unconstrained solution.
        """
        d = self.d
        y_star = np.asarray(y_star, dtype=float)
        cap = np.asarray(cap, dtype=float) * d       # the scaled unknowns: d L
        bounded = cap < math.inf
        tol = 1e-11 * max(float(np.max(np.abs(y_star))), 1e-300)   # a speed, scaled as y
        cap_0 = np.where(bounded, cap, 0.0)          # what a clamped unknown would be at
        if guess is None:
            lam = self._solve(np.zeros(self.n), y_star, cap_0)[0]
            guess = np.sign(lam) * (np.abs(lam) > cap)
        state = np.where(bounded, np.asarray(guess, dtype=float), 0.0)
        for _ in range(self.max_iter):
            lam, y = self._solve(state, y_star, cap_0)
            excess = np.where(state == 0, np.abs(lam) - cap, -math.inf)
            worst = int(np.argmax(excess))
            if excess[worst] > tol:
                state[worst] = math.copysign(1.0, lam[worst])
                continue
            pull = np.where(state != 0, state * (self.J.T @ y), -math.inf)
            worst = int(np.argmax(pull))
            if pull[worst] <= tol:  # at +cap g <= 0, at -cap g >= 0: the conditions hold
                return self._result(lam, state, cap, y)
            state[worst] = 0.0
        choices = [(0.0, 1.0, -1.0) if c else (0.0,) for c in bounded]
        best = None
        for pattern in itertools.product(*choices):
            pattern = np.array(pattern)
            lam, y = self._solve(pattern, y_star, cap_0)
            violation = max(float(np.max(np.where(pattern == 0, np.abs(lam) - cap, 0.0))),
                            float(np.max(pattern * (self.J.T @ y))))
            if best is None or violation < best[0]:
                best = (violation, lam, pattern, y)
            if violation <= tol:
                break
        _, lam, pattern, y = best
        return self._result(lam, pattern, cap, y)  # the least violation: round-off at worst

    def _result(self, lam, state, cap, y):
        return np.clip(lam, -cap, cap) / self.d, state != 0, y   # round-off past a bound


def solve_box(A, b, cap):
    """Minimize 1/2 L^T A L + b^T L over |L_i| <= cap_i, A definite (BoxSolver, once)."""
    w, V = np.linalg.eigh(np.asarray(A, dtype=float))
    J = np.sqrt(w)[:, None] * V.T                      # A = J^T J
    lam, clamped, _ = BoxSolver(J).solve((V.T @ np.asarray(b, dtype=float)) / np.sqrt(w), cap)
    return lam, clamped


class ReducedForm(NamedTuple):
    """
    Hold the constants of the body models' fast paths, as Python floats.

    simulated_base's _rolling_steps and _fixed_steps read them by name; row-major matrices
    as tuples of rows.

    Rolling (all rollers stick along their axes, w = G v): G (4 x 3), H (4 x 3, rho = H v),
    M_v_inv (3 x 3, of M_v = Mb + (Iw + h d) G^T G), wheel_t (T's wheel entries -r_i t_ix),
    wheel_k (1/(r_i s_ix): Lambda_i = that times Iw (w_i - w+_i) + h (u_i - d w+_i) +
    wheel_t_i Phi_i). Loads: n0, n_ax, n_ay, transfer (whether they change with the
    acceleration). Fixed (no roller slides or rolls: w_i = vx / r_i, vy = wz = 0):
    inv_r (1/r_i), m_fixed = m + Iw sum 1/r_i^2, m_fixed_h = m + (Iw + h d) sum 1/r_i^2,
    axes (s_ix, s_iy), arm_y (p_iy - c_y), track (2 b). Scalars: d, iw, m, c_rr, mu
    (None in rigid_body: no bound), cx, cy, weight (m g).
    """

    G: Tuple
    H: Tuple
    M_v_inv: Tuple
    wheel_t: Tuple
    wheel_k: Tuple
    n0: Tuple
    n_ax: Tuple
    n_ay: Tuple
    transfer: bool
    inv_r: Tuple
    m_fixed: float
    m_fixed_h: float
    axes: Tuple
    arm_y: Tuple
    track: float
    d: float
    iw: float
    m: float
    c_rr: float
    mu: object
    cx: float
    cy: float
    weight: float


def _rows(M):
    return tuple(tuple(float(x) for x in row) for row in np.atleast_2d(M))


class BodyModel:
    """
    One base on the floor, rigid_body or roller_contact: state nu, one step at a time.

    Parameters by their schema names; wheel_radius is the nominal radius and
    actual_wheel_radius_scale the true radii over it, actual_roller_angle the rollers'.

    mode says what the last step (or set_state) found, for the fast paths: 'rolling' (no
    roller slides along its axis and every roller rolls, rolling_sign its direction, 0
    without rolling resistance), 'fixed' (no roller slides or rolls: the base rolls
    straight on its wheels) or None (anything else: the general step).
    """

    MODELS = ('rigid_body', 'roller_contact')

    def __init__(self, model, h, mass, inertia_z, wheel_inertia, viscous_friction,
                 wheel_radius, half_track_width, half_wheelbase, friction_coefficient,
                 rolling_resistance, center_of_mass, actual_wheel_radius_scale,
                 actual_roller_angle=(ROLLER_ANGLE,)):
        if model not in self.MODELS:
            raise ValueError('unknown model %r' % (model,))
        self.model, self.h = model, float(h)
        self.roller = model == 'roller_contact'
        a, b = float(half_track_width), float(half_wheelbase)
        m, iz, iw = float(mass), float(inertia_z), float(wheel_inertia)
        self.mass, self.wheel_inertia = m, iw
        d_m = self.viscous_friction = float(viscous_friction)
        self.mu = float(friction_coefficient)
        self.c_rr = float(rolling_resistance)
        cx, cy, hc = (float(v) for v in center_of_mass)
        self.com = (cx, cy, hc)
        self.radii = float(wheel_radius) * np.asarray(actual_wheel_radius_scale, dtype=float)
        self.points = np.array([[b, -a], [b, a], [-b, a], [-b, -a]])    # p_i in base_link
        s = self.axes = roller_axes(actual_roller_angle)
        t = np.column_stack([-s[:, 1], s[:, 0]])                          # t_i = z x s_i
        d = self.points - (cx, cy)                                        # p_i - c
        self.W = self._jacobian(s, d)
        self.T = self._jacobian(t, d)
        self.m_diag = np.array([m, m, iz, iw, iw, iw, iw])               # Mg
        # viscous friction implicit: the wheels' rows of the step carry Iw + h d
        self.m_step = self.m_diag + self.h * np.array([0.0, 0.0, 0.0] + [d_m] * 4)
        self.m_step_inv = 1.0 / self.m_step
        # the contact directions of the solve: along the roller axes (friction) and, with
        # rolling resistance, across them
        self.dirs = np.hstack([self.W, self.T]) if self.c_rr > 0.0 else self.W
        self.m_step_sqrt = np.sqrt(self.m_step)
        self.box = BoxSolver(self.dirs / self.m_step_sqrt[:, None])
        self.A = self.dirs.T @ (self.m_step_inv[:, None] * self.dirs)     # Delassus matrix
        # Reduced form: w = G v on sigma = 0 (W_body^T v + diag(-r_i s_ix) w = 0).
        self.G = self.W[:3].T / (self.radii * s[:, 0])[:, None]
        self.E = np.vstack([np.eye(3), self.G])
        self.M_v = self.E.T @ (self.m_step[:, None] * self.E)
        self.H = self.T.T @ self.E                                        # rho = H v
        # Normal loads N = n0 + Nx a_x + Ny a_y (least-norm share + load transfer).
        x, y = self.points[:, 0], self.points[:, 1]
        self.weight = m * GRAVITY
        self.n0 = m * (GRAVITY / 4.0 + x * GRAVITY * cx / (4 * b * b)
                       + y * GRAVITY * cy / (4 * a * a))
        self.n_ax = -m * x * hc / (4 * b * b)
        self.n_ay = -m * y * hc / (4 * a * a)
        inv_r = 1.0 / self.radii
        self.reduced = ReducedForm(
            G=_rows(self.G), H=_rows(self.H), M_v_inv=_rows(np.linalg.inv(self.M_v)),
            wheel_t=tuple(float(self.T[3 + i, i]) for i in range(4)),
            wheel_k=tuple((1.0 / (self.radii * s[:, 0])).tolist()),
            n0=tuple(self.n0.tolist()), n_ax=tuple(self.n_ax.tolist()),
            n_ay=tuple(self.n_ay.tolist()), transfer=hc != 0.0 or not np.all(self.n0 > 0.0),
            inv_r=tuple(inv_r.tolist()), m_fixed=m + iw * float(inv_r @ inv_r),
            m_fixed_h=m + (iw + self.h * d_m) * float(inv_r @ inv_r), axes=_rows(s),
            arm_y=tuple(d[:, 1].tolist()), track=2.0 * b, d=d_m, iw=iw, m=m,
            c_rr=self.c_rr, mu=self.mu if self.roller else None, cx=cx, cy=cy,
            weight=self.weight)
        self.nu = np.zeros(7)
        self.accel = np.zeros(2)       # centre of mass acceleration of the last step
        self.slip = np.zeros(4)        # sigma+ of the last step [m/s]
        self.sliding = np.zeros(4, dtype=bool)  # contacts at their friction limit, last step
        self.impulse = np.zeros(4)     # Lambda of the last step [N s]
        self.rolling_impulse = np.zeros(4)  # Phi, rolling resistance, of the last step [N s]
        self._pattern = np.zeros(len(self.A))
        self.mode, self.rolling_sign = 'fixed', (0.0,) * 4

    def _jacobian(self, e, d):
        """Rows of e_i . v_c,i in nu: body (e_x, e_y, e . z x d_i), wheel i -r_i e_ix."""
        J = np.zeros((7, 4))
        J[0], J[1] = e[:, 0], e[:, 1]
        J[2] = -e[:, 0] * d[:, 1] + e[:, 1] * d[:, 0]
        J[3:] = np.diag(-self.radii * e[:, 0])
        return J

    # State -------------------------------------------------------------------------------

    @property
    def twist(self):
        """Return the twist of base_link in base_link: (vx + wz c_y, vy - wz c_x, wz)."""
        vx, vy, wz = self.nu[:3]
        cx, cy, _ = self.com
        return np.array([vx + wz * cy, vy - wz * cx, wz])

    @property
    def wheel_speeds(self):
        """Return the four wheel speeds [rad/s]."""
        return self.nu[3:]

    def set_state(self, twist, wheel_speeds):
        """Set base_link's twist and the wheel speeds (not projected: they may slip)."""
        vx, vy, wz = (float(v) for v in twist)
        cx, cy, _ = self.com
        self.nu = np.concatenate([[vx - wz * cy, vy + wz * cx, wz], wheel_speeds])
        self._find_mode()

    def roll(self):
        """Put the wheels on the body's motion: w = G v (the rigid constraint)."""
        self.nu[3:] = self.G @ self.nu[:3]
        self._find_mode()

    def _find_mode(self, sliding=None):
        """
        Find the mode the state is in, as the fast paths take it (they check it each step).

        sliding: whether the last step's solve had a roller at its friction bound (None: a
        state set from outside, judged by sigma = 0). Then 'rolling' if every roller rolls
        (with rolling_sign its direction; without rolling resistance any state on sigma =
        0), 'fixed' if none does (the base rolls straight), else general (None).
        """
        tol = 1e-12 * (1.0 + float(np.max(np.abs(self.nu))))
        if sliding is None:
            self._pattern = np.zeros(len(self.A))
            sliding = not np.all(np.abs(self.W.T @ self.nu) <= tol)
        self.mode, self.rolling_sign = None, (0.0,) * 4
        if sliding:
            return
        rho = self.T.T @ self.nu
        if self.c_rr == 0.0:
            self.mode = 'rolling'
        elif np.all(np.abs(rho) > tol):
            self.mode, self.rolling_sign = 'rolling', tuple(np.sign(rho).tolist())
        elif np.all(np.abs(rho) <= tol):
            self.mode = 'fixed'

    @property
    def energy(self):
        """Return the kinetic energy 1/2 nu^T Mg nu of body and wheels [J]."""
        return 0.5 * float(self.nu @ (self.m_diag * self.nu))

    def loads(self, accel=None):
        """
        Return the normal loads N_i [N] for a centre of mass acceleration (default: last).

        A wheel whose load would be negative lifts and carries none; the others then carry
        the weight between them, in proportion (the sum is always m g).
        """
        ax, ay = self.accel if accel is None else accel
        N = self.n0 + self.n_ax * ax + self.n_ay * ay
        if np.all(N >= 0.0):
            return N
        N = np.maximum(N, 0.0)
        total = float(N.sum())
        return N * (self.weight / total) if total > 0.0 else np.full(4, self.weight / 4)

    # Stepping ----------------------------------------------------------------------------

    def _rotated(self, nu):
        """Return nu with the body's velocity turned by -wz h (the frame turns by wz h)."""
        c, s = math.cos(nu[2] * self.h), math.sin(nu[2] * self.h)
        out = nu.copy()
        out[0], out[1] = c * nu[0] + s * nu[1], -s * nu[0] + c * nu[1]
        return out

    def step(self, u):
        """
        One step with the wheel torques u held: steps 1-3 of the module docstring.

        Returns the new nu; the impulses, slip speeds, sliding contacts, the mode and the
        acceleration of the step are kept (impulse, rolling_impulse, slip, sliding, mode,
        accel).
        """
        h = self.h
        N = self.loads()
        nu_rot = self._rotated(self.nu)
        p = self.m_diag * nu_rot
        p[3:] += h * np.asarray(u, dtype=float)
        nu_star = p * self.m_step_inv
        y_star = nu_star * self.m_step_sqrt
        n = len(self._pattern)
        cap = np.full(n, math.inf)
        if self.roller:
            cap[:4] = self.mu * N * h
        if n > 4:
            cap[4:] = self.c_rr * N * h
        x, clamped, y = self.box.solve(y_star, cap, self._pattern)
        self._pattern = np.sign(x) * clamped
        self.nu = y / self.m_step_sqrt
        self.accel = (self.nu[:2] - nu_rot[:2]) / h
        sliding = clamped[:4]
        self.impulse, self.sliding = x[:4], sliding
        self.rolling_impulse = x[4:] if self.c_rr > 0.0 else np.zeros(4)
        self.slip = self.W.T @ self.nu if sliding.any() else np.zeros(4)
        self._find_mode(sliding.any())
        return self.nu
