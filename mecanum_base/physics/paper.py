"""
The paper's dynamic model of the base, M qdd + D_M qd = u (eq. 12-17). Pure numpy.

q is the four wheel angles in wheel order (front-right, front-left, rear-left, rear-right),
each positive when that wheel alone pushes the robot forward; u is the four wheel torques.
The model is linear with constant coefficients, so a step with the torque held (zero-order
hold) is exact: x' = Ad x + Bd u with Ad, Bd from one matrix exponential per parameter set.
"""

import math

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
