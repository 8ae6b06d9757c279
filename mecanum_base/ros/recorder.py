"""
Record a running graph into a rosbag2 MCAP file (io/bag.py's BagWriter), through rclpy.

Recorder takes the topics of each run (attach) from subscriptions of a node of its own that
no executor spins: a thread of the recorder takes what came every POLL seconds, raw (the
serialized bytes) with each message's info, and writes it. So the recording costs the
caller's callbacks nothing and waits for nobody: the subscriptions are reliable and `depth`
deep (what DDS holds while the thread waits for its turn), and a message's time is the
instant DDS received it (the info's `received_timestamp`), not when the thread got to it.

What the publishers sent and the file lacks is counted per topic, exactly: DDS numbers the
messages of each publisher (the info's `publication_sequence_number`; io/bag.py's
Sequences), so a gap in them is messages lost on the way, and a first number above 1 is
messages written before the recorder had matched the publisher. /diagnostics and /tf, topics
of several publishers, are told apart by their status names and frames. The counts are
said by close() (a Recording: `describe()`) and written into the file's rosbag2 metadata
(custom_data `mecanum_base.lost.<topic>`, `mecanum_base.lost`).

write_message serializes one rclpy message into a BagWriter or a Recorder; a Recorder's
write() is queued and written by its thread too (the calibrator records what it used so).
"""

from collections import deque
from dataclasses import dataclass
import threading
import time

from mecanum_base.core.stamps import NS_PER_S, stamp_ns
from mecanum_base.io.bag import (BagWriter, Recording, RunClock, Sequences, StampGaps,
                                 TopicCount, type_name)
from rclpy.serialization import deserialize_message, serialize_message

POLL = 0.01    # how often the recorder's thread takes what came [s]
# How many messages of a topic DDS holds for the thread: many seconds at a sim's feedback
# rate (100 Hz times its real_time_factor), a few as fast as it can run.
DEPTH = 10000


def write_message(writer, topic, msg, t_ns):
    """Add one rclpy message on topic to a BagWriter (or a Recorder), published at t_ns."""
    writer.write(topic, type_name(type(msg)), serialize_message(msg), t_ns)


def _diagnostics_key(data, msg_class):
    return tuple(s.name for s in deserialize_message(data, msg_class).status)


def _tf_key(data, msg_class):
    return tuple((t.header.frame_id, t.child_frame_id)
                 for t in deserialize_message(data, msg_class).transforms)


# The topics of several publishers, told apart by a key of each message: its publisher's.
KEYS = {'diagnostic_msgs/msg/DiagnosticArray': _diagnostics_key,
        'tf2_msgs/msg/TFMessage': _tf_key}


@dataclass
class _Subscription:
    """One recorded topic of a run."""

    sub: object
    topic: str
    msg_type: str
    key: object = None   # the publisher's key of a message (KEYS), or None


@dataclass
class _Run:
    """What one attach() records: its subscriptions, on its clock, laid at its offset."""

    offset_ns: int
    subscriptions: list
    clock: object = None         # RunClock of its /clock, or None: on the wall clock
    clock_sub: object = None


def _take(sub):
    """Take everything a subscription holds: [(serialized bytes, message info)]."""
    out = []
    with sub.handle:
        while True:
            got = sub.handle.take_message(sub.msg_type, True)
            if got is None:
                return out
            out.append(got)


