"""
The simulated base: four ESC speed loops driving one of three dynamic models. Pure numpy.

Each physics step (1/physics_rate) every ESC samples its wheel's speed, runs a PI law with
torque saturation and anti-windup, and holds that torque over the step; the model then
moves (`dynamics_model`):

- paper: M qdd + D_M qd = u (dynamics.py, eq. 12-17) moves exactly (zero-order hold); the
  body's true pose is the SE(2) integral of the forward kinematics (eq. 8-11, with the true
  radii) of each step's wheel angle increments.
- rigid_body, roller_contact: the body and its wheels on the floor (contact.py); the true
  pose is the SE(2) integral of the body's own twist, so a kinematics error in the driver
  shows against it.

Paper model: while no ESC saturates, ESC and model together are one linear system
s' = Phi s + Gamma r in s = (q, qd, z) (z the integrators, r the setpoints), so a whole
feedback period of steps is one precomputed matrix product (the fast path); a period in
which any torque would saturate is stepped one step at a time (the general path). Both
give the same result.

Body models: while no roller slides along its axis and every roller either rolls
(`_rolling_steps`: the step reduces to the body's three velocities) or none does
(`_fixed_steps`: the base rolls straight, one velocity), the step runs in scalar Python on
contact.py's ReducedForm; a step in which an ESC saturates, a contact would slide or a
roller start or stop rolling takes the general path (contact.py's impulse solve). Both
give the same result to rounding.
"""

import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry
from mecanum_base.core.params import BY_NAME, for_node, SIM
from mecanum_base.physics.checks import combination_refusals
from mecanum_base.physics.contact import BodyModel
from mecanum_base.physics.paper import mass_matrix, WheelDynamics
import numpy as np

# The model's parameters: the sim's part of the schema, less what only its node uses.
PI, TWO_PI = math.pi, 2.0 * math.pi  # odometry.wrap_angle's

NAMES = tuple(p.name for p in for_node(SIM) if p.name not in (
    'wheel_joint_names', 'command_timeout', 'publish_clock', 'real_time_factor', 'robots'))


