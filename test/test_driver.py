"""
Integration tests of mecanum_driver: the installed executable, real topics, no launch.

The test node plays the robot: it sends cmd_vel and reads wheel_commands, and it plays the
wheel feedback (JointState, stamped by the test, positions and velocities consistent with a
chosen body twist) and reads odom. The odometry integrates each interval exactly for a
constant twist, so it must match the closed form to floating-point rounding: a few ulps per
feedback interval.
"""

import math
import os
import random
import time

from diagnostic_msgs.msg import DiagnosticStatus
from drivers import _ns, assert_no_jump, assert_pose, clock_ticks, D, Driver, EPS, finite, \
    JOINTS, K, KIN, NS_PER_S, PERIOD, play, pose, R, T0_NS
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.stamps import stamp_to_sec
from mecanum_base.tools.harness import diagnostics, NodeProcess, wait_until
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_odometry import closed_form

# Fixtures --------------------------------------------------------------------------------
# node, diag, driver and clocked: conftest.py; the helpers: drivers.py


@pytest.fixture(scope='module')
def shared(node):
    """Start a driver with the installed config, shared by tests that only command it."""
    d = Driver(node, '/drv_shared')
    yield d
    assert d.stop() == 0


# Commands --------------------------------------------------------------------------------

@pytest.mark.parametrize('paper, r_times_w', [
    ((0.5, 0.0, 0.0), [-0.5, 0.5, -0.5, 0.5]),          # paper [m,0,0] -> [-m,m,-m,m]
    ((0.0, 0.4, 0.0), [0.4, 0.4, 0.4, 0.4]),            # paper [0,n,0] -> [n,n,n,n]
    ((0.0, 0.0, 1.2), [1.2 * K, -1.2 * K, -1.2 * K, 1.2 * K]),  # rotation p -> [pk,-pk,-pk,pk]
])
def test_worked_examples_through_cmd_vel(shared, paper, r_times_w):
    vx_p, vy_p, w = paper
    shared.send(vy_p, -vx_p, w)  # paper (vx, vy, w) = ROS (-vy, vx, wz)
    m = shared.wait_wheels(np.array(r_times_w) / R)
    assert m is not None, (shared.wheels.last, shared.proc.output())
    assert len(m.data) == 4


def test_desaturation_keeps_direction(shared, diag):
    before = diagnostics(diag, shared.name)
    cmd = np.array([2.0, 1.0, 3.0])
    w = KIN.inverse(*cmd)
    assert np.max(np.abs(w)) > D['max_wheel_speed']
    shared.send(*cmd)
    m = shared.wait_wheels(w * D['max_wheel_speed'] / np.max(np.abs(w)))
    assert m is not None, shared.wheels.last
    assert np.max(np.abs(m.data)) <= D['max_wheel_speed']
    v = KIN.forward(np.asarray(m.data))
    assert v @ cmd / (np.linalg.norm(v) * np.linalg.norm(cmd)) == pytest.approx(1.0, abs=1e-12)
    after = diagnostics(diag, shared.name,
                        lambda v: v['saturation_count'] > before['saturation_count'])
    assert after is not None


def test_steady_stream_at_command_rate(clocked):
    """A tick each period of the clock, none between: five clock steps a period, one tick."""
    d, clock = clocked(cmd_vel_timeout=0.0)
    w = KIN.inverse(0.1, 0.0, 0.0)
    d.send(0.1, 0.0, 0.0)
    assert d.wait_wheels(w) is not None
    n = len(d.wheels)
    step = round(PERIOD * NS_PER_S) // 5
    for k in range(1, 101):  # 20 periods
        clock.advance(step)
        if k % 5 == 0:
            assert d.wheels.wait_count(n + k // 5), k
    with d.wheels.cond:
        msgs = d.wheels.messages[n:]
    assert len(msgs) == 20 and all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in msgs)


def test_timeout_zero_at_the_deadline_between_ticks(clocked):
    """
    The command until cmd_vel_timeout after it, then the zero at the deadline itself.

    cmd_vel_timeout 0.51 s falls between two ticks (0.50 s and 0.52 s): the zero comes
    with the clock at the deadline, not with the next tick; the stream goes on with zeros.
    """
    timeout = 0.51
    d, clock = clocked(cmd_vel_timeout=timeout)
    w = KIN.inverse(0.2, 0.1, 0.0)
    n = len(d.wheels)
    d.send(0.2, 0.1, 0.0)
    assert d.wheels.wait_count(n + 1)
    ticks = clock_ticks(d, clock, 25)  # to 0.50 s: the command each period
    assert all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in ticks)
    clock.advance(9_000_000)  # 0.509 s: nothing due
    clock.advance(1_000_000)  # 0.510 s: the deadline
    assert d.wheels.wait_count(n + 27)
    clock.advance(10_000_000)  # 0.520 s: the stream's tick, zero
    assert d.wheels.wait_count(n + 28)
    with d.wheels.cond:
        msgs = d.wheels.messages[n:]
    assert len(msgs) == 28
    assert np.allclose(msgs[0].data, w, rtol=0, atol=1e-12)
    assert not any(msgs[26].data) and not any(msgs[27].data)


