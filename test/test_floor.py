"""
Floors that are not uniform (physics/floor.py, floor_patches): each wheel takes the mu under it.

The lookup against rectangles written out here; the base on a floor that is one patch
against the same base on a uniform floor of that mu (the general path against the fast
paths: the same to rounding); a base whose front wheels alone are on a patch; a base
driving onto a slippery patch, sliding there and only there; the refusals.
"""

from array import array
import math

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME
from mecanum_base.physics.fleet import Fleet
from mecanum_base.physics.floor import Floor
from mecanum_base.physics.simulated_base import SimulatedBase
import numpy as np
import pytest

KIN = MecanumKinematics(0.05, 0.2, 0.15)


def test_a_point_takes_the_last_patch_holding_it_else_the_floors_mu():
    floor = Floor.of(0.8, [0.0, 0.0, 1.0, 1.0, 0.2, 0.5, 0.5, 2.0, 2.0, 0.1])
    x = np.array([-0.1, 0.0, 0.4, 0.7, 0.999, 1.0, 1.5, 2.0])
    y = np.array([0.5, 0.0, 0.4, 0.7, 0.2, 0.2, 1.5, 1.5])
    assert floor.mu_at(x, y).tolist() == [0.8, 0.2, 0.2, 0.1, 0.2, 0.8, 0.1, 0.8]
    # the body's points placed by the pose: (1, 0) in base_link turned 90 degrees is (0, 1)
    under = floor.under(np.array([[1.0, 0.0], [-1.0, 0.0]]), 0.75, 0.25, math.pi / 2)
    assert under.tolist() == [0.1, 0.8]  # (0.75, 1.25) on the second; (0.75, -0.75) off


@pytest.mark.parametrize('bad, says', [
    ([0.0, 0.0, 1.0], 'rectangles of 5 numbers each'),
    ([0.0, 0.0, 1.0, 1.0, 0.2, 3.0], 'not 6 numbers'),
    ([1.0, 0.0, 0.0, 1.0, 0.2], 'patch 1'),
    ([0.0, 0.0, 1.0, 1.0, 0.2, 0.0, 0.0, 1.0, 0.0, 0.2], 'patch 2'),
    ([0.0, 0.0, 1.0, 1.0, 0.0], 'mu must be from 0.01 to 10'),
    ([0.0, 0.0, 1.0, 1.0, math.nan], 'finite'),
    ([0.0, 0.0, 1.0, 2e6, 0.2], 'at most 1e6'),
])
def test_bad_patches_are_refused_with_a_reason(bad, says):
    why = BY_NAME['floor_patches'].validate(bad)
    assert why is not None and says in why, why
    assert BY_NAME['floor_patches'].validate(array('d', bad)) == why  # as ros2 param set
    with pytest.raises(ValueError, match='floor_patches'):
        SimulatedBase(dynamics_model='roller_contact', floor_patches=bad)


def test_good_patches_pass_as_a_list_and_as_an_array():
    good = [0.0, 0.0, 1.0, 1.0, 0.2, -1, -1, 0, 0, 5]
    assert BY_NAME['floor_patches'].validate(good) is None
    assert BY_NAME['floor_patches'].validate(array('d', good)) is None
    assert BY_NAME['floor_patches'].validate([]) is None


def drive(base, twist, periods):
    base.set_setpoint(base.kinematics.inverse(*twist))
    out = []
    for _ in range(periods):
        base.advance()
        out.append((base.pose.x, base.pose.y, base.pose.yaw))
    return np.array(out)


def test_a_floor_that_is_one_patch_is_a_uniform_floor_of_its_mu():
    """The general steps of the patched floor against the fast paths of mu 0.1: to rounding."""
    uniform = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.1)
    patched = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.8,
                            floor_patches=[-50.0, -50.0, 50.0, 50.0, 0.1])
    a, b = (drive(s, (0.6, 0.3, 0.8), 150) for s in (uniform, patched))
    assert np.max(np.abs(a - b)) <= 1e-9
    assert uniform.slip_steps.sum() > 100 and np.array_equal(uniform.slip_steps,
                                                             patched.slip_steps)


