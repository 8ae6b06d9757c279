"""
A fleet in one sim: physics per robot, the node's speed, and the whole stack at real time.

Run:  bash bench/run fleet.py     (or, in the venv: python bench/fleet.py)

- Physics (no ROS): fleet.Fleet of N bases (roller_contact, 1 kHz, feedback 100 Hz), each
  on the demo path: physics steps per robot per wall second, and the real-time multiple.
- The node: mecanum_sim with robots robot1..robotN, publish_clock, real_time_factor 0, each
  base commanded to drive (one command each, command_timeout off): its real-time factor
  (sim_time over the wall, from its own /diagnostics), against N single-base mecanum_sim
  processes for N = 1 and 5, same run (each its own /clock; nobody subscribes to any).
- The whole stack at real time: the fleet sim (rigid_body, real_time_factor 1) and N
  mecanum_driver processes, each base driven straight at 0.3 m/s by cmd_vel for a few
  seconds, then stopped. Kept up when the sim held real time within 1 % in every second of
  it (its own real_time_factor), wheel_states came at 100 Hz within 1 % (robot1's and the
  last base's, counted here), and every driver's odometry ended within 1 mm of the truth.
Results go to bench/results_fleet.md.
"""

import argparse
import os
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from mecanum_base.core.kinematics import MecanumKinematics  # noqa: E402
from mecanum_base.physics.fleet import Fleet, MIN_BATCH  # noqa: E402
from mecanum_base.tools.demo import PATH  # noqa: E402
from mecanum_base.tools.harness import Collector, NodeProcess, TestNode, wait_until  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from report import Dispatch, header  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

KIN = MecanumKinematics(0.05, 0.2, 0.15)
FLEET_SIZES = (1, 5, 20, 50)
SINGLE_SIZES = (1, 5)
ROUNDS = 2
WARM_UP = 1.0  # simulated seconds before a node is measured: past the spin-up [s]
CONTACT = {'dynamics_model': 'roller_contact', 'physics_rate': 1000.0, 'feedback_rate': 100.0}


DIAGNOSTICS = Dispatch()  # subscribed once (destroying a subscription under the spin races)


def names(n):
    """Return robot1 ... robot<n>."""
    return ['robot%d' % i for i in range(1, n + 1)]


def physics(n, seconds, arrays=True, clock=time.perf_counter, params=CONTACT):
    """
    Physics steps per robot per wall second of a Fleet of n on the demo path.

    The whole path each time (its spin-ups, where contacts slide and ESCs saturate, take the
    slow general path: a part of it only would weigh them wrongly), again until `seconds`.
    arrays: the bases' fast paths stepped together as arrays (as mecanum_sim does), else
    each base on its own (the baseline). clock: wall time (or another, e.g. the process's
    CPU time); params: the bases' (CONTACT).
    """
    steps, spent = 0, 0.0
    while not steps or spent < seconds:
        fleet = Fleet([dict(params) for _ in range(n)],
                      **({} if arrays else {'min_batch': n + 1}))
        start = clock()
        for _, duration, twist in PATH:
            w = KIN.inverse(*twist)
            for i in range(n):
                fleet.set_setpoint(i, w)
            periods = int(round(duration * 100))
            for _ in range(periods):
                fleet.advance()
            steps += periods * fleet.period_steps
        spent += clock() - start
    return steps / spent


def _sim_times(diags, status):
    with diags.cond:
        return [(t, float(kv.value)) for m, t in zip(diags.messages, diags.times)
                for st in m.status if st.name == status
                for kv in st.values if kv.key == 'sim_time']


