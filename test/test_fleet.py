"""
A fleet of bases in one sim: the pure Fleet, the clock watch, and mecanum_sim with `robots`.

The pure tests run the demo path through a Fleet and through lone SimulatedBase objects and
compare them bit for bit; the process tests start the installed mecanum_sim with `robots`
and check what a user sees: topics and frames per base, per-base values, one /clock, one
status per base, and a fleet of one that gives the single sim's feedback bit for bit.
"""

import functools
import importlib.util
import math
import os
import re
import sys
import time
import types

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from hypothesis import assume, given, HealthCheck, settings
from hypothesis import strategies as st
from lanes import examples
from mecanum_base.core import params
from mecanum_base.core.arrays import ARRAYS
from mecanum_base.core.clock_watch import ClockWatch
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.odometry import yaw_of_quaternion
from mecanum_base.core.params import BY_NAME, SIM
from mecanum_base.core.stamps import stamp_to_sec
from mecanum_base.physics import contact
from mecanum_base.physics.checks import combination_refusals
from mecanum_base.physics.fleet import (_Batch, Fleet, FleetInterface, MIN_BATCH, PER_ROBOT,
                                        SHARED)
from mecanum_base.physics.fleet_process import FleetProcess
from mecanum_base.physics.simulated_base import SimulatedBase
from mecanum_base.tools.demo import PATH
from mecanum_base.tools.harness import CONFIG, diagnostics, LIB_DIR, SHARE_DIR, wait_until
from mecanum_base.tools.launch_plan import fleet_plan, parameter_files, robot_names, Start
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_contact import _ANGLE, _COM, _SCALES, _schema_float
import yaml

D = {name: p.default for name, p in BY_NAME.items()}
KIN = MecanumKinematics(D['wheel_radius'], D['half_track_width'], D['half_wheelbase'])
ROBOT_PARAMS = [
    {'dynamics_model': 'roller_contact', 'friction_coefficient': 0.3},
    {'dynamics_model': 'roller_contact', 'actual_wheel_radius_scale': [1.02, 1.0, 0.98, 1.0],
     'initial_pose': [2.0, -1.0, 0.5]},
    {'dynamics_model': 'rigid_body', 'mass': 14.0, 'esc_kp': 0.2},
    {'dynamics_model': 'paper', 'encoder_ticks_per_rev': 4096, 'feedback_noise_std': 0.01},
]


# The demo path's segments held a quarter of their time (1-1.5 s): each still spins up,
# settles on its fast path and leaves it; more of the same steady state adds no case.
HELD = 0.25


def drive(step, periods, setpoint):
    """Drive the demo path's first segments: setpoint(i, w) then step() once per period."""
    for _, duration, twist in PATH[:4]:
        setpoint(KIN.inverse(*twist))
        for _ in range(int(round(HELD * duration * periods))):
            yield step()


def demo(setpoint, step):
    """Give the commands of `drive`: the demo path's first segments."""
    return drive(step, 100, setpoint)


def changing(rng_seed, periods=200):
    """
    Return commands of a new random setpoint every 7 periods, some to rest.

    Hold a while (the fast paths), then jump (spin-ups, saturation, slides).
    """
    def commands(setpoint, step):
        rng = np.random.default_rng(rng_seed)
        w = np.zeros(4)
        for k in range(periods):
            if k % 7 == 0:
                w = KIN.inverse(*rng.uniform([-0.5, -0.5, -1.5], [0.5, 0.5, 1.5]))
                w = w * (1.0 if rng.random() < 0.7 else 0.0)
            setpoint(w)
            yield step()
    return commands


def run_alone(params, commands=demo):
    """Feedback of one SimulatedBase along the commands, a row per feedback period."""
    base = SimulatedBase(**params)

    def step():
        base.advance()
        q, qd, u = base.feedback()
        return np.concatenate([q, qd, u, (base.pose.x, base.pose.y, base.pose.yaw),
                               base.twist])
    return np.array(list(commands(base.set_setpoint, step)))


