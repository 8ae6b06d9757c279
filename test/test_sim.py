"""Integration tests of mecanum_sim alone: a real process, real topics, no launch."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME
from mecanum_base.core.stamps import stamp_to_sec
from mecanum_base.physics.fleet import Fleet
from mecanum_base.physics.paper import mass_matrix
from mecanum_base.tools.harness import diagnostics, wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

D = {name: p.default for name, p in BY_NAME.items()}
KIN = MecanumKinematics(D['wheel_radius'], D['half_track_width'], D['half_wheelbase'])
EPS = np.finfo(float).eps


def stamp(msg):
    """Return a message's header stamp in seconds."""
    return stamp_to_sec(msg.header.stamp)


def predicted_settling_time(w, band=0.02, horizon=5.0, dt=1e-3):
    """
    Last time the continuous linear model's step response leaves the band around w [s].

    The ESC PI loop on the paper's model, unsaturated, from rest:  M qdd = -d qd +
    kp (w - qd) + z,  zd = ki (w - qd); built here from eq. 15-16 independently of the sim.
    The band is band * max|w| around each wheel's setpoint.
    """
    M = mass_matrix(D['mass'], D['inertia_z'], D['wheel_inertia'], D['wheel_radius'],
                    D['half_track_width'], D['half_wheelbase'])
    m_inv, eye = np.linalg.inv(M), np.eye(4)
    kp, ki, d = D['esc_kp'], D['esc_ki'], D['viscous_friction']
    A = np.block([[-(d + kp) * m_inv, m_inv], [-ki * eye, 0 * eye]])
    x_ss = np.concatenate([w, d * np.asarray(w)])  # qd = w, z = d w
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, -x_ss)  # x(t) = x_ss + V exp(lam t) c
    t = np.arange(0.0, horizon, dt)
    qd = x_ss[:4, None] + (V[:4] @ (np.exp(np.outer(lam, t)) * c[:, None])).real
    outside = np.any(np.abs(qd - np.asarray(w)[:, None]) > band * np.max(np.abs(w)), axis=0)
    assert not outside[-1], 'horizon too short'
    return float(t[np.nonzero(outside)[0][-1] + 1])


def _commands(test_node, ns):
    pub = test_node.publisher(Float64MultiArray, ns + '/wheel_commands')
    assert test_node.wait_for_subscribers(pub)
    return pub


