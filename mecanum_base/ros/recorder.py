"""
Record a running graph into a rosbag2 MCAP file (io/bag.py's BagWriter), through rclpy.

Recorder subscribes raw (serialized) to the topics of a run and writes what comes, each run
on a clock of its own; write_message serializes one rclpy message into a BagWriter.
"""

from mecanum_base.core.stamps import NS_PER_S
from mecanum_base.io.bag import BagWriter, type_name
from rclpy.serialization import serialize_message


def write_message(writer, topic, msg, t_ns):
    """Add one rclpy message on topic to a BagWriter (or a Recorder), published at t_ns."""
    writer.write(topic, type_name(type(msg)), serialize_message(msg), t_ns)


class Recorder:
    """
    Record topics of a running graph into one MCAP file, from nodes' raw subscriptions.

    Each attach() is a run on a clock of its own (a sim's, which starts near 0): its messages
    are logged at the time they came on that clock, laid after the runs before it (its
    clock's zero at the end of the previous run, rounded up to the next second). The offset
    of each run is in the bag's rosbag2 metadata (custom_data, `mecanum_base.run_offset_ns.
    <node namespace>`). A message that comes before the run's clock has started (sim time,
    no /clock yet) has no time on it and is not recorded: counted in `skipped`. The times
    written never go back (a message handled late is logged at the last time written), so
    the file is in log-time order.
    """

    def __init__(self, path):
        self.writer = BagWriter(path)
        self.skipped = 0
        self._offset_ns = 0
        self._last_ns = 0

    def attach(self, node, topics, depth=100):
        """
        Record topics [(name, message class)] through node: a run on the node's clock.

        The names resolve in the node's namespace.
        """
        from rclpy.qos import QoSProfile
        w = self.writer
        if w.last_ns is not None:  # after the runs before, on a whole second
            self._offset_ns = -(-(w.last_ns + 1) // NS_PER_S) * NS_PER_S
        w.custom_data['mecanum_base.run_offset_ns.%s' % (node.get_namespace() or '/')] = \
            str(self._offset_ns)
        for topic, msg_class in topics:
            node.create_subscription(
                msg_class, topic,
                self._callback(node, node.resolve_topic_name(topic), type_name(msg_class),
                               self._offset_ns),
                QoSProfile(depth=depth), raw=True)

    def _callback(self, node, topic, msg_type, offset_ns):
        clock = node.get_clock()

        def on_message(data):
            if self.writer is None:
                return
            now = clock.now().nanoseconds
            if now == 0:
                self.skipped += 1
                return
            self.write(topic, msg_type, data, now + offset_ns)
        return on_message

    def write(self, topic, msg_type, data, t_ns):
        """Add one serialized message at t_ns, or at the last time written if that is later."""
        self._last_ns = max(self._last_ns, int(t_ns))
        self.writer.write(topic, msg_type, data, self._last_ns)

    def write_ros(self, topic, msg, t_ns):
        """Add one rclpy message at t_ns (as write)."""
        write_message(self, topic, msg, t_ns)

    def close(self):
        """Close the file and return its BagWriter; what comes later is not recorded."""
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.close()
        return writer


def run_topics():
    """
    List the topics of a run of the driver on the sim, [(name, message class)].

    cmd_vel, wheel_commands, wheel_states, odom, ground_truth (relative: the namespace
    moves them), /diagnostics, and /tf where tf2_msgs is installed.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    found = [('cmd_vel', Twist), ('wheel_commands', Float64MultiArray),
             ('wheel_states', JointState), ('odom', Odometry), ('ground_truth', Odometry),
             ('/diagnostics', DiagnosticArray)]
    try:
        from tf2_msgs.msg import TFMessage
        found.append(('/tf', TFMessage))
    except ImportError:
        pass
    return found
