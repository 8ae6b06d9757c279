"""
What the nodes tell the user, with the installed executables and real topics.

A refused start-up value stops the node with a non-zero exit naming it; run-time refusals
are worded the same; the descriptors show the ranges really accepted; one INFO line at
start-up; a publisher of the other Twist type on cmd_vel, a second driver and a second sim
are reported in the log and in /diagnostics (the `<node>: topics` status).
"""

import math
import os

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from mecanum_base.core.params import BY_NAME, DRIVER, for_node, range_text, refusal, SIM
from mecanum_base.tools.harness import diagnostics, wait_until
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.srv import DescribeParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

EXECUTABLE = {DRIVER: 'mecanum_driver', SIM: 'mecanum_sim'}
# Fast DDS may take ~3 s to discover a new process; the watcher looks once a second.
DISCOVERY = 15.0


@pytest.fixture
def diag(test_node):
    """Everything on /diagnostics."""
    return test_node.collect(DiagnosticArray, '/diagnostics', 1000)


def topics_status(diag, node_name, predicate, timeout=DISCOVERY):
    """Values of the node's '<node>: topics' status once they satisfy predicate, or None."""
    return diagnostics(diag, node_name + ': topics', predicate, timeout)


# Start-up --------------------------------------------------------------------------------

@pytest.mark.parametrize('role, name, value', [
    (DRIVER, 'wheel_radius', -1.0), (DRIVER, 'command_rate', 0.0),
    (DRIVER, 'wheel_joint_names', ['a', 'a', 'b', 'c']), (DRIVER, 'max_wheel_speed', math.nan),
    (SIM, 'mass', 0.0), (SIM, 'noise_seed', -1), (SIM, 'half_track_width', 50.0),
])
def test_a_refused_start_up_value_stops_the_node(launch, test_node, namespace, role, name,
                                                 value):
    wheels = test_node.collect(Float64MultiArray, namespace + '/wheel_commands')
    proc = launch(EXECUTABLE[role], namespace=namespace, params={name: value})
    assert wait_until(lambda: not proc.alive(), 30.0), proc.output()
    assert proc.proc.returncode == 1, proc.output()
    out = proc.output()
    reason = BY_NAME[name].validate(value)
    assert reason is not None
    assert refusal(name, value, reason) + '; not starting' in out, out
    assert 'Traceback' not in out, out
    assert len(wheels) == 0  # a base with the wrong geometry never moved


def test_a_refused_start_up_combination_stops_the_sim(launch, test_node, namespace):
    # Each value in its range, the two together refused (params.COMBINATIONS), named together.
    wheels = test_node.collect(Float64MultiArray, namespace + '/wheel_commands')
    proc = launch('mecanum_sim', namespace=namespace,
                  params={'esc_kp': 5.0, 'physics_rate': 100.0})
    assert wait_until(lambda: not proc.alive(), 30.0), proc.output()
    assert proc.proc.returncode == 1, proc.output()
    out = proc.output()
    assert 'parameter esc_kp, esc_ki, wheel_inertia, viscous_friction, physics_rate, ' \
        "dynamics_model: (5.0, 1.0, 0.001, 0.01, 100.0, 'paper') refused, the ESC loop is " \
        'unstable' in out, out
    assert '; not starting' in out and 'Traceback' not in out, out
    assert len(wheels) == 0


def test_every_refused_value_is_named_at_once(launch, namespace):
    # (without the params file: rcl keeps its double over a string given with -p)
    proc = launch('mecanum_driver', namespace=namespace, config=False,
                  params={'wheel_radius': 0.0, 'half_wheelbase': 'big'})
    assert wait_until(lambda: not proc.alive(), 30.0), proc.output()
    assert proc.proc.returncode != 0
    out = proc.output()
    assert 'parameter wheel_radius: 0.0 refused, must be from 0.001 to 2; not starting' in out
    assert "parameter half_wheelbase: 'big' refused, must be a number; not starting" in out


