"""
The body model `rigid_body`: the base on the floor, its rollers never sliding. Numpy.

The body and its four wheels as physics.contact writes them (Newton-Euler about the centre
of mass, the normal loads with load transfer, viscous friction at the axles, rolling
resistance across the rollers), with the rolling constraint sigma = 0 held exactly: no
friction bound on the impulses along the roller axes, so each step is the Mt-orthogonal
projection of the unconstrained velocities onto the constraint (the paper's inverse
kinematics, eq. 4-7, as a constraint), and roller_contact with a huge friction_coefficient
is this model exactly.
"""

from mecanum_base.physics.contact import FloorContact


class RigidBody(FloorContact):
    """One base as a rigid body on its wheels, no slip (parameters by schema name)."""

    name = 'rigid_body'
    bounded = False

    def carry(self, old):
        """Take the motion of the model before, the wheels put on the body's (w = G v)."""
        super().carry(old)
        self.roll()
