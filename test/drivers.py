"""
The test's ends of a mecanum_driver process: its topics, the test's /clock, feedback played.

Helpers, not tests (pytest collects test_*.py only): test_driver, test_faults and
test_driver_slip use them; the fixtures that start drivers are in conftest.py.
"""

import math
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
from mecanum_base.core.kinematics import MecanumKinematics, NULL_DIRECTION
from mecanum_base.core.params import BY_NAME
from mecanum_base.tools.harness import NodeProcess, wait_until
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_odometry import angle_diff

D = {name: p.default for name, p in BY_NAME.items()}
KIN = MecanumKinematics(D['wheel_radius'], D['half_track_width'], D['half_wheelbase'])
R, K = D['wheel_radius'], D['half_track_width'] + D['half_wheelbase']
JOINTS = list(D['wheel_joint_names'])
EPS = np.finfo(float).eps
PERIOD = 1.0 / D['command_rate']
NS_PER_S = 10 ** 9
T0_NS = 1 * NS_PER_S  # feedback timeline starts at t = 1 s: its float stamps lose nothing


class Driver:
    """One mecanum_driver process and the test node's ends of its topics."""

    def __init__(self, node, namespace, params=None, stamped=False, start=None,
                 extra_args=()):
        self.node, self.ns = node, namespace
        self.proc = (start or NodeProcess)('mecanum_driver', namespace=namespace,
                                           params=params or {}, extra_args=extra_args)
        self.stamped = stamped
        self.cmd = node.publisher(TwistStamped if stamped else Twist, namespace + '/cmd_vel')
        self.js = node.publisher(JointState, namespace + '/wheel_states', depth=1000)
        self.wheels = node.collect(Float64MultiArray, namespace + '/wheel_commands', 1000)
        self.odom = node.collect(Odometry, namespace + '/odom', 1000)
        self.name = namespace + '/mecanum_driver'
        assert node.wait_for_subscribers(self.cmd), self.proc.output()
        assert node.wait_for_subscribers(self.js), self.proc.output()
        assert node.wait_for_publishers(namespace + '/odom'), self.proc.output()
        assert node.wait_for_publishers(namespace + '/wheel_commands'), self.proc.output()
        assert wait_until(lambda: all(s.get_publisher_count() >= 1 for s in self._subs())), \
            self.proc.output()
        # Spinning: the node answers a service (until then what we send would pile up in its
        # subscriptions' queues, and the oldest would be dropped).
        assert node.get_parameters(self.name, ['wheel_radius']) is not None, self.proc.output()

    def _subs(self):
        topics = {self.ns + '/odom', self.ns + '/wheel_commands'}
        return [s for s in self.node.node.subscriptions if s.topic_name in topics]

    def unsubscribe(self):
        """
        Destroy the test node's subscriptions to this driver's odom and wheel_commands.

        Before a test's driver is stopped after the test: its zero command on exit waits (up
        to a second) for every matched subscription's acknowledgement, which a reliable
        writer gets only after its next heartbeat; with none left it exits at once.
        """
        for s in self._subs():
            self.node.node.destroy_subscription(s)

    def send(self, vx, vy, wz):
        """Publish one cmd_vel."""
        t = Twist()
        t.linear.x, t.linear.y, t.angular.z = float(vx), float(vy), float(wz)
        if self.stamped:
            msg = TwistStamped(twist=t)
            msg.header.stamp = self.node.node.get_clock().now().to_msg()
            self.cmd.publish(msg)
        else:
            self.cmd.publish(t)

    def wait_wheels(self, expected, timeout=3.0, tol=None):
        """Return the first wheel_commands equal to expected (to a few ulps), or None."""
        expected = np.asarray(expected, float)
        tol = 16 * EPS * max(1.0, np.max(np.abs(expected))) if tol is None else tol
        return self.wheels.wait_for(
            lambda m: np.allclose(m.data, expected, rtol=0, atol=tol), timeout)

    def feedback(self, t_ns, q=None, w=None, order=None, names=None):
        """Publish one JointState at t_ns (ns), joints in the given order (default ours)."""
        names = list(names or JOINTS)
        order = list(order or range(len(names)))
        msg = JointState(name=[names[i] for i in order])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
        if q is not None:
            msg.position = [float(q[i]) for i in order]
        if w is not None:
            msg.velocity = [float(w[i]) for i in order]
        self.js.publish(msg)
        return msg

    def odom_at(self, t_ns, timeout=5.0):
        """Return the odom message stamped t_ns, or None."""
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self.odom.wait_for(
            lambda m: (m.header.stamp.sec, m.header.stamp.nanosec) == (sec, nsec), timeout)

    def stop(self):
        """SIGINT the process; returns its exit code."""
        return self.proc.stop()


