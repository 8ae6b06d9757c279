"""
The body model `paper`: the paper's dynamics of the base, M qdd + D_M qd = u (eq. 12-17).

q is the four wheel angles in wheel order (front-right, front-left, rear-left, rear-right),
each positive when that wheel alone pushes the robot forward; u is the four wheel torques.
The model is linear with constant coefficients, so a step with the torque held (zero-order
hold) is exact: x' = Ad x + Bd u with Ad, Bd from one matrix exponential per parameter set.
The body's true pose is the SE(2) integral of the forward kinematics (eq. 8-11, with the
true radii) of each step's wheel angle increments.

The fast path (`Paper.fast_steps`): while no ESC saturates, ESC and model together are one
linear system s' = Phi s + Gamma r in s = (q, qd, z) (z the integrators, r the setpoints),
the ESC's part of it the PI law's own matrices (esc.pi_matrices), so a whole feedback
period of steps is one precomputed matrix product; a period in which any torque would
saturate is stepped one step at a time (the general path). Both give the same result to
rounding.
"""

import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.physics.body import Body
from mecanum_base.physics.esc import pi_matrices
import numpy as np


def mass_matrix(mass, inertia_z, wheel_inertia, wheel_radius, half_track_width, half_wheelbase):
    """
    Inertia matrix M of the wheel angles (paper eq. 15-16).

    A = m r^2/8, B = Iz r^2/(16 k^2), C = A + B + Iw, D = A - B, k = a + b. The matrix is
    the same in the paper's frame and in ROS's: it acts on wheel angles, not on body axes.
    """
    r, k = wheel_radius, half_track_width + half_wheelbase
    a_ = mass * r * r / 8.0
    b_ = inertia_z * r * r / (16.0 * k * k)
    c_ = a_ + b_ + wheel_inertia
    d_ = a_ - b_
    return np.array([
        [c_, -b_, d_, b_],
        [-b_, c_, b_, d_],
        [d_, b_, c_, -b_],
        [b_, d_, -b_, c_],
    ])


def kinetic_energy(M, qd):
    """Kinetic energy of body and wheels, 1/2 qd^T M qd (paper eq. 12) [J]."""
    qd = np.asarray(qd, dtype=float)
    return 0.5 * float(qd @ M @ qd)


def expm(A):
    """
    Matrix exponential by scaling and squaring of a Taylor series. Numpy only.

    A is scaled by 2^-s until its 1-norm is below 1/2, where the series converges to
    double precision in under 20 terms, and the result is squared s times.
    """
    A = np.asarray(A, dtype=float)
    norm = float(np.max(np.sum(np.abs(A), axis=0))) if A.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = A / (2.0 ** s)
    result = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for n in range(1, 40):
        term = term @ X / n
        result = result + term
        if np.max(np.abs(term)) <= 1e-17 * np.max(np.abs(result)):
            break
    for _ in range(s):
        result = result @ result
    return result


class WheelDynamics:
    """
    The model as a linear system in x = (q, qd), eight states, input u, four torques.

    xd = A x + B u with A = [[0, I], [0, -M^-1 D_M]], B = [[0], [M^-1]], D_M = d I.
    """

    def __init__(self, M, viscous_friction):
        self.M = np.asarray(M, dtype=float)
        self.viscous_friction = float(viscous_friction)
        m_inv = np.linalg.inv(self.M)
        self.A = np.zeros((8, 8))
        self.A[:4, 4:] = np.eye(4)
        self.A[4:, 4:] = -self.viscous_friction * m_inv
        self.B = np.zeros((8, 4))
        self.B[4:, :] = m_inv

    def derivative(self, x, u):
        """Return xd = A x + B u."""
        return self.A @ x + self.B @ u

    def zoh(self, h):
        """Exact discretization with the torque held over h: (Ad, Bd), x' = Ad x + Bd u."""
        F = np.zeros((12, 12))
        F[:8, :8] = self.A
        F[:8, 8:] = self.B
        E = expm(F * h)  # exp([[A, B], [0, 0]] h) = [[Ad, Bd], [0, I]]
        return E[:8, :8], E[:8, 8:]

    def rk4_step(self, x, u, h):
        """One classical Runge-Kutta step with u held: the reference for tests and bench."""
        f = self.derivative
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def energy(self, x):
        """Kinetic energy of the state x = (q, qd) [J]."""
        return kinetic_energy(self.M, x[4:])


