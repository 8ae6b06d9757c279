"""
mecanum_demo: the driver on the simulated base, driven through the paper's motions.

Starts mecanum_sim (owning the clock, at --speed times real time) and mecanum_driver
(use_sim_time) as processes of their own, drives them over cmd_vel through forward,
sideways, rotation about the centre and a combined path, and prints once a simulated
second the commanded twist, the odometry pose, the true pose and their difference; a
summary at the end, and with --plot FILE a PNG of odometry against the true path.

By default the path is driven three times (RUNS): (a) on the paper's model, (b) on a
slippery floor (roller_contact, mu 0.3), where odometry drifts from the truth and the slip
residual rises, (c) on the same floor with the driver's acceleration limits below the
traction limit, where the drift is gone; one table and one plot of the three.
`--dynamics` / `--friction` drive it once, on that model and floor. `run` drives one
configuration (sim and driver parameters) and returns its Demo node.
"""

import argparse
import math
import os
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from geometry_msgs.msg import Twist
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import wrap_angle, yaw_of_quaternion
from mecanum_base.core.params import BY_NAME, DYNAMICS_MODELS, floor_rectangles
from mecanum_base.core.stamps import stamp_ns
from mecanum_base.io import bag
from mecanum_base.ros.recorder import Recorder, run_topics
from mecanum_base.ros.runtime import spin
from nav_msgs.msg import Odometry
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import JointState

# (name, duration s, ROS-frame twist vx, vy, wz). Paper frame in brackets.
PATH = (
    ('forward', 4.0, (0.3, 0.0, 0.0)),             # paper [0, n, 0]
    ('sideways', 4.0, (0.0, -0.3, 0.0)),           # paper [m, 0, 0]: to the right
    ('rotation', 4.0, (0.0, 0.0, 0.8)),            # paper [0, 0, p], about the centre
    ('combined', 6.0, (0.2, 0.15, 0.4)),           # all three at once: an arc
    ('stop', 1.0, (0.0, 0.0, 0.0)),
)

# The traction limits of roller_contact on a floor of friction mu (docs/simulation.md):
# along x or y all four rollers pull, mu g/sqrt2, less with load transfer (the unloaded pair
# slides first: mu g/(sqrt2 + mu h/b) forward, 1.8 m/s^2 at mu 0.3 and the defaults h 0.1 m,
# b 0.15 m); along a diagonal only the two rollers whose axes lie along it pull, mu g/2
# (1.5 m/s^2), less with load transfer. The driver's limits are per axis, and the path's
# turn from forward to sideways asks both axes at once, sqrt2 times the limit: run (c)'s
# 0.3 m/s^2 is 0.42 m/s^2 on that diagonal. The margin is for the ESC loops' overshoot
# (about 20 %) and for the driver's clock: faster than real time it receives /clock in
# bursts, and a command late by L seconds of simulated time is a setpoint step of a L,
# which the ESC's proportional part turns into 4 kp (a L/r)/(r (m + 4 Iw/r^2)), 1.4 a at
# L = 0.1 s, on top of a.
SLIPPERY = 0.3
LIMITS = {'linear.x.max_acceleration': 0.3, 'linear.y.max_acceleration': 0.3,
          'angular.z.max_acceleration': 1.0}
# (label, sim parameters, driver parameters)
RUNS = (
    ('(a) paper model', {'dynamics_model': 'paper'}, {}),
    ('(b) slippery floor, mu %g' % SLIPPERY,
     {'dynamics_model': 'roller_contact', 'friction_coefficient': SLIPPERY}, {}),
    ('(c) slippery floor, acceleration limits',
     {'dynamics_model': 'roller_contact', 'friction_coefficient': SLIPPERY}, LIMITS),
)


def _pose(msg):
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)


def config_file():
    """Find the installed config/mecanum_base.yaml through the ament index, or None."""
    try:
        share = get_package_share_directory('mecanum_base')
    except PackageNotFoundError:  # not on AMENT_PREFIX_PATH: the schema's defaults then
        return None
    path = os.path.join(share, 'config', 'mecanum_base.yaml')
    return path if os.path.exists(path) else None