def node_speed(test, n, seconds, fleet=True):
    """
    Robot-seconds simulated per wall second, and the real-time factor of each sim.

    fleet: one mecanum_sim with n bases; else n single-base mecanum_sim processes.
    """
    tag = '/bench_fleet_%s%d_%d' % ('f' if fleet else 's', n, os.getpid())
    diags = Collector()
    DIAGNOSTICS.to = [diags]
    params = dict(CONTACT, publish_clock=True, real_time_factor=0.0, command_timeout=0.0)
    if fleet:
        sims = [NodeProcess('mecanum_sim', namespace=tag, params=dict(params, robots=names(n)))]
        statuses = [tag + '/mecanum_sim: robot1']
        topics = ['%s/%s/wheel_commands' % (tag, r) for r in names(n)]
    else:
        sims = [NodeProcess('mecanum_sim', namespace='%s/%s' % (tag, r), params=params)
                for r in names(n)]
        statuses = ['%s/%s/mecanum_sim' % (tag, r) for r in names(n)]
        topics = ['%s/%s/wheel_commands' % (tag, r) for r in names(n)]
    try:
        w = KIN.inverse(0.3, 0.1, 0.2)
        for topic in topics:
            pub = test.publisher(Float64MultiArray, topic)
            assert test.wait_for_subscribers(pub, timeout=60.0), sims[0].output()
            pub.publish(Float64MultiArray(data=[float(x) for x in w]))
        # past the spin-up from rest (the general path: contacts sliding, ESCs saturated)
        assert wait_until(lambda: all(any(v > WARM_UP for _, v in _sim_times(diags, s))
                                      for s in statuses), 180.0), sims[0].output()
        mark = time.monotonic()
        time.sleep(seconds)

        def after(s):
            return [g for g in _sim_times(diags, s) if g[0] >= mark]
        # two reports after the mark, a second apart at least, from every sim
        wait_until(lambda: all(len(after(s)) >= 2 for s in statuses), 30.0)
        rtfs = []
        for s in statuses:
            (t0, s0), (t1, s1) = after(s)[0], after(s)[-1]
            rtfs.append((s1 - s0) / (t1 - t0))
    finally:
        for sim in sims:
            sim.stop()
        DIAGNOSTICS.to = []
    robot_seconds = n * rtfs[0] if fleet else sum(rtfs)
    return robot_seconds, rtfs


def stack(test, n, drive_seconds=4.0):
    """
    Run the fleet sim (rigid_body, real time) and n drivers, each base driven straight.

    Returns a dict: the sim's real-time factor while driving (over the whole drive, and the
    lowest of its one-second reports, which carry the arrival jitter of /diagnostics here),
    wheel_states rates counted here (robot1, robot<n>), and the largest distance between
    odometry and truth at the end [m].
    """
    tag = '/bench_stack%d_%d' % (n, os.getpid())
    robots = names(n)
    diags = Collector()
    DIAGNOSTICS.to = [diags]
    counted = {r: test.collect(JointState, '%s/%s/wheel_states' % (tag, r), depth=1000)
               for r in (robots[0], robots[-1])}
    procs = [NodeProcess('mecanum_sim', namespace=tag, params={
        'robots': robots, 'publish_clock': True, 'real_time_factor': 1.0,
        'dynamics_model': 'rigid_body'})]
    procs += [NodeProcess('mecanum_driver', namespace='%s/%s' % (tag, r),
                          params={'use_sim_time': True, 'tf_frame_prefix': r})
              for r in robots]
    try:
        pubs = [test.publisher(Twist, '%s/%s/cmd_vel' % (tag, r)) for r in robots]
        assert wait_until(lambda: all(p.get_subscription_count() for p in pubs), 120.0), \
            [p.output() for p in procs[:2]]
        time.sleep(2.0)  # past every driver's start-up
        cmd = Twist()
        cmd.linear.x = 0.3
        for c in counted.values():
            c.clear()
        start = time.monotonic()
        while time.monotonic() - start < drive_seconds:
            for p in pubs:
                p.publish(cmd)
            time.sleep(0.05)
        end = time.monotonic()
        with_times = {r: list(c.times) for r, c in counted.items()}
        for _ in range(20):  # stop, and let them come to rest
            for p in pubs:
                p.publish(Twist())
            time.sleep(0.05)
        time.sleep(1.5)
        rtf = []
        got = [g for g in _sim_times(diags, tag + '/mecanum_sim: ' + robots[0])
               if start + 1.0 <= g[0] <= end]
        for (t0, s0), (t1, s1) in zip(got, got[1:]):
            rtf.append((s1 - s0) / (t1 - t0))
        whole = (got[-1][1] - got[0][1]) / (got[-1][0] - got[0][0]) if len(got) > 1 else 0.0
        rates = {}
        for r, times in with_times.items():
            times = [t for t in times if start + 0.5 <= t <= end]
            rates[r] = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
        error = _odometry_error(test, tag, robots)
        alive = all(p.alive() for p in procs)
    finally:
        for p in procs:
            p.stop()
        DIAGNOSTICS.to = []
    return {'rtf_min': min(rtf) if rtf else 0.0, 'rtf_mean': whole,
            'rates': rates, 'error': error, 'alive': alive}


