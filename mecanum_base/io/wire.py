"""
The simulator's feedback messages as serialized bytes, built once and refilled in place.

Pure Python (struct), no ROS. rclpy's Publisher.publish takes a message's serialized bytes as
well as the message, and sends them as they are: no conversion of a Python message into C,
no serialization, which together cost mecanum_sim more than its physics. Each class here
holds one outgoing message as such bytes: what changes only when the node is configured
(frame ids, joint names, covariances) is written once, when the object is made; what
changes every feedback period (the stamp, the joint values, the pose and the twist) is
packed in place at offsets found then. `message(...)` returns the bytes to publish.

The layout is CDR (XCDR version 1, little endian) as Fast DDS, ROS 2's default middleware,
writes it (rclpy.serialization.serialize_message gives the same; it is what the DDS
middlewares of ROS 2 exchange):

- a 4-byte encapsulation header, 00 01 00 00 (plain CDR, little endian, no options);
- then the fields in the order of the .msg definition, nested messages inline, each
  primitive aligned to its own size (int32, uint32: 4; float64: 8), counted from the end of
  the encapsulation header (not from the start of the bytes);
- a string: a uint32 length that counts the terminating NUL, then its UTF-8 bytes and the
  NUL; ROS strings are UTF-8, so any str without a NUL goes (a NUL is refused: a C reader
  would cut the string there);
- a sequence (T[]): a uint32 count, then the elements, the first aligned to the element's
  size (an empty sequence has no padding after its count); a fixed array (T[36]): the
  elements alone, aligned.

Padding bytes are zero here. Fast CDR leaves them (and a few bytes past the end, where it
sized its buffer from an estimate) as its buffer held them, so these bytes equal
serialize_message's at every byte but padding, and deserialize to the same message
(test/test_wire.py).
"""

import struct

from mecanum_base.core.odometry import quaternion_of_yaw
from mecanum_base.core.stamps import NS_PER_S

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian, no options
_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_UINT32 = struct.Struct('<I')


class CdrBuffer:
    """
    A CDR message being laid out: its fields appended in order, each aligned.

    Every method appends one field (with the padding before it) and returns the offset of
    its first byte in `data`, where a refill packs it.
    """

    def __init__(self):
        self.data = bytearray(ENCAPSULATION)

    def align(self, size):
        """Pad with zeros to a multiple of size, counted from the end of the header."""
        self.data += bytes(-(len(self.data) - len(ENCAPSULATION)) % size)

    def packed(self, fmt, *values, alignment):
        """Append values packed by the struct format fmt ('<' and one alignment)."""
        self.align(alignment)
        offset = len(self.data)
        self.data += struct.pack(fmt, *values)
        return offset

    def stamp(self):
        """Append a builtin_interfaces/Time, zero (sec, nanosec)."""
        return self.packed('<iI', 0, 0, alignment=4)

    def string(self, text):
        """Append a string: uint32 length (with the NUL), its UTF-8 bytes, the NUL."""
        raw = text.encode('utf-8')
        if b'\0' in raw:
            raise ValueError('a string with a NUL in it: %r' % text)
        return self.packed('<I%dsx' % len(raw), len(raw) + 1, raw, alignment=4)

    def strings(self, texts):
        """Append a sequence of strings: uint32 count, then each string."""
        offset = self.packed('<I', len(texts), alignment=4)
        for text in texts:
            self.string(text)
        return offset

    def doubles(self, values):
        """Append a fixed array of float64 (float64[N]); returns the offset of the first."""
        return self.packed('<%dd' % len(values), *values, alignment=8)

    def double_sequence(self, n):
        """Append a sequence of n float64, zero (float64[]); returns the offset of the first."""
        offset = self.packed('<I', n, alignment=4)
        return self.doubles([0.0] * n) if n else offset + 4


def _stamp_into(data, offset, ns):
    """Pack integer nanoseconds as (sec, nanosec) at offset, as stamps.set_stamp does."""
    _STAMP.pack_into(data, offset, *divmod(ns, NS_PER_S))


class ClockWire:
    """rosgraph_msgs/Clock: `clock` (builtin_interfaces/Time), 12 bytes."""

    def __init__(self):
        cdr = CdrBuffer()
        self._stamp = cdr.stamp()
        self._data = cdr.data

    def message(self, ns):
        """Return the Clock of integer nanoseconds, serialized."""
        _stamp_into(self._data, self._stamp, ns)
        return bytes(self._data)


class JointStateWire:
    """
    sensor_msgs/JointState: header (stamp, frame_id), name[], position[], velocity[], effort[].

    The names and the frame id are fixed when it is made; position, velocity and effort
    have one value per name.
    """

    def __init__(self, names, frame_id=''):
        self.names, self.frame_id = tuple(names), frame_id
        cdr = CdrBuffer()
        self._stamp = cdr.stamp()
        cdr.string(frame_id)
        cdr.strings(self.names)
        n = len(self.names)
        self._position = cdr.double_sequence(n)
        self._velocity = cdr.double_sequence(n)
        self._effort = cdr.double_sequence(n)
        self._values = struct.Struct('<%dd' % n)
        self._data = cdr.data

    def message(self, ns, position, velocity, effort):
        """Return the JointState at integer nanoseconds, a value per joint in each, serialized."""
        data, values = self._data, self._values
        _stamp_into(data, self._stamp, ns)
        values.pack_into(data, self._position, *position)
        values.pack_into(data, self._velocity, *velocity)
        values.pack_into(data, self._effort, *effort)
        return bytes(data)


