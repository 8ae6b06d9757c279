"""
The base as a body on a floor: what rigid_body and roller_contact share. Numpy.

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

Reduced forms (the fast paths: `rolling_step`, `fixed_step`, laws over arrays with the
robot axis last, a fleet's bases as columns, one base N = 1 through physics.kernel). While
no roller slides along its axis, nu = E v, v = (vx, vy, wz), E = [I; G], G (4 x 3) the
wheel speeds of a rolling body (w = G v; with c = 0, r_i = r and 45 deg, G = J of eq.
4-7). If every roller rolls, each Phi_i is at its bound against its rolling, and step 3 is
v+ = v + M_v^-1 (Mb (v_rot - v) + h (H^T f + G^T (u - d w))), M_v = E^T Mt E = Mb + (Iw +
h d) G^T G: eq. 17 on the range of J plus the centripetal term and rolling resistance. If
no roller rolls or slides, the base rolls straight, vy = wz = 0, w_i = vx / r_i. Each fast
step checks that its mode still holds (a bound, a sign); the first step that does not
takes the general solve.
"""

from dataclasses import dataclass, fields
import itertools
import math

from mecanum_base.core.arrays import ARRAYS, compile_steps
from mecanum_base.core.constants import GRAVITY
from mecanum_base.core.odometry import pose_step
from mecanum_base.physics.body import Body
from mecanum_base.physics.esc import pi_step
import numpy as np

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