@pytest.mark.parametrize('role', [DRIVER, SIM])
def test_one_info_line_at_start_up(launch, test_node, namespace, role):
    proc = launch(EXECUTABLE[role], namespace=namespace, params={'wheel_radius': 0.04})
    name = '%s/%s' % (namespace, EXECUTABLE[role])
    assert wait_until(lambda: ' ready: ' in proc.output(), DISCOVERY), proc.output()
    lines = [line for line in proc.output().splitlines() if ' ready: ' in line]
    assert len(lines) == 1 and lines[0].startswith('[INFO]'), lines
    line = lines[0]
    assert name + ' ready: wheel_radius 0.04 m, half_track_width 0.2 m, ' \
        'half_wheelbase 0.15 m' in line
    if role == DRIVER:
        assert namespace + '/cmd_vel (geometry_msgs/Twist)' in line
        assert namespace + '/wheel_commands (std_msgs/Float64MultiArray)' in line
        assert namespace + '/odom (nav_msgs/Odometry)' in line
        assert namespace + '/reset_odometry' in line
        assert 'odometry from wheel_states' in line
    else:
        assert namespace + '/wheel_commands (std_msgs/Float64MultiArray)' in line
        assert namespace + '/wheel_states (sensor_msgs/JointState)' in line
        assert 'time from the node clock' in line
    assert 'use_sim_time false' in line


# Run time: the same wording, and the ranges shown are the ranges accepted ----------------

@pytest.mark.parametrize('role', [DRIVER, SIM])
def test_run_time_refusals_and_descriptors(launch, test_node, namespace, role):
    proc = launch(EXECUTABLE[role], namespace=namespace)
    name = '%s/%s' % (namespace, EXECUTABLE[role])
    assert wait_until(lambda: test_node.get_parameters(name, ['wheel_radius'], timeout=1.0),
                      DISCOVERY), proc.output()
    for value, reason in ((-1.0, 'must be from 0.001 to 2'), (math.inf, None),
                          ('big', 'must be a number'), (3.0, None)):
        (result,) = test_node.set_parameters(name, {'wheel_radius': value})
        expected = refusal('wheel_radius', value,
                           reason or 'must be ' + range_text(BY_NAME['wheel_radius'].bounds))
        assert not result.successful and result.reason == expected, result.reason
    assert test_node.get_parameters(name, ['wheel_radius']) == {
        'wheel_radius': BY_NAME['wheel_radius'].default}
    assert wait_until(lambda: expected + '; keeping 0.05' in proc.output(), 5.0), proc.output()
    (result,) = test_node.set_parameters(name, {'wheel_radius': 2})  # the top end, an int
    assert result.successful, result.reason
    specs = [p for p in for_node(role) if p.bounds is not None]
    response = test_node.call(DescribeParameters, name + '/describe_parameters',
                              DescribeParameters.Request(names=[p.name for p in specs]))
    assert response is not None
    for spec, d in zip(specs, response.descriptors):
        ranges = list(d.floating_point_range) + list(d.integer_range)
        assert len(ranges) == 1, spec.name
        assert (ranges[0].from_value, ranges[0].to_value) == spec.bounds, spec.name
        assert d.additional_constraints == range_text(spec.bounds), spec.name
    response = test_node.call(DescribeParameters, name + '/describe_parameters',
                              DescribeParameters.Request(names=['wheel_joint_names']))
    assert response.descriptors[0].additional_constraints == \
        BY_NAME['wheel_joint_names'].constraints()
    assert proc.alive()


# Other writers ---------------------------------------------------------------------------

@pytest.mark.parametrize('stamped', [False, True])
def test_the_other_twist_type_on_cmd_vel_is_reported(launch, test_node, namespace, diag,
                                                     stamped):
    proc = launch('mecanum_driver', namespace=namespace,
                  params={'use_stamped_cmd_vel': stamped})
    name = namespace + '/mecanum_driver'
    status = topics_status(diag, name, lambda v: v.get('cmd_vel.publishers') == 0)
    assert status is not None and status['_level'] == DiagnosticStatus.OK, proc.output()
    other = Twist if stamped else TwistStamped
    test_node.publisher(other, namespace + '/cmd_vel')
    status = topics_status(diag, name, lambda v: v.get('cmd_vel.wrong_type_publishers') == 1)
    assert status is not None, proc.output()
    assert status['_level'] == DiagnosticStatus.WARN
    assert status['topic_problems'] == 1
    assert 'use_stamped_cmd_vel' in status['_message']
    wanted = 'use_stamped_cmd_vel is %s' % str(stamped).lower()
    assert wait_until(lambda: any(
        line.startswith('[WARN]') and wanted in line and namespace + '/cmd_vel' in line
        for line in proc.output().splitlines()), 5.0), proc.output()


