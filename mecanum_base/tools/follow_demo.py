"""
The follower's comparison, for `mecanum_demo --follow` and bench/follow.py.

Each run starts mecanum_sim (roller_contact, owning the clock), mecanum_driver and
mecanum_follow (use_sim_time) as processes, publishes one path and records the true pose
(ground_truth), the odometry and the follower's status until it is done (or a timeout).
Three ways (MODES): (i) traction-aware timing, (ii) the same tracking law and gains on a
timed path of constant speed with the same planned lap time, by a follower that knows
nothing of traction (told the floor grips, mu 10, so nothing slows it, and without the
reference smoothing, which exists for the traction-limited schedule's steps of
acceleration), (iii) open loop: the traction-aware timing, feedforward only (gains 0).
Frames: the paths and poses in odom (the sim's ground_truth and the driver's odom share it).
"""

from collections import namedtuple
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import yaw_of_quaternion
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.stamps import set_stamp
from mecanum_base.follow.follower import Bounds, plan
from mecanum_base.follow.traction import Traction
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.time import Time

MODES = (('i', 'traction-aware'), ('ii', 'constant speed, same lap'), ('iii', 'open loop'))
GRIPPY = 10.0  # (ii)'s belief about the floor: the timing is left as it is
# The follower's cmd_vel rate: each command is a step of the wheels' speed setpoints, which
# the speed loops' proportional part turns into a kick of acceleration; at 100 Hz the steps
# are half those of the default 50 Hz.
COMMAND_RATE = 100.0

Result = namedtuple('Result', 'label path mode feedback mu lap planned cross_rms cross_max '
                              'final_odom_error true_path odom_path errors yaw_max slip '
                              'state')


def figure_eight(n=800, width=2.0, height=1.0):
    """Gerono's lemniscate through the origin, width x height, heading 0: (n + 1, 3)."""
    t = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return np.column_stack([0.5 * width * np.sin(t), 0.5 * height * np.sin(2.0 * t),
                            np.zeros_like(t)])


def corners(side=1.0):
    """Make a square of right-angle corners from the origin, heading 0."""
    return np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0], [0, 0, 0]],
                    dtype=float)


def turning(n=800, width=2.0, height=1.0):
    """Make the figure-eight whose yaw turns from 0 to 2 pi along it (turning while driving)."""
    q = figure_eight(n, width, height)
    q[:, 2] = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return q


def hexagon(side=0.75):
    """Make a regular hexagon of 120 degree corners from the origin, heading 0: (7, 3)."""
    ang = np.arange(7) * math.pi / 3.0
    return np.column_stack([side * np.cos(ang) - side, side * np.sin(ang), np.zeros(7)])


PATHS = {'figure-eight': figure_eight, 'corners': corners, 'turning': turning,
         'hexagon': hexagon}


def default_schedule(points, mu):
    """Plan points as mecanum_follow would with the schema's defaults on a floor of mu."""
    d = {n: BY_NAME[n].default for n in BY_NAME}
    kin = MecanumKinematics(d['wheel_radius'], d['half_track_width'], d['half_wheelbase'])
    traction = Traction(d['half_track_width'], d['half_wheelbase'], d['mass'], d['inertia_z'],
                        d['center_of_mass'], mu, d['traction_margin'])
    return plan(points, Bounds(kin, d['max_wheel_speed'], traction=traction),
                d['path_resolution'], smoothing=d['reference_smoothing'])


def constant_speed_stamps(points, duration, k):
    """Stamps [ns] of a constant speed along the path (x, y, k yaw) over duration [s]."""
    step = np.diff(points, axis=0) * (1.0, 1.0, k)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(step, axis=1))])
    return (1_000_000_000 + np.round(s / s[-1] * duration * 1e9)).astype(np.int64)


