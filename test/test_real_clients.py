"""
What the real ROS clients do to the nodes, done here as they do it.

`ros2 param set` sends a double array as a DOUBLE_ARRAY ParameterValue (rclpy then hands it
to the node as array.array); a parameter override the node does not know is a typo, said at
start-up; two simulations owning the time on one ROS domain both publish /clock, and the
sims say so; `--record` without the mcap packages is one line, not a traceback; a recorded
run is in log-time order and carries rosbag2's metadata record.
"""

import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mecanum_base.io import bag
from mecanum_base.tools.harness import CONFIG, diagnostics, LIB_DIR, NodeProcess, ros_env, \
    wait_until
from mecanum_base.tools.launch_plan import fleet_plan, parameter_files
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
import yaml

# the real clients run as processes
pytestmark = pytest.mark.integration

DISCOVERY = 15.0  # Fast DDS may take ~3 s to discover a new process; the watcher looks at 1 Hz


def set_double_array(test_node, node_name, name, values):
    """Set a double-array parameter as ros2cli does; returns the SetParametersResult."""
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                           double_array_value=[float(v) for v in values])
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    response = test_node.call(SetParameters, node_name + '/set_parameters', request)
    assert response is not None, 'no answer from %s/set_parameters' % node_name
    (result,) = response.results
    return result


@pytest.mark.parametrize('executable, name, good, bad', [
    ('mecanum_driver', 'wheel_radius_scale', [0.8, 0.8, 0.8, 0.8], [0.1, 1.0, 1.0, 1.0]),
    ('mecanum_driver', 'pose_covariance_diagonal', [0.01] * 6, [0.01] * 5),
    ('mecanum_sim', 'actual_wheel_radius_scale', [1.03, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0]),
    ('mecanum_sim', 'center_of_mass', [0.01, 0.0, 0.12], [0.0, 0.0, -1.0]),
])
def test_double_arrays_are_settable_at_run_time(
        launch, test_node, namespace, executable, name, good, bad):
    proc = launch(executable, namespace=namespace)
    node_name = namespace + '/' + executable
    result = set_double_array(test_node, node_name, name, good)
    assert result.successful, (result.reason, proc.output())
    got = test_node.get_parameters(node_name, [name])[name]
    assert list(got) == good
    result = set_double_array(test_node, node_name, name, bad)
    assert not result.successful
    # the one wording, with the value as the user wrote it (not rclpy's array('d', ...))
    assert result.reason.startswith('parameter %s: %r refused, must' % (name, bad)), \
        result.reason
    assert list(test_node.get_parameters(node_name, [name])[name]) == good
    assert proc.alive(), proc.output()


@pytest.mark.parametrize('executable', ['mecanum_driver', 'mecanum_sim'])
def test_an_unknown_parameter_is_warned_about_at_start_up(launch, test_node, namespace,
                                                          executable):
    proc = launch(executable, namespace=namespace,
                  params={'wheel_raduis': 0.04, 'mass': 12.0, 'half_track_width': 0.21})
    node_name = namespace + '/' + executable
    assert wait_until(lambda: 'ready:' in proc.output(), 20.0), proc.output()
    out = proc.output()
    assert ('parameter wheel_raduis: given, but %s has no such parameter (a typo?); ignored'
            % node_name) in out, out
    # the schema's names are no typos (one file serves both nodes), the known ones are taken
    assert 'parameter mass: given' not in out and 'half_track_width: given' not in out
    assert out.count('has no such parameter') == 1, out
    assert test_node.get_parameters(node_name, ['half_track_width']) == {
        'half_track_width': 0.21}
    assert proc.alive()


def test_a_base_of_no_such_name_is_warned_about_by_the_sim_alone(launch, namespace):
    """`robto2.esc_kp` (robot2 mistyped): the fleet sim warns; a driver cannot know, so not."""
    own = {'robto2.esc_kp': 0.2, 'robot2.esc_kp': 0.2}
    sim = launch('mecanum_sim', namespace=namespace,
                 params=dict(own, robots=['robot1', 'robot2']))
    driver = launch('mecanum_driver', namespace=namespace, params=own)
    assert wait_until(lambda: 'ready:' in sim.output() and 'ready:' in driver.output(), 20.0)
    out = sim.output()
    assert ('parameter robto2.esc_kp: given, but %s/mecanum_sim has no base robto2 (its '
            'bases: robot1, robot2; a typo?); ignored' % namespace) in out, out
    assert out.count('WARN') == 1, out
    assert 'WARN' not in driver.output(), driver.output()


