"""The parameter schema, and config/mecanum_base.yaml against it."""

import math
import os

from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core import params
from mecanum_base.core.kinematics import desaturate, MecanumKinematics
from mecanum_base.core.limits import TwistLimiter
from mecanum_base.core.odometry import Odometry
import numpy as np
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config', 'mecanum_base.yaml')


def test_every_param_is_described_and_belongs_to_a_node():
    assert len(params.BY_NAME) == len(params.SCHEMA)  # no name twice
    for p in params.SCHEMA:
        assert p.description.strip(), p.name
        assert p.nodes and p.nodes <= params.ALL, p.name


def test_defaults_pass_their_own_checks():
    for p in params.SCHEMA:
        assert p.validate(p.default) is None, p.name
        if p.bounds is not None:
            lo, hi = p.bounds
            assert lo <= p.default <= hi, p.name


def test_contract_names_are_in_the_schema():
    names = set(params.BY_NAME)
    for n in ['wheel_radius', 'half_track_width', 'half_wheelbase', 'wheel_joint_names',
              'cmd_vel_timeout', 'command_rate', 'max_wheel_speed', 'publish_tf',
              'odom_frame_id', 'base_frame_id', 'use_stamped_cmd_vel', 'open_loop',
              'pose_covariance_diagonal', 'twist_covariance_diagonal',
              'mass', 'inertia_z', 'wheel_inertia', 'viscous_friction', 'max_wheel_torque',
              'physics_rate', 'feedback_rate', 'publish_clock', 'real_time_factor']:
        assert n in names
    for axis in ('linear.x', 'linear.y', 'angular.z'):
        assert axis + '.max_velocity' in names
        assert axis + '.max_acceleration' in names
    assert params.BY_NAME['command_rate'].default == 50.0
    assert params.BY_NAME['cmd_vel_timeout'].default == 0.5
    driver = {p.name for p in params.for_node(params.DRIVER)}
    sim = {p.name for p in params.for_node(params.SIM)}
    assert {'wheel_radius', 'half_track_width', 'half_wheelbase',
            'wheel_joint_names'} <= driver & sim
    follower = {p.name for p in params.for_node(params.FOLLOW)}
    assert {'wheel_radius', 'half_track_width', 'half_wheelbase', 'max_wheel_speed',
            'center_of_mass', 'command_rate', 'use_stamped_cmd_vel', 'pose_topic',
            'traction_coefficient', 'traction_margin', 'goal_tolerance', 'pose_timeout'} \
        <= follower
    assert params.BY_NAME['traction_margin'].default == 0.8


def _config():
    yaml = pytest.importorskip('yaml')
    with open(CONFIG) as f:
        doc = yaml.safe_load(f)
    assert list(doc) == ['/**']
    assert list(doc['/**']) == ['ros__parameters']
    return doc['/**']['ros__parameters']


def test_config_lists_exactly_the_schema():
    values = _config()
    assert list(values) == [p.name for p in params.SCHEMA]  # same names, schema order


def test_config_values_validate_and_equal_the_defaults():
    values = _config()
    assert params.validate(values) == {}
    for name, value in values.items():
        default = params.BY_NAME[name].default
        assert type(value) is type(default), name  # 1 vs 1.0 would change the ROS type
        assert value == default, name
        if isinstance(default, list):
            assert [type(v) for v in value] == [type(v) for v in default], name