def test_timeout_zero_disables(clocked):
    """cmd_vel_timeout 0: the command holds three default timeouts of the clock and on."""
    d, clock = clocked(cmd_vel_timeout=0.0)
    w = KIN.inverse(0.2, 0.0, 0.3)
    d.send(0.2, 0.0, 0.3)
    assert d.wait_wheels(w) is not None
    ticks = clock_ticks(d, clock, round(3 * D['cmd_vel_timeout'] / PERIOD))
    assert all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in ticks)


def test_no_command_yet_streams_zeros(driver):
    d = driver()
    assert d.wheels.wait_count(5, timeout=3.0)
    assert all(not any(m.data) for m in d.wheels.messages)


def test_publishes_at_once_on_each_command(clocked):
    """
    Send each cmd_vel's wheel command on arrival, with no tick between.

    With the clock standing still (no tick can come), five commands give exactly their
    five wheel commands. cmd_vel_timeout is long, so the clock standing still is not a
    stopped clock here.
    """
    d, clock = clocked(cmd_vel_timeout=60.0)
    n = len(d.wheels)
    for i in range(1, 6):
        v = (0.05 * i, 0.0, 0.0)
        d.send(*v)
        assert d.wheels.wait_count(n + i)
        assert np.allclose(d.wheels.last.data, KIN.inverse(*v), rtol=0, atol=1e-12)
    assert len(d.wheels) == n + 5


def test_body_velocity_limits_scale_all_axes(driver):
    d = driver(**{'linear.x.max_velocity': 0.2, 'linear.y.max_velocity': 0.1,
                  'angular.z.max_velocity': 1.0})
    d.send(0.4, 0.4, 0.4)  # y bites: all three scaled by 1/4
    assert d.wait_wheels(KIN.inverse(0.1, 0.1, 0.1), tol=1e-12) is not None, d.wheels.last
    d.send(0.1, -0.05, 4.0)  # wz bites: by 1/4
    assert d.wait_wheels(KIN.inverse(0.025, -0.0125, 1.0), tol=1e-12) is not None
    d.send(0.15, 0.05, 0.5)  # within every limit: as asked
    assert d.wait_wheels(KIN.inverse(0.15, 0.05, 0.5)) is not None


def test_body_acceleration_limit_ramps(clocked):
    """
    Up after a command and down after its timeout, at the acceleration limit of node time.

    Open loop, so that the odometry reports each commanded twist with the node time it was
    sent at: odom i carries the twist commanded at send i-1, which the limit allowed to
    differ from the one before by at most a * (t[i-1] - t[i-2]). The test's clock moves a
    period at a time.
    """
    accel = 1.0
    d, clock = clocked(open_loop=True, **{'linear.x.max_acceleration': accel})
    target = np.array([0.3, 0.15, 0.0])
    d.odom.clear()
    n = len(d.wheels)
    d.send(*target)
    assert d.wheels.wait_count(n + 1)  # taken before the clock moves on
    ramp = target[0] / accel
    steps = round((D['cmd_vel_timeout'] + 2 * ramp) / PERIOD) + 3  # up, hold, down, rest
    clock_ticks(d, clock, steps)
    assert d.odom.wait_count(steps + 1)
    with d.odom.cond:
        msgs = list(d.odom.messages)
    t = [_ns(m.header.stamp) for m in msgs]
    v = [np.array([m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z])
         for m in msgs]
    assert np.allclose(v[-1], 0.0, atol=1e-12)
    full = [i for i, x in enumerate(v) if np.allclose(x, target, rtol=0, atol=1e-12)]
    assert full, v
    up = [i for i in range(full[0]) if v[i][0] > 1e-12]
    down = [i for i in range(full[-1] + 1, len(v)) if v[i][0] > 1e-12]
    # ramps, not steps: at 50 Hz of the clock, ramp / PERIOD steps each (to rounding)
    assert len(up) >= round(ramp / PERIOD) - 1 and len(down) >= round(ramp / PERIOD) - 1, \
        (len(up), len(down))
    for i in range(2, len(v)):
        # always the direction asked for, between zero and the target
        assert abs(v[i][0] * target[1] - v[i][1] * target[0]) <= 1e-12 and v[i][2] == 0.0
        assert -1e-12 <= v[i][0] <= target[0] + 1e-12
        dt = (t[i - 1] - t[i - 2]) / NS_PER_S
        assert abs(v[i][0] - v[i - 1][0]) <= accel * dt * (1 + 1e-9) + 1e-12, i
    assert all(v[i + 1][0] >= v[i][0] - 1e-12 for i in range(full[0]))
    assert all(v[i + 1][0] <= v[i][0] + 1e-12 for i in range(full[-1], len(v) - 1))


