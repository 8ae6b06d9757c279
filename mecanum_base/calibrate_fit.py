"""
mecanum_calibrate's runs and report: the driver's geometry, the samples, the fit, the file.

No rclpy: the offline path (a rosbag2 MCAP, read with mcap) runs without ROS; the live one
(calibrate_live) hands its samples here. Frames: ROS (REP 103/105); the reference is
base_link's pose in any fixed frame. A run that cannot support the fit, or a fit that does
not explain it, is a CalibrationError: no file is written (unless --force, for the latter).
"""

import re

from . import calibration
from .calibration import CalibrationError
from .kinematics import MecanumKinematics
from .odometry import yaw_of_quaternion
from .params import BY_NAME, refusal, validate
from .stamps import NS_PER_S, stamp_ns

ODOMETRY = 'nav_msgs/msg/Odometry'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
# The parameters the fit needs from the driver.
GEOMETRY = ('wheel_radius', 'half_track_width', 'half_wheelbase', 'wheel_joint_names',
            'wheel_radius_scale', 'lateral_scale', 'rotation_scale')
# A segment no worse after the fit than before, to what the integration and the floats give.
WORSE = 1e-4  # m


def section_matches(key, node):
    """Whether a parameter file's section (`/**`, `mecanum_driver`, `/ns/*`) names node."""
    pattern = key if key.startswith('/') else '/' + key
    regex = re.escape(pattern).replace(r'/\*\*/', '/(?:.*/)?').replace(r'\*\*', '.*')
    return re.fullmatch(regex.replace(r'\*', '[^/]*'), node) is not None


def load_overrides(files, node):
    """
    Read the driver's values from parameter files: {name: value} of GEOMETRY, as given.

    Only the sections that name the driver (its full name `node`, or a wildcard such as
    `/**` that covers it) count, in the files' order, as rcl applies them.
    """
    import yaml
    values = {}
    for path in files:
        try:
            with open(path) as f:
                doc = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError) as e:
            raise CalibrationError('cannot read the parameter file %s: %s' % (path, e))
        for key, section in doc.items() if isinstance(doc, dict) else ():
            if not (isinstance(section, dict) and section_matches(str(key), node)):
                continue
            params = section.get('ros__parameters', {})
            values.update((k, v) for k, v in params.items() if k in GEOMETRY)
    return values


def geometry_of(*layers):
    """Merge layers of values over the schema's defaults ({name: value}), refused or checked."""
    values = {name: BY_NAME[name].default for name in GEOMETRY}
    for layer in layers:
        values.update((k, v if isinstance(v, (str, int, float, bool)) else list(v))
                      for k, v in layer.items() if k in GEOMETRY)  # an array.array: a list
    refused = validate(values)
    if refused:
        raise CalibrationError('; '.join(
            refusal(k, values[k], why) for k, why in refused.items()))
    return values


def kinematics_of(geometry, fit=None):
    """Make the MecanumKinematics of the geometry, with a fit's factors or the geometry's own."""
    g = geometry
    factors = (g['wheel_radius_scale'], g['lateral_scale'], g['rotation_scale']) if fit is None \
        else (fit.wheel_radius_scale, fit.lateral_scale, fit.rotation_scale)
    return MecanumKinematics(g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                             *factors)


def reference_pose(msg_type, msg):
    """(x, y, yaw) of a reference message: nav_msgs/Odometry or geometry_msgs/PoseStamped."""
    pose = msg.pose.pose if msg_type == ODOMETRY else msg.pose
    q = pose.orientation
    return pose.position.x, pose.position.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)


