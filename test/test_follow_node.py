"""
mecanum_follow end to end: the real sim, driver and follower as processes, real topics.

The sim owns the clock (faster than real time), driver and follower follow it; the
follower's pose source is the sim's ground_truth. A short path is followed to within the
goal tolerance and the status, the trajectory and the reference say so; bad paths are
refused, counted, and nothing moves.
"""

import math
import os
import re

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist
from mecanum_base.core.params import BY_NAME
from mecanum_base.tools.harness import Collector, diagnostics, wait_until
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile

RTF = 2.0
D = {n: p.default for n, p in BY_NAME.items()}
SIM = {'publish_clock': True, 'real_time_factor': RTF, 'dynamics_model': 'roller_contact',
       'command_timeout': RTF * D['command_timeout']}
DRIVER = {'use_sim_time': True, 'cmd_vel_timeout': RTF * D['cmd_vel_timeout'],
          'feedback_timeout': RTF * D['feedback_timeout']}
FOLLOWER = {'use_sim_time': True, 'pose_topic': 'ground_truth',
            'pose_timeout': RTF * D['pose_timeout']}


def _documented_reasons():
    """Return the follower's `reason` values docs/interface.md lists (its status keys)."""
    with open(os.path.join(os.path.dirname(__file__), '..', 'docs', 'interface.md')) as f:
        (row,) = [line for line in f if line.startswith('| follow | `reason` |')]
    return set(re.findall(r'`([^`]+)`', row.split('|')[3]))


def _path(points, frame='odom'):
    msg = Path()
    msg.header.frame_id = frame
    for x, y, yaw in points:
        p = PoseStamped()
        p.header.frame_id = frame
        p.pose.position.x, p.pose.position.y = float(x), float(y)
        p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.poses.append(p)
    return msg


def _start(launch, test_node, ns, sim=None, follower=None, driver_args=()):
    procs = [launch('mecanum_sim', namespace=ns, params={**SIM, **(sim or {})}),
             launch('mecanum_driver', namespace=ns, params=DRIVER, extra_args=driver_args),
             launch('mecanum_follow', namespace=ns, params={**FOLLOWER, **(follower or {})})]
    diag = test_node.collect(DiagnosticArray, '/diagnostics', depth=1000)
    truth = test_node.collect(Odometry, ns + '/ground_truth', depth=10000)
    name = ns + '/mecanum_follow'
    # ready: the pose source found, and a pose from it taken (a path before it is refused)
    ready = diagnostics(diag, name, lambda v: v.get('pose_type') == 'nav_msgs/msg/Odometry'
                        and 0.0 <= v.get('pose_age', -1.0) < 1.0, timeout=30.0)
    assert ready is not None, [p.output() for p in procs]
    # the chain discovered end to end before a path (Fast DDS may take ~3 s to match a new
    # process: a path sent before the driver hears the follower, or the sim the driver, is
    # followed late, re-timed from a base that stood still): the driver sees the follower's
    # cmd_vel and the sim the driver's wheel_commands, each in its own graph
    for node, topic in (('mecanum_driver', 'cmd_vel'), ('mecanum_sim', 'wheel_commands')):
        seen = diagnostics(diag, '%s/%s: topics' % (ns, node), lambda v: any(
            k.endswith(topic + '.publishers') and v[k] == 1 for k in v), timeout=30.0)
        assert seen is not None, (node, topic, [p.output() for p in procs])
    pub = test_node.publisher(Path, ns + '/path')
    assert test_node.wait_for_subscribers(pub)
    assert truth.wait_count(1)
    return procs, diag, truth, name, pub


def test_a_path_is_followed_to_its_goal(launch, test_node, namespace):
    procs, diag, truth, name, pub = _start(launch, test_node, namespace)
    cmd = test_node.collect(Twist, namespace + '/cmd_vel', depth=5000)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    goal = (0.3, 0.2, 0.5)
    pub.publish(_path([(0.15, 0.0, 0.0), goal]))
    done = diagnostics(diag, name, lambda v: v.get('state') == 'done', timeout=30.0)
    logs = [p.output() for p in procs]
    assert done is not None, logs
    assert 0 < done['finished_after'] and done['planned_duration'] > 0
    assert done['finished_after'] <= done['planned_duration'] + 2.0, done
    assert 'path: 2 poses, length' in logs[2] and 'bound by' in logs[2], logs[2]
    # the base is at the goal, by the truth, within goal_tolerance
    p = truth.last.pose.pose
    yaw = 2 * math.atan2(p.orientation.z, p.orientation.w)
    tol = D['goal_tolerance']
    assert math.hypot(p.position.x - goal[0], p.position.y - goal[1]) <= tol[0] + 0.005
    assert abs(math.remainder(yaw - goal[2], 2 * math.pi)) <= tol[1] + 0.01
    assert all(math.isfinite(m.linear.x + m.linear.y + m.angular.z) for m in cmd.messages)
    assert cmd.messages[-1].linear.x == 0.0 and cmd.messages[-1].angular.z == 0.0
    # the timed trajectory, latched: a late subscriber gets it, stamped by the schedule
    traj = Collector()
    test_node.node.create_subscription(Path, namespace + '/trajectory', traj, latched)
    assert traj.wait_count(1)
    stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in traj.last.poses]
    assert len(stamps) > 10 and all(b > a for a, b in zip(stamps, stamps[1:]))
    assert stamps[-1] - stamps[0] == pytest.approx(done['planned_duration'], rel=1e-3)


