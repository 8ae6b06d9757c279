"""
mecanum_calibrate as a user runs it: the installed executable, offline on bags and live.

Offline: each bad recording gets its error, exit code 1 and no file; a good one, the
factors it was made with. Live, end to end with the real processes: the sim's wheels about
3 % off their nominal radius (rigid_body), the driver nominal; the calibration's file cuts
the odometry error of the demo's path (not the calibration routine) at least tenfold, and
the fit from the run's recording is the live fit to round-off.
"""

import math
import os
import re
import signal
import subprocess
import time

from geometry_msgs.msg import PoseStamped, Twist
from mecanum_base.core import params
from mecanum_base.core.stamps import stamp_to_sec
from mecanum_base.io import bag
from mecanum_base.ros.recorder import run_topics, write_message
from mecanum_base.tools.demo import PATH
from mecanum_base.tools.harness import LIB_DIR, ros_env, wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from test_calibration import make_run, R, ROUTINE, TRUE
import yaml

# mecanum_calibrate runs as a process, offline too
pytestmark = pytest.mark.integration

CALIBRATE = os.path.join(LIB_DIR, 'mecanum_calibrate')
JOINTS = params.BY_NAME['wheel_joint_names'].default


def calibrate(*args, timeout=120):
    """Run the installed mecanum_calibrate; returns (exit code, output)."""
    proc = subprocess.run([CALIBRATE] + [str(a) for a in args], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, env=ros_env(),
                          stdin=subprocess.DEVNULL, timeout=timeout)
    return proc.returncode, proc.stdout


def write_bag(path, run, joints=JOINTS, reference='/r/ground_truth', ref_type=Odometry,
              routine=ROUTINE, ns='/r', writer=None):
    """Write a recording of a synthetic run, as ros2 bag record would (into writer: more)."""
    t, q, rt, ref = run
    own = writer is None
    writer = bag.BagWriter(str(path)) if own else writer
    for ti, qi in zip(t, q):
        js = JointState(name=list(joints), position=[float(v) for v in qi])
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(int(ti), 1_000_000_000)
        write_message(writer, ns + '/wheel_states', js, int(ti))
    for ti, (x, y, yaw) in zip(rt, ref) if reference else ():
        msg = ref_type()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ti), 1_000_000_000)
        pose = msg.pose.pose if ref_type is Odometry else msg.pose
        pose.position.x, pose.position.y = float(x), float(y)
        pose.orientation.z, pose.orientation.w = np.sin(yaw / 2), np.cos(yaw / 2)
        write_message(writer, reference, msg, int(ti))
    start = 0
    for _, seconds, twist in routine:
        cmd = Twist()
        cmd.linear.x, cmd.linear.y, cmd.angular.z = twist
        write_message(writer, ns + '/cmd_vel', cmd, start)
        start += int(seconds * 1e9)
    if own:
        writer.close()
    return str(path)


def _factors(path):
    with open(path) as f:
        values = yaml.safe_load(f)['/**']['ros__parameters']
    assert params.validate(values) == {}
    return np.array(values['wheel_radius_scale'] + [values['lateral_scale'],
                                                    values['rotation_scale']])


def test_offline_fit_of_a_good_recording(tmp_path):
    for ref_type, name in ((Odometry, 'ground_truth'), (PoseStamped, '/mocap/base_pose')):
        out = tmp_path / ('f_%s.yaml' % ref_type.__name__)
        path = write_bag(tmp_path / 'good.mcap', make_run(), reference=name, ref_type=ref_type)
        code, text = calibrate('--bag', path, '--reference', name, '--output', out)
        assert code == 0, text
        # the float32-free path: doubles in CDR, so the noise-free fit is exact as in the
        # unit test (test_calibration)
        np.testing.assert_allclose(_factors(out), TRUE[0] + [TRUE[1], TRUE[2]], atol=1e-9)
        assert 'before mm' in text and 'sideways' in text and 'rotation' in text, text