def test_each_wheel_takes_the_mu_under_it():
    """Front wheels (x = +b) on the patch, rear ones off: the body's bound per wheel."""
    base = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.8,
                         floor_patches=[0.0, -1.0, 1.0, 1.0, 0.1])
    base.step()
    b = BY_NAME['half_wheelbase'].default
    assert b > 0 and base.body.points[0, 0] == b
    assert base.body.mu_wheels.tolist() == [0.1, 0.1, 0.8, 0.8]


def test_a_base_driving_onto_a_slippery_patch_slides_there_and_only_there():
    """
    Up to 0.5 m/s on mu 0.8, then a patch of mu 0.05 from x = 0.4 m: braking hard on it.

    The stop (a step of the setpoints) asks for more than the patch gives, (mu + c_rr) g /
    sqrt 2 = 0.42 m/s^2: on it every wheel slides in every step of the half second (0.5 m/s
    is not lost in it), where the same stop on the floor's 0.8 slides only at its start.
    """
    def run(patches):
        base = SimulatedBase(dynamics_model='roller_contact', friction_coefficient=0.8,
                             floor_patches=patches)
        drive(base, (0.5, 0.0, 0.0), 150)
        assert base.pose.x > 0.4 + BY_NAME['half_wheelbase'].default   # all four on it
        before = base.slip_steps.copy()
        drive(base, (0.0, 0.0, 0.0), 50)
        return base, base.slip_steps - before
    on_patch, slid = run([0.4, -1.0, 20.0, 1.0, 0.05])
    on_floor, held = run([])
    steps = 50 * on_patch.period_steps
    assert np.all(slid == steps) and np.all(held < steps / 4), (slid, held)
    assert on_patch.body.mu_wheels.tolist() == [0.05] * 4
    assert on_patch.pose.x > on_floor.pose.x + 0.01   # it slid farther before it stopped


def test_a_fleet_steps_a_patched_base_on_its_own_as_it_would_alone():
    robots = [{'dynamics_model': 'roller_contact', 'noise_seed': i} for i in range(9)]
    robots[4]['floor_patches'] = [0.1, -1.0, 5.0, 1.0, 0.05]
    fleet = Fleet(robots, min_batch=2)
    alone = SimulatedBase(**robots[4])
    for i in range(9):
        fleet.set_setpoint(i, KIN.inverse(0.5, 0.0, 0.0))
    alone.set_setpoint(KIN.inverse(0.5, 0.0, 0.0))
    for _ in range(80):
        fleet.advance()
        alone.advance()
    assert fleet.poses()[4].tolist() == [alone.pose.x, alone.pose.y, alone.pose.yaw]
    assert fleet.counts().slip_steps[4].sum() > 0


def test_the_sim_takes_patches_at_run_time_and_refuses_bad_ones(launch, test_node, namespace):
    """As `ros2 param set` sends them (a double array): a good list taken, a bad one refused."""
    sim = launch('mecanum_sim', namespace=namespace, params={'dynamics_model': 'roller_contact'})
    node = namespace + '/mecanum_sim'
    assert test_node.get_parameters(node, ['floor_patches'], timeout=15.0) is not None, \
        sim.output()
    (result,) = test_node.set_parameters(node, {'floor_patches': [0.0, 0.0, 1.0, 1.0]})
    assert not result.successful
    assert 'floor_patches' in result.reason and 'rectangles of 5 numbers' in result.reason
    good = [-1.0, -1.0, 1.0, 1.0, 0.1]
    (result,) = test_node.set_parameters(node, {'floor_patches': good})
    assert result.successful, result.reason
    assert list(test_node.get_parameters(node, ['floor_patches'])['floor_patches']) == good
    assert sim.alive(), sim.output()