class Demo(Node):
    """Publish the path on cmd_vel; compare odom with ground_truth once a second."""

    def __init__(self, namespace, label=''):
        super().__init__('mecanum_demo', namespace=namespace,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.label = label
        # The slip residual as the driver computes it (kinematics.slip), from every
        # wheel_states message rather than its 1 Hz /diagnostics.
        self._kinematics = MecanumKinematics(*(BY_NAME[n].default for n in (
            'wheel_radius', 'half_track_width', 'half_wheelbase')))
        self.max_slip = 0.0
        self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.odom = self.truth = self._last_truth = None  # odom and truth: the same instant
        self._truth_at = {}  # stamp -> true pose
        self.odom_path, self.true_path = [], []
        self.error_series = []  # (s since the start, position error m)
        self.distance = 0.0
        self.max_error = 0.0
        self.start = None
        self.finished = Future()  # completes when the path is done
        self.last_report = None
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.create_subscription(Odometry, 'ground_truth', self._on_truth, 10)
        self.create_subscription(JointState, 'wheel_states', self._on_states, 10)
        self.create_timer(0.05, self._drive)
        self.create_timer(1.0, self._report)
        if label:
            print('\n' + label)
        print('%6s %-9s %17s | %22s | %22s | %14s' % (
            't [s]', 'segment', 'cmd vx vy wz', 'odometry x y yaw', 'true x y yaw',
            'error mm mrad'))

    def _on_odom(self, msg):
        # Compare with the true pose of the same instant: the sim stamps ground_truth and
        # the wheel_states the odometry comes from alike.
        stamp = stamp_ns(msg.header.stamp)
        truth = self._truth_at.get(stamp)
        if truth is not None:
            self.odom, self.truth = _pose(msg), truth
            self.odom_path.append(self.odom[:2])
            if self.start is not None:
                t = (Time.from_msg(msg.header.stamp) - self.start).nanoseconds * 1e-9
                self.error_series.append((t, self.error()[0]))

    def _on_states(self, msg):
        if self.start is not None and len(msg.velocity) == 4:
            self.max_slip = max(self.max_slip, abs(self._kinematics.slip(msg.velocity)))

    def _on_truth(self, msg):
        pose = _pose(msg)
        if self._last_truth is not None:
            self.distance += math.hypot(pose[0] - self._last_truth[0],
                                        pose[1] - self._last_truth[1])
        self._last_truth = pose
        self.true_path.append(pose[:2])
        self._truth_at[stamp_ns(msg.header.stamp)] = pose
        while len(self._truth_at) > 500:
            del self._truth_at[next(iter(self._truth_at))]

    def segment(self):
        """Find the current segment: (name, twist), or None once the path is done."""
        if self.start is None:
            return PATH[0][0], (0.0, 0.0, 0.0)
        t = (self.get_clock().now() - self.start).nanoseconds * 1e-9
        for name, duration, twist in PATH:
            if t < duration:
                return name, twist
            t -= duration
        return None

    def _drive(self):
        if self.start is None:
            if self.odom is None or self.truth is None:
                return  # wait until both nodes are up and talking
            self.start = self.get_clock().now()
        seg = self.segment()
        if seg is None:
            self.cmd_pub.publish(Twist())
            if not self.finished.done():
                self.finished.set_result(True)  # ends spin(); main prints the summary
            return
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = seg[1]
        self.cmd_pub.publish(msg)

    def error(self):
        """Position (m) and heading (rad) difference, odometry minus truth."""
        (x, y, a), (tx, ty, ta) = self.odom, self.truth
        return math.hypot(x - tx, y - ty), wrap_angle(a - ta)

    def _report(self):
        if self.start is None or self.odom is None or self.truth is None:
            return
        seg = self.segment()
        if seg is None:
            return
        t = (self.get_clock().now() - self.start).nanoseconds * 1e-9
        if self.last_report is not None and t - self.last_report < 0.5:
            return  # the clock came in a burst: one line a second is enough
        self.last_report = t
        e, ea = self.error()
        self.max_error = max(self.max_error, e)
        print('%6.1f %-9s %5.2f %5.2f %5.2f | %7.3f %7.3f %6.3f | %7.3f %7.3f %6.3f | %6.2f %6.2f'
              % ((t, seg[0]) + tuple(seg[1]) + self.odom + self.truth + (e * 1e3, ea * 1e3)),
              flush=True)

    def summary(self):
        """Print how far the robot went and how far odometry is from the truth."""
        if self.odom is None or self.truth is None:
            print('no odometry or ground truth received: is the simulated base running?')
            return
        e, ea = self.error()
        self.max_error = max(self.max_error, e)
        print('\nsummary: travelled %.3f m; final odometry error %.2f mm (%.3f %% of the '
              'distance), heading %.2f mrad; largest error %.2f mm'
              % (self.distance, e * 1e3, 100.0 * e / max(self.distance, 1e-9), ea * 1e3,
                 self.max_error * 1e3))

    def paths(self):
        """Return (label, true path, odometry path, error series): what `plot` draws."""
        return self.label, self.true_path, self.odom_path, self.error_series


def plot(runs, path, floor_patches=()):
    """
    Write a PNG of the runs: odometry (dashed) against the true path, and their distance.

    runs: (label, true path, odometry path, error series) of each, as Demo.paths gives;
    floor_patches: the sim's (flat [x0, y0, x1, y1, mu, ...]), drawn under the paths with
    their mu.
    """
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.patches
        import matplotlib.pyplot as plt
    except ImportError:
        print('--plot needs matplotlib (pip install matplotlib)')
        return
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(12, 6), gridspec_kw={'width_ratios': [1, 1]})
    patches = list(floor_patches)
    for k in range(0, len(patches) - 4, 5):
        x0, y0, x1, y1, mu = patches[k:k + 5]
        ax.add_patch(matplotlib.patches.Rectangle(
            (x0, y0), x1 - x0, y1 - y0, color='0.85', zorder=0,
            label='floor patch' if k == 0 else None))
        ax.annotate('mu %g' % mu, (0.5 * (x0 + x1), 0.5 * (y0 + y1)), ha='center',
                    va='center', fontsize='small', color='0.4')
    for i, (label, true_path, odom_path, errors) in enumerate(runs):
        color, name = 'C%d' % i, label or 'run'
        for pts, what, style in ((true_path, 'true pose', '-'), (odom_path, 'odometry', '--')):
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], style, color=color,
                        label='%s: %s' % (name, what))
        if errors:
            ax_e.plot([e[0] for e in errors], [e[1] * 1e3 for e in errors], color=color,
                      label=name)
    ax.set_xlabel('x [m] (odom)')
    ax.set_ylabel('y [m] (odom)')
    ax.set_aspect('equal')
    ax.grid(True)
    ax.legend(fontsize='small', loc='upper center', bbox_to_anchor=(0.5, -0.1), ncol=2)
    ax.set_title('odometry (mecanum_driver) against the true path')
    ax_e.set_xlabel('time since the start [s]')
    ax_e.set_ylabel('|odometry - true position| [mm]')
    ax_e.grid(True)
    ax_e.legend(fontsize='small')
    ax_e.set_title('odometry error')
    fig.suptitle('mecanum_base demo')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    print('wrote', path)


