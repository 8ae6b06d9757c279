"""
The CPU mecanum_driver's IMU use costs, per message, against the same driver without it.

Run:  bash bench/run driver_imu.py     (or, in the venv: python bench/driver_imu.py)

Two drivers run side by side, one with imu_topic (the slip detector fed by a 200 Hz IMU,
the traction estimate, the covariances), one without; both get 50 Hz cmd_vel and 100 Hz
wheel_states of a base driving at 0.3 m/s, the first also the IMU's 200 Hz readings of it.
Each driver's CPU is read from /proc over alternating blocks (drift in the machine's load
hits both alike), and divided by the messages it took. Target (issue): the IMU's use at
most 1.3x the CPU per message of the driver without it. Results go to
bench/results_driver_imu.md.
"""

import argparse
import os
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from geometry_msgs.msg import Twist  # noqa: E402
from latency import cpu_seconds, NAMES, R  # noqa: E402
from mecanum_base.ros.runtime import make_executor  # noqa: E402
from mecanum_base.tools.harness import NodeProcess, TestNode  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from report import header  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

TARGET = 1.3
RATE = 200.0  # the IMU's; the bench's tick
NOISE = (0.01, 0.001)  # the readings' noise per sample, m/s^2 and rad/s


def run(test, seconds, blocks, ns):
    """Return {name: (cpu s, wall s, messages in)} of the two drivers."""
    with_imu = NodeProcess('mecanum_driver', namespace=ns + '/imu_driver',
                           params={'imu_topic': 'imu'})
    plain = NodeProcess('mecanum_driver', namespace=ns + '/plain_driver')
    rng = np.random.default_rng(0)
    try:
        pubs = {}
        for name in ('imu_driver', 'plain_driver'):
            pubs[name] = (test.publisher(Twist, '%s/%s/cmd_vel' % (ns, name)),
                          test.publisher(JointState, '%s/%s/wheel_states' % (ns, name)))
            for p in pubs[name]:
                assert test.wait_for_subscribers(p), name
        imu = test.publisher(Imu, ns + '/imu_driver/imu', depth=50)
        assert test.wait_for_subscribers(imu)
        time.sleep(1.0)
        clock = test.node.get_clock()
        twist = Twist()
        twist.linear.x = 0.3
        w = 0.3 / R
        reading = Imu()
        reading.linear_acceleration.z = 9.80665
        used = {'imu_driver': [0.0, 0.0, 0], 'plain_driver': [0.0, 0.0, 0]}
        ticks = int(seconds * RATE / blocks)
        k = 0
        for _ in range(blocks):
            for name, proc in (('imu_driver', with_imu), ('plain_driver', plain)):
                cmd, fb = pubs[name]
                c0, t0 = cpu_seconds(proc.pid), time.perf_counter()
                n = 0
                for i in range(ticks):
                    delay = t0 + i / RATE - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    k += 1
                    stamp = clock.now().to_msg()
                    if name == 'imu_driver':
                        reading.header.stamp = stamp
                        reading.angular_velocity.z = rng.normal(0.0, NOISE[1])
                        reading.linear_acceleration.x = rng.normal(0.0, NOISE[0])
                        reading.linear_acceleration.y = rng.normal(0.0, NOISE[0])
                        imu.publish(reading)
                        n += 1
                    if k % 2 == 0:
                        m = JointState(name=NAMES, position=[w * k / RATE] * 4,
                                       velocity=[w] * 4)
                        m.header.stamp = stamp
                        fb.publish(m)
                        n += 1
                    if k % 4 == 0:
                        cmd.publish(twist)
                        n += 1
                time.sleep(0.2)  # what was sent is taken
                u = used[name]
                u[0] += cpu_seconds(proc.pid) - c0
                u[1] += time.perf_counter() - t0
                u[2] += n
        alive = with_imu.alive() and plain.alive()
    finally:
        with_imu.stop()
        plain.stop()
    assert alive, (with_imu.output(), plain.output())
    return used


def main():
    """Run the benchmark and write bench/results_driver_imu.md."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--blocks', type=int, default=6)
    ap.add_argument('--out', default=os.path.join(REPO, 'bench', 'results_driver_imu.md'))
    args = ap.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init()
    test = TestNode('bench_driver_imu', executor=make_executor())
    try:
        used = run(test, args.seconds, args.blocks, '/bench_%d' % os.getpid())
    finally:
        test.close()
        rclpy.try_shutdown()
    rows = []
    for name in ('plain_driver', 'imu_driver'):
        cpu, wall, n = used[name]
        rows.append((name, cpu / wall, n / wall, cpu / n))
    ratio = rows[1][3] / rows[0][3]
    total = rows[1][1] / rows[0][1]
    print('CPU per message: with the IMU %.1f us, without %.1f us: %.2fx (target <= %.1fx); '
          'CPU share %.2fx' % (rows[1][3] * 1e6, rows[0][3] * 1e6, ratio, TARGET, total))
    write(args, rows, ratio, total)
    return 0 if ratio <= TARGET else 1


def write(args, rows, ratio, total):
    """Write the results file the README quotes."""
    cmd = 'bash bench/run driver_imu.py'
    if args.seconds != 30.0:
        cmd += ' --seconds %g' % args.seconds
    lines = header("mecanum_driver's IMU use: CPU per message, against the driver without",
                   cmd) + [
        'Two drivers in the same run, %g s in %d alternating blocks: both get 50 Hz cmd_vel '
        'and 100 Hz wheel_states; one also a 200 Hz IMU (imu_topic: the slip detector, the '
        'traction estimate, the covariances). Target: at most %.1fx the CPU per message of '
        'the driver without.' % (args.seconds, args.blocks, TARGET),
        '',
        '| driver | CPU % of a core | messages in /s | CPU per message us |',
        '|---|---|---|---|',
    ]
    for name, share, rate, per in rows:
        lines.append('| %s | %.1f | %.0f | %.1f |' % (
            'with imu_topic' if name == 'imu_driver' else 'without', share * 100, rate,
            per * 1e6))
    lines += ['', 'Per message: **%.2fx** (target <= %.1fx). Its CPU share, for its %s '
              'messages against 150: %.2fx.' % (ratio, TARGET, '350', total)]
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('wrote', args.out)


if __name__ == '__main__':
    threading.current_thread().name = 'bench'
    raise SystemExit(main())
