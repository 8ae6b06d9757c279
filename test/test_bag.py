"""
Recordings (mecanum_base.io.bag): an MCAP written as rosbag2 does, read back field by field.

And the recorder (mecanum_base.ros.recorder) on a loaded machine: what the publishers sent is
in the file, or counted as lost, exactly.
"""

import os
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from mecanum_base.core.params import BY_NAME
from mecanum_base.io import bag
from mecanum_base.ros.recorder import write_message
from mecanum_base.tools.harness import ros_env
from nav_msgs.msg import Odometry
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml


def _messages():
    js = JointState(name=['a', 'b', 'c', 'd'], position=[0.1, -2.5, 3e9, 1e-300],
                    velocity=[1.0, 2.0, 3.0, 4.0], effort=[])
    js.header.stamp.sec, js.header.stamp.nanosec = 1_700_000_000, 999_999_999
    odom = Odometry(child_frame_id='base_link')
    odom.header.frame_id = 'odom'
    odom.pose.pose.position.x = 1.25
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = 0.6, 0.8
    odom.pose.covariance[35] = 0.01
    twist = Twist()
    twist.linear.y, twist.angular.z = -0.3, 0.8
    pose = PoseStamped()
    pose.pose.position.y = -4.0
    diag = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='/ns/mecanum_driver', message='x',
        values=[KeyValue(key='k', value='1.5')])])
    return [('/ns/wheel_states', js), ('/ns/odom', odom), ('/ns/cmd_vel', twist),
            ('/mocap/pose', pose), ('/diagnostics', diag),
            ('/ns/wheel_commands', Float64MultiArray(data=[1.0, -1.0, 2.0, -2.0]))]


def test_round_trip(tmp_path):
    path = str(tmp_path / 'run.mcap')
    writer = bag.BagWriter(path)
    sent = _messages()
    for i, (topic, msg) in enumerate(sent * 3):
        write_message(writer, topic, msg, 1_000_000_000 + i)
    writer.close()
    assert bag.topics(path) == {topic: bag.type_name(type(msg)) for topic, msg in sent}
    got = list(bag.read(path))
    assert [g[0] for g in got] == [topic for topic, _ in sent * 3]
    assert [g[2] for g in got] == [1_000_000_000 + i for i in range(len(sent) * 3)]
    by_topic = {g[0]: g[3] for g in got}
    js = by_topic['/ns/wheel_states']
    assert list(js.name) == ['a', 'b', 'c', 'd']
    assert list(js.position) == [0.1, -2.5, 3e9, 1e-300]  # CDR doubles: bit for bit
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (1_700_000_000, 999_999_999)
    odom = by_topic['/ns/odom']
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    assert odom.pose.pose.position.x == 1.25 and odom.pose.pose.orientation.w == 0.8
    assert list(odom.pose.covariance)[35] == 0.01
    assert by_topic['/ns/cmd_vel'].angular.z == 0.8
    assert by_topic['/mocap/pose'].pose.position.y == -4.0
    assert by_topic['/diagnostics'].status[0].values[0].value == '1.5'
    assert list(by_topic['/ns/wheel_commands'].data) == [1.0, -1.0, 2.0, -2.0]
    assert [g[0] for g in bag.read(path, ['/ns/odom'])] == ['/ns/odom'] * 3


def test_file_is_a_rosbag2_mcap(tmp_path):
    """What `ros2 bag info` and Foxglove look for: profile ros2, ros2msg schemas, cdr, QoS."""
    path = str(tmp_path / 'run.mcap')
    writer = bag.BagWriter(path)
    for topic, msg in _messages():
        write_message(writer, topic, msg, 5)
    writer.close()
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
    odom = next(s for s in summary.schemas.values() if s.name == 'nav_msgs/msg/Odometry')
    text = odom.data.decode()
    assert text.count('=' * 80 + '\nMSG: ') == 9  # every type it uses, once each
    assert '\nMSG: builtin_interfaces/msg/Time\n' in text
    assert summary.statistics.message_count == len(_messages())


