"""Recordings (mecanum_base.io.bag): an MCAP written as rosbag2 does, read back field by field."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from mcap.reader import make_reader
from mecanum_base.io import bag
from mecanum_base.ros.recorder import write_message
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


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