def _send(pub, w, seconds, rate=50.0):
    """Stream a command as a driver does, for some wall seconds."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(Float64MultiArray(data=[float(x) for x in w]))
        time.sleep(1.0 / rate)


def test_wheel_speeds_settle_within_the_predicted_time(launch, test_node, namespace):
    sim = launch('mecanum_sim', namespace=namespace)
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    pub = _commands(test_node, namespace)
    w = KIN.inverse(0.4, 0.2, 0.5)  # every mode of the base moves
    assert D['esc_kp'] * np.max(np.abs(w)) < D['max_wheel_torque']  # starts unsaturated
    t_s = predicted_settling_time(w)
    period = 1.0 / D['feedback_rate']

    def torqued():
        return [m for m in list(states.messages) if any(e != 0.0 for e in m.effort)]

    def enough():
        # 0.3 s of feedback past the settling time, counted from the first torque (the first
        # command can take a while to be delivered to a new process: not a wall-time bound)
        started = torqued()
        return started and stamp(started[-1]) >= stamp(started[0]) + t_s + period + 0.35

    # Stream the command as a driver does until that much has come (the guard is generous)
    deadline = time.monotonic() + 30.0
    while not enough() and time.monotonic() < deadline and sim.alive():
        _send(pub, w, 0.1)
    assert sim.alive(), sim.output()
    msgs = list(states.messages)
    started = torqued()
    assert started, 'the wheels never got a torque'
    # The command arrived at most one feedback period before the first torque was reported,
    # so the response began no later than t0 and is settled for every stamp >= t0 + t_s.
    # The digital ESC (torque held over a step) lags the continuous loop by about a physics
    # step; one feedback period covers it.
    t0 = stamp(started[0])
    late = [m for m in started if stamp(m) >= t0 + t_s + period]
    early = [m for m in started if stamp(m) <= t0 + t_s / 4]
    assert len(late) > 0.3 / period
    band = 0.02 * np.max(np.abs(w))
    for m in late:
        assert np.all(np.abs(np.array(m.velocity) - w) <= band), (stamp(m) - t0, m.velocity)
    assert any(np.any(np.abs(np.array(m.velocity) - w) > band) for m in early)
    # The linear prediction holds only while no torque saturates.
    assert max(abs(e) for m in msgs for e in m.effort) < D['max_wheel_torque']


def test_ground_truth_twist_is_the_forward_kinematics_of_wheel_states(
        launch, test_node, namespace):
    sim = launch('mecanum_sim', namespace=namespace)
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    truth = test_node.collect(Odometry, namespace + '/ground_truth', depth=1000)
    pub = _commands(test_node, namespace)

    def paired():
        by_stamp = {stamp(m): m for m in list(states.messages)}
        return [(by_stamp[stamp(t)], t) for t in list(truth.messages) if stamp(t) in by_stamp]

    # Stream the command for a second of the sim's time (a loaded machine's sim lags the wall)
    deadline, pairs = time.monotonic() + 30.0, []
    while time.monotonic() < deadline and sim.alive():
        _send(pub, KIN.inverse(0.3, -0.2, 0.6), 0.1)
        pairs = paired()
        if pairs and stamp(pairs[-1][1]) - stamp(pairs[0][1]) >= 1.0:
            break
    assert sim.alive(), sim.output()
    assert len(pairs) > 50
    moving = 0
    for js, gt in pairs:
        assert gt.header.frame_id == 'odom' and gt.child_frame_id == 'base_link'
        assert list(js.name) == D['wheel_joint_names']
        vx, vy, wz = KIN.forward(np.array(js.velocity))
        tw = gt.twist.twist
        # The same product of the same numbers (the velocities are sent as they are): a
        # few ulps at most, for a library that sums in another order.
        assert (tw.linear.x, tw.linear.y, tw.angular.z) == pytest.approx(
            (vx, vy, wz), abs=4 * EPS * max(1.0, np.max(np.abs(js.velocity))))
        moving += abs(vx) > 0.1
    assert moving > 10
    # The true pose moved the way the wheels turned: forward, right, counter-clockwise.
    last = pairs[-1][1].pose.pose
    assert last.position.x > 0.05 and last.orientation.z > 0.05


def test_ground_truth_frames_from_the_shared_frame_parameters(launch, test_node, namespace):
    """
    tf_frame_prefix, odom_frame_id and base_frame_id: the driver's schema entries.

    Set at run time, the frames and the joint names (wheel_joint_names) are in the next
    messages: the node lays its serialized messages out again.
    """
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'tf_frame_prefix': namespace, 'base_frame_id': 'base_footprint'})
    truth = test_node.collect(Odometry, namespace + '/ground_truth', depth=1000)
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    prefix = namespace.lstrip('/') + '/'
    frames = (prefix + 'odom', prefix + 'base_footprint')
    m = truth.wait_for(lambda m: (m.header.frame_id, m.child_frame_id) == frames)
    assert m is not None, (truth.last, sim.output())
    names = ['wheel_fr', 'wheel_fl', 'wheel_rl_longer_name', 'wheel_rr']
    result = test_node.set_parameters(namespace + '/mecanum_sim', {
        'tf_frame_prefix': '', 'odom_frame_id': 'world', 'wheel_joint_names': names})
    assert all(r.successful for r in result), [r.reason for r in result]
    m = truth.wait_for(lambda m: (m.header.frame_id, m.child_frame_id) == (
        'world', 'base_footprint'))
    assert m is not None, (truth.last, sim.output())
    assert states.wait_for(lambda m: list(m.name) == names) is not None, \
        (states.last, sim.output())


def test_watchdog_stops_the_wheels(launch, test_node, namespace):
    timeout = 0.3
    sim = launch('mecanum_sim', namespace=namespace, params={'command_timeout': timeout})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    pub = _commands(test_node, namespace)
    w = np.full(4, 25.0)
    tmax = D['max_wheel_torque']
    assert D['esc_kp'] * w[0] > tmax  # the step saturates the ESCs at first
    _send(pub, w, 0.7)
    assert states.wait_for(lambda m: min(m.velocity) > 5.0, timeout=2.0) is not None
    # effort is the torque held: at the limit, exactly, while the ESC saturates
    assert any(list(m.effort) == [tmax] * 4 for m in list(states.messages)), sim.output()
    # No command since: after the timeout the setpoints are zero and the wheels come to rest.
    states.clear()
    assert states.wait_for(lambda m: max(abs(v) for v in m.velocity) < 0.05, 5.0) is not None
    values = diagnostics(diags, namespace + '/mecanum_sim',
                         lambda v: v.get('watchdog_trips', 0) >= 1, 10.0)
    assert values is not None and values['watchdog_trips'] == 1
    assert values['saturated_steps'] > 0, values  # reported in /diagnostics
    with diags.cond:
        said = [s.message for m in diags.messages for s in m.status
                if s.name == namespace + '/mecanum_sim']
    assert any('saturated' in text for text in said), said
    assert sim.alive(), sim.output()


def test_bad_commands_are_counted_and_ignored(launch, test_node, namespace):
    sim = launch('mecanum_sim', namespace=namespace)
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    pub = _commands(test_node, namespace)
    w = [5.0, -5.0, 5.0, -5.0]
    _send(pub, w, 0.5)
    bad = [[1.0, 2.0, 3.0], [], [1.0] * 5, [math.nan, 0.0, 0.0, 0.0],
           [0.0, math.inf, 0.0, 0.0], [0.0, 0.0, -math.inf, 0.0]]
    for data in bad:
        pub.publish(Float64MultiArray(data=data))
    _send(pub, w, 0.5)
    values = diagnostics(diags, namespace + '/mecanum_sim',
                         lambda v: v.get('bad_input_count', 0) >= len(bad), 10.0)
    assert values is not None, 'no diagnostics counting the bad commands'
    assert values['bad_input.command_length'] == 3 and values['bad_input.nan_command'] == 3
    assert 'warn' in sim.output().lower() or 'ignored' in sim.output()
    for m in list(states.messages):
        assert all(math.isfinite(x) for x in list(m.position) + list(m.velocity) + list(m.effort))
    # 1 s of the good command in all: settled within the 2 % band by then
    assert predicted_settling_time(w) < 1.0
    assert states.last.velocity == pytest.approx(w, rel=0.02)
    assert sim.alive(), sim.output()


def test_parameters_are_refused_with_a_reason(launch, test_node, namespace):
    # A negative seed would make numpy raise: refused like any value that makes no sense.
    # (At start-up a refused value stops the node: test_reports.)
    sim = launch('mecanum_sim', namespace=namespace)
    node = namespace + '/mecanum_sim'
    assert wait_until(lambda: test_node.get_parameters(node, ['mass'], timeout=1.0), 15.0), \
        sim.output()
    for name, value in (('mass', 0.0), ('physics_rate', -1.0), ('viscous_friction', math.nan),
                        ('wheel_joint_names', ['a', 'a', 'b', 'c']), ('noise_seed', -1),
                        ('encoder_ticks_per_rev', -1)):
        (result,) = test_node.set_parameters(node, {name: value})
        assert not result.successful and name in result.reason
    assert test_node.get_parameters(node, ['mass'])['mass'] == D['mass']
    # A value refused only with another (params.COMBINATIONS): the ESC loops unstable at the
    # step; physics_rate 2000 makes the same gain stable.
    (result,) = test_node.set_parameters(node, {'esc_kp': 3.0})
    assert not result.successful and 'esc_kp, esc_ki, wheel_inertia' in result.reason
    for name, value in (('physics_rate', 2000.0), ('esc_kp', 3.0), ('esc_kp', D['esc_kp']),
                        ('physics_rate', D['physics_rate'])):
        (result,) = test_node.set_parameters(node, {name: value})
        assert result.successful, result.reason
    (result,) = test_node.set_parameters(node, {'mass': 20.0})
    assert result.successful
    assert test_node.get_parameters(node, ['mass'])['mass'] == 20.0
    # It still runs, on the new model.
    states = test_node.collect(JointState, namespace + '/wheel_states')
    assert states.wait_count(5, timeout=5.0)
    assert sim.alive(), sim.output()


def test_follows_an_external_clock_with_use_sim_time(launch, test_node, namespace):
    sim = launch('mecanum_sim', namespace=namespace, params={'use_sim_time': True})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    clock_pub = test_node.publisher(ClockMsg, '/clock')
    assert test_node.wait_for_subscribers(clock_pub)
    t0 = 1000.0
    for i in range(150):  # 1.5 s of someone else's time, published at about 100 Hz
        clock_pub.publish(ClockMsg(clock=Time(seconds=t0 + 0.01 * i).to_msg()))
        time.sleep(0.01)
    assert sim.alive(), sim.output()
    stamps = [stamp(m) for m in list(states.messages)]
    assert stamps, 'no wheel_states on sim time'
    assert all(t0 <= t <= t0 + 1.5 for t in stamps), stamps[:5]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] > 1.0


def test_real_time_factor_and_a_new_feedback_rate(launch, test_node, namespace):
    rtf = 10.0
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'publish_clock': True, 'real_time_factor': rtf})
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=2000)
    # Paced at 10x: the sim never runs ahead of rtf times the wall clock, so a 1 s window
    # of the diagnostics can show more than rtf only by catching up a lag left at its
    # start: 2 / feedback_rate of wall time (two feedback periods at 1x) is allowed for it.
    values = diagnostics(diags, namespace + '/mecanum_sim', lambda v: v['sim_time'] > 2 * rtf,
                         10.0)
    assert values is not None, sim.output()
    assert 0.5 * rtf <= values['real_time_factor'] <= rtf * (1 + 2 / D['feedback_rate'])
    node = namespace + '/mecanum_sim'
    (result,) = test_node.set_parameters(node, {'feedback_rate': 50.0})
    assert result.successful, result.reason
    states.clear()

    def last_gaps():  # of the newest 20 (a loaded test may still take a backlog of the old)
        return np.diff([stamp(m) for m in list(states.messages)[-21:]])
    assert wait_until(lambda: len(last_gaps()) == 20
                      and np.median(last_gaps()) == pytest.approx(0.02, abs=1e-9), 10.0), \
        last_gaps()


def _physics_processes(pid):
    """Return the ids of the physics processes (fleet_process) the process pid started."""
    with open('/proc/%d/task/%d/children' % (pid, pid)) as f:
        children = [int(c) for c in f.read().split()]
    found = []
    for child in children:
        try:
            with open('/proc/%d/cmdline' % child, 'rb') as f:
                if b'spawn_main' in f.read():  # multiprocessing's (not its resource tracker)
                    found.append(child)
        except OSError:
            pass  # gone meanwhile
    return found


def _ended(pid):
    """Return whether process pid has ended (gone, or a zombie its new parent has not reaped)."""
    try:
        with open('/proc/%d/stat' % pid) as f:
            return f.read().rsplit(')', 1)[1].split()[0] == 'Z'
    except OSError:
        return True


@pytest.mark.parametrize('end', ['ctrl-c', 'SIGKILL'])
def test_as_fast_as_possible_its_physics_process_ends_with_it(launch, test_node, namespace,
                                                              end):
    """Ctrl-C: a clean exit, code 0. SIGKILL (no destroy_node): the pipe closes with it."""
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'publish_clock': True, 'real_time_factor': 0.0})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    assert states.wait_count(200, timeout=15.0), sim.output()
    (physics,) = _physics_processes(sim.proc.pid)
    if end == 'ctrl-c':
        assert sim.stop() == 0
        output = sim.output()
        assert 'Traceback' not in output and 'Exception' not in output, output
    else:
        sim.proc.kill()
        sim.proc.wait()
    assert wait_until(lambda: _ended(physics), 5.0)


def test_as_fast_as_possible_a_wall_clock_sender_trips_the_timeout_logged_throttled(
        launch, test_node, namespace):
    """
    Commands at 5 Hz of wall time to a sim as fast as it can: each gap is a timeout.

    Every gap of 0.2 s of wall time is more than command_timeout (0.5 s) of simulated time
    once the sim runs over 2.5x real time: each trips the failsafe, counted in
    watchdog_trips, and its INFO line comes at most every TRIP_LOG_PERIOD (2 s) of wall
    time, with the count.
    """
    from mecanum_base.nodes.sim import TRIP_LOG_PERIOD
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'publish_clock': True, 'real_time_factor': 0.0})
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    pub = _commands(test_node, namespace)
    start = time.monotonic()
    _send(pub, [1.0] * 4, 4.0, rate=5.0)
    wall = time.monotonic() - start
    node = namespace + '/mecanum_sim'
    tripped = diagnostics(diags, node, lambda v: v['watchdog_trips'] >= 10, 5.0)
    assert tripped is not None, sim.output()
    lines = [line for line in sim.output().splitlines() if 'no wheel_commands for' in line]
    assert 1 <= len(lines) <= wall / TRIP_LOG_PERIOD + 2, lines  # (+ the one after the last)
    assert '(watchdog_trips: 1 so far)' in lines[0], lines


def test_as_fast_as_possible_each_period_is_the_models_bit_for_bit(launch, test_node, namespace):
    """
    At real_time_factor 0 the physics steps in a process of its own: the feedback is the same.

    Seeded noise on the wheel speeds, and a start away from the origin: every wheel_states
    and ground_truth received is, bit for bit, the model's (a Fleet of one stepped here with
    the same values) at the period of its stamp, each period's feedback drawn once. (A
    loaded test process may miss some of them: each one received is compared at its own.)
    """
    values = {'dynamics_model': 'roller_contact', 'feedback_noise_std': 0.05,
              'noise_seed': 11, 'encoder_ticks_per_rev': 4096, 'initial_pose': [1.0, -2.0, 0.5]}
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=5000)
    truth = test_node.collect(Odometry, namespace + '/ground_truth', depth=5000)
    sim = launch('mecanum_sim', namespace=namespace,
                 params=dict(values, publish_clock=True, real_time_factor=0.0))
    assert states.wait_count(300, timeout=20.0) and truth.wait_count(300, timeout=20.0), \
        sim.output()
    period = 1.0 / D['feedback_rate']
    got = {round(stamp(m) / period): m for m in list(states.messages)}
    poses = {round(stamp(m) / period): m.pose.pose for m in list(truth.messages)}
    ref, k, compared = Fleet([values]), 0, 0
    for n in sorted(got)[:300]:
        while k < n:
            ref.advance()
            k += 1
            q, qd, u = (a[0].tolist() for a in ref.feedback())
        msg = got[n]
        assert stamp(msg) == pytest.approx(ref.time, abs=1e-9)
        assert (list(msg.position), list(msg.velocity), list(msg.effort)) == (q, qd, u), n
        if n in poses:
            x, y, yaw = ref.poses()[0].tolist()
            p = poses[n]
            assert (p.position.x, p.position.y, p.orientation.z, p.orientation.w) == (
                x, y, math.sin(0.5 * yaw), math.cos(0.5 * yaw)), n
            compared += 1
    assert compared > 100 and len({tuple(m.velocity) for m in got.values()}) > 100
    assert len(_physics_processes(sim.proc.pid)) == 1  # it stepped apart


def test_as_fast_as_possible_commands_parameters_then_real_time(launch, test_node, namespace):
    """
    At real_time_factor 0 commands, parameters and counts pass the physics process.

    A command and a new torque limit reach the physics process; its counts reach
    /diagnostics; real_time_factor 1 brings the physics back to the node, the clock going on
    from where it was. The torque limit: 0.03 N m holds a wheel at most at
    0.03 / viscous_friction = 3 rad/s (paper model, straight ahead), half the 6 rad/s
    commanded.
    """
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'publish_clock': True, 'real_time_factor': 0.0, 'command_timeout': 0.0})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=100)
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    node = namespace + '/mecanum_sim'
    pub = _commands(test_node, namespace)
    assert wait_until(lambda: len(_physics_processes(sim.proc.pid)) == 1, 10.0)
    w = KIN.inverse(0.3, 0.0, 0.0)
    pub.publish(Float64MultiArray(data=w.tolist()))

    def speeds():
        last = states.last
        return np.abs(last.velocity) if last is not None else np.zeros(4)
    assert wait_until(lambda: np.allclose(speeds(), np.abs(w), rtol=0.02), 15.0), sim.output()
    limit = 0.03
    assert limit / D['viscous_friction'] < 0.6 * np.max(np.abs(w))
    (result,) = test_node.set_parameters(node, {'max_wheel_torque': limit})
    assert result.successful, result.reason
    assert wait_until(lambda: np.max(speeds()) < 0.6 * np.max(np.abs(w)), 15.0), speeds()
    values = diagnostics(diags, node, lambda v: v['saturated_steps'] > 0, 10.0)
    assert values is not None, sim.output()
    before = stamp(states.last)
    (result,) = test_node.set_parameters(node, {'real_time_factor': 1.0})
    assert result.successful, result.reason
    diags.clear()
    values = diagnostics(diags, node, lambda v: 0.9 <= v['real_time_factor'] <= 1.1, 10.0)
    assert values is not None, sim.output()
    assert _physics_processes(sim.proc.pid) == []  # back in the node
    states.clear()
    assert states.wait_count(20, timeout=5.0)
    later = [stamp(m) for m in list(states.messages)]
    assert min(later) > before and np.all(np.diff(later) > 0.0)
    assert sim.alive(), sim.output()


@pytest.mark.parametrize('model', ['paper', 'rigid_body', 'roller_contact'])
def test_each_model_runs_and_reports_slip(launch, test_node, namespace, model):
    """The null-mode command (1, 1, -1, -1): free in paper, refused in rigid_body, scrubs."""
    sim = launch('mecanum_sim', namespace=namespace, params={'dynamics_model': model})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    pub = _commands(test_node, namespace)
    speed = 5.0
    command = speed * np.array([1.0, 1.0, -1.0, -1.0])
    # 1.5 s to spin up (roller_contact: the ESC integrators pass r mu N / sqrt2 within 0.2 s),
    # then the next report, which covers a second of the command, while commanding still.
    _send(pub, command, 1.5)
    diags.clear()
    names = D['wheel_joint_names']
    node, values = namespace + '/mecanum_sim', None
    deadline = time.monotonic() + 10.0
    while values is None and time.monotonic() < deadline:
        _send(pub, command, 0.1)
        values = diagnostics(diags, node, lambda v: names[0] + '.slip_speed' in v, 0.0)
    w = np.array(states.last.velocity)
    assert sim.alive(), sim.output()
    assert values is not None, sim.output()
    assert values['dynamics_model'] == model
    slip = [values[n + '.slip_speed'] for n in names]
    share = [values[n + '.slip_fraction'] for n in names]
    # A wheel turning at w with the body still slides along its roller axis at
    # r w (s_i . x) = r w / sqrt2 (contact.py).
    rim = D['wheel_radius'] * speed * math.sqrt(0.5)
    if model == 'rigid_body':
        # The wheels cannot turn in the null mode: the ESC torques there are internal force.
        assert np.max(np.abs(w)) < 1e-6 and max(slip) == 0.0 and max(share) == 0.0, w
    elif model == 'paper':
        # Eq. 17: the null mode carries only Iw and spins up; no contact, no friction limit.
        assert w == pytest.approx(speed * np.array([1, 1, -1, -1]), rel=0.02)
        assert slip == pytest.approx([rim] * 4, rel=0.02) and max(share) == 0.0
    else:
        # It scrubs: the wheels turn against friction, every contact at its limit.
        assert np.all(np.abs(w) > 0.5 * speed), w
        assert min(slip) > 0.5 * rim and min(share) > 0.5, values
        assert 'slipping' in values['_message']


def _storm(test_node, node, values, seconds, rate=200.0):
    """Set esc_kp through the parameter service at `rate` sets/s, not waiting for answers."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    client = test_node.node.create_client(SetParameters, node + '/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)

    def request(value):
        return client.call_async(SetParameters.Request(
            parameters=[Parameter('esc_kp', value=value).to_parameter_msg()]))

    # One answered request first: one sent before the server matched this client's reader
    # gets no answer (TestNode.call), and the storm is to test the sim, not that.
    assert wait_until(lambda: wait_until(request(values[0]).done, 1.0), 10.0)
    futures, start, i = [], time.monotonic(), 0
    while time.monotonic() - start < seconds:
        value = values[i % len(values)]
        futures.append(request(value))
        i += 1
        time.sleep(max(0.0, start + i / rate - time.monotonic()))
    wait_until(lambda: all(f.done() for f in futures), 5.0)
    test_node.node.destroy_client(client)
    return len(futures), [f.result().results[0].successful for f in futures if f.done()]