class Paper(Body):
    """The paper's model of one base (parameters by their schema names), stepped with h."""

    name = 'paper'

    @classmethod
    def from_params(cls, p, h):
        """Return the model of the parameters p (schema names), step h."""
        return cls(p, h)

    def __init__(self, p, h):
        self.h = h
        self.M = mass_matrix(p['mass'], p['inertia_z'], p['wheel_inertia'], p['wheel_radius'],
                             p['half_track_width'], p['half_wheelbase'])
        self.dynamics = WheelDynamics(self.M, p['viscous_friction'])
        self.Ad, self.Bd = self.dynamics.zoh(h)
        self._AB = np.hstack([self.Ad, self.Bd])
        geometry = (p['wheel_radius'], p['half_track_width'], p['half_wheelbase'])
        self.kinematics = MecanumKinematics(*geometry)
        # the forward kinematics with the true radii: J+ S
        self.fk_true = MecanumKinematics(*geometry, p['actual_wheel_radius_scale']).J_pinv
        self.radii = p['wheel_radius'] * np.asarray(p['actual_wheel_radius_scale'])
        self.qd = np.zeros(4)
        self._last = (self.qd, 1)      # the wheel speeds before the last run of steps, and n
        self._fast_key, self._fast = None, None

    @property
    def wheel_speeds(self):
        """Return the four wheel speeds [rad/s]."""
        return self.qd

    def set_wheel_speeds(self, w):
        """Set the four wheel speeds [rad/s]."""
        self.qd = w

    @property
    def twist(self):
        """base_link's twist: the forward kinematics of the wheel speeds, true radii."""
        return self.fk_true @ self.qd

    @property
    def energy(self):
        """Return the kinetic energy 1/2 qd^T M qd [J]."""
        return kinetic_energy(self.M, self.qd)

    @property
    def slip_speed(self):
        """
        Return the rim speed the body's motion does not explain, over sqrt2 [m/s], per wheel.

        No contact is modelled: r_i qd_i - (sqrt2 s_i . v_c,i), the null mode's motion.
        """
        rolled = self.kinematics.wheel_radius * (self.kinematics.J @ self.twist)
        return (rolled - self.radii * self.qd) * math.sqrt(0.5)

    def carry(self, old):
        """Take the wheel speeds of the model before (its body moves as its wheels say)."""
        self.qd = np.array(old.wheel_speeds, dtype=float)

    @property
    def accel(self):
        """
        base_link's acceleration (ax, ay): dv/dt + wz z x v of the forward kinematics.

        The mean over the last run of steps (one step, or a fast period).
        """
        before, steps = self._last
        vx, vy, wz = self.twist
        ax, ay, _ = self.fk_true @ (self.qd - before) / (steps * self.h)
        return np.array([ax - wz * vy, ay + wz * vx])

    def move(self, q, u):
        """One exact ZOH step from the wheel angles q: (q+, base_link's displacement)."""
        x = self._AB @ np.concatenate([q, self.qd, u])
        self._last, self.qd = (self.qd, 1), x[4:]
        return x[:4], tuple((self.fk_true @ (x[:4] - q)).tolist())

    def fast_steps(self, base, n):
        """Take a whole feedback period (n = base.period_steps) as one product if unsaturated."""
        if n != base.period_steps:
            return 0
        kp, ki_h, tmax = base.esc_gains
        if self._fast_key != (n, kp, ki_h):
            self._fast_key, self._fast = (n, kp, ki_h), self._closed_loop(n, kp, ki_h)
        y = self._fast @ np.concatenate([base.q, self.qd, base.z, base.setpoint])
        u = y[4 * n + 8:].reshape(n, 4)
        if np.max(np.abs(u)) > tmax:
            return 0
        q = np.vstack([base.q, y[:4 * n].reshape(n, 4)])
        moves = (np.diff(q, axis=0) @ self.fk_true.T).tolist()
        for ux, uy, theta in moves:
            base.pose.integrate(ux, uy, theta)
        if base.moves is not None:
            base.moves.extend(moves)
        self._last, self.qd = (self.qd, n), y[4 * n:4 * n + 4]
        base.q, base.z, base.u = q[-1].copy(), y[4 * n + 4:4 * n + 8], u[-1]
        base.steps += n
        return n

    def _closed_loop(self, n, kp, ki_h):
        """
        Return the unsaturated closed loop over n steps as one matrix on (s0, r).

        Per step u = K s + U_r r and z' = Z s + Z_r r (the PI law, esc.pi_matrices), (q,
        qd)' = Ad (q, qd) + Bd u. The rows give q after each step (for the pose), the final
        (qd, z), and the unsaturated torque of each step (to check no step saturates).
        """
        Z, U = pi_matrices(kp, ki_h)             # on (setpoint, speed, integrator)
        K = np.hstack([np.zeros((4, 4)), U[:, 4:]])       # u = K s + U_r r
        Zs = np.hstack([np.zeros((4, 4)), Z[:, 4:]])
        phi = np.vstack([self.Ad @ np.hstack([np.eye(8), np.zeros((8, 4))]) + self.Bd @ K,
                         Zs])
        gamma = np.vstack([self.Bd @ U[:, :4], Z[:, :4]])
        T = np.hstack([np.eye(12), np.zeros((12, 4))])   # s_j = T @ (s0, r), j = 0
        q_rows, u_rows = [], []
        for _ in range(n):
            u_rows.append(K @ T + np.hstack([np.zeros((4, 12)), U[:, :4]]))
            T = phi @ T + np.hstack([np.zeros((12, 12)), gamma])
            q_rows.append(T[:4])
        return np.vstack(q_rows + [T[4:]] + u_rows)   # (4n + 8 + 4n) x 16
