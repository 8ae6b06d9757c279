"""
Integration tests of mecanum_driver's slip and traction: the installed executable, real topics.

The test node plays the base: its wheel feedback (JointState every 10 ms) and, with
imu_topic, its IMU (sensor_msgs/Imu every 5 ms: each reading the mean over the period
before its stamp, with a MEMS part's noise and biases), stamped on one timeline. The base
starts from rest with its wheels spun up at 4 m/s^2 to 0.4 m/s: on a floor of mu 0.2 the
body follows at what the rollers pass while all four slide, a = mu g cos 45 deg (each
roller pushes only along its axis, at 45 deg to x), until it has caught up with its wheels.
The wheels stay consistent with each other all along (no slip residual): only the IMU sees
the slide.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from drivers import D, Driver, KIN, NS_PER_S
from mecanum_base.tools.harness import diagnostics
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

G = 9.80665
MU = 0.2
A_SLIDE = MU * G * math.cos(math.pi / 4)   # the body's acceleration while all four slide
A_WHEELS, V_TOP = 4.0, 0.4                 # the wheels' spin-up and speed
T_SLIDE = V_TOP / A_SLIDE                  # when the body has caught up [s after the start]
START_NS = 2 * NS_PER_S                    # the spin-up starts here, after 1 s at rest
T0_NS = 1 * NS_PER_S
STEP_NS = 5_000_000                        # the IMU's period; the wheels' is two
NOISE = (0.01, 0.001)                      # per reading: m/s^2, rad/s
BIAS = (0.1, -0.05, 0.005)                 # x, y [m/s^2], z [rad/s]


def wheels_at(t):
    """Return the wheels' (x, v) at t s after the start (their spin-up, then 0.4 m/s)."""
    if t <= 0.0:
        return 0.0, 0.0
    ramp = V_TOP / A_WHEELS
    if t <= ramp:
        return 0.5 * A_WHEELS * t * t, A_WHEELS * t
    return 0.5 * V_TOP * ramp + V_TOP * (t - ramp), V_TOP


def body_at(t):
    """Return the body's (x, v) at t s after the start: A_SLIDE until it caught up, then 0."""
    if t <= 0.0:
        return 0.0, 0.0
    if t <= T_SLIDE:
        return 0.5 * A_SLIDE * t * t, A_SLIDE * t
    x, _ = wheels_at(t)
    xw, _ = wheels_at(T_SLIDE)
    return 0.5 * A_SLIDE * T_SLIDE ** 2 + (x - xw), V_TOP


def imu_reading(t0, t1):
    """Return the mean acceleration over (t0, t1] s after the start: the body's velocity gained."""
    return (body_at(t1)[1] - body_at(t0)[1]) / (t1 - t0)


@pytest.fixture
def node(test_node):
    """Give the test the node conftest's test_node fixture makes."""
    return test_node


@pytest.fixture
def diag(node):
    """Everything on /diagnostics from the test's start."""
    return node.collect(DiagnosticArray, '/diagnostics', 1000)


@pytest.fixture
def driver(node, namespace, launch):
    """Start a driver of this test's own with the given parameters; stopped after it."""
    started = []

    def start(**params):
        started.append(Driver(node, namespace, params, start=launch))
        return started[-1]
    yield start
    for d in started:
        d.unsubscribe()


class Base:
    """The test node's base: wheel feedback and (with imu) IMU readings, on one timeline."""

    def __init__(self, node, d, imu=True, seed=0):
        self.d = d
        self.imu = node.publisher(Imu, d.ns + '/imu', depth=1000) if imu else None
        if imu:
            assert node.wait_for_subscribers(self.imu), d.proc.output()
        self.rng = np.random.default_rng(seed)
        self.t_ns = T0_NS
        self.extra = np.zeros(4)   # one wheel's own slip: its angle beyond the body's
        self.spin = np.zeros(4)    # and its speed

    def run(self, until_ns, wheels=wheels_at, pace=0.0005):
        """Play the base up to until_ns (each 5th feedback waited for in odom)."""
        k = 0
        while self.t_ns < until_ns:
            t0 = (self.t_ns - START_NS) * 1e-9
            self.t_ns += STEP_NS
            t1 = (self.t_ns - START_NS) * 1e-9
            if self.imu is not None:
                msg = Imu()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.t_ns, NS_PER_S)
                msg.angular_velocity.z = BIAS[2] + self.rng.normal(0.0, NOISE[1])
                a = imu_reading(t0, t1)
                msg.linear_acceleration.x = a + BIAS[0] + self.rng.normal(0.0, NOISE[0])
                msg.linear_acceleration.y = BIAS[1] + self.rng.normal(0.0, NOISE[0])
                msg.linear_acceleration.z = G
                self.imu.publish(msg)
            if (self.t_ns - T0_NS) % (2 * STEP_NS) == 0:
                x, v = wheels(t1)
                self.extra += self.spin * 2 * STEP_NS * 1e-9
                q = KIN.inverse(x, 0.0, 0.0) + self.extra
                self.d.feedback(self.t_ns, q, KIN.inverse(v, 0.0, 0.0) + self.spin)
                k += 1
                if k % 5 == 0:
                    assert self.d.odom_at(self.t_ns) is not None, self.d.proc.output()
            time.sleep(pace)


def status_of(diag, d, predicate, timeout=10.0):
    """Return the driver's first status satisfying predicate (values), or None."""
    return diagnostics(diag, d.name, predicate, timeout)