class Samples:
    """The run as it comes in: wheel angles (and speeds) and reference poses, stamped (ns)."""

    def __init__(self, joint_names):
        self.joint_names = list(joint_names)
        self.wheel_t, self.wheel_q, self.wheel_w, self.ref_t, self.ref = [], [], [], [], []
        self.commands = []  # (stamp ns on the wheels' timeline, twist)

    def add_wheels(self, msg, fallback_ns):
        """Take a JointState; an unstamped one is stamped fallback_ns. Returns its stamp."""
        q = calibration.wheel_positions(msg.name, msg.position, self.joint_names)
        t = stamp_ns(msg.header.stamp) or fallback_ns
        self.wheel_t.append(t)
        self.wheel_q.append(q)
        w = None
        if len(msg.velocity) == len(msg.name):
            w = calibration.wheel_positions(msg.name, msg.velocity, self.joint_names)
        self.wheel_w.append(w)
        return t

    def add_reference(self, msg_type, msg, fallback_ns):
        """Take a reference message; an unstamped one is stamped fallback_ns."""
        self.ref_t.append(stamp_ns(msg.header.stamp) or fallback_ns)
        self.ref.append(reference_pose(msg_type, msg))

    def run(self, window):
        """Make the calibration.Run of what came (refused as the fit would refuse it)."""
        speeds = self.wheel_w if self.wheel_w and all(w is not None for w in self.wheel_w) \
            else None
        return calibration.Run(self.wheel_t, self.wheel_q, self.ref_t, self.ref, window,
                               velocities=speeds)


def fit_and_report(samples, geometry, opts, segments, source):
    """Fit, print the table and the factors, write the file. Returns the exit code."""
    run = samples.run(opts.window)
    g = geometry
    start = list(g['wheel_radius_scale']) + [g['lateral_scale'], g['rotation_scale']]
    fit = calibration.fit(run, g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                          start)
    before = calibration.segment_errors(run, kinematics_of(g), segments)
    after = calibration.segment_errors(run, kinematics_of(g, fit), segments)
    print('odometry error per segment (odometry against the reference, each segment on its '
          'own):')
    print(calibration.error_table(before, after))
    print('fit: %d windows (%d gaps in the wheel data left out, %d windows where the wheels '
          'slipped left out), residual rms %.3f mm before, %.3f mm after, %d iterations' % (
              fit.windows, run.gaps, fit.slipping, fit.rms_before * 1e3, fit.rms_after * 1e3,
              fit.iterations))
    print('wheel_radius_scale: [%s]  lateral_scale: %.6f  rotation_scale: %.6f' % (
        ', '.join('%.6f' % s for s in fit.wheel_radius_scale), fit.lateral_scale,
        fit.rotation_scale))
    problems = []
    if not fit.explained:
        problems.append(
            'the fit does not explain the run: its residual fell from %.3f to %.3f mm rms, '
            'not to half (slip, or a reference that does not follow these wheels, is not a '
            'kinematic parameter)' % (fit.rms_before * 1e3, fit.rms_after * 1e3))
    worse = [(b[0], b[3], a[3]) for b, a in zip(before, after) if a[3] > b[3] + WORSE]
    if worse:
        problems.append('the fit makes %s worse (%s)' % (
            'a segment' if len(worse) == 1 else '%d segments' % len(worse),
            ', '.join('%s %.2f -> %.2f mm' % (n, b * 1e3, a * 1e3) for n, b, a in worse)))
    if problems and not opts.force:
        raise CalibrationError('; '.join(problems) + ' (--force writes the file anyway)')
    for text in problems:
        print('warning: %s; written anyway (--force)' % text)
    if opts.output:
        with open(opts.output, 'w') as f:
            f.write(calibration.parameter_file(fit, source))
        print('wrote %s: load it after the main file (--params-file mecanum_base.yaml '
              '--params-file %s, or calibration_file:=%s in the launch files)' % (
                  opts.output, opts.output, opts.output))
    return 0


# Offline -----------------------------------------------------------------------------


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
    from . import bag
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
            samples.add_reference(ref_type, msg, log_ns)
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


def describe(geometry):
    """Word the geometry the fit starts from, in one line."""
    g = geometry
    return ('wheel_radius %g m, half_track_width %g m, half_wheelbase %g m, joints %s, '
            'wheel_radius_scale [%s], lateral_scale %g, rotation_scale %g' % (
                g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                ', '.join(g['wheel_joint_names']),
                ', '.join('%g' % s for s in g['wheel_radius_scale']), g['lateral_scale'],
                g['rotation_scale']))
