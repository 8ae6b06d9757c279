"""
Latency and CPU of mecanum_driver against a bare rclpy relay, measured in the same run.

Run:  bash bench/run latency.py     (or, in the venv: python bench/latency.py)

- One-way latency cmd_vel -> wheel_commands: this process publishes a Twist to the
  installed driver (a process of its own) and times the wheel command that comes back; the
  floor is bench/relay.py, a subscription that republishes a Float64MultiArray, timed the
  same way (the same two hops between processes). 2000 samples at 100 Hz and at 1 kHz,
  median and p99 of both and their ratios, for each executor the nodes can spin in.
- CPU: the driver's CPU share with 50 Hz commands plus 100 Hz wheel feedback, against the
  relay's with the same 150 messages per second in, per message; 30 s each, in alternating
  blocks of 10 s.
Results go to bench/results_latency.md.
"""

import argparse
import os
import subprocess
import sys
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from geometry_msgs.msg import Twist  # noqa: E402
from mecanum_base.ros.runtime import make_executor  # noqa: E402
from mecanum_base.tools.harness import NodeProcess, ros_env, TestNode, wait_until  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from report import header  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

R = 0.05  # wheel_radius in config/mecanum_base.yaml
STEP = 1e-3  # m/s per sample id in the encoded command
NAMES = ['front_right_wheel_joint', 'front_left_wheel_joint',
         'rear_left_wheel_joint', 'rear_right_wheel_joint']