@dataclass
class FastPath:
    """
    The constants of the fast paths by name: arrays with the robot axis last.

    One base's are built by its FloorContact (N = 1); a fleet stacks its bases' along that
    axis (`stack`), a column each. Each is a product of the model's constants, taken once
    so that a step makes fewer operations.

    Rolling (all rollers stick along their axes, w = G v): D (3 x 10), the step's velocity
    change on x = (f, q, dr): dv = M_v^-1 (h H^T f + h G^T q + m (dr, 0)), so D = M_v^-1
    [h H^T, h G^T, m E], M_v = Mb + (Iw + h d) G^T G, E the first two unit columns; G and
    GH (3 x 4 and 3 x 8: w_i = sum_j G[j, i] v_j, and then rho_i with H); swap_sign (1, -1:
    the frame's turn, (vy, -vx)); com_arm (c_y, -c_x, 0: base_link's twist from the centre
    of mass's); lam_w = Iw / (r_i s_ix), lam_h = h / (r_i s_ix), wheel_t (T's wheel entries
    -r_i t_ix): Lambda_i = lam_w (w_i - w+_i) + lam_h (u_i - d w+_i + wheel_t_i f_i).
    Loads: n0, n_ax, n_ay, weight. Fixed (no roller slides or rolls: w_i = vx / r_i, vy =
    wz = 0): inv_r, iw_r = Iw / r_i, h_r = h / r_i, fixed_v = m_fixed / m_fixed_h and
    fixed_u = h / m_fixed_h (m_fixed = m + Iw sum 1/r_i^2, m_fixed_h = m + (Iw + h d) sum
    1/r_i^2), pair_arm (2 x 4: +-(p_iy -
    c_y) / 2b, the front and rear pairs' sideways force from the F_ix), sy_sx = s_iy / s_ix
    and cap_t_sx = c_rr h / s_ix (across the rollers), sx_sy = -s_ix / s_iy and cap_s_sy =
    mu h / |s_iy| (along them, inf without a bound). Bounds: cap_h = mu h per wheel (0
    without a bound) and no_cap (inf without, else 0), rolling_floor (0, or -inf without
    rolling resistance: no rolling sign to keep). The ESC's gains kp, ki_h = ki h, tmax.
    d, iw, m, neg_crr = -c_rr. Flags (per base, one plain bool where every base has the
    same): transfer (the loads follow the acceleration), resists (c_rr > 0), bounded
    (roller_contact: friction bounds the rollers' axial impulses).
    """

    h: np.ndarray
    D: np.ndarray
    G: np.ndarray
    GH: np.ndarray
    swap_sign: np.ndarray
    com_arm: np.ndarray
    lam_w: np.ndarray
    lam_h: np.ndarray
    wheel_t: np.ndarray
    n0: np.ndarray
    n_ax: np.ndarray
    n_ay: np.ndarray
    weight: np.ndarray
    inv_r: np.ndarray
    iw_r: np.ndarray
    h_r: np.ndarray
    fixed_v: np.ndarray
    fixed_u: np.ndarray
    pair_arm: np.ndarray
    sy_sx: np.ndarray
    cap_t_sx: np.ndarray
    sx_sy: np.ndarray
    cap_s_sy: np.ndarray
    d: np.ndarray
    iw: np.ndarray
    m: np.ndarray
    neg_crr: np.ndarray
    cap_h: np.ndarray
    no_cap: np.ndarray
    rolling_floor: np.ndarray
    kp: np.ndarray
    ki_h: np.ndarray
    tmax: np.ndarray
    transfer: np.ndarray
    resists: np.ndarray
    bounded: np.ndarray

    FLAGS = ('transfer', 'resists', 'bounded')

    def __post_init__(self):
        """Keep a flag the same for every base as one plain bool (a form, not a value)."""
        for name in self.FLAGS:
            value = getattr(self, name)
            if not isinstance(value, bool) and (value.all() or not value.any()):
                setattr(self, name, bool(value.all()))

    @property
    def size(self):
        """Return the number of bases (the robot axis' length)."""
        return self.h.shape[-1]

    def _array(self, name):
        """Return a field as an array with the robot axis (a plain-bool flag broadcast)."""
        value = getattr(self, name)
        return np.full(self.size, value) if isinstance(value, bool) else value

    def values(self):
        """Return the constants (not the flags) by name, as a dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in self.FLAGS}

    def flags(self):
        """Return the flags of one base (N = 1) as plain bools, by name."""
        return {name: bool(self._array(name)[0]) for name in self.FLAGS}

    def columns(self, picks):
        """Return the constants of the bases `picks` (indices along the robot axis)."""
        return FastPath(**{f.name: np.ascontiguousarray(self._array(f.name)[..., picks])
                           for f in fields(self)})

    @staticmethod
    def stack(paths):
        """Return the bases' constants side by side (C order, the robot axis innermost)."""
        return FastPath(**{f.name: np.ascontiguousarray(
            np.concatenate([p._array(f.name) for p in paths], axis=-1))
            for f in fields(FastPath)})


# The laws ---------------------------------------------------------------------------------
# Each written once over arrays with the robot axis last (core.arrays): c a FastPath (or
# its fields by name), s the state by name: V = (vx, vy, wz) of the centre of mass, W the
# wheel speeds, A the centre of mass's acceleration of the last step, Z the ESC
# integrators, S their setpoints, o the rollers' rolling signs.

def loads(xp, c, ax, ay=None):
    """
    Return the normal loads N_i (module docstring) for a centre of mass acceleration.

    ay None: no sideways acceleration (the term left out, not added as zero).

    A wheel whose load would be negative lifts and carries none; the others then carry the
    weight between them, in proportion (the sum is always m g: the loads before clipping
    sum to it, so what is kept is at least m g > 0).
    """
    N = c.n0 + c.n_ax * ax if ay is None else c.n0 + c.n_ax * ax + c.n_ay * ay

    def shared_out():
        kept = (N + abs(N)) * 0.5              # max(N, 0), exactly
        return kept * (c.weight / xp.sum_rows(kept))
    return xp.where_any(N < 0.0, shared_out, lambda: N)


