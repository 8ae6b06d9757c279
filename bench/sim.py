"""
Speed of the simulated base: the pure model against plain RK4, and the node's real-time factor.

Run:  bash bench/run sim.py     (or, in the venv: python bench/sim.py)

- Pure model (no ROS): physics steps per second of SimulatedBase (ESCs + exact ZOH model +
  true pose), on its fast path (a feedback period of unsaturated steps as one matrix
  product) and on its general path (one step at a time), against a plain loop of the same
  step with RK4 in place of the exact discretization, in the same run. The real-time
  multiple is at physics_rate 1 kHz.
- The demo path (mecanum_base.tools.demo.PATH, each segment's twist a step of the setpoints, no
  limits) at 1 kHz: each dynamics_model's SimulatedBase, roller_contact on the default
  floor (mu 0.8) and on the demo's slippery one (mu 0.3), against the paper model and the
  plain RK4 loop; with the share of steps that took the general path (a contact sliding or
  an ESC saturated: roller_contact's per-step impulse solve).
- The node: mecanum_sim with publish_clock:=true and real_time_factor:=0 (as fast as it
  can), feedback at 100 Hz, on the demo path, in each dynamics_model; its real-time factor
  is the simulated time on /clock over the wall time it took, counted in this process;
  against the publish ceiling (this file run with --ceiling: a bare rclpy publisher of the
  same messages per period, typed) and today's node (BASELINE, from git), same run; and for
  reference the same bare publisher sending the messages as serialized bytes, refilled as
  the node refills them (--ceiling-bytes: mecanum_base.io.wire), what the node's publishing
  costs without its physics. And at real
  time, the interval between wheel_states (p50, p99, max), today's node against the new.
Results go to bench/results_sim.md.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from builtin_interfaces.msg import Time as TimeMsg  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from mecanum_base.core.kinematics import MecanumKinematics  # noqa: E402
from mecanum_base.core.odometry import Odometry  # noqa: E402
from mecanum_base.core.stamps import stamp_to_sec  # noqa: E402
from mecanum_base.io.wire import ClockWire, JointStateWire, OdometryWire  # noqa: E402
from mecanum_base.physics.simulated_base import SimulatedBase  # noqa: E402
from mecanum_base.tools.demo import PATH  # noqa: E402
from mecanum_base.tools.harness import (Collector, diagnostics, NodeProcess, ros_env,  # noqa: E402
                                        TestNode)
from nav_msgs.msg import Odometry as OdometryMsg  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from report import Dispatch, header  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

TWIST = (0.4, 0.2, 0.5)  # every mode moves; the ESCs stay unsaturated after the start


def _timed(step, seconds, steps_per_call):
    """Call step() for about `seconds` of wall time; return physics steps per second."""
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            step()
        n += 100 * steps_per_call
    return n / (time.perf_counter() - start)


def pure_model(seconds):
    """Measure steps per second: fast path, general path, plain RK4 (and the RK4 gap)."""
    fast = SimulatedBase()
    fast.set_setpoint(fast.kinematics.inverse(*TWIST))
    fast_rate = _timed(fast.advance, seconds, fast.period_steps)
    general = SimulatedBase()
    general.set_setpoint(general.kinematics.inverse(*TWIST))
    general_rate = _timed(general.step, seconds, 1)

    ref = SimulatedBase()
    r = ref.kinematics.inverse(*TWIST)
    dyn, h, p, J = ref.dynamics, ref.h, ref.p, ref.kinematics.J_pinv
    state = {'x': np.zeros(8), 'z': np.zeros(4), 'pose': Odometry(), 'n': 0}

    def rk4_step():  # the same ESC law and pose, the model stepped by RK4
        x, e = state['x'], r - state['x'][4:]
        state['z'] = state['z'] + p['esc_ki'] * h * e
        u = np.clip(p['esc_kp'] * e + state['z'], -p['max_wheel_torque'], p['max_wheel_torque'])
        x_next = dyn.rk4_step(x, u, h)
        state['pose'].integrate(*(J @ (x_next[:4] - x[:4])).tolist())
        state['x'], state['n'] = x_next, state['n'] + 1

    rk4_rate = _timed(rk4_step, seconds, 1)
    # How far RK4 is from the exact step: 200 steps (0.2 s) from rest, in the transient.
    state.update(x=np.zeros(8), z=np.zeros(4))
    for _ in range(200):
        rk4_step()
    check = SimulatedBase()
    check.set_setpoint(r)
    check.advance(200)
    gap = float(np.max(np.abs(check.qd - state['x'][4:])))
    return fast_rate, general_rate, rk4_rate, gap


def demo_path(seconds, clock=time.perf_counter, **params):
    """
    Physics steps per second of SimulatedBase on the demo path, and the general-path share.

    The path (19 simulated seconds) is driven again and again, each time from rest on a new
    SimulatedBase (made outside the timing), for about `seconds` of `clock` (wall time; at
    least once); the general path is counted by wrapping `step`.
    """
    n, general, spent = 0, [0], 0.0
    while not n or spent < seconds:
        sim = SimulatedBase(**params)
        step = sim.step
        sim.step = lambda: (general.__setitem__(0, general[0] + 1), step())
        start = clock()
        for _, duration, twist in PATH:
            sim.set_setpoint(sim.kinematics.inverse(*twist))
            periods = int(round(duration / (sim.period_steps * sim.h)))
            for _ in range(periods):
                sim.advance()
            n += periods * sim.period_steps
        spent += clock() - start
    return n / spent, general[0] / n


ROUNDS = 3
NODE_ROUNDS = 3
JITTER_SECONDS = 5.0
DEMO_MODELS = (
    ('paper', {'dynamics_model': 'paper'}),
    ('rigid_body', {'dynamics_model': 'rigid_body'}),
    ('roller_contact, mu 0.8', {'dynamics_model': 'roller_contact'}),
    ('roller_contact, mu 0.3', {'dynamics_model': 'roller_contact',
                                'friction_coefficient': 0.3}),
)

AS_FAST_AS_POSSIBLE = {'publish_clock': True, 'real_time_factor': 0.0, 'feedback_rate': 100.0}
NODE_MODELS = DEMO_MODELS
# Today's node, before the fleet: its code at this commit, run as a script beside the new
# one, for the same-run comparison of speed and jitter (only here, in the bench).
BASELINE = 'f8c5d8c'


def baseline_node():
    """Write the node of BASELINE as a script on the installed package; returns its path."""
    text = subprocess.run(['git', '-C', REPO, 'show', BASELINE + ':mecanum_base/sim_node.py'],
                          check=True, capture_output=True, text=True).stdout
    text = text.replace('from .', 'from mecanum_base.')
    path = os.path.join(tempfile.mkdtemp(prefix='bench_sim_'), 'baseline_sim_node.py')
    with open(path, 'w') as f:
        f.write(text)
    return path


class Baseline(NodeProcess):
    """Today's node (BASELINE) as a process: the same arguments as mecanum_sim."""

    script = None

    def __init__(self, namespace, params):
        super().__init__('mecanum_sim', namespace=namespace, params=params)
        # NodeProcess started the installed executable: start the baseline instead
        self.proc.kill()
        self.proc.wait()
        args = [sys.executable, Baseline.script] + self.args[1:]
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT,
                                     env=ros_env(), stdin=subprocess.DEVNULL)