def run_fleet(robots, commands=demo, **options):
    """Give the same for every base of a Fleet, stepped together: (periods, N, 18)."""
    fleet = Fleet(robots, **options)

    def setpoint(w):
        for i in range(len(fleet)):
            fleet.set_setpoint(i, w)

    def step():
        fleet.advance()
        fb = fleet.feedback()
        return np.hstack([fb.positions, fb.velocities, fb.efforts, fleet.poses(),
                          fleet.twists()])
    return np.array(list(commands(setpoint, step)))


def test_a_fleet_of_one_is_the_base_alone_bit_for_bit():
    for values in ROBOT_PARAMS:
        alone, fleet = run_alone(values), run_fleet([values])
        assert fleet.shape == (len(alone), 1, 18)
        assert np.array_equal(fleet[:, 0], alone), values  # bit for bit, not approximately


def test_each_base_of_a_fleet_moves_as_if_alone():
    """No base touches another: each row is that base's own run, whatever the others do."""
    fleet = run_fleet(ROBOT_PARAMS)
    for i, values in enumerate(ROBOT_PARAMS):
        assert np.array_equal(fleet[:, i], run_alone(values)), values
    # and they did differ: the per-base values were each base's own
    assert not np.array_equal(fleet[:, 0], fleet[:, 1])
    assert fleet[0, 1, 12:15] == pytest.approx([2.0, -1.0, 0.5], abs=0.01)  # initial_pose


# Bases that differ in every way the arrays carry: models, loads with and without transfer,
# sliding (mu 0.3), saturating ESCs (a small torque limit), rolling resistance or none,
# rollers off 45 degrees, radii, poses, gains, encoder ticks and noise.
MANY = ROBOT_PARAMS + [
    {'dynamics_model': 'roller_contact'},
    {'dynamics_model': 'roller_contact', 'center_of_mass': [0.01, -0.02, 0.0]},
    {'dynamics_model': 'roller_contact', 'max_wheel_torque': 0.3, 'esc_ki': 8.0},
    {'dynamics_model': 'roller_contact', 'actual_roller_angle': [44.0, 45.0, 47.0, 45.0],
     'encoder_ticks_per_rev': 1024, 'feedback_noise_std': 0.02, 'noise_seed': 3},
    {'dynamics_model': 'roller_contact', 'rolling_resistance': 0.0, 'mass': 8.0},
    {'dynamics_model': 'rigid_body'},
    {'dynamics_model': 'rigid_body', 'rolling_resistance': 0.0, 'initial_pose': [0, 0, 3.0]},
    {'dynamics_model': 'rigid_body', 'center_of_mass': [0.03, 0.01, 0.05],
     'actual_wheel_radius_scale': [1.0, 1.01, 1.0, 0.99]},
    {'dynamics_model': 'paper', 'max_wheel_torque': 0.3},
]


@functools.lru_cache(maxsize=None)
def many_alone(i, changing_seed=None):
    """run_alone of MANY[i] (on the demo path, or changing(seed)), run once per session."""
    return run_alone(MANY[i], demo if changing_seed is None else changing(changing_seed))


@pytest.mark.parametrize('min_batch', [1, 2, MIN_BATCH])
def test_bases_stepped_as_arrays_are_each_base_alone_bit_for_bit(min_batch):
    """The batched fast paths (any batch size) give exactly each base's own run."""
    fleet = run_fleet(MANY, min_batch=min_batch)
    for i, values in enumerate(MANY):
        assert np.array_equal(fleet[:, i], many_alone(i)), values   # ==, every bit
    fleet = run_fleet(MANY, changing(5), min_batch=min_batch)
    for i, values in enumerate(MANY):
        assert np.array_equal(fleet[:, i], many_alone(i, 5)), values


def test_the_arrays_did_the_stepping():
    """The fast paths of a fleet this size run as arrays, and bases leave them and rejoin."""
    counts = {'rolling_step': 0, 'fixed_step': 0, 'left': 0}
    step, leave = _Batch._step, _Batch._leave

    def counting(self, n):
        counts[self.law.__name__] += len(self.bases)
        step(self, n)

    def leaving(self, out, n):
        counts['left'] += len(out)
        leave(self, out, n)
    try:
        _Batch._step, _Batch._leave = counting, leaving
        path = run_fleet(MANY, min_batch=2)
        run_fleet(MANY, changing(5), min_batch=2)
    finally:
        _Batch._step, _Batch._leave = step, leave
    steps = (len(path) + 200) * 10 * len(MANY)
    assert counts['rolling_step'] > 0.3 * steps and counts['fixed_step'] > 0.05 * steps, counts
    assert counts['left'] > 100, counts


