"""
A fleet of simulated bases on one clock: N SimulatedBase stepped together. Pure numpy.

Frames: each base's own, as SimulatedBase's (its true pose on the floor, where its
`initial_pose` puts it at the start). Row i of every array the fleet gives is base i (the
robot axis): feedback as (N, 4) arrays in wheel order, poses and twists as (N, 3).

One base is the N = 1 case: a Fleet of one steps and reports exactly what its one
SimulatedBase does, bit for bit (mecanum_sim always runs a Fleet). The bases share the
clock, so `physics_rate` and `feedback_rate` are the fleet's (SHARED); every other model
parameter may be each base's own. The bases do not touch each other: each rolls on the same
flat floor as if it were alone (no collisions between bases).
"""

from collections import namedtuple

import numpy as np

from .simulated_base import NAMES, SimulatedBase

SHARED = ('physics_rate', 'feedback_rate')
PER_ROBOT = tuple(n for n in NAMES if n not in SHARED)  # a base's own values, if given

Feedback = namedtuple('Feedback', 'positions velocities efforts')
Feedback.__doc__ = """What every base's encoders report, (N, 4) each: rad, rad/s, N m."""


class Fleet:
    """N SimulatedBase on one clock; parameters of each as SimulatedBase's, by name."""

    def __init__(self, robots):
        """robots: one {parameter: value} per base (defaults from the schema)."""
        if not robots:
            raise ValueError('a fleet of no bases')
        self.bases = [SimulatedBase(**p) for p in robots]
        self._check_shared()

    def __len__(self):
        """Return the number of bases."""
        return len(self.bases)

    def _check_shared(self):
        first = self.bases[0].p
        for base in self.bases[1:]:
            for name in SHARED:
                if base.p[name] != first[name]:
                    raise ValueError('%s must be the same for every base of a fleet (one '
                                     'clock): %r and %r' % (name, first[name], base.p[name]))

    def configure(self, i, **params):
        """
        Give base i new parameter values; return the names whose value changed.

        A value equal to the current one changes nothing (the model is not rebuilt); a
        changed one reconfigures that base's model, its state and pose carrying on
        (SimulatedBase.configure). A shared value must be set on every base alike.
        """
        base = self.bases[i]
        changed = {n: v for n, v in params.items() if not _same(base.p.get(n), v)}
        if changed:
            base.configure(**changed)
        return sorted(changed)

    def configure_all(self, **params):
        """Give every base the same new values (a shared parameter); return what changed."""
        changed = set()
        for i in range(len(self.bases)):
            changed.update(self.configure(i, **params))
        self._check_shared()
        return sorted(changed)

    # Time ------------------------------------------------------------------------------

    @property
    def time(self):
        """Return the simulated time since the start [s] (the first base's)."""
        return self.bases[0].time

    @property
    def h(self):
        """Return the physics step [s]."""
        return self.bases[0].h

    @property
    def period_steps(self):
        """Return the physics steps in one feedback period."""
        return self.bases[0].period_steps

    # Stepping --------------------------------------------------------------------------

    def set_setpoint(self, i, w):
        """Command base i's four ESCs [rad/s], wheel order."""
        self.bases[i].set_setpoint(w)

    def stop(self, i):
        """Set base i's ESC setpoints to zero (their failsafe)."""
        self.bases[i].set_setpoint((0.0, 0.0, 0.0, 0.0))

    def advance(self):
        """Run one feedback period of physics steps on every base."""
        for base in self.bases:
            base.advance()

    # Outputs ---------------------------------------------------------------------------

    def feedback(self):
        """Return every base's encoder report (SimulatedBase.feedback) as a Feedback."""
        if len(self.bases) == 1:
            q, qd, u = self.bases[0].feedback()
            return Feedback(q[None], qd[None], u[None])
        rows = [base.feedback() for base in self.bases]
        return Feedback(*(np.array(column) for column in zip(*rows)))

    def poses(self):
        """Return the true poses, (N, 3): x, y [m] and yaw [rad] on the floor."""
        return np.array([(b.pose.x, b.pose.y, b.pose.yaw) for b in self.bases])

    def twists(self):
        """Return the true body twists in each base_link, (N, 3): vx, vy [m/s], wz [rad/s]."""
        return np.array([b.twist for b in self.bases])


def _same(a, b):
    """Whether two parameter values are equal (a list and an array.array of it are)."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)) or hasattr(b, 'typecode'):
        try:
            return list(a) == list(b)
        except TypeError:
            return False
    return a == b and type(a) is type(b)