@pytest.mark.parametrize('case, expected', [
    ('too_short', 'too short'),
    ('no_rotation', 'no rotation'),
    ('no_reference', 'no reference'),
    ('still_reference', 'never moves'),
    ('mismatched_joints', 'do not match wheel_joint_names'),
    ('not_a_bag', 'cannot read'),
    ('wrong_reference_type', 'not a nav_msgs/msg/Odometry'),
])
def test_offline_bad_recording_is_refused_with_exit_1_and_no_file(tmp_path, case, expected):
    path = tmp_path / 'bad.mcap'
    if case == 'too_short':
        write_bag(path, make_run(routine=ROUTINE[4:5]), routine=ROUTINE[4:5])
    elif case == 'no_rotation':
        routine = ROUTINE[:4] + ROUTINE[6:]
        write_bag(path, make_run(routine=routine), routine=routine)
    elif case == 'no_reference':
        write_bag(path, make_run(), reference=None)
    elif case == 'still_reference':
        t, q, rt, ref = make_run()
        write_bag(path, (t, q, rt, np.tile([1.0, 2.0, 0.3], (len(rt), 1))))
    elif case == 'mismatched_joints':
        write_bag(path, make_run(), joints=['w1', 'w2', 'w3', 'w4'])
    elif case == 'not_a_bag':
        path.write_text('not an mcap file\n')
    elif case == 'wrong_reference_type':
        writer = bag.BagWriter(str(path))
        write_message(writer, '/r/wheel_states', JointState(name=JOINTS, position=[0.0] * 4), 1)
        write_message(writer, '/r/ground_truth', Twist(), 1)
        writer.close()
    out = tmp_path / 'out.yaml'
    code, text = calibrate('--bag', path, '--output', out)
    assert code == 1, text
    assert expected in text and 'Traceback' not in text, text
    assert not out.exists()


def test_live_refuses_to_move_off_a_terminal_without_yes(tmp_path):
    out = tmp_path / 'out.yaml'
    code, text = calibrate('--output', out, timeout=60)
    assert code == 1 and '--yes' in text and not out.exists(), text


def test_live_without_a_reference_is_refused(tmp_path, namespace):
    out = tmp_path / 'out.yaml'
    code, text = calibrate('--yes', '--wait', '3', '--output', out,
                           '--ros-args', '-r', '__ns:=' + namespace, timeout=60)
    assert code == 1 and 'no reference' in text and not out.exists(), text


# End to end ----------------------------------------------------------------------------

RTF = 5.0
# Timeouts between processes scale with the real-time factor (test_closed_loop's reasoning:
# a process held up for a moment loses RTF times the sim seconds).
D = {name: p.default for name, p in params.BY_NAME.items()}
SIM = {'publish_clock': True, 'real_time_factor': RTF,
       'command_timeout': RTF * D['command_timeout'], 'dynamics_model': 'rigid_body',
       'actual_wheel_radius_scale': [1.03, 0.97, 1.025, 0.975]}
DRIVER = {'use_sim_time': True, 'cmd_vel_timeout': RTF * D['cmd_vel_timeout'],
          'feedback_timeout': RTF * D['feedback_timeout']}
needs_sim = pytest.mark.skipif(
    not {'actual_wheel_radius_scale', 'dynamics_model'} <= set(params.BY_NAME),
    reason='the sim has no actual_wheel_radius_scale / dynamics_model rigid_body yet')


# The demo's path is only driven and compared (no fit on it): at twice the pace.
PATH_RTF = 4 * RTF


