"""
mecanum_calibrate: fit the driver's calibrated kinematics from a run, live or from a bag.

Live (the driver running): drives cmd_vel through straight, sideways, rotation and square
segments, records wheel_states and the reference pose (`--reference TOPIC`, nav_msgs/Odometry
or geometry_msgs/PoseStamped, the type read from the graph), fits
(mecanum_base.calibration), prints the odometry error per segment before and after and
writes `--output FILE.yaml` for the driver. Offline: `--bag FILE.mcap`, the same fit from a
recording, without ROS. Frames: ROS (REP 103/105); the reference is base_link's pose in
any fixed frame. A run that cannot support the fit: an error, exit code 1, no file.
"""

import argparse
import math
import sys
import time

from . import calibration
from .calibration import CalibrationError
from .kinematics import MecanumKinematics
from .odometry import yaw_of_quaternion
from .params import BY_NAME, refusal, validate

ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
# The parameters the fit needs from the driver's parameter files.
GEOMETRY = ('wheel_radius', 'half_track_width', 'half_wheelbase', 'wheel_joint_names',
            'wheel_radius_scale', 'lateral_scale', 'rotation_scale')


def routine(speed, turn_speed, size, angle, pause=1.0):
    """
    Make the live routine: [(segment, seconds, (vx, vy, wz))], ROS frame, pauses named 'stop'.

    Straight out and back, sideways left and right, a rotation each way, then a square.
    """
    d, t = size / speed, angle / turn_speed
    moves = [('straight', d, (speed, 0.0, 0.0)), ('straight', d, (-speed, 0.0, 0.0)),
             ('sideways', d, (0.0, speed, 0.0)), ('sideways', d, (0.0, -speed, 0.0)),
             ('rotation', t, (0.0, 0.0, turn_speed)), ('rotation', t, (0.0, 0.0, -turn_speed)),
             ('square', d, (speed, 0.0, 0.0)), ('square', d, (0.0, speed, 0.0)),
             ('square', d, (-speed, 0.0, 0.0)), ('square', d, (0.0, -speed, 0.0))]
    out = [('stop', pause, (0.0, 0.0, 0.0))]
    for move in moves:
        out += [move, ('stop', pause, (0.0, 0.0, 0.0))]
    return out


def load_geometry(files):
    """Load the driver's geometry and factors: schema defaults, then each YAML file's values."""
    values = {name: BY_NAME[name].default for name in GEOMETRY}
    for path in files:
        import yaml
        try:
            with open(path) as f:
                doc = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError) as e:
            raise CalibrationError('cannot read the parameter file %s: %s' % (path, e))
        for section in doc.values() if isinstance(doc, dict) else ():
            params = section.get('ros__parameters', {}) if isinstance(section, dict) else {}
            values.update((k, v) for k, v in params.items() if k in values)
    refused = validate(values)
    if refused:
        raise CalibrationError('; '.join(
            refusal(k, values[k], why) for k, why in refused.items()))
    return values


def kinematics_of(geometry, fit=None):
    """Make the MecanumKinematics of the geometry, with a fit's factors or the geometry's own."""
    g = geometry
    factors = (g['wheel_radius_scale'], g['lateral_scale'], g['rotation_scale']) if fit is None \
        else (fit.wheel_radius_scale, fit.lateral_scale, fit.rotation_scale)
    return MecanumKinematics(g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                             *factors)


