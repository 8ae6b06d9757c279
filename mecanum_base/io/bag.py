"""
rosbag2 MCAP recordings: write them as `ros2 bag record` does on Jazzy, read them.

A recording is one .mcap file, profile `ros2`: per topic a schema in `ros2msg` encoding
(the type's .msg text with every type it uses after a line of 80 `=` and `MSG: pkg/msg/T`,
rosbag2's docs/message_definition_encoding.md), a channel with message encoding `cdr` and
the `offered_qos_profiles` rosbag2 reads, and the messages as rclpy serializes them (CDR
with its encapsulation header). `ros2 bag info FILE.mcap`, Foxglove and `read` open it.

Writing needs the message's .msg files (share/<pkg>/msg/, installed with every ROS message
package, found through the ament index) and the messages serialized (ros/recorder.py does it
with rclpy, and records a running graph); reading needs only the PyPI `mcap` and
`mcap-ros2-support` packages (the package's requirements), no ROS.

What a recording lost (Sequences, StampGaps, Recording), and on which clock its messages
came (RunClock): pure too, for ros/recorder.py.

Lost, per topic: the messages its publishers sent that are not in the file. Known in one of
two ways, by what the recorder is given:

- by publisher sequence numbers (`Sequences`): DDS numbers the messages each publisher
  writes 1, 2, 3, ... (rmw's message info, `publication_sequence_number`). A gap between two
  numbers of one publisher is that many messages lost on the way; a first number above 1 is
  the messages it wrote before the recorder had matched it (discovery: up to seconds). A
  topic of several publishers (/diagnostics) is told apart by a key of its messages where
  one is given (the status names: one publisher's), else a number continues the publisher
  whose last number is the highest below it, and one at or below every last number is a new
  publisher (a restarted node).
- by stamps (`StampGaps`): a periodic topic's header stamps (wheel feedback): an interval of
  k periods is k - 1 messages lost, the period being the median interval.

`RunClock` gives a message the run's time at the instant it was received: the time of the
last /clock received at or before it (wall nanoseconds of reception, as DDS stamps both).
"""

import bisect
from dataclasses import dataclass, field
import os


_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_SEPARATOR = '=' * 80
# rosbag2's QoS of a reliable, volatile, keep-last publisher (rmw enum values), as YAML.
_QOS = ('- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n'
        '  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n'
        '  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
        '  avoid_ros_namespace_conventions: false\n')


def type_name(msg_class):
    """Return the ROS name of a message class as the graph shows it: 'geometry_msgs/msg/Twist'."""
    return '%s/msg/%s' % (msg_class.__module__.split('.')[0], msg_class.__name__)


def _msg_file(name):
    from ament_index_python.packages import get_package_share_directory
    pkg, _, msg = name.split('/')
    path = os.path.join(get_package_share_directory(pkg), 'msg', msg + '.msg')
    if not os.path.exists(path):
        raise LookupError('no %s.msg in %s' % (msg, os.path.dirname(path)))
    return path


def _field_types(text, pkg):
    """List the complex types a .msg text uses, as 'pkg/msg/Type', in order of appearance."""
    found = []
    for line in text.splitlines():
        words = line.split('#', 1)[0].split()
        if len(words) < 2 or '=' in words[1]:
            continue  # blank, comment, or a constant (its type is a primitive)
        base = words[0].split('[', 1)[0].split('<=', 1)[0]
        if base in _PRIMITIVES:
            continue
        parts = base.split('/')
        full = ('%s/msg/%s' % (parts[0], parts[-1])) if len(parts) > 1 else (
            '%s/msg/%s' % (pkg, base))
        if full not in found:
            found.append(full)
    return found


def message_definition(name):
    """Return the complete ros2msg definition of a type ('pkg/msg/Type'), as rosbag2 stores it."""
    with open(_msg_file(name)) as f:
        top = f.read()
    parts, seen, todo = [top.rstrip('\n')], {name}, _field_types(top, name.split('/')[0])
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        with open(_msg_file(dep)) as f:
            text = f.read()
        parts.append('%s\nMSG: %s\n%s' % (_SEPARATOR, dep, text.rstrip('\n')))
        todo += _field_types(text, dep.split('/')[0])
    return '\n'.join(parts) + '\n'


MCAP_PACKAGES = 'mcap and mcap-ros2-support'