CEILING = '--ceiling'  # the ceiling: typed messages, as plain rclpy code publishes them
CEILING_BYTES = '--ceiling-bytes'  # the same as serialized bytes, refilled (wire)


def _ceiling_main(seconds, serialized=False):
    """
    Publish as the ceiling does: a bare rclpy process, the node's messages per period.

    Per 10 ms feedback period, as fast as it can: a Clock, a JointState of four joints and
    an Odometry, each refilled and published as plain rclpy code does (default, checked
    message fields); no physics, no executor. The bench counts its /clock as the node's.
    serialized: the same three messages as bytes instead, refilled from mecanum_base.io.wire
    and published raw, as mecanum_sim publishes them.
    """
    rclpy.init()
    node = rclpy.create_node('bench_ceiling')
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    states_pub = node.create_publisher(JointState, 'wheel_states', 10)
    truth_pub = node.create_publisher(OdometryMsg, 'ground_truth', 10)
    states = JointState(name=['a', 'b', 'c', 'd'])
    truth = OdometryMsg()
    truth.header.frame_id, truth.child_frame_id = 'odom', 'base_link'
    w = [1.0, 2.0, 3.0, 4.0]
    ns, end = 0, time.monotonic() + seconds
    if serialized:
        clock_wire, states_wire = ClockWire(), JointStateWire(states.name)
        truth_wire = OdometryWire('odom', 'base_link')
        while time.monotonic() < end and rclpy.ok():
            ns += 10_000_000
            clock_pub.publish(clock_wire.message(ns))
            states_pub.publish(states_wire.message(ns, w, w, w))
            truth_pub.publish(truth_wire.message(ns, 1.0, 2.0, 0.0, 0.1, 0.2, 0.3))
    while time.monotonic() < end and rclpy.ok():
        ns += 10_000_000
        stamp = TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        clock_pub.publish(Clock(clock=stamp))
        states.position, states.velocity, states.effort = w, w, w
        states.header.stamp = stamp
        states_pub.publish(states)
        truth.header.stamp = stamp
        truth.pose.pose.position.x, truth.pose.pose.position.y = 1.0, 2.0
        truth.pose.pose.orientation.z, truth.pose.pose.orientation.w = 0.0, 1.0
        truth.twist.twist.linear.x, truth.twist.twist.linear.y = 0.1, 0.2
        truth.twist.twist.angular.z = 0.3
        truth_pub.publish(truth)
    node.destroy_node()
    rclpy.try_shutdown()