class SimulatedBase:
    """ESCs + dynamics + true pose; parameters by their schema names (defaults from it)."""

    def __init__(self, **params):
        self.q = np.zeros(4)          # wheel angles [rad]
        self.qd = np.zeros(4)         # wheel speeds [rad/s]
        self.z = np.zeros(4)          # ESC integrator states [N m]
        self.u = np.zeros(4)          # torque held over the last step [N m]
        self.setpoint = np.zeros(4)   # ESC speed setpoints [rad/s]
        self.pose = Odometry()        # true pose of base_link in odom, ROS frame
        self.saturated_steps = 0      # steps in which at least one torque saturated
        self.steps = 0
        self.body = None              # BodyModel of rigid_body / roller_contact, else None
        self.slip_steps = np.zeros(4, dtype=int)  # steps each contact slid (roller_contact)
        self.slip_peak = np.zeros(4)  # largest |slip speed| along each roller axis [m/s]
        self._time_base = 0.0
        self.h = 0.0                  # physics step [s], set by configure
        self.p = {}
        self._rng = None
        self.configure(**params)
        self.pose.reset(*self.p['initial_pose'])  # where it starts on the floor

    # Parameters ------------------------------------------------------------------------

    def configure(self, **params):
        """(Re)build the model for new parameters; the state and the pose carry on."""
        unknown = set(params) - set(NAMES)
        if unknown:
            raise TypeError('unknown parameters %s' % sorted(unknown))
        old_seed = self.p.get('noise_seed')
        p = {n: params.get(n, self.p.get(n, BY_NAME[n].default)) for n in NAMES}
        refused = combination_refusals(p, SIM)
        if refused:
            raise ValueError('; '.join(text for _, text in refused))
        self.p = p
        self._time_base, self.steps = self.time, 0
        self.kinematics = MecanumKinematics(
            p['wheel_radius'], p['half_track_width'], p['half_wheelbase'])
        self.M = mass_matrix(p['mass'], p['inertia_z'], p['wheel_inertia'], p['wheel_radius'],
                             p['half_track_width'], p['half_wheelbase'])
        self.dynamics = WheelDynamics(self.M, p['viscous_friction'])
        self.h = 1.0 / p['physics_rate']
        self.period_steps = max(1, int(round(p['physics_rate'] / p['feedback_rate'])))
        # the ESC law's constants (kp, ki h, torque limit): the fast paths', and the fleet's
        self.esc_gains = (p['esc_kp'], p['esc_ki'] * self.h, p['max_wheel_torque'])
        self.Ad, self.Bd = self.dynamics.zoh(self.h)
        self._AB = np.hstack([self.Ad, self.Bd])
        self._build_fast_path(self.period_steps)
        # The true radii: the paper model's pose, and the bodies' contacts (the forward
        # kinematics calibrated with the true radii: J+ S).
        self._fk_true = MecanumKinematics(
            p['wheel_radius'], p['half_track_width'], p['half_wheelbase'],
            p['actual_wheel_radius_scale']).J_pinv
        self._configure_body()
        if self._rng is None or p['noise_seed'] != old_seed:
            self._rng = np.random.default_rng(p['noise_seed'])

    def _configure_body(self):
        """Build the BodyModel of rigid_body / roller_contact; carry the motion over."""
        p, old = self.p, self.body
        if p['dynamics_model'] == 'paper':
            self.body = None
            return
        self.body = BodyModel(
            p['dynamics_model'], self.h, **{n: p[n] for n in (
                'mass', 'inertia_z', 'wheel_inertia', 'viscous_friction', 'wheel_radius',
                'half_track_width', 'half_wheelbase', 'friction_coefficient',
                'rolling_resistance', 'center_of_mass', 'actual_wheel_radius_scale',
                'actual_roller_angle')})
        if old is not None:
            self.body.set_state(old.twist, self.qd)
            self.body.accel = old.accel
        else:  # from the paper model: the body moves as its wheels say
            self.body.set_state(self._fk_true @ self.qd, self.qd)
        if p['dynamics_model'] == 'rigid_body':
            self.body.roll()
        self.qd = self.body.wheel_speeds.copy()

    def _build_fast_path(self, n):
        """
        Precompute the unsaturated closed loop over n steps as one matrix on (s0, r).

        Per step, with P = kp + ki h:  u = P (r - qd) + z,  z' = z + ki h (r - qd),
        (q, qd)' = Ad (q, qd) + Bd u. The rows give q after each step (for the pose), the
        final (qd, z), and the unsaturated torque of each step (to check no step saturates).
        """
        h, kp, ki = self.h, self.p['esc_kp'], self.p['esc_ki']
        P = kp + ki * h
        K = np.zeros((4, 12))          # u = K s + P r
        K[:, 4:8] = -P * np.eye(4)
        K[:, 8:] = np.eye(4)
        phi = np.zeros((12, 12))
        phi[:8, :] = self.Ad @ np.hstack([np.eye(8), np.zeros((8, 4))]) + self.Bd @ K
        phi[8:, 4:8] = -ki * h * np.eye(4)
        phi[8:, 8:] = np.eye(4)
        gamma = np.vstack([self.Bd * P, ki * h * np.eye(4)])
        T = np.hstack([np.eye(12), np.zeros((12, 4))])   # s_j = T @ (s0, r), j = 0
        q_rows, u_rows = [], []
        for _ in range(n):
            u_rows.append(K @ T + np.hstack([np.zeros((4, 12)), P * np.eye(4)]))
            T = phi @ T + np.hstack([np.zeros((12, 12)), gamma])
            q_rows.append(T[:4])
        self._fast_n = n
        self._fast = np.vstack(q_rows + [T[4:]] + u_rows)   # (4n + 8 + 4n) x 16

    # Stepping --------------------------------------------------------------------------

    @property
    def time(self):
        """Return the simulated time since the start [s]."""
        return self._time_base + self.steps * self.h

    def set_setpoint(self, w):
        """Command the four ESCs [rad/s], wheel order."""
        self.setpoint = np.array(w, dtype=float)

    def step(self):
        """
        One physics step, general path: PI with saturation and anti-windup, then the model.

        Anti-windup by conditional integration: while a torque is saturated and its error
        would push it further, that integrator holds.
        """
        u, z = self._esc()
        if self.body is not None:
            self._body_step(u, z)
            return
        x = self._AB @ np.concatenate([self.q, self.qd, u])
        self.pose.integrate(*(self._fk_true @ (x[:4] - self.q)).tolist())
        self.q, self.qd, self.z, self.u = x[:4], x[4:], z, u
        self.steps += 1

    def _body_step(self, u, z):
        """Move the body model one step; pose from its twist, wheel angles from its speeds."""
        body, h = self.body, self.h
        body.step(u)
        self.qd = body.nu[3:].copy()
        self.q = self.q + h * self.qd
        self.pose.integrate(*(h * body.twist).tolist())
        if body.sliding.any():
            self.slip_steps += body.sliding
            np.maximum(self.slip_peak, np.abs(body.slip), out=self.slip_peak)
        self.z, self.u = z, u
        self.steps += 1

    def _esc(self):
        """Run the four ESCs' PI law: return (torques held over the step, new integrators)."""
        tmax = self.p['max_wheel_torque']
        e = self.setpoint - self.qd
        z = self.z + self.p['esc_ki'] * self.h * e
        u = self.p['esc_kp'] * e + z
        saturated = np.abs(u) > tmax
        if saturated.any():
            z = np.where(saturated & (e * u > 0.0), self.z, z)
            u = self.p['esc_kp'] * e + z
            if np.any(np.abs(u) > tmax):
                self.saturated_steps += 1
                u = np.clip(u, -tmax, tmax)
        return u, z

    def advance(self, n=None):
        """Run n physics steps (default one feedback period), on the fast path if possible."""
        n = self.period_steps if n is None else n
        if self.body is not None:
            done = 0
            while done < n:
                mode = self.body.mode  # what the last step found: a fast path holds
                if mode == 'rolling':
                    done += self._rolling_steps(n - done)
                elif mode == 'fixed':
                    done += self._fixed_steps(n - done)
                if done < n:
                    self.step()
                    done += 1
            return
        if n == self._fast_n:
            y = self._fast @ np.concatenate([self.q, self.qd, self.z, self.setpoint])
            v = y[4 * n + 8:].reshape(n, 4)
            if np.max(np.abs(v)) <= self.p['max_wheel_torque']:
                self._move_to(y[:4 * n].reshape(n, 4))
                self.qd, self.z = y[4 * n:4 * n + 4], y[4 * n + 4:4 * n + 8]
                self.u = v[-1]
                self.steps += n
                return
        for _ in range(n):
            self.step()

    def _rolling_steps(self, n):
        """
        Body models' fast path: up to n steps in the reduced form while no roller slides.

        contact.py's step with every roller sticking along its axis and rolling across it
        (mode 'rolling'), in v = (vx, vy, wz) only (w = G v):
            v+ = v + M_v^-1 (Mb (v_rot - v) + h (H^T f + G^T (u - d w)))
        with f_i = -c_rr N_i rolling_sign_i and the ESC law of `_esc` unsaturated. Stops
        before the first step in which an ESC would saturate, (roller_contact) an impulse
        Lambda_i would pass mu N_i h, or a roller's rolling speed rho+_i = H_i v+ would not
        keep its sign; that step takes the general path. Scalar Python, the four wheels
        written out: on 3- and 4-vectors numpy's per-call cost is larger than the
        arithmetic. Returns the number of steps taken.
        """
        body, h, f = self.body, self.h, self.body.reduced
        (g10, g11, g12), (g20, g21, g22), (g30, g31, g32), (g40, g41, g42) = f.G
        (h10, h11, h12), (h20, h21, h22), (h30, h31, h32), (h40, h41, h42) = f.H
        (m0, m1, m2), (m3, m4, m5), (m6, m7, m8) = f.M_v_inv
        n01, n02, n03, n04 = f.n0
        nx1, nx2, nx3, nx4 = f.n_ax
        ny1, ny2, ny3, ny4 = f.n_ay
        t1, t2, t3, t4 = f.wheel_t
        k1, k2, k3, k4 = f.wheel_k
        transfer, d, iw, m, cx, cy = f.transfer, f.d, f.iw, f.m, f.cx, f.cy
        o1, o2, o3, o4 = body.rolling_sign
        kp, ki_h, tmax = self.esc_gains
        cap_h = f.mu * h if f.mu is not None else -1.0  # < 0: no friction limit
        crr = f.c_rr
        s1, s2, s3, s4 = self.setpoint.tolist()
        z1, z2, z3, z4 = self.z.tolist()
        vx, vy, wz = body.nu[:3].tolist()
        ax, ay = body.accel.tolist()
        N1, N2, N3, N4 = body.loads().tolist()
        cos, sin = math.cos, math.sin
        pose = self.pose
        px, py, pyaw = pose.x, pose.y, pose.yaw
        c_yaw, s_yaw = cos(pyaw), sin(pyaw)
        sw1 = sw2 = sw3 = sw4 = 0.0
        u_done = self.u
        done = 0
        # the ESCs on w = G v (after the first step: the last step's w+, the same floats)
        w1 = g10 * vx + g11 * vy + g12 * wz
        w2 = g20 * vx + g21 * vy + g22 * wz
        w3 = g30 * vx + g31 * vy + g32 * wz
        w4 = g40 * vx + g41 * vy + g42 * wz
        while done < n:
            e1, e2, e3, e4 = s1 - w1, s2 - w2, s3 - w3, s4 - w4
            y1, y2, y3, y4 = z1 + ki_h * e1, z2 + ki_h * e2, z3 + ki_h * e3, z4 + ki_h * e4
            u1, u2, u3, u4 = kp * e1 + y1, kp * e2 + y2, kp * e3 + y3, kp * e4 + y4
            if not (-tmax <= u1 <= tmax and -tmax <= u2 <= tmax and -tmax <= u3 <= tmax
                    and -tmax <= u4 <= tmax):
                break
            if transfer:  # loads from the last step's acceleration (= body.loads())
                N1 = n01 + nx1 * ax + ny1 * ay
                N2 = n02 + nx2 * ax + ny2 * ay
                N3 = n03 + nx3 * ax + ny3 * ay
                N4 = n04 + nx4 * ax + ny4 * ay
                if N1 < 0.0 or N2 < 0.0 or N3 < 0.0 or N4 < 0.0:
                    N1, N2, N3, N4 = body.loads((ax, ay)).tolist()
            # rolling resistance at its bound, against the rolling: f_i = -c_rr N_i o_i
            f1, f2, f3, f4 = -crr * N1 * o1, -crr * N2 * o2, -crr * N3 * o3, -crr * N4 * o4
            q1, q2, q3, q4 = u1 - d * w1, u2 - d * w2, u3 - d * w3, u4 - d * w4
            # the frame turns by wz h: Mb (v_rot - v)
            c, s = cos(wz * h), sin(wz * h)
            drx = (c - 1.0) * vx + s * vy
            dry = (c - 1.0) * vy - s * vx
            r0 = m * drx + h * (h10 * f1 + h20 * f2 + h30 * f3 + h40 * f4
                                + g10 * q1 + g20 * q2 + g30 * q3 + g40 * q4)
            r1 = m * dry + h * (h11 * f1 + h21 * f2 + h31 * f3 + h41 * f4
                                + g11 * q1 + g21 * q2 + g31 * q3 + g41 * q4)
            r2 = h * (h12 * f1 + h22 * f2 + h32 * f3 + h42 * f4
                      + g12 * q1 + g22 * q2 + g32 * q3 + g42 * q4)
            dvx = m0 * r0 + m1 * r1 + m2 * r2
            dvy = m3 * r0 + m4 * r1 + m5 * r2
            dwz = m6 * r0 + m7 * r1 + m8 * r2
            nvx, nvy, nwz = vx + dvx, vy + dvy, wz + dwz
            if crr and not ((h10 * nvx + h11 * nvy + h12 * nwz) * o1 > 0.0
                            and (h20 * nvx + h21 * nvy + h22 * nwz) * o2 > 0.0
                            and (h30 * nvx + h31 * nvy + h32 * nwz) * o3 > 0.0
                            and (h40 * nvx + h41 * nvy + h42 * nwz) * o4 > 0.0):
                break  # a roller would stop rolling: the general step solves it
            w1n = g10 * nvx + g11 * nvy + g12 * nwz
            w2n = g20 * nvx + g21 * nvy + g22 * nwz
            w3n = g30 * nvx + g31 * nvy + g32 * nwz
            w4n = g40 * nvx + g41 * nvy + g42 * nwz
            if cap_h >= 0.0:  # Lambda_i = k_i (Iw (w_i - w+_i) + h (u_i - d w+_i + t_i f_i))
                c1, c2, c3, c4 = cap_h * N1, cap_h * N2, cap_h * N3, cap_h * N4
                if not (-c1 <= k1 * (iw * (w1 - w1n) + h * (u1 - d * w1n + t1 * f1)) <= c1
                        and -c2 <= k2 * (iw * (w2 - w2n) + h * (u2 - d * w2n + t2 * f2)) <= c2
                        and -c3 <= k3 * (iw * (w3 - w3n) + h * (u3 - d * w3n + t3 * f3)) <= c3
                        and -c4 <= k4 * (iw * (w4 - w4n) + h * (u4 - d * w4n + t4 * f4)) <= c4):
                    break  # a contact would slide: the general step solves it
            ax, ay = (dvx - drx) / h, (dvy - dry) / h
            vx, vy, wz = nvx, nvy, nwz
            z1, z2, z3, z4 = y1, y2, y3, y4
            u_done = (u1, u2, u3, u4)
            # the true pose: Odometry.integrate((vx + wz cy) h, (vy - wz cx) h, wz h) written
            # out, the same floats (se2_exp, then the turn to the odom frame, wrap_angle)
            ux, uy, th = (vx + wz * cy) * h, (vy - wz * cx) * h, wz * h
            sinc = 1.0 - th * th / 6.0 if abs(th) < 1e-4 else sin(th) / th
            half = 0.5 * th
            s_half = sin(half)
            cosc = s_half * (1.0 - half * half / 6.0 if abs(half) < 1e-4 else s_half / half)
            dx, dy = sinc * ux - cosc * uy, cosc * ux + sinc * uy
            px += c_yaw * dx - s_yaw * dy
            py += s_yaw * dx + c_yaw * dy
            yaw = (pyaw + th + PI) % TWO_PI - PI
            if yaw != pyaw:
                pyaw, c_yaw, s_yaw = yaw, cos(yaw), sin(yaw)
            sw1, sw2, sw3, sw4 = sw1 + w1n, sw2 + w2n, sw3 + w3n, sw4 + w4n
            w1, w2, w3, w4 = w1n, w2n, w3n, w4n
            done += 1
        pose.x, pose.y, pose.yaw = px, py, pyaw
        if done:
            self._fast_done(done, (vx, vy, wz, w1, w2, w3, w4), (ax, ay),
                            (sw1, sw2, sw3, sw4), (z1, z2, z3, z4), u_done)
        return done

    def _fixed_steps(self, n):
        """
        Body models' fast path while no roller slides or rolls (mode 'fixed'): up to n steps.

        Every contact point is at rest on the floor, so the base rolls straight on its
        wheels: vy = wz = 0, w_i = vx / r_i, and contact.py's step reduces to
            vx+ = (m_fixed vx + h sum u_i / r_i) / m_fixed_h
        (the step's minimum along that line). The floor's forces hold it there if some
        sideways force F_iy at each wheel keeps both impulses in their bounds: along the
        roller axis |s_i . F_i| <= mu N_i h, across it |t_i . F_i| <= c_rr N_i h, with F_ix
        the wheel's own (Iw (w_i - w+_i) + h (u_i - d w+_i)) / r_i. Sideways and in yaw the
        body does not move, so F_1y + F_2y = -(F_3y + F_4y) = sum (p_iy - c_y) F_ix / (2 b):
        each wheel's bounds give an interval of F_iy, each pair's sum must be reachable.
        Stops before the first step in which that fails or an ESC would saturate.
        """
        body, h, f = self.body, self.h, self.body.reduced
        kp, ki_h, tmax = self.esc_gains
        k1, k2, k3, k4 = f.inv_r
        iw, d, transfer, m_fixed, m_fixed_h = f.iw, f.d, f.transfer, f.m_fixed, f.m_fixed_h
        n01, n02, n03, n04 = f.n0
        nx1, nx2, nx3, nx4 = f.n_ax
        axes, arm, track = f.axes, f.arm_y, f.track
        cap_s = f.mu * h if f.mu is not None else math.inf
        cap_t = f.c_rr * h
        s1, s2, s3, s4 = self.setpoint.tolist()
        z1, z2, z3, z4 = self.z.tolist()
        vx, ax = float(body.nu[0]), float(body.accel[0])
        N = body.loads((ax, 0.0)).tolist()
        pose = self.pose
        px, py, pyaw = pose.x, pose.y, pose.yaw
        c_yaw, s_yaw = math.cos(pyaw), math.sin(pyaw)
        sw, u_done, done = 0.0, self.u, 0
        while done < n:
            w1, w2, w3, w4 = vx * k1, vx * k2, vx * k3, vx * k4
            e1, e2, e3, e4 = s1 - w1, s2 - w2, s3 - w3, s4 - w4
            y1, y2, y3, y4 = z1 + ki_h * e1, z2 + ki_h * e2, z3 + ki_h * e3, z4 + ki_h * e4
            u1, u2, u3, u4 = kp * e1 + y1, kp * e2 + y2, kp * e3 + y3, kp * e4 + y4
            if not (-tmax <= u1 <= tmax and -tmax <= u2 <= tmax and -tmax <= u3 <= tmax
                    and -tmax <= u4 <= tmax):
                break
            if transfer:  # loads from the last step's acceleration (= body.loads())
                N = [n01 + nx1 * ax, n02 + nx2 * ax, n03 + nx3 * ax, n04 + nx4 * ax]
                if min(N) < 0.0:
                    N = body.loads((ax, 0.0)).tolist()
            nvx = (m_fixed * vx + h * (u1 * k1 + u2 * k2 + u3 * k3 + u4 * k4)) / m_fixed_h
            wn = (nvx * k1, nvx * k2, nvx * k3, nvx * k4)
            ok, lo_sum, hi_sum = True, [0.0, 0.0], [0.0, 0.0]
            moment = 0.0
            for i, (wi, wni, ui, ki, (sx, sy), Ni) in enumerate(zip(
                    (w1, w2, w3, w4), wn, (u1, u2, u3, u4), (k1, k2, k3, k4), axes, N)):
                Fx = (iw * (wi - wni) + h * (ui - d * wni)) * ki
                moment += arm[i] * Fx
                # |t . F| = |-sy Fx + sx Fy| <= c_rr N h;  |s . F| = |sx Fx + sy Fy| <= mu N h
                lo, hi = (sy * Fx - cap_t * Ni) / sx, (sy * Fx + cap_t * Ni) / sx
                if sy != 0.0 and cap_s < math.inf:
                    c1, c2 = (-cap_s * Ni - sx * Fx) / sy, (cap_s * Ni - sx * Fx) / sy
                    lo, hi = max(lo, min(c1, c2)), min(hi, max(c1, c2))
                elif abs(sx * Fx) > cap_s * Ni:
                    ok = False
                if lo > hi:
                    ok = False
                lo_sum[i // 2] += lo
                hi_sum[i // 2] += hi
            front = moment / track
            if not (ok and lo_sum[0] <= front <= hi_sum[0] and lo_sum[1] <= -front <= hi_sum[1]):
                break  # a roller would slide or roll: the general step solves it
            ax = (nvx - vx) / h
            vx, u_done, w_done = nvx, (u1, u2, u3, u4), wn
            z1, z2, z3, z4 = y1, y2, y3, y4
            # the true pose: Odometry.integrate(vx h, 0, 0) written out, the same floats
            # (se2_exp of a straight step is (vx h, 0))
            ux = vx * h
            px += c_yaw * ux - s_yaw * 0.0
            py += s_yaw * ux + c_yaw * 0.0
            yaw = (pyaw + 0.0 + PI) % TWO_PI - PI
            if yaw != pyaw:
                pyaw, c_yaw, s_yaw = yaw, math.cos(yaw), math.sin(yaw)
            sw += nvx
            done += 1
        pose.x, pose.y, pose.yaw = px, py, pyaw
        if done:
            self._fast_done(done, (vx, 0.0, 0.0) + w_done, (ax, 0.0),
                            (sw * k1, sw * k2, sw * k3, sw * k4), (z1, z2, z3, z4), u_done)
        return done

    def _fast_done(self, done, nu, accel, wheel_sums, z, u):
        """Hand the state of `done` fast-path steps back: the body, wheels, ESCs."""
        self.take_fast_steps(done, np.array(nu, dtype=float), np.array(accel, dtype=float),
                             self.q + self.h * np.array(wheel_sums),
                             np.array(z, dtype=float), np.array(u, dtype=float))

    def take_fast_steps(self, done, nu, accel, q, z, u, pose=None):
        """
        Take the state after `done` fast-path steps (body models) taken elsewhere.

        The scalar fast paths above, or fleet.Fleet's, which take them for many bases at
        once as arrays: the body's nu (7) and acceleration (2), the wheel angles q, the ESC
        integrators z and torques u (float arrays, kept as given), and (if given; else the
        pose has been integrated already) the true pose (x, y, yaw) as those steps'
        Odometry.integrate left it.
        """
        body = self.body
        body.nu, body.accel = nu, accel
        self.qd = nu[3:].copy()
        self.q, self.z, self.u = q, z, u
        if pose is not None:
            self.pose.x, self.pose.y, self.pose.yaw = pose
        self.steps += done

    def _move_to(self, q_next):
        """Wheel angles after each of len(q_next) steps: integrate the pose, step by step."""
        dq = np.diff(np.vstack([self.q, q_next]), axis=0)
        for ux, uy, theta in (dq @ self._fk_true.T).tolist():
            self.pose.integrate(ux, uy, theta)
        self.q = q_next[-1].copy()

    # Outputs ---------------------------------------------------------------------------

    @property
    def twist(self):
        """
        Return the true body twist in base_link.

        paper: the forward kinematics of the wheel speeds with the true radii; the bodies:
        their own twist.
        """
        if self.body is not None:
            return self.body.twist
        return self._fk_true @ self.qd

    @property
    def energy(self):
        """Return the kinetic energy of body and wheels [J]."""
        if self.body is not None:
            return self.body.energy
        return self.dynamics.energy(np.concatenate([self.q, self.qd]))

    @property
    def slip_speed(self):
        """
        Return each wheel's slip speed along its roller axis now [m/s] (contact.py's sigma).

        roller_contact: the contact's sliding speed; rigid_body: zero. paper: no contact is
        modelled; the rim speed that the body's motion (forward kinematics) does not explain,
        r_i qd_i - (sqrt2 s_i . v_c,i), over sqrt2: the null mode's motion, seen as slip.
        """
        if self.body is not None:
            return self.body.slip.copy()
        radii = self.p['wheel_radius'] * np.asarray(self.p['actual_wheel_radius_scale'])
        rolled = self.kinematics.wheel_radius * (self.kinematics.J @ (self._fk_true @ self.qd))
        return (rolled - radii * self.qd) * math.sqrt(0.5)

    def feedback(self):
        """
        Return what the wheel encoders report: (positions, velocities, efforts).

        With encoder_ticks_per_rev > 0 positions are rounded to the tick (error <= half a
        tick); with feedback_noise_std > 0 velocities carry seeded Gaussian noise.
        """
        q, qd = self.q, self.qd
        ticks = self.p['encoder_ticks_per_rev']
        if ticks > 0:
            tick = 2.0 * math.pi / ticks
            q = np.round(q / tick) * tick
        std = self.p['feedback_noise_std']
        if std > 0.0:
            qd = qd + self._rng.normal(0.0, std, 4)
        return q, qd, self.u