def _start(module, namespace, params):
    args = [sys.executable, '-m', 'mecanum_base.' + module, '--ros-args',
            '-r', '__ns:=' + namespace, '--log-level', 'warn']
    config = config_file()
    if config:
        args += ['--params-file', config]
    for name, value in params.items():
        args += ['-p', '%s:=%s' % (name, value)]
    return subprocess.Popen(args, stdin=subprocess.DEVNULL)


def run(label, sim_params, driver_params, opts, recorder=None):
    """
    Drive the path once: sim and driver with these parameters; returns the Demo node.

    With a Recorder, every topic of the run goes into its recording.
    """
    ns = opts.namespace.rstrip('/') + '/' + ''.join(c for c in label if c.isalpha())[:1]
    # The timeouts count simulated seconds: at --speed S a hiccup of the wall clock is S times
    # as long in them, so they grow by S (README, notes for integrators). A sim watchdog trip
    # would stop the wheels at once, past the driver's limits: on a slippery floor, a slide.
    stretch = max(1.0, opts.speed)
    sim = {'publish_clock': 'true', 'real_time_factor': opts.speed,
           'encoder_ticks_per_rev': opts.encoder_ticks,
           'command_timeout': BY_NAME['command_timeout'].default * stretch}
    sim.update(sim_params)
    driver = {'use_sim_time': 'true',
              'cmd_vel_timeout': BY_NAME['cmd_vel_timeout'].default * stretch,
              'feedback_timeout': BY_NAME['feedback_timeout'].default * stretch}
    driver.update(driver_params)
    procs = [_start('nodes.sim', ns, sim), _start('nodes.driver', ns, driver)]
    demo = Demo(ns, label)
    if recorder is not None:
        recorder.attach(demo, run_topics())
    try:
        spin(demo, demo.finished)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    demo.summary()
    return demo