@pytest.mark.alone  # the physics' rate against the wall clock
@pytest.mark.parametrize('values', [[D['esc_kp']], [0.1, 0.12]], ids=['same', 'changing'])
def test_a_parameter_storm_does_not_stall_the_physics(launch, test_node, namespace, values):
    """
    200 sets/s of esc_kp, at real time: the sim keeps at least 90 % of its physics rate.

    A set that changes nothing leaves everything as it is; a changed gain goes into the
    running model, without re-anchoring the time or re-creating the tick (which, re-created
    every 5 ms, would never fire at its 10 ms period).
    """
    sim = launch('mecanum_sim', namespace=namespace, params={'publish_clock': True})
    clock = test_node.collect(ClockMsg, '/clock', depth=10000)
    assert clock.wait_count(10, timeout=15.0), sim.output()
    clock.clear()
    seconds = 3.0
    sent, answers = _storm(test_node, namespace + '/mecanum_sim', values, seconds)
    assert sent >= 0.9 * 200 * seconds and all(answers) and len(answers) > 0.5 * sent, (
        sent, len(answers))
    with clock.cond:
        ticks = [(t, stamp_to_sec(m.clock)) for m, t in zip(clock.messages, clock.times)]
    (w0, s0), (w1, s1) = ticks[0], ticks[-1]
    assert s1 - s0 >= 0.9 * (w1 - w0) and w1 - w0 > 0.9 * seconds, (s1 - s0, w1 - w0)
    assert test_node.get_parameters(namespace + '/mecanum_sim', ['esc_kp'])['esc_kp'] in values
    assert sim.alive(), sim.output()


