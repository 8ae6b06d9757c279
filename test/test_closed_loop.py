"""
The driver on the simulated base: cmd_vel in, odom out, compared with ground_truth.

Both are real processes over real topics. The driver stamps odom with the feedback's stamp,
so each odom message pairs with the ground_truth message of the same stamp exactly.
"""

import math
import time

from geometry_msgs.msg import Twist
from mecanum_base.core.odometry import wrap_angle, yaw_of_quaternion
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.stamps import stamp_to_sec
from mecanum_base.tools.harness import wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest

D = {name: p.default for name, p in BY_NAME.items()}
EPS = np.finfo(float).eps

# The paper's motions, ROS frame (vx, vy, wz) and sim seconds; each ends with a stop.
PAPER_MOTIONS = (
    ((0.3, 0.0, 0.0), 2.0),      # forward, paper [0, n, 0]
    ((0.0, -0.3, 0.0), 2.0),     # sideways to the right, paper [m, 0, 0]
    ((0.0, 0.0, 0.8), 2.0),      # rotation about the centre, paper [0, 0, p]
    ((0.2, 0.15, 0.4), 3.0),     # combined: an arc
)
STOP = 0.5
# At 10x a process that the scheduler holds up for a moment loses ten times the sim
# seconds: the timeouts on streams between processes (cmd_vel from this process, the
# driver's wheel_commands, the sim's wheel_states) get ten times the sim seconds, the same
# slack in wall seconds as at real time.
FAST = {'use_sim_time': True, 'cmd_vel_timeout': 10.0 * D['cmd_vel_timeout'],
        'feedback_timeout': 10.0 * D['feedback_timeout']}
FAST_SIM = {'publish_clock': True, 'real_time_factor': 10.0,
            'command_timeout': 10.0 * D['command_timeout']}


def _yaw(msg):
    q = msg.pose.pose.orientation
    return yaw_of_quaternion(q.x, q.y, q.z, q.w)


def _xy(msg):
    p = msg.pose.pose.position
    return p.x, p.y


def _run(launch, test_node, ns, sim_params=None, driver_params=None):
    """
    Start the pair, drive the paper's motions; return (odom, truth, wall s, simulated s).

    Each segment lasts its time on the sim's clock (the ground_truth stamps), so a sim that
    runs faster or slower than the wall makes the run shorter or longer.
    """
    # Subscribed before the nodes start: a sim that owns the time at 10x is 10 s into it
    # when a subscription made after its start has been discovered, a second later.
    odom = test_node.collect(Odometry, ns + '/odom', depth=5000)
    truth = test_node.collect(Odometry, ns + '/ground_truth', depth=5000)
    truth.launched = time.monotonic()
    sim = launch('mecanum_sim', namespace=ns, params=sim_params or {})
    driver = launch('mecanum_driver', namespace=ns, params=driver_params or {})
    pub = test_node.publisher(Twist, ns + '/cmd_vel')
    assert test_node.wait_for_subscribers(pub)
    assert odom.wait_count(3, timeout=15.0), 'the driver publishes no odometry'
    assert truth.wait_count(3, timeout=15.0), 'the sim publishes no ground truth'

    def now():
        return stamp_to_sec(truth.last.header.stamp)

    wall0, sim0 = time.monotonic(), now()
    end = sim0
    for twist, seconds in PAPER_MOTIONS:
        for twist, duration in ((twist, seconds), ((0.0, 0.0, 0.0), STOP)):
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.angular.z = twist
            end += duration
            while now() < end:  # a steady stream at 200 Hz wall: any rtf <= 20 keeps it up
                pub.publish(msg)
                time.sleep(0.005)
    wall, simulated = time.monotonic() - wall0, now() - sim0
    # Under load this process reads behind the others: wait for the odometry of the end.
    assert wait_until(lambda: stamp_to_sec(odom.last.header.stamp) >= end, 10.0)
    odom.logs = lambda: 'sim: %s\ndriver: %s' % (sim.output()[-2000:], driver.output()[-2000:])
    return odom, truth, wall, simulated