def missing_mcap():
    """Say what is missing to write and read recordings ('' when nothing): one line."""
    try:
        import mcap.writer  # noqa: F401
        import mcap_ros2.decoder  # noqa: F401
    except ImportError as e:
        return ('recording needs the Python packages %s (pip install mcap mcap-ros2-support): '
                '%s' % (MCAP_PACKAGES, e))
    return ''


class BagWriter:
    """
    One MCAP file being written: topics registered on first use.

    A message's log time is also its publish time (the time it was published, on the run's
    clock). Written in log-time order (Recorder does), the file passes
    `mcap doctor --strict-message-order` and `ros2 bag play` plays it as it happened.
    Closing writes rosbag2's own metadata record (`rosbag2`, `serialized_metadata`: the
    bag's metadata.yaml, as rosbag2_storage_mcap writes it).
    """

    def __init__(self, path, custom_data=None):
        missing = missing_mcap()
        if missing:
            raise RuntimeError(missing)
        from mcap.writer import Writer
        self.path = path
        self._file = open(path, 'wb')
        self._writer = Writer(self._file)
        self._writer.start(profile='ros2', library='mecanum_base')
        self._channels = {}     # topic -> channel id
        self._schemas = {}
        self._topics = {}       # topic -> [type, message count]
        self._sequence = 0
        self.count = 0
        self.first_ns = self.last_ns = None
        self.custom_data = dict(custom_data or {})  # into the rosbag2 metadata: str -> str

    def write(self, topic, msg_type, data, t_ns):
        """Add one serialized (CDR) message of type msg_type on topic, published at t_ns."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(msg_type)
            if schema is None:
                schema = self._schemas[msg_type] = self._writer.register_schema(
                    name=msg_type, encoding='ros2msg',
                    data=message_definition(msg_type).encode())
            channel = self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=schema,
                metadata={'offered_qos_profiles': _QOS})
            self._topics[topic] = [msg_type, 0]
        t_ns = int(t_ns)
        self.first_ns = t_ns if self.first_ns is None else min(self.first_ns, t_ns)
        self.last_ns = t_ns if self.last_ns is None else max(self.last_ns, t_ns)
        self._sequence += 1
        self._writer.add_message(channel_id=channel, log_time=t_ns, data=bytes(data),
                                 publish_time=t_ns, sequence=self._sequence)
        self._topics[topic][1] += 1
        self.count += 1

    def metadata(self):
        """Return rosbag2's metadata of the file as written so far (metadata.yaml's content)."""
        import yaml
        start = self.first_ns or 0
        duration = (self.last_ns - start) if self.last_ns is not None else 0
        name = os.path.basename(self.path)
        return {'rosbag2_bagfile_information': {
            'version': 9, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': topic, 'type': msg_type,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': yaml.safe_load(_QOS),  # no alias
                                    'type_description_hash': ''},
                 'message_count': n}
                for topic, (msg_type, n) in self._topics.items()],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': self.count}],
            'custom_data': self.custom_data, 'ros_distro': 'jazzy'}}

    def close(self):
        """Write the metadata and the summary, close the file (a second call does nothing)."""
        if self._file is not None:
            import yaml
            serialized = yaml.safe_dump(self.metadata()['rosbag2_bagfile_information'],
                                        sort_keys=False)
            self._writer.add_metadata('rosbag2', {'serialized_metadata': serialized})
            self._writer.finish()
            self._file.close()
            self._file = None


def topics(path):
    """Return the topics of a recording, {name: type}."""
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return {}
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def read(path, wanted=None):
    """
    Yield (topic, type, log time ns, message) from a recording, in log-time order.

    The messages are decoded from their schemas (attributes as in rclpy: msg.header.stamp.sec);
    wanted: the topics to read (all when None).
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=wanted, log_time_order=True):
            yield channel.topic, schema.name, message.log_time, decoded


# What a recording lost ------------------------------------------------------------------
class Sequences:
    """The publication sequence numbers of one topic, per publisher: what was lost between."""

    def __init__(self):
        self.lost = 0            # in gaps between two numbers of one publisher
        self.before_match = 0    # written before the recorder had matched the publisher
        self._by_key = {}        # key -> last number (keyed publishers)
        self._lasts = []         # the last numbers of the publishers told apart by number

    def add(self, seq, key=None):
        """Take one message's publication sequence number (and its publisher's key, if any)."""
        seq = int(seq)
        if key is not None:
            last = self._by_key.get(key)
            self._by_key[key] = seq
            self._count(last, seq)
            return
        below = [i for i, last in enumerate(self._lasts) if last < seq]
        if below:
            i = max(below, key=lambda i: self._lasts[i])
            last, self._lasts[i] = self._lasts[i], seq
        else:
            last = None
            self._lasts.append(seq)
        self._count(last, seq)

    def _count(self, last, seq):
        if last is None or seq <= last:  # a publisher new to us (or restarted)
            self.before_match += seq - 1
        else:
            self.lost += seq - last - 1

    def restart(self):
        """Forget the publishers (a new run: new processes); the counts stay."""
        self._by_key.clear()
        self._lasts.clear()