class DemoCommands:
    """
    Wheel commands along the demo path, by the simulated time on /clock.

    Subscribed to /clock in the bench's test node: at each segment of mecanum_base.tools.demo.PATH
    (again and again) one command, the segment's wheel speeds (the sim's command_timeout is
    off in these runs, so one command per segment holds). Returns nothing; counts /clock.
    """

    def __init__(self, test, namespace):
        self.pub = test.publisher(Float64MultiArray, namespace + '/wheel_commands')
        self.kin = MecanumKinematics(0.05, 0.2, 0.15)
        self.ends = np.cumsum([d for _, d, _ in PATH])
        self.segment = None
        self.t0 = None

    def __call__(self, msg):
        t = stamp_to_sec(msg.clock)
        self.t0 = t if self.t0 is None else self.t0
        i = int(np.searchsorted(self.ends, (t - self.t0) % self.ends[-1], side='right'))
        i = min(i, len(PATH) - 1)
        if i != self.segment:
            self.segment = i
            w = self.kin.inverse(*PATH[i][2])
            self.pub.publish(Float64MultiArray(data=[float(x) for x in w]))


CLOCK = Dispatch()  # subscribed once (destroying a subscription under the spin is a race)
CLOCK_POLL = 0.005  # the bench takes the newest /clock this often [wall s]


