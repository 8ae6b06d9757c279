"""
The simulated base: four ESC speed loops driving one of three body models. Pure numpy.

Each physics step (1/physics_rate) every ESC samples its wheel's speed, runs its PI law
with torque saturation and anti-windup (physics.esc), and holds that torque over the step;
the body model then moves (`dynamics_model`, each a module behind physics.body's Body):

- paper (physics.paper): M qdd + D_M qd = u (eq. 12-17) moves exactly (zero-order hold);
  the body's true pose is the SE(2) integral of the forward kinematics (eq. 8-11, with the
  true radii) of each step's wheel angle increments.
- rigid_body, roller_contact (physics.rigid_body, physics.roller_contact, on
  physics.contact): the body and its wheels on the floor; the true pose is the SE(2)
  integral (core.odometry.pose_step) of the body's own twist, so a kinematics error in the
  driver shows against it.

`advance` takes a feedback period: each model's fast steps where its state allows (the
paper's closed loop over a period as one matrix; the floor models' reduced steps, the ESC
and the pose in them), a general step (`step`, the body's `move`) where it does not. Both
give the same result to rounding (test_dynamics, test_contact).
"""

import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import Odometry
from mecanum_base.core.params import BY_NAME, for_node, SIM
from mecanum_base.physics.checks import combination_refusals
from mecanum_base.physics.esc import esc_step
from mecanum_base.physics.floor import Floor
from mecanum_base.physics.paper import Paper
from mecanum_base.physics.rigid_body import RigidBody
from mecanum_base.physics.roller_contact import RollerContact
import numpy as np

# The model's parameters: the sim's part of the schema, less what only its node uses.
NAMES = tuple(p.name for p in for_node(SIM) if p.name not in (
    'wheel_joint_names', 'command_timeout', 'publish_clock', 'real_time_factor', 'robots'))
MODELS = {m.name: m for m in (Paper, RigidBody, RollerContact)}  # by dynamics_model


class SimulatedBase:
    """ESCs + a body model + the true pose; parameters by their schema names (defaults)."""

    def __init__(self, **params):
        self.q = np.zeros(4)          # wheel angles [rad]
        self.z = np.zeros(4)          # ESC integrator states [N m]
        self.u = np.zeros(4)          # torque held over the last step [N m]
        self.setpoint = np.zeros(4)   # ESC speed setpoints [rad/s]
        self.pose = Odometry()        # true pose of base_link in odom, ROS frame
        self.saturated_steps = 0      # steps in which at least one torque saturated
        self.steps = 0
        self.body = None              # the body model (physics.body.Body)
        self.slip_steps = np.zeros(4, dtype=int)  # steps each contact slid (roller_contact)
        self.slip_peak = np.zeros(4)  # largest |slip speed| along each roller axis [m/s]
        self._time_base = 0.0
        self.h = 0.0                  # physics step [s], set by configure
        self.p = {}
        self._rng = None
        self.moves = None             # a list: each step's displacement appended (the IMU's)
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
        self.h = 1.0 / p['physics_rate']
        self.period_steps = max(1, int(round(p['physics_rate'] / p['feedback_rate'])))
        # the ESC law's constants (kp, ki h, torque limit), as the fast paths take them
        self.esc_gains = (p['esc_kp'], p['esc_ki'] * self.h, p['max_wheel_torque'])
        old, self.body = self.body, MODELS[p['dynamics_model']].from_params(p, self.h)
        if old is not None:
            self.body.carry(old)
        # a floor of patches: each wheel the mu under it, every step (roller_contact)
        self.floor = Floor.of(p['friction_coefficient'], p['floor_patches']) \
            if p['floor_patches'] and getattr(self.body, 'bounded', False) else None
        if self._rng is None or p['noise_seed'] != old_seed:
            self._rng = np.random.default_rng(p['noise_seed'])

    # Stepping --------------------------------------------------------------------------

    @property
    def time(self):
        """Return the simulated time since the start [s]."""
        return self._time_base + self.steps * self.h

    @property
    def qd(self):
        """Return the wheel speeds [rad/s] (the body model's)."""
        return self.body.wheel_speeds

    @qd.setter
    def qd(self, w):
        self.body.set_wheel_speeds(np.array(w, dtype=float))

    def set_setpoint(self, w):
        """Command the four ESCs [rad/s], wheel order."""
        self.setpoint = np.array(w, dtype=float)

    def step(self):
        """One physics step, general path: the ESCs (esc.esc_step), then the body model."""
        kp, ki_h, tmax = self.esc_gains
        if self.floor is not None:
            pose = self.pose
            self.body.set_friction(self.floor.under(self.body.points, pose.x, pose.y, pose.yaw))
        z, u, clipped = esc_step(self.setpoint, self.body.wheel_speeds, self.z, kp, ki_h, tmax)
        self.saturated_steps += clipped
        self.q, displacement = self.body.move(self.q, u)
        self.pose.integrate(*displacement)
        if self.moves is not None:
            self.moves.append(displacement)
        sliding = self.body.sliding
        if sliding.any():
            self.slip_steps += sliding
            np.maximum(self.slip_peak, np.abs(self.body.slip_speed), out=self.slip_peak)
        self.z, self.u = z, u
        self.steps += 1

    def advance(self, n=None):
        """Run n physics steps (default one feedback period), on the fast path if possible."""
        n = self.period_steps if n is None else n
        done = 0
        if self.floor is not None:  # the mu under the wheels may change in any step
            for _ in range(n):
                self.step()
            return
        while done < n:
            done += self.body.fast_steps(self, n - done)
            if done < n:
                self.step()
                done += 1

    # Outputs ---------------------------------------------------------------------------

    @property
    def twist(self):
        """Return the true body twist in base_link."""
        return self.body.twist

    @property
    def energy(self):
        """Return the kinetic energy of body and wheels [J]."""
        return self.body.energy

    @property
    def slip_speed(self):
        """
        Return each wheel's slip speed along its roller axis now [m/s] (contact.py's sigma).

        roller_contact: the contact's sliding speed; rigid_body: zero. paper: no contact is
        modelled; the rim speed that the body's motion (forward kinematics) does not explain,
        r_i qd_i - (sqrt2 s_i . v_c,i), over sqrt2: the null mode's motion, seen as slip.
        """
        return np.array(self.body.slip_speed, dtype=float)

    def body_state(self):
        """Return what the body model's last step left (physics.body.BodyState)."""
        return self.body.state()

    def feedback(self):
        """
        Return what the wheel encoders report: (positions, velocities, efforts).

        With encoder_ticks_per_rev > 0 positions are rounded to the tick (error <= half a
        tick); with feedback_noise_std > 0 velocities carry seeded Gaussian noise.
        """
        q, qd = self.q, self.qd.copy()
        ticks = self.p['encoder_ticks_per_rev']
        if ticks > 0:
            tick = 2.0 * math.pi / ticks
            q = np.round(q / tick) * tick
        std = self.p['feedback_noise_std']
        if std > 0.0:
            qd = qd + self._rng.normal(0.0, std, 4)
        return q, qd, self.u