def test_twist_stamped(driver, node):
    d = driver(stamped=True, use_stamped_cmd_vel=True)
    types = dict(node.node.get_topic_names_and_types())
    assert types[d.ns + '/cmd_vel'] == ['geometry_msgs/msg/TwistStamped']
    d.send(0.1, -0.2, 0.3)
    assert d.wait_wheels(KIN.inverse(0.1, -0.2, 0.3)) is not None, d.proc.output()


def test_sim_time_stream_and_timeout_follow_the_clock(clocked):
    """
    Under use_sim_time the stream and the timeout are of simulated time, step by step.

    The test's /clock moves a period (or half of one) at a time and waits for what that
    step sends: a tick a period after the last wheel command, the timeout's zero exactly
    cmd_vel_timeout of simulated time after the command (the command came at the clock's
    last value: time under a /clock moves in its steps).
    """
    d, clock = clocked()
    w = KIN.inverse(0.2, 0.0, 0.1)
    d.wheels.clear()
    d.send(0.2, 0.0, 0.1)
    assert d.wait_wheels(w) is not None  # at once, whatever the clock
    period_ns = round(PERIOD * NS_PER_S)
    steps = round(D['cmd_vel_timeout'] / PERIOD)  # the deadline falls on the last step
    for k in range(1, steps + 1):
        clock.advance(period_ns)
        assert d.wheels.wait_count(1 + k), (k, d.proc.output())
    with d.wheels.cond:
        msgs = list(d.wheels.messages)
    assert len(msgs) == 1 + steps
    assert all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in msgs[:-1])
    assert not any(msgs[-1].data)  # the timeout's zero, on its step and once
    # half a period a step: a tick every second step, none in between
    for k in range(1, 11):
        clock.advance(period_ns // 2)
        if k % 2 == 0:
            assert d.wheels.wait_count(1 + steps + k // 2), k
    assert len(d.wheels) == 1 + steps + 5
    # a command, then the clock jumps back (a restarted simulation): the command's age is
    # unknown, so it is not held until the clock catches up with it
    d.wheels.clear()
    d.send(0.2, 0.0, 0.1)
    assert d.wait_wheels(w) is not None
    n = len(d.wheels)
    clock.set_to(clock.t_ns - 50 * NS_PER_S)
    assert d.wheels.wait_count(n + 1)
    assert not any(d.wheels.last.data)


def test_sim_time_driver_has_no_ros_timer_and_spins_the_events_executor(rclpy_context):
    """
    On sim time the driver has no timer of the ROS clock: it spins the EventsExecutor.

    It polls its stream at each /clock, so it gets the EventsExecutor's half CPU per
    message; a node on sim time with such a timer spins the SingleThreadedExecutor (the
    EventsExecutor would run it twice at a step of /clock now and then).
    """
    from mecanum_base.nodes.driver import MecanumDriver
    from mecanum_base.ros.runtime import EventsExecutor, make_executor
    from rclpy.clock import ClockType
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    if EventsExecutor is None:
        pytest.skip('this rclpy has no EventsExecutor')
    d = MecanumDriver(namespace='/executor_%d' % os.getpid(),
                      parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        assert not [t for t in d.timers if t.clock.clock_type == ClockType.ROS_TIME]
        executor = make_executor(d)
        assert 'EventsExecutor' in type(executor).__name__, type(executor)
        executor.shutdown()
        d.create_timer(0.1, lambda: None)  # of the ROS clock
        assert isinstance(make_executor(d), SingleThreadedExecutor)
    finally:
        d.destroy_node()


def _tf_at(tf, t_ns, frames, timeout=10.0):
    """Return the first /tf message with the transform frames[0] -> frames[1] at t_ns."""
    sec, nsec = divmod(t_ns, NS_PER_S)
    return tf.wait_for(lambda m: any(
        (t.header.stamp.sec, t.header.stamp.nanosec) == (sec, nsec)
        and (t.header.frame_id, t.child_frame_id) == frames for t in m.transforms), timeout)


def _tf_publishers(node, namespace):
    return [i for i in node.node.get_publishers_info_by_topic('/tf')
            if i.node_namespace == namespace]


def test_tf_published_when_available(driver, node, tf_message):
    d = driver()
    tf = node.collect(tf_message, '/tf')
    stamps = play(d, (0.1, 0.0, 0.2), 10)
    m = _tf_at(tf, stamps[-1], ('odom', 'base_link'))
    assert m is not None, d.proc.output()
    (t,) = [t for t in m.transforms if t.header.frame_id == 'odom']
    odom = d.odom_at(stamps[-1])
    assert (t.transform.translation.x, t.transform.translation.y) == (
        odom.pose.pose.position.x, odom.pose.pose.position.y)
    assert t.transform.rotation == odom.pose.pose.orientation


def test_tf_frame_prefix_on_odom_and_tf(driver, node, namespace, tf_message):
    """The test's namespace as the prefix, as the launch files pass it: '/ns' -> 'ns/odom'."""
    frames = (namespace.lstrip('/') + '/odom', namespace.lstrip('/') + '/base_link')
    d = driver(tf_frame_prefix=namespace)
    tf = node.collect(tf_message, '/tf')
    stamps = play(d, (0.1, 0.0, 0.2), 10)
    m = d.odom_at(stamps[-1])
    assert (m.header.frame_id, m.child_frame_id) == frames
    assert _tf_at(tf, stamps[-1], frames) is not None, d.proc.output()
    assert wait_until(lambda: len(_tf_publishers(node, namespace)) == 1)
    # at run time too, with the frame ids
    result = node.set_parameters(d.name, {'tf_frame_prefix': 'other', 'base_frame_id': 'base'})
    assert all(r.successful for r in result), [r.reason for r in result]
    stamps = play(d, (0.1, 0.0, 0.2), 5, t0_ns=stamps[-1] + 10_000_000,
                  q0=KIN.inverse(0.1, 0.0, 0.2) * 0.11)
    assert _tf_at(tf, stamps[-1], ('other/odom', 'other/base')) is not None


def test_publish_tf_false_stops_it(driver, node, namespace, tf_message):
    prefix = namespace.lstrip('/') + '/'
    frames = (prefix + 'odom', prefix + 'base_link')
    d = driver(publish_tf=False, tf_frame_prefix=prefix)
    tf = node.collect(tf_message, '/tf')
    stamps = play(d, (0.1, 0.0, 0.2), 20)
    assert d.odom_at(stamps[-1]) is not None
    # The odom of the last stamp has come; a transform of that stamp would have been sent
    # just after it, on the same process's next publish: give it as long as odom took.
    assert _tf_at(tf, stamps[-1], frames, timeout=1.0) is None
    assert not any(t.header.frame_id == frames[0] for m in list(tf.messages)
                   for t in m.transforms)
    # the same driver, publish_tf back on: the transforms come (so the silence above was it)
    result = node.set_parameters(d.name, {'publish_tf': True})
    assert all(r.successful for r in result), [r.reason for r in result]
    stamps = play(d, (0.1, 0.0, 0.2), 5, t0_ns=stamps[-1] + 10_000_000,
                  q0=KIN.inverse(0.1, 0.0, 0.2) * 0.21)
    assert _tf_at(tf, stamps[-1], frames) is not None, d.proc.output()


def test_without_tf2_msgs_the_driver_runs_with_no_tf(
        driver, node, namespace, tmp_path, monkeypatch):
    """A user's install without tf2_msgs: odometry as ever, and no /tf publisher."""
    hidden = tmp_path / 'tf2_msgs'
    hidden.mkdir()
    (hidden / '__init__.py').write_text('raise ImportError("tf2_msgs hidden by the test")\n')
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    d = driver()
    stamps = play(d, (0.1, 0.0, 0.2), 10)
    assert d.odom_at(stamps[-1]) is not None
    assert _tf_publishers(node, namespace) == []
    assert d.proc.alive() and 'Traceback' not in d.proc.output(), d.proc.output()


def test_two_namespaces_do_not_hear_each_other(shared, driver):
    other = driver()
    other.wheels.clear()
    shared.send(0.25, 0.0, 0.0)
    assert shared.wait_wheels(KIN.inverse(0.25, 0.0, 0.0)) is not None
    play(shared, (0.1, 0.0, 0.0), 5, t0_ns=500 * NS_PER_S)
    assert shared.odom_at(500 * NS_PER_S + 5 * 10_000_000) is not None
    assert other.wheels.wait_count(10, timeout=3.0)
    assert all(not any(m.data) for m in other.wheels.messages)
    assert len(other.odom) == 0


# Odometry --------------------------------------------------------------------------------

@pytest.mark.parametrize('positions, velocities', [(True, True), (False, True), (True, False)])
def test_odometry_against_the_closed_form(driver, positions, velocities):
    d = driver()
    twist = (0.4, -0.2, 0.7)
    n = 300  # 3 s of feedback at 100 Hz
    stamps = play(d, twist, n, positions=positions, velocities=velocities,
                  shuffle=random.Random(n))
    m = d.odom_at(stamps[-1])
    assert m is not None, d.proc.output()
    expected = closed_form(*twist, (stamps[-1] - stamps[0]) / NS_PER_S)
    assert_pose(m, expected, n, 3.0)
    tw = m.twist.twist
    assert (tw.linear.x, tw.linear.y, tw.angular.z) == pytest.approx(twist, abs=1e-12)
    # every message on the same circle, in order, and nothing but finite numbers
    assert finite(d.odom.messages)
    assert [stamp_to_sec(o.header.stamp) for o in d.odom.messages] == sorted(
        stamp_to_sec(o.header.stamp) for o in d.odom.messages)


def test_unstamped_feedback_is_stamped_on_arrival(driver, node):
    """A JointState with a zero stamp: the driver's clock at arrival stands in for it."""
    d = driver()
    twist = (0.2, 0.0, 0.4)
    w = KIN.inverse(*twist)
    before = node.node.get_clock().now().nanoseconds
    for _ in range(11):
        d.feedback(0, None, w)
        time.sleep(0.01)
    assert d.odom.wait_count(11)
    after = node.node.get_clock().now().nanoseconds
    first, last = d.odom.messages[0], d.odom.messages[-1]
    assert before <= _ns(first.header.stamp) <= _ns(last.header.stamp) <= after
    # integrated over the arrival times, exactly as if they had been the stamps
    elapsed = (_ns(last.header.stamp) - _ns(first.header.stamp)) / NS_PER_S
    assert_pose(last, closed_form(*twist, elapsed), 10, 1.0)


def test_odometry_message_fields_and_reset(driver, node):
    d = driver()
    twist = (0.2, 0.1, -0.5)
    stamps = play(d, twist, 50)
    m = d.odom_at(stamps[-1])
    assert m is not None
    assert m.header.frame_id == 'odom' and m.child_frame_id == 'base_link'
    cov_p, cov_t = np.zeros(36), np.zeros(36)
    cov_p[::7] = D['pose_covariance_diagonal']
    cov_t[::7] = D['twist_covariance_diagonal']
    np.testing.assert_array_equal(m.pose.covariance, cov_p)
    np.testing.assert_array_equal(m.twist.covariance, cov_t)
    q = m.pose.pose.orientation
    assert q.x == 0.0 and q.y == 0.0 and q.z * q.z + q.w * q.w == pytest.approx(1.0, abs=4 * EPS)
    assert m.pose.pose.position.z == 0.0
    assert_pose(m, closed_form(*twist, 0.5), 50, 1.0)
    # reset: the pose goes back to zero and integrates on from there
    r = node.call(Trigger, d.ns + '/reset_odometry', Trigger.Request())
    assert r is not None and r.success, r
    t_ns = stamps[-1] + 10_000_000
    w = KIN.inverse(*twist)
    # other joints in the message too (a joint_state_broadcaster's): ours are picked by name
    q = np.append(w * ((t_ns - T0_NS) / NS_PER_S), 7.0)
    d.feedback(t_ns, q, np.append(w, -3.0), order=[4, 2, 0, 3, 1],
               names=JOINTS + ['arm_joint'])
    m = d.odom_at(t_ns)
    assert m is not None
    assert_pose(m, closed_form(*twist, 0.01), 1, 1.0)


def test_frames_and_covariances_from_parameters(driver, node):
    """odom_frame_id, base_frame_id and the covariances: from the start and at run time."""
    pose_cov, twist_cov = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    d = driver(odom_frame_id='world_odom', base_frame_id='robot_base',
               pose_covariance_diagonal=pose_cov, twist_covariance_diagonal=twist_cov)
    stamps = play(d, (0.1, 0.0, 0.2), 5)
    m = d.odom_at(stamps[-1])
    assert m is not None, d.proc.output()
    assert (m.header.frame_id, m.child_frame_id) == ('world_odom', 'robot_base')
    np.testing.assert_array_equal(np.reshape(m.pose.covariance, (6, 6)), np.diag(pose_cov))
    np.testing.assert_array_equal(np.reshape(m.twist.covariance, (6, 6)), np.diag(twist_cov))
    result = node.set_parameters(d.name, {'odom_frame_id': 'odom', 'base_frame_id': 'base'})
    assert all(r.successful for r in result), [r.reason for r in result]
    w = KIN.inverse(0.1, 0.0, 0.2)
    stamps = play(d, (0.1, 0.0, 0.2), 5, t0_ns=stamps[-1] + 10_000_000, q0=w * 0.06)
    m = d.odom_at(stamps[-1])
    assert m is not None and (m.header.frame_id, m.child_frame_id) == ('odom', 'base')


def test_open_loop_integrates_the_command(clocked):
    """Open loop: the pose of the commanded twist, held a period of the clock at a time."""
    d, clock = clocked(open_loop=True, cmd_vel_timeout=0.0)
    twist = (0.3, 0.1, 0.5)
    d.odom.clear()
    n = len(d.wheels)
    d.send(*twist)
    assert d.wheels.wait_count(n + 1)  # taken before the clock moves on
    clock_ticks(d, clock, 25)
    # feedback is not listened to in open loop
    play(d, (1.0, 0.0, 0.0), 3, t0_ns=700 * NS_PER_S, sync=False)
    clock_ticks(d, clock, 25)
    assert d.odom.wait_count(51)
    with d.odom.cond:
        msgs = list(d.odom.messages)
    assert len(msgs) == 51  # one per wheel command, none from the feedback
    # from the command's own (at the clock's time) on: the closed form of 50 periods
    assert all(m.header.frame_id == 'odom' for m in msgs)
    assert_pose(msgs[-1], closed_form(*twist, 50 * PERIOD), 50, 1.0)
    last = msgs[-1].twist.twist
    assert (last.linear.x, last.linear.y, last.angular.z) == pytest.approx(twist, abs=1e-12)


# Diagnostics -----------------------------------------------------------------------------

def test_diagnostics_content(driver, diag):
    d = driver()
    status = diagnostics(diag, d.name)
    assert status is not None
    for key in ('command_age', 'feedback_age', 'slip_residual', 'saturation_count',
                'bad_input_count'):
        assert key in status, status
    assert status['command_age'] == -1.0 and status['feedback_age'] == -1.0
    assert status['_level'] == DiagnosticStatus.WARN  # no feedback yet
    d.send(0.1, 0.0, 0.0)
    d.send(3.0, 0.0, 0.0)  # saturates
    play(d, (0.1, 0.0, 0.2), 20, slip=0.25)
    status = diagnostics(diag, d.name, lambda v: v['feedback_age'] >= 0.0 and v[
        'command_age'] >= 0.0 and v['saturation_count'] >= 1)
    assert status is not None
    assert 0.0 <= status['command_age'] <= 1.5
    assert 0.0 <= status['feedback_age'] <= 1.5
    assert status['slip_residual'] == pytest.approx(0.25, rel=1e-5)  # printed to 6 digits
    assert status['saturation_count'] >= 1
    assert status['bad_input_count'] == 0
    # no feedback for longer than feedback_timeout: said so
    status = diagnostics(diag, d.name, lambda v: v['feedback_age'] > D['feedback_timeout'])
    assert status is not None and status['_level'] == DiagnosticStatus.WARN
    assert 'no wheel feedback' in status['_message']


# Parameters ------------------------------------------------------------------------------

def test_parameters_refused_at_run_time(driver, node):
    d = driver()
    bad = [('wheel_radius', 0.0), ('wheel_radius', -1.0), ('wheel_radius', math.nan),
           ('wheel_radius', 'big'), ('wheel_joint_names', ['a', 'b', 'a', 'c']),
           ('wheel_joint_names', ['a', 'b', 'c']), ('max_wheel_speed', math.inf),
           ('cmd_vel_timeout', -1.0), ('pose_covariance_diagonal', [1.0] * 5),
           ('odom_frame_id', ''), ('use_stamped_cmd_vel', True)]
    for name, value in bad:
        results = node.set_parameters(d.name, {name: value})
        assert results is not None and len(results) == 1
        assert not results[0].successful, (name, value)
        assert results[0].reason, (name, value)
    assert 'must be' in node.set_parameters(d.name, {'wheel_radius': 0.0})[0].reason
    got = node.get_parameters(d.name, [n for n, _ in bad])
    for name, _ in bad:
        assert got[name] == D[name], name
    # the last good value is what the driver uses
    d.send(0.5, 0.0, 0.0)
    assert d.wait_wheels(KIN.inverse(0.5, 0.0, 0.0)) is not None
    # a good value is taken, and used at once
    results = node.set_parameters(d.name, {'wheel_radius': 0.1})
    assert results[0].successful, results[0].reason
    d.send(0.5, 0.0, 0.0)
    assert d.wait_wheels(MecanumKinematics(0.1, D['half_track_width'], D['half_wheelbase'])
                         .inverse(0.5, 0.0, 0.0)) is not None
    results = node.set_parameters(d.name, {'wheel_radius': 1})  # an integer for a double
    assert results[0].successful, results[0].reason
    assert node.get_parameters(d.name, ['wheel_radius']) == {'wheel_radius': 1.0}
    assert d.proc.alive()


# Bad input -------------------------------------------------------------------------------

def test_every_bad_input_counted_no_crash_no_nan_no_jump(driver, diag):
    d = driver()
    twist = (0.3, 0.2, 0.6)
    w = KIN.inverse(*twist)
    dt_ns = 10_000_000

    def q_at(t_ns):
        return w * ((t_ns - T0_NS) / NS_PER_S)

    # commands: NaN and infinite values are ignored; the last good command stays
    d.send(0.1, 0.0, 0.0)
    assert d.wait_wheels(KIN.inverse(0.1, 0.0, 0.0)) is not None
    d.send(math.nan, 0.0, 0.0)
    d.send(0.0, math.inf, 0.0)
    d.send(0.0, 0.0, -math.inf)
    # 0.5 s of good feedback, with every kind of bad feedback in it
    t_ns = T0_NS
    for i in range(51):
        t_ns = T0_NS + i * dt_ns
        d.feedback(t_ns, q_at(t_ns), w)
        assert d.odom_at(t_ns) is not None  # in, before the next (no queue overflows)
        if i == 10:
            d.feedback(t_ns + 1, q_at(t_ns), w, names=['a', 'b', 'c', 'd'])     # unknown
        elif i == 12:
            d.feedback(t_ns + 1, q_at(t_ns)[:3], w[:3], names=JOINTS[:3])     # missing
        elif i == 14:
            msg = JointState(name=JOINTS, position=list(q_at(t_ns))[:3], velocity=list(w))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns + 1, NS_PER_S)
            d.js.publish(msg)                                                  # lengths
        elif i == 16:
            d.feedback(t_ns + 1, [math.nan, 0.0, 0.0, 0.0], w)                # NaN position
        elif i == 18:
            d.feedback(t_ns + 1, q_at(t_ns), [0.0, math.inf, 0.0, 0.0])       # inf velocity
        elif i == 20:
            d.feedback(t_ns - 5 * dt_ns, q_at(t_ns) + 100.0, w)               # back in time
        elif i == 22:
            d.feedback(t_ns, q_at(t_ns) + 100.0, w)                           # repeated
        elif i == 24:
            msg = JointState(name=JOINTS, position=list(q_at(t_ns)), velocity=list(w),
                             effort=[0.0, 0.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns + 1, NS_PER_S)
            d.js.publish(msg)                                                  # lengths
    at_gap = d.odom_at(t_ns)
    assert at_gap is not None, d.proc.output()
    # a 2 s gap: the wheels turned meanwhile, and their encoders say how far: one arc
    gap_start = t_ns + 2 * NS_PER_S
    for i in range(51):
        t_ns = gap_start + i * dt_ns
        d.feedback(t_ns, q_at(t_ns), w)
        if i > 0:
            assert d.odom_at(t_ns) is not None
    last = d.odom_at(t_ns)
    assert last is not None, d.proc.output()
    assert_pose(at_gap, closed_form(*twist, 0.5), 50, 1.0)
    assert_pose(last, closed_form(*twist, 2.5, *pose(at_gap)), 100, 1.0)
    # no jump anywhere: between any two poses, no faster than the twist
    assert_no_jump(d, twist)
    expected = {'nan_command': 3, 'joint_names': 2, 'array_lengths': 2, 'nan_feedback': 2,
                'stamp_not_increasing': 2}
    # the first status that has seen all of it (one published between the bad inputs and
    # the gap has the counts but not the gap yet)
    status = diagnostics(diag, d.name,
                         lambda v: v['bad_input_count'] >= sum(expected.values())
                         and v['feedback_gap'] >= 1)
    assert status is not None, diagnostics(diag, d.name)
    for kind, count in expected.items():
        assert status['bad_input.' + kind] == count, (kind, status)
    assert status['bad_input_count'] == sum(expected.values())
    assert status['feedback_gap'] == 1 and status['encoder_resets'] == 0
    assert status['_level'] == DiagnosticStatus.WARN
    assert d.proc.alive()
    assert 'Traceback' not in d.proc.output()
    # and the driver still drives
    d.send(0.2, 0.0, 0.0)
    assert d.wait_wheels(KIN.inverse(0.2, 0.0, 0.0)) is not None


def test_huge_and_implausible_input(driver, diag):
    d = driver()
    # a finite command too large for floating point wheel speeds: its direction, desaturated
    d.send(1e308, 1e308, 0.0)
    m = d.wait_wheels([D['max_wheel_speed'], 0.0, D['max_wheel_speed'], 0.0])
    assert m is not None, d.wheels.last
    twist = (0.3, -0.1, 0.4)
    w = KIN.inverse(*twist)
    dt_ns = 10_000_000
    t_ns = T0_NS
    for i in range(42):
        t_ns = T0_NS + i * dt_ns
        t = (t_ns - T0_NS) / NS_PER_S
        if i <= 20:
            q = 1000.0 + w * t                   # encoders far from zero
        else:
            q = w * (t - 0.21)                   # reset to zero at i = 21: an ESC reboot
        d.feedback(t_ns, q, w * 1e300 if i == 30 else w)  # absurd speeds at i = 30
        if i != 30:
            assert d.odom_at(t_ns) is not None, (i, d.proc.output())
    last = d.odom_at(t_ns)
    # 41 intervals, all integrated: the reset's from the speeds (constant: exact), and the
    # absurd sample dropped, so that 29 -> 31 is one interval of the encoders
    assert_pose(last, closed_form(*twist, 0.41), 41, 1.0)
    assert_no_jump(d, twist)
    status = diagnostics(diag, d.name, lambda v: v['bad_input_count'] >= 1
                         and v['encoder_resets'] >= 4)
    assert status is not None
    assert status['bad_input.implausible_feedback'] == 1, status
    assert status['bad_input_count'] == 1, status
    assert status['encoder_resets'] == 4, status  # all four restarted


def test_joint_mapping_changed_at_run_time_no_jump(driver, node):
    d = driver()
    twist = (0.3, 0.2, 0.5)
    stamps = play(d, twist, 20)
    before = d.odom_at(stamps[-1])
    # the user swaps which joint is front-right and which front-left: the last sample's
    # positions are in the old order, so that interval must not be integrated
    swapped = [JOINTS[1], JOINTS[0], JOINTS[2], JOINTS[3]]
    result = node.set_parameters(d.name, {'wheel_joint_names': swapped})
    assert result[0].successful, result[0].reason
    w = KIN.inverse(*twist)
    t1, t2 = stamps[-1] + 10_000_000, stamps[-1] + 20_000_000
    d.feedback(t1, w * ((t1 - T0_NS) / NS_PER_S), w)
    d.feedback(t2, w * ((t2 - T0_NS) / NS_PER_S), w)
    first, second = d.odom_at(t1), d.odom_at(t2)
    assert first is not None and second is not None
    assert pose(first) == pose(before)
    # the next interval is integrated with the new (swapped) mapping: the twist of the
    # swapped wheel speeds, held for 0.01 s, from where it was
    assert_pose(second, closed_form(*KIN.forward(w[[1, 0, 2, 3]]), 0.01, *pose(before)), 1, 1.0)


# Process ---------------------------------------------------------------------------------

def test_exits_cleanly_on_sigint(driver):
    d = driver()
    d.send(0.1, 0.0, 0.0)
    play(d, (0.1, 0.0, 0.0), 5)
    t = time.monotonic()
    assert d.stop() == 0, d.proc.output()
    assert time.monotonic() - t < 3.0
    assert 'Traceback' not in d.proc.output()


def test_sigint_while_starting_up_exits_cleanly(node, namespace):
    proc = NodeProcess('mecanum_driver', namespace=namespace)
    try:
        # SIGINT as soon as the node shows on the graph: it is still being built
        assert wait_until(lambda: node.node.count_publishers(namespace + '/wheel_commands'),
                          timeout=20.0, period=0.001)
    finally:
        code = proc.stop()
    assert code == 0, proc.output()
    assert 'Traceback' not in proc.output()


def test_parameters_described_with_ranges(driver, node):
    from rcl_interfaces.srv import DescribeParameters
    d = driver()
    names = ['wheel_radius', 'wheel_joint_names', 'use_stamped_cmd_vel', 'cmd_vel_timeout']
    r = node.call(DescribeParameters, d.name + '/describe_parameters',
                  DescribeParameters.Request(names=names))
    assert r is not None
    by_name = {desc.name: desc for desc in r.descriptors}
    for name in names:
        assert by_name[name].description == BY_NAME[name].description
    lo, hi = BY_NAME['wheel_radius'].bounds
    rng = by_name['wheel_radius'].floating_point_range[0]
    assert (rng.from_value, rng.to_value) == (lo, hi)
    assert by_name['use_stamped_cmd_vel'].read_only


@pytest.mark.alone  # the stream's rate against the wall clock
def test_command_rate_storm_keeps_the_stream(driver, node):
    """
    Keep the stream under up to 200 sets/s of command_rate (50 <-> 100 Hz, by the service).

    A timer re-created at every change would never fire.
    """
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    d = driver(cmd_vel_timeout=0.0)
    w = KIN.inverse(0.1, 0.0, 0.0)
    d.send(0.1, 0.0, 0.0)
    assert d.wait_wheels(w) is not None
    client = node.node.create_client(SetParameters, d.name + '/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        assert node.set_parameters(d.name, {'command_rate': 50.0})[0].successful
        requests = [SetParameters.Request(parameters=[Parameter(
            'command_rate', value=rate).to_parameter_msg()]) for rate in (50.0, 100.0)]
        d.wheels.clear()
        start = time.monotonic()
        futures = []
        for i in range(400):  # 2 s at 200 sets/s, fewer if the answers come slower:
            # at most 5 unanswered, as the service's queues (depth 10) of a client that
            # reads its answers late would drop the rest, and their futures never complete
            assert wait_until(lambda: sum(not f.done() for f in futures[-5:]) < 5, 10.0)
            futures.append(client.call_async(requests[i % 2]))
            time.sleep(max(0.0, start + (i + 1) * 0.005 - time.monotonic()))
        end = time.monotonic()
        assert wait_until(lambda: all(f.done() for f in futures), 10.0)  # all answered
        assert all(r.successful for f in futures for r in f.result().results)
    finally:
        node.node.destroy_client(client)
    with d.wheels.cond:
        ticks = [t for t in d.wheels.times if start <= t <= end]
    # A timer re-created at every set would not fire while they come (every 5 ms, under
    # both periods): the stream would stop. Kept, it goes on at the rates set, 50-100 Hz,
    # less only what a starved process misses (a timer skips, not repeats, missed periods):
    # at least half the lower rate tells the two apart however loaded the machine is.
    assert len(ticks) >= int(25.0 * (end - start)), (len(ticks), end - start)
    assert all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in d.wheels.messages)


def test_rate_and_timeout_changed_at_run_time(clocked, node):
    """command_rate 10 Hz and cmd_vel_timeout 2 s, set at run time: used from then on."""
    d, clock = clocked()
    result = node.set_parameters(d.name, {'command_rate': 10.0, 'cmd_vel_timeout': 2.0})
    assert all(r.successful for r in result), [r.reason for r in result]
    w = KIN.inverse(0.1, 0.1, 0.0)
    n = len(d.wheels)
    d.send(0.1, 0.1, 0.0)
    assert d.wheels.wait_count(n + 1)
    # 1.5 s of the clock (beyond the old timeout, within the new) in steps of the old
    # period: a tick every fifth step, 10 Hz, not 50
    for k in range(1, 76):
        clock.advance(round(PERIOD * NS_PER_S))
        if k % 5 == 0:
            assert d.wheels.wait_count(n + 1 + k // 5), k
    with d.wheels.cond:
        msgs = d.wheels.messages[n:]
    assert len(msgs) == 1 + 15
    assert all(np.allclose(m.data, w, rtol=0, atol=1e-12) for m in msgs)