class ClockReader:
    """
    The bench's reader of /clock: as rclpy's TimeSource subscribes (best effort, depth 1).

    Its own node and executor, spun in a thread that takes the newest message every
    CLOCK_POLL of wall time, to CLOCK. A Python subscriber taking every message (at 100x
    real time, 10,000 a second) uses a whole core: on two cores it took the one that the
    node's physics process runs on, and measured the machine rather than the node. This one
    uses some 0.1-0.2 of a core (its DDS thread still receives every message).
    """

    def __init__(self):
        self.node = rclpy.create_node('bench_clock_reader')
        self.node.create_subscription(Clock, '/clock', CLOCK, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop.is_set() and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.0)
            self._stop.wait(CLOCK_POLL)

    def close(self):
        """Stop taking /clock; destroy the node."""
        self._stop.set()
        self.thread.join(5.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def node_rtf(test, seconds, params, label, process=NodeProcess):
    """
    Real-time factor of a sim node at real_time_factor 0, feedback 100 Hz, on the demo path.

    The /clock it publishes is counted in this process (its simulated time over the wall
    time between the first and the last message received); the demo path's commands come
    from this process too, by that clock. process is NodeProcess (mecanum_sim), Baseline
    (today's node) or CEILING, CEILING_BYTES (the bare publisher: no physics, no commands).
    """
    ns = '/bench_sim_%s_%d' % (label, os.getpid())
    clock = Collector()
    CLOCK.to = [clock]
    ceiling = process in (CEILING, CEILING_BYTES)
    if ceiling:
        sim = subprocess.Popen([sys.executable, __file__, process, str(seconds + 2.0)],
                               env=ros_env(), stdin=subprocess.DEVNULL)
    else:
        commands = DemoCommands(test, ns)
        CLOCK.to.append(commands)
        sim = process('mecanum_sim', namespace=ns, params=dict(
            AS_FAST_AS_POSSIBLE, command_timeout=0.0, **params)) if process is NodeProcess \
            else process(ns, dict(AS_FAST_AS_POSSIBLE, command_timeout=0.0, **params))
    try:
        assert clock.wait_count(10, timeout=60.0), \
            'no /clock from %s' % ('the ceiling' if ceiling else sim.output())
        time.sleep(1.0)  # past the start-up
        clock.clear()
        time.sleep(seconds)
        with clock.cond:
            msgs, times = list(clock.messages), list(clock.times)
        t = [stamp_to_sec(m.clock) for m in msgs]
        # A loaded bench may still hold a backlog of the last run's /clock: this run's sim
        # is the increasing series after the last step back.
        back = [k for k in range(1, len(t)) if t[k] < t[k - 1]]
        if back:
            t, times = t[back[-1]:], times[back[-1]:]
        if len(t) < 2:
            tail = sim.output()[-2000:] if not ceiling else ''
            print('  %s: no /clock in the window: %s' % (label, tail))
            return 0.0
        rtf = (t[-1] - t[0]) / (times[-1] - times[0])
    finally:
        if ceiling:
            sim.wait()  # it ends by itself, `seconds` after it started
        else:
            sim.stop()
        CLOCK.to = []  # the next run counts its own clock only
    return rtf


def feedback_jitter(test, seconds, process):
    """
    At real_time_factor 1 (publish_clock), the interval between wheel_states as received here.

    Returns (p50, p99, max) of the intervals [ms], over `seconds` after a second of start-up.
    """
    ns = '/bench_jitter_%d_%d' % (os.getpid(), int(time.monotonic() * 1000) % 100000)
    states = test.collect(JointState, ns + '/wheel_states', depth=1000)
    params = {'publish_clock': True, 'real_time_factor': 1.0}
    sim = process('mecanum_sim', namespace=ns, params=params) if process is NodeProcess \
        else process(ns, params)
    try:
        assert states.wait_count(10, timeout=20.0)
        time.sleep(1.0)
        states.clear()
        time.sleep(seconds)
        with states.cond:
            times = np.array(states.times)
    finally:
        sim.stop()
    gaps = np.diff(times) * 1e3
    return float(np.percentile(gaps, 50)), float(np.percentile(gaps, 99)), float(gaps.max())


def node_rtf_reported(test, seconds):
    """Measure the same from the sim's own /diagnostics (the bench still reads /clock)."""
    ns = '/bench_sim_diag_%d' % os.getpid()
    diags = test.collect(DiagnosticArray, '/diagnostics', depth=100)
    sim = NodeProcess('mecanum_sim', namespace=ns, params=AS_FAST_AS_POSSIBLE)
    try:
        assert diagnostics(diags, ns + '/mecanum_sim', timeout=20.0) is not None, sim.output()
        time.sleep(seconds + 1.0)
        with diags.cond:
            got = [(t, float(kv.value)) for m, t in zip(diags.messages, diags.times)
                   for st in m.status if st.name == ns + '/mecanum_sim'
                   for kv in st.values if kv.key == 'sim_time']
        (t0, s0), (t1, s1) = got[0], got[-1]
        return (s1 - s0) / (t1 - t0)
    finally:
        sim.stop()


def main():
    """Run the benchmark and write bench/results_sim.md."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seconds', type=float, default=3.0, help='wall time per measurement')
    ap.add_argument('--out', default=os.path.join(REPO, 'bench', 'results_sim.md'))
    args = ap.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    fast, general, rk4, gap = pure_model(args.seconds)
    print('pure model: fast path %.0f steps/s (%.0fx real time at 1 kHz), general path %.0f '
          '(%.0fx), plain RK4 %.0f (%.0fx); fast/RK4 %.1fx, general/RK4 %.1fx; '
          'RK4 vs exact |dqd| %.2e rad/s at 0.2 s'
          % (fast, fast / 1e3, general, general / 1e3, rk4, rk4 / 1e3, fast / rk4,
             general / rk4, gap), flush=True)
    # Three rounds, the models interleaved, the best rate of each: the machine is shared,
    # and a round that another process slowed down says nothing about the model.
    best = {}
    for _ in range(ROUNDS):
        for label, params in DEMO_MODELS:
            rate, share = demo_path(args.seconds / ROUNDS, **params)
            best[label] = max(best.get(label, (0.0, share)), (rate, share))
    demo = [(label,) + best[label] for label, _ in DEMO_MODELS]
    for label, rate, share in demo:
        print('demo path, %s: %.0f steps/s (%.0fx real time at 1 kHz), %.2f x paper, '
              '%.1f x RK4; %.2f %% of the steps on the general path'
              % (label, rate, rate / 1e3, rate / demo[0][1], rate / rk4, 100 * share),
              flush=True)
    Baseline.script = baseline_node()
    rclpy.init()
    test = TestNode('bench_sim')
    reader = ClockReader()
    node_best, jitter = {}, {'new': [], 'baseline': []}
    try:
        reported = node_rtf_reported(test, args.seconds)
        # Rounds, interleaved: the ceiling (typed, then as bytes), then each model in today's
        # node and the new one; the best of each (the machine is shared). Then the jitter at
        # real time, both nodes.
        for k in range(NODE_ROUNDS):
            runs = [('ceiling', {}, CEILING), ('ceiling, bytes', {}, CEILING_BYTES)] + [
                (who + ': ' + label, params, process) for label, params in NODE_MODELS
                for who, process in (('new', NodeProcess), ('baseline', Baseline))[
                    ::1 if k % 2 == 0 else -1]]
            for key, params, process in runs:
                label = '_'.join(''.join(c if c.isalnum() else ' ' for c in key).split())
                rtf = node_rtf(test, args.seconds, params, label, process)
                node_best[key] = max(node_best.get(key, 0.0), rtf)
                print('  %s: real-time factor %.1f' % (key, rtf), flush=True)
            pair = (('baseline', Baseline), ('new', NodeProcess))
            for who, process in pair[::1 if k % 2 == 0 else -1]:  # each first in turn
                jitter[who].append(feedback_jitter(test, JITTER_SECONDS, process))
                print('  jitter %s: p50 %.2f ms, p99 %.2f ms, max %.2f ms'
                      % ((who,) + jitter[who][-1]), flush=True)
    finally:
        reader.close()
        test.close()
        rclpy.try_shutdown()
    ceiling, raw = node_best['ceiling'], node_best['ceiling, bytes']
    pure = {label: rate / 1e3 for label, rate, _ in demo}  # x real time at 1 kHz
    print('node: the bare publisher reaches %.1f x real time (the ceiling), %.1f publishing '
          'serialized bytes (%.2f of the ceiling)' % (ceiling, raw, raw / ceiling), flush=True)
    for label, _ in NODE_MODELS:
        new, old = node_best['new: ' + label], node_best['baseline: ' + label]
        print('node, %s: %.1f (%.2f of the ceiling), the old node %.1f (%.2f)'
              % (label, new, new / ceiling, old, old / ceiling), flush=True)
    print('node, paper: %.1f, at rest (sim_time in its /diagnostics)'
          % reported, flush=True)
    load = os.getloadavg()
    cmd = 'bash bench/run sim.py' + (' --seconds %g' % args.seconds
                                     if args.seconds != 3.0 else '')
    lines = header('mecanum_sim speed', cmd) + [
        'Pure model: ESCs + exact ZOH model + true pose, one robot, physics_rate 1 kHz; the '
        'baseline is the same step with RK4 instead of the exact discretization, same run.',
        '',
        '| what | physics steps/s | x real time at 1 kHz | vs plain RK4 |',
        '|---|---|---|---|',
        '| fast path (unsaturated period as one product) | %.0f | %.0f | %.1fx |'
        % (fast, fast / 1e3, fast / rk4),
        '| general path (step by step) | %.0f | %.0f | %.1fx |'
        % (general, general / 1e3, general / rk4),
        '| plain RK4 step | %.0f | %.0f | 1.0x |' % (rk4, rk4 / 1e3),
        '',
        'RK4 at 1 kHz differs from the exact step by %.1e rad/s in wheel speed after 0.2 s of '
        'the step response.' % gap,
        '',
        'The demo path (its segments as setpoint steps, no limits) at 1 kHz, each '
        'dynamics_model, ESCs and true pose included; same run, the best of %d interleaved '
        'rounds:' % ROUNDS,
        '',
        '| model | physics steps/s | x real time at 1 kHz | vs paper | vs plain RK4 | '
        'general-path steps |',
        '|---|---|---|---|---|---|',
    ] + ['| %s | %.0f | %.0f | %.2fx | %.1fx | %.2f %% |'
         % (label, rate, rate / 1e3, rate / demo[0][1], rate / rk4, 100 * share)
         for label, rate, share in demo] + [
        '',
        'The node on the demo path (its wheel commands sent by the simulated time on '
        '/clock), publish_clock, real_time_factor 0, feedback 100 Hz: real-time factor (the '
        'simulated time on /clock over the wall time, counted in the bench process), against '
        'the publish ceiling, a bare rclpy process publishing the same three messages per '
        'feedback period (Clock, JointState, Odometry; plain rclpy, default checked message '
        'fields, no physics) with the same reader of /clock (best effort, depth 1, the newest '
        'taken every %g ms: see the notes); for reference the same bare '
        'publisher sending the three messages as serialized bytes, refilled per period from '
        "mecanum_base.io.wire as the node does (what the node's publishing costs without its "
        'physics); and the old node (commit %s, typed messages, run from git beside the new '
        'one). Same run, the best of %d interleaved rounds:' % (
            CLOCK_POLL * 1e3, BASELINE, NODE_ROUNDS),
        '',
        '| dynamics_model | node: real-time factor | node / ceiling | the old node | '
        'old / ceiling | bound: min(P, R) / C |',
        '|---|---|---|---|---|---|',
        '| bare publisher (the ceiling, C) | %.1f | 1.00 | | | |' % ceiling,
        '| bare publisher of serialized bytes (R) | %.1f | %.2f | | | |' % (raw, raw / ceiling),
    ] + ['| %s | %.1f | %.2f | %.1f | %.2f | %.2f |' % (
        label, node_best['new: ' + label], node_best['new: ' + label] / ceiling,
        node_best['baseline: ' + label], node_best['baseline: ' + label] / ceiling,
        min(pure[label], raw) / ceiling)
        for label, _ in NODE_MODELS] + [
        '',
        'The bound: at real_time_factor 0 the node steps its physics in a process of its own '
        '(mecanum_base.physics.fleet_process), a few feedback periods ahead, while it publishes '
        'the '
        'last ones as serialized bytes, as the bytes row does: on two cores it reaches at '
        'most the slower of the two, min(P, R), P the real-time multiple of the pure model on '
        'the demo path (above), R the bytes row: a fraction min(P, R) / C of the ceiling. The '
        'bench, the DDS threads and the hand-over between the processes share the same two '
        'cores. (The old node, one process publishing typed messages as the ceiling does, '
        'is bound by P C / (P + C).)',
        '',
        'mecanum_sim, paper, at rest, the bench still reading its /clock: %.1f x real time '
        '(sim_time in its '
        '/diagnostics over the wall).' % reported,
        '',
        'At real time (real_time_factor 1, publish_clock): the interval between wheel_states '
        'as received by the bench over %g s (10 ms nominal), the better of %d rounds, the old '
        'node and the new one interleaved (each first in turn):' % (JITTER_SECONDS, NODE_ROUNDS),
        '',
        '| node | p50 [ms] | p99 [ms] | max [ms] |',
        '|---|---|---|---|',
    ] + ['| %s | %.2f | %.2f | %.2f |' % ((name,) + min(jitter[who], key=lambda j: j[1]))
         for who, name in (('baseline', 'the old node (%s)' % BASELINE), ('new', 'mecanum_sim'))
         ] + [
        '',
        'Targets: on the demo path roller_contact >= 100x real time, the paper model '
        '>= 400x; the node >= 0.7 of the publish ceiling in every model (>= 0.5 with '
        'roller_contact at mu 0.3), its p99 feedback interval at real time no worse than '
        'that of the old node.',
        '',
        'Load: the machine was shared during this run (load average %.1f, %.1f, %.1f at its '
        'end over 1, 5, 15 min, on %d cores): the figures are noisy, the ratios within one '
        'round less so.' % (load + (os.cpu_count(),)),
        '',
    ] + NOTES
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('wrote', args.out)


NOTES = [
    '## Notes: where the time of the node went',
    '',
    'Measured inside the process: the node class made as mecanum_sim makes it (publish_clock, '
    'real_time_factor 0, feedback 100 Hz, one robot driven at a constant twist), each part '
    "called 3000 times, the thread's CPU time per feedback period, the best of 5 (CPU "
    'time, not wall time: the machine was shared, load average 3-6 on 2 cores); cProfile '
    'for the split of the publishing. Before: the node publishing typed messages (built '
    'once, refilled with unchecked fields); after: the same node publishing bytes (wire).',
    '',
    '| per feedback period [us] | paper | rigid_body | roller_contact, mu 0.8 | '
    'roller_contact, mu 0.3 |',
    '|---|---|---|---|---|',
    '| physics (fleet.advance) | 19.5 | 38.2 | 45.8 | 43.0 |',
    '| publishing the three messages, before (typed) | 25.9 | 25.7 | 25.9 | 29.0 |',
    '| publishing the three messages, after (bytes) | 11.4 | 12.0 | 12.9 | 11.8 |',
    '| the whole period in the tick loop, before | 53.3 | 74.4 | 80.5 | 80.8 |',
    '| the whole period in the tick loop, after | 36.9 | 58.0 | 61.6 | 61.2 |',
    '',
    "- Before, the publishing was half the node's time or more: the three publish calls of "
    'rclpy, in C, converting each Python message into its C struct and serializing it '
    '(rclpy.serialization.serialize_message of the three alone: 18 us; the same three '
    'published as bytes: 3.8 us, in a tight loop), and filling the messages in Python. '
    "The publish call holds the GIL, so this time adds to the physics'.",
    '- Changed: each feedback message is kept as its CDR bytes (mecanum_base.io.wire: laid out '
    'once from its frame ids and joint names, again only when those change), refilled per '
    'period with struct.pack_into at fixed offsets (the stamp, the joint values, the pose '
    'and twist) and published as bytes, which rclpy sends as they are. What subscribers '
    "receive is the same message (the tests compare the bytes with serialize_message's).",
    "- After (paper), of the 11.4 us of publishing: the three publish calls 3.8 us (rclpy's "
    'publish_raw 1.9 us, its Python wrapper the rest), refilling the three byte templates '
    '2.2 us, the feedback arrays (fleet.feedback, tolist) and the twist 2 us, the loop and '
    "the stamp the rest. The node's own code is now a small part of the period: the "
    'physics is 55-75 % of it.',
    '- The whole period costs 5-8 us more than its physics and publishing measured apart: '
    'interleaved, each runs with caches the other has used. The per-period bookkeeping of '
    "the tick (the watchdog, the chunk's time, context.ok() every 16th period) is below "
    '0.5 us; the executor, once per 20 ms chunk, nothing measurable.',
    '- A reader on /clock costs the publisher, in the kernel: each DDS write to it wakes '
    'threads. Measured with perf and /proc in one process (the node before the physics '
    'process, paper, 138x): the reliable writer signals its event thread (dds.ev) on every '
    'sample, 46,000 voluntary and 50,000 involuntary context switches a second, a third of '
    "the node's CPU in finish_task_switch; Fast DDS's shared-memory transport posts a "
    "semaphore to the reader's listening thread per message (sem_post, a futex wake: 12 % "
    "of the node's CPU). A best-effort /clock writer took the first away and gained the "
    'node 3 %, and the ceiling as much (it pays the same writes), so the ratio did not move.',
    "- The bench's reader was the bigger cost: a Python subscriber taking every /clock, as "
    'this bench first had it, used 0.9-1.0 of a core at every rate measured (the ceiling '
    'and every model), so on two cores the node had one, and its physics and its '
    "publishing shared it. Threads do not help there: rclpy's publish holds the GIL (a "
    'Python thread beside a publishing loop ran at half speed; the two together got 1.07 '
    'of a core), and a publish that releases it (rcl through ctypes) starved beside a busy '
    'thread (5,000 publishes in 2 s against 270,000 alone): it waits for the GIL after '
    "every call. The bench now reads /clock as a node on sim time subscribes to it (rclpy's "
    'TimeSource: best effort, depth 1), the newest message every %g ms: 0.1-0.2 of a '
    'core. The ceiling reads the same.' % (CLOCK_POLL * 1e3),
    '- Changed: at real_time_factor 0 (owning /clock, on more than one core) mecanum_sim '
    'moves its fleet into a spawned worker process (mecanum_base.physics.fleet_process) that '
    'steps '
    'it in batches of 16 feedback periods, at most 3 batches ahead of what the node has '
    "published, and sends each period back as float64 bytes: bit for bit the fleet's "
    '(test_fleet_process, and test_sim at the node). Commands and parameters go with the '
    'credit for a batch and take effect from a fixed batch on. Measured with the polled '
    'reader in one run each, the node in one process against the node with the physics '
    'process, of the ceiling: paper 0.71 and 1.35, rigid_body 0.52 and 0.86, '
    'roller_contact 0.45 and 0.69, at mu 0.3 0.38 and 0.52.',
    '- Where it is bound now, by /proc at roller_contact mu 0.8 (150x): the worker uses a '
    'whole core (the pure model costs 49 us per period on the demo path, the hand-over and '
    'the outputs some 5 us more), the node half a core (publishing); roller_contact is as '
    'fast as its physics on one core. rigid_body and paper are bound by the two cores '
    "shared by the node's publishing, its worker, the bench's reader and the DDS threads.",
]

if __name__ == '__main__':
    if len(sys.argv) == 3 and sys.argv[1] in (CEILING, CEILING_BYTES):
        _ceiling_main(float(sys.argv[2]), serialized=sys.argv[1] == CEILING_BYTES)
    else:
        main()
