"""
The body model `roller_contact`: the base on the floor, its rollers sliding at the limit.

The body and its four wheels as physics.contact writes them, with dry friction along each
roller's axis: |Lambda_i| <= mu N_i h per step (friction_coefficient mu, the normal load
N_i with load transfer), so a wheel asked for more than the floor gives slides, and the
base slides, spins up late and drifts, as a real one does on a slippery floor.
"""

from mecanum_base.physics.contact import FloorContact


class RollerContact(FloorContact):
    """One base on the floor with its rollers' friction bounded (parameters by schema name)."""

    name = 'roller_contact'
    bounded = True
