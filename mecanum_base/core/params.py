"""
The one parameter schema of every node: names, defaults, descriptions, ranges, checks.

Pure Python. config/mecanum_base.yaml holds the same names under `/**`, so one file serves
every node (driver, sim, follower); each declares the parameters whose `nodes` include it:
the follower shares the geometry and the limits with the driver, the body's mass and centre
of mass with the sim.

Ranges are physical (a wheel radius of 1 mm to 2 m, rates of 1 Hz and up, bounded speeds),
not merely positive, so that no combination the schema accepts can overflow: with
r >= 1 mm, k = a + b <= 20 m and max_wheel_speed <= 1e4 rad/s, the kinematics,
desaturation, limits and odometry stay finite (test_params' property test). Each range is
written once, as `bounds`: the check and the ROS descriptor's range both come from it.
"""

from array import array
from dataclasses import dataclass, field
import math
from typing import Callable, Optional, Tuple


DRIVER = 'driver'
SIM = 'sim'
FOLLOW = 'follow'
BOTH = frozenset((DRIVER, SIM))
ALL = frozenset((DRIVER, SIM, FOLLOW))
DRIVER_FOLLOW = frozenset((DRIVER, FOLLOW))
SIM_FOLLOW = frozenset((SIM, FOLLOW))
DYNAMICS_MODELS = ('paper', 'rigid_body', 'roller_contact')


def _finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def any_value(v):
    """Accept anything of the declared type."""
    return None


def non_empty(v):
    """Reason v is refused, or None."""
    return None if isinstance(v, str) and v.strip() else 'must be a non-empty string'


def four_unique_names(v):
    """Reason v is refused, or None."""
    names = list(v)
    if len(names) != 4:
        return 'must list exactly 4 joint names (front-right, front-left, rear-left, rear-right)'
    if len(set(names)) != 4 or not all(n.strip() for n in names):
        return 'must be 4 distinct, non-empty names'
    return None


# A calibration factor further off than this is not a calibration: the geometry is wrong.
SCALE_RANGE = (0.5, 2.0)


def scale_factor(v):
    """Reason v is refused, or None."""
    lo, hi = SCALE_RANGE
    return None if _finite(v) and lo <= v <= hi else 'must be from %g to %g' % (lo, hi)


def dynamics_model_name(v):
    """Reason v is refused, or None."""
    return None if v in DYNAMICS_MODELS else 'must be one of %s' % ', '.join(DYNAMICS_MODELS)


def center_of_mass_point(v):
    """Reason v is refused, or None."""
    values = list(v)
    if len(values) != 3 or not all(_finite(x) and abs(x) <= 100.0 for x in values) or \
            values[2] < 0:
        return 'must be 3 finite numbers [x, y, z] in m, |x|, |y|, z <= 100 and z >= 0'
    return None


def four_radius_scales(v):
    """Reason v is refused, or None."""
    values = list(v)
    lo, hi = SCALE_RANGE
    if len(values) != 4 or not all(_finite(x) and lo <= x <= hi for x in values):
        return 'must be 4 finite factors in [%g, %g] (wheel order)' % SCALE_RANGE
    return None


def goal_tolerance_pair(v):
    """Reason v is refused, or None."""
    values = list(v)
    if len(values) != 2 or not all(_finite(x) and 0 < x <= 10.0 for x in values):
        return 'must be 2 finite numbers [position m, yaw rad], each > 0 and <= 10'
    return None


def pose_2d(v):
    """Reason v is refused, or None."""
    values = list(v)
    if len(values) != 3 or not all(_finite(x) and abs(x) <= 1.0e6 for x in values):
        return 'must be 3 finite numbers [x, y, yaw] in m and rad, each at most 1e6 in size'
    return None