def test_two_drivers_are_reported(launch, test_node, namespace, diag):
    first = launch('mecanum_driver', namespace=namespace)
    second = launch('mecanum_driver', namespace=namespace)
    name = namespace + '/mecanum_driver'  # both have it: their statuses look alike
    status = topics_status(diag, name, lambda v: v.get('wheel_commands.publishers') == 2)
    assert status is not None, first.output() + second.output()
    assert status['_level'] == DiagnosticStatus.WARN
    assert namespace + '/wheel_commands: 2 publishers' in status['_message']
    for proc in (first, second):
        assert wait_until(lambda: namespace + '/wheel_commands: 2 publishers, expected at '
                          'most 1' in proc.output(), 5.0), proc.output()
    # one goes: the other says so, and its status is back to OK
    assert second.stop() == 0
    status = topics_status(diag, name, lambda v: v.get('wheel_commands.publishers') == 1 and
                           v['_level'] == DiagnosticStatus.OK)
    assert status is not None, first.output()
    assert wait_until(lambda: 'wheel_commands: fixed, 1 publisher now' in first.output(),
                      5.0), first.output()


def test_two_sims_are_reported(launch, test_node, namespace, diag):
    sims = [launch('mecanum_sim', namespace=namespace) for _ in range(2)]
    name = namespace + '/mecanum_sim'
    status = topics_status(diag, name, lambda v: v.get('wheel_states.publishers') == 2)
    assert status is not None, sims[0].output()
    assert status['_level'] == DiagnosticStatus.WARN
    assert namespace + '/wheel_states: 2 publishers' in status['_message']
    assert wait_until(lambda: all(namespace + '/wheel_states: 2 publishers' in s.output()
                                  for s in sims), 5.0)


# The README's recipes ---------------------------------------------------------------------

def test_the_ros2_control_recipe(launch, test_node, namespace):
    # The driver remapped onto a JointGroupVelocityController's commands and the
    # joint_state_broadcaster's joint_states (here played by the test, with an extra joint).
    commands = namespace + '/wheel_velocity_controller/commands'
    states = namespace + '/joint_states'
    proc = launch('mecanum_driver', namespace=namespace, extra_args=[
        '-r', 'wheel_commands:=' + commands, '-r', 'wheel_states:=' + states])
    wheels = test_node.collect(Float64MultiArray, commands)
    odom = test_node.collect(Odometry, namespace + '/odom')
    cmd = test_node.publisher(Twist, namespace + '/cmd_vel')
    js = test_node.publisher(JointState, states)
    assert test_node.wait_for_subscribers(cmd) and test_node.wait_for_subscribers(js), \
        proc.output()
    assert test_node.wait_for_publishers(commands), proc.output()
    joints = ['arm_joint'] + list(BY_NAME['wheel_joint_names'].default)
    msg = JointState(name=joints, position=[0.0] * 5, velocity=[0.0] * 5)
    for i in range(5):  # 10 ms apart: within feedback_timeout
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, i * 10_000_000
        js.publish(msg)
    assert odom.wait_for(lambda m: m.header.stamp.nanosec == 40_000_000, 5.0), proc.output()
    twist = Twist()
    twist.linear.x = 0.2
    cmd.publish(twist)
    w = 0.2 / BY_NAME['wheel_radius'].default
    assert wheels.wait_for(lambda m: list(m.data) == [w] * 4, 5.0), proc.output()
    assert namespace + '/wheel_velocity_controller/commands (std_msgs/Float64MultiArray)' in \
        proc.output()


def test_the_readme_shows_the_wheels_and_the_recipes():
    root = os.path.join(os.path.dirname(__file__), '..')
    with open(os.path.join(root, 'README.md')) as f:
        readme = f.read()
    with open(os.path.join(root, 'docs', 'integration.md')) as f:
        recipes = f.read()
    assert '](docs/wheels.png)' in readme and '](docs/interface.md)' in readme
    assert '](docs/integration.md)' in readme
    for fact in ('JointGroupVelocityController', '/commands', 'joint_state_broadcaster',
                 'joint_states', 'enable_stamped_cmd_vel', 'use_stamped_cmd_vel', '`odom`',
                 '/tf'):
        assert fact in recipes, fact
