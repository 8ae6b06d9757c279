"""
The faults of a real base, against the installed processes (docs/faults.md lists them).

The test node plays cmd_vel and, where no sim is involved, the wheel feedback (as in
test_driver); the respawn test runs the real sim. A restarted process may take seconds to
be discovered and the one it replaced may still have messages in flight: the tests wait for
messages stamped after a (re)start, never for any message.
"""

import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticStatus
from drivers import _ns, assert_no_jump, assert_pose, D, KIN, NS_PER_S, PERIOD, play, T0_NS
from geometry_msgs.msg import Twist
from mecanum_base.core.clock_watch import WAIT_WARN_NS
from mecanum_base.core.params import BY_NAME
from mecanum_base.tools.harness import diagnostics, NodeProcess, wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from test_odometry import closed_form
from test_sim import _physics_processes

# The fixtures node, diag, driver and clocked (a test node, /diagnostics, drivers of the
# test's own on the wall clock or on the test's /clock) are conftest.py's.

R, MAX_W = D['wheel_radius'], D['max_wheel_speed']


# Stopping --------------------------------------------------------------------------------

@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_zero_command_on_exit(driver, sig):
    """Under a running command: one zero wheel command, delivered before the exit, code 0."""
    d = driver(cmd_vel_timeout=0.0)  # the command holds until the end
    w = KIN.wheel_speeds(0.3, 0.1, 0.5)
    d.send(0.3, 0.1, 0.5)
    assert d.wait_wheels(w) is not None
    d.proc.proc.send_signal(sig)
    code = d.proc.proc.wait(15.0)
    assert code == 0, d.proc.output()
    # the driver waited for our subscription's acknowledgement before it exited: the zero
    # is in our reader already (our executor may take a moment to hand it over)
    assert wait_until(lambda: not any(d.wheels.last.data), 2.0), list(d.wheels.last.data)
    assert 'Traceback' not in d.proc.output()


def test_zero_command_on_node_destruction(test_node, namespace):
    """A driver destroyed in its process (not by a signal) sends the zero command too."""
    from mecanum_base.nodes.driver import MecanumDriver
    from std_msgs.msg import Float64MultiArray
    wheels = test_node.collect(Float64MultiArray, namespace + '/wheel_commands')
    d = MecanumDriver(namespace=namespace)
    try:
        assert test_node.wait_for_publishers(namespace + '/wheel_commands')
        assert wait_until(lambda: d.wheel_pub.get_subscription_count() >= 1)
        cmd = Twist()
        cmd.linear.x = 0.3
        d._on_cmd_vel(cmd)  # as its subscription would: wheel_commands at once
        w = KIN.wheel_speeds(0.3, 0.0, 0.0)
        assert wheels.wait_for(lambda m: np.allclose(m.data, w, rtol=0, atol=1e-12))
    finally:
        d.destroy_node()
    assert wait_until(lambda: not any(wheels.last.data), 2.0), list(wheels.last.data)


@pytest.mark.parametrize('second, delay', [
    (signal.SIGINT, 0.05), (signal.SIGTERM, 0.1), (signal.SIGINT, 0.2), (signal.SIGTERM, 0.3)],
    ids=['SIGINT-0.05s', 'SIGTERM-0.1s', 'SIGINT-0.2s', 'SIGTERM-0.3s'])
def test_any_number_of_signals_while_stopping(driver, second, delay):
    """
    Exit 0 under another signal while stopping, and send the zero once, last.

    Ctrl-C, then a SIGINT or SIGTERM 0.05 to 0.3 s after it (an impatient user, a launch
    escalating): it lands in the clean-up, rclpy's shut-down or the interpreter's exit
    (where a default handler would end the process by the signal, code -2), then a burst
    of both: never the signal's exit code.
    """
    d = driver(cmd_vel_timeout=0.0)  # the command holds until the end
    w = KIN.wheel_speeds(0.3, 0.1, 0.5)
    d.send(0.3, 0.1, 0.5)
    m = d.wait_wheels(w)
    assert m is not None
    proc = d.proc.proc
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)
    time.sleep(max(0.0, start + delay - time.monotonic()))  # the signal's schedule
    for sig in (second, signal.SIGINT, signal.SIGTERM):
        if proc.poll() is None:
            proc.send_signal(sig)
    assert proc.wait(15.0) == 0, d.proc.output()
    assert wait_until(lambda: not any(d.wheels.last.data), 2.0), list(d.wheels.last.data)
    with d.wheels.cond:
        after = d.wheels.messages[d.wheels.messages.index(m):]
    assert [i for i, x in enumerate(after) if not any(x.data)] == [len(after) - 1]
    assert 'Traceback' not in d.proc.output(), d.proc.output()