def floor_rectangles(v):
    """Reason v (floor_patches: [x0, y0, x1, y1, mu, ...]) is refused, or None."""
    values = list(v)
    if len(values) % 5:
        return ('must be rectangles of 5 numbers each, [x0, y0, x1, y1, mu, ...], not %d '
                'numbers' % len(values))
    for k in range(0, len(values), 5):
        patch = values[k:k + 5]
        which = 'patch %d %r' % (k // 5 + 1, patch)
        if not all(_finite(x) for x in patch):
            return '%s: every number must be finite' % which
        x0, y0, x1, y1, mu = patch
        if not (x0 < x1 and y0 < y1):
            return '%s: needs x0 < x1 and y0 < y1 (a rectangle of some area)' % which
        if max(abs(x0), abs(y0), abs(x1), abs(y1)) > 1.0e6:
            return '%s: corners at most 1e6 m from the origin' % which
        if not 0.01 <= mu <= 10.0:  # friction_coefficient's bounds
            return '%s: mu must be from 0.01 to 10 (as friction_coefficient)' % which
    return None


def robot_names(v):
    """Reason v is refused, or None: distinct names that can each be a ROS namespace."""
    names = list(v)
    if not all(isinstance(n, str) for n in names):
        return 'must be a list of strings'
    if len(set(names)) != len(names):
        return 'must be distinct names'
    for n in names:
        if not (n and (n[0].isalpha() or n[0] == '_')
                and all(c.isalnum() or c == '_' for c in n)):
            return ('must be names of letters, digits and _ (not starting with a digit), '
                    'each a namespace: %r is not' % n)
    return None


ROLLER_ANGLE_RANGE = (10.0, 80.0)


def roller_angles(v):
    """Reason v is refused, or None."""
    values, (lo, hi) = list(v), ROLLER_ANGLE_RANGE
    if len(values) not in (1, 4) or not all(_finite(x) and lo <= x <= hi for x in values):
        return 'must be 1 or 4 angles from %g to %g degrees' % (lo, hi)
    return None


def imu_pose_4(v):
    """Reason v is refused, or None."""
    values = list(v)
    if len(values) != 4 or not all(_finite(x) and abs(x) <= 100.0 for x in values):
        return 'must be 4 finite numbers [x, y, z, yaw] in m and rad, each at most 100 in size'
    return None


def six_non_negative(v):
    """Reason v is refused, or None."""
    values = list(v)
    if len(values) != 6 or not all(_finite(x) and x >= 0 for x in values):
        return 'must be 6 finite numbers >= 0 (x, y, z, roll, pitch, yaw)'
    return None


_TYPE_NAMES = {bool: 'booleans', int: 'integers', float: 'numbers', str: 'strings'}


def _type_reason(default, value):
    """Why value is not of the declared type (the default's), or None; an int does for a float."""
    if isinstance(default, bool):
        return None if isinstance(value, bool) else 'must be true or false'
    if isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return None if ok else 'must be a number'
    if isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else 'must be an integer'
    if isinstance(default, str):
        return None if isinstance(value, str) else 'must be a string'
    if isinstance(default, list):
        # rclpy hands array parameters set at run time over as array.array ('d', 'q')
        if not isinstance(value, (list, tuple, array)):
            return 'must be a list'
        if default and any(_type_reason(default[0], v) for v in value):
            return 'must be a list of ' + _TYPE_NAMES[type(default[0])]
    return None


def range_text(bounds):
    """Word the accepted range, as every refusal and the documentation do."""
    return 'from %s to %s' % tuple(str(v) if isinstance(v, int) else '%g' % v for v in bounds)


def refusal(name, value, reason):
    """Word a refusal: one wording for all, at start-up and at run time."""
    if isinstance(value, array):
        value = value.tolist()  # as the user wrote it, not as rclpy holds it
    return 'parameter %s: %r refused, %s' % (name, value, reason)


@dataclass(frozen=True)
class Param:
    """
    One parameter: name, default (its type is the parameter's type), and its check.

    bounds (inclusive) are the single source of both the range check and the range the
    ROS parameter descriptor shows: a value is accepted iff it has the declared type, lies
    within bounds (a NaN does not), and passes check.
    """

    name: str
    default: object
    description: str
    nodes: frozenset
    check: Callable[[object], Optional[str]] = any_value
    bounds: Optional[Tuple[float, float]] = field(default=None)

    def validate(self, value):
        """Reason the value is refused, or None."""
        reason = _type_reason(self.default, value)
        if reason is None and self.bounds is not None:
            lo, hi = self.bounds
            if not lo <= value <= hi:  # also refuses NaN
                reason = 'must be ' + range_text(self.bounds)
        return reason if reason is not None else self.check(value)

    def constraints(self):
        """
        Say in words what is accepted: the range, or what the check asks for ('' if nothing).

        A check says what it wants when it refuses the empty value of the type
        (four_unique_names([]) -> 'must list exactly 4 joint names ...').
        """
        if self.bounds is not None:
            return range_text(self.bounds)
        if self.check is any_value:
            return ''
        return self.check(type(self.default)()) or ''


_COV_POSE = [0.001, 0.001, 1e6, 1e6, 1e6, 0.01]
_COV_TWIST = [0.001, 0.001, 1e6, 1e6, 1e6, 0.01]
_WHEEL_NAMES = ['front_right_wheel_joint', 'front_left_wheel_joint',
                'rear_left_wheel_joint', 'rear_right_wheel_joint']

SCHEMA = (
    # Geometry, shared.
    Param('wheel_radius', 0.05, 'wheel radius r [m]', ALL, bounds=(0.001, 2.0)),
    Param('half_track_width', 0.2,
          'a: half the track width, lateral distance wheel contact to centre [m]',
          ALL, bounds=(0.001, 10.0)),
    Param('half_wheelbase', 0.15,
          'b: half the wheelbase, longitudinal distance wheel contact to centre [m]',
          ALL, bounds=(0.001, 10.0)),
    Param('wheel_joint_names', _WHEEL_NAMES,
          'joint names in wheel order: front-right, front-left, rear-left, rear-right',
          BOTH, four_unique_names),
    # Driver.
    Param('cmd_vel_timeout', 0.5,
          'no cmd_vel for this long [s] and the wheels are commanded to zero; 0 disables',
          frozenset((DRIVER,)), bounds=(0.0, 3600.0)),
    Param('command_rate', 50.0,
          'rate of the steady wheel_commands stream (follower: of cmd_vel) [Hz]',
          DRIVER_FOLLOW, bounds=(1.0, 1000.0)),
    Param('max_wheel_speed', 30.0,
          'largest wheel speed commanded [rad/s]; a faster command is scaled down as a whole',
          DRIVER_FOLLOW, bounds=(0.01, 1.0e4)),
    Param('linear.x.max_velocity', 0.0, 'body limit on |vx| [m/s]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 100.0)),
    Param('linear.y.max_velocity', 0.0, 'body limit on |vy| [m/s]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 100.0)),
    Param('angular.z.max_velocity', 0.0, 'body limit on |wz| [rad/s]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 1000.0)),
    Param('linear.x.max_acceleration', 0.0, 'body limit on |dvx/dt| [m/s^2]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 1000.0)),
    Param('linear.y.max_acceleration', 0.0, 'body limit on |dvy/dt| [m/s^2]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 1000.0)),
    Param('angular.z.max_acceleration', 0.0, 'body limit on |dwz/dt| [rad/s^2]; 0 is off',
          DRIVER_FOLLOW, bounds=(0.0, 1.0e4)),
    Param('feedback_timeout', 0.5,
          'a wheel_states interval longer than this [s] is a gap: integrated as one arc '
          'from positions, not from speeds only',
          frozenset((DRIVER,)), bounds=(0.001, 3600.0)),
    Param('open_loop', False,
          'integrate odometry from the commanded twist instead of wheel_states',
          frozenset((DRIVER,))),
    Param('publish_tf', True, 'publish odom -> base_link on /tf (when tf2_msgs is installed)',
          frozenset((DRIVER,))),
    Param('odom_frame_id', 'odom', "frame of the odometry (and of the sim's ground_truth)",
          BOTH, non_empty),
    Param('base_frame_id', 'base_link', 'child frame of the odometry (and of ground_truth)',
          BOTH, non_empty),
    Param('tf_frame_prefix', '',
          'frame namespace put before odom_frame_id and base_frame_id (robot1 -> robot1/odom); '
          'empty: none', BOTH),
    Param('pose_covariance_diagonal', _COV_POSE,
          'diagonal of the odometry pose covariance (x, y, z, roll, pitch, yaw)',
          frozenset((DRIVER,)), six_non_negative),
    Param('twist_covariance_diagonal', _COV_TWIST,
          'diagonal of the odometry twist covariance (x, y, z, roll, pitch, yaw)',
          frozenset((DRIVER,)), six_non_negative),
    Param('wheel_position_wrap', 0.0,
          'wheel_states positions count modulo this [rad] (2 pi for an absolute angle '
          'encoder): increments taken modulo it; 0 is off', frozenset((DRIVER,)),
          bounds=(0.0, 1.0e6)),
    Param('use_stamped_cmd_vel', False,
          'cmd_vel is geometry_msgs/TwistStamped instead of Twist (read at start-up)',
          DRIVER_FOLLOW),
    # Driver: the calibrated kinematics (mecanum_calibrate fits them; docs/calibration.md).
    Param('wheel_radius_scale', [1.0, 1.0, 1.0, 1.0],
          'effective radius of each wheel relative to wheel_radius, in wheel order',
          frozenset((DRIVER,)), four_radius_scales),
    Param('lateral_scale', 1.0,
          'sideways travel relative to the nominal kinematics (roller slip makes it < 1)',
          frozenset((DRIVER,)), scale_factor, SCALE_RANGE),
    Param('rotation_scale', 1.0,
          'rotation relative to the nominal kinematics (an effective a + b of k / this)',
          frozenset((DRIVER,)), scale_factor, SCALE_RANGE),
    # Driver: slip seen from an IMU (core/slip.py) and the floor's traction estimated
    # (follow/floor_estimate.py, from the body's mass, inertia_z and center_of_mass).
    Param('imu_topic', '',
          'a sensor_msgs/Imu of the base (imu_pose on it) to see slip with: slipping on '
          '/diagnostics, the heading rate from its gyro while the base slides, the traction '
          'estimate from its accelerations; empty: none, the wheels alone (read at start-up)',
          frozenset((DRIVER,))),
    # Simulated base: the paper's dynamic model (eq. 12-17) and the ESCs.
    Param('mass', 10.0, 'm: mass of the robot [kg]', ALL, bounds=(0.01, 1.0e4)),
    Param('inertia_z', 0.35, 'Iz: moment of inertia of the body about z [kg m^2]',
          ALL, bounds=(1.0e-6, 1.0e5)),
    Param('wheel_inertia', 0.001, 'Iw: inertia of one wheel about its axle [kg m^2]',
          frozenset((SIM,)), bounds=(1.0e-9, 100.0)),
    Param('viscous_friction', 0.01, 'D_M = d I: viscous friction at each wheel [N m s/rad]',
          frozenset((SIM,)), bounds=(1.0e-6, 1.0e3)),
    Param('max_wheel_torque', 2.0, 'ESC torque limit at each wheel [N m]',
          frozenset((SIM,)), bounds=(0.001, 1.0e4)),
    Param('esc_kp', 0.1, 'ESC speed loop proportional gain [N m s/rad]',
          frozenset((SIM,)), bounds=(0.0, 1.0e4)),
    Param('esc_ki', 1.0, 'ESC speed loop integral gain [N m/rad]',
          frozenset((SIM,)), bounds=(0.0, 1.0e5)),
    Param('physics_rate', 1000.0, 'model and ESC update rate [Hz]',
          frozenset((SIM,)), bounds=(1.0, 1.0e5)),
    Param('feedback_rate', 100.0, 'wheel_states and ground_truth rate [Hz]',
          frozenset((SIM,)), bounds=(0.1, 1.0e4)),
    Param('command_timeout', 0.5,
          'ESC failsafe: no wheel_commands for this long [s] and the setpoints go to zero; '
          '0 disables', frozenset((SIM,)), bounds=(0.0, 3600.0)),
    Param('publish_clock', False, 'own the time: publish /clock (read at start-up)',
          frozenset((SIM,))),
    Param('real_time_factor', 1.0,
          'simulated seconds per wall second with publish_clock; 0 runs as fast as it can',
          frozenset((SIM,)), bounds=(0.0, 1.0e4)),
    Param('encoder_ticks_per_rev', 0, 'quantize wheel positions to this resolution; 0 is off',
          frozenset((SIM,)), bounds=(0, 100000000)),
    Param('feedback_noise_std', 0.0, 'std of Gaussian noise on wheel velocity feedback [rad/s]',
          frozenset((SIM,)), bounds=(0.0, 1000.0)),
    Param('noise_seed', 0, "seed of the feedback noise and of the IMU's (a stream each)",
          frozenset((SIM,)), bounds=(0, 2 ** 32 - 1)),  # numpy's seeds
    # Simulated base: the physics beyond the paper (contact.py, docs/simulation.md).
    Param('dynamics_model', 'paper',
          'paper: eq. 12-17 as written; rigid_body: the bodies under the no-slip constraint '
          'with the centripetal terms; roller_contact: per-wheel roller friction, slip',
          frozenset((SIM,)), dynamics_model_name),
    Param('friction_coefficient', 0.8,
          'mu: roller-floor friction along each roller axis, at most mu N per wheel '
          '(roller_contact)', frozenset((SIM,)), bounds=(0.01, 10.0)),
    Param('floor_patches', [],
          'rectangles of another mu in the world (odom) frame, [x0, y0, x1, y1, mu, ...]: '
          "each wheel's contact takes the mu under it, else friction_coefficient "
          '(roller_contact)', frozenset((SIM,)), floor_rectangles),
    Param('rolling_resistance', 0.01,
          'rolling resistance across each roller, as a fraction of its normal load '
          '(rigid_body, roller_contact)', frozenset((SIM,)), bounds=(0.0, 1.0)),
    Param('center_of_mass', [0.0, 0.0, 0.1],
          'centre of mass [x, y in base_link, z height above the floor] [m] (rigid_body, '
          "roller_contact; the follower's and the driver's traction)", ALL,
          center_of_mass_point),
    Param('actual_wheel_radius_scale', [1.0, 1.0, 1.0, 1.0],
          'true radius of each wheel over wheel_radius, wheel order; seen by the sim only',
          frozenset((SIM,)), four_radius_scales),
    Param('actual_roller_angle', [45.0],
          "the rollers' effective angle at the floor, degrees from the wheel's axle, one for "
          'all wheels or four (wheel order); seen by the sim only (rigid_body, roller_contact)',
          frozenset((SIM,)), roller_angles),
    Param('initial_pose', [0.0, 0.0, 0.0],
          'where the base starts on the floor: [x, y, yaw] [m, m, rad] in the ground_truth '
          'frame (read at start-up)', frozenset((SIM,)), pose_2d),
    # Simulated base: its IMU (imu.py; defaults: TDK ICM-42688-P, docs/simulation.md).
    Param('imu_rate', 200.0,
          'rate of the imu readings [Hz], a whole number of physics steps each; 0 is off',
          frozenset((SIM,)), bounds=(0.0, 1.0e5)),
    Param('imu_pose', [0.0, 0.0, 0.0, 0.0],
          'where the IMU (imu_link) sits on the base: [x, y, z, yaw] in base_link [m, rad]',
          BOTH, imu_pose_4),
    Param('imu_gyro_noise', 4.887e-05, "the gyroscope's white noise density [rad/s/sqrt(Hz)]",
          frozenset((SIM,)), bounds=(0.0, 1.0)),
    Param('imu_gyro_bias', 8.727e-03,
          "standard deviation of the gyroscope's turn-on bias, each axis its own [rad/s]",
          frozenset((SIM,)), bounds=(0.0, 10.0)),
    Param('imu_gyro_bias_walk', 1.5e-06, "the gyroscope bias's random walk [rad/s/sqrt(s)]",
          frozenset((SIM,)), bounds=(0.0, 1.0)),
    Param('imu_accel_noise', 6.865e-04,
          "the accelerometer's white noise density [m/s^2/sqrt(Hz)]",
          frozenset((SIM,)), bounds=(0.0, 100.0)),
    Param('imu_accel_bias', 0.1961,
          "standard deviation of the accelerometer's turn-on bias, each axis its own [m/s^2]",
          frozenset((SIM,)), bounds=(0.0, 100.0)),
    Param('imu_accel_bias_walk', 2.5e-05,
          "the accelerometer bias's random walk [m/s^2/sqrt(s)]",
          frozenset((SIM,)), bounds=(0.0, 100.0)),
    Param('imu_orientation', False,
          "the imu's orientation too: its start yaw plus its gyro integrated; else unknown "
          '(orientation_covariance[0] = -1)', frozenset((SIM,))),
    # Simulated base: a fleet in one process (fleet.py).
    Param('robots', [],
          'names of the bases of a fleet, each under its own namespace (robot1/wheel_states); '
          "empty: one base, as the node's own (read at start-up)", frozenset((SIM,)),
          robot_names),
    # Follower (mecanum_follow: the follow package).
    Param('pose_topic', 'odom',
          'pose source: nav_msgs/Odometry or geometry_msgs/PoseStamped (the type read from '
          'the graph; read at start-up)', frozenset((FOLLOW,)), non_empty),
    Param('traction_coefficient', 0.8,
          'mu the floor gives, as the follower believes: the traction bound of its timing '
          '(set at run time: the rest of the path re-timed)',
          frozenset((FOLLOW,)), bounds=(0.01, 10.0)),
    Param('traction_margin', 0.8,
          'share of the traction polygon the timing uses (speed loop overshoot, rolling '
          'resistance)', frozenset((FOLLOW,)), bounds=(0.01, 1.0)),
    Param('goal_tolerance', [0.01, 0.02],
          'at the end the last pose is held until within this [position m, yaw rad]',
          frozenset((FOLLOW,)), goal_tolerance_pair),
    Param('pose_timeout', 0.5,
          'no pose for this long [s]: failed (pose_timeout), the base stopped',
          frozenset((FOLLOW,)), bounds=(0.001, 3600.0)),
    Param('position_gain', 4.0,
          'feedback on the position error [1/s] (v = v_ref + gain * error)',
          frozenset((FOLLOW,)), bounds=(0.0, 100.0)),
    Param('yaw_gain', 4.0, 'feedback on the yaw error [1/s]', frozenset((FOLLOW,)),
          bounds=(0.0, 100.0)),
    Param('reference_smoothing', 0.4,
          "the reference is the path's pose at the timing averaged over this window [s] "
          'twice, centred: its steps of acceleration become S-ramps the speed loops follow '
          '(a corner stopped at is rested at for twice this); 0 is off',
          frozenset((FOLLOW,)), bounds=(0.0, 10.0)),
    Param('command_latency', 0.01,
          'how long a command takes to move the wheels [s]: the pose is predicted with its '
          'twist to then, and compared with the reference of then', frozenset((FOLLOW,)),
          bounds=(0.0, 1.0)),
    Param('path_resolution', 0.01,
          'longest interval of the timing [m of (x, y, (a + b) yaw)]; poses closer than it '
          'are a curve, a vertex next to a longer segment a corner', frozenset((FOLLOW,)),
          bounds=(0.0005, 1.0)),
    Param('max_cross_track_error', 0.1,
          'the pose source further from the path than this [m]: failed, the base stopped '
          '(WARN beyond half of it)', frozenset((FOLLOW,)), bounds=(0.001, 100.0)),
    Param('progress_timeout', 5.0,
          'no progress along the path (or, holding, not at the goal) for this long [s]: '
          'failed, the base stopped', frozenset((FOLLOW,)), bounds=(0.01, 3600.0)),
    Param('corner_tolerance', 0.0,
          'how far from its vertex a corner may be blended [m]; 0: through the vertex, at '
          'rest there', frozenset((FOLLOW,)), bounds=(0.0, 10.0)),
    Param('adapt_traction', True,
          "take the lower of traction_coefficient and the driver's estimate on `traction`, "
          'the rest of the path re-timed when it drops (a better floor trusted over 5 s)',
          frozenset((FOLLOW,))),
)

BY_NAME = {p.name: p for p in SCHEMA}


def for_node(role):
    """List the parameters a node of this role declares, in schema order."""
    return [p for p in SCHEMA if role in p.nodes]


def validate(values):
    """Check a {name: value} dict against the schema. Returns {name: reason} of refusals."""
    refused = {}
    for name, value in values.items():
        param = BY_NAME.get(name)
        if param is None:
            continue
        reason = param.validate(value)
        if reason is not None:
            refused[name] = reason
    return refused
