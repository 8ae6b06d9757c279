"""
mecanum_driver: cmd_vel -> four wheel speed commands; wheel_states -> odom (and /tf).

With an IMU (imu_topic), slip seen against it (core/slip.py): on /diagnostics, in the
odometry (the gyro's heading while the base slides; covariances grown by the slip), and
the floor's traction estimated (follow/floor_estimate.py) on `traction`.
"""

import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TransformStamped, Twist, TwistStamped
from mecanum_base.core.clock_watch import ClockWatch, WATCH_PERIOD_NS
from mecanum_base.core.command import CommandPath
from mecanum_base.core.feedback import FeedbackPath, Sample
from mecanum_base.core.frames import frame_ids
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.limits import TwistLimiter
from mecanum_base.core.params import DRIVER
from mecanum_base.core.slip import ImuSample
from mecanum_base.core.stamps import set_stamp, stamp_ns
from mecanum_base.follow.floor_estimate import FloorEstimate
from mecanum_base.ros.parameters import declare_schema, plain
from mecanum_base.ros.reporting import (BadInput, cmd_vel_rule, diagnostic_status, sole_publisher,
                                        started)
from mecanum_base.ros.runtime import main_for, timer_every
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

try:  # tf2_msgs is not on PyPI: publish /tf only where it is installed
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

_AXES = ('linear.x', 'linear.y', 'angular.z')
_FLOOR = ('half_track_width', 'half_wheelbase', 'mass', 'inertia_z', 'center_of_mass')
TRACTION_STEP = 0.001  # the estimate is published again when it moved this much
EVENT_PERIOD_NS = 100_000_000  # a slip's onset and end said at once, at most this often
_NO_CLOCK = 'no_clock'  # bad input: a cmd_vel on sim time before the first /clock


