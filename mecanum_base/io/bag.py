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
"""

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