def test_bad_paths_are_refused_and_nothing_moves(launch, test_node, namespace):
    procs, diag, truth, name, pub = _start(launch, test_node, namespace)
    pub.publish(_path([(0.1, 0.0, 0.0), (math.nan, 0.0, 0.0)]))
    pub.publish(_path([(0.1, 0.0, 0.0), (0.2, 0.0, 0.0)], frame='map'))
    seen = diagnostics(diag, name, lambda v: v.get('bad_input.not_finite', 0) >= 1
                       and v.get('bad_input.frame_mismatch', 0) >= 1, timeout=10.0)
    logs = [p.output() for p in procs]
    assert seen is not None, logs[2]
    assert seen['state'] == 'idle' and seen['_level'] == DiagnosticStatus.WARN
    assert seen['reason'] in _documented_reasons(), seen['reason']  # 'no path yet'
    assert 'path in frame map, the pose source' in logs[2]
    assert 'path refused, nothing moves' in logs[2]
    assert wait_until(lambda: len(truth) > 50, 10.0)
    moved = max(math.hypot(m.pose.pose.position.x, m.pose.pose.position.y)
                for m in truth.messages)
    assert moved < 1e-3
    # an empty path stops a path being followed
    pub.publish(_path([(3.0, 0.0, 0.0)]))  # one pose: a go-to, about 3 s
    assert diagnostics(diag, name, lambda v: v.get('state') == 'following', 10.0) is not None
    pub.publish(Path())
    stopped = diagnostics(diag, name, lambda v: v.get('state') == 'stopped', 10.0)
    assert stopped is not None and stopped['reason'] == 'empty path'
    assert stopped['reason'] in _documented_reasons()
    assert stopped['bad_input.single_pose'] == 1
    # the one-pose path was gone to, and its warning says so (not "ignored")
    log = procs[2].output()
    assert 'path of one pose: going there (single_pose: 1 so far)' in log, log
    assert 'ignored (single_pose' not in log, log
    assert truth.wait_for(lambda m: abs(m.twist.twist.linear.x) < 1e-3
                          and m.pose.pose.position.x > 0.01, 10.0) is not None
    assert truth.last.pose.pose.position.x < 2.5  # stopped on the way


def _speed(m):
    return math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y)


def test_a_floor_worse_than_believed_fails_with_its_reason_and_stops(launch, test_node,
                                                                     namespace):
    # the follower believes mu 0.8, the floor gives 0.1: the figure-eight's schedule slides
    # the base off the path; beyond max_cross_track_error it fails (ERROR, the reason in the
    # log and the status) and stops the base, never saying done (the driver's estimate of
    # the floor kept from it: it believes 0.8)
    from mecanum_base.tools.follow_demo import figure_eight
    procs, diag, truth, name, pub = _start(launch, test_node, namespace,
                                           sim={'friction_coefficient': 0.1},
                                           driver_args=['-r', 'traction:=driver_traction'])
    pub.publish(_path(figure_eight(200)))
    failed = diagnostics(diag, name, lambda v: v.get('state') in ('failed', 'done'), 30.0)
    count = len(truth)
    log = procs[2].output()
    assert failed is not None, log
    assert failed['state'] == 'failed' and failed['reason'] == 'cross_track_error', failed
    assert failed['_level'] == DiagnosticStatus.ERROR
    assert failed['reason'] in _documented_reasons()
    assert re.search(r'\[ERROR\].*failed \(cross_track_error\): the base stopped', log), log
    # stopped: the truth comes to rest (the wheels' command is zero) and stays there
    assert wait_until(lambda: any(_speed(m) < 1e-3 for m in truth.messages[count:]), 10.0)
    rest = next(m for m in truth.messages[count:] if _speed(m) < 1e-3)
    x = rest.pose.pose.position.x
    assert wait_until(lambda: truth.last.header.stamp.sec > rest.header.stamp.sec + 1, 10.0)
    assert abs(truth.last.pose.pose.position.x - x) < 1e-3 and _speed(truth.last) < 1e-3


def test_a_path_re_sent_at_speed_goes_on_at_speed(launch, test_node, namespace):
    # a navigation stack re-sends the rest of the path as the base drives: the new path goes
    # on from the base's velocity, no stop and no slow-down at the re-send
    procs, diag, truth, name, pub = _start(launch, test_node, namespace)
    line = [(0.0, 0.0, 0.0), (2.5, 0.0, 0.0)]
    pub.publish(_path(line))
    fast = truth.wait_for(lambda m: _speed(m) > 0.5 and m.pose.pose.position.x < 0.8, 20.0)
    assert fast is not None, procs[2].output()
    here = truth.last.pose.pose.position.x
    speed = _speed(truth.last)
    count = len(truth)
    pub.publish(_path([(here + 0.02, 0.0, 0.0), (2.5, 0.0, 0.0)]))
    done = diagnostics(diag, name, lambda v: v.get('state') == 'done', 30.0)
    log = procs[2].output()
    assert done is not None, log
    assert 'going on at' in log, log
    after = [m for m in truth.messages[count:] if m.pose.pose.position.x < 1.2]
    assert after and min(_speed(m) for m in after) > 0.8 * speed, (speed, log)
