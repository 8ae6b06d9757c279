"""
The follower takes the floor's estimate on `traction`: the real sim, driver and follower.

As in test_follow_node: the sim owns the clock, the follower's pose source is ground_truth.
The follower is told mu 0.8 (traction_coefficient); as it sets off on two legs of 1.5 m at
a right angle (it stops at the corner), an estimate of 0.15 has come on `traction` (transient-
local, as the driver publishes it; the test plays the driver here): the path is timed (or
the rest of it re-timed) with the lower mu at once. The traction polygon's accelerations
scale with mu (forward, at most mu g / sqrt 2 times traction_margin: 4.4 m/s^2 at 0.8, 0.83
at 0.15), so a leg from rest to rest takes about 1.4 s at 0.8 (at the wheels' top speed,
1.5 m/s) and at least 2 sqrt(1.5 / 0.83) = 2.7 s at 0.15. A better estimate is trusted
slowly; adapt_traction false ignores the estimate.
"""

import math

from mecanum_base.tools.harness import diagnostics
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64
from test_follow_node import _path, _start, D

G = 9.80665
MARGIN = D['traction_margin']


def test_a_worse_floor_is_taken_at_once_and_a_better_one_slowly(
        launch, test_node, namespace):
    # the driver's own estimate elsewhere: the test plays it on `traction`
    procs, diag, truth, name, pub = _start(
        launch, test_node, namespace, driver_args=['-r', 'traction:=driver_traction'])
    traction = test_node.node.create_publisher(Float64, namespace + '/traction', QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    traction.publish(Float64(data=0.15))  # before the path (mid-path: see the report)
    low = diagnostics(diag, name, lambda v: v.get('traction_estimate') == 0.15, timeout=10.0)
    assert low is not None and low['traction_used'] == pytest.approx(0.15), low
    pub.publish(_path([(0.75, 0.0, 0.0), (1.5, 0.0, 0.0), (1.5, 0.75, 0.0),
                       (1.5, 1.5, 0.0)]))
    done = diagnostics(diag, name, lambda v: v.get('state') == 'done', timeout=40.0)
    logs = [p.output() for p in procs]
    assert done is not None, logs
    assert 'the floor is worse than believed: mu 0.150' in logs[2], logs[2]
    # timed at mu 0.15: the two legs at its polygon's bound take 2 x 2.7 s at the least (at
    # 0.8 they would take 2 x 1.4 s), by the truth: from its first move to the goal (within
    # goal_tolerance), 90 % of it (the feedback may add to the schedule's accelerations)
    p = truth.last.pose.pose.position
    assert abs(p.x - 1.5) <= 0.015 and abs(p.y - 1.5) <= 0.015
    with truth.cond:
        seen = list(truth.messages)

    def t(m):
        return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
    moved = next(t(m) for m in seen if abs(m.twist.twist.linear.x) > 0.005)
    there = next(t(m) for m in seen if math.hypot(m.pose.pose.position.x - 1.5,
                                                  m.pose.pose.position.y - 1.5) <= 0.01)
    assert there - moved >= 0.9 * 2 * 2 * (1.5 / (0.15 * G / 2 ** 0.5 * MARGIN)) ** 0.5
    # a better floor: approached over RISE_TIME (5 s), not at once
    diag.clear()  # (what is waited for from here on comes after)
    traction.publish(Float64(data=0.8))
    first = diagnostics(diag, name, lambda v: v.get('traction_estimate') == 0.8, timeout=10.0)
    assert first is not None and first['traction_used'] < 0.5, first
    diag.clear()
    later = diagnostics(diag, name, lambda v: v.get('traction_used', 0.0) > first[
        'traction_used'] + 0.05, timeout=20.0)
    assert later is not None and later['traction_used'] < 0.8
    # told not to adapt: the coefficient alone
    diag.clear()
    got = test_node.set_parameters(name, {'adapt_traction': False})
    assert got is not None and got[0].successful
    told = diagnostics(diag, name, lambda v: v.get('traction_used') == 0.8, timeout=10.0)
    assert told is not None and told['traction_estimate'] == 0.8