def stamp_ns(stamp):
    """builtin_interfaces/Time -> integer ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def reference_pose(msg_type, msg):
    """(x, y, yaw) of a reference message: nav_msgs/Odometry or geometry_msgs/PoseStamped."""
    pose = msg.pose.pose if msg_type == ODOMETRY else msg.pose
    q = pose.orientation
    return pose.position.x, pose.position.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)


class Samples:
    """The run as it comes in: wheel angles and reference poses, stamped (ns)."""

    def __init__(self, joint_names):
        self.joint_names = list(joint_names)
        self.wheel_t, self.wheel_q, self.ref_t, self.ref = [], [], [], []
        self.commands = []  # (stamp ns on the wheels' timeline, twist)

    def add_wheels(self, msg, fallback_ns):
        """Take a JointState; an unstamped one is stamped fallback_ns."""
        q = calibration.wheel_positions(msg.name, msg.position, self.joint_names)
        t = stamp_ns(msg.header.stamp) or fallback_ns
        self.wheel_t.append(t)
        self.wheel_q.append(q)
        return t

    def add_reference(self, msg_type, msg, fallback_ns):
        """Take a reference message; an unstamped one is stamped fallback_ns."""
        self.ref_t.append(stamp_ns(msg.header.stamp) or fallback_ns)
        self.ref.append(reference_pose(msg_type, msg))

    def run(self, window):
        """Make the calibration.Run of what came (refused as the fit would refuse it)."""
        return calibration.Run(self.wheel_t, self.wheel_q, self.ref_t, self.ref, window)


def fit_and_report(samples, geometry, opts, segments, source):
    """Fit, print the table and the factors, write the file. Returns the exit code."""
    run = samples.run(opts.window)
    g = geometry
    start = list(g['wheel_radius_scale']) + [g['lateral_scale'], g['rotation_scale']]
    fit = calibration.fit(run, g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                          start)
    before = calibration.segment_errors(run, kinematics_of(g), segments)
    after = calibration.segment_errors(run, kinematics_of(g, fit), segments)
    print('odometry error per segment (odometry against the reference, each segment on its '
          'own):')
    print(calibration.error_table(before, after))
    print('fit: %d windows (%d gaps in the wheel data left out), residual rms %.3f mm before, '
          '%.3f mm after, %d iterations' % (fit.windows, run.gaps, fit.rms_before * 1e3,
                                            fit.rms_after * 1e3, fit.iterations))
    print('wheel_radius_scale: [%s]  lateral_scale: %.6f  rotation_scale: %.6f' % (
        ', '.join('%.6f' % s for s in fit.wheel_radius_scale), fit.lateral_scale,
        fit.rotation_scale))
    if opts.output:
        with open(opts.output, 'w') as f:
            f.write(calibration.parameter_file(fit, source))
        print('wrote %s: load it after the main file (--params-file mecanum_base.yaml '
              '--params-file %s)' % (opts.output, opts.output))
    return 0


# Offline -----------------------------------------------------------------------------


def _find_topic(available, name, what):
    """Find the recorded topic that is `name` or ends in /name; None if none."""
    if name in available:
        return name
    matches = [t for t in available if t.endswith('/' + name.lstrip('/'))]
    if len(matches) > 1:
        raise CalibrationError('%s: several topics match %r in the bag: %s (give the full '
                               'name)' % (what, name, sorted(matches)))
    return matches[0] if matches else None


def offline(opts, geometry):
    """Fit from a recording (--bag). Returns the exit code."""
    from . import bag
    try:
        available = bag.topics(opts.bag)
    except Exception as e:  # noqa: B902 (the mcap reader raises many kinds on a bad file)
        raise CalibrationError('cannot read %s as an MCAP recording: %s' % (opts.bag, e))
    wheels = _find_topic(available, opts.wheel_states, 'wheel_states')
    if wheels is None:
        raise CalibrationError('no %s topic in %s (it holds %s)' % (
            opts.wheel_states, opts.bag, sorted(available) or 'no topics'))
    reference = _find_topic(available, opts.reference, 'reference')
    if reference is None:
        raise CalibrationError('no reference: no %s topic in %s (it holds %s)' % (
            opts.reference, opts.bag, sorted(available)))
    ref_type = available[reference]
    if ref_type not in (ODOMETRY, POSE_STAMPED):
        raise CalibrationError('reference %s is a %s, not a %s or %s' % (
            reference, ref_type, ODOMETRY, POSE_STAMPED))
    cmd = _find_topic(available, opts.cmd_vel, 'cmd_vel')
    samples = Samples(geometry['wheel_joint_names'])
    last_wheels = None
    for topic, _, log_ns, msg in bag.read(opts.bag, [t for t in (wheels, reference, cmd) if t]):
        if topic == wheels:
            last_wheels = samples.add_wheels(msg, log_ns)
        elif topic == reference:
            samples.add_reference(ref_type, msg, log_ns)
        else:
            twist = msg.twist if hasattr(msg, 'twist') else msg
            samples.commands.append((last_wheels if last_wheels is not None else log_ns, (
                twist.linear.x, twist.linear.y, twist.angular.z)))
    run = samples.run(opts.window)  # refusals first, before segments are made of it
    end = int(run.t_ns[-1])
    if samples.commands:
        segments = calibration.segments_from_commands(
            [t for t, _ in samples.commands], [v for _, v in samples.commands], end)
    else:  # no commands recorded: the table in 5 s pieces
        step = 5_000_000_000
        segments = [('%.0f s' % ((t - run.t_ns[0]) * 1e-9), t, t + step)
                    for t in range(int(run.t_ns[0]), end, step)]
    return fit_and_report(samples, geometry, opts, segments, opts.bag)


# Live --------------------------------------------------------------------------------


def live(opts, geometry, ros_args):
    """Drive the routine with the driver running, then fit. Returns the exit code."""
    if not opts.yes:
        if not sys.stdin.isatty():
            raise CalibrationError('not on a terminal: pass --yes to let the calibration '
                                   'drive the robot')
        answer = input('mecanum_calibrate drives the robot about %.2f m around its start and '
                       'turns it %.0f degrees each way. Clear the area. Go? [y/N] ' % (
                           opts.size, math.degrees(opts.angle)))
        if answer.strip().lower() not in ('y', 'yes'):
            print('not moving the robot')
            return 0
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future
    from .ros_runtime import spin
    try:
        rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:  # noqa: B902 (rcl's parse errors come as RCLError, not exported)
        raise CalibrationError('cannot start ROS with %s: %s' % (ros_args[1:], e))
    node = None
    try:
        node = _live_node_class()(opts, geometry)
        done = Future()
        node.done = done
        spin(node, done)
        node.stop_robot()
        if node.error is not None:
            raise CalibrationError(node.error)
        if node.state != 'finished':
            print('interrupted: robot stopped, nothing written')
            return 0
        if node.recorder is not None:
            print('recorded %s (%d messages)' % (opts.record, node.recorder.count))
            node.recorder.close()
        return fit_and_report(node.samples, geometry, opts, node.segments(), 'a live run')
    finally:
        if node is not None:
            if node.recorder is not None:
                node.recorder.close()
            node.destroy_node()
        rclpy.try_shutdown()


def _live_node_class():
    """Make the live calibrator node class (rclpy imported only when it is needed)."""
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from . import bag

    class Calibrator(Node):
        """Drive the routine on cmd_vel; collect wheel_states and the reference."""

        def __init__(self, opts, geometry):
            super().__init__('mecanum_calibrate')
            self.opts = opts
            self.samples = Samples(geometry['wheel_joint_names'])
            self.steps = routine(opts.speed, opts.turn_speed, opts.size, opts.angle)
            self.state, self.error, self.done = 'waiting', None, None
            self.reference = self.resolve_topic_name(opts.reference)
            self.ref_type = None
            self.started = time.monotonic()  # the wait is in wall seconds, whatever the clock
            self.step_start = None
            self.boundaries = []     # (stamp ns on the wheels' timeline, step index)
            self.last_wheel_ns = None
            self.recorder = bag.BagWriter(opts.record) if opts.record else None
            self.cmd_pub = self.create_publisher(Twist, opts.cmd_vel, 10)
            self.create_subscription(JointState, opts.wheel_states, self._on_wheels,
                                     QoSProfile(depth=1000))
            # Ticks on the wall's steady clock: they run before a sim's /clock has come (the
            # wait for the graph times out) and at any real-time factor; the routine's
            # segments are timed on the node's clock (sim time with use_sim_time).
            self.timer = self.create_timer(0.02, self._tick,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

        def _fail(self, text):
            self.error = text
            self._finish('failed')

        def _finish(self, state):
            self.state = state
            if self.done is not None and not self.done.done():
                self.done.set_result(state)

        def _now_ns(self):
            return self.get_clock().now().nanoseconds

        def _on_wheels(self, msg):
            try:
                self.last_wheel_ns = self.samples.add_wheels(msg, self._now_ns())
            except CalibrationError as e:
                self._fail(str(e))
                return
            if self.recorder is not None:
                self.recorder.write_ros(self.resolve_topic_name(self.opts.wheel_states), msg,
                                        self.last_wheel_ns)

        def _on_reference(self, msg):
            self.samples.add_reference(self.ref_type, msg, self._now_ns())
            if self.recorder is not None:
                self.recorder.write_ros(self.reference, msg, self.samples.ref_t[-1])

        def _publish(self, twist):
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.angular.z = twist
            self.cmd_pub.publish(msg)
            if self.recorder is not None and self.last_wheel_ns is not None:
                self.recorder.write_ros(self.resolve_topic_name(self.opts.cmd_vel), msg,
                                        self.last_wheel_ns)

        def stop_robot(self):
            """Zero cmd_vel (a few times: one message can be lost)."""
            for _ in range(3):
                self._publish((0.0, 0.0, 0.0))

        def _tick(self):
            if self.state == 'waiting':
                self._wait_for_graph()
            elif self.state == 'driving':
                self._drive()

        def _wait_for_graph(self):
            waited = time.monotonic() - self.started
            if self.ref_type is None:
                types = dict(self.get_topic_names_and_types()).get(self.reference, [])
                known = [t for t in types if t in (ODOMETRY, POSE_STAMPED)]
                if types and not known:
                    return self._fail('reference %s is a %s, not a %s or %s' % (
                        self.reference, types, ODOMETRY, POSE_STAMPED))
                if known:
                    self.ref_type = known[0]
                    self.create_subscription(
                        Odometry if self.ref_type == ODOMETRY else PoseStamped,
                        self.opts.reference, self._on_reference, QoSProfile(depth=1000))
            ready = (self.ref_type is not None and self.samples.ref_t and self.samples.wheel_t
                     and self.cmd_pub.get_subscription_count() > 0
                     and self._now_ns() > 0)  # with use_sim_time: once /clock has come
            if ready:
                self.get_logger().info('driving the routine (%d segments, %.0f s)' % (
                    len(self.steps), sum(s[1] for s in self.steps)))
                self.state = 'driving'
                self._drive()
            elif waited > self.opts.wait:
                missing = [what for what, ok in (
                    ('a publisher of the reference %s' % self.reference, self.ref_type),
                    ('reference messages', self.samples.ref_t),
                    ('wheel_states with positions', self.samples.wheel_t),
                    ('a driver subscribed to cmd_vel', self.cmd_pub.get_subscription_count()),
                ) if not ok]
                self._fail('no reference: waited %.0f s for %s' % (waited, ', '.join(missing))
                           if self.ref_type is None or not self.samples.ref_t else
                           'waited %.0f s for %s' % (waited, ', '.join(missing)))

        def _drive(self):
            now = self._now_ns()
            if self.step_start is None:
                self.step_start, self.step = now, 0
                self.boundaries.append((self.last_wheel_ns, 0))
            while (now - self.step_start) * 1e-9 >= self.steps[self.step][1]:
                self.step_start += int(self.steps[self.step][1] * 1e9)
                self.step += 1
                self.boundaries.append((self.last_wheel_ns, self.step))
                if self.step == len(self.steps):
                    self._publish((0.0, 0.0, 0.0))
                    return self._finish('finished')
            self._publish(self.steps[self.step][2])

        def segments(self):
            """List the routine's moves as (name, start ns, end ns) on the wheels' timeline."""
            out = []
            for (start, i), (end, _) in zip(self.boundaries[:-1], self.boundaries[1:]):
                if self.steps[i][0] != 'stop':
                    out.append((self.steps[i][0], start, end))
            return out

    return Calibrator


def parse(argv):
    """Split off the ROS arguments and parse the rest: (options, ROS arguments)."""
    ros_args = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], ['mecanum_calibrate'] + argv[i:]
    ap = argparse.ArgumentParser(
        prog='mecanum_calibrate',
        description="Fit the driver's wheel_radius_scale, lateral_scale and rotation_scale "
                    'from a run: live (the driver running; drives the robot) or from a '
                    'rosbag2 MCAP recording (--bag). See docs/calibration.md.')
    ap.add_argument('--bag', metavar='FILE.mcap', help='fit from this recording (no ROS)')
    ap.add_argument('--reference', default='ground_truth', metavar='TOPIC',
                    help='reference pose: nav_msgs/Odometry or geometry_msgs/PoseStamped '
                         '(default ground_truth)')
    ap.add_argument('--wheel-states', default='wheel_states', metavar='TOPIC')
    ap.add_argument('--cmd-vel', default='cmd_vel', metavar='TOPIC')
    ap.add_argument('--output', metavar='FILE.yaml', help="write the driver's parameters")
    ap.add_argument('--params-file', action='append', default=[], metavar='FILE.yaml',
                    help="the driver's parameter file(s), for its geometry and joint names "
                         '(default: the package defaults)')
    ap.add_argument('--speed', type=float, default=0.15, help='live: m/s (default 0.15)')
    ap.add_argument('--turn-speed', type=float, default=0.5,
                    help='live: rad/s (default 0.5)')
    ap.add_argument('--size', type=float, default=0.4,
                    help='live: length of each straight, sideways and square side, m '
                         '(default 0.4)')
    ap.add_argument('--angle', type=float, default=2 * math.pi,
                    help='live: rotation each way, rad (default one turn)')
    ap.add_argument('--window', type=float, default=0.5, help='fit window, s (default 0.5)')
    ap.add_argument('--wait', type=float, default=20.0,
                    help='live: seconds to wait for the driver and the reference')
    ap.add_argument('--record', metavar='FILE.mcap',
                    help='live: record what the calibration used (refit with --bag)')
    ap.add_argument('--yes', action='store_true', help='live: do not ask before moving')
    opts = ap.parse_args(argv)
    for name in ('speed', 'turn_speed', 'size', 'angle', 'window', 'wait'):
        value = getattr(opts, name)
        if not (math.isfinite(value) and value > 0):
            ap.error('--%s must be > 0' % name.replace('_', '-'))
    return opts, ros_args


def main(args=None):
    """Console script: returns the exit code (0 done or interrupted, 1 refused)."""
    opts, ros_args = parse(list(sys.argv[1:] if args is None else args))
    try:
        if opts.record or opts.bag:
            from .bag import missing_mcap
            if missing_mcap():
                raise CalibrationError('--%s: %s' % ('record' if opts.record else 'bag',
                                                     missing_mcap()))
        geometry = load_geometry(opts.params_file)
        if opts.bag:
            return offline(opts, geometry)
        return live(opts, geometry, ros_args)
    except CalibrationError as e:
        print('mecanum_calibrate: error: %s; no file written' % e, file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0


if __name__ == '__main__':
    sys.exit(main())