def _demo_path_error(launch, test_node, ns, driver_args=(), sim_params=SIM):
    """Drive the demo's path on a fresh sim and driver; final odometry error, m."""
    sim = launch('mecanum_sim', namespace=ns, params=dict(
        sim_params, real_time_factor=PATH_RTF,
        command_timeout=PATH_RTF * D['command_timeout']))
    driver = launch('mecanum_driver', namespace=ns, extra_args=driver_args, params=dict(
        DRIVER, cmd_vel_timeout=PATH_RTF * D['cmd_vel_timeout'],
        feedback_timeout=PATH_RTF * D['feedback_timeout']))
    odom = test_node.collect(Odometry, ns + '/odom', depth=10000)
    truth = test_node.collect(Odometry, ns + '/ground_truth', depth=10000)
    pub = test_node.publisher(Twist, ns + '/cmd_vel')
    assert test_node.wait_for_subscribers(pub)
    assert odom.wait_count(3, 15.0) and truth.wait_count(3, 15.0), sim.output() + \
        driver.output()

    def now():
        return stamp_to_sec(truth.last.header.stamp)

    end = now()
    for _, seconds, twist in PATH:  # each segment its time on the sim's clock
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = twist
        end += seconds
        while now() < end:
            pub.publish(msg)
            time.sleep(0.005)  # a steady stream at 200 Hz wall
    assert wait_until(lambda: stamp_to_sec(odom.last.header.stamp) >= end, 10.0)
    true_at = {stamp_to_sec(m.header.stamp): m.pose.pose.position for m in truth.messages}
    last = next(m for m in reversed(odom.messages) if stamp_to_sec(m.header.stamp) in true_at)
    p, t = last.pose.pose.position, true_at[stamp_to_sec(last.header.stamp)]
    # the longest feedback interval the driver saw (sim s): load shows here, in the message
    stamps = sorted(stamp_to_sec(m.header.stamp) for m in odom.messages)
    # /clock is one topic for every namespace: this sim stops before the next one starts (and
    # before the driver, whose zero command on exit would wait for the sim's acknowledgement)
    sim.stop()
    driver.stop()
    return float(np.hypot(p.x - t.x, p.y - t.y)), float(np.max(np.diff(stamps)))


# The rollers' effective angle (docs/simulation.md): sideways tan(alpha) of the nominal,
# rotation (a + b) / (a + b cot(alpha)); on rigid_body the calibrated model exactly.
ALPHA = 40.0
ROLLERS = dict(SIM, actual_roller_angle=[ALPHA])
ROLLER_SCALES = [math.tan(math.radians(ALPHA)), (D['half_track_width'] + D['half_wheelbase']) / (
    D['half_track_width'] + D['half_wheelbase'] / math.tan(math.radians(ALPHA)))]


@needs_sim
def test_end_to_end_live_calibration_cuts_the_demo_path_error_tenfold(
        tmp_path, launch, test_node, namespace):
    """
    Radii 3 % off and rollers at 40 degrees: live, the fit finds all six factors.

    Radii alone are a part of this case (the offline tests take the fit's cases one by one).
    """
    sim_params, scales = ROLLERS, ROLLER_SCALES
    ns = namespace + '_cal'
    sim = launch('mecanum_sim', namespace=ns, params=sim_params)
    driver = launch('mecanum_driver', namespace=ns, params=DRIVER)
    out, record = tmp_path / 'calibration.yaml', tmp_path / 'run.mcap'
    code, text = calibrate('--reference', 'ground_truth', '--yes', '--output', out,
                           '--record', record,
                           '--ros-args', '-r', '__ns:=' + ns, '-p', 'use_sim_time:=true',
                           timeout=300)
    # /clock is one topic for every namespace: two sims publishing it at once would give the
    # demo runs' drivers a clock that jumps between the two
    sim.stop()
    driver.stop()
    assert code == 0, text
    live = _factors(out)
    # The sim's rigid body rolls without slip on wheels of radius r s_i: the calibrated model
    # exactly, so the fit finds the true radii, to what the driver's one arc per 10 ms
    # feedback interval differs from the sim's 1 ms steps: test_demo bounds that by 0.05 mm
    # over metres of path, a relative 5e-5 (and 1 mm, 1e-3 relative, with lost feedback);
    # the factors are ratios of such displacements: 1e-4.
    np.testing.assert_allclose(live[:4], SIM['actual_wheel_radius_scale'], atol=1e-4)
    np.testing.assert_allclose(live[4:], scales, atol=1e-4)

    # Offline from the run's recording: the same messages, so the same fit to round-off.
    again = tmp_path / 'again.yaml'
    code, text = calibrate('--bag', record, '--reference', 'ground_truth', '--output', again)
    assert code == 0, text
    np.testing.assert_allclose(_factors(again), live, rtol=0, atol=1e-12)

    before, gap0 = _demo_path_error(launch, test_node, namespace + '_before',
                                    sim_params=sim_params)
    after, gap1 = _demo_path_error(launch, test_node, namespace + '_after',
                                   ['--params-file', str(out)], sim_params)
    report = ('fit %s; demo path, final odometry error: %.3f mm nominal, %.4f mm calibrated '
              '(longest odometry interval %.3f s, %.3f s)' % (
                  live.tolist(), before * 1e3, after * 1e3, gap0, gap1))
    print(report)
    assert after * 10.0 <= before, report