def fleet_file(path, own):
    """Write a fleet's params_file as docs/launch.md shows: the config, and bases' own values."""
    with open(CONFIG) as f:
        doc = yaml.safe_load(f)
    doc['/**']['ros__parameters'].update(own)
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_the_documented_fleet_file_warns_of_nothing(tmp_path, test_node, namespace):
    """
    fleet.launch.py count:=3 params_file:=F, F with bases' own values: no node warns.

    Started as the launch file starts them (launch_plan: its nodes, each with params_file),
    under the test's namespace. robot2.esc_kp is the sim's, for its base robot2: no driver's
    typo, and the sim takes it.
    """
    params = fleet_file(tmp_path / 'fleet.yaml', {
        'robot2.initial_pose': [2.0, 0.0, 1.5708],
        'robot2.actual_wheel_radius_scale': [1.01, 1.0, 1.0, 0.99],
        'robot3.friction_coefficient': 0.3, 'robot2.esc_kp': 0.1})
    procs = []
    try:
        for start in fleet_plan('3'):
            extra = []
            for f in parameter_files(start, params):
                extra += ['--params-file', f]
            procs.append(NodeProcess(start.executable,
                                     namespace=namespace + '/' + start.namespace
                                     if start.namespace else namespace,
                                     params=start.params, extra_args=extra, config=False))
        assert wait_until(lambda: all('ready:' in p.output() for p in procs), 30.0), \
            [p.output() for p in procs]
        sim = namespace + '/mecanum_sim'
        assert test_node.get_parameters(sim, ['robot2.esc_kp', 'esc_kp']) == {
            'robot2.esc_kp': 0.1, 'esc_kp': 0.1}
        for p in procs:
            out = p.output()
            assert 'WARN' not in out and 'has no such parameter' not in out, out
            assert p.alive(), out
    finally:
        for p in procs:
            p.interrupt()
        for p in procs:
            p.stop()


def test_a_bases_own_value_not_given_is_set_at_run_time(launch, test_node, namespace):
    """
    `ros2 param set /mecanum_sim robot2.esc_kp 0.2` on a fleet started without robot2's own.

    Every base's values exist as `<name>.<parameter>` from the start, not set (the shared
    one in force) until set: as ros2cli sends them (a double, a double array), checked as
    that base's (a gain its loop cannot hold at this physics_rate is refused, for it), and in
    force at once (its frames).
    """
    launch('mecanum_sim', namespace=namespace,
           params={'robots': ['robot1', 'robot2'], 'publish_clock': True})
    node = namespace + '/mecanum_sim'
    truth = test_node.collect(Odometry, namespace + '/robot2/ground_truth', depth=100)
    assert truth.wait_for(lambda m: m.child_frame_id == 'robot2/base_link', 15.0) is not None
    assert test_node.get_parameters(node, ['robot2.esc_kp', 'robot1.esc_kp']) == {
        'robot2.esc_kp': None, 'robot1.esc_kp': None}  # declared, not set
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.2)
    response = test_node.call(SetParameters, node + '/set_parameters', SetParameters.Request(
        parameters=[Parameter(name='robot2.esc_kp', value=value)]))
    (result,) = response.results
    assert result.successful, result.reason
    assert test_node.get_parameters(node, ['robot2.esc_kp', 'esc_kp', 'robot1.esc_kp']) == {
        'robot2.esc_kp': 0.2, 'esc_kp': 0.1, 'robot1.esc_kp': None}
    result = set_double_array(test_node, node, 'robot2.actual_wheel_radius_scale',
                              [1.01, 1.0, 1.0, 0.99])
    assert result.successful, result.reason
    assert list(test_node.get_parameters(node, ['robot2.actual_wheel_radius_scale'])[
        'robot2.actual_wheel_radius_scale']) == [1.01, 1.0, 1.0, 0.99]
    # robot1's own loop, at the shared physics_rate, cannot hold this gain: refused for it
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5000.0)
    response = test_node.call(SetParameters, node + '/set_parameters', SetParameters.Request(
        parameters=[Parameter(name='robot1.esc_kp', value=value)]))
    (result,) = response.results
    assert not result.successful and 'ESC loop is unstable' in result.reason, result.reason
    assert test_node.get_parameters(node, ['robot1.esc_kp']) == {'robot1.esc_kp': None}
    # a string, in force at once: robot2's frames
    (result,) = test_node.set_parameters(node, {'robot2.base_frame_id': 'chassis'})
    assert result.successful, result.reason
    assert truth.wait_for(lambda m: m.child_frame_id == 'robot2/chassis', 10.0) is not None