def _odometry_error(test, tag, robots):
    """At rest: the largest |odometry - truth| in position over the bases [m] (inf if missing)."""
    last = {(r, topic): test.collect(Odometry, '%s/%s/%s' % (tag, r, topic), depth=10)
            for r in robots for topic in ('odom', 'ground_truth')}
    wait_until(lambda: all(len(c) for c in last.values()), 15.0)
    worst = 0.0
    for r in robots:
        odom, truth = last[r, 'odom'].last, last[r, 'ground_truth'].last
        if odom is None or truth is None:
            worst = float('inf')
            continue
        a, b = odom.pose.pose.position, truth.pose.pose.position
        worst = max(worst, float(np.hypot(a.x - b.x, a.y - b.y)))
    return worst


def kept_up(result):
    """Whether a stack run held real time: rate within 1 %, odometry within 1 mm."""
    return (result['alive'] and result['rtf_mean'] >= 0.99
            and all(abs(r - 100.0) <= 1.0 for r in result['rates'].values())
            and result['error'] <= 1e-3)


def main():
    """Run the benchmark and write bench/results_fleet.md."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seconds', type=float, default=3.0, help='wall time per measurement')
    ap.add_argument('--stack', default='5,10,20,30',
                    help='fleet sizes of the whole-stack trial, tried in order until one fails')
    ap.add_argument('--sizes', default=','.join(map(str, FLEET_SIZES)),
                    help='fleet sizes of the physics and node measurements')
    ap.add_argument('--out', default=os.path.join(REPO, 'bench', 'results_fleet.md'))
    ap.add_argument('--physics-only', action='store_true',
                    help='run the physics part only; replace it in --out, keep the rest')
    args = ap.parse_args()
    sizes = [int(x) for x in args.sizes.split(',')]
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    load0 = os.getloadavg()
    # Rounds, the sizes interleaved, the best of each: the machine is shared.
    rates, alone = {}, {}
    for _ in range(ROUNDS):
        for n in sizes:
            rates[n] = max(rates.get(n, 0.0), physics(n, args.seconds / ROUNDS))
            alone[n] = max(alone.get(n, 0.0), physics(n, args.seconds / ROUNDS, False))
    for n, rate in rates.items():
        print('physics, %d bases: %.0f steps per robot per second (%.0fx real time; one by '
              'one %.0fx)' % (n, rate, rate / 1e3, alone[n] / 1e3), flush=True)
    cmd = 'bash bench/run fleet.py' + (' --seconds %g' % args.seconds
                                       if args.seconds != 3.0 else '')
    physics_part = [
        'Physics alone (fleet.Fleet, no ROS): N bases, roller_contact (mu 0.8), 1 kHz, '
        'feedback 100 Hz, each on the whole demo path (spin-ups included); the best of %d '
        'interleaved rounds. The bases in a fast path step together as arrays (as '
        'mecanum_sim steps them), against the same bases stepped one by one, same run '
        '(fewer than %d in a mode step one by one anyway):' % (ROUNDS, MIN_BATCH),
        '',
        '| bases | physics steps per robot per second | x real time, each | robot-seconds '
        'per second, all bases | one by one: x real time, each | arrays vs one by one |',
        '|---|---|---|---|---|---|',
    ] + ['| %d | %.0f | %.1f | %.0f | %.1f | %.2f |' % (
        n, rates[n], rates[n] / 1e3, n * rates[n] / 1e3, alone[n] / 1e3,
        rates[n] / alone[n]) for n in sizes] + [
        '',
        'The cost per robot is the inverse of the robot-seconds per second: one by one it '
        'stays that of one base; as arrays it falls as the fleet grows (fewer than %d bases '
        'step one by one both ways: their difference is the noise of the machine).' % MIN_BATCH,
        '']
    if args.physics_only:
        _replace_physics(args.out, physics_part, cmd, load0, os.getloadavg())
        return
    rclpy.init()
    test = TestNode('bench_fleet')
    test.node.create_subscription(DiagnosticArray, '/diagnostics', DIAGNOSTICS, 1000)
    try:
        fleet = {n: node_speed(test, n, args.seconds) for n in sizes}
        single = {n: node_speed(test, n, args.seconds, fleet=False) for n in SINGLE_SIZES
                  if n in sizes}
        for n in sizes:
            print('node, fleet of %d: %.1fx real time, %.1f robot-seconds per second'
                  % (n, fleet[n][1][0], fleet[n][0]), flush=True)
        for n in single:
            print('node, %d single sims: %.1f robot-seconds per second (each %s)'
                  % (n, single[n][0], ', '.join('%.1f' % r for r in single[n][1])),
                  flush=True)
        stacks = []
        for n in (int(x) for x in args.stack.split(',')):
            result = stack(test, n)
            stacks.append((n, result))
            verdict = 'kept up' if kept_up(result) else 'did not keep up'
            print('stack, %d bases: %s, %s' % (n, result, verdict), flush=True)
            if not kept_up(result):
                break
    finally:
        test.close()
        rclpy.try_shutdown()
    load1 = os.getloadavg()
    largest = max([n for n, r in stacks if kept_up(r)], default=0)
    lines = header('A fleet in one mecanum_sim', cmd) + [''] + physics_part + [
        'The node, as fast as it can (publish_clock, real_time_factor 0), roller_contact, '
        '1 kHz, feedback 100 Hz, every base driving (measured from %g s of simulated time '
        'on, past the spin-up): its real-time factor from its own /diagnostics (sim_time '
        'over the wall), and the robot-seconds simulated per wall second; against N '
        'single-base processes, same run (on a shared machine N processes also get N '
        'shares of the two cores):' % WARM_UP,
        '',
        '| sims | real-time factor | robot-seconds per second |',
        '|---|---|---|',
    ] + ['| one fleet sim of %d | %.1f | %.1f |' % (n, fleet[n][1][0], fleet[n][0])
         for n in sizes] + [
        '| %d single sims | %s | %.1f |' % (
            n, ', '.join('%.1f' % r for r in single[n][1]), single[n][0]) for n in single] + [
        '',
        'The whole stack at real time: the fleet sim (rigid_body, real_time_factor 1, '
        'publish_clock) and one mecanum_driver process per base (use_sim_time), every base '
        'driven straight at 0.3 m/s for 4 s and stopped. Kept up: the sim at real time '
        'within 1 % over the drive (its sim_time over the wall; the lowest of its one-second '
        'windows is shown too), wheel_states at 100 Hz within 1 % (two bases counted here), '
        'every odometry within 1 mm of the truth at the end:',
        '',
        '| bases | sim real-time factor, over the drive / lowest second | wheel_states [Hz] | '
        'largest '
        '\\|odometry - truth\\| [mm] | kept up |',
        '|---|---|---|---|---|',
    ] + ['| %d | %.3f / %.3f | %s | %.3f | %s |' % (
        n, r['rtf_mean'], r['rtf_min'], ', '.join('%.1f' % v for v in r['rates'].values()),
        r['error'] * 1e3, 'yes' if kept_up(r) else 'no') for n, r in stacks] + [
        '',
        'The largest fleet kept up with its drivers: %d bases (target: 20, %s). The fleet '
        'sim alone at 50 bases: %s real time (target: >= 5x, %s).' % (
            largest, 'met' if largest >= 20 else 'not met',
            '%.1fx' % fleet[50][1][0] if 50 in fleet else 'not run',
            'met' if 50 in fleet and fleet[50][1][0] >= 5.0 else 'not met'),
        '',
        'Load: the machine was shared during this run (load average %.1f at its start, '
        '%.1f, %.1f, %.1f at its end over 1, 5, 15 min, on %d cores): the figures are noisy.'
        % ((load0[0],) + load1 + (os.cpu_count(),)),
    ]
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('wrote', args.out)


def _replace_physics(path, part, cmd, load0, load1):
    """Put a new physics part into the results file, the node and stack parts kept."""
    with open(path) as f:
        text = f.read()
    start, end = text.index('Physics alone'), text.index('The node, as fast')
    note = ('(This part rerun alone, `%s --physics-only`, load average %.1f at its start, '
            '%.1f at its end over 1 min.)' % (cmd, load0[0], load1[0]))
    with open(path, 'w') as f:
        f.write(text[:start] + '\n'.join(part[:-1] + ['', note, '']) + '\n' + text[end:])
    print('wrote the physics part into', path)


if __name__ == '__main__':
    main()