def statuses(diag, d):
    """Return the values of every status of the driver's received so far."""
    out = []
    with diag.cond:
        messages = list(diag.messages)
    for msg in messages:
        for s in msg.status:
            if s.name == d.name:
                values = {kv.key: kv.value for kv in s.values}
                values['_level'] = s.level
                out.append(values)
    return out


def test_a_slide_the_wheels_cannot_see_is_seen_said_and_taken_out_of_the_odometry(
        node, driver, diag):
    d = driver(imu_topic='imu')
    traction = node.collect(Float64, d.ns + '/traction')
    base = Base(node, d)
    base.run(START_NS, pace=0.005)       # a second at rest (of wall time too): learned
    quiet = status_of(diag, d, lambda v: 0.0 <= v['feedback_age'] <= D['feedback_timeout'])
    assert quiet['slipping'] == 'False' and quiet['_level'] == DiagnosticStatus.OK, quiet
    base.run(START_NS + 2 * NS_PER_S)                   # the spin-up, the slide, 1.7 s at speed
    # said at once, WARN while it lasts, with how much: the wheels' speed less the body's
    # at its most (at the end of the wheels' ramp), within what the IMU's period allows
    # (the body's acceleration changes by A_SLIDE within a reading's 5 ms) and its noise
    on = status_of(diag, d, lambda v: v['slipping'] == 'True')
    assert on is not None and on['_level'] == DiagnosticStatus.WARN, on
    assert 'slipping' in on['_message']
    peak = V_TOP - A_SLIDE * V_TOP / A_WHEELS
    assert on['slips'] == 1
    over = status_of(diag, d, lambda v: v['slipping'] == 'False' and v['slips'] == 1)
    assert over is not None and over['_level'] == DiagnosticStatus.OK, over
    said = max(float(v['slip']) for v in statuses(diag, d) if v['slips'] == '1')
    assert said == pytest.approx(peak, abs=A_SLIDE * STEP_NS * 1e-9 + 0.003)
    # the floor's mu, from the acceleration measured while all four slid
    assert over['traction_estimate'] == pytest.approx(MU, rel=0.05)
    assert over['traction_estimate_low'] <= MU <= over['traction_estimate_high']
    got = traction.wait_for(lambda m: True, 5.0)
    assert got is not None and got.data == pytest.approx(MU, rel=0.05)
    # latched: a subscriber that comes now gets it
    late = []
    sub = node.node.create_subscription(Float64, d.ns + '/traction', late.append, QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 5.0
    while not late and time.monotonic() < deadline:
        time.sleep(0.05)
    node.node.destroy_subscription(sub)
    assert late and late[-1].data == pytest.approx(MU, rel=0.05)

    # the odometry: the body's position (the wheels ran 38 mm ahead), its twist during the
    # slide the body's, its covariances grown while it slid, the twist's back after
    end = d.odom_at(base.t_ns)
    x_true = body_at((base.t_ns - START_NS) * 1e-9)[0]
    x_wheels = wheels_at((base.t_ns - START_NS) * 1e-9)[0]
    assert x_wheels - x_true > 0.035
    # the slide's velocity is off by up to its allowance while it lasts (T_SLIDE)
    assert end.pose.pose.position.x == pytest.approx(x_true, abs=0.003)
    mid_ns = START_NS + 150_000_000
    mid = d.odom_at(mid_ns)
    # (an odometry published before the IMU's reading of its interval came has the slide
    # of the interval before: the body's velocity changes by A_SLIDE over 10 ms)
    assert mid.twist.twist.linear.x == pytest.approx(body_at(0.15)[1],
                                                     abs=A_SLIDE * 0.01 + 0.003)
    cov = D['pose_covariance_diagonal'], D['twist_covariance_diagonal']
    assert mid.twist.covariance[0] > cov[1][0]
    assert end.pose.covariance[0] > cov[0][0] and end.pose.covariance[7] > cov[0][1]
    assert list(end.twist.covariance[::7]) == pytest.approx(cov[1], rel=1e-12)
    assert end.twist.twist.linear.x == pytest.approx(V_TOP, abs=1e-9)


def test_one_wheel_slipping_is_seen_by_the_wheels_alone(node, driver, diag):
    """No IMU: one wheel spins 2 rad/s beyond the others for 0.1 s (the residual's 1 rad/s)."""
    d = driver()
    base = Base(node, d, imu=False)

    def cruise(t):
        return 0.2 * max(t, 0.0), 0.2
    base.run(START_NS, cruise)
    base.spin[0] = 2.0
    base.run(START_NS + 100_000_000, cruise)
    base.spin[0] = 0.0
    base.run(START_NS + NS_PER_S, cruise)
    on = status_of(diag, d, lambda v: v['slipping'] == 'True')
    assert on is not None and on['_level'] == DiagnosticStatus.WARN, on
    # the residual n . w = 2 / 2 rad/s, at the rim r
    assert on['slip'] == pytest.approx(1.0 * D['wheel_radius'], rel=1e-3)
    over = status_of(diag, d, lambda v: v['slipping'] == 'False' and v['slips'] == 1)
    assert over is not None and over['_level'] == DiagnosticStatus.OK, over
    # the covariance: the twist's x grew by (r |residual| / 2)^2 while it slipped
    mid = d.odom_at(START_NS + 50_000_000)
    u = 0.5 * D['wheel_radius'] * 1.0
    assert mid.twist.covariance[0] == pytest.approx(
        D['twist_covariance_diagonal'][0] + u * u, rel=1e-9)
    end = d.odom_at(base.t_ns)
    assert end.pose.covariance[0] > D['pose_covariance_diagonal'][0]