@needs_sim
def test_live_ctrl_c_stops_the_robot_and_exits_0(tmp_path, launch, test_node, namespace):
    launch('mecanum_sim', namespace=namespace, params=SIM)
    launch('mecanum_driver', namespace=namespace, params=DRIVER)
    cmd = test_node.collect(Twist, namespace + '/cmd_vel', depth=1000)
    out = tmp_path / 'out.yaml'
    proc = subprocess.Popen(
        [CALIBRATE, '--yes', '--output', str(out), '--ros-args', '-r', '__ns:=' + namespace,
         '-p', 'use_sim_time:=true'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, env=ros_env(), stdin=subprocess.DEVNULL)
    moving = cmd.wait_for(lambda m: m.linear.x != 0.0, timeout=60.0)
    if moving is None:
        proc.kill()
    assert moving is not None, proc.communicate()[0]
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0 and 'Traceback' not in text, text
    assert not out.exists()
    assert wait_until(lambda: cmd.last is not None and cmd.last.linear.x == 0.0
                      and cmd.last.linear.y == 0.0 and cmd.last.angular.z == 0.0, 5.0)


def test_demo_records_every_topic_and_the_calibrator_reads_it(tmp_path, namespace):
    record, out = tmp_path / 'demo.mcap', tmp_path / 'demo.yaml'
    demo = subprocess.run([os.path.join(LIB_DIR, 'mecanum_demo'), '--namespace', namespace,
                           '--speed', '10', '--dynamics', 'paper', '--record', str(record)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=ros_env(), stdin=subprocess.DEVNULL, timeout=180)
    assert demo.returncode == 0 and 'recorded' in demo.stdout, demo.stdout
    recorded = bag.topics(str(record))
    ns = namespace + '/p'  # the demo's one run, 'paper', in a namespace of its initial
    expected = {ns + '/' + name if not name.startswith('/') else name: bag.type_name(c)
                for name, c in run_topics()}
    assert recorded == expected
    counts = {}
    for topic, _, _, _ in bag.read(str(record)):
        counts[topic] = counts.get(topic, 0) + 1
    assert set(counts) == set(expected) and min(counts.values()) > 0, counts
    # The demo's path has forward, sideways and rotating motion: enough to fit. Its sim is
    # nominal, so the factors are 1 (to the integration bound above).
    code, text = calibrate('--bag', record, '--output', out)
    assert code == 0, text
    np.testing.assert_allclose(_factors(out), np.ones(6), atol=1e-4)


@needs_sim
def test_live_with_a_pose_stamped_reference_and_remapped_topics(
        tmp_path, launch, test_node, namespace):
    """
    Motion capture's PoseStamped (type from the graph); the calibrator elsewhere, remapped.

    The base has its own wheel radius and joint names, which only the running driver tells
    (no --params-file): the calibration takes them from it.
    """
    own = {'wheel_radius': 0.04, 'wheel_joint_names': ['fr', 'fl', 'rl', 'rr']}
    launch('mecanum_sim', namespace=namespace, params=dict(SIM, **own))
    launch('mecanum_driver', namespace=namespace, params=dict(DRIVER, **own))
    mocap = test_node.publisher(PoseStamped, namespace + '/mocap/base_pose', depth=100)

    def relay(msg):
        pose = PoseStamped(header=msg.header)
        pose.pose = msg.pose.pose
        mocap.publish(pose)

    test_node.node.create_subscription(Odometry, namespace + '/ground_truth', relay, 100)
    out = tmp_path / 'out.yaml'
    code, text = calibrate(
        '--reference', namespace + '/mocap/base_pose', '--yes', '--output', out,
        '--size', '0.2', '--speed', '0.2', '--angle', '3', '--turn-speed', '1.0',
        '--ros-args', '-r', '__ns:=' + namespace.rstrip('_') + '_elsewhere',
        '-r', 'cmd_vel:=%s/cmd_vel' % namespace, '-r', 'wheel_states:=%s/wheel_states' % namespace,
        '-p', 'use_sim_time:=true', timeout=300)
    assert code == 0, text
    assert 'wheel_radius 0.04 m' in text and 'joints fr, fl, rl, rr' in text, text
    # as the end-to-end test: the true radii to the integration bound
    np.testing.assert_allclose(_factors(out)[:4], SIM['actual_wheel_radius_scale'], atol=1e-4)


# Runs, namespaces, geometry and what a fit must explain ----------------------------------

def test_ns_picks_one_run_from_a_bag_of_several(tmp_path):
    path = str(tmp_path / 'two.mcap')
    writer = bag.BagWriter(path)
    write_bag(path, make_run(true=([1.0] * 4, 1.0, 1.0)), reference='/run1/ground_truth',
              ns='/run1', writer=writer)
    write_bag(path, make_run(), reference='/run2/ground_truth', ns='/run2', writer=writer)
    writer.close()
    code, text = calibrate('--bag', path)
    assert code == 1 and 'several topics match' in text and '--ns' in text, text
    for args in (['--ns', '/run2'], ['--reference', '/run2/ground_truth']):
        out = tmp_path / ('f%d.yaml' % len(args[1]))
        code, text = calibrate('--bag', path, '--output', out, *args)
        assert code == 0, text
        assert 'wheel_states /run2/wheel_states, reference /run2/ground_truth' in text, text
        np.testing.assert_allclose(_factors(out), TRUE[0] + [TRUE[1], TRUE[2]], atol=1e-9)
    code, text = calibrate('--bag', path, '--ns', '/run3')
    assert code == 1 and 'no reference' in text, text


def test_a_fit_that_does_not_explain_the_run_writes_nothing_unless_forced(tmp_path):
    t, q, rt, ref = make_run(true=([1.0] * 4, 1.0, 1.0))
    walk = np.cumsum(np.random.default_rng(4).normal(0.0, 4e-4, size=(len(ref), 3)), axis=0)
    path = write_bag(tmp_path / 'walk.mcap', (t, q, rt, ref + walk))
    out = tmp_path / 'out.yaml'
    code, text = calibrate('--bag', path, '--output', out)
    assert code == 1 and 'does not explain the run' in text and '--force' in text, text
    assert not out.exists()
    code, text = calibrate('--bag', path, '--output', out, '--force')
    assert code == 0 and 'written anyway' in text and out.exists(), text


def test_the_params_file_counts_only_the_drivers_sections(tmp_path):
    from mecanum_base.io.param_files import section_matches
    from mecanum_base.nodes.calibrate import load_overrides
    for key, node, yes in (('/**', '/a/mecanum_driver', True),
                           ('mecanum_driver', '/mecanum_driver', True),
                           ('/a/mecanum_driver', '/a/mecanum_driver', True),
                           ('/a/*', '/a/mecanum_driver', True),
                           ('/**/mecanum_driver', '/a/b/mecanum_driver', True),
                           ('/**/mecanum_driver', '/mecanum_driver', True),
                           ('mecanum_sim', '/mecanum_driver', False),
                           ('/b/mecanum_driver', '/a/mecanum_driver', False)):
        assert section_matches(key, node) is yes, (key, node)
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    half_wheelbase: 0.2\n'
                 '/robot1/mecanum_sim:\n  ros__parameters:\n    wheel_radius: 0.1\n'
                 '/robot1/mecanum_driver:\n  ros__parameters:\n    wheel_radius: 0.04\n'
                 '    mass: 3.0\n')
    assert load_overrides([str(f)], '/robot1/mecanum_driver') == {
        'half_wheelbase': 0.2, 'wheel_radius': 0.04}
    assert load_overrides([str(f)], '/robot2/mecanum_driver') == {'half_wheelbase': 0.2}
    # offline, the run's driver: its section of the file is the geometry
    path = write_bag(tmp_path / 'r.mcap', make_run(), ns='/robot1',
                     reference='/robot1/ground_truth')
    code, text = calibrate('--bag', path, '--params-file', f)
    assert 'geometry of /robot1/mecanum_driver: wheel_radius 0.04 m, half_track_width 0.2 m, ' \
        'half_wheelbase 0.2 m' in text, text
    if code == 0:  # the run was made with r 0.05: the radii come out 0.05/0.04 of the truth
        found = np.array(re.search(r'wheel_radius_scale: \[([^\]]*)\]', text).group(1).split(
            ', '), dtype=float)
        np.testing.assert_allclose(found, np.multiply(TRUE[0], R / 0.04), rtol=1e-3)


def test_the_demo_slippery_run_is_refused_as_docs_calibration_md_says(tmp_path, namespace):
    """
    The demo's run (b) (roller_contact, mu 0.3, no limits): slip is not a calibration.

    As docs/calibration.md says: refused because what is left after the slipping windows
    does not fit (the slides the slip residual cannot see), naming the windows left out,
    not for a lack of motion; or, should the windows left out hold every slide, accepted
    with the nominal base's factors, 1 (to 1e-3), and no segment worse.
    """
    record, out = tmp_path / 'b.mcap', tmp_path / 'b.yaml'
    demo = subprocess.run([os.path.join(LIB_DIR, 'mecanum_demo'), '--namespace', namespace,
                           '--speed', '5', '--dynamics', 'roller_contact', '--friction', '0.3',
                           '--record', str(record)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=ros_env(), stdin=subprocess.DEVNULL, timeout=180)
    assert demo.returncode == 0 and 'recorded' in demo.stdout, demo.stdout
    code, text = calibrate('--bag', record, '--output', out)
    fit = re.search(r'fit: (\d+) windows \(\d+ gaps in the wheel data left out, (\d+) windows '
                    r'where the wheels slipped left out\)', text)
    assert fit is not None, text
    kept, slipped = int(fit.group(1)), int(fit.group(2))
    assert slipped >= 1, text  # it does slip, and the windows say so
    if code != 0:  # a clear refusal: one line, why, no file
        (line,) = [t for t in text.splitlines() if t.startswith('mecanum_calibrate: error:')]
        assert 'Traceback' not in text and not out.exists(), text
        assert line.startswith('mecanum_calibrate: error: the fit does not explain the run: '
                               'its residual fell from '), line
        assert 'not to half, with %d of %d windows left out where the wheels slipped' % (
            slipped, slipped + kept) in line, line
        return
    np.testing.assert_allclose(_factors(out), np.ones(6), atol=1e-3)
    rows = [line.split('|') for line in text.splitlines() if line.count('|') == 2][1:]
    for name, before, after in rows:
        mm_before, mm_after = float(before.split()[0]), float(after.split()[0])
        assert mm_after <= mm_before + 0.1, (name, text)  # WORSE: 0.1 mm