def test_second_ctrl_c_exits_quietly(driver):
    d = driver()
    d.proc.proc.send_signal(signal.SIGINT)
    d.proc.proc.send_signal(signal.SIGINT)
    assert d.proc.proc.wait(15.0) == 0
    assert 'Traceback' not in d.proc.output(), d.proc.output()


def test_timeout_zero_whatever_the_command_rate(clocked):
    """
    command_rate 1 Hz: the zero comes at cmd_vel_timeout, not at the next tick (up to 1 s).

    The test's clock moves in tenths of the timeout: nothing until the deadline, the zero
    with the clock at it (without the deadline timer it came with the tick at 1 s).
    """
    timeout_ns = round(D['cmd_vel_timeout'] * NS_PER_S)
    d, clock = clocked(command_rate=1.0)
    w = KIN.wheel_speeds(0.2, 0.0, 0.0)
    n = len(d.wheels)
    d.send(0.2, 0.0, 0.0)
    assert d.wheels.wait_count(n + 1)
    for _ in range(10):
        clock.advance(timeout_ns // 10)
    assert d.wheels.wait_count(n + 2)
    with d.wheels.cond:
        msgs = d.wheels.messages[n:]
    assert len(msgs) == 2, [list(m.data) for m in msgs]
    assert np.allclose(msgs[0].data, w, rtol=0, atol=1e-12) and not any(msgs[1].data)


# A clock that stops ------------------------------------------------------------------------

# The bound on the zero after the ROS clock stopped (docs/faults.md): the watchdog runs on the
# steady clock every 20 ms, sees the last tick and the stop each up to a period late, so this
# leaves delivery (the clock's to the driver, the zero's back) 60 ms.
CLOCK_STOP_BOUND = D['cmd_vel_timeout'] + 0.1


def first_zero_after(wheels, m):
    """Arrival time (monotonic) of the first zero wheel command after message m, or None."""
    def found():
        with wheels.cond:
            i = wheels.messages.index(m)
            return next((wheels.times[k] for k in range(i, len(wheels.messages))
                         if not any(wheels.messages[k].data)), None)
    wait_until(found, CLOCK_STOP_BOUND + 3.0)
    return found()


def test_a_driver_started_before_its_sim_waits_for_the_first_clock(
        driver, node, namespace, diag, launch):
    """
    Before the first /clock a driver on sim time is waiting, not failing; then its sim starts.

    INFO at once, WARN after WAIT_WARN_NS of wall time, never the ERROR "clock stopped";
    cmd_vel is not taken (bad_input.no_clock), so no wheel is commanded. Then the sim comes
    (its /clock, remapped with the driver's to the test's namespace): the driver says so and
    takes cmd_vel.
    """
    started = time.monotonic()
    d = driver(use_sim_time=True, extra_args=['-r', '/clock:=%s/clock' % namespace])
    assert wait_until(lambda: 'waiting for the first /clock' in d.proc.output(), 5.0), \
        d.proc.output()
    deadline = started + WAIT_WARN_NS * 1e-9 + 10.0
    while 'still no /clock' not in d.proc.output() and time.monotonic() < deadline:
        d.send(0.3, 0.0, 0.0)  # a teleop already running
        time.sleep(0.1)
    out = d.proc.output()
    assert 'still no /clock after 10 s' in out, out
    assert time.monotonic() - started >= WAIT_WARN_NS * 1e-9  # not before its time
    waiting = diagnostics(diag, d.name, lambda v: v['bad_input.no_clock'] >= 1 and
                          v['_message'].startswith('waiting for the first /clock'))
    assert waiting is not None and waiting['_level'] == DiagnosticStatus.WARN, waiting
    assert not any(st.level == DiagnosticStatus.ERROR for msg in diag.messages
                   for st in msg.status if st.name == d.name)
    assert not any(any(m.data) for m in d.wheels.messages), 'a wheel commanded before /clock'
    # its sim starts, on the same /clock
    launch('mecanum_sim', namespace=namespace, params={'publish_clock': True},
           extra_args=['-r', '/clock:=%s/clock' % namespace])
    assert wait_until(lambda: 'the first /clock came after' in d.proc.output(), 20.0), \
        d.proc.output()
    w = KIN.wheel_speeds(0.3, 0.0, 0.0)
    assert wait_until(lambda: d.send(0.3, 0.0, 0.0) or any(
        np.allclose(m.data, w, rtol=0, atol=1e-9) for m in list(d.wheels.messages)), 10.0)
    out = d.proc.output()
    assert 'clock stopped' not in out and '[ERROR]' not in out, out
    assert out.count('waiting for the first /clock') == 1 and out.count('still no /clock') == 1


def test_a_clock_that_stops_stops_the_wheels(clocked):
    """
    Stop the wheels when the sim's /clock stops under a running command (the sim killed).

    The zero within cmd_vel_timeout + 0.1 s of wall time after the clock's last tick,
    before the command timed out in simulated time.
    """
    d, clock = clocked()
    w = KIN.wheel_speeds(0.3, 0.1, 0.0)
    d.send(0.3, 0.1, 0.0)
    m = d.wait_wheels(w)
    assert m is not None
    # the clock runs on for a few periods of simulated time (far from the deadline), at
    # the pace of the stream: each tick waited for
    period_ns = round(PERIOD * NS_PER_S)
    for _ in range(5):
        n = len(d.wheels)
        clock.advance(period_ns)
        assert d.wheels.wait_count(n + 1)
    stopped = clock.published_at  # and then no more
    zero = first_zero_after(d.wheels, m)
    assert zero is not None, d.proc.output()
    assert D['cmd_vel_timeout'] <= zero - stopped <= CLOCK_STOP_BOUND, zero - stopped
    with d.wheels.cond:
        i = d.wheels.messages.index(m)
        held = d.wheels.messages[i:-1]
    assert all(np.allclose(x.data, w, rtol=0, atol=1e-12) for x in held)
    assert 'clock stopped' in d.proc.output()


# Stamped commands ------------------------------------------------------------------------

def test_stale_stamped_commands_ignored(driver, node, diag):
    from geometry_msgs.msg import TwistStamped
    d = driver(stamped=True, use_stamped_cmd_vel=True)
    timeout = D['cmd_vel_timeout']

    def send(vx, age):
        msg = TwistStamped()
        msg.twist.linear.x = vx
        if age is not None:
            t = node.node.get_clock().now().nanoseconds - int(age * NS_PER_S)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, NS_PER_S)
        d.cmd.publish(msg)

    send(0.3, 2 * timeout)  # older than the timeout: ignored
    send(0.1, None)         # a zero stamp: now
    assert d.wait_wheels(KIN.wheel_speeds(0.1, 0.0, 0.0)) is not None
    send(0.2, 0.0)          # fresh
    assert d.wait_wheels(KIN.wheel_speeds(0.2, 0.0, 0.0)) is not None
    assert not any(np.allclose(m.data, KIN.wheel_speeds(0.3, 0.0, 0.0))
                   for m in d.wheels.messages)
    status = diagnostics(diag, d.name, lambda v: v.get('bad_input.stale_command', 0) >= 1)
    assert status is not None and status['bad_input.stale_command'] == 1, status


