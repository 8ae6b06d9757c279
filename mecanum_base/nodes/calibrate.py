"""
mecanum_calibrate: fit the driver's calibrated kinematics from a run, live or from a bag.

The command line. Live (nodes/calibrator.py: the driver running): drives cmd_vel through
straight, sideways, rotation and square segments, records wheel_states and the reference
pose (`--reference TOPIC`, nav_msgs/Odometry or geometry_msgs/PoseStamped, the type read
from the graph), the geometry read from the running driver. Offline (here):
`--bag FILE.mcap`, the same fit from a recording, without ROS. Either way the fit
(calibration/fit.py) and its report (calibration/report.py): the odometry error per segment
before and after, the factors, and `--output FILE.yaml` for the driver. A run that cannot
support the fit, or a fit that does not explain it: an error, exit code 1, no file.
"""

import argparse
import math
import sys

from mecanum_base.calibration import fit as calibration
from mecanum_base.calibration.fit import CalibrationError
from mecanum_base.calibration.report import (describe, fit_and_report, GEOMETRY, geometry_of,
                                             Samples)
from mecanum_base.core.stamps import NS_PER_S
from mecanum_base.io import bag
from mecanum_base.io.messages import ODOMETRY, POSE_STAMPED, reference_pose
from mecanum_base.io.param_files import ParamFileError, read_values


def parse(argv):
    """Split off the ROS arguments and parse the rest: (options, ROS arguments)."""
    ros_args = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], ['mecanum_calibrate'] + argv[i:]
    ap = argparse.ArgumentParser(
        prog='mecanum_calibrate',
        description="Fit the driver's wheel_radius_scale, lateral_scale and rotation_scale "
                    'from a run: live (the driver running; drives the robot) or from a '
                    'rosbag2 MCAP recording (--bag). See docs/calibration.md.')
    ap.add_argument('--bag', metavar='FILE.mcap', help='fit from this recording (no ROS)')
    ap.add_argument('--reference', default='ground_truth', metavar='TOPIC',
                    help='reference pose: nav_msgs/Odometry or geometry_msgs/PoseStamped '
                         '(default ground_truth)')
    ap.add_argument('--wheel-states', default='wheel_states', metavar='TOPIC')
    ap.add_argument('--cmd-vel', default='cmd_vel', metavar='TOPIC')
    ap.add_argument('--ns', metavar='NAMESPACE',
                    help='offline: the namespace of the run in a bag of several (by default '
                         'that of the reference, if it is a full name)')
    ap.add_argument('--driver', metavar='NODE',
                    help='the driver node: live, whose parameters give the geometry (default: '
                         'the node that takes cmd_vel); offline, whose sections of '
                         '--params-file count (default mecanum_driver in the namespace of the '
                         'run)')
    ap.add_argument('--force', action='store_true',
                    help='write the file even when the fit does not explain the run')
    ap.add_argument('--output', metavar='FILE.yaml', help="write the driver's parameters")
    ap.add_argument('--params-file', action='append', default=[], metavar='FILE.yaml',
                    help="the driver's parameter file(s): their values for the driver (its "
                         'section, or /**) override those of the running driver (live) or '
                         'the defaults (offline)')
    ap.add_argument('--speed', type=float, default=0.15, help='live: m/s (default 0.15)')
    ap.add_argument('--turn-speed', type=float, default=0.5,
                    help='live: rad/s (default 0.5)')
    ap.add_argument('--size', type=float, default=0.4,
                    help='live: length of each straight, sideways and square side, m '
                         '(default 0.4)')
    ap.add_argument('--angle', type=float, default=2 * math.pi,
                    help='live: rotation each way, rad (default one turn)')
    ap.add_argument('--window', type=float, default=0.5, help='fit window, s (default 0.5)')
    ap.add_argument('--wait', type=float, default=20.0,
                    help='live: seconds to wait for the driver and the reference')
    ap.add_argument('--record', metavar='FILE.mcap',
                    help='live: record what the calibration used (refit with --bag)')
    ap.add_argument('--yes', action='store_true', help='live: do not ask before moving')
    opts = ap.parse_args(argv)
    opts.driver_given = opts.driver is not None
    if opts.driver is None:
        opts.driver = 'mecanum_driver'
    for name in ('speed', 'turn_speed', 'size', 'angle', 'window', 'wait'):
        value = getattr(opts, name)
        if not (math.isfinite(value) and value > 0):
            ap.error('--%s must be > 0' % name.replace('_', '-'))
    return opts, ros_args