def test_a_fleet_starts_from_its_own_parameter_dump(tmp_path, launch, test_node, namespace):
    """
    `ros2 param dump` of a fleet sim, then --params-file: it starts, as it was.

    The dump holds every base's values, those not set as `null` (yaml of None, nested under
    the base's name), which rcl reads back as the string 'null': not set, not refused.
    """
    dump = {'robots': ['robot1', 'robot2'], 'publish_clock': True,
            'robot1': {'esc_kp': None, 'base_frame_id': None, 'initial_pose': None,
                       'actual_wheel_radius_scale': None, 'dynamics_model': None},
            'robot2': {'esc_kp': 0.3, 'base_frame_id': None}}
    path = tmp_path / 'dump.yaml'
    path.write_text(yaml.dump({'/**': {'ros__parameters': dump}}))
    assert ': null' in path.read_text()
    sim = launch('mecanum_sim', namespace=namespace, extra_args=['--params-file', str(path)])
    assert wait_until(lambda: 'ready:' in sim.output() or not sim.alive(), 15.0), sim.output()
    assert sim.alive() and 'FATAL' not in sim.output() and 'WARN' not in sim.output(), \
        sim.output()
    node = namespace + '/mecanum_sim'
    assert test_node.get_parameters(node, ['robot1.esc_kp', 'robot1.base_frame_id',
                                           'robot2.esc_kp', 'robot2.base_frame_id']) == {
        'robot1.esc_kp': None, 'robot1.base_frame_id': None, 'robot2.esc_kp': 0.3,
        'robot2.base_frame_id': None}
    truth = test_node.collect(Odometry, namespace + '/robot1/ground_truth', depth=10)
    assert truth.wait_for(lambda m: m.child_frame_id == 'robot1/base_link', 10.0) is not None


def test_a_second_clock_is_reported_by_the_sim(launch, test_node, namespace):
    diag = test_node.collect(DiagnosticArray, '/diagnostics', 1000)
    sim = launch('mecanum_sim', namespace=namespace, params={'publish_clock': True})
    name = namespace + '/mecanum_sim: topics'
    assert diagnostics(diag, name, lambda v: v.get('/clock.publishers') == 1,
                       DISCOVERY) is not None, sim.output()
    other = test_node.publisher(Clock, '/clock')  # as a second simulation's /clock would be
    status = diagnostics(diag, name, lambda v: v.get('/clock.publishers') == 2, DISCOVERY)
    assert status is not None, sim.output()
    assert status['_level'] == DiagnosticStatus.WARN
    assert '/clock: 2 publishers, expected at most 1' in status['_message']
    assert wait_until(lambda: '/clock: 2 publishers' in sim.output(), 5.0), sim.output()
    test_node.node.destroy_publisher(other)
    assert diagnostics(diag, name, lambda v: v.get('/clock.publishers') == 1 and
                       v['_level'] == DiagnosticStatus.OK, DISCOVERY) is not None


def test_every_status_of_the_sim_is_on_its_simulated_time(launch, test_node, namespace):
    """The sim's `topics` status is stamped as its bases' are: simulated time, not the wall."""
    diag = test_node.collect(DiagnosticArray, '/diagnostics', 1000)
    # its /clock in the test's namespace: not a late message of another test's sim
    clock = test_node.collect(Clock, namespace + '/clock', 10)
    launch('mecanum_sim', namespace=namespace, params={'publish_clock': True},
           extra_args=['-r', '/clock:=%s/clock' % namespace])
    name = namespace + '/mecanum_sim'

    def stamp(status_name):
        found = diag.wait_for(lambda m: any(s.name == status_name for s in m.status),
                              DISCOVERY)
        assert found is not None, status_name
        return found.header.stamp.sec + found.header.stamp.nanosec * 1e-9

    base, topics = stamp(name), stamp(name + ': topics')
    assert clock.wait_count(1, DISCOVERY)
    now = clock.last.clock.sec + clock.last.clock.nanosec * 1e-9
    # both on the clock the sim publishes, which started at 0 (wall time: 1.8e9 s): each
    # is a status of the last few seconds of it (published at 1 Hz of the wall, at real time)
    assert 0.0 < base <= now and 0.0 < topics <= now, (base, topics, now)
    assert now - base < DISCOVERY and now - topics < DISCOVERY, (base, topics, now)


def test_a_sim_on_the_node_clock_does_not_watch_clock(launch, test_node, namespace):
    diag = test_node.collect(DiagnosticArray, '/diagnostics', 1000)
    launch('mecanum_sim', namespace=namespace)
    status = diagnostics(diag, namespace + '/mecanum_sim: topics', timeout=DISCOVERY)
    assert status is not None and '/clock.publishers' not in status