# Feedback faults played by the test node -------------------------------------------------

def test_one_wheels_encoder_reset(driver, diag):
    """An ESC reboots: its wheel's position restarts at 0. No jump; counted."""
    d = driver()
    twist = (0.3, 0.2, 0.4)
    w = np.array(KIN.wheel_speeds(*twist))
    dt_ns = 10_000_000
    q0 = np.full(4, 50.0)
    q0[2] = 0.0
    stamps = play(d, twist, 40, q0=np.full(4, 50.0))
    t_reset = stamps[-1] + dt_ns
    # wheel 3 restarted from 0 (the others go on): its interval from its speed
    q_at = (w * ((t_reset - T0_NS) / NS_PER_S)) + 50.0
    q_at[2] = 0.0
    stamps = play(d, twist, 40, t0_ns=t_reset, q0=q_at)
    last = d.odom_at(stamps[-1])
    assert last is not None, d.proc.output()
    assert_pose(last, closed_form(*twist, 0.81), 81, 1.0)
    assert_no_jump(d, twist)
    status = diagnostics(diag, d.name, lambda v: v.get('encoder_resets', 0) >= 1)
    assert status is not None and status['encoder_resets'] == 1, status
    # the first status that has seen it says so (WARN), though nothing else is wrong
    assert status['_level'] == DiagnosticStatus.WARN, status
    assert 'encoder resets' in status['_message'], status
    assert 'encoder restarted' in d.proc.output()