def main(args=None):
    """Console script: returns the exit code (0 done or interrupted, 1 refused)."""
    opts, ros_args = parse(list(sys.argv[1:] if args is None else args))
    try:
        if opts.record or opts.bag:
            if bag.missing_mcap():
                raise CalibrationError('--%s: %s' % ('record' if opts.record else 'bag',
                                                     bag.missing_mcap()))
        if opts.bag:
            return offline(opts, opts.params_file)
        if not confirmed(opts):
            return 0
        from mecanum_base.nodes.calibrator import live
        return live(opts, opts.params_file, ros_args)
    except CalibrationError as e:
        print('mecanum_calibrate: error: %s; no file written' % e, file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0


def confirmed(opts):
    """Whether the robot may move: --yes, or the user says so on the terminal."""
    if opts.yes:
        return True
    if not sys.stdin.isatty():
        raise CalibrationError('not on a terminal: pass --yes to let the calibration '
                               'drive the robot')
    answer = input('mecanum_calibrate drives the robot about %.2f m around its start and '
                   'turns it %.0f degrees each way. Clear the area. Go? [y/N] ' % (
                       opts.size, math.degrees(opts.angle)))
    if answer.strip().lower() in ('y', 'yes'):
        return True
    print('not moving the robot')
    return False


def load_overrides(files, node):
    """Read the driver's values of GEOMETRY from parameter files (its sections), as given."""
    try:
        return read_values(files, node, GEOMETRY)
    except ParamFileError as e:
        raise CalibrationError(str(e))


def find_topic(available, name, ns, what):
    """
    Find the recorded topic for `name`: None if none.

    In the namespace ns where one is given (a relative name), else the topic that is `name`
    or ends in /name (refused when several do: a bag of several runs needs --ns).
    """
    if ns and not name.startswith('/'):
        full = ns.rstrip('/') + '/' + name
        return full if full in available else None
    if name in available:
        return name
    matches = [t for t in available if t.endswith('/' + name.lstrip('/'))]
    if len(matches) > 1:
        raise CalibrationError('%s: several topics match %r in the bag: %s (pick one run with '
                               '--ns, or give the full name)' % (what, name, sorted(matches)))
    return matches[0] if matches else None


def namespace_of(topic):
    """Give the namespace of a full topic name ('/robot1/ground_truth' -> '/robot1'), or ''."""
    return topic.rsplit('/', 1)[0] if topic.startswith('/') else ''


def offline(opts, files):
    """Fit from a recording (--bag). Returns the exit code."""
    try:
        available = bag.topics(opts.bag)
    except Exception as e:  # noqa: B902 (the mcap reader raises many kinds on a bad file)
        raise CalibrationError('cannot read %s as an MCAP recording: %s' % (opts.bag, e))
    ns = opts.ns
    if not ns and opts.reference.startswith('/'):  # the reference's namespace, if the run's
        there = namespace_of(opts.reference)
        if find_topic(available, opts.wheel_states, there, 'wheel_states'):
            ns = there
    reference = opts.reference if opts.reference.startswith('/') else find_topic(
        available, opts.reference, ns, 'reference')
    if reference is None or reference not in available:
        raise CalibrationError('no reference: no %s topic in %s (it holds %s)' % (
            opts.reference, opts.bag, sorted(available) or 'no topics'))
    if not ns:
        ns = namespace_of(reference)
        if not find_topic(available, opts.wheel_states, ns, 'wheel_states'):
            ns = ''
    wheels = find_topic(available, opts.wheel_states, ns, 'wheel_states')
    if wheels is None:
        raise CalibrationError('no %s topic in %s%s (it holds %s)' % (
            opts.wheel_states, opts.bag, ' under %s' % ns if ns else '', sorted(available)))
    ref_type = available[reference]
    if ref_type not in (ODOMETRY, POSE_STAMPED):
        raise CalibrationError('reference %s is a %s, not a %s or %s' % (
            reference, ref_type, ODOMETRY, POSE_STAMPED))
    cmd = find_topic(available, opts.cmd_vel, ns, 'cmd_vel')
    driver = opts.driver if opts.driver.startswith('/') else (
        (ns.rstrip('/') + '/' if ns else '/') + opts.driver)
    geometry = geometry_of(load_overrides(files, driver))
    print('%s: wheel_states %s, reference %s, cmd_vel %s; geometry of %s: %s' % (
        opts.bag, wheels, reference, cmd or '(none)', driver, describe(geometry)))
    samples = Samples(geometry['wheel_joint_names'])
    last_wheels = None
    for topic, _, log_ns, msg in bag.read(opts.bag, [t for t in (wheels, reference, cmd) if t]):
        if topic == wheels:
            last_wheels = samples.add_wheels(msg, log_ns)
        elif topic == reference:
            samples.add_reference(msg.header.stamp, reference_pose(ref_type, msg), log_ns)
        else:
            twist = msg.twist if hasattr(msg, 'twist') else msg
            samples.commands.append((last_wheels if last_wheels is not None else log_ns, (
                twist.linear.x, twist.linear.y, twist.angular.z)))
    run = samples.run(opts.window)  # refusals first, before segments are made of it
    end = int(run.t_ns[-1])
    if samples.commands:
        segments = calibration.segments_from_commands(
            [t for t, _ in samples.commands], [v for _, v in samples.commands], end)
    else:  # no commands recorded: the table in 5 s pieces
        step = 5 * NS_PER_S
        segments = [('%.0f s' % ((t - run.t_ns[0]) * 1e-9), t, t + step)
                    for t in range(int(run.t_ns[0]), end, step)]
    return fit_and_report(samples, geometry, opts, segments, opts.bag)


if __name__ == '__main__':
    sys.exit(main())