class MecanumDriver(Node):
    """The base driver: thin glue around command.CommandPath and feedback.FeedbackPath."""

    def __init__(self, **kwargs):
        super().__init__('mecanum_driver', **kwargs)  # kwargs: rclpy Node's (namespace=)
        self.bad = BadInput(self.get_logger(), (CommandPath.NOT_FINITE, CommandPath.STALE,
                                                *sorted(FeedbackPath.DROPPED), 'nan_output',
                                                _NO_CLOCK))
        self.last_feedback_ns = None   # arrival of the last wheel_states, node clock [ns]
        self._wheel_msg = Float64MultiArray()
        self._sample = Sample()
        self._stamp = Time()
        self.command = self.feedback = self.watch = self.floor = None
        self.imu_topic = None          # read at start-up
        self._imu_sample = ImuSample()
        self._covariances = None       # what the odometry's covariances were grown by
        self._slipping = False         # as last said
        self._slip_peak = 0.0          # the most slip since the last status [m/s]
        self._slips_seen = 0           # slips at the last status
        self.slips = 0                 # onsets so far
        self._event_ns = None          # steady time of the last status said for an event
        self._traction_sent = None
        self.command_timer = self.deadline_timer = None
        self.wheel_pub = None
        self.p = None
        self._clock_offset_ns = 0      # the feed's clock offset last logged
        self._resets_seen = 0          # encoder_resets at the last status
        self._clock_stopped = False    # as the watchdog last found it
        self._wait_said = None         # the wait for the first /clock: None, 'info', 'warn'
        # The steady clock: the watchdog on the ROS clock, and the status, run on it.
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        # On sim time the ROS clock moves only at each /clock: the stream and the timeout are
        # polled there (CommandPath.poll), with no timer of the ROS clock (see ros/runtime.py).
        self.clock_stepped = bool(self.get_parameter('use_sim_time').value)
        self._configure(declare_schema(self, DRIVER, self._configure))
        if self.clock_stepped:  # called as each /clock moves the node clock, either way
            self._clock_steps = self.get_clock().create_jump_callback(JumpThreshold(
                min_forward=Duration(nanoseconds=1), min_backward=Duration(nanoseconds=-1)),
                post_callback=self._on_clock_step)

        stamped = self.p['use_stamped_cmd_vel']
        self.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel',
                                 self._on_cmd_vel_stamped if stamped else self._on_cmd_vel, 10)
        self.create_subscription(JointState, 'wheel_states', self._on_wheel_states, 10)
        if self.imu_topic:  # best effort: takes a sensor's (best-effort) stream and the sim's
            self.create_subscription(Imu, self.imu_topic, self._on_imu, QoSProfile(
                depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.traction_pub = self.create_publisher(Float64, 'traction', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.wheel_pub = self.create_publisher(Float64MultiArray, 'wheel_commands', 10)
        self.odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self.tf_pub = self.create_publisher(TFMessage, '/tf', 10) if TFMessage else None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, 'reset_odometry', self._on_reset_odometry)
        self.create_timer(1.0, self._publish_diagnostics, clock=self.steady)
        self.create_timer(WATCH_PERIOD_NS * 1e-9, self._on_watch, clock=self.steady)
        self.topic_watch = started(self, 'odometry %s%s' % (
            'open loop, from the commands' if self.p['open_loop'] else 'from wheel_states',
            ', slip seen from the IMU on %s' % self.resolve_topic_name(self.imu_topic)
            if self.imu_topic else ', slip from the wheels alone (no imu_topic)'), [
            cmd_vel_rule(stamped), sole_publisher('wheel_commands', 'mecanum_driver'),
            sole_publisher('wheel_states', 'mecanum_sim or wheel feedback node')])

    # Parameters ------------------------------------------------------------------------

    def _configure(self, values=None):
        """Configure paths and timers from the parameters (a set that changes none: no-op)."""
        names = self.p if values is None else values
        p = {name: plain(self.get_parameter(name).value) for name in names}
        if p == self.p:
            return
        old, self.p = self.p or {}, p
        kinematics = MecanumKinematics(
            p['wheel_radius'], p['half_track_width'], p['half_wheelbase'],
            p['wheel_radius_scale'], p['lateral_scale'], p['rotation_scale'])
        limiter = TwistLimiter(
            [p[axis + '.max_velocity'] for axis in _AXES],
            [p[axis + '.max_acceleration'] for axis in _AXES])
        period_ns = round(1e9 / p['command_rate'])
        timeout_ns = round(p['cmd_vel_timeout'] * 1e9)
        command = (kinematics, limiter, p['max_wheel_speed'], timeout_ns, period_ns)
        if self.imu_topic is None:
            self.imu_topic = p['imu_topic'].strip()
        feedback = (kinematics, p['wheel_joint_names'], round(p['feedback_timeout'] * 1e9),
                    p['max_wheel_speed'], p['wheel_position_wrap'], bool(self.imu_topic),
                    p['imu_pose'])
        floor = [p[name] for name in _FLOOR]
        if self.command is None:
            self.command = CommandPath(*command)
            self.feedback = FeedbackPath(*feedback)
            self.watch = ClockWatch(timeout_ns)
            self.floor = FloorEstimate(*floor)
        else:  # the pose, the last command and the stream's timing stay
            self.command.configure(*command)
            self.feedback.configure(*feedback)  # a new joint mapping starts a new interval
            self.watch.configure(timeout_ns)
            self.floor.configure(*floor)
        # One Odometry message, filled in place per feedback: what does not change is set here.
        odom = self._odom_msg = Odometry()
        odom.header.frame_id, odom.child_frame_id = frame_ids(p)
        self._covariances = None  # filled at the next odometry
        if TFMessage is not None:  # and one /tf message, odom -> base_link, likewise
            t = TransformStamped(child_frame_id=odom.child_frame_id)
            t.header.frame_id = odom.header.frame_id
            self._tf_msg = TFMessage(transforms=[t])
        if self.clock_stepped:
            pass  # polled at each /clock
        else:  # changed in place (timer_every: a storm of sets must not starve it)
            self.command_timer = timer_every(self, self.command_timer, period_ns,
                                             self._on_command_timer)
        if p['cmd_vel_timeout'] != old.get('cmd_vel_timeout') and not self.clock_stepped:
            self._arm_deadline()

    # Commands --------------------------------------------------------------------------

    def _on_cmd_vel(self, msg):
        self._take_command(msg, 0)

    def _on_cmd_vel_stamped(self, msg):
        stamp = msg.header.stamp
        self._take_command(msg.twist, stamp_ns(stamp))

    def _take_command(self, twist, stamp_ns):
        now = self.get_clock().now()
        now_ns = now.nanoseconds
        v = (twist.linear.x, twist.linear.y, twist.angular.z)
        if now_ns == 0 and self.clock_stepped:  # no time yet to run the command on
            self.bad(_NO_CLOCK, 'cmd_vel before the first /clock (use_sim_time true): not '
                     'taken, the wheels stay at zero until the clock runs')
            return
        reason = self.command.command(v, now_ns, stamp_ns)
        if reason is not None:
            if reason == CommandPath.STALE:
                self.bad(reason, 'cmd_vel stamped %.3f s ago, older than cmd_vel_timeout'
                         % ((now_ns - stamp_ns) * 1e-9))
            else:
                self.bad(reason, 'cmd_vel with a NaN or infinite value %r' % (v,))
            return
        self.watch.command(self.steady.now().nanoseconds)
        self._hand_on(self.command.update(now_ns))
        # The stream's next tick a period after this: commands that come at command_rate or
        # faster are the stream themselves, with no tick (and no CPU) in between.
        if self.clock_stepped:
            self.command.defer_tick(now_ns)
            return
        self.command_timer.reset()
        if self.deadline_timer is None:
            self._arm_deadline()

    def _on_clock_step(self, jump):
        self._hand_on(self.command.poll(self.get_clock().now().nanoseconds))

    def _on_command_timer(self):
        self._hand_on(self.command.tick(self.get_clock().now().nanoseconds))

    def _arm_deadline(self):
        """
        Arm a one-shot timer at the command's deadline: the timeout's zero goes out on time.

        That is whatever command_rate is. Under a steady cmd_vel stream it fires once a timeout and
        re-arms for what is left, rather than being re-created per command.
        """
        if self.deadline_timer is not None:
            self.destroy_timer(self.deadline_timer)
            self.deadline_timer = None
        deadline = self.command.deadline_ns()
        if deadline is None:
            return
        left_ns = deadline - self.get_clock().now().nanoseconds
        if left_ns <= 0:
            return  # timed out already (the stream's ticks keep sending the zeros)
        self.deadline_timer = self.create_timer(max(left_ns, 1000) * 1e-9, self._on_deadline)

    def _on_deadline(self):
        # the stream timer is not re-armed here: an event of it already queued would then
        # move its schedule on by a period (its own call comes after the re-arming)
        self._hand_on(self.command.timeout(self.get_clock().now().nanoseconds))
        self._arm_deadline()

    def _on_watch(self):
        """Watch the ROS clock (a steady timer): a stopped clock stops the wheels."""
        now_ns = self.get_clock().now().nanoseconds
        steady_ns = self.steady.now().nanoseconds
        watch, log = self.watch, self.get_logger()
        stops = watch.stops
        was_stopped, stopped = self._clock_stopped, watch.update(now_ns, steady_ns)
        self._clock_stopped = stopped
        if watch.stops != stops:  # logged once a stop
            log.error('clock stopped: the ROS clock has not moved for %.2f s of wall time '
                      '(use_sim_time %s: no /clock?); cmd_vel times out on the wall clock '
                      'until it moves' % (watch.stalled_for(steady_ns),
                                          str(self.get_parameter('use_sim_time').value).lower()))
        elif was_stopped and not stopped:
            log.info('the ROS clock moves again: the cmd_vel timeout on it')
        self._say_wait(steady_ns)
        if watch.expired(steady_ns) and self.command.moving:
            log.error('clock stopped: no cmd_vel for cmd_vel_timeout of wall time, wheels '
                      'commanded zero', throttle_duration_sec=2.0)
            self._hand_on(self.command.halt(now_ns))

    def _say_wait(self, steady_ns):
        """Log the wait for the first /clock: INFO, WARN past WAIT_WARN_NS, INFO at its end."""
        watch, log = self.watch, self.get_logger()
        if watch.waiting and self._wait_said is None:
            self._wait_started_ns = steady_ns
            log.info('waiting for the first /clock (use_sim_time true): cmd_vel is not taken '
                     'and the wheels stay at zero until it comes')
            self._wait_said = 'info'
        elif watch.wait_long(steady_ns) and self._wait_said == 'info':
            log.warning('still no /clock after %.0f s (use_sim_time true): is the simulation '
                        'running? cmd_vel is not taken, the wheels stay at zero'
                        % watch.waited_for(steady_ns))
            self._wait_said = 'warn'
        elif not watch.waiting and self._wait_said in ('info', 'warn'):
            log.info('the first /clock came after %.1f s of waiting: cmd_vel is taken'
                     % ((steady_ns - self._wait_started_ns) * 1e-9))
            self._wait_said = 'done'

    def _hand_on(self, commanded):
        """Publish a wheel command of the command path (None: nothing due); open loop: odom."""
        if commanded is None:
            return
        if self.p['open_loop']:  # the pose of the commanded twist
            self.feedback.update_open_loop(commanded.twist, commanded.t_ns)
            self._publish_odometry(set_stamp(self._stamp, commanded.t_ns))
        self._wheel_msg.data = commanded.wheels
        self.wheel_pub.publish(self._wheel_msg)

    def send_zero(self, timeout=1.0):
        """
        Publish one zero wheel command and wait (up to timeout s) until it is delivered.

        Delivered: every matched subscription acknowledged it (reliable QoS), so stopping
        does not rest on the ESCs' own watchdog.
        """
        if self.wheel_pub is None:
            return False
        self._wheel_msg.data = [0.0, 0.0, 0.0, 0.0]
        self.wheel_pub.publish(self._wheel_msg)
        return self.wheel_pub.wait_for_all_acked(Duration(seconds=timeout))

    def destroy_node(self):
        """Send the zero command, then destroy the node."""
        try:
            self.send_zero()
        except Exception as e:  # a context already gone: nothing can be sent any more
            self.get_logger().warning('no zero wheel command on exit: %s' % e)
        super().destroy_node()

    # Feedback --------------------------------------------------------------------------

    def _on_wheel_states(self, msg):
        if self.p['open_loop']:
            return
        now_ns = self.get_clock().now().nanoseconds
        stamp = msg.header.stamp
        s = self._sample
        s.stamp_ns = stamp_ns(stamp)
        s.name, s.position, s.velocity, s.effort = msg.name, msg.position, msg.velocity, \
            msg.effort
        f = self.feedback
        reason = f.update(s, now_ns)
        self.last_feedback_ns = now_ns
        if f.clock_offset_ns != self._clock_offset_ns:
            self._clock_offset_ns = f.clock_offset_ns
            if f.clock_offset_ns:
                self.get_logger().warning(
                    "wheel_states: the feed's clock is %.3f s ahead of ours (a robot "
                    "computer's clock set wrong?): its stamps followed" % (
                        f.clock_offset_ns * 1e-9))
            else:
                self.get_logger().info("wheel_states: the feed's clock is in step with ours")
        if reason is not None:
            if reason in FeedbackPath.DROPPED:
                self.bad(reason, 'wheel_states: %s' % f.detail)
                return
            self._log_fault(reason)
        if f.detector.motions:
            self._judged()
        t_ns = f.newest_ns
        stamp = self._stamp
        set_stamp(stamp, t_ns)
        self._publish_odometry(stamp)

    def _on_imu(self, msg):
        s = self._imu_sample
        s.stamp_ns = stamp_ns(msg.header.stamp)
        w, a = msg.angular_velocity, msg.linear_acceleration
        s.gyro_z, s.accel_x, s.accel_y = w.z, a.x, a.y
        f = self.feedback
        reason = f.imu(s, self.get_clock().now().nanoseconds)
        if reason is not None:
            self.bad(reason, '%s: %s' % (self.imu_topic, f.detail))
        elif f.detector.motions:
            self._judged()

    def _judged(self):
        """Take the intervals the slip detector judged: the floor estimate, the slip said."""
        detector, floor = self.feedback.detector, self.floor
        for m in detector.motions:
            floor.update(m)
            if m.onset:
                self.slips += 1
        if detector.slipping:
            self._slip_peak = max(self._slip_peak, detector.slip)
        if detector.slipping != self._slipping:
            self._slipping = detector.slipping
            if detector.slipping:
                self.get_logger().warning(
                    'slipping: %.3f m/s (%s): the odometry takes %s (slips: %d)' % (
                        detector.slip, 'the IMU and the wheels disagree' if self.imu_topic
                        else "the wheels' residual", "the IMU's motion" if self.imu_topic
                        else 'the wheels still, its covariance grown', self.slips),
                    throttle_duration_sec=2.0)
            steady_ns = self.steady.now().nanoseconds  # (an end is always said)
            if not detector.slipping or self._event_ns is None or \
                    steady_ns - self._event_ns >= EVENT_PERIOD_NS:
                self._event_ns = steady_ns
                self._publish_diagnostics(event=True)
        # on `traction` only from the IMU's: the wheels' alone is a lower bound (the most the
        # floor held before a wheel let go) that would slow a follower for nothing
        estimate = floor.estimate if self.imu_topic else None
        if estimate is not None and (self._traction_sent is None or abs(
                estimate - self._traction_sent) >= TRACTION_STEP):
            self._traction_sent = estimate
            self.traction_pub.publish(Float64(data=float(estimate)))

    def _log_fault(self, reason):
        f, log = self.feedback, self.get_logger()
        if reason == FeedbackPath.ENCODER_RESET:
            log.warning('wheel_states: an encoder restarted (ESC reboot?): re-anchored, the '
                        'pose kept (encoder_resets: %d)' % f.encoder_resets,
                        throttle_duration_sec=2.0)
        elif reason == FeedbackPath.FEEDBACK_GAP:
            log.warning('wheel_states: a gap longer than feedback_timeout (feedback_gap: %d)'
                        % f.feedback_gaps, throttle_duration_sec=2.0)
        elif reason == FeedbackPath.CLOCK_JUMP:
            log.warning('wheel_states: the clock jumped forward (stamps %s), the wheels did '
                        'not: the interval taken from the encoders (clock_jumps: %d)'
                        % ('up to t=%.3f s' % (f.newest_ns * 1e-9), f.clock_jumps),
                        throttle_duration_sec=2.0)
        elif reason == FeedbackPath.TIME_RESET:
            log.warning('wheel_states: the clock went back (a restarted simulation?): '
                        'odometry re-anchored at t=%.3f (time_resets: %d)'
                        % (f.newest_ns * 1e-9, f.time_resets), throttle_duration_sec=1.0)

    def _publish_odometry(self, stamp):
        pose, msg = self.feedback.pose, self._odom_msg
        x, y, vx, vy, wz = pose.x, pose.y, pose.vx, pose.vy, pose.wz
        qx, qy, qz, qw = pose.quaternion
        if not math.isfinite(x + y + vx + vy + wz + qz + qw):  # final guard: never a NaN
            self.bad('nan_output', 'odometry not finite: not published')
            return
        cov = self.feedback.covariance
        grown = (cov.var_xy, cov.var_yaw, cov.twist_v, cov.twist_w)
        if grown != self._covariances:  # (a list converted per message would cost)
            self._covariances = grown
            msg.pose.covariance = cov.pose_covariance(self.p['pose_covariance_diagonal'])
            msg.twist.covariance = cov.twist_covariance(self.p['twist_covariance_diagonal'])
        msg.header.stamp = stamp
        position = msg.pose.pose.position
        position.x, position.y = x, y
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = qx, qy, qz, qw
        twist = msg.twist.twist
        twist.linear.x, twist.linear.y, twist.angular.z = vx, vy, wz
        self.odom_pub.publish(msg)
        if self.tf_pub is not None and self.p['publish_tf']:
            tf = self._tf_msg
            t = tf.transforms[0]
            t.header.stamp = stamp
            translation, rotation = t.transform.translation, t.transform.rotation
            translation.x, translation.y = x, y
            rotation.x, rotation.y, rotation.z, rotation.w = qx, qy, qz, qw
            self.tf_pub.publish(tf)

    # Services and diagnostics ----------------------------------------------------------

    def _on_reset_odometry(self, request, response):
        self.feedback.reset_pose()
        response.success = True
        response.message = 'odometry pose reset to zero'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self, event=False):
        """Publish the status: each second, and at once (event) as a slip starts or ends."""
        now = self.get_clock().now()

        def age(t_ns):
            return (now.nanoseconds - t_ns) * 1e-9 if t_ns is not None else -1.0

        c, f = self.command, self.feedback
        values = {
            'command_age': age(c.last_cmd_ns),
            'feedback_age': age(self.last_feedback_ns),
            'slip_residual': float(f.slip),
            'saturation_count': c.saturations,
            'bad_input_count': self.bad.total,
            'encoder_resets': f.encoder_resets,
            'feedback_gap': f.feedback_gaps,
            'time_resets': f.time_resets,
            'wheel_commands_not_finite': c.not_finite,
            'clock_jumps': f.clock_jumps,
            'feedback_clock_offset': f.clock_offset_ns * 1e-9,
            'clock_stops': self.watch.stops,
        }
        detector, floor = f.detector, self.floor
        slipped = self.slips - self._slips_seen
        peak = max(self._slip_peak, detector.slip)
        values.update({
            'slipping': detector.slipping,
            'slip': peak,
            'slips': self.slips,
            'traction_estimate': math.nan if floor.estimate is None else float(floor.estimate),
            'traction_estimate_low': float(floor.low),
            'traction_estimate_high': float(floor.high),
        })
        if not event:  # the second's status: what slipped in it, then from the newest
            self._slips_seen = self.slips
            self._slip_peak = 0.0
        values.update(('bad_input.' + k, v) for k, v in sorted(self.bad.counts.items()))
        resets = f.encoder_resets - self._resets_seen
        if not event:
            self._resets_seen = f.encoder_resets
        stale = not self.p['open_loop'] and not (
            0.0 <= values['feedback_age'] <= self.p['feedback_timeout'])
        # what is wrong, the worst first
        warnings = [text for wrong, text in (
            (stale, 'no wheel feedback'),
            (resets, '%d encoder resets in the last second (an ESC rebooting?)' % resets),
            (f.clock_offset_ns, "wheel_states' clock %.3f s ahead of ours"
             % (f.clock_offset_ns * 1e-9)),
            (detector.slipping, 'slipping: %.3f m/s' % peak),
            (self.bad.total, '%d bad inputs ignored' % self.bad.total)) if wrong]
        level = DiagnosticStatus.WARN if warnings else DiagnosticStatus.OK
        if self._clock_stopped:
            level = DiagnosticStatus.ERROR
            warnings.insert(0, 'clock stopped: no ROS time for %.1f s of wall time, cmd_vel '
                            'times out on the wall clock' % self.watch.stalled_for(
                                self.steady.now().nanoseconds))
        if self.watch.waiting and self.clock_stepped:  # starting up: WARN only when long
            steady_ns = self.steady.now().nanoseconds
            warnings.insert(0, 'waiting for the first /clock (%.0f s)'
                            % self.watch.waited_for(steady_ns))
            if self.watch.wait_long(steady_ns):
                level = DiagnosticStatus.WARN
        if not detector.slipping and (slipped or peak):  # said, not a warning: it is over
            warnings.append('slipped %d times since the last status, up to %.3f m/s'
                            % (slipped, peak))
        message = '; '.join(warnings) or 'ok'
        msg = DiagnosticArray()
        msg.header.stamp = now.to_msg()
        msg.status = [diagnostic_status(self.get_fully_qualified_name(), level, message, values)]
        self.diag_pub.publish(msg)


main = main_for(MecanumDriver)

if __name__ == '__main__':
    main()