def rolling_step(xp, c, s):
    """
    One step in the mode 'rolling' (every roller sticks along its axis and rolls across it).

    contact's step in v = (vx, vy, wz) only (w = G v), the ESCs unsaturated (esc.pi_step):
        v+ = v + M_v^-1 (Mb (v_rot - v) + h (H^T f + G^T (u - d w))),
    f_i = -c_rr N_i o_i the rolling resistance at its bound against the rolling, Mb (v_rot -
    v) the frame's turn by wz h. ok fails where an ESC would saturate, (bounded) an impulse
    Lambda_i would pass mu N_i h, or (resists) a roller's rolling speed rho+_i = H_i v+
    would not keep its sign. Returns (ok, the new V, W, A, Z, U by name, the displacement
    (ux, uy, theta) of base_link in the step).
    """
    h, V, w = c.h, s.V, s.W
    z, u = pi_step(s.S, w, s.Z, c.kp, c.ki_h)
    ok = abs(u) <= c.tmax                                 # per wheel, all four at the end
    N = loads(xp, c, s.A[0], s.A[1]) if xp.flag(c.transfer) else c.n0
    f = c.neg_crr * N * s.o
    turn = V[2] * h
    # Mb (v_rot - v) / m: (c - 1) (vx, vy) + s (vy, -vx), the frame turned by wz h
    dr = (xp.cos(turn) - 1.0) * V[:2] + xp.sin(turn) * V[1::-1] * c.swap_sign
    # dv = M_v^-1 (h H^T f + h G^T (u - d w) + m (dr, 0))
    dv = xp.sum_rows(c.D * xp.concat((f, u - c.d * w, dr))[None], axis=1)
    nv = V + dv
    if xp.flag(c.resists):
        wr = xp.sum_rows(c.GH * nv[:, None], axis=0)      # w+ = G v+, rho+ = H v+
        wn = wr[:4]
        ok = ok & (wr[4:] * s.o > c.rolling_floor)
    else:
        wn = xp.sum_rows(c.G * nv[:, None], axis=0)      # w+ = G v+
    if xp.flag(c.bounded):
        lam = c.lam_w * (w - wn) + c.lam_h * (u - c.d * wn + c.wheel_t * f)
        cap_n = c.cap_h * N   # and no bound (no_cap: inf) where a base of a batch has none
        cap = xp.where(c.bounded, lambda: cap_n, lambda: cap_n + c.no_cap)
        ok = ok & (abs(lam) <= cap)
    move = (nv + nv[2] * c.com_arm) * h      # base_link's twist (vx + wz c_y, vy - wz c_x, wz)
    new = {'V': nv, 'W': wn, 'A': (dv[:2] - dr) / h, 'Z': z, 'U': u}
    return xp.all_rows(ok), new, tuple(move)