@pytest.mark.parametrize('name, value', [
    ('wheel_radius', 0.0), ('wheel_radius', -0.05), ('wheel_radius', math.nan),
    ('wheel_radius', math.inf), ('wheel_radius', True), ('wheel_radius', 'big'),
    ('half_track_width', 0.0), ('half_wheelbase', -math.inf),
    ('wheel_joint_names', ['a', 'b', 'a', 'c']), ('wheel_joint_names', ['a', 'b', 'c']),
    ('wheel_joint_names', ['a', 'b', 'c', 'd', 'e']), ('wheel_joint_names', ['a', 'b', ' ', 'd']),
    ('cmd_vel_timeout', -0.1), ('cmd_vel_timeout', math.nan), ('command_rate', 0.0),
    ('max_wheel_speed', 0.0), ('max_wheel_speed', math.nan),
    ('linear.x.max_velocity', -1.0), ('angular.z.max_acceleration', math.nan),
    ('feedback_timeout', 0.0), ('odom_frame_id', ''), ('base_frame_id', '   '),
    ('pose_covariance_diagonal', [0.1] * 5), ('pose_covariance_diagonal', [0.1] * 5 + [-1.0]),
    ('twist_covariance_diagonal', [0.1] * 5 + [math.nan]),
    ('mass', 0.0), ('physics_rate', math.inf), ('real_time_factor', -1.0),
    ('encoder_ticks_per_rev', -1), ('noise_seed', -1),
])
def test_bad_values_refused_with_a_reason(name, value):
    reason = params.BY_NAME[name].validate(value)
    assert isinstance(reason, str) and reason
    assert params.validate({name: value}) == {name: reason}


@pytest.mark.parametrize('name, value', [
    ('wheel_radius', 0.1), ('wheel_radius', 2), ('cmd_vel_timeout', 0.0),
    ('wheel_joint_names', ['a', 'b', 'c', 'd']), ('linear.x.max_velocity', 0.0),
    ('pose_covariance_diagonal', [0.0] * 6), ('odom_frame_id', 'map'),
])
def test_good_values_accepted(name, value):
    assert params.BY_NAME[name].validate(value) is None


def test_unknown_names_are_not_the_schemas_business():
    assert params.validate({'use_sim_time': True, 'no_such': 1}) == {}


# Ranges: one source for the check and the descriptor, and physical --------------------

NUMBERS = [p for p in params.SCHEMA
           if isinstance(p.default, (int, float)) and not isinstance(p.default, bool)]


def test_every_number_has_a_range():
    # a rate, speed or size without bounds could be 1e300: no overflow is then ruled out
    assert NUMBERS
    for p in NUMBERS:
        assert p.bounds is not None, p.name
        lo, hi = p.bounds
        assert type(lo) is type(p.default) and type(hi) is type(p.default), p.name
        assert lo < hi, p.name


@pytest.mark.parametrize('p', NUMBERS, ids=[p.name for p in NUMBERS])
def test_the_range_shown_is_the_range_accepted(p):
    # ros2 param describe shows bounds: both ends are accepted, one step beyond is not
    lo, hi = p.bounds
    assert p.validate(lo) is None and p.validate(hi) is None
    if isinstance(lo, float):
        below, above = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
        assert p.validate(math.nan) == 'must be ' + params.range_text(p.bounds)
    else:
        below, above = lo - 1, hi + 1
    for value in (below, above):
        reason = p.validate(value)
        assert reason == 'must be ' + params.range_text(p.bounds), (p.name, value)


def test_constraints_in_words():
    for p in params.SCHEMA:
        text = p.constraints()
        assert isinstance(text, str), p.name
        if p.bounds is not None:
            assert text == params.range_text(p.bounds), p.name
    assert params.BY_NAME['wheel_joint_names'].constraints().startswith('must list exactly 4')
    assert params.BY_NAME['pose_covariance_diagonal'].constraints().startswith('must be 6')
    assert params.BY_NAME['odom_frame_id'].constraints() == 'must be a non-empty string'
    assert params.BY_NAME['publish_tf'].constraints() == ''


def test_physical_ranges():
    b = {p.name: p.bounds for p in params.SCHEMA}
    assert b['wheel_radius'] == (0.001, 2.0)  # 1 mm to 2 m
    assert b['command_rate'] == (1.0, 1000.0)
    assert params.BY_NAME['wheel_radius'].validate(1e-300) is not None  # NaN on wheel_commands


