"""
mecanum_follow: a nav_msgs/Path in, cmd_vel out, timed as fast as the base and the floor allow.

Thin glue around the follow package (follower.Follower: the path, its timing, the tracking
law and the result). Frames: the path's poses and the pose source in one fixed frame;
cmd_vel in base_link (REP 103/105). A traction_coefficient set at run time re-times the
rest of the path being followed (Follower.set_traction); so does, with adapt_traction, the
driver's estimate of the floor on `traction` (floor_estimate.TractionLimit: the lower of
the two, a worse floor at once, a better one slowly).
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import FOLLOW
from mecanum_base.core.stamps import set_stamp, stamp_ns
from mecanum_base.follow import state as st
from mecanum_base.follow.floor_estimate import TractionLimit
from mecanum_base.follow.follower import Follower, Pose, Settings
from mecanum_base.follow.path import clean, PathError
from mecanum_base.follow.timing import BOUNDS, Bounds
from mecanum_base.follow.traction import Traction
from mecanum_base.io.messages import ODOMETRY, POSE_STAMPED, reference_pose
from mecanum_base.ros.graph import pose_source, POSE_TYPES
from mecanum_base.ros.parameters import declare_schema
from mecanum_base.ros.reporting import BadInput, diagnostic_status, sole_publisher, started
from mecanum_base.ros.runtime import main_for, timer_every
from nav_msgs.msg import Path
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64

_AXES = ('linear.x', 'linear.y', 'angular.z')
# Every kind of bad input, all counted in /diagnostics from the start (0 until one comes).
KINDS = ('not_finite', 'frame_mismatch', 'no_pose', 'repeated_poses', 'stamps_not_increasing',
         'yaw_jump', 'single_pose', 'degenerate_path', 'pose_type', 'nan_pose', 'nan_output',
         'nan_traction')
_LEVELS = {st.OK: DiagnosticStatus.OK, st.WARN: DiagnosticStatus.WARN,
           st.ERROR: DiagnosticStatus.ERROR}
_ZEROS_AFTER_STOP = 3   # zero commands sent when the follower stops moving the base
_TRAJECTORY_POINTS = 2000  # at most this many poses on `trajectory`


def _frame(name):
    return name.lstrip('/')


class MecanumFollow(Node):
    """The path follower: path and pose in, cmd_vel, trajectory, reference and status out."""

    def __init__(self, **kwargs):
        super().__init__('mecanum_follow', **kwargs)
        self.bad = BadInput(self.get_logger())
        self.follower = None
        self.limit = None          # floor_estimate.TractionLimit: the mu timed with
        self.timer = None
        self.pose = None           # follower.Pose of the latest pose, stamped on arrival
        self.pose_frame = None
        self.pose_type = None
        self.zeros_left = 0
        self.last = None           # the last follower.Command
        self.level_seen = st.OK    # the worst level since the last status
        self.cross_max = 0.0
        self.p = declare_schema(self, FOLLOW, self._configure)
        self._configure()
        stamped = self.p['use_stamped_cmd_vel']
        self.cmd_type = TwistStamped if stamped else Twist
        self.cmd_pub = self.create_publisher(self.cmd_type, 'cmd_vel', 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.trajectory_pub = self.create_publisher(Path, 'trajectory', latched)
        self.reference_pub = self.create_publisher(PoseStamped, 'reference', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Path, 'path', self._on_path, 10)
        self.create_subscription(Float64, 'traction', self._on_traction, latched)
        self.pose_topic = self.resolve_topic_name(self.p['pose_topic'])
        # The pose source's type from the graph, on the steady clock (before any /clock).
        self.graph_timer = self.create_timer(0.2, self._find_pose_source,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self._publish_diagnostics)
        self.topic_watch = started(self, 'pose from %s, traction mu %g x margin %g' % (
            self.pose_topic, self.p['traction_coefficient'], self.p['traction_margin']),
            [sole_publisher('cmd_vel', 'node commanding cmd_vel (teleop, a second follower)')])

    # Parameters ------------------------------------------------------------------------

    def _configure(self):
        p = self.p = {name: self.get_parameter(name).value for name in self.p}
        kinematics = MecanumKinematics(p['wheel_radius'], p['half_track_width'],
                                       p['half_wheelbase'])
        traction = Traction(p['half_track_width'], p['half_wheelbase'], p['mass'],
                            p['inertia_z'], p['center_of_mass'], p['traction_coefficient'],
                            p['traction_margin'])
        bounds = Bounds(kinematics, p['max_wheel_speed'],
                        tuple(p[a + '.max_velocity'] for a in _AXES),
                        tuple(p[a + '.max_acceleration'] for a in _AXES), traction)
        settings = Settings(
            position_gain=p['position_gain'], yaw_gain=p['yaw_gain'],
            goal_tolerance=tuple(p['goal_tolerance']), pose_timeout=p['pose_timeout'],
            smoothing=p['reference_smoothing'], latency=p['command_latency'],
            max_cross_track_error=p['max_cross_track_error'],
            progress_timeout=p['progress_timeout'], corner_tolerance=p['corner_tolerance'],
            resolution=p['path_resolution'])
        if self.follower is None:
            self.follower = Follower(settings, bounds)
            self.limit = TractionLimit(traction.mu, p['adapt_traction'])
            if self.limit.used != traction.mu:
                self.follower.set_traction(self.limit.used, None, 0)
        else:  # the path being followed carries on; new paths are timed with the new bounds
            self.follower.configure(settings, bounds)
            self.limit.configure(traction.mu, p['adapt_traction'])
            if self.follower.set_traction(self.limit.used, self.pose,
                                          self.get_clock().now().nanoseconds):
                self.get_logger().info('traction_coefficient %g%s: the rest of the path '
                                       're-timed with mu %g' % (
                                           traction.mu, ', adapt_traction %s' % str(
                                               self.limit.adapt).lower(), self.limit.used))
        self.timer = timer_every(self, self.timer, round(1e9 / p['command_rate']), self._tick)

    # The pose source -------------------------------------------------------------------

    def _find_pose_source(self):
        found, types = pose_source(self, self.pose_topic)
        if found:
            self.pose_type = found
            self.create_subscription(POSE_TYPES[found], self.p['pose_topic'], self._on_pose, 10)
            self.destroy_timer(self.graph_timer)
            self.get_logger().info('pose source %s (%s)' % (self.pose_topic, self.pose_type))
        elif types:
            self.bad('pose_type', 'pose source %s is a %s, not a %s or %s: waiting for one'
                     % (self.pose_topic, ', '.join(types), ODOMETRY, POSE_STAMPED))

    def _on_pose(self, msg):
        x, y, yaw = reference_pose(self.pose_type, msg)
        if not all(map(math.isfinite, (x, y, yaw))):
            self.bad('nan_pose', 'pose on %s not finite' % self.pose_topic)
            return
        self.pose_frame = _frame(msg.header.frame_id)
        measured = stamp_ns(msg.header.stamp) or None
        if self.pose_type == ODOMETRY:  # its twist (base_link) predicts it to now
            t = msg.twist.twist
            v = (t.linear.x, t.linear.y, t.angular.z)
            if not all(map(math.isfinite, v)):
                v = (None, None, None)
        else:  # a PoseStamped has no twist
            v = (None, None, None)
        self.pose = Pose(x, y, yaw, self.get_clock().now().nanoseconds, *v, measured)

    # Paths -----------------------------------------------------------------------------

    def _refuse(self, kind, text):
        self.bad(kind, text + ': path refused, nothing moves')

    def _on_path(self, msg):
        now_ns = self.get_clock().now().nanoseconds
        if not msg.poses:
            if self.follower.schedule is not None:
                self.get_logger().info('empty path: stopping')
            self._stop(st.EMPTY_PATH)
            return
        frames = {_frame(msg.header.frame_id)} | {_frame(p.header.frame_id) for p in msg.poses}
        frames.discard('')
        if self.pose is None or self.pose_frame is None:
            return self._refuse('no_pose', 'path: no pose from %s yet, so no start'
                                % self.pose_topic)
        if frames and frames != {self.pose_frame}:
            return self._refuse('frame_mismatch', 'path in frame %s, the pose source %s in %s'
                                % (', '.join(sorted(frames)), self.pose_topic,
                                   self.pose_frame or '(none)'))
        points = [reference_pose(POSE_STAMPED, p) for p in msg.poses]
        stamps = [stamp_ns(p.header.stamp) for p in msg.poses]
        try:
            path = clean(points, stamps)
        except PathError as e:
            return self._refuse(e.kind, str(e))
        for note in path.notes:  # the path is followed all the same
            self.bad(note.kind, note.message, ignored=False)
        if len(path.points) == 1:
            self.bad('single_pose', 'path of one pose: going there', ignored=False)
        try:
            schedule = self.follower.follow(path, self.pose, now_ns)
        except PathError as e:
            return self._refuse(e.kind, str(e))
        except (ValueError, ArithmeticError) as e:  # a degenerate path (all at one spot)
            return self._refuse('degenerate_path', 'path cannot be timed (%s)' % e)
        if schedule.slowed > 1.0:
            self.get_logger().warning('timed path faster than the base and the floor allow: '
                                      'slowed %.2fx' % schedule.slowed)
        self.cross_max = 0.0
        self.zeros_left = 0
        shares = ', '.join('%s %.0f %%' % (k, 100 * v) for k, v in schedule.shares().items())
        self.get_logger().info(
            'path: %d poses, length %.3f m, planned %.2f s, top speed %.3f m/s, bound by %s '
            '(%s), %s' % (len(msg.poses), schedule.length, schedule.duration,
                          schedule.top_speed, schedule.main_bound() or 'nothing',
                          shares or 'no motion', 'from rest' if schedule.start_speed == 0.0
                          else 'going on at %.3f m/s' % schedule.start_speed))
        self._publish_trajectory(schedule, now_ns)

    def _stop(self, reason):
        self.follower.stop(reason)
        self.zeros_left = _ZEROS_AFTER_STOP

    def _publish_trajectory(self, schedule, now_ns):
        msg = Path()
        msg.header.frame_id = self.pose_frame
        msg.header.stamp = self.get_clock().now().to_msg()
        n = len(schedule.t)
        for i in np.unique(np.linspace(0, n - 1, min(n, _TRAJECTORY_POINTS)).astype(int)):
            pose = PoseStamped()
            pose.header.frame_id = self.pose_frame
            t_ns = now_ns + int(round(schedule.t[i] * 1e9))
            set_stamp(pose.header.stamp, t_ns)
            x, y, yaw = schedule.q[i]
            _fill(pose, x, y, yaw)
            msg.poses.append(pose)
        self.trajectory_pub.publish(msg)

    # Commands --------------------------------------------------------------------------

    def _on_traction(self, msg):
        """Take the driver's estimate of the floor's mu (latched): the lower mu at once."""
        mu = float(msg.data)
        if not (math.isfinite(mu) and mu > 0.0):
            self.bad('nan_traction', 'traction %r is not a finite mu > 0' % msg.data)
            return
        now_ns = self.get_clock().now().nanoseconds
        was = self.limit.used
        used = self.limit.estimate(mu, now_ns)
        if used is not None:
            self.follower.set_traction(used, self.pose, now_ns)
            self.get_logger().warning(
                'the floor is worse than believed: mu %.3f estimated (traction_coefficient '
                '%g): timed with mu %.3f from now' % (mu, self.limit.coefficient, used)
                if used < was else 'the floor: mu %.3f estimated: timed with mu %.3f'
                % (mu, used))

    def _tick(self):
        now = self.get_clock().now()
        risen = self.limit.update(now.nanoseconds)  # a better floor, trusted slowly
        if risen is not None:
            self.follower.set_traction(risen, self.pose, now.nanoseconds)
            self.get_logger().info('the floor is better than the last estimate said: timed '
                                   'with mu %.3f from now' % risen, throttle_duration_sec=2.0)
        was = self.follower.state
        cmd = self.last = self.follower.update(self.pose, now.nanoseconds)
        self.level_seen = max(self.level_seen, cmd.level)  # the worst since the last status
        if cmd.reference is not None:
            self.cross_max = max(self.cross_max, abs(cmd.cross_track))
            ref = PoseStamped()
            ref.header.frame_id = self.pose_frame or ''
            ref.header.stamp = now.to_msg()
            _fill(ref, cmd.reference.x, cmd.reference.y, cmd.reference.yaw)
            self.reference_pub.publish(ref)
        moving = cmd.state in st.MOVING
        if not moving and was in st.MOVING:
            self.zeros_left = _ZEROS_AFTER_STOP
            if cmd.state == st.FAILED:
                self.get_logger().error(
                    'failed (%s): the base stopped; cross-track error %.3f m (max %.3f), '
                    'progress %.0f %%' % (cmd.reason, cmd.cross_track, self.cross_max,
                                          100 * cmd.progress))
            elif cmd.state == st.STOPPED:
                self.get_logger().warning('stopped: %s' % cmd.reason)
            else:
                self.get_logger().info(
                    'path done: within goal_tolerance after %.2f s (largest cross-track '
                    'error %.3f m, %d recoveries)' % (self.follower.elapsed(now.nanoseconds),
                                                      self.cross_max,
                                                      self.follower.recoveries))
        if moving:
            self._send(cmd.twist, now)
        elif self.zeros_left > 0:
            self.zeros_left -= 1
            self._send((0.0, 0.0, 0.0), now)

    def _send(self, twist, now):
        if not all(map(math.isfinite, twist)):  # final guard: never a NaN on cmd_vel
            self.bad('nan_output', 'command not finite: zero sent')
            twist = (0.0, 0.0, 0.0)
        msg = self.cmd_type()
        t = msg.twist if self.cmd_type is TwistStamped else msg
        if self.cmd_type is TwistStamped:
            msg.header.stamp = now.to_msg()
            msg.header.frame_id = 'base_link'
        t.linear.x, t.linear.y, t.angular.z = (float(v) for v in twist)
        self.cmd_pub.publish(msg)

    # Diagnostics -----------------------------------------------------------------------

    def _publish_diagnostics(self):
        now = self.get_clock().now()
        f, cmd = self.follower, self.last
        sched = f.schedule
        state = f.state
        values = {
            'state': state,
            'reason': f.reason,
            'progress': cmd.progress if cmd is not None else 0.0,
            'cross_track_error': cmd.cross_track if cmd is not None else 0.0,
            'along_track_error': cmd.along_track if cmd is not None else 0.0,
            'cross_track_error_max': self.cross_max,
            'planned_duration': sched.duration if sched is not None else 0.0,
            'elapsed': f.elapsed(now.nanoseconds) if sched is not None else 0.0,
            'finished_after': -1.0 if f.finished_after is None else f.finished_after,
            'path_length': sched.length if sched is not None else 0.0,
            'top_speed': sched.top_speed if sched is not None else 0.0,
            'slowed': sched.slowed if sched is not None else 1.0,
            'bound': '',
            'pose_age': (now.nanoseconds - self.pose.stamp_ns) * 1e-9 if self.pose else -1.0,
            'pose_type': self.pose_type or '',
            'bad_input_count': self.bad.total,
            'recoveries': f.recoveries,
            'recovering': f.recovering(now.nanoseconds),
            'traction_used': f.mu_used if f.mu_used is not None else 0.0,
            'traction_estimate': math.nan if self.limit.estimated is None else
            self.limit.estimated,
        }
        if sched is not None:
            t = f.elapsed(now.nanoseconds)
            values['bound'] = sched.bound[sched.interval(t)] if t < sched.duration and \
                len(sched.bound) else ''
        shares = sched.shares() if sched is not None else {}
        values.update(('bound.' + k, shares.get(k, 0.0)) for k in BOUNDS)
        values.update(('bad_input.' + k, self.bad.counts.get(k, 0)) for k in KINDS)
        level = st.ERROR if state == st.FAILED else max(
            self.level_seen, st.WARN if self.bad.total else st.OK)
        self.level_seen = st.OK
        message = state + (' (%s)' % f.reason if f.reason else '')
        if f.recovering(now.nanoseconds):
            message += ', fell behind: the rest re-timed from where the base is'
        if f.floor_worse:
            message += ', floor worse than believed (mu %.3f)' % f.mu_used
        if cmd is not None and f.result.moving and \
                abs(cmd.cross_track) > 0.5 * self.p['max_cross_track_error']:
            message += ', cross-track error %.3f m' % cmd.cross_track
        if self.pose_type is None:
            message += ', no pose source on %s' % self.pose_topic
        if self.bad.total:
            message += ', %d bad inputs ignored' % self.bad.total
        msg = DiagnosticArray()
        msg.header.stamp = now.to_msg()
        msg.status = [diagnostic_status(self.get_fully_qualified_name(), _LEVELS[level],
                                        message, values)]
        self.diag_pub.publish(msg)

    def destroy_node(self):
        """Send a zero command, then destroy the node."""
        try:
            if self.follower is not None and self.follower.state in st.MOVING:
                self._send((0.0, 0.0, 0.0), self.get_clock().now())
        except Exception as e:  # noqa: B902 (a context already gone)
            self.get_logger().warning('no zero cmd_vel on exit: %s' % e)
        super().destroy_node()


def _fill(pose_stamped, x, y, yaw):
    p = pose_stamped.pose
    p.position.x, p.position.y = float(x), float(y)
    p.orientation.z, p.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)


main = main_for(MecanumFollow)

if __name__ == '__main__':
    main()