def fixed_step(xp, c, s):
    """
    One step in the mode 'fixed' (no roller slides or rolls: the base rolls straight).

    Every contact point is at rest on the floor: vy = wz = 0, w_i = vx / r_i, and the step
    reduces to
        vx+ = (m_fixed vx + h sum u_i / r_i) / m_fixed_h
    (the step's minimum along that line). The floor's forces hold it there if some sideways
    force F_iy at each wheel keeps both impulses in their bounds: along the roller axis
    |s_i . F_i| <= mu N_i h, across it |t_i . F_i| <= c_rr N_i h, with F_ix the wheel's own
    (Iw (w_i - w+_i) + h (u_i - d w+_i)) / r_i. Sideways and in yaw the body does not
    move, so F_1y + F_2y = -(F_3y + F_4y) = sum (p_iy - c_y) F_ix / (2 b): each wheel's
    bounds give an interval of F_iy, each pair's sum must be reachable. ok fails there and
    where an ESC would saturate. Returns as rolling_step.
    """
    h, vx, w = c.h, s.V[0], s.W
    z, u = pi_step(s.S, w, s.Z, c.kp, c.ki_h)
    N = loads(xp, c, s.A[0]) if xp.flag(c.transfer) else c.n0
    nvx = c.fixed_v * vx + c.fixed_u * xp.sum_rows(u * c.inv_r)
    wn = nvx * c.inv_r
    Fx = c.iw_r * (w - wn) + c.h_r * (u - c.d * wn)     # (Iw (w - w+) + h (u - d w+)) / r
    # the interval of F_iy: across the roller |t . F| = |-sy Fx + sx Fy| <= c_rr N h
    mid, half = c.sy_sx * Fx, c.cap_t_sx * N
    lo, hi = mid - half, mid + half
    if xp.flag(c.bounded):   # and along it |s . F| = |sx Fx + sy Fy| <= mu N h
        mid, half = c.sx_sy * Fx, c.cap_s_sy * N
        lo_s, hi_s = xp.maximum(lo, mid - half), xp.minimum(hi, mid + half)
        lo = xp.where(c.bounded, lambda: lo_s, lambda: lo)
        hi = xp.where(c.bounded, lambda: hi_s, lambda: hi)
    # the front pair's sideways force, and the rear's, each within its wheels' sums
    pair = xp.sum_rows(c.pair_arm * Fx[None], axis=1)
    ok = xp.all_rows((abs(u) <= c.tmax) & (lo <= hi)) & xp.all_rows(
        (lo[::2] + lo[1::2] <= pair) & (pair <= hi[::2] + hi[1::2]))
    zero = xp.zeros_like(s.V[1:])
    new = {'V': xp.concat((nvx[None], zero)), 'W': wn,
           'A': xp.concat((((nvx - vx) / h)[None], zero[1:])), 'Z': z, 'U': u}
    return ok, new, (nvx * h, zero[0], zero[0])


FAST_STEPS = {'rolling': rolling_step, 'fixed': fixed_step}

# The state of a fast step by name, and its size: the body's nu = (V, W), its acceleration,
# the ESCs' integrators, torques and setpoints, the rolling signs (a fleet's batch stacks
# these); for one base the step's kernel also carries the pose and the wheel speeds' sum.
FAST_STATE = (('V', 3), ('W', 4), ('A', 2), ('Z', 4), ('U', 4), ('S', 4), ('o', 4))
KERNEL_STATE = FAST_STATE + (('P', 3), ('SW', 4))
_KERNELS = {}


def _with_pose(law, emit=False):
    """
    Return the law's step for one base's kernel, with the pose and wheel angles in it.

    emit: it gives each step's displacement too (the IMU's record of the motion).
    """
    def step(xp, c, s):
        ok, new, move = law(xp, c, s)
        x, y, yaw = pose_step(s.P[0], s.P[1], s.P[2], *move, xp=xp)
        new.update(P=xp.stack([x, y, yaw]), SW=s.SW + new['W'], S=s.S, o=s.o)
        return (ok, new, move) if emit else (ok, new)
    return step


def kernel(mode, fast_path, emit=False):
    """
    Return the law of `mode` for one base with these flags, written out (core.arrays).

    emit: the kernel takes a list too, f(n, c, s, moves), and appends each step's
    displacement (ux, uy, theta) of base_link to it (SimulatedBase.moves).
    """
    flags = fast_path.flags()
    key = (mode, emit) + tuple(sorted(flags.items()))
    if key not in _KERNELS:
        _KERNELS[key] = compile_steps(
            _with_pose(FAST_STEPS[mode], emit), fast_path.values(), flags,
            {name: np.zeros((size, 1)) for name, size in KERNEL_STATE}, name=mode, emit=emit)
    return _KERNELS[key]


# The body ---------------------------------------------------------------------------------

