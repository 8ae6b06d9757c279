"""
The interface of the body models (paper, rigid_body, roller_contact), and their state.

A simulated base (physics.simulated_base) holds its ESCs (physics.esc), wheel angles and
true pose; its body model holds the velocities and moves them, one step or a run of fast
steps at a time. Each model is a module: physics.paper (M qdd + D_M qd = u, exact),
physics.rigid_body and physics.roller_contact (the body and its wheels on the floor,
physics.contact). What they share is `Body`; what each step leaves, by name, `BodyState`.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class BodyState:
    """
    What a body model's last step left, by name (base_link axes, SI units).

    twist: base_link's (vx, vy, wz) in base_link; accel: the centre of mass's acceleration
    (ax, ay) over the last step, in base_link, the frame's turn taken out (the paper model:
    from the forward kinematics of the wheels' accelerations); wheel_speeds (4, rad/s);
    slip: each contact's slip speed along its roller axis (m/s); sliding: the contacts at
    their friction limit in the last step.
    """

    twist: np.ndarray
    accel: np.ndarray
    wheel_speeds: np.ndarray
    slip: np.ndarray
    sliding: np.ndarray


class Body:
    """
    A body model: its velocities, one step (`move`), or up to n fast steps (`fast_steps`).

    from_params(p, h): the model of the schema's parameters p for the step h. move(q, u) ->
    (q+, (ux, uy, theta)): one step with the wheel torques u held, from the
    wheel angles q; returns the new wheel angles and base_link's displacement in the step
    (its own frame at the start), for the pose. fast_steps(base, n): up to n steps with the
    base's ESCs in the body's fast form (the steps of a mode whose law is linear or reduced),
    the base's ESC state, wheel angles and pose moved with them; returns how many (0 when
    the state is in no fast mode). carry(old): take the motion of the model before.
    """

    name = None
    sliding = np.zeros(4, dtype=bool)
    slip_speed = np.zeros(4)

    @property
    def wheel_speeds(self):
        """Return the four wheel speeds [rad/s]."""
        raise NotImplementedError

    def set_wheel_speeds(self, w):
        """Set the four wheel speeds [rad/s] (the body's motion as it is)."""
        raise NotImplementedError

    @property
    def twist(self):
        """Return base_link's true velocities (vx, vy, wz) in base_link."""
        raise NotImplementedError

    @property
    def energy(self):
        """Return the kinetic energy of body and wheels [J]."""
        raise NotImplementedError

    def state(self):
        """Return the BodyState after the last step."""
        return BodyState(self.twist.copy(), np.array(self.accel, dtype=float),
                         self.wheel_speeds.copy(), np.array(self.slip_speed, dtype=float),
                         np.array(self.sliding, dtype=bool))