def test_bases_whose_wheels_lift_step_as_arrays_bit_for_bit():
    """A high centre of mass, strong ESCs: loads that would go negative, shared out again."""
    robots = [{'dynamics_model': model, 'center_of_mass': [0.0, 0.0, hc], 'esc_kp': 2.0,
               'max_wheel_torque': 20.0, 'friction_coefficient': 3.0}
              for model in ('roller_contact', 'rigid_body') for hc in (0.6, 1.0)]
    lifted, original = [0], contact.loads

    def counting(xp, c, ax, ay=None):
        if xp is ARRAYS and c.h.size > 1:   # in the arrays of a batch
            sideways = 0.0 if ay is None else c.n_ay * ay
            lifted[0] += bool(np.any(c.n0 + c.n_ax * ax + sideways < 0.0))
        return original(xp, c, ax, ay)
    try:
        contact.loads = counting
        fleet = run_fleet(robots, changing(3, 150), min_batch=2)
    finally:
        contact.loads = original
    assert lifted[0] > 10
    for i, values in enumerate(robots):
        assert np.array_equal(fleet[:, i], run_alone(values, changing(3, 150))), values


def test_sums_in_order_are_the_scalar_sums():
    rng = np.random.default_rng(1)
    for robots in (1, 2, 3, 8, 50):
        for shape, axis in (((3, 8, robots), 1), ((4, robots), 0)):
            a = rng.standard_normal(shape) * 10.0 ** rng.integers(-8, 8, shape)
            in_order = np.take(a, 0, axis=axis) + np.take(a, 1, axis=axis)
            for k in range(2, shape[axis]):
                in_order = in_order + np.take(a, k, axis=axis)
            assert np.array_equal(ARRAYS.sum_rows(a, axis), in_order)


_PER_BASE = st.fixed_dictionaries({
    'dynamics_model': st.sampled_from(['paper', 'rigid_body', 'roller_contact']),
    **{n: _schema_float(n) for n in ('mass', 'inertia_z', 'wheel_inertia', 'viscous_friction',
                                     'friction_coefficient', 'max_wheel_torque', 'esc_kp',
                                     'esc_ki')},
    'rolling_resistance': st.sampled_from([0.0, 0.01, 1.0]) | st.floats(0.0, 1.0),
    'center_of_mass': _COM, 'actual_wheel_radius_scale': _SCALES,
    'actual_roller_angle': _ANGLE,
    'initial_pose': st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3)})