class Relay:
    """bench/relay.py as a process of its own."""

    def __init__(self, namespace, executor):
        env = ros_env()
        env['MECANUM_BASE_EXECUTOR'] = executor
        self.proc = subprocess.Popen(
            [sys.executable, os.path.join(REPO, 'bench', 'relay.py'),
             '--ros-args', '-r', '__ns:=' + namespace],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.pid = self.proc.pid

    def stop(self):
        """Stop the relay with SIGINT."""
        self.proc.send_signal(2)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def cpu_seconds(pid):
    """User + system CPU time of a process so far, in seconds."""
    with open('/proc/%d/stat' % pid) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Arrivals:
    """First arrival time of each sample id."""

    def __init__(self, decode):
        self.decode = decode
        self.t = {}

    def __call__(self, msg):
        now = time.perf_counter()
        i = self.decode(msg)
        if i is not None and i not in self.t:
            self.t[i] = now


def encode_twist(i):
    """Sample id -> a Twist the driver turns into a distinct wheel command."""
    m = Twist()
    m.linear.x = (i % 1000 + 1) * STEP
    m.linear.y = (i // 1000) * STEP
    return m


def decode_wheels(msg):
    """Wheel command -> the sample id it answers (w1 = (vx + vy)/r, w2 = (vx - vy)/r)."""
    w1, w2 = msg.data[0], msg.data[1]
    vx, vy = R * (w1 + w2) / 2.0, R * (w1 - w2) / 2.0
    if vx <= 0.0:
        return None
    return int(round(vy / STEP)) * 1000 + int(round(vx / STEP)) - 1


def measure(publish, encode, arrivals, rate, n):
    """Publish n samples at rate; return latencies (s) of those that came back."""
    sent = {}
    period = 1.0 / rate
    start = time.perf_counter() + 0.05
    for i in range(n):
        target = start + i * period
        delay = target - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        msg = encode(i)
        sent[i] = time.perf_counter()
        publish(msg)
    wait_until(lambda: len(arrivals.t) >= n, timeout=5.0)
    lat = [arrivals.t[i] - sent[i] for i in sent if i in arrivals.t]
    return np.array(lat), n - len(lat)


def latency_pair(test, executor, rates, n, ns):
    """Latency of the driver and of the relay, for one executor."""
    env_executor = {'MECANUM_BASE_EXECUTOR': executor}
    os.environ.update(env_executor)
    driver = NodeProcess('mecanum_driver', namespace=ns + '/driver',
                         params={'cmd_vel_timeout': 0.0, 'max_wheel_speed': 1000.0})
    relay = Relay(ns + '/relay', executor)
    results = {}
    try:
        cmd = test.publisher(Twist, ns + '/driver/cmd_vel', depth=100)
        relay_in = test.publisher(Float64MultiArray, ns + '/relay/relay_in', depth=100)
        d_arr = Arrivals(decode_wheels)
        r_arr = Arrivals(lambda m: int(m.data[0]))
        test.node.create_subscription(Float64MultiArray, ns + '/driver/wheel_commands',
                                      d_arr, 100)
        test.node.create_subscription(Float64MultiArray, ns + '/relay/relay_out', r_arr, 100)
        assert test.wait_for_subscribers(cmd) and test.wait_for_subscribers(relay_in)
        assert test.wait_for_publishers(ns + '/driver/wheel_commands')
        assert test.wait_for_publishers(ns + '/relay/relay_out')
        time.sleep(0.5)
        for rate in rates:
            # Interleave in blocks so that drift in the machine's load hits both alike.
            lat = {'driver': [], 'relay': []}
            lost = {'driver': 0, 'relay': 0}
            block = max(200, n // 5)
            for b in range(0, n, block):
                d_arr.t.clear()
                r_arr.t.clear()
                m = min(block, n - b)
                x, k = measure(cmd.publish, encode_twist, d_arr, rate, m)
                lat['driver'].append(x)
                lost['driver'] += k
                x, k = measure(relay_in.publish,
                               lambda i: Float64MultiArray(data=[float(i), 0.0, 0.0, 0.0]),
                               r_arr, rate, m)
                lat['relay'].append(x)
                lost['relay'] += k
            results[rate] = {k: (np.concatenate(v), lost[k]) for k, v in lat.items()}
    finally:
        driver.stop()
        relay.stop()
    return results


def cpu_pair(test, executor, seconds, ns):
    """CPU share of the driver (50 Hz cmd_vel + 100 Hz feedback) and of the relay (150/s)."""
    os.environ['MECANUM_BASE_EXECUTOR'] = executor
    driver = NodeProcess('mecanum_driver', namespace=ns + '/cdriver')
    relay = Relay(ns + '/crelay', executor)
    try:
        cmd = test.publisher(Twist, ns + '/cdriver/cmd_vel')
        fb = test.publisher(JointState, ns + '/cdriver/wheel_states')
        relay_in = test.publisher(Float64MultiArray, ns + '/crelay/relay_in')
        assert test.wait_for_subscribers(cmd) and test.wait_for_subscribers(fb)
        assert test.wait_for_subscribers(relay_in)
        time.sleep(1.0)

        def drive(publishers_per_tick, ticks, rate):
            start = time.perf_counter()
            for k in range(ticks):
                delay = start + k / rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                for publish, make in publishers_per_tick(k):
                    publish(make())

        clock = test.node.get_clock()
        twist = Twist()
        twist.linear.x = 0.3
        w = 0.3 / R

        def feedback(k):
            m = JointState(name=NAMES, position=[w * k / 100.0] * 4, velocity=[w] * 4)
            m.header.stamp = clock.now().to_msg()
            return m

        def driver_tick(k):
            out = [(fb.publish, lambda: feedback(k))]
            if k % 2 == 0:
                out.append((cmd.publish, lambda: twist))
            return out

        msg = Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0])

        def share(pid, tick, ticks):
            c0, t0 = cpu_seconds(pid), time.perf_counter()
            drive(tick, ticks, 100.0)
            return cpu_seconds(pid) - c0, time.perf_counter() - t0

        # In alternating blocks, so that drift in the machine's load hits both alike.
        blocks = 3
        ticks = int(seconds * 100 / blocks)
        used = {'driver': [0.0, 0.0], 'relay': [0.0, 0.0]}
        for b in range(blocks):
            for name, pid, tick in (
                    ('driver', driver.pid, lambda k: driver_tick(k + b * ticks)),
                    ('relay', relay.pid,
                     lambda k: [(relay_in.publish, lambda: msg)] * (1 if k % 2 else 2))):
                cpu, wall = share(pid, tick, ticks)
                used[name][0] += cpu
                used[name][1] += wall
        driver_share = used['driver'][0] / used['driver'][1]
        relay_share = used['relay'][0] / used['relay'][1]
    finally:
        driver.stop()
        relay.stop()
    return driver_share, relay_share


def main():
    """Run the benchmark and write bench/results_latency.md."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--samples', type=int, default=2000)
    ap.add_argument('--cpu-seconds', type=float, default=30.0)
    ap.add_argument('--executors', default='events,single')
    ap.add_argument('--out', default=os.path.join(REPO, 'bench', 'results_latency.md'))
    args = ap.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init()
    # The bench's own node spins as the package's do, so that it adds as little as it can
    # to both the driver's figures and the floor's.
    test = TestNode('bench_latency', executor=make_executor())
    rows, cpu_rows = [], []
    try:
        for executor in args.executors.split(','):
            ns = '/bench_%d_%s' % (os.getpid(), executor)
            res = latency_pair(test, executor, (100.0, 1000.0), args.samples, ns)
            for rate, r in res.items():
                (d, dl), (f, fl) = r['driver'], r['relay']
                dm, d99 = np.median(d) * 1e3, np.percentile(d, 99) * 1e3
                fm, f99 = np.median(f) * 1e3, np.percentile(f, 99) * 1e3
                rows.append((executor, rate, len(d), dl, dm, d99, fm, f99, dm / fm, d99 / f99))
                print('%-6s %5.0f Hz  driver median %.3f ms p99 %.3f ms | relay median %.3f ms '
                      'p99 %.3f ms | ratio median %.2f p99 %.2f (lost %d/%d)'
                      % (executor, rate, dm, d99, fm, f99, dm / fm, d99 / f99, dl, fl),
                      flush=True)
            ds, rs = cpu_pair(test, executor, args.cpu_seconds, ns)
            cpu_rows.append((executor, ds, rs, ds / rs))
            print('%-6s CPU driver %.1f %% of a core, relay %.1f %%, per message %.2fx'
                  % (executor, ds * 100, rs * 100, ds / rs), flush=True)
    finally:
        test.close()
        rclpy.try_shutdown()
    write(args, rows, cpu_rows)


def write(args, rows, cpu_rows):
    """Write the results file the README quotes."""
    cmd = 'bash bench/run latency.py'
    if args.samples != 2000:
        cmd += ' --samples %d' % args.samples
    lines = header('mecanum_driver latency and CPU against a bare rclpy relay', cmd) + [
        'Latency: cmd_vel published by the bench process -> wheel_commands received back '
        '(two hops between processes); the relay does the same two hops with no work between.',
        'Targets: median within 1.25x of the relay, p99 within 1.5x; CPU per message '
        'within 2x.',
        '',
        '| executor | rate | samples | driver median ms | driver p99 ms | relay median ms '
        '| relay p99 ms | median ratio | p99 ratio |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    for e, rate, n, lost, dm, d99, fm, f99, rm, r99 in rows:
        lines.append('| %s | %.0f Hz | %d | %.3f | %.3f | %.3f | %.3f | %.2f | %.2f |'
                     % (e, rate, n, dm, d99, fm, f99, rm, r99))
    lines += ['', 'CPU with 50 Hz cmd_vel + 100 Hz wheel_states in (the driver also publishes '
              'a wheel_commands per cmd_vel, a stream tick where none came for a period, and '
              '100 Hz odom); the relay gets the same 150 messages/s; '
              '%.0f s each, in alternating blocks.' % args.cpu_seconds,
              '', '| executor | driver CPU % of a core | relay CPU % | per-message ratio |',
              '|---|---|---|---|']
    for e, ds, rs, ratio in cpu_rows:
        lines.append('| %s | %.1f | %.1f | %.2f |' % (e, ds * 100, rs * 100, ratio))
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('wrote', args.out)


if __name__ == '__main__':
    threading.current_thread().name = 'bench'
    main()