def _twist(msg):
    t = msg.twist.twist
    return math.hypot(t.linear.x, t.linear.y), t.linear.x, t.linear.y, t.angular.z


def _errors(odom, truth):
    """
    Pair odom and ground_truth by stamp: [(s, th, position error, yaw error, bounds)].

    s and th, distance and rotation, are the true path length and total |rotation| up to
    that stamp, from consecutive ground_truth samples (chords: never more than the true
    path). The bounds, position and yaw, are what the driver's one exponential per feedback
    interval may differ by from the sim's composition of its physics steps, with rounding
    (_integration_bound).
    """
    truths = sorted(truth.messages, key=lambda m: stamp_to_sec(m.header.stamp))
    odoms = list(odom.messages)
    stamps = sorted(stamp_to_sec(o.header.stamp) for o in odoms)
    interval = max(np.diff(stamps), default=0.0)  # missed messages only make it longer
    t0 = stamp_to_sec(truths[0].header.stamp)  # at rest until then: no rounding either
    path, s, th, bend, prev = {}, 0.0, 0.0, 0.0, None
    for m in truths:
        if prev is not None:
            s += math.dist(_xy(prev), _xy(m))
            th += abs(wrap_angle(_yaw(m) - _yaw(prev)))
            (v0, vx0, vy0, w0), (v1, vx1, vy1, w1) = _twist(prev), _twist(m)
            bend += (max(abs(w0), abs(w1)) * math.hypot(vx1 - vx0, vy1 - vy0)
                     + max(v0, v1) * abs(w1 - w0))
        t = stamp_to_sec(m.header.stamp)
        steps = (t - t0) * D['physics_rate'] + 1
        path[t] = (s, th, m, _integration_bound(interval, bend, steps, math.hypot(*_xy(m))))
        prev = m
    rows = []
    for o in odoms:
        t = stamp_to_sec(o.header.stamp)
        if t in path:
            s, th, m, (b_pos, b_yaw) = path[t]
            rows.append((s, th, math.dist(_xy(o), _xy(m)), abs(wrap_angle(_yaw(o) - _yaw(m))),
                         b_pos, b_yaw))
    return rows


def _integration_bound(interval, bend, steps, size):
    """
    Bound odometry minus truth with exact encoders: (position [m], yaw [rad]).

    Both integrate the same wheel angles through the same forward kinematics in SE(2): the
    sim composes the exponentials of its physics steps, the driver takes one exponential of
    their sum per feedback interval T. Yaw is the sum of the same increments in both, so
    they differ by rounding only: 16 ulps of pi per physics step (and per driver interval,
    fewer). Position: over an interval in which the heading turns by phi(t) from its start
    to Theta at its end, the composition moves by int (phi(t) - Theta/2) J v(t) dt more
    (to first order in the angle; it vanishes for a constant twist). With v = mean + dv and
    wz = mean + dw that is at most T^2/4 |v| max|dw| + T^2/2 max|wz| max|dv|, so at most
    T^2/2 (|v| |delta wz| + |wz| |delta v|) with the deltas the changes over the interval
    (`bend` sums them along ground_truth). The deltas are the variations because the
    twist is monotonic over T: the ESC loop's body modes (eigenvalues -25, -14 and
    -7.6 +- 9i 1/s with the default parameters) take 40 ms or more, longer than T = 10 ms.
    Headings agree, so the intervals' errors add up. Plus rounding: 16 ulps of the pose per
    physics step.
    """
    rounding = 16 * EPS * steps
    return (0.5 * interval ** 2 * bend + rounding * max(1.0, size), rounding * math.pi)


def _commanded_path():
    """Length and total rotation of the path as commanded (no transients)."""
    return (sum(math.hypot(vx, vy) * t for (vx, vy, _), t in PAPER_MOTIONS),
            sum(abs(wz) * t for (_, _, wz), t in PAPER_MOTIONS))