def test_a_stopped_clock_stops_the_commanded_wheels(launch, test_node, namespace):
    """
    Stop the setpoints when /clock stops (use_sim_time), after command_timeout of wall time.

    The status says ERROR 'clock stopped', and it recovers when the clock moves.

    The sim's own timeout, counted in its clock, cannot run out while that clock stands
    still; without the wall's watchdog the wheels would still be driven at the command when
    the clock comes back (and for command_timeout of simulated time after).
    """
    timeout = 0.3
    sim = launch('mecanum_sim', namespace=namespace,
                 params={'use_sim_time': True, 'command_timeout': timeout})
    states = test_node.collect(JointState, namespace + '/wheel_states', depth=1000)
    diags = test_node.collect(DiagnosticArray, '/diagnostics', depth=100)
    pub = _commands(test_node, namespace)
    clock_pub = test_node.publisher(ClockMsg, '/clock')
    assert test_node.wait_for_subscribers(clock_pub)
    w = [25.0] * 4  # saturates: the effort is +max_wheel_torque while it speeds up
    t, dt = 100.0, 0.01
    for _ in range(60):  # 0.6 s of the test's time, the command streamed at 100 Hz
        t += dt
        clock_pub.publish(ClockMsg(clock=Time(seconds=t).to_msg()))
        pub.publish(Float64MultiArray(data=w))
        time.sleep(0.01)
    driven = states.wait_for(lambda m: min(m.effort) > 0.0, timeout=5.0)
    assert driven is not None, sim.output()
    node = namespace + '/mecanum_sim'
    # the clock stops, and so does the command
    stopped = diagnostics(diags, node, lambda v: v['_message'].startswith('clock stopped'),
                          timeout + 3.0)
    assert stopped is not None, sim.output()
    assert stopped['_level'] == DiagnosticStatus.ERROR and stopped['watchdog_trips'] == 1
    assert stopped['clock_stalled'] > timeout
    assert sim.output().count('the clock stopped') == 1, sim.output()
    # the clock moves again: the setpoints are zero from its first step on
    states.clear()
    for _ in range(30):
        t += dt
        clock_pub.publish(ClockMsg(clock=Time(seconds=t).to_msg()))
        time.sleep(0.01)
    assert states.wait_count(5, timeout=5.0), sim.output()
    first = states.messages[0]
    assert max(first.effort) < 0.0, first.effort  # braking, not driving
    diags.clear()
    moving = diagnostics(diags, node, lambda v: 'clock stopped' not in v['_message'], 3.0)
    assert moving is not None and moving['_level'] != DiagnosticStatus.ERROR, sim.output()
