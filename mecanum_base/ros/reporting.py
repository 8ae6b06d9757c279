"""
rclpy glue for what the nodes report: bad input, diagnostics, the ROS graph, the start-up line.

Parameters are declared in ros/parameters.py; executors, signals and main() are in
ros/runtime.py.
"""

from collections import Counter
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from mecanum_base.core.stamps import set_stamp
from mecanum_base.core.topic_watch import Rule, TopicWatch
from mecanum_base.io.bag import type_name
from rclpy.clock import Clock, ClockType


class BadInput:
    """
    Counts bad input by kind and logs a warning at most once per period and kind.

    kinds: those the node can see, counted from 0 (so /diagnostics shows them all from the
    start); another kind is counted from its first.
    """

    def __init__(self, logger, kinds=(), period=2.0):
        self.logger = logger
        self.period = period
        self.counts = Counter(dict.fromkeys(kinds, 0))
        self._last_log = {}

    def __call__(self, kind, message, ignored=True):
        """
        Count one bad input of this kind; warn unless warned about it recently.

        The warning is the message, `; ignored` where the input is (ignored: not where the
        message says what is done with it instead, a one-pose path `going there`), and the
        count so far.
        """
        self.counts[kind] += 1
        now = time.monotonic()
        if now - self._last_log.get(kind, -math.inf) >= self.period:
            self._last_log[kind] = now
            self.logger.warning('%s%s (%s: %d so far)' % (
                message, '; ignored' if ignored else '', kind, self.counts[kind]))

    @property
    def total(self):
        """All bad inputs seen so far."""
        return sum(self.counts.values())


def diagnostic_status(name, level, message, values):
    """Build a DiagnosticStatus with the given {key: value} pairs."""
    return DiagnosticStatus(
        level=level, name=name, message=message, hardware_id='mecanum_base',
        values=[KeyValue(key=k, value=('%.6g' % v) if isinstance(v, float) else str(v))
                for k, v in values.items()])


def sole_publisher(topic, who):
    """Rule: at most one publisher on topic (a second one is `who`)."""
    return Rule(topic, max_publishers=1, hint='is another %s running?' % who)


def cmd_vel_rule(stamped):
    """Rule: cmd_vel publishers of the one Twist type this driver takes."""
    other = 'Twist' if stamped else 'TwistStamped'
    return Rule('cmd_vel', expected_type=type_name(TwistStamped if stamped else Twist),
                hint='use_stamped_cmd_vel is %s: start the driver with use_stamped_cmd_vel:=%s '
                     'to take %s' % (str(stamped).lower(), str(not stamped).lower(), other))


class TopicWatcher:
    """
    Once a second, the publishers of the watched topics from the ROS graph, through TopicWatch.

    Logs what TopicWatch says and publishes its counts on /diagnostics as a status of its own,
    '<node>: topics' (WARN while a problem lasts). Runs on the steady clock, so it works under
    use_sim_time before any /clock. The status is stamped as the node stamps its own:
    now_ns() [ns], by default the node clock's now (a sim owning the time gives its
    simulated time, so that every status on /diagnostics is on one clock).
    """

    def __init__(self, node, rules, period=1.0, now_ns=None):
        self.node = node
        self.now_ns = now_ns or (lambda: node.get_clock().now().nanoseconds)
        rules = [Rule(r.topic, node.resolve_topic_name(r.topic), r.max_publishers,
                      r.expected_type, r.hint) for r in rules]
        self.watch = TopicWatch(rules)
        self.name = node.get_fully_qualified_name() + ': topics'
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(period, self.check, clock=self.clock)

    def check(self):
        """Read the graph, log, publish the status."""
        node = self.node
        types = {r.topic: [i.topic_type for i in node.get_publishers_info_by_topic(r.shown)]
                 for r in self.watch.rules}
        logger = node.get_logger()
        for level, text in self.watch.update(self.clock.now().nanoseconds, types):
            if level == 'warn':  # rclpy wants one severity per call site
                logger.warning(text)
            else:
                logger.info(text)
        level = DiagnosticStatus.WARN if self.watch.problems else DiagnosticStatus.OK
        msg = DiagnosticArray(status=[diagnostic_status(
            self.name, level, self.watch.message, self.watch.values)])
        set_stamp(msg.header.stamp, self.now_ns())
        self.pub.publish(msg)


_PARAMETER_SERVICES = frozenset((
    'describe_parameters', 'get_parameter_types', 'get_parameters', 'get_type_description',
    'list_parameters', 'set_parameters', 'set_parameters_atomically'))


def start_up_line(node, mode):
    """
    Word the one INFO line a node logs when it is ready: geometry, topics and mode.

    Its topics and services are read from the node itself (after it created them), with
    their namespace and remappings applied; rclpy's own (/rosout, parameters) are left out.
    """
    def v(name):
        return node.get_parameter(name).value

    def topics(endpoints):
        seen = {}
        for e in endpoints:
            if e.topic_name not in ('/rosout', '/parameter_events'):
                seen.setdefault(e.topic_name, type_name(e.msg_type).replace('/msg/', '/'))
        return ', '.join('%s (%s)' % item for item in seen.items()) or 'none'

    services = [node.resolve_service_name(s.srv_name) for s in node.services
                if s.srv_name.rsplit('/', 1)[-1] not in _PARAMETER_SERVICES]
    joints = 'joints %s; ' % ', '.join(v('wheel_joint_names')) \
        if node.has_parameter('wheel_joint_names') else ''
    return ('%s ready: wheel_radius %g m, half_track_width %g m, half_wheelbase %g m, '
            '%ssubscribes %s; publishes %s; services %s; %s, use_sim_time %s'
            % (node.get_fully_qualified_name(), v('wheel_radius'), v('half_track_width'),
               v('half_wheelbase'), joints, topics(node.subscriptions),
               topics(node.publishers), ', '.join(services) or 'none', mode,
               str(v('use_sim_time')).lower()))


def started(node, mode, rules, now_ns=None):
    """
    Call at the end of a node's __init__: the start-up INFO line, then the TopicWatcher.

    now_ns: the clock of the node's statuses (TopicWatcher), if not the node clock.
    """
    watcher = TopicWatcher(node, rules, now_ns=now_ns)
    node.get_logger().info(start_up_line(node, mode))
    return watcher