class Recorder:
    """
    Record topics of a running graph into one MCAP file, losing nothing it could count.

    Each attach() is a run on a clock of its own (a sim's, which starts near 0; the node's
    use_sim_time says whether): its messages are logged at the time they were received on
    that clock (that of the last /clock received by then), laid after the runs before it
    (its clock's zero at the end of the previous run, rounded up to the next second). The
    offset of each run is in the bag's rosbag2 metadata (custom_data, `mecanum_base.
    run_offset_ns.<node namespace>`). A message received before the run's clock has started
    (sim time, no /clock yet) has no time on it and is not recorded: counted as left out.
    Written in the order received, the file is in log-time order.
    """

    def __init__(self, path, depth=DEPTH):
        self.writer = BagWriter(path)
        self.path = path
        self.depth = depth
        self.counts = {}         # topic -> TopicCount
        self._sequences = {}     # topic -> Sequences (attached topics)
        self._stamps = {}        # topic -> StampGaps (periodic topics given to write)
        self._queue = deque()    # what write() was given, for the thread
        self._pending = []       # taken, received after the poll started: the next poll's
        self._last_ns = 0        # the last log time written
        self._run = self._node = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.error = None
        self._thread = threading.Thread(target=self._spin, name='recorder', daemon=True)
        self._thread.start()

    # What is recorded ----------------------------------------------------------------------

    def attach(self, node, topics, depth=None):
        """
        Record topics [(name, message class)] as they come to node: a run on node's clock.

        The names resolve in the node's namespace. The run before (if any) ends here: what
        it received is written, its subscriptions go.
        """
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        qos = QoSProfile(depth=depth or self.depth)
        with self._lock:
            self._end_run()
            if self._node is None:
                self._node = Node('mecanum_recorder', context=node.context,
                                  start_parameter_services=False, enable_rosout=False)
            w = self.writer
            offset = 0 if w.last_ns is None else -(-(w.last_ns + 1) // NS_PER_S) * NS_PER_S
            w.custom_data['mecanum_base.run_offset_ns.%s' % (node.get_namespace() or '/')] = \
                str(offset)
            run = _Run(offset, [])
            if node.get_parameter('use_sim_time').value:
                run.clock = RunClock()
                run.clock_sub = self._node.create_subscription(
                    Clock, node.resolve_topic_name('/clock'), lambda m: None, qos, raw=True)
            for topic, msg_class in topics:
                name, msg_type = node.resolve_topic_name(topic), type_name(msg_class)
                key = KEYS.get(msg_type)
                run.subscriptions.append(_Subscription(
                    self._node.create_subscription(msg_class, name, lambda m: None, qos,
                                                   raw=True),
                    name, msg_type, key and (lambda data, k=key, c=msg_class: k(data, c))))
                self._sequences.setdefault(name, Sequences()).restart()
                self.counts.setdefault(name, TopicCount())
            self._run = run

    def write(self, topic, msg_type, data, t_ns, stamp=None):
        """
        Queue one serialized message, logged at t_ns (or the last time written, if later).

        stamp: the header stamp of a message of a periodic topic [ns], to count the periods
        missing between them (io/bag.py's StampGaps), or None.
        """
        self._queue.append((topic, msg_type, bytes(data), int(t_ns), stamp))

    def write_ros(self, topic, msg, t_ns, periodic=False):
        """Queue one rclpy message at t_ns (as write); periodic: count the gaps in its stamps."""
        stamp = stamp_ns(msg.header.stamp) if periodic else None
        self.write(topic, type_name(type(msg)), serialize_message(msg), t_ns, stamp or None)

    def close(self):
        """
        Write what came, close the file; return its Recording (what it holds and lost).

        What comes later is not recorded; a second call returns the same Recording.
        """
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
            with self._lock:
                self._end_run()
                self._drain_queue()
                if self._node is not None:
                    self._node.destroy_node()
                    self._node = None
            for topic, seq in self._sequences.items():
                self.counts[topic].lost = seq.lost + seq.before_match
                self.counts[topic].undiscovered = seq.before_match
            for topic, gaps in self._stamps.items():
                self.counts[topic].lost = gaps.lost
            self.recording = Recording(self.path, dict(sorted(self.counts.items())))
            self.writer.custom_data.update(self.recording.custom_data())
            self.writer.close()
        if self.error is not None:
            raise RuntimeError('the recorder stopped: %s' % self.error)
        return self.recording

    # The thread ----------------------------------------------------------------------------

    def _spin(self):
        while not self._stop.wait(POLL):
            with self._lock:
                try:
                    self._poll()
                    self._drain_queue()
                except Exception as e:  # noqa: B902 - said by close(), not lost in a thread
                    self.error = '%s: %s' % (type(e).__name__, e)
                    return

    def _poll(self, final=False):
        """
        Take what the run's subscriptions hold; write what was received before this poll.

        Every message received before the poll started has been taken by its end, from
        every topic: those are written, in the order received; the rest wait for the next
        poll (final: written now).
        """
        run = self._run
        if run is None:
            return
        started = time.time_ns()
        if run.clock_sub is not None:  # first: the clock of what follows
            from rosgraph_msgs.msg import Clock
            for data, info in _take(run.clock_sub):
                run.clock.add(info['received_timestamp'] or started,
                              stamp_ns(deserialize_message(data, Clock).clock))
        for s in run.subscriptions:
            sequences, count = self._sequences[s.topic], self.counts[s.topic]
            for data, info in _take(s.sub):
                received = info['received_timestamp'] or started
                seq = info['publication_sequence_number']
                if seq is not None:
                    sequences.add(seq, s.key(data) if s.key else None)
                t = run.clock.at(received) if run.clock is not None else received
                if t == 0:
                    count.left_out += 1
                    continue
                self._pending.append((received, s.topic, s.msg_type, data, t + run.offset_ns))
        self._pending.sort(key=lambda p: p[0])
        n = len(self._pending) if final else next(
            (i for i, p in enumerate(self._pending) if p[0] > started), len(self._pending))
        for _, topic, msg_type, data, t in self._pending[:n]:
            self._write(topic, msg_type, data, t)
        del self._pending[:n]
        if run.clock is not None:
            run.clock.forget_before(self._pending[0][0] if self._pending else started)

    def _end_run(self):
        """Take and write what the run received; end its subscriptions."""
        run = self._run
        if run is None:
            return
        self._poll(final=True)
        for s in run.subscriptions:
            self._node.destroy_subscription(s.sub)
        if run.clock_sub is not None:
            self._node.destroy_subscription(run.clock_sub)
        self._run = None

    def _drain_queue(self):
        while self._queue:
            topic, msg_type, data, t_ns, stamp = self._queue.popleft()
            self.counts.setdefault(topic, TopicCount())
            if stamp is not None:
                self._stamps.setdefault(topic, StampGaps()).add(stamp)
            self._write(topic, msg_type, data, t_ns)

    def _write(self, topic, msg_type, data, t_ns):
        """Write one message at t_ns, or at the last time written if that is later."""
        self._last_ns = max(self._last_ns, int(t_ns))
        self.writer.write(topic, msg_type, data, self._last_ns)
        self.counts[topic].written += 1


def run_topics():
    """
    List the topics of a run of the driver on the sim, [(name, message class)].

    cmd_vel, wheel_commands, wheel_states, odom, ground_truth, imu (relative: the
    namespace moves them), /diagnostics, and /tf where tf2_msgs is installed.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray
    found = [('cmd_vel', Twist), ('wheel_commands', Float64MultiArray),
             ('wheel_states', JointState), ('odom', Odometry), ('ground_truth', Odometry),
             ('imu', Imu), ('/diagnostics', DiagnosticArray)]
    try:
        from tf2_msgs.msg import TFMessage
        found.append(('/tf', TFMessage))
    except ImportError:
        pass
    return found