def test_message_definition_of_nested_arrays():
    text = bag.message_definition('diagnostic_msgs/msg/DiagnosticArray')
    assert [line for line in text.splitlines() if line.startswith('MSG: ')] == [
        'MSG: std_msgs/msg/Header', 'MSG: diagnostic_msgs/msg/DiagnosticStatus',
        'MSG: builtin_interfaces/msg/Time', 'MSG: diagnostic_msgs/msg/KeyValue']


# One run of the demo at 5 times real time (the sim's feedback at 500 Hz of wall time),
# recorded as mecanum_demo --record records it.
RECORD_A_RUN = """
import sys
import rclpy
from mecanum_base.ros.recorder import Recorder
from mecanum_base.tools import demo
demo.PATH = (('forward', 4.0, (0.2, 0.0, 0.0)), ('combined', 4.0, (0.1, 0.1, 0.3)),
             ('stop', 0.5, (0.0, 0.0, 0.0)))

class Opts:
    namespace, speed, encoder_ticks = sys.argv[2], 5.0, 0

rclpy.init()
recorder = Recorder(sys.argv[1])
demo.run('load', {}, {}, Opts, recorder).destroy_node()
print(recorder.close().describe())
rclpy.shutdown()
"""


@pytest.mark.integration  # the recorder and the publishers are processes
def test_the_recorder_under_two_busy_processes_counts_exactly_what_it_lost(tmp_path, namespace):
    """
    Every period's wheel_states and ground_truth of the sim, every imu: in the file, or lost.

    The sim publishes the first two once a feedback period, stamped with the period's time,
    and imu at imu_rate (its interval's end), so the stamps say which are missing: as many
    as the file's metadata says were lost (or left out, received before the run's clock).
    Two busy processes load the machine's two cores.
    """
    path = str(tmp_path / 'load.mcap')
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        run = subprocess.run([sys.executable, '-c', RECORD_A_RUN, path, namespace],
                             env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, stdin=subprocess.DEVNULL, timeout=240)
    finally:
        for p in busy:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()
    assert run.returncode == 0, run.stdout
    with open(path, 'rb') as f:
        reader = make_reader(f)
        log_times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
        f.seek(0)
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == 'rosbag2']
    assert log_times == sorted(log_times)  # mcap doctor --strict-message-order
    assert summary.statistics.message_count == len(log_times)
    info = yaml.safe_load(meta.metadata['serialized_metadata'])
    custom = info['custom_data']
    ns = namespace + '/l'  # the run's namespace: its label's initial
    period_ns = {ns + '/wheel_states': round(1e9 / BY_NAME['feedback_rate'].default),
                 ns + '/imu': round(1e9 / BY_NAME['imu_rate'].default)}
    period_ns[ns + '/ground_truth'] = period_ns[ns + '/wheel_states']
    stamps = {}
    for topic, _, _, msg in bag.read(path, list(period_ns)):
        stamps.setdefault(topic, []).append(msg.header.stamp.sec * 10**9
                                            + msg.header.stamp.nanosec)
    report = []
    for topic in period_ns:
        periods = [round(t / period_ns[topic]) for t in stamps[topic]]
        assert periods == sorted(set(periods)), topic  # once each, in order
        missing = periods[-1] - len(periods)  # of the periods 1 .. the last one recorded
        lost = int(custom['mecanum_base.lost.' + topic])
        left_out = int(custom.get('mecanum_base.left_out.' + topic, 0))
        report.append('%s: %d recorded, %d missing, %d counted lost, %d left out' % (
            topic, len(periods), missing, lost, left_out))
        assert lost + left_out == missing, (report, run.stdout)
    print('; '.join(report))
    assert ('lost %s' % custom['mecanum_base.lost'] if custom['mecanum_base.lost'] != '0'
            else 'none lost') in run.stdout, run.stdout
    rosbags = pytest.importorskip('rosbags.highlevel')  # an independent reader
    from pathlib import Path
    with rosbags.AnyReader([Path(path)]) as r:
        assert [t for _, t, _ in r.messages()] == log_times