_ZERO_COVARIANCE = (0.0,) * 36


class OdometryWire:
    """
    nav_msgs/Odometry of a base on the floor: its pose and twist in the plane.

    Fields: header (stamp, frame_id), child_frame_id, pose (position, orientation,
    covariance[36]), twist (linear, angular, covariance[36]). The frame ids and the two
    covariances (row-major 6x6, default zero) are fixed when it is made. A pose on the
    floor (REP 103): z, roll and pitch zero, the yaw as the quaternion (0, 0, sin(yaw/2),
    cos(yaw/2)); the twist in child_frame_id: linear x, y and angular z, the rest zero.
    """

    def __init__(self, frame_id, child_frame_id, pose_covariance=_ZERO_COVARIANCE,
                 twist_covariance=_ZERO_COVARIANCE):
        self.frame_id, self.child_frame_id = frame_id, child_frame_id
        cdr = CdrBuffer()
        self._stamp = cdr.stamp()
        cdr.string(frame_id)
        cdr.string(child_frame_id)
        self._pose = cdr.doubles([0.0] * 7)  # position x y z, orientation x y z w
        cdr.doubles(_covariance(pose_covariance))
        self._twist = cdr.doubles([0.0] * 6)  # linear x y z, angular x y z
        cdr.doubles(_covariance(twist_covariance))
        self._data = cdr.data

    _POSE = struct.Struct('<dd24xdd')  # x, y; (z, orientation x, y) zero; orientation z, w
    _TWIST = struct.Struct('<dd24xd')  # linear x, y; (linear z, angular x, y) zero; angular z

    def message(self, ns, x, y, yaw, vx, vy, wz):
        """Return the Odometry at integer nanoseconds: pose (x, y, yaw), twist (vx, vy, wz)."""
        data = self._data
        _stamp_into(data, self._stamp, ns)
        self._POSE.pack_into(data, self._pose, x, y, *quaternion_of_yaw(yaw)[2:])
        self._TWIST.pack_into(data, self._twist, vx, vy, wz)
        return bytes(data)


def _covariance(values):
    """Return a 6x6 covariance as 36 floats, row-major."""
    values = [float(v) for v in values]
    if len(values) != 36:
        raise ValueError('a covariance of %d values, not 36' % len(values))
    return values


_NO_ORIENTATION = (-1.0,) + (0.0,) * 8  # REP 145: orientation_covariance[0] = -1, none given


class ImuWire:
    """
    sensor_msgs/Imu: header, orientation, angular_velocity, linear_acceleration.

    Each of the three with its covariance (row-major 3x3). The frame id and the two rates'
    covariances are fixed when it is made; so is whether an orientation is given (else its
    covariance is -1, 0, ...: REP 145's "no estimate"). An orientation is a yaw about z
    (roll and pitch zero, of variance `tilt_variance`), its variance refilled with each
    message.
    """

    def __init__(self, frame_id, angular_velocity_covariance, linear_acceleration_covariance,
                 orientation=False, tilt_variance=0.0):
        self.frame_id = frame_id
        self.key = (frame_id, tuple(angular_velocity_covariance),
                    tuple(linear_acceleration_covariance), orientation, tilt_variance)
        cdr = CdrBuffer()
        self._stamp = cdr.stamp()
        cdr.string(frame_id)
        self._orientation = cdr.doubles([0.0, 0.0, 0.0, 1.0])  # x y z w
        self._orientation_covariance = cdr.doubles(
            [tilt_variance, 0.0, 0.0, 0.0, tilt_variance, 0.0, 0.0, 0.0, 0.0]
            if orientation else _NO_ORIENTATION)
        self._angular = cdr.doubles([0.0] * 3)
        cdr.doubles(_covariance9(angular_velocity_covariance))
        self._linear = cdr.doubles([0.0] * 3)
        cdr.doubles(_covariance9(linear_acceleration_covariance))
        self.orientation = orientation
        self._data = cdr.data

    _VECTOR = struct.Struct('<3d')
    _YAW = struct.Struct('<16xdd')  # orientation x, y zero; z, w
    _DOUBLE = struct.Struct('<d')

    def message(self, ns, angular_velocity, linear_acceleration, yaw=0.0, yaw_variance=0.0):
        """Return the Imu at integer nanoseconds: the rates, and the yaw if one is given."""
        data = self._data
        _stamp_into(data, self._stamp, ns)
        self._VECTOR.pack_into(data, self._angular, *angular_velocity)
        self._VECTOR.pack_into(data, self._linear, *linear_acceleration)
        if self.orientation:
            self._YAW.pack_into(data, self._orientation, *quaternion_of_yaw(yaw)[2:])
            self._DOUBLE.pack_into(data, self._orientation_covariance + 64, yaw_variance)
        return bytes(data)


def _covariance9(values):
    """Return a 3x3 covariance as 9 floats, row-major."""
    values = [float(v) for v in values]
    if len(values) != 9:
        raise ValueError('a covariance of %d values, not 9' % len(values))
    return values