def test_wrapping_encoders(driver):
    """Angle encoders (modulo 2 pi) with wheel_position_wrap: every wrap interval counted."""
    d = driver(wheel_position_wrap=2 * math.pi)
    twist = (0.5, -0.3, 0.8)
    w = np.array(KIN.wheel_speeds(*twist))
    dt_ns = 10_000_000
    for i in range(101):
        t_ns = T0_NS + i * dt_ns
        d.feedback(t_ns, np.mod(w * (i * 0.01), 2 * math.pi), w)
        if i % 5 == 0:
            assert d.odom_at(t_ns) is not None, d.proc.output()
    last = d.odom_at(T0_NS + 100 * dt_ns)
    assert_pose(last, closed_form(*twist, 1.0), 100, 1.0)


def test_gap_with_positions_keeps_the_distance(driver, diag):
    """Silent 1 s while the wheels turn: the encoders' increments integrated as one arc."""
    d = driver()
    twist = (0.3, 0.0, 0.2)
    w = np.array(KIN.wheel_speeds(*twist))
    stamps = play(d, twist, 20)
    t_ns = stamps[-1] + NS_PER_S
    d.feedback(t_ns, w * ((t_ns - T0_NS) / NS_PER_S), w)
    m = d.odom_at(t_ns)
    assert m is not None
    assert_pose(m, closed_form(*twist, 1.2), 21, 1.0)
    status = diagnostics(diag, d.name, lambda v: v.get('feedback_gap', 0) >= 1)
    assert status is not None and status['feedback_gap'] == 1


def test_odom_stamps_never_go_backwards(driver):
    """A future stamp, then the feed carries on behind it: nothing published behind."""
    d = driver()
    twist = (0.2, 0.0, 0.0)
    w = np.array(KIN.wheel_speeds(*twist))
    stamps = play(d, twist, 10)
    future = stamps[-1] + 300_000_000  # ahead, but within feedback_timeout
    d.feedback(future, w * ((future - T0_NS) / NS_PER_S), w)
    assert d.odom_at(future) is not None
    play(d, twist, 10, t0_ns=stamps[-1] + 10_000_000, sync=False)
    d.feedback(future + 10_000_000, w * ((future + 10_000_000 - T0_NS) / NS_PER_S), w)
    assert d.odom_at(future + 10_000_000) is not None
    with d.odom.cond:
        t = [_ns(m.header.stamp) for m in d.odom.messages]
    assert t == sorted(set(t))


def test_a_stamp_from_the_future_is_dropped(driver, node, diag):
    """
    Drop one sample stamped 10 s ahead of the driver's clock; odom never stamped ahead.

    The feed is stamped by the test node's clock (the same system clock as the driver's).
    """
    d = driver()
    twist = (0.2, 0.0, 0.0)
    w = np.array(KIN.wheel_speeds(*twist))
    t0 = node.node.get_clock().now().nanoseconds
    stamps = play(d, twist, 10, t0_ns=t0)
    future = stamps[-1] + 10 * NS_PER_S
    d.feedback(future, w * ((future - t0) / NS_PER_S), w)
    t = stamps[-1] + 10_000_000
    d.feedback(t, w * ((t - t0) / NS_PER_S), w)
    m = d.odom_at(t)
    assert m is not None, d.proc.output()
    assert_pose(m, closed_form(*twist, 0.11), 11, 1.0)  # from the last good one, no reset
    with d.odom.cond:
        assert max(_ns(x.header.stamp) for x in d.odom.messages) == t
    status = diagnostics(diag, d.name, lambda v: v.get('bad_input.stamp_in_future', 0) >= 1)
    assert status is not None and status['bad_input.stamp_in_future'] == 1, status
    assert status['time_resets'] == 0 and status['feedback_clock_offset'] == 0.0, status


