"""
mecanum_calibrate, live: drive the routine with the driver running, then fit.

The geometry and the joint names are the running driver's (its parameter service: the node
that takes cmd_vel, or --driver), the parameter files only overriding them, so a calibration
never starts from another geometry than the one the driver integrates. The routine is
calibration/routine.py's Routine, given the node clock's time; the wait for the graph counts the
steady clock's. Frames: ROS (REP 103/105).
"""

from geometry_msgs.msg import Twist
from mecanum_base.calibration.fit import CalibrationError
from mecanum_base.calibration.report import describe, GEOMETRY, geometry_of, Samples
from mecanum_base.calibration.routine import Routine, routine
from mecanum_base.core.stamps import NS_PER_S
from mecanum_base.io.messages import ODOMETRY, POSE_STAMPED, reference_pose
from mecanum_base.nodes.calibrate import load_overrides
from mecanum_base.ros.graph import pose_source, POSE_TYPES
from mecanum_base.ros.recorder import Recorder
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState


class Calibrator(Node):
    """Drive the routine on cmd_vel; collect wheel_states and the reference."""

    def __init__(self, opts, files, done):
        super().__init__('mecanum_calibrate')
        self.opts, self.files, self.done = opts, files, done
        self.geometry = self.samples = None   # from the driver, once it answered
        self.routine = Routine(routine(opts.speed, opts.turn_speed, opts.size, opts.angle))
        self.state, self.error = 'waiting', None
        self.reference = self.resolve_topic_name(opts.reference)
        self.ref_type = None
        self.driver = None                      # its full name, once found
        self._asks = {}                         # node name -> [GetParameters client, future]
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.started_ns = self.steady.now().nanoseconds  # the wait is in wall time
        self.last_wheel_ns = None
        self.recorder = Recorder(opts.record) if opts.record else None
        self.cmd_pub = self.create_publisher(Twist, opts.cmd_vel, 10)
        self.create_subscription(JointState, opts.wheel_states, self._on_wheels,
                                 QoSProfile(depth=1000))
        # Ticks on the steady clock: they run before a sim's /clock has come (the wait for
        # the graph times out) and at any real-time factor; the routine is timed on the
        # node's clock (sim time with use_sim_time).
        self.timer = self.create_timer(0.02, self._tick, clock=self.steady)

    def _fail(self, text):
        self.error = text
        self._finish('failed')

    def _finish(self, state):
        self.state = state
        if not self.done.done():
            self.done.set_result(state)

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _record(self, topic, msg, periodic=False):
        if self.recorder is not None:  # a periodic topic's lost messages: gaps in its stamps
            self.recorder.write_ros(topic, msg, self._now_ns(), periodic)

    def _on_wheels(self, msg):
        if self.samples is None:
            return  # the joint names come with the driver's parameters
        try:
            self.last_wheel_ns = self.samples.add_wheels(msg, self._now_ns())
        except CalibrationError as e:
            self._fail(str(e))
            return
        self._record(self.resolve_topic_name(self.opts.wheel_states), msg, True)

    def _on_reference(self, msg):
        if self.samples is None:
            return
        self.samples.add_reference(msg.header.stamp, reference_pose(self.ref_type, msg),
                                   self._now_ns())
        self._record(self.reference, msg, True)

    def _publish(self, twist):
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = twist
        self.cmd_pub.publish(msg)
        if self.last_wheel_ns is not None:
            self._record(self.resolve_topic_name(self.opts.cmd_vel), msg)

    def stop_robot(self):
        """Zero cmd_vel (a few times: one message can be lost)."""
        for _ in range(3):
            self._publish((0.0, 0.0, 0.0))

    def _tick(self):
        if self.state == 'waiting':
            self._wait_for_graph()
        elif self.state == 'driving':
            self._drive()

    def _candidates(self):
        """List the nodes that may be the driver: --driver, else those that take our cmd_vel."""
        if self.opts.driver_given:
            return [self.resolve_topic_name(self.opts.driver)]  # a node name resolves alike
        me = self.get_fully_qualified_name()
        return sorted({(i.node_namespace.rstrip('/') + '/' + i.node_name) for i in
                       self.get_subscriptions_info_by_topic(
                           self.resolve_topic_name(self.opts.cmd_vel))
                       if '_UNKNOWN_' not in i.node_name} - {me})  # not yet discovered

    def _ask_driver(self):
        """
        Ask the candidates for the driver's parameters; take the one driver's once it answered.

        A driver is the node that has them all (a tool listening on cmd_vel has none); the
        first to answer is taken, unless another driver has answered too.
        """
        for name in self._candidates():
            if name not in self._asks:
                self._asks[name] = [self.create_client(GetParameters, name + '/get_parameters'),
                                    None, 0]
        answers = {}
        now = self.steady.now().nanoseconds
        for name, ask in self._asks.items():
            client, future, sent = ask
            if future is not None and not future.done() and now - sent > 2 * NS_PER_S:
                # a request sent before the service matched our client is never answered
                client.remove_pending_request(future)
                future = None
            if future is None and client.service_is_ready():
                future = client.call_async(GetParameters.Request(names=GEOMETRY))
                ask[1:] = [future, now]
            if future is not None and future.done() and future.result() is not None:
                # a node without one of them answers with no values at all, or NOT_SET ones
                got = future.result().values
                values = {n: parameter_value_to_python(v) for n, v in zip(GEOMETRY, got)}
                if len(got) == len(GEOMETRY) and all(v is not None for v in values.values()):
                    answers[name] = values
        if len(answers) > 1:
            return self._fail('several drivers take %s: %s (name one with --driver)' % (
                self.resolve_topic_name(self.opts.cmd_vel), ', '.join(sorted(answers))))
        if not answers:
            return
        (self.driver, values), = answers.items()
        files = load_overrides(self.files, self.driver)
        try:
            self.geometry = geometry_of(values, files)
        except CalibrationError as e:
            return self._fail('the geometry of %s: %s' % (self.driver, e))
        self.samples = Samples(self.geometry['wheel_joint_names'])
        self.get_logger().info('geometry of %s%s: %s' % (
            self.driver, ' (overridden by %s: %s)' % (', '.join(self.files), ', '.join(
                sorted(files))) if files else '', describe(self.geometry)))

    def _wait_for_graph(self):
        waited = (self.steady.now().nanoseconds - self.started_ns) / NS_PER_S
        if self.ref_type is None:
            found, types = pose_source(self, self.reference)
            if types and not found:
                return self._fail('reference %s is a %s, not a %s or %s' % (
                    self.reference, types, ODOMETRY, POSE_STAMPED))
            if found:
                self.ref_type = found
                self.create_subscription(POSE_TYPES[found], self.opts.reference,
                                         self._on_reference, QoSProfile(depth=1000))
        if self.geometry is None and self.cmd_pub.get_subscription_count() > 0:
            self._ask_driver()
            if self.state != 'waiting':
                return
        s = self.samples
        ready = (self.ref_type is not None and s is not None and s.ref_t and s.wheel_t
                 and self._now_ns() > 0)  # with use_sim_time: once /clock has come
        if ready:
            self.get_logger().info('driving the routine (%d segments, %.0f s)' % (
                len(self.routine.steps), self.routine.seconds))
            self.state = 'driving'
            self._drive()
        elif waited > self.opts.wait:
            missing = [what for what, ok in (
                ('a publisher of the reference %s' % self.reference, self.ref_type),
                ('reference messages', s is not None and s.ref_t),
                ('wheel_states with positions', s is not None and s.wheel_t),
                ('a driver subscribed to cmd_vel', self.cmd_pub.get_subscription_count()),
                ('the parameters of %s' % (self.driver or 'the driver'),
                 self.geometry is not None),
            ) if not ok]
            self._fail('no reference: waited %.0f s for %s' % (waited, ', '.join(missing))
                       if self.ref_type is None or s is None or not s.ref_t else
                       'waited %.0f s for %s' % (waited, ', '.join(missing)))

    def _drive(self):
        twist = self.routine.twist(self._now_ns(), self.last_wheel_ns)
        if twist is None:
            self._publish((0.0, 0.0, 0.0))
            return self._finish('finished')
        self._publish(twist)


def live(opts, files, ros_args):
    """Drive the routine with the driver running, then fit. Returns the exit code."""
    from mecanum_base.calibration.report import fit_and_report
    from mecanum_base.ros.runtime import spin
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future
    try:
        rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:  # noqa: B902 (rcl's parse errors come as RCLError, not exported)
        raise CalibrationError('cannot start ROS with %s: %s' % (ros_args[1:], e))
    node = None
    try:
        node = Calibrator(opts, files, Future())
        spin(node, node.done)
        node.stop_robot()
        if node.error is not None:
            raise CalibrationError(node.error)
        if node.state != 'finished':
            print('interrupted: robot stopped, nothing written')
            return 0
        if node.recorder is not None:
            print(node.recorder.close().describe())
        return fit_and_report(node.samples, node.geometry, opts, node.routine.segments(),
                              'a live run of %s' % node.driver)
    finally:
        if node is not None:
            if node.recorder is not None:
                node.recorder.close()
            node.destroy_node()
        rclpy.try_shutdown()
