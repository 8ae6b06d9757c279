"""
The IMU on mecanum_sim's topics: a real sim process, real topics, driven by the test's /clock.

The sim follows the test's /clock (use_sim_time), stepped a feedback period at a time, so
every reading and every ground_truth of the run are the same computation each time; the
readings are compared with the body's true motion (ground_truth) at the stamps they share.
The model itself is tested alone in test_imu.py.
"""

import math
import time

from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME
from mecanum_base.physics.contact import GRAVITY
from mecanum_base.tools.harness import wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

D = {name: p.default for name, p in BY_NAME.items()}
KIN = MecanumKinematics(D['wheel_radius'], D['half_track_width'], D['half_wheelbase'])
QUIET = {'imu_gyro_noise': 0.0, 'imu_gyro_bias': 0.0, 'imu_gyro_bias_walk': 0.0,
         'imu_accel_noise': 0.0, 'imu_accel_bias': 0.0, 'imu_accel_bias_walk': 0.0}
PERIOD = 1.0 / D['feedback_rate']
T0 = 100.0  # the test's clock at the start [s]


def ns(msg):
    """Return a message's header stamp in integer nanoseconds."""
    return msg.header.stamp.sec * 1000000000 + msg.header.stamp.nanosec


def yaw_of(q):
    """Return the yaw of a quaternion about z (roll and pitch zero)."""
    return 2.0 * math.atan2(q.z, q.w)


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def run_clock(test_node, commands, w, periods, sims):
    """
    Hold the test's clock at T0 until the command is in, then step it `periods` periods.

    Returns the clock's last time [s].
    """
    clock_pub = test_node.publisher(ClockMsg, '/clock')
    assert test_node.wait_for_subscribers(clock_pub, n=1), [s.output() for s in sims]
    assert all(test_node.wait_for_subscribers(p) for p in commands)
    for _ in range(100):  # the sims anchor their time at T0 (the clock stands still)
        clock_pub.publish(ClockMsg(clock=Time(seconds=T0).to_msg()))
        time.sleep(0.01)
    for pub, speeds in zip(commands, w):
        pub.publish(Float64MultiArray(data=[float(x) for x in speeds]))
    time.sleep(1.0)  # delivered before the clock moves
    for i in range(1, periods + 1):
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=round((T0 + i * PERIOD) * 1e9))
                                   .to_msg()))
        time.sleep(0.004)
    return T0 + periods * PERIOD


