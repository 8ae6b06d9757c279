"""
The serialized feedback messages (mecanum_base.io.wire) against rclpy's own serialization.

For any frame ids and joint names (empty, of lengths that move the alignment of what
follows, non-ASCII: their UTF-8 bytes) and any values, the bytes a wire object gives equal
rclpy.serialization.serialize_message of the same typed message at every byte but padding
(Fast CDR leaves its padding as its buffer held it; the wire's is zero), they end where the
message ends, and they deserialize to that message.
"""

import math
import struct

from builtin_interfaces.msg import Time
from hypothesis import given, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core.stamps import set_stamp
from mecanum_base.io.wire import ClockWire, ENCAPSULATION, JointStateWire, OdometryWire
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

# Any text but a NUL (refused: a C reader would cut the string there) and lone surrogates
# (no UTF-8 for them; rclpy refuses them too): ASCII, accents, CJK, emoji (1-4 bytes each).
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\0'),
               max_size=12)
NAMES = st.lists(TEXT, max_size=6)
FLOAT = st.floats(allow_nan=False, allow_infinity=False)
# Any stamp builtin_interfaces/Time holds: int32 seconds (negative too), nanosec [0, 1e9).
NS = st.integers(-2**31 * 10**9, (2**31 - 1) * 10**9 + 999_999_999)


def assert_same_message(ours, msg):
    """Assert that ours is msg serialized: rclpy's bytes but padding, nothing past the end."""
    theirs = serialize_message(msg)
    assert ours[:4] == ENCAPSULATION == theirs[:4]
    # Fast CDR sizes its buffer from an estimate: a few bytes past the message are slack.
    assert len(ours) <= len(theirs)
    differ = [i for i in range(len(ours)) if ours[i] != theirs[i]]
    assert all(ours[i] == 0 for i in differ), [(i, ours[i], theirs[i]) for i in differ]
    # A data byte of ours zero where rclpy's is not would give another value here.
    assert deserialize_message(ours, type(msg)) == msg
    with pytest.raises(RuntimeError):  # ours ends where the message does
        deserialize_message(ours[:-1], type(msg))


def joint_state(ns, names, frame_id, position, velocity, effort):
    """Return the typed JointState."""
    msg = JointState(name=list(names), position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame_id
    set_stamp(msg.header.stamp, ns)
    return msg


def odometry(ns, frame_id, child_frame_id, pose, twist, pose_covariance, twist_covariance):
    """Return the typed Odometry of a planar pose (x, y, yaw) and twist (vx, vy, wz)."""
    msg = Odometry(child_frame_id=child_frame_id)
    msg.header.frame_id = frame_id
    set_stamp(msg.header.stamp, ns)
    x, y, yaw = pose
    p = msg.pose.pose
    p.position.x, p.position.y = x, y
    p.orientation.z, p.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = twist[0], twist[1]
    msg.twist.twist.angular.z = twist[2]
    msg.pose.covariance, msg.twist.covariance = pose_covariance, twist_covariance
    return msg


@settings(max_examples=examples(300), deadline=None)
@given(names=NAMES, frame_id=TEXT, data=st.data())
def test_joint_state_is_rclpys_serialization(names, frame_id, data):
    wire = JointStateWire(names, frame_id)
    values = st.lists(FLOAT, min_size=len(names), max_size=len(names))
    for _ in range(2):  # a refill leaves nothing of the last one
        ns = data.draw(NS)
        position, velocity, effort = data.draw(values), data.draw(values), data.draw(values)
        assert_same_message(wire.message(ns, position, velocity, effort),
                            joint_state(ns, names, frame_id, position, velocity, effort))


POSE = st.tuples(FLOAT, FLOAT, st.floats(-10.0, 10.0))
TWIST = st.tuples(FLOAT, FLOAT, FLOAT)
COVARIANCE = st.lists(FLOAT, min_size=36, max_size=36)


@settings(max_examples=examples(300), deadline=None)
@given(frame_id=TEXT, child_frame_id=TEXT, pose_covariance=COVARIANCE,
       twist_covariance=COVARIANCE, data=st.data())
def test_odometry_is_rclpys_serialization(frame_id, child_frame_id, pose_covariance,
                                          twist_covariance, data):
    wire = OdometryWire(frame_id, child_frame_id, pose_covariance, twist_covariance)
    for _ in range(2):
        ns, pose, twist = data.draw(NS), data.draw(POSE), data.draw(TWIST)
        assert_same_message(wire.message(ns, *pose, *twist),
                            odometry(ns, frame_id, child_frame_id, pose, twist,
                                     pose_covariance, twist_covariance))


def test_odometry_covariance_defaults_to_zero():
    msg = odometry(10, 'odom', 'base_link', (1.0, 2.0, 3.0), (4.0, 5.0, 6.0),
                   [0.0] * 36, [0.0] * 36)
    assert_same_message(OdometryWire('odom', 'base_link').message(10, 1, 2, 3, 4, 5, 6), msg)


@settings(max_examples=examples(200), deadline=None)
@given(ns=NS)
def test_clock_is_rclpys_serialization(ns):
    msg = Clock()
    set_stamp(msg.clock, ns)
    assert_same_message(ClockWire().message(ns), msg)


def test_the_layout_by_hand():
    """The rule on one message: 'ab' ends at 3 bytes (with its NUL), padded to 4."""
    got = JointStateWire(['ab'], 'é').message(1_000_000_002, [1.5], [2.5], [3.5])
    want = (ENCAPSULATION + struct.pack('<iI', 1, 2)
            + struct.pack('<I', 3) + 'é'.encode() + b'\0' + b'\0'  # frame_id: 2 bytes + NUL
            + struct.pack('<I', 1) + struct.pack('<I', 3) + b'ab\0' + b'\0'  # name[]
            + struct.pack('<I', 1) + struct.pack('<d', 1.5)  # at 32 from the header: aligned
            + struct.pack('<I', 1) + b'\0' * 4 + struct.pack('<d', 2.5)  # 44 padded to 48
            + struct.pack('<I', 1) + b'\0' * 4 + struct.pack('<d', 3.5))
    assert got == want
    assert ClockWire().message(-1) == ENCAPSULATION + struct.pack('<iI', -1, 999_999_999)
    assert deserialize_message(ClockWire().message(-1), Clock).clock == \
        Time(sec=-1, nanosec=999_999_999)


def test_a_nul_in_a_name_is_refused():
    with pytest.raises(ValueError, match='NUL'):
        JointStateWire(['a\0b'])
    with pytest.raises(ValueError, match='NUL'):
        OdometryWire('odom', 'base\0link')