class FloorContact(Body):
    """
    One base on the floor (rigid_body, roller_contact): its state nu, stepped one at a time.

    Parameters by their schema names; wheel_radius is the nominal radius and
    actual_wheel_radius_scale the true radii over it, actual_roller_angle the rollers'.
    bounded: whether friction bounds the rollers' axial impulses (roller_contact), or the
    rollers never slide along their axes (rigid_body: sigma+ = 0 exactly).

    mode says what the last step (or set_state) found, for the fast paths: 'rolling' (no
    roller slides along its axis and every roller rolls, rolling_sign its direction, 0
    without rolling resistance), 'fixed' (no roller slides or rolls: the base rolls
    straight on its wheels) or None (anything else: the general step).
    """

    bounded = True
    PARAMETERS = ('mass', 'inertia_z', 'wheel_inertia', 'viscous_friction', 'wheel_radius',
                  'half_track_width', 'half_wheelbase', 'friction_coefficient',
                  'rolling_resistance', 'center_of_mass', 'actual_wheel_radius_scale',
                  'actual_roller_angle')

    @classmethod
    def from_params(cls, p, h):
        """Return the model of the parameters p (schema names; others ignored), step h."""
        return cls(h, **{n: p[n] for n in cls.PARAMETERS if n in p})

    def __init__(self, h, mass, inertia_z, wheel_inertia, viscous_friction,
                 wheel_radius, half_track_width, half_wheelbase, friction_coefficient,
                 rolling_resistance, center_of_mass, actual_wheel_radius_scale,
                 actual_roller_angle=(ROLLER_ANGLE,)):
        self.h = float(h)
        a, b = float(half_track_width), float(half_wheelbase)
        m, iz, iw = float(mass), float(inertia_z), float(wheel_inertia)
        self.mass, self.wheel_inertia = m, iw
        d_m = self.viscous_friction = float(viscous_friction)
        self.mu = float(friction_coefficient)
        self.mu_wheels = np.full(4, self.mu)    # the mu under each wheel (floor patches)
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
        h, mu_h = self.h, self.mu * self.h if self.bounded else math.inf
        m_fixed_h = m + (iw + h * d_m) * float(inv_r @ inv_r)
        E = np.eye(3)[:, :2]
        k = 1.0 / (self.radii * s[:, 0])
        self._constants = dict(  # noqa: C408 - the FastPath's names
            h=h, D=np.linalg.inv(self.M_v) @ np.hstack([h * self.H.T, h * self.G.T, m * E]),
            G=self.G.T, GH=np.hstack([self.G.T, self.H.T]), swap_sign=np.array([1.0, -1.0]),
            com_arm=np.array([cy, -cx, 0.0]), lam_w=iw * k, lam_h=h * k,
            wheel_t=np.diag(self.T[3:]), n0=self.n0, n_ax=self.n_ax, n_ay=self.n_ay,
            weight=self.weight, inv_r=inv_r, iw_r=iw * inv_r, h_r=h * inv_r,
            fixed_v=(m + iw * float(inv_r @ inv_r)) / m_fixed_h, fixed_u=h / m_fixed_h,
            pair_arm=np.array([d[:, 1], -d[:, 1]]) / (2.0 * b), sy_sx=s[:, 1] / s[:, 0],
            cap_t_sx=self.c_rr * h / s[:, 0], sx_sy=-s[:, 0] / s[:, 1],
            cap_s_sy=mu_h / np.abs(s[:, 1]), d=d_m, iw=iw, m=m, neg_crr=-self.c_rr,
            cap_h=np.full(4, self.mu * h if self.bounded else 0.0),
            no_cap=0.0 if self.bounded else math.inf,
            rolling_floor=0.0 if self.c_rr else -math.inf,
            transfer=hc != 0.0 or not np.all(self.n0 > 0.0), resists=self.c_rr > 0.0,
            bounded=self.bounded)
        self.nu = np.zeros(7)
        self.accel = np.zeros(2)       # centre of mass acceleration of the last step
        self.slip = np.zeros(4)        # sigma+ of the last step [m/s]
        self.sliding = np.zeros(4, dtype=bool)  # contacts at their friction limit, last step
        self.impulse = np.zeros(4)     # Lambda of the last step [N s]
        self.rolling_impulse = np.zeros(4)  # Phi, rolling resistance, of the last step [N s]
        self._pattern = np.zeros(len(self.A))
        self.mode, self.rolling_sign = 'fixed', np.zeros(4)
        self._load_constants = self.fast_path(0.0, 0.0, 0.0)
        self._fast_key = self._fast = None
        self._kernels = {}

    def set_friction(self, mu_wheels):
        """
        Take the mu under each wheel (physics.floor): the friction bound of the next steps.

        Only a model whose friction bounds the rollers (roller_contact) feels it; its fast
        constants are made again when a wheel's mu changes.
        """
        mu = np.asarray(mu_wheels, dtype=float)
        if not self.bounded or np.array_equal(mu, self.mu_wheels):
            return
        self.mu_wheels = mu.copy()
        self._constants.update(cap_h=mu * self.h,
                               cap_s_sy=mu * self.h / np.abs(self.axes[:, 1]))
        self._fast_key = self._fast = None
        self._kernels = {}

    def carry(self, old):
        """Take the motion of the model before: its twist and wheel speeds (and accel)."""
        self.set_state(old.twist, old.wheel_speeds)
        self.accel = np.array(old.accel, dtype=float)

    def fast_path(self, kp, ki_h, tmax):
        """Return the FastPath of this body with these ESC gains (N = 1)."""
        values = dict(self._constants, kp=kp, ki_h=ki_h, tmax=tmax)
        return FastPath(**{k: np.asarray(v, dtype=bool if k in FastPath.FLAGS else float)[
            ..., None] for k, v in values.items()})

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

    def set_wheel_speeds(self, w):
        """Set the four wheel speeds [rad/s] (the body's velocity as it is)."""
        self.nu[3:] = w
        self._find_mode()

    @property
    def slip_speed(self):
        """Each contact's slip speed along its roller axis in the last step [m/s]."""
        return self.slip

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
        self.mode, self.rolling_sign = None, np.zeros(4)
        if sliding:
            return
        rho = self.T.T @ self.nu
        if self.c_rr == 0.0:
            self.mode = 'rolling'
        elif np.all(np.abs(rho) > tol):
            self.mode, self.rolling_sign = 'rolling', np.sign(rho)
        elif np.all(np.abs(rho) <= tol):
            self.mode = 'fixed'

    @property
    def energy(self):
        """Return the kinetic energy 1/2 nu^T Mg nu of body and wheels [J]."""
        return 0.5 * float(self.nu @ (self.m_diag * self.nu))

    def loads(self, accel=None):
        """Return the normal loads N_i [N] for a centre of mass acceleration (default: last)."""
        ax, ay = self.accel if accel is None else accel
        return loads(ARRAYS, self._load_constants, np.array([ax]), np.array([ay]))[:, 0]

    # Stepping ----------------------------------------------------------------------------

    def _rotated(self, nu):
        """Return nu with the body's velocity turned by -wz h (the frame turns by wz h)."""
        c, s = math.cos(nu[2] * self.h), math.sin(nu[2] * self.h)
        out = nu.copy()
        out[0], out[1] = c * nu[0] + s * nu[1], -s * nu[0] + c * nu[1]
        return out

    def move(self, q, u):
        """
        One step from the wheel angles q: (q+, base_link's displacement) (steps 1-4).

        The wheel angles and the pose move with the new velocities.
        """
        self.step(u)
        return q + self.h * self.nu[3:], tuple((self.h * self.twist).tolist())

    def fast_steps(self, base, n):
        """
        Up to n steps of the mode the last step found (rolling_step, fixed_step), for one base.

        The law written out for this base's flags (`kernel`), the ESC and the pose in it;
        stops before the first step that leaves the mode (that one takes `move`).
        """
        if self.mode is None:
            return 0
        fast = self.constants(base.esc_gains)
        moves = base.moves
        key = (self.mode, moves is not None)
        steps = self._kernels.get(key)
        if steps is None:
            steps = self._kernels[key] = kernel(self.mode, fast, moves is not None)
        pose = base.pose
        state = self.fast_state(base) + [pose.x, pose.y, pose.yaw, 0.0, 0.0, 0.0, 0.0]
        if moves is None:
            done, s = steps(n, self._fast_values, state)
        else:
            done, s = steps(n, self._fast_values, state, moves)
        if done:
            s = np.array(s)
            self.take(base, done, s[0:7], s[7:9], s[9:13], s[13:17], s[25:28].tolist(),
                      base.q + self.h * s[28:32])
        return done

    def __getstate__(self):
        """Pickle without the kernels (generated code: written out again where needed)."""
        return dict(self.__dict__, _kernels={})

    def constants(self, esc_gains):
        """Return the FastPath of this body with the base's ESC gains (kept while they are)."""
        if self._fast_key is not esc_gains:
            self._fast_key, self._fast = esc_gains, self.fast_path(*esc_gains)
            self._kernels = {}    # by mode, recording or not (the flags stay with the gains)
            self._fast_values = tuple(np.concatenate(
                [np.ravel(v) for v in self._fast.values().values()]).tolist())
        return self._fast

    def fast_state(self, base):
        """Return the state of a fast step (FAST_STATE's order) as a list of floats."""
        return (self.nu.tolist() + self.accel.tolist() + base.z.tolist() + base.u.tolist()
                + base.setpoint.tolist() + self.rolling_sign.tolist())

    @staticmethod
    def fast_columns(bases):
        """Return the bases' fast-step state by name (FAST_STATE), a column each (C order)."""
        nu = np.ascontiguousarray(np.array([b.body.nu for b in bases]).T)
        out = {'V': nu[:3], 'W': nu[3:]}
        for name, values in (('A', [b.body.accel for b in bases]), ('Z', [b.z for b in bases]),
                             ('U', [b.u for b in bases]), ('S', [b.setpoint for b in bases]),
                             ('o', [b.body.rolling_sign for b in bases])):
            out[name] = np.ascontiguousarray(np.array(values).T)
        return out

    def take(self, base, done, nu, accel, z, u, pose, q):
        """
        Take the state after `done` fast steps: nu, accel, the ESCs' z and u, the pose, q.

        Taken here or by a fleet's batch (physics.fleet) for many bases at once: float
        arrays, kept as given; the wheel angles q moved by h times the sum of the steps'
        wheel speeds.
        """
        self.nu, self.accel, base.z, base.u, base.q = nu, accel, z, u, q
        base.pose.x, base.pose.y, base.pose.yaw = pose
        base.steps += done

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
        if self.bounded:
            cap[:4] = self.mu_wheels * N * h
        if n > 4:
            cap[4:] = self.c_rr * N * h
        x, clamped, y = self.box.solve(y_star, cap, self._pattern)
        self._pattern = np.sign(x) * clamped
        self.nu = y / self.m_step_sqrt
        self.accel = (self.nu[:2] - nu_rot[:2]) / h
        at_limit = clamped[:4]
        # a roller slides where its friction is at the limit and it moves along its axis: at
        # the limit with sigma = 0 (to rounding) it rolls (rolling resistance above mu: the
        # friction at its bound, the wheel on the body's motion)
        sigma = self.W.T @ self.nu if at_limit.any() else np.zeros(4)
        sliding = at_limit & (np.abs(sigma) > 1e-12 * (1.0 + float(np.max(np.abs(self.nu)))))
        self.impulse, self.sliding = x[:4], sliding
        self.rolling_impulse = x[4:] if self.c_rr > 0.0 else np.zeros(4)
        self.slip = sigma if sliding.any() else np.zeros(4)
        self._find_mode(at_limit.any())
        return self.nu