def test_a_feed_whose_clock_is_ahead_is_followed_and_reported(driver, node, diag):
    """The feed stamped an hour ahead of the driver's clock: followed, WARN with the offset."""
    d = driver()
    twist = (0.2, 0.0, 0.0)
    w = np.array(KIN.wheel_speeds(*twist))
    offset = 3600 * NS_PER_S
    t0 = node.node.get_clock().now().nanoseconds + offset
    d.feedback(t0, np.zeros(4), w)  # the first: dropped, a stamp from the future
    stamps = play(d, twist, 10, t0_ns=t0 + 10_000_000)  # the second on: followed
    m = d.odom_at(stamps[-1])
    assert m is not None, d.proc.output()
    assert_pose(m, closed_form(*twist, 0.1), 10, 1.0)
    status = diagnostics(diag, d.name, lambda v: v['feedback_clock_offset'] > 0.0)
    assert status is not None and status['_level'] == DiagnosticStatus.WARN, status
    assert abs(status['feedback_clock_offset'] - 3600.0) < 1.0, status  # ours ran on meanwhile
    assert 'ahead of ours' in status['_message'] and status['bad_input.stamp_in_future'] == 1
    # (its log line may reach the test's pipe after the status: waited for)
    assert wait_until(lambda: "the feed's clock is 3600." in d.proc.output(), 5.0), \
        d.proc.output()


def test_a_forward_clock_jump_is_logged_as_one(driver, diag):
    """The stamps jump 3 h on, the wheels 10 ms: a clock jump in the log, no encoder reset."""
    d = driver()
    twist = (0.3, 0.0, 0.2)
    w = np.array(KIN.wheel_speeds(*twist))
    stamps = play(d, twist, 20)
    jump = 3 * 3600 * NS_PER_S
    q0 = w * ((stamps[-1] + 10_000_000 - T0_NS) / NS_PER_S)  # where the wheels really are
    after = play(d, twist, 10, t0_ns=stamps[-1] + 10_000_000 + jump, q0=q0)
    m = d.odom_at(after[-1])
    assert m is not None, d.proc.output()
    assert_pose(m, closed_form(*twist, 0.31), 31, 1.0)
    status = diagnostics(diag, d.name, lambda v: v['clock_jumps'] >= 1)
    assert status is not None and status['clock_jumps'] == 1, status
    assert status['encoder_resets'] == 0 and status['feedback_gap'] == 0, status
    assert 'the clock jumped forward' in d.proc.output()
    assert 'encoder restarted' not in d.proc.output()


# The sim killed and respawned under a moving base ----------------------------------------

def test_sim_respawned_under_a_moving_base(node, namespace, launch, diag):
    """
    SIGKILL the sim and start a new one at once, the base moving: the pose does not jump.

    feedback_timeout is raised so that the respawn falls inside it: the new sim's first
    sample comes within one interval of the old one's last, with its encoders from zero.
    The base drives straight ahead (x), so x may never decrease, and no interval may
    advance it faster than the wheels can turn the base: |v| <= r max|w_i| (forward
    kinematics, paper eq. 8-11), max|w_i| <= max_wheel_speed, the driver's command bound.
    """
    params = {'feedback_timeout': 60.0, 'cmd_vel_timeout': 0.0}
    sim = NodeProcess('mecanum_sim', namespace=namespace)
    driver = launch('mecanum_driver', namespace=namespace, params=params)
    try:
        odom = node.collect(Odometry, namespace + '/odom', depth=10000)
        pub = node.publisher(Twist, namespace + '/cmd_vel')
        assert node.wait_for_subscribers(pub)
        cmd = Twist()
        cmd.linear.x = 0.3
        pub.publish(cmd)
        # moving: well under way (positions of several radians)
        assert odom.wait_for(lambda m: m.pose.pose.position.x > 0.3, timeout=30.0), \
            driver.output()
        sim.proc.kill()
        sim.proc.wait()
        respawned = time.time_ns()
        sim = NodeProcess('mecanum_sim', namespace=namespace)
        after = odom.wait_for(lambda m: _ns(m.header.stamp) > respawned + NS_PER_S,
                              timeout=30.0)
        assert after is not None, driver.output()
    finally:
        sim.stop()
    status = diagnostics(diag, namespace + '/mecanum_driver',
                         lambda v: v.get('encoder_resets', 0) >= 1)
    assert status is not None, driver.output()
    assert status['encoder_resets'] == 4, status  # all four encoders restarted
    with odom.cond:
        msgs = list(odom.messages)
    bound = R * MAX_W
    for a, b in zip(msgs, msgs[1:]):
        dt = (_ns(b.header.stamp) - _ns(a.header.stamp)) / NS_PER_S
        dx = b.pose.pose.position.x - a.pose.pose.position.x
        dy = b.pose.pose.position.y - a.pose.pose.position.y
        assert dt > 0.0
        assert dx >= -1e-9, (dx, dt)
        assert math.hypot(dx, dy) <= bound * dt, (dx, dy, dt)
    assert msgs[-1].pose.pose.position.x > after.pose.pose.position.x - 1e-9
    assert BY_NAME['feedback_timeout'].bounds[1] >= params['feedback_timeout']


