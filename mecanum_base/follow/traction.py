"""
What the floor transmits: the body accelerations that need no slip. Pure numpy.

Frames. base_link (REP 103), the floor the plane z = 0; wheel i touches it at p_i:
1 front-right (b, -a), 2 front-left (b, a), 3 rear-left (-b, a), 4 rear-right (-b, -a);
c = center_of_mass (c_x, c_y in base_link, h its height). The acceleration is that of the
centre of mass, inertial, in base_link axes, a = (a_x, a_y), with the angular acceleration
alpha: q = (a_x, a_y, alpha). The model is contact.py's (the simulated base's
roller_contact), derived here for the follower:

1. A roller passes force only along its axis s_i (s_1 = s_3 = (1, 1)/sqrt2,
   s_2 = s_4 = (1, -1)/sqrt2): the friction force lambda_i, no slip while
   |lambda_i| <= mu N_i (Coulomb, contact.py's box).
2. Newton-Euler about c:  (m a_x, m a_y, Iz alpha) = S lambda,  S = [s_i; (p_i - c) x s_i],
   the body rows of contact.py's W. With c = 0, S = (r / sqrt2) J^T (eq. 4-7's J).
3. S has one null direction (forces that squeeze the chassis and move nothing). Which
   lambda the wheels push with: the speed loops are fed the inverse kinematics, w = J v, so
   their errors, integrators and torques have no component along n = (1, 1, -1, -1)
   (n^T J = 0), nor have the wheel speeds and accelerations of a rolling body; wheel i's
   equation Iw wdot_i = u_i - d w_i - (r / sqrt2) lambda_i then gives n . lambda = 0. So
       lambda = L (m a_x, m a_y, Iz alpha),   L = the first three columns of [S; n^T]^-1,
   with c = 0:  lambda_i = (m a_x + sy_i m a_y + sz_i Iz alpha / k) / (2 sqrt2),
   sy = (1, -1, 1, -1), sz = (1, -1, -1, 1), k = a + b.
4. Loads: contact.py's least-norm share with the moment of the inertial force (load
   transfer), linear in a:
       N_i = m (g/4 + x_i (g c_x - a_x h)/(4 b^2) + y_i (g c_y - a_y h)/(4 a^2)).
5. No slip at any wheel iff  |L_i (m a, Iz alpha)| <= mu N_i(a)  for i = 1..4: eight
   half-spaces  G q <= e  (`rows`), linear in q since N is: a convex polytope, which
   `margin` then scales (q is taken iff q / margin is inside). Its sections:
   h = 0, c = 0, alpha = 0:  |a_x| + |a_y| <= mu g / sqrt2 (all four rollers pull forward
   or sideways; on a diagonal only the two whose axes lie along it: mu g / 2); a raised
   centre of mass unloads the leading pair: forward  a_x <= mu g / (sqrt2 + mu h / b),
   sideways  a_y <= mu g / (sqrt2 + mu h / a); an angular acceleration takes its share of
   every contact's force (|Iz alpha / (m k)| off the same sum).
Left out: rolling resistance. contact.py solves it as set-valued friction across the
rollers, phi_i along t_i with |phi_i| <= c_rr N_i, together with the axial friction; the two
bounds are a box, so it takes nothing of mu N_i at its own contact, but it moves the bound.
A roller that rolls (rho_i != 0) drags, phi_i = -c_rr N_i sign(rho_i), a force on the body
the rollers' axial friction must then balance as well (step 2 with T's body rows times
phi on the right): speeding up along the motion the bound shrinks by about c_rr / mu
(sideways or on a diagonal with c = 0 and h = 0, by exactly that: 3 % at mu 0.3,
c_rr 0.01), braking it grows as much. Where no roller rolls (straight ahead or back,
rho = 0) phi is static friction the contact passes beside lambda, and the bound grows by up
to c_rr / mu. `margin` (the follower's traction_margin, 0.8) covers the loss, and the speed
loops' overshoot (test_traction.py).
"""

import math

from mecanum_base.core.constants import GRAVITY
from mecanum_base.core.kinematics import NULL_DIRECTION
import numpy as np

_S = math.sqrt(0.5) * np.array([[1.0, 1.0], [1.0, -1.0], [1.0, 1.0], [1.0, -1.0]])