def test_a_spin_on_the_topic_is_the_bodys_true_motion(launch, test_node, namespace):
    """
    rigid_body spun about its centre, the IMU off base_link and turned, without noise.

    Its stamps are every 5 ms (200 Hz on the 1 ms physics step), two to a feedback period,
    the one ending a period at ground_truth's stamp; the gyro z is the true yaw rate (the
    mean over its 5 ms: within the rate's change over a period of ground_truth); the specific
    force is the centripetal -wz^2 p turned into imu_link, g on z; its orientation (given)
    the true heading plus the IMU's yaw, to rounding.
    """
    pose = [0.12, -0.08, 0.03, 0.4]
    params = dict(QUIET, use_sim_time=True, command_timeout=60.0, dynamics_model='rigid_body',
                  imu_pose=pose, imu_orientation=True, tf_frame_prefix='r1')
    sim = launch('mecanum_sim', namespace=namespace, params=params)
    imu = test_node.collect(Imu, namespace + '/imu', depth=5000)
    truth = test_node.collect(Odometry, namespace + '/ground_truth', depth=5000)
    cmd = test_node.publisher(Float64MultiArray, namespace + '/wheel_commands')
    n = 250
    end = run_clock(test_node, [cmd], [KIN.inverse(0.0, 0.0, 1.5)], n, [sim])
    end_ns = round(end * 1e9)
    assert wait_until(lambda: imu.last is not None and ns(imu.last) >= end_ns
                      and truth.last is not None and ns(truth.last) >= end_ns, 15.0), \
        (len(imu), len(truth), sim.output())
    assert sim.alive(), sim.output()
    readings, truths = list(imu.messages), {ns(m): m for m in list(truth.messages)}
    assert {m.header.frame_id for m in readings} == {'r1/imu_link'}
    stamps = [ns(m) for m in readings]
    assert stamps == list(range(stamps[0], stamps[-1] + 1, 5000000))  # none lost, 200 Hz
    assert stamps[-1] == end_ns and len(stamps) >= 2 * n - 2
    period_ns = round(PERIOD * 1e9)
    by_stamp = {ns(m): m for m in readings}
    shared = [m for m in readings if ns(m) in truths and ns(m) - period_ns in truths
              and ns(m) - period_ns // 2 in by_stamp]
    assert len(shared) >= n - 2
    moving = 0
    for m in shared:
        t, before = truths[ns(m)], truths[ns(m) - period_ns]
        half = by_stamp[ns(m) - period_ns // 2]            # the period's first reading
        assert (m.angular_velocity.x, m.angular_velocity.y) == (0.0, 0.0)
        # a reading is the mean rate over its 5 ms: the two of a period sum to its turn
        turn = wrap(yaw_of(t.pose.pose.orientation) - yaw_of(before.pose.pose.orientation))
        assert abs((half.angular_velocity.z + m.angular_velocity.z) * 5e-3 - turn) <= 1e-12
        assert m.linear_acceleration.z == GRAVITY
        # the orientation: the true heading turned by the IMU's yaw in base_link
        yaw = yaw_of(t.pose.pose.orientation) + pose[3]
        assert abs(wrap(yaw_of(m.orientation) - yaw)) <= 1e-9
        moving += abs(t.twist.twist.angular.z) > 1.0
    assert moving > n / 2
    # steady (the last second): the centripetal force at the IMU's point, in imu_link; the
    # model's step turns the frame by wz h, off by wz^2 |p| wz h at most, and wz still moves
    # by its spread over that stretch
    late = [m for m in shared if ns(m) > end_ns - 1000000000]
    rates = np.array([truths[ns(m)].twist.twist.angular.z for m in late])
    assert abs(rates.mean() - 1.5) <= 1e-3 and np.ptp(rates) <= 1e-5
    wz = rates.mean()
    c, s = math.cos(pose[3]), math.sin(pose[3])
    ax, ay = -wz * wz * pose[0], -wz * wz * pose[1]
    fx, fy = c * ax + s * ay, -s * ax + c * ay
    bound = wz * wz * math.hypot(pose[0], pose[1]) * (wz * 1e-3) \
        + 2 * wz * np.ptp(rates) * math.hypot(pose[0], pose[1]) + 1e-6
    for m in late:
        assert abs(m.linear_acceleration.x - fx) <= bound
        assert abs(m.linear_acceleration.y - fy) <= bound
    # given an orientation: its covariance the tilt's (none: no noise) and the yaw's
    assert list(readings[-1].orientation_covariance) == [0.0] * 9


def test_each_base_of_a_fleet_has_its_own_imu(launch, test_node, namespace):
    """
    A fleet of two at rest, the default noise: an IMU each, with its own values.

    robot1's IMU reads gravity and no turn within its turn-on bias, each reading's
    covariance its sigma_n^2 / T + sigma_b^2, no orientation; robot2's is off (imu_rate 0)
    until set at run time; robot1's own imu_pose (given at start-up) of three values is
    refused with a reason, one of four (an array, as `ros2 param set` gives it) taken.
    """
    names = ['robot1', 'robot2']
    sim = launch('mecanum_sim', namespace=namespace, params={
        'use_sim_time': True, 'command_timeout': 60.0, 'robots': names,
        'robot1.imu_pose': [0.0, 0.0, 0.0, 0.0], 'robot2.imu_rate': 0.0,
        'robot2.noise_seed': 3})
    imu = {n: test_node.collect(Imu, '%s/%s/imu' % (namespace, n), depth=5000) for n in names}
    cmds = [test_node.publisher(Float64MultiArray, '%s/%s/wheel_commands' % (namespace, n))
            for n in names]
    n = 100
    end_ns = round(run_clock(test_node, cmds, [[0.0] * 4] * 2, n, [sim]) * 1e9)
    assert wait_until(lambda: imu['robot1'].last is not None
                      and ns(imu['robot1'].last) >= end_ns, 15.0), sim.output()
    one = list(imu['robot1'].messages)
    assert len(one) >= 2 * n - 2 and not imu['robot2'].messages
    assert {m.header.frame_id for m in one} == {'robot1/imu_link'}
    T = 5e-3
    gyro_var = D['imu_gyro_noise'] ** 2 / T + D['imu_gyro_bias'] ** 2
    accel_var = D['imu_accel_noise'] ** 2 / T + D['imu_accel_bias'] ** 2
    m = one[-1]
    assert list(m.angular_velocity_covariance) == pytest.approx(
        [gyro_var, 0, 0, 0, gyro_var, 0, 0, 0, gyro_var], rel=1e-12)
    assert list(m.linear_acceleration_covariance) == pytest.approx(
        [accel_var, 0, 0, 0, accel_var, 0, 0, 0, accel_var], rel=1e-12)
    assert m.orientation_covariance[0] == -1.0
    # at rest: the means of the readings are the truth (0; g on z) within 5 sd of the bias
    gyro = np.array([[r.angular_velocity.x, r.angular_velocity.y, r.angular_velocity.z]
                     for r in one])
    accel = np.array([[r.linear_acceleration.x, r.linear_acceleration.y,
                       r.linear_acceleration.z] for r in one])
    assert np.all(np.abs(gyro.mean(axis=0)) <= 5 * D['imu_gyro_bias'])
    assert np.all(np.abs(accel.mean(axis=0) - [0, 0, GRAVITY]) <= 5 * D['imu_accel_bias'])
    # and they scatter by the white noise (its sd within a factor 2 over 200 readings)
    white = D['imu_accel_noise'] / math.sqrt(T)
    assert np.all((0.5 * white < accel.std(axis=0)) & (accel.std(axis=0) < 2 * white))
    # run time: a bad imu_pose refused, a good one (an array) taken, robot2's IMU on
    node = namespace + '/mecanum_sim'
    (result,) = test_node.set_parameters(node, {'robot1.imu_pose': [0.1, 0.0, 0.0]})
    assert not result.successful and 'imu_pose' in result.reason
    for name, value in (('robot1.imu_pose', [0.1, 0.0, 0.0, 0.5]), ('robot2.imu_rate', 100.0)):
        (result,) = test_node.set_parameters(node, {name: value})
        assert result.successful, result.reason
    clock_pub = test_node.publisher(ClockMsg, '/clock')
    for i in range(n + 1, n + 51):
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=round((T0 + i * PERIOD) * 1e9))
                                   .to_msg()))
        time.sleep(0.004)
    end_ns = round((T0 + (n + 50) * PERIOD) * 1e9)
    assert wait_until(lambda: imu['robot2'].last is not None
                      and ns(imu['robot2'].last) >= end_ns, 15.0), sim.output()
    two = [ns(r) for r in imu['robot2'].messages]
    assert two == list(range(two[0], two[-1] + 1, 10000000))  # 100 Hz
    assert {r.header.frame_id for r in imu['robot2'].messages} == {'robot2/imu_link'}
    assert sim.alive(), sim.output()