@settings(max_examples=examples(25), deadline=None,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(st.lists(_PER_BASE, min_size=2, max_size=4), st.sampled_from([250.0, 1000.0, 4000.0]),
       st.integers(0, 2 ** 31))
def test_batched_bases_equal_the_bases_alone_over_the_schema(robots, rate, seed):
    robots = [dict(r, physics_rate=rate) for r in robots]
    for r in robots:
        if r['dynamics_model'] == 'paper':
            r['actual_roller_angle'] = [45.0]
        assume(not combination_refusals(dict(D, **r), SIM))
    fleet = run_fleet(robots, changing(seed, periods=40), min_batch=1)
    for i, values in enumerate(robots):
        assert np.array_equal(fleet[:, i], run_alone(values, changing(seed, periods=40)))


def test_a_set_that_changes_nothing_rebuilds_nothing():
    fleet = Fleet([{'dynamics_model': 'roller_contact'}])
    base = fleet.bases[0]
    body = base.body
    assert fleet.configure(0, **{n: base.p[n] for n in PER_ROBOT + SHARED}) == []
    assert base.body is body  # nothing rebuilt
    base.set_setpoint(KIN.inverse(0.3, 0.1, 0.2))
    for _ in range(20):
        fleet.advance()
    t, pose = fleet.time, (base.pose.x, base.pose.y)
    assert fleet.configure(0, esc_kp=0.2) == ['esc_kp']
    # the running model took the new gain; time, pose and motion carry on
    assert base.p['esc_kp'] == 0.2 and fleet.time == t and (base.pose.x, base.pose.y) == pose
    fleet.advance()
    assert fleet.time == pytest.approx(t + 0.01, abs=1e-12)


def test_the_node_steps_a_fleet_through_its_interface_alone():
    """Fleet and FleetProcess are one FleetInterface: all mecanum_sim uses of either is in it."""
    assert issubclass(Fleet, FleetInterface) and issubclass(FleetProcess, FleetInterface)
    assert not Fleet.separate and FleetProcess.separate
    for cls in (Fleet, FleetProcess):
        assert not getattr(cls, '__abstractmethods__', None), cls  # every method given
    source = open(os.path.join(os.path.dirname(__file__), '..', 'mecanum_base', 'nodes',
                               'sim.py')).read()
    used = set(re.findall(r'\bfleet\.(\w+)', source))
    assert {'advance', 'feedback', 'time', 'separate', 'close'} <= used, used
    # take_back: the one call that is the worker's alone (moving the fleet back here)
    assert used - set(dir(FleetInterface)) <= {'Fleet', 'FleetProcess'}, used
    assert re.findall(r'\bworker\.(\w+)', source) == ['take_back', 'queued', 'advance']


def test_the_bases_share_one_clock():
    with pytest.raises(ValueError, match='physics_rate'):
        Fleet([{}, {'physics_rate': 500.0}])
    with pytest.raises(ValueError):
        Fleet([])
    fleet = Fleet([{}, {}])
    assert fleet.configure_all(feedback_rate=50.0) == ['feedback_rate']
    assert fleet.period_steps == 20 and all(b.period_steps == 20 for b in fleet.bases)


# The clock watch ----------------------------------------------------------------------

S = 1_000_000_000


def test_a_clock_that_stands_still_for_the_timeout_has_stopped():
    watch = ClockWatch(timeout_ns=S // 2)
    ran = 7 * S  # a clock that ran to 7 s (before its first tick it is waiting, not stopped)
    assert not watch.update(ros_ns=ran, steady_ns=0)
    assert not watch.update(ran, S // 2)           # exactly the timeout: not yet
    assert watch.update(ran, S // 2 + 1)
    assert watch.stalled_for(S) == pytest.approx(1.0)
    assert not watch.update(ran + 1, S)            # it moved: not stopped any more
    assert not ClockWatch(0).update(ran, 100 * S)  # 0 disables


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.tuples(st.integers(1, 10 ** 9), st.integers(0, 10 ** 9 - 1)),
                min_size=1, max_size=50))
def test_a_clock_that_moves_never_stops(steps):
    """However slowly or fast the ROS clock moves, as long as it moves within the timeout."""
    watch, ros, steady = ClockWatch(S), 0, 0
    for d_ros, d_steady in steps:
        ros, steady = ros + d_ros, steady + d_steady
        assert not watch.update(ros, steady)


# mecanum_sim with robots ----------------------------------------------------------------

def stamp(msg):
    """Return a message's header stamp in seconds."""
    return stamp_to_sec(msg.header.stamp)


def _stream(pubs, w, seconds, rate=50.0, until=None):
    """Stream a command to every base for `seconds` of wall time, or until until() holds."""
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until is not None and until()):
        for pub in pubs:
            pub.publish(Float64MultiArray(data=[float(x) for x in w]))
        time.sleep(1.0 / rate)


def _settled(truth, a, b, rel=2e-7):
    """
    Return the pairs of ground_truth (a's, b's) of one stamp where both bases are at speed.

    At speed: each moving forward within rel of its last speed. Their speed loops converge
    exponentially; a base whose first commands came later converges later. rel 2e-7 leaves
    the ratio of the two speeds within 4e-7 of its steady value, under the 1e-6 it is held
    to.
    """
    by_stamp = {stamp(m): m for m in list(truth[b].messages)}
    pairs = [(m, by_stamp[stamp(m)]) for m in list(truth[a].messages)
             if stamp(m) in by_stamp and m.twist.twist.linear.x > 0.25]
    if not pairs:
        return []
    last = [m.twist.twist.linear.x for m in pairs[-1]]
    return [(m1, m2) for m1, m2 in pairs
            if all(abs(m.twist.twist.linear.x - v) <= rel * v for m, v in zip((m1, m2), last))]


def test_a_fleet_has_topics_frames_values_and_a_status_per_base(launch, test_node, namespace):
    names = ['robot1', 'robot2']
    sim = launch('mecanum_sim', namespace=namespace, params={
        'robots': names, 'publish_clock': True, 'real_time_factor': 2.0,
        'robot2.initial_pose': [1.0, 2.0, math.pi / 2],
        'robot2.actual_wheel_radius_scale': [1.1, 1.1, 1.1, 1.1], 'robot2.esc_kp': 0.1})
    truth = {n: test_node.collect(Odometry, '%s/%s/ground_truth' % (namespace, n), depth=2000)
             for n in names}
    states = {n: test_node.collect(JointState, '%s/%s/wheel_states' % (namespace, n),
                                   depth=2000) for n in names}
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    clock = test_node.collect(ClockMsg, '/clock', depth=2000)
    pubs = [test_node.publisher(Float64MultiArray, '%s/%s/wheel_commands' % (namespace, n))
            for n in names]
    assert all(test_node.wait_for_subscribers(p) for p in pubs), sim.output()
    w = KIN.inverse(0.3, 0.0, 0.0)
    # until both bases have been at speed for 0.3 s of simulated time (30 periods); taken
    # then, before the command times out and they slow down
    _stream(pubs, w, 20.0, until=lambda: len(_settled(truth, *names)) >= 30)
    pairs = _settled(truth, *names)
    assert sim.alive(), sim.output()
    # one /clock for all, and it only goes forward
    assert test_node.node.count_publishers('/clock') == 1
    ticks = [stamp_to_sec(m.clock) for m in list(clock.messages)]
    assert len(ticks) > 50 and ticks == sorted(ticks)
    # each base's frames carry its name; robot2 starts where its initial_pose puts it
    for n in names:
        m = truth[n].last
        assert (m.header.frame_id, m.child_frame_id) == (n + '/odom', n + '/base_link')
        assert list(states[n].last.name) == D['wheel_joint_names']
    first = {n: truth[n].messages[0].pose.pose for n in names}
    assert (first['robot1'].position.x, first['robot1'].position.y) == pytest.approx(
        (0.0, 0.0), abs=0.01)
    assert (first['robot2'].position.x, first['robot2'].position.y) == pytest.approx(
        (1.0, 2.0), abs=0.01)
    o = first['robot2'].orientation
    assert yaw_of_quaternion(o.x, o.y, o.z, o.w) == pytest.approx(math.pi / 2, abs=0.01)
    # the same wheel speeds drive robot2 (wheels 10 % larger, turned 90 degrees) 10 % faster
    # along its own x, which is the floor's y: the per-base value is its own. Compared where
    # both are at speed (one may have started later: its first commands in before the sim's
    # subscription matched them, under load a few seconds)
    assert len(pairs) >= 30, sim.output()
    for m1, m2 in pairs:
        v1, v2 = m1.twist.twist.linear.x, m2.twist.twist.linear.x
        assert v2 == pytest.approx(1.1 * v1, rel=1e-6)
    # and it goes 10 % farther over the same stretch of time
    d1 = pairs[-1][0].pose.pose.position.x - pairs[0][0].pose.pose.position.x
    d2 = pairs[-1][1].pose.pose.position.y - pairs[0][1].pose.pose.position.y
    assert d2 == pytest.approx(1.1 * d1, rel=0.02) and d1 > 0.05
    # a status of its own for each base, counting its own bad input
    pubs[1].publish(Float64MultiArray(data=[1.0, 2.0]))
    node = namespace + '/mecanum_sim'
    got = diagnostics(diags, node + ': robot2', lambda v: v.get('bad_input_count') == 1,
                      10.0)
    assert got is not None, sim.output()
    assert got['_level'] == DiagnosticStatus.WARN and got['bad_input.command_length'] == 1
    one = diagnostics(diags, node + ': robot1', timeout=5.0)
    assert one is not None and one['bad_input_count'] == 0
    assert one['_level'] == DiagnosticStatus.OK
    # a base's own value given at start-up is a parameter of the sim, settable at run time
    (result,) = test_node.set_parameters(node, {'robot2.esc_kp': 0.2})
    assert result.successful, result.reason
    assert test_node.get_parameters(node, ['robot2.esc_kp', 'esc_kp']) == {
        'robot2.esc_kp': 0.2, 'esc_kp': D['esc_kp']}
    assert sim.alive(), sim.output()


def test_a_fleet_of_one_gives_the_single_sims_feedback_bit_for_bit(
        launch, test_node, namespace):
    """
    Both sims follow the test's /clock, so both step the same simulated periods.

    The clock is held still while the command reaches both (so it takes effect at the same
    simulated time in each), then stepped a feedback period at a time: the two runs are the
    same computation, and every wheel_states and ground_truth must be equal, bit for bit.
    """
    params = {'use_sim_time': True, 'command_timeout': 60.0, 'dynamics_model': 'roller_contact',
              'friction_coefficient': 0.3, 'encoder_ticks_per_rev': 2048,
              'feedback_noise_std': 0.02, 'noise_seed': 7}
    single = launch('mecanum_sim', namespace=namespace + '/single', params=params)
    fleet = launch('mecanum_sim', namespace=namespace + '/fleet',
                   params=dict(params, robots=['robot1']))
    topics = {'single': namespace + '/single/', 'fleet': namespace + '/fleet/robot1/'}
    states = {k: test_node.collect(JointState, t + 'wheel_states', depth=1000)
              for k, t in topics.items()}
    truth = {k: test_node.collect(Odometry, t + 'ground_truth', depth=1000)
             for k, t in topics.items()}
    commands = {k: test_node.publisher(Float64MultiArray, t + 'wheel_commands')
                for k, t in topics.items()}
    clock_pub = test_node.publisher(ClockMsg, '/clock')
    assert test_node.wait_for_subscribers(clock_pub, n=2), (single.output(), fleet.output())
    assert all(test_node.wait_for_subscribers(p) for p in commands.values())
    t0 = 500.0
    for _ in range(100):  # both anchor their time at t0 (the clock stands still meanwhile)
        clock_pub.publish(ClockMsg(clock=Time(seconds=t0).to_msg()))
        time.sleep(0.01)
    w = KIN.inverse(0.4, 0.3, 0.8)
    for pub in commands.values():
        pub.publish(Float64MultiArray(data=w.tolist()))
    time.sleep(1.0)  # delivered to both before the clock moves
    period = 1.0 / D['feedback_rate']
    n = 100
    for i in range(1, n + 1):
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=round((t0 + i * period) * 1e9))
                                   .to_msg()))
        time.sleep(0.005)
    assert wait_until(lambda: all(len(c) >= n - 1 for c in states.values()), 10.0), \
        (len(states['single']), len(states['fleet']), single.output(), fleet.output())
    assert single.alive() and fleet.alive()
    got = {k: {stamp(m): m for m in list(c.messages)} for k, c in states.items()}
    common = sorted(set(got['single']) & set(got['fleet']))
    assert len(common) >= n - 1
    moving = 0
    for t in common:
        a, b = got['single'][t], got['fleet'][t]
        assert (list(a.position), list(a.velocity), list(a.effort)) == (
            list(b.position), list(b.velocity), list(b.effort)), t
        moving += max(abs(v) for v in a.velocity) > 1.0
    assert moving > n / 2  # the command took effect, in both
    poses = {k: {stamp(m): m.pose.pose for m in list(c.messages)} for k, c in truth.items()}
    for t in common:
        a, b = poses['single'].get(t), poses['fleet'].get(t)
        if a is not None and b is not None:
            assert (a.position.x, a.position.y, a.orientation.z, a.orientation.w) == (
                b.position.x, b.position.y, b.orientation.z, b.orientation.w), t


