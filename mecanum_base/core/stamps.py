"""
Message stamps <-> integer nanoseconds, the time the pure modules take. Pure Python, no ROS.

A stamp is anything with `sec` and `nanosec` (builtin_interfaces/Time as rclpy makes it, or
as a bag reader decodes it). Where an rclpy clock's Time is at hand, rclpy.time converts
(Time.from_msg, Time.to_msg); these are for the rest: a message's stamp on the hot paths (no
rclpy object made per message, and a negative stamp, which rclpy.time refuses, is still a
number) and the recorder's and calibrator's decoded messages.
"""

NS_PER_S = 1_000_000_000


def stamp_ns(stamp):
    """Return the stamp (sec, nanosec) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp, ns):
    """Write integer nanoseconds into the stamp (sec, nanosec) in place; returns it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)
    return stamp


def stamp_to_sec(stamp):
    """Return the stamp as float seconds (for tests and reports; the nodes keep ns)."""
    return stamp_ns(stamp) * 1e-9
