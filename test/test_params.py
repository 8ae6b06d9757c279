"""The parameter schema, and config/mecanum_base.yaml against it."""

import math
import os

from mecanum_base import params
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config', 'mecanum_base.yaml')


def test_every_param_is_described_and_belongs_to_a_node():
    assert len(params.BY_NAME) == len(params.SCHEMA)  # no name twice
    for p in params.SCHEMA:
        assert p.description.strip(), p.name
        assert p.nodes and p.nodes <= params.BOTH, p.name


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