# fleet.launch.py --------------------------------------------------------------------------

FLEET_LAUNCH = os.path.join(SHARE_DIR, 'launch', 'fleet.launch.py')


def test_the_plan_names_the_bases_and_gives_each_driver_its_namespace():
    assert robot_names('3') == ['robot1', 'robot2', 'robot3']
    for text in ('alpha,beta', '[alpha, beta]', "['alpha', 'beta']", 'alpha beta'):
        assert robot_names('7', text) == ['alpha', 'beta']  # robots replaces count
    with pytest.raises(ValueError):
        robot_names('0')
    sim, *drivers = fleet_plan('2', use_sim_time='true', real_time_factor='2')
    assert sim == Start('mecanum_sim', '', {'robots': ['robot1', 'robot2'],
                                            'use_sim_time': False, 'publish_clock': True,
                                            'real_time_factor': 2.0})
    assert drivers == [Start('mecanum_driver', n, {'use_sim_time': True, 'tf_frame_prefix': n})
                       for n in ('robot1', 'robot2')]
    sim, driver = fleet_plan('1', use_sim_time='false')
    assert sim.params['publish_clock'] is False and driver.params['use_sim_time'] is False
    # every value is one the node's schema takes
    for start in fleet_plan('3'):
        role = params.SIM if start.executable == 'mecanum_sim' else params.DRIVER
        schema = {p.name: p for p in params.for_node(role)}
        for name, value in start.params.items():
            if name != 'use_sim_time':
                assert schema[name].validate(value) is None, (name, value)