# The sim's physics process killed under a moving base -------------------------------------

def test_the_physics_process_killed_ends_the_sim_and_the_wheels_stop(node, namespace, launch):
    """
    SIGKILL the physics process of a sim as fast as it can: one FATAL line, exit code 1.

    A real sim (real_time_factor 0: its physics in a process of its own) and driver, both on
    the sim's /clock (remapped into the test's namespace), cmd_vel from a node on that clock
    (one per /clock step, as a sim-time planner's timer gives). The sim's bases end with it:
    its /clock stops, so the planner's cmd_vel stop too, and the driver's watchdog times the
    command out on the wall clock: its zero within cmd_vel_timeout + 0.1 s (+ delivery).
    """
    remap = ['-r', '/clock:=%s/clock' % namespace]
    timeout = 1.0  # cmd_vel_timeout [s]: of sim time while it runs, then of the wall's
    sim = launch('mecanum_sim', namespace=namespace, extra_args=remap,
                 params={'publish_clock': True, 'real_time_factor': 0.0})
    launch('mecanum_driver', namespace=namespace, extra_args=remap,
           params={'use_sim_time': True, 'cmd_vel_timeout': timeout})
    clock = node.collect(Clock, namespace + '/clock', depth=10)
    wheels = node.collect(Float64MultiArray, namespace + '/wheel_commands', depth=10000)
    pub = node.publisher(Twist, namespace + '/cmd_vel')
    assert node.wait_for_subscribers(pub), sim.output()
    cmd = Twist()
    cmd.linear.x = 0.3

    def planner():
        """Publish a cmd_vel if the clock moved since the last call (a sim-time timer)."""
        if len(clock):
            clock.clear()
            pub.publish(cmd)

    assert wait_until(lambda: planner() or any(any(m.data) for m in list(wheels.messages)),
                      30.0), sim.output()
    (physics,) = _physics_processes(sim.proc.pid)
    os.kill(physics, signal.SIGKILL)
    killed = time.monotonic()
    deadline = killed + 10.0
    while sim.alive() and time.monotonic() < deadline:
        planner()
        time.sleep(0.01)
    assert not sim.alive(), sim.output()
    assert sim.proc.returncode == 1, sim.output()
    out = sim.output()
    assert 'Traceback' not in out and out.count('[FATAL]') == 1, out
    assert 'the physics process died' in out, out
    # the driver's zero: after the last cmd_vel, within the wall's timeout
    assert wait_until(lambda: wheels.last is not None and not any(wheels.last.data),
                      timeout + 3.0), [m.data for m in wheels.messages[-5:]]
    with wheels.cond:
        zero = next(t for m, t in zip(wheels.messages, wheels.times)
                    if t > killed and not any(m.data))
    assert zero - killed <= timeout + 0.1 + 0.5, zero - killed
    n = len(wheels)
    time.sleep(1.0)
    assert not any(any(m.data) for m in wheels.messages[n:])  # and it stays zero