class Traction:
    """
    The polytope of centre-of-mass accelerations q = (a_x, a_y, alpha) that need no slip.

    Geometry by the schema's names; mu the floor's friction (what the user believes it is),
    margin the share of it to use.
    """

    def __init__(self, half_track_width, half_wheelbase, mass, inertia_z, center_of_mass, mu,
                 margin=1.0):
        a, b = float(half_track_width), float(half_wheelbase)
        m, iz = float(mass), float(inertia_z)
        cx, cy, h = (float(v) for v in center_of_mass)
        mu, margin = float(mu), float(margin)
        if not (a > 0 and b > 0 and m > 0 and iz > 0 and mu > 0 and 0 < margin <= 1
                and h >= 0 and all(map(math.isfinite, (a, b, m, iz, cx, cy, h, mu)))):
            raise ValueError('need a, b, mass, inertia_z, mu > 0, 0 < margin <= 1, h >= 0')
        self.mu, self.margin, self.mass, self.inertia_z = mu, margin, m, iz
        self.geometry = (a, b)
        self.center_of_mass = (cx, cy, h)
        self.points = np.array([[b, -a], [b, a], [-b, a], [-b, -a]])
        d = self.points - (cx, cy)
        # S: (Fx, Fy, Mz about c) = S lambda  (step 2)
        self.S = np.vstack([_S[:, 0], _S[:, 1], d[:, 0] * _S[:, 1] - d[:, 1] * _S[:, 0]])
        # L: lambda = L (Fx, Fy, Mz) with n . lambda = 0  (step 3)
        self.L = np.linalg.inv(np.vstack([self.S, NULL_DIRECTION]))[:, :3]
        x, y = self.points[:, 0], self.points[:, 1]
        # N = n0 + n_q q  (step 4, contact.py's loads)
        self.n0 = m * (GRAVITY / 4.0 + x * GRAVITY * cx / (4 * b * b)
                       + y * GRAVITY * cy / (4 * a * a))
        self.n_q = np.column_stack([-m * x * h / (4 * b * b), -m * y * h / (4 * a * a),
                                    np.zeros(4)])
        # lambda = F_q q:  F_q = L diag(m, m, Iz)
        self.F_q = self.L * np.array([m, m, iz])[None, :]
        # G q <= e  (step 5): +-lambda_i - mu N_i <= 0, the polytope then scaled by margin
        self.G = np.vstack([self.F_q - mu * self.n_q, -self.F_q - mu * self.n_q])
        self.e = margin * mu * np.concatenate([self.n0, self.n0])

    def with_mu(self, mu):
        """Return the same body on a floor of another mu (the margin kept)."""
        a, b = self.geometry
        return Traction(a, b, self.mass, self.inertia_z, self.center_of_mass, mu, self.margin)

    def rows(self):
        """Return the rows G, e: no slip iff G @ (a_x, a_y, alpha) <= e, eight (step 5)."""
        return self.G, self.e

    def forces(self, q):
        """Return the roller forces lambda [N] that accelerate the body by q (step 3)."""
        return self.F_q @ np.asarray(q, dtype=float)

    def loads(self, q):
        """Return the normal loads N_i [N] at acceleration q (step 4, not clipped)."""
        return self.n0 + self.n_q @ np.asarray(q, dtype=float)

    def scale(self, q):
        """Return the largest s >= 0 with s q inside the polytope (inf for q = 0)."""
        g = self.G @ np.asarray(q, dtype=float)
        pos = g > 0
        return float(np.min(self.e[pos] / g[pos])) if pos.any() else math.inf

    def contains(self, q):
        """Whether q needs no slip (with the margin)."""
        return bool(np.all(self.G @ np.asarray(q, dtype=float) <= self.e))


def com_acceleration(accel, alpha, wz, center_of_mass):
    """
    Return the centre of mass's (a_x, a_y) from base_link's acceleration, base_link axes.

    a_c = a + alpha z x c - wz^2 c  (the rigid body's acceleration field).
    """
    cx, cy = center_of_mass[0], center_of_mass[1]
    return accel[0] - alpha * cy - wz * wz * cx, accel[1] + alpha * cx - wz * wz * cy