def _check(rows, position_bound=lambda s, th: 0.0, yaw_bound=lambda s, th: 0.0, logs=''):
    """
    Assert each pair within the integration bound plus the given (s, th) -> extra bounds.

    With exact encoders that implies the issue's 0.5 % of the distance travelled: the
    integration bound is orders of magnitude below it.
    """
    assert len(rows) > 100, 'too few odom/ground_truth pairs'
    s_end, th_end = max(row[0] for row in rows), max(row[1] for row in rows)
    length, rotation = _commanded_path()
    # Only a guard that the path was driven: at 10x on a busy machine this process's
    # commands reach the driver late, so the segments blur into each other.
    assert s_end > 0.5 * length and th_end > 0.5 * rotation, (
        'the robot did not drive the path', s_end, th_end, logs)
    for s, th, e_pos, e_yaw, b_pos, b_yaw in rows:
        bound = b_pos + position_bound(s, th)
        assert e_pos <= bound, (s, th, e_pos, bound, logs)
        bound = b_yaw + yaw_bound(s, th)
        assert e_yaw <= bound, (s, th, e_yaw, bound, logs)


def test_odometry_follows_the_true_path(launch, test_node, namespace):
    odom, truth, _, _ = _run(launch, test_node, namespace)
    _check(_errors(odom, truth), logs=odom.logs())


@pytest.mark.parametrize('ticks', [64])
def test_odometry_with_encoder_quantization_within_its_resolution(
        launch, test_node, namespace, ticks):
    # Positions are rounded to the tick: each wheel is off by at most delta/2, delta = 2 pi /
    # ticks, at any time (the error does not accumulate: it is in the absolute angle). Through
    # the forward kinematics that is at most r delta / (2k) in yaw, so the heading the
    # odometry integrates along is off by at most that and a path of length s gains up to
    # s r delta / (2k); the translation itself is off by r delta / sqrt(2) at each end and by
    # that much per radian turned (summation by parts of the rotated increments).
    r, k = D['wheel_radius'], D['half_track_width'] + D['half_wheelbase']
    delta = 2.0 * math.pi / ticks
    yaw_q = r * delta / (2.0 * k)
    trans_q = r * delta / math.sqrt(2.0)
    odom, truth, _, _ = _run(
        launch, test_node, namespace, driver_params=FAST,
        sim_params=dict(FAST_SIM, encoder_ticks_per_rev=ticks))
    rows = _errors(odom, truth)
    _check(rows, lambda s, th: yaw_q * s + trans_q * (2 + th), lambda s, th: yaw_q,
           odom.logs())
    assert max(row[3] for row in rows) > 0.01 * yaw_q  # quantization shows


@pytest.mark.alone  # the sim's pace against the wall clock
def test_sim_time_runs_ten_times_faster(launch, test_node, namespace):
    odom, truth, wall, simulated = _run(
        launch, test_node, namespace, sim_params=FAST_SIM, driver_params=FAST)
    # The sim owns the clock: its time starts at zero, so the first ground_truth heard is
    # stamped no later than rtf times the wall time since the sim was launched (however
    # long discovery took), plus a feedback period.
    rtf = FAST_SIM['real_time_factor']
    first = stamp_to_sec(truth.messages[0].header.stamp)
    assert first <= rtf * (truth.times[0] - truth.launched) + 0.01, (first, truth.times[0])
    assert simulated >= sum(d for _, d in PAPER_MOTIONS) + len(PAPER_MOTIONS) * STOP
    # The wall time is about a tenth of the simulated time. Never less: the sim does not run
    # ahead of rtf times the wall clock, so the simulated time measured here exceeds
    # rtf * wall only by the sim's lag behind its pace at the start (under 1 s of sim time,
    # or it re-anchors) and ground_truth's delivery delay then (50 ms of wall is generous):
    # 1.5 sim seconds in all. Not much more, if the machine keeps up (1/5, generously).
    assert (simulated - 1.5) / rtf <= wall <= 0.2 * simulated, (wall, simulated)
    _check(_errors(odom, truth), logs=odom.logs())