def cross_track(points, path):
    """
    Distance of each point (m, 2) from the polyline path (n, 2) [m].

    In blocks of points, about a million point-segment pairs each: the whole m x n at once
    (thousands by thousands) is memory, not arithmetic.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a, b = path[:-1][None], path[1:][None]
    ab = b - a
    ab2 = np.maximum(np.sum(ab * ab, axis=2), 1e-300)
    out = np.empty(len(p))
    block = max(1, (1 << 20) // max(1, len(path)))
    for i in range(0, len(p), block):
        q = p[i:i + block, None, :]
        f = np.clip(np.sum((q - a) * ab, axis=2) / ab2, 0.0, 1.0)
        nearest = a + f[..., None] * ab
        out[i:i + block] = np.min(np.linalg.norm(q - nearest, axis=2), axis=1)
    return out


def yaw_error(truth, points, k):
    """
    Return per true pose (m, 3) |yaw - the path's yaw| at the path's nearest pose [rad].

    Nearest in (x, y, k yaw), the true yaw unwrapped along the run: where the path crosses
    itself (the figure-eight's middle) the branch of the same heading.
    """
    path = np.array(points, dtype=float)
    path[:, 2] = np.unwrap(path[:, 2])
    truth = np.asarray(truth, dtype=float).reshape(-1, 3)
    yaw = np.unwrap(truth[:, 2])
    if len(yaw):
        yaw += 2.0 * math.pi * round((path[0, 2] - yaw[0]) / (2.0 * math.pi))
    metric = np.array([1.0, 1.0, k])
    out = [np.zeros(0)]
    for i in range(0, len(truth), 256):
        q = np.column_stack([truth[i:i + 256, :2], yaw[i:i + 256]])
        d = np.linalg.norm((q[:, None, :] - path[None, :, :]) * metric, axis=2)
        out.append(np.abs(q[:, 2] - path[np.argmin(d, axis=1), 2]))
    return np.concatenate(out)


def _pose(msg):
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)


class FollowRun(Node):
    """Publish one path to a follower; record the truth, odometry and the follower's status."""

    def __init__(self, namespace, points, stamps=None, timeout=60.0, every=None):
        super().__init__('mecanum_follow_run', namespace=namespace,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.points, self.stamps, self.timeout = points, stamps, timeout
        self.follower_name = namespace.rstrip('/') + '/mecanum_follow'
        self.sim_name = namespace.rstrip('/') + '/mecanum_sim'
        self.slip = []          # (t s, the largest wheel's share of slipping steps)
        self.every = every      # re-send the rest of the path every this [s of sim time]
        self.resent_ns, self.index, self.resends = None, 0, 0
        self.path_pub = self.create_publisher(Path, 'path', 10)
        self.truth, self.odom = [], []   # (t s, x, y, yaw), t on the sim clock
        self._truth_at = {}
        self.odom_error = None
        self.status = {}
        self.sent_ns = None
        self.finished = Future()
        self.create_subscription(Odometry, 'ground_truth', self._on_truth, 100)
        self.create_subscription(Odometry, 'odom', self._on_odom, 100)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        self.create_timer(0.1, self._tick)
        self.wall_start = time.monotonic()

    def _on_truth(self, msg):
        stamp = Time.from_msg(msg.header.stamp).nanoseconds
        pose = _pose(msg)
        self.truth.append((stamp * 1e-9,) + pose)
        self._truth_at[stamp] = pose
        while len(self._truth_at) > 200:
            del self._truth_at[next(iter(self._truth_at))]

    def _on_odom(self, msg):
        stamp = Time.from_msg(msg.header.stamp).nanoseconds
        pose = _pose(msg)
        self.odom.append((stamp * 1e-9,) + pose)
        truth = self._truth_at.get(stamp)
        if truth is not None:
            self.odom_error = math.hypot(pose[0] - truth[0], pose[1] - truth[1])

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == self.follower_name:
                self.status = {kv.key: kv.value for kv in status.values}
            elif status.name == self.sim_name:
                shares = [float(kv.value) for kv in status.values
                          if kv.key.endswith('.slip_fraction')]
                if shares:
                    t = Time.from_msg(msg.header.stamp).nanoseconds * 1e-9
                    self.slip.append((t, max(shares)))

    def _tick(self):
        if time.monotonic() - self.wall_start > self.timeout and not self.finished.done():
            self.finished.set_result(False)
            return
        if self.sent_ns is None:
            ready = (self.truth and self.odom and self.status.get('pose_type')
                     and self.path_pub.get_subscription_count() > 0)
            if ready:
                self._send()
            return
        if self.status.get('state') in ('done', 'stopped', 'failed') and \
                not self.finished.done():
            self.finished.set_result(True)
            return
        now = self.get_clock().now().nanoseconds
        if self.every is not None and self.truth and \
                now - (self.resent_ns or self.sent_ns) >= self.every * 1e9:
            # a navigation stack: the rest of the path from the pose nearest the base
            here = np.array(self.truth[-1][1:3])
            near = np.linalg.norm(self.points[self.index:self.index + 200, :2] - here, axis=1)
            self.index += int(np.argmin(near))
            self.resent_ns = now
            if self.index < len(self.points) - 2:
                self.resends += 1
                self._publish(self.points[self.index:])

    def _send(self):
        self.sent_ns = self.get_clock().now().nanoseconds
        self.status = {}
        self._publish(self.points)

    def _publish(self, points):
        msg = Path()
        msg.header.frame_id = 'odom'
        for i, (x, y, yaw) in enumerate(points):
            pose = PoseStamped()
            pose.header.frame_id = 'odom'
            if self.stamps is not None:
                set_stamp(pose.header.stamp, self.stamps[i])
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation.z = math.sin(0.5 * yaw)
            pose.pose.orientation.w = math.cos(0.5 * yaw)
            msg.poses.append(pose)
        self.path_pub.publish(msg)


def node_parameters(mode, feedback, mu, speed):
    """Return the (sim, driver, follower) parameters of one run."""
    # The safety timeouts count simulated seconds: a wall hiccup is speed times longer in
    # them, and on a loaded machine a process can stall past the default 0.5 s, which would
    # stop the wheels at once (on a slippery floor, a slide): four times as long here.
    stretch = 4.0 * max(1.0, speed)
    sim = {'publish_clock': True, 'real_time_factor': float(speed),
           'dynamics_model': 'roller_contact', 'friction_coefficient': float(mu),
           'command_timeout': BY_NAME['command_timeout'].default * stretch}
    driver = {'use_sim_time': True,
              'cmd_vel_timeout': BY_NAME['cmd_vel_timeout'].default * stretch,
              'feedback_timeout': BY_NAME['feedback_timeout'].default * stretch}
    follower = {'use_sim_time': True, 'pose_topic': feedback, 'command_rate': COMMAND_RATE,
                'traction_coefficient': float(GRIPPY if mode == 'ii' else mu),
                'pose_timeout': BY_NAME['pose_timeout'].default * stretch}
    if mode == 'ii':  # knows nothing of traction: nor smooths what it is given
        follower.update(reference_smoothing=0.0)
    if mode == 'iii':
        follower.update(position_gain=0.0, yaw_gain=0.0)
    return sim, driver, follower


def analyse(run, label, path_name, mode, feedback, mu, planned, hold=1.0):
    """Make the Result of a finished FollowRun: lap, errors against the true path."""
    dense = PATHS[path_name]()
    if path_name in ('figure-eight', 'turning'):
        dense = PATHS[path_name](4000)
    start = run.sent_ns * 1e-9 if run.sent_ns is not None else 0.0
    finished = float(run.status.get('finished_after', '-1'))
    lap = finished if finished >= 0 else math.nan
    end = start + (lap if finished >= 0 else planned) + hold
    truth = np.array([p for p in run.truth if start <= p[0] <= end]) if run.truth else \
        np.zeros((0, 4))
    odom = np.array([p for p in run.odom if start <= p[0] <= end]) if run.odom else \
        np.zeros((0, 4))
    if len(truth):
        err = cross_track(truth[:, 1:3], dense[:, :2])
        rms, peak = float(np.sqrt(np.mean(err ** 2))), float(np.max(err))
        errors = list(zip((truth[:, 0] - start).tolist(), err.tolist()))
    else:
        rms = peak = math.nan
        errors = []
    final = run.odom_error if run.odom_error is not None else math.nan
    k = BY_NAME['half_track_width'].default + BY_NAME['half_wheelbase'].default
    yaw = yaw_error(truth[:, 1:4], dense, k) if len(truth) else np.zeros(0)
    slip = [share for t, share in run.slip if start < t <= end]
    return Result(label, path_name, mode, feedback, mu, lap, planned, rms, peak, final,
                  truth[:, 1:3].tolist(), odom[:, 1:3].tolist(), errors,
                  float(np.max(yaw)) if len(yaw) else math.nan,
                  float(np.mean(slip)) if slip else math.nan, run.status.get('state', ''))


def cases(mu, feedbacks=('ground_truth', 'odom'), paths=('figure-eight', 'corners'),
          modes=('i', 'ii', 'iii')):
    """Give (label, path name, mode, feedback, points, stamps, planned) of each run."""
    k = BY_NAME['half_track_width'].default + BY_NAME['half_wheelbase'].default
    for path_name in paths:
        points = PATHS[path_name]()
        schedule = default_schedule(points, mu)
        for feedback in feedbacks:
            for mode, what in MODES:
                if mode not in modes:
                    continue
                stamps = constant_speed_stamps(points, schedule.duration, k) \
                    if mode == 'ii' else None
                label = '(%s) %s, %s, %s, mu %g' % (mode, what, path_name, feedback, mu)
                yield label, path_name, mode, feedback, points, stamps, schedule.duration


def table(results):
    """Return the comparison's table as text lines."""
    out = ['%-58s %8s %8s %9s %9s %10s' % ('run', 'lap s', 'plan s', 'rms mm', 'max mm',
                                           'odom mm')]
    for r in results:
        out.append('%-58s %8s %8.2f %9.2f %9.2f %10.2f' % (
            r.label, '-' if math.isnan(r.lap) else '%.2f' % r.lap, r.planned,
            r.cross_rms * 1e3, r.cross_max * 1e3, r.final_odom_error * 1e3))
    return out


def plot(results, path):
    """Write a PNG: each path's true tracks (one panel per path) and cross-track error."""
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
    except ImportError:
        print('--plot needs matplotlib (pip install matplotlib)')
        return
    names = [n for n in PATHS if any(r.path == n for r in results)]
    fig, axes = plt.subplots(2, len(names), figsize=(7 * len(names), 10), squeeze=False)
    for col, name in enumerate(names):
        ax, ax_e = axes[0][col], axes[1][col]
        ref = PATHS[name]()
        ax.plot(ref[:, 0], ref[:, 1], 'k-', lw=3, alpha=0.25, label='path')
        for i, r in enumerate(x for x in results if x.path == name):
            style = '-' if r.feedback == 'ground_truth' else '--'
            color = 'C%d' % ('i', 'ii', 'iii').index(r.mode)
            short = '(%s) %s' % (r.mode, r.feedback)
            if r.true_path:
                pts = np.array(r.true_path)
                ax.plot(pts[:, 0], pts[:, 1], style, color=color, lw=1, label=short)
            if r.errors:
                e = np.array(r.errors)
                ax_e.plot(e[:, 0], e[:, 1] * 1e3, style, color=color, lw=1, label=short)
        ax.set_title('%s: true paths (mecanum_follow)' % name)
        ax.set_xlabel('x [m] (odom)')
        ax.set_ylabel('y [m] (odom)')
        ax.set_aspect('equal')
        ax.grid(True)
        ax.legend(fontsize='small')
        ax_e.set_title('%s: true cross-track error' % name)
        ax_e.set_xlabel('time since the path was sent [s]')
        ax_e.set_ylabel('distance of the true pose from the path [mm]')
        ax_e.set_yscale('log')
        ax_e.set_ylim(0.1, 1000.0)
        ax_e.grid(True)
        ax_e.legend(fontsize='small')
    fig.suptitle('(i) traction-aware, (ii) constant speed at the same lap time, '
                 '(iii) open loop; solid: ground_truth feedback, dashed: odom')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print('wrote', path)


MODULES = {'mecanum_sim': 'nodes.sim', 'mecanum_driver': 'nodes.driver',
           'mecanum_follow': 'nodes.follow'}


def run_case(case, mu, speed, start, namespace, every=None, follower_params=None):
    """
    Run one case of `cases` and return its Result.

    start(executable, namespace, params) starts a node process and returns something with
    stop(); the three are stopped when the run ends. every: re-send the rest of the path
    every this [s]; follower_params: the follower's parameters beyond the mode's.
    """
    from mecanum_base.ros.runtime import spin
    label, path_name, mode, feedback, points, stamps, planned = case
    sim, driver, follower = node_parameters(mode, feedback, mu, speed)
    follower.update(follower_params or {})
    procs = [start('mecanum_sim', namespace, sim), start('mecanum_driver', namespace, driver),
             start('mecanum_follow', namespace, follower)]
    run = FollowRun(namespace, points, stamps, timeout=30.0 + 3.0 * (planned + 5.0) / speed,
                    every=every)
    try:
        spin(run, run.finished)
    finally:
        for p in procs:
            p.stop()
    result = analyse(run, label, path_name, mode, feedback, mu, planned)
    run.destroy_node()
    return result


class _Process:
    """A node process of the demo's (a Popen): stop() is Ctrl-C, then a kill if it hangs."""

    def __init__(self, popen):
        self.popen = popen

    def stop(self):
        import signal
        import subprocess
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
        try:
            self.popen.wait(10)
        except subprocess.TimeoutExpired:
            self.popen.kill()


def demo(opts, ros_args, start_module, mu=0.3):
    """
    Run the comparison for `mecanum_demo --follow`: the table, and with opts.plot the figure.

    start_module(module, namespace, params) starts a node process (demo._start).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    def start(executable, namespace, params):
        return _Process(start_module(MODULES[executable], namespace, {
            k: (str(v).lower() if isinstance(v, bool) else v) for k, v in params.items()}))

    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    results = []
    try:
        for n, case in enumerate(cases(mu)):
            print(case[0], flush=True)
            results.append(run_case(case, mu, opts.speed, start,
                                    '%s/follow%d' % (opts.namespace.rstrip('/'), n)))
            print('  ' + table(results[-1:])[1].strip(), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    print('\n' + '\n'.join(table(results)))
    if opts.plot and results:
        plot(results, opts.plot)
    return 0