@pytest.mark.parametrize('executable', ['mecanum_demo', 'mecanum_calibrate'])
def test_record_without_mcap_is_refused_in_one_line(tmp_path, executable):
    hide = tmp_path / 'hide'
    for module in ('mcap', 'mcap_ros2'):  # as if not installed: importing them fails
        (hide / module).mkdir(parents=True)
        (hide / module / '__init__.py').write_text('raise ImportError("No module named %r")\n'
                                                   % module)
    env = ros_env()
    env['PYTHONPATH'] = os.pathsep.join([str(hide), env.get('PYTHONPATH', '')])
    out = tmp_path / 'x.mcap'
    proc = subprocess.run([os.path.join(LIB_DIR, executable), '--record', str(out), '--yes'],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          stdin=subprocess.DEVNULL, timeout=60)
    assert proc.returncode == 1, proc.stdout
    assert 'Traceback' not in proc.stdout, proc.stdout
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and 'mcap and mcap-ros2-support' in lines[0], proc.stdout
    assert not out.exists()


def test_the_mcap_packages_are_declared():
    import mecanum_base
    repo = os.path.join(os.path.dirname(__file__), '..')
    with open(os.path.join(repo, 'setup.py')) as f:
        setup = f.read()
    assert "'mcap'" in setup and "'mcap-ros2-support'" in setup
    with open(os.path.join(repo, 'package.xml')) as f:
        package = f.read()
    # the rosdep key (a pip one, which brings mcap with it)
    assert '<exec_depend>mcap-ros2-support</exec_depend>' in package
    assert mecanum_base  # the installed package is what the executables above ran


def recorded(path):
    """Read a recording as it is in the file: [(topic, log time, publish time)], metadata."""
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        reader = make_reader(f)
        messages = [(c.topic, m.log_time, m.publish_time)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
    with open(path, 'rb') as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    return messages, metadata


def test_a_recording_is_in_log_time_order_with_rosbag2_metadata(tmp_path):
    """Two runs of a short demo into one bag: laid end to end, each on its own clock."""
    path = tmp_path / 'runs.mcap'
    demo = subprocess.run(
        [sys.executable, '-c', SHORT_DEMO, str(path)], env=ros_env(), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL, timeout=120)
    assert demo.returncode == 0, demo.stdout
    messages, metadata = recorded(path)
    assert messages, demo.stdout
    times = [t for _, t, _ in messages]
    assert times == sorted(times)  # what mcap doctor --strict-message-order checks
    assert all(log == publish for _, log, publish in messages)
    assert min(times) > 0  # nothing before a run's clock had started
    info = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == len(messages)
    assert info['starting_time']['nanoseconds_since_epoch'] == times[0]
    assert info['duration']['nanoseconds'] == times[-1] - times[0]
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert sum(counts.values()) == len(messages)
    assert set(counts) == {topic for topic, _, _ in messages}
    offsets = {k: int(v) for k, v in info['custom_data'].items()
               if k.startswith('mecanum_base.run_offset_ns.')}
    assert sorted(offsets) == ['mecanum_base.run_offset_ns./mecanum_demo_rec/a',
                               'mecanum_base.run_offset_ns./mecanum_demo_rec/b']
    first, second = sorted(offsets.values())
    assert first == 0
    ends = max(t for topic, t, _ in messages if topic.startswith('/mecanum_demo_rec/a/'))
    starts = min(t for topic, t, _ in messages if topic.startswith('/mecanum_demo_rec/b/'))
    assert ends < second <= starts  # run b after run a, each on its own clock from there
    assert bag.topics(str(path))  # and the package's reader reads it
    rosbags = pytest.importorskip('rosbags.highlevel')  # and an independent one
    from pathlib import Path
    with rosbags.AnyReader([Path(path)]) as reader:
        read = [(c.topic, t) for c, t, _ in reader.messages()]
    assert len(read) == len(messages) and [t for _, t in read] == times


# Two short runs of the demo's recorder (a second of driving each), as mecanum_demo runs them.
SHORT_DEMO = """
import sys
import rclpy
from mecanum_base.ros.recorder import Recorder
from mecanum_base.tools import demo
demo.PATH = (('forward', 1.0, (0.2, 0.0, 0.0)), ('stop', 0.5, (0.0, 0.0, 0.0)))

class Opts:
    namespace, speed, encoder_ticks = '/mecanum_demo_rec', 4.0, 0

rclpy.init()
recorder = Recorder(sys.argv[1])
for label in ('a run', 'b run'):
    demo.run(label, {}, {}, Opts, recorder).destroy_node()
recorder.close()
rclpy.shutdown()
"""