class StampGaps:
    """The stamps of a periodic topic: the periods missing between them."""

    def __init__(self):
        self._last = None
        self._intervals = []

    def add(self, stamp_ns):
        """Take one message's stamp [ns]; a stamp at or before the last is not an interval."""
        stamp_ns = int(stamp_ns)
        if self._last is not None and stamp_ns > self._last:
            self._intervals.append(stamp_ns - self._last)
        self._last = stamp_ns if self._last is None else max(self._last, stamp_ns)

    @property
    def lost(self):
        """Return the periods missing: an interval of k periods (rounded) is k - 1 of them."""
        if not self._intervals:
            return 0
        period = sorted(self._intervals)[len(self._intervals) // 2]
        return sum(max(0, round(dt / period) - 1) for dt in self._intervals)


class RunClock:
    """A run's clock as received: its time at each wall instant of reception."""

    def __init__(self):
        self._received = []   # wall ns of reception, ascending
        self._times = []      # the run's time then [ns]

    def add(self, received_ns, time_ns):
        """Take one /clock: its time, received at received_ns (wall)."""
        i = bisect.bisect_right(self._received, received_ns)
        self._received.insert(i, received_ns)
        self._times.insert(i, int(time_ns))

    def at(self, received_ns):
        """Return the run's time at received_ns: that of the last /clock by then (0: none)."""
        i = bisect.bisect_right(self._received, received_ns)
        return self._times[i - 1] if i else 0

    def forget_before(self, received_ns):
        """Drop the /clocks before the last one at or before received_ns (no longer asked)."""
        i = bisect.bisect_right(self._received, received_ns) - 1
        if i > 0:
            del self._received[:i]
            del self._times[:i]


@dataclass
class TopicCount:
    """One topic of a recording: what is in the file and what is not."""

    written: int = 0
    lost: int = 0           # sent by its publishers, not received (gaps, before matched)
    left_out: int = 0       # received before the run's clock had started: no time to log
    undiscovered: int = 0   # of lost: sent before the recorder had discovered the publisher


@dataclass
class Recording:
    """What a recording holds and lost, per topic (name -> TopicCount)."""

    path: str
    topics: dict = field(default_factory=dict)

    @property
    def count(self):
        """Return the messages in the file."""
        return sum(t.written for t in self.topics.values())

    @property
    def lost(self):
        """Return the messages lost, all topics."""
        return sum(t.lost for t in self.topics.values())

    @property
    def left_out(self):
        """Return the messages left out (before a run's clock had started), all topics."""
        return sum(t.left_out for t in self.topics.values())

    @property
    def undiscovered(self):
        """Return the lost messages sent before the recorder had discovered their publisher."""
        return sum(t.undiscovered for t in self.topics.values())

    def describe(self):
        """Word it in one line: 'recorded run.mcap (1234 messages; none lost; ...)'."""
        lost = ', '.join('%s %d' % (name, t.lost)
                         for name, t in sorted(self.topics.items()) if t.lost)
        early = (' (%d of them sent before the recorder had discovered their publisher, %d '
                 'on the way)' % (self.undiscovered, self.lost - self.undiscovered)
                 if self.undiscovered else '')
        return 'recorded %s (%d messages; %s; %d that came before a run clock had started ' \
               'left out)' % (self.path, self.count,
                              'lost %d%s: %s' % (self.lost, early, lost) if lost else
                              'none lost', self.left_out)

    def custom_data(self):
        """Return the counts as rosbag2 metadata (custom_data: str -> str)."""
        out = {'mecanum_base.lost': str(self.lost), 'mecanum_base.left_out': str(self.left_out),
               'mecanum_base.lost_undiscovered': str(self.undiscovered)}
        for name, t in self.topics.items():
            out['mecanum_base.lost.%s' % name] = str(t.lost)
            if t.left_out:
                out['mecanum_base.left_out.%s' % name] = str(t.left_out)
        return out
