"""
mecanum_calibrate's runs and report: the driver's geometry, the samples, the fit, the file.

No rclpy and no file formats: the command line (nodes/calibrate.py) reads a recording or
drives a live run and hands its samples here. Frames: ROS (REP 103/105); the reference is
base_link's pose in any fixed frame. A run that cannot support the fit, or a fit that does
not explain it, is a CalibrationError: no file is written (unless --force, for the latter).
"""

from mecanum_base.calibration import fit as calibration
from mecanum_base.calibration.fit import CalibrationError
from mecanum_base.core.kinematics import MecanumKinematics
from mecanum_base.core.params import BY_NAME, refusal, validate
from mecanum_base.core.stamps import stamp_ns

# The parameters the fit needs from the driver.
GEOMETRY = ('wheel_radius', 'half_track_width', 'half_wheelbase', 'wheel_joint_names',
            'wheel_radius_scale', 'lateral_scale', 'rotation_scale')
# A segment no worse after the fit than before, to what the integration and the floats give.
WORSE = 1e-4  # m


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

    def add_reference(self, stamp, pose, fallback_ns):
        """Take a reference pose (x, y, yaw) and its stamp; an unstamped one gets fallback_ns."""
        self.ref_t.append(stamp_ns(stamp) or fallback_ns)
        self.ref.append(tuple(pose))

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
        slipped = (', with %d of %d windows left out where the wheels slipped' % (
            fit.slipping, fit.slipping + fit.windows)) if fit.slipping else ''
        problems.append(
            'the fit does not explain the run: its residual fell from %.3f to %.3f mm rms, '
            'not to half%s (slip, or a reference that does not follow these wheels, is not a '
            'kinematic parameter)' % (fit.rms_before * 1e3, fit.rms_after * 1e3, slipped))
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


def describe(geometry):
    """Word the geometry the fit starts from, in one line."""
    g = geometry
    return ('wheel_radius %g m, half_track_width %g m, half_wheelbase %g m, joints %s, '
            'wheel_radius_scale [%s], lateral_scale %g, rotation_scale %g' % (
                g['wheel_radius'], g['half_track_width'], g['half_wheelbase'],
                ', '.join(g['wheel_joint_names']),
                ', '.join('%g' % s for s in g['wheel_radius_scale']), g['lateral_scale'],
                g['rotation_scale']))