def table(demos):
    """Print one line per run: distance, final error, largest slip residual."""
    print('\n%-42s %12s %16s %24s' % ('run', 'distance m', 'final error mm',
                                      'largest slip residual'))
    for demo in demos:
        if demo.odom is None or demo.truth is None:
            print('%-42s %12s' % (demo.label, 'no data'))
            continue
        print('%-42s %12.3f %16.2f %18.3f rad/s' % (
            demo.label, demo.distance, demo.error()[0] * 1e3, demo.max_slip))


def main(args=None):
    """Run the demo; Ctrl-C stops it cleanly."""
    ap = argparse.ArgumentParser(description='mecanum_base demo: driver on the simulated base')
    ap.add_argument('--speed', type=float, default=1.0,
                    help='simulated seconds per wall second (default 1)')
    ap.add_argument('--plot', metavar='FILE.png', help='write odometry vs true path')
    ap.add_argument('--encoder-ticks', type=int, default=0,
                    help='simulate encoders of this many ticks per revolution')
    ap.add_argument('--dynamics', choices=DYNAMICS_MODELS,
                    help='one run on this model (default: the three runs; with --friction, '
                         'roller_contact)')
    ap.add_argument('--friction', type=float, metavar='MU',
                    help='one run on a floor of this friction_coefficient')
    ap.add_argument('--floor-patches', metavar='X0,Y0,X1,Y1,MU[,...]',
                    type=lambda text: [float(v) for v in text.split(',')], default=[],
                    help="rectangles of another friction on the sim's floor, in odom "
                         '(floor_patches; roller_contact), drawn in the plot')
    ap.add_argument('--namespace', default='/mecanum_demo')
    ap.add_argument('--record', metavar='FILE.mcap',
                    help='record every topic of the runs as a rosbag2 MCAP '
                         '(mecanum_base.ros.recorder)')
    ap.add_argument('--follow', action='store_true',
                    help='instead: the path follower compared three ways on a slippery floor '
                         '(mecanum_base.tools.follow_demo; about 3 minutes at --speed 1)')
    opts, ros_args = ap.parse_known_args(args)
    if opts.follow:
        from mecanum_base.tools import follow_demo
        return follow_demo.demo(opts, ros_args, _start)
    if opts.record and bag.missing_mcap():
        print('mecanum_demo: error: --record: %s' % bag.missing_mcap(), file=sys.stderr)
        return 1
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    runs = RUNS
    if opts.dynamics or opts.friction is not None:
        sim = {'dynamics_model': opts.dynamics or 'roller_contact'}
        if opts.friction is not None:
            sim['friction_coefficient'] = opts.friction
        runs = (('%s%s' % (sim['dynamics_model'], '' if opts.friction is None else
                           ', mu %g' % opts.friction), sim, {}),)
    if opts.floor_patches:
        why = floor_rectangles(opts.floor_patches)
        if why is not None:
            print('mecanum_demo: error: --floor-patches %s' % why, file=sys.stderr)
            return 1
        text = '[%s]' % ','.join(repr(v) for v in opts.floor_patches)
        runs = tuple((label, dict(sim, floor_patches=text), driver)
                     for label, sim, driver in runs)
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    demos = []
    recorder = Recorder(opts.record) if opts.record else None
    try:
        for label, sim_params, driver_params in runs:
            demos.append(run(label, sim_params, driver_params, opts, recorder))
            if demos[-1].finished.result() is not True:
                break  # Ctrl-C or SIGTERM (spin() completes the future with it): no more runs
    finally:
        if recorder is not None:
            print(recorder.close().describe())
        if len(demos) > 1 or len(runs) > 1:
            table(demos)
        if opts.plot:
            plot([d.paths() for d in demos], opts.plot, opts.floor_patches)
        for demo in demos:
            demo.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