def play(driver, twist, n, dt_ns=10_000_000, t0_ns=T0_NS, positions=True, velocities=True,
         slip=0.0, shuffle=None, q0=None, pace=0.001, sync=True):
    """
    Play n intervals of feedback of a constant body twist; returns the stamps (ns).

    The stamps run faster than the wall clock. With sync, every fifth message waits for its
    odom, so the driver's subscription queue (depth 10) never overflows: a dropped run of
    messages would look like a feedback gap, which is not integrated.
    """
    w = KIN.inverse(*twist) + slip * NULL_DIRECTION
    q0 = np.zeros(4) if q0 is None else np.asarray(q0, float)
    stamps = []
    for i in range(n + 1):
        t_ns = t0_ns + i * dt_ns
        order = list(range(4))
        if shuffle is not None:
            shuffle.shuffle(order)
        q = q0 + w * ((t_ns - t0_ns) / NS_PER_S)
        driver.feedback(t_ns, q if positions else None, w if velocities else None, order)
        stamps.append(t_ns)
        if sync and (i % 5 == 0 or i == n):
            assert driver.odom_at(t_ns) is not None, driver.proc.output()
        time.sleep(pace)
    return stamps


def pose(msg):
    """(x, y, yaw) of an Odometry message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return p.x, p.y, 2.0 * math.atan2(q.z, q.w)


def assert_pose(msg, expected, n, size):
    """Assert the message's pose is the expected one, to the rounding of n intervals."""
    tol = 16 * EPS * n * max(1.0, size)
    x, y, yaw = pose(msg)
    assert abs(x - expected[0]) <= tol, (x, expected)
    assert abs(y - expected[1]) <= tol, (y, expected)
    assert abs(angle_diff(yaw, expected[2])) <= tol, (yaw, expected)


def finite(messages):
    """Whether every number in these wheel_commands / odom messages is finite."""
    for m in messages:
        if isinstance(m, Float64MultiArray):
            values = list(m.data)
        else:
            values = list(pose(m)) + [m.twist.twist.linear.x, m.twist.twist.linear.y,
                                      m.twist.twist.angular.z]
        if not all(math.isfinite(v) for v in values):
            return False
    return True


def assert_no_jump(driver, twist, gaps=()):
    """
    Assert all outputs finite, and no pose faster than the twist from the one before.

    gaps: (from_ns, to_ns) intervals of feedback that are not integrated (no motion).
    """
    with driver.odom.cond:
        msgs = list(driver.odom.messages)
    assert finite(msgs) and finite(driver.wheels.messages)
    speed = math.hypot(twist[0], twist[1])
    for a, b in zip(msgs, msgs[1:]):
        ta, tb = _ns(a.header.stamp), _ns(b.header.stamp)
        dt = (tb - ta - sum(hi - lo for lo, hi in gaps if ta <= lo and hi <= tb)) / NS_PER_S
        (xa, ya, _), (xb, yb, _) = pose(a), pose(b)
        assert math.hypot(xb - xa, yb - ya) <= speed * dt * (1 + 1e-9) + 1e-12


def _ns(stamp):
    return stamp.sec * NS_PER_S + stamp.nanosec


class SimClock:
    """The test's /clock, in the test's namespace (the driver's /clock is remapped to it)."""

    def __init__(self, node, namespace, t_ns=100 * NS_PER_S):
        self.pub = node.publisher(Clock, namespace + '/clock')
        self.t_ns = t_ns
        self.published_at = None  # time.monotonic() of the last publish

    def set_to(self, t_ns):
        """Publish the clock at t_ns."""
        self.t_ns = t_ns
        sec, nsec = divmod(t_ns, NS_PER_S)
        self.pub.publish(Clock(clock=Time(sec=sec, nanosec=nsec)))
        self.published_at = time.monotonic()

    def advance(self, dt_ns):
        """Move the clock on by dt_ns and publish it."""
        self.set_to(self.t_ns + dt_ns)


def clock_ticks(d, clock, n, period_ns=None):
    """
    Move the test's clock n periods, one at a time, each tick waited for; returns them.

    Two clock steps the driver takes before its timer runs would be one jump, one tick: so
    whatever was sent before must have come back before this starts.
    """
    period_ns = round(PERIOD * NS_PER_S) if period_ns is None else period_ns
    start = len(d.wheels)
    for k in range(1, n + 1):
        clock.advance(period_ns)
        assert d.wheels.wait_count(start + k), (k, d.proc.output())
    with d.wheels.cond:
        return d.wheels.messages[start:]