class _Recorded:
    """A stand-in for a launch action: it keeps what it was made with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Configuration(_Recorded):

    def perform(self, context):
        return context[self.args[0]]


def _load_with_recording_stand_ins(monkeypatch):
    """
    Load the installed fleet.launch.py with the launch packages replaced by recorders.

    The launch packages are not on PyPI: here the file's own code runs (its arguments, its
    plan, its Node actions), and what it hands to launch is recorded, not launched.
    """
    modules = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros', 'launch_ros.actions')}
    modules['launch'].LaunchDescription = _Recorded
    modules['launch.actions'].DeclareLaunchArgument = _Recorded
    modules['launch.actions'].OpaqueFunction = _Recorded
    modules['launch.substitutions'].LaunchConfiguration = _Configuration
    modules['launch_ros.actions'].Node = _Recorded
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setattr(sys, 'dont_write_bytecode', True)  # no __pycache__ in share/
    # as in a sourced ROS environment: the ament index of this install
    monkeypatch.setenv('AMENT_PREFIX_PATH', sys.prefix)
    spec = importlib.util.spec_from_file_location('fleet_launch', FLEET_LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_calibration_file_is_the_drivers_and_comes_after_the_params_file():
    sim, *drivers = fleet_plan('2')
    assert parameter_files(sim, CONFIG, '') == [CONFIG]
    assert parameter_files(sim, CONFIG, '/c.yaml') == [CONFIG]  # the sim has no calibration
    for driver in drivers:
        assert parameter_files(driver, CONFIG, '') == [CONFIG]  # none: the main file alone
        assert parameter_files(driver, CONFIG, '/c.yaml') == [CONFIG, '/c.yaml']


@pytest.mark.parametrize('given', [{}, {'count': '3', 'real_time_factor': '2.5'},
                                   {'robots': '[alpha, beta]', 'use_sim_time': 'false'},
                                   {'calibration_file': '/path/calibration.yaml'}])
def test_the_launch_file_starts_the_plan(monkeypatch, given):
    """Each node of generate_launch_description is a Start of the plan, with its files."""
    module = _load_with_recording_stand_ins(monkeypatch)
    description = module.generate_launch_description()
    (entities,) = description.args
    values = {}
    for e in entities[:-1]:
        (name,) = e.args
        assert e.kwargs['description'].strip(), name
        values[name] = e.kwargs['default_value']
    assert os.path.samefile(values['params_file'], CONFIG)
    assert values['calibration_file'] == ''  # none
    assert set(values) == {'count', 'robots', 'use_sim_time', 'real_time_factor',
                           'params_file', 'calibration_file'}
    values.update(given)
    nodes = entities[-1].kwargs['function'](values)
    plan = fleet_plan(values['count'], values['robots'], values['use_sim_time'],
                      values['real_time_factor'])
    assert len(nodes) == len(plan)
    for node, start in zip(nodes, plan):
        assert node.kwargs == {
            'package': 'mecanum_base', 'executable': start.executable,
            'name': start.executable, 'namespace': start.namespace, 'output': 'screen',
            'parameters': parameter_files(start, values['params_file'],
                                          values['calibration_file']) + [start.params]}
        calibrated = start.executable == 'mecanum_driver' and 'calibration_file' in given
        assert len(node.kwargs['parameters']) == (3 if calibrated else 2)
        assert os.access(os.path.join(LIB_DIR, start.executable), os.X_OK)


def test_the_launch_file_with_the_real_launch_packages():
    """Where ROS 2 is installed: the real launch builds the same nodes (skipped without it)."""
    pytest.importorskip('launch_ros', reason='the launch packages are not on PyPI: this '
                        'needs a ROS 2 install; the test above runs the file without them')
    import launch
    sys.dont_write_bytecode = True
    spec = importlib.util.spec_from_file_location('fleet_launch_real', FLEET_LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = launch.LaunchContext()
    context.launch_configurations['count'] = '3'
    opaque = None
    for entity in description.entities:
        if isinstance(entity, launch.actions.DeclareLaunchArgument):
            entity.execute(context)
        else:
            opaque = entity
    nodes = opaque.execute(context)
    assert len(nodes) == 4


def test_the_fleet_comes_up_as_the_launch_file_starts_it(launch, test_node, namespace,
                                                         tmp_path):
    """
    What `ros2 launch mecanum_base fleet.launch.py count:=2 calibration_file:=...` starts.

    Each Start of the plan as a process (under the test's namespace, as a pushed namespace
    would put it), with the files the launch file gives it (the installed parameter file;
    the drivers also the calibration, whose section for robot2 only robot2 takes): a
    cmd_vel to robot2 moves robot2, in its frames, on the sim's one /clock, and robot1 stays
    where it is.
    """
    calibration = tmp_path / 'calibration.yaml'
    calibration.write_text('%s/robot2/mecanum_driver:\n  ros__parameters:\n'
                           '    rotation_scale: 0.95\n' % namespace)
    started = []
    for i, start in enumerate(fleet_plan('2')):
        ns = namespace + ('/' + start.namespace if start.namespace else '')
        # as launch_ros hands a Node its parameters: the files, then the dict as a file
        given = tmp_path / ('params%d.yaml' % i)
        given.write_text(yaml.safe_dump({'/**': {'ros__parameters': start.params}}))
        files = []
        for f in parameter_files(start, CONFIG, str(calibration)) + [str(given)]:
            files += ['--params-file', f]
        started.append(launch(start.executable, namespace=ns, config=False,
                              extra_args=files))
    odom = {n: test_node.collect(Odometry, '%s/%s/odom' % (namespace, n), depth=1000)
            for n in ('robot1', 'robot2')}
    truth = test_node.collect(Odometry, namespace + '/robot2/ground_truth', depth=1000)
    pub = test_node.publisher(Twist, namespace + '/robot2/cmd_vel')
    assert test_node.wait_for_subscribers(pub), [p.output() for p in started]
    cmd = Twist()
    cmd.linear.y = 0.2
    # commanded until robot2 has moved (in simulated time: the sim is the clock)
    assert wait_until(lambda: pub.publish(cmd) or (
        odom['robot2'].last is not None and odom['robot2'].last.pose.pose.position.y > 0.01),
        15.0, period=0.05), [p.output() for p in started]
    logs = [p.output() for p in started]
    assert all(p.alive() for p in started), logs
    moved = odom['robot2'].wait_for(lambda m: m.pose.pose.position.y > 0.01)
    assert moved is not None, logs
    assert (moved.header.frame_id, moved.child_frame_id) == ('robot2/odom', 'robot2/base_link')
    gt = truth.wait_for(lambda m: m.pose.pose.position.y > 0.01)
    assert gt is not None and gt.header.frame_id == 'robot2/odom'
    # robot1's odometry of then (or later): it has not moved, then or before
    assert odom['robot1'].wait_for(lambda m: stamp_to_sec(m.header.stamp) >= stamp_to_sec(
        moved.header.stamp)) is not None, logs
    assert all(abs(m.pose.pose.position.y) < 1e-6 for m in list(odom['robot1'].messages)), logs
    assert test_node.node.count_publishers('/clock') == 1
    for name, rotation_scale in (('robot1', 1.0), ('robot2', 0.95)):
        got = test_node.get_parameters('%s/%s/mecanum_driver' % (namespace, name),
                                       ['rotation_scale', 'wheel_radius'])
        assert got == {'rotation_scale': rotation_scale, 'wheel_radius': 0.05}, (name, logs)