def test_one_wording():
    assert params.refusal('wheel_radius', -1.0, 'must be from 0.001 to 2') == \
        'parameter wheel_radius: -1.0 refused, must be from 0.001 to 2'
    assert params.BY_NAME['wheel_radius'].validate('big') == 'must be a number'
    assert params.BY_NAME['encoder_ticks_per_rev'].validate(1.5) == 'must be an integer'
    assert params.BY_NAME['publish_tf'].validate(1) == 'must be true or false'
    assert params.BY_NAME['odom_frame_id'].validate(3) == 'must be a string'
    assert params.BY_NAME['wheel_joint_names'].validate([1, 2, 3, 4]) == \
        'must be a list of strings'


# No accepted combination puts a NaN or an inf out -------------------------------------

def accepted(name):
    """Any value the schema accepts for a number parameter."""
    lo, hi = params.BY_NAME[name].bounds
    return st.floats(lo, hi)


# What the driver hands the kinematics: cmd_vel components are finite doubles, and the
# driver scales a twist above 1e100 down to 1 (its own guard); with r >= 1 mm and
# k <= 20 m a wheel speed is then at most 22 / 0.001 * 1e100, far from overflowing.
TWIST = st.floats(-1e100, 1e100)


@settings(max_examples=examples(300), deadline=None)
@given(accepted('wheel_radius'), accepted('half_track_width'), accepted('half_wheelbase'),
       accepted('max_wheel_speed'), TWIST, TWIST, TWIST)
def test_command_path_stays_finite(r, a, b, max_wheel_speed, vx, vy, wz):
    kin = MecanumKinematics(r, a, b)
    w = kin.inverse(vx, vy, wz)
    assert np.all(np.isfinite(w))
    wheels, scale = desaturate(w, max_wheel_speed)
    assert np.all(np.isfinite(wheels)) and np.all(np.abs(wheels) <= max_wheel_speed)
    assert math.isfinite(scale) and 0.0 <= scale <= 1.0
    assert np.all(np.isfinite(kin.forward(wheels)))
    assert math.isfinite(kin.slip(wheels))


@settings(max_examples=examples(300), deadline=None)
@given(st.lists(accepted('linear.x.max_velocity'), min_size=3, max_size=3),
       st.lists(accepted('linear.x.max_acceleration'), min_size=3, max_size=3),
       accepted('command_rate'), st.floats(0.0, 2.0),
       st.lists(st.floats(-1e300, 1e300), min_size=3, max_size=3),
       st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3))
def test_limits_stay_finite(v_max, a_max, command_rate, periods, target, previous):
    # previous is a commanded twist: desaturated, so |v| <= r * max_wheel_speed <= 2e4
    dt = periods / command_rate  # the limiter never takes more than two command periods
    twist, _ = TwistLimiter(v_max, a_max).limit(target, previous, dt)
    assert all(math.isfinite(c) for c in twist)


@settings(max_examples=examples(200), deadline=None)
@given(accepted('wheel_radius'), accepted('half_track_width'), accepted('half_wheelbase'),
       accepted('max_wheel_speed'), accepted('feedback_timeout'), st.data())
def test_odometry_stays_finite(r, a, b, max_wheel_speed, feedback_timeout, data):
    # Feedback the driver believes: wheels up to 10 x max_wheel_speed (beyond is refused as
    # implausible), intervals of 1 ns (stamps are integer ns) up to feedback_timeout; each
    # interval's increments through the forward kinematics onto the arc (SE(2) exponential).
    kin = MecanumKinematics(r, a, b)
    pose = Odometry()
    fast = 10.0 * max_wheel_speed
    for _ in range(data.draw(st.integers(1, 20))):
        w = np.array(data.draw(st.lists(st.floats(-fast, fast), min_size=4, max_size=4)))
        dt = data.draw(st.floats(1e-9, feedback_timeout))
        pose.update(kin.forward(w * dt), kin.forward(w))
        values = (pose.x, pose.y, pose.yaw, pose.vx, pose.vy, pose.wz, kin.slip(w))
        assert all(math.isfinite(v) for v in values)
        assert all(math.isfinite(v) for v in pose.quaternion)
