"""
mecanum_calibrate: fit the driver's calibrated kinematics from a run, live or from a bag.

The command line. Live (calibrate_live: the driver running): drives cmd_vel through
straight, sideways, rotation and square segments, records wheel_states and the reference
pose (`--reference TOPIC`, nav_msgs/Odometry or geometry_msgs/PoseStamped, the type read
from the graph), the geometry read from the running driver. Offline (calibrate_fit):
`--bag FILE.mcap`, the same fit from a recording, without ROS. Either way the fit
(calibration) and its report (calibrate_fit): the odometry error per segment before and
after, the factors, and `--output FILE.yaml` for the driver. A run that cannot support the
fit, or a fit that does not explain it: an error, exit code 1, no file.
"""

import argparse
import math
import sys

from .calibration import CalibrationError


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
            from .bag import missing_mcap
            if missing_mcap():
                raise CalibrationError('--%s: %s' % ('record' if opts.record else 'bag',
                                                     missing_mcap()))
        if opts.bag:
            from .calibrate_fit import offline
            return offline(opts, opts.params_file)
        if not confirmed(opts):
            return 0
        from .calibrate_live import live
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


if __name__ == '__main__':
    sys.exit(main())
