# mecanum_base parameters: one file for every node, driver, sim and follower (--params-file).
# Wheel order everywhere: front-right, front-left, rear-left, rear-right. Units SI.
/**:
  ros__parameters:
    # geometry (every node)
    wheel_radius: 0.05  # wheel radius r [m]
    half_track_width: 0.2  # a: half the track width, lateral distance wheel contact to centre [m]
    half_wheelbase: 0.15  # b: half the wheelbase, longitudinal distance wheel contact to centre [m]
    wheel_joint_names: [front_right_wheel_joint, front_left_wheel_joint, rear_left_wheel_joint, rear_right_wheel_joint]  # joint names in wheel order: front-right, front-left, rear-left, rear-right
    # mecanum_driver
    cmd_vel_timeout: 0.5  # no cmd_vel for this long [s] and the wheels are commanded to zero; 0 disables
    command_rate: 50.0  # rate of the steady wheel_commands stream (follower: of cmd_vel) [Hz]
    max_wheel_speed: 30.0  # largest wheel speed commanded [rad/s]; a faster command is scaled down as a whole
    linear.x.max_velocity: 0.0  # body limit on |vx| [m/s]; 0 is off
    linear.y.max_velocity: 0.0  # body limit on |vy| [m/s]; 0 is off
    angular.z.max_velocity: 0.0  # body limit on |wz| [rad/s]; 0 is off
    linear.x.max_acceleration: 0.0  # body limit on |dvx/dt| [m/s^2]; 0 is off
    linear.y.max_acceleration: 0.0  # body limit on |dvy/dt| [m/s^2]; 0 is off
    angular.z.max_acceleration: 0.0  # body limit on |dwz/dt| [rad/s^2]; 0 is off
    feedback_timeout: 0.5  # a wheel_states interval longer than this [s] is a gap: integrated as one arc from positions, not from speeds only
    open_loop: false  # integrate odometry from the commanded twist instead of wheel_states
    publish_tf: true  # publish odom -> base_link on /tf (when tf2_msgs is installed)
    odom_frame_id: odom  # frame of the odometry (and of the sim's ground_truth)
    base_frame_id: base_link  # child frame of the odometry (and of ground_truth)
    tf_frame_prefix: ''  # frame namespace put before odom_frame_id and base_frame_id (robot1 -> robot1/odom); empty: none
    pose_covariance_diagonal: [0.001, 0.001, 1000000.0, 1000000.0, 1000000.0, 0.01]  # diagonal of the odometry pose covariance (x, y, z, roll, pitch, yaw)
    twist_covariance_diagonal: [0.001, 0.001, 1000000.0, 1000000.0, 1000000.0, 0.01]  # diagonal of the odometry twist covariance (x, y, z, roll, pitch, yaw)
    wheel_position_wrap: 0.0  # wheel_states positions count modulo this [rad] (2 pi for an absolute angle encoder): increments taken modulo it; 0 is off
    use_stamped_cmd_vel: false  # cmd_vel is geometry_msgs/TwistStamped instead of Twist (read at start-up)
    wheel_radius_scale: [1.0, 1.0, 1.0, 1.0]  # effective radius of each wheel relative to wheel_radius, in wheel order
    lateral_scale: 1.0  # sideways travel relative to the nominal kinematics (roller slip makes it < 1)
    rotation_scale: 1.0  # rotation relative to the nominal kinematics (an effective a + b of k / this)
    imu_topic: ''  # a sensor_msgs/Imu of the base (imu_pose on it) to see slip with, the traction estimated; empty: none, the wheels alone (read at start-up)
    # mecanum_sim (mass, inertia_z and center_of_mass also the driver's traction estimate and the follower's)
    mass: 10.0  # m: mass of the robot [kg]
    inertia_z: 0.35  # Iz: moment of inertia of the body about z [kg m^2]
    wheel_inertia: 0.001  # Iw: inertia of one wheel about its axle [kg m^2]
    viscous_friction: 0.01  # D_M = d I: viscous friction at each wheel [N m s/rad]
    max_wheel_torque: 2.0  # ESC torque limit at each wheel [N m]
    esc_kp: 0.1  # ESC speed loop proportional gain [N m s/rad]
    esc_ki: 1.0  # ESC speed loop integral gain [N m/rad]
    physics_rate: 1000.0  # model and ESC update rate [Hz]
    feedback_rate: 100.0  # wheel_states and ground_truth rate [Hz]
    command_timeout: 0.5  # ESC failsafe: no wheel_commands for this long [s] and the setpoints go to zero; 0 disables
    publish_clock: false  # own the time: publish /clock (read at start-up)
    real_time_factor: 1.0  # simulated seconds per wall second with publish_clock; 0 runs as fast as it can
    encoder_ticks_per_rev: 0  # quantize wheel positions to this resolution; 0 is off
    feedback_noise_std: 0.0  # std of Gaussian noise on wheel velocity feedback [rad/s]
    noise_seed: 0  # seed of the feedback noise and of the IMU's (a stream each)
    dynamics_model: paper  # paper: eq. 12-17 as written; rigid_body: the bodies under the no-slip constraint with the centripetal terms; roller_contact: per-wheel roller friction, slip
    friction_coefficient: 0.8  # mu: roller-floor friction along each roller axis, at most mu N per wheel (roller_contact)
    floor_patches: []  # rectangles of another mu in the world (odom) frame, [x0, y0, x1, y1, mu, ...]: each wheel takes the mu under it, else friction_coefficient (roller_contact)
    rolling_resistance: 0.01  # rolling resistance across each roller, as a fraction of its normal load (rigid_body, roller_contact)
    center_of_mass: [0.0, 0.0, 0.1]  # centre of mass [x, y in base_link, z height above the floor] [m] (rigid_body, roller_contact; the follower's and the driver's traction)
    actual_wheel_radius_scale: [1.0, 1.0, 1.0, 1.0]  # true radius of each wheel over wheel_radius, wheel order; seen by the sim only
    actual_roller_angle: [45.0]  # the rollers' effective angle at the floor, degrees from the wheel's axle, one for all wheels or four (wheel order); seen by the sim only (rigid_body, roller_contact)
    initial_pose: [0.0, 0.0, 0.0]  # where the base starts on the floor [x, y, yaw] (read at start-up)
    # The simulated IMU (topic imu, frame imu_link); defaults: TDK ICM-42688-P (docs/simulation.md)
    imu_rate: 200.0  # readings per second [Hz], a whole number of physics steps each; 0 is off
    imu_pose: [0.0, 0.0, 0.0, 0.0]  # imu_link in base_link: [x, y, z, yaw] [m, rad] (the sim's IMU; the driver's imu_topic)
    imu_gyro_noise: 4.887e-05  # gyroscope white noise density [rad/s/sqrt(Hz)]
    imu_gyro_bias: 0.008727  # std of the gyroscope's turn-on bias, per axis [rad/s]
    imu_gyro_bias_walk: 1.5e-06  # gyroscope bias random walk [rad/s/sqrt(s)]
    imu_accel_noise: 0.0006865  # accelerometer white noise density [m/s^2/sqrt(Hz)]
    imu_accel_bias: 0.1961  # std of the accelerometer's turn-on bias, per axis [m/s^2]
    imu_accel_bias_walk: 2.5e-05  # accelerometer bias random walk [m/s^2/sqrt(s)]
    imu_orientation: false  # also the orientation (start yaw + gyro integrated); else unknown
    # A fleet: names of bases, each under its own namespace; per-robot values as <name>.<parameter>
    robots: []  # empty: one base, as the node's own (read at start-up)
    # mecanum_follow (also: the geometry, command_rate, max_wheel_speed, the body limits, use_stamped_cmd_vel, mass, inertia_z, center_of_mass)
    pose_topic: odom  # pose source: nav_msgs/Odometry or geometry_msgs/PoseStamped (the type read from the graph; read at start-up)
    traction_coefficient: 0.8  # mu the floor gives, as the follower believes: the traction bound of its timing (set at run time: the rest of the path re-timed)
    traction_margin: 0.8  # share of the traction polygon the timing uses (speed loop overshoot, rolling resistance)
    goal_tolerance: [0.01, 0.02]  # at the end the last pose is held until within this [position m, yaw rad]
    pose_timeout: 0.5  # no pose for this long [s]: failed (pose_timeout), the base stopped
    position_gain: 4.0  # feedback on the position error [1/s] (v = v_ref + gain * error)
    yaw_gain: 4.0  # feedback on the yaw error [1/s]
    reference_smoothing: 0.4  # the reference is the path's pose at the timing averaged over this window [s] twice, centred: its steps of acceleration become S-ramps the speed loops follow (a corner stopped at is rested at for twice this); 0 is off
    command_latency: 0.01  # how long a command takes to move the wheels [s]: the pose is predicted with its twist to then, and compared with the reference of then
    path_resolution: 0.01  # longest interval of the timing [m of (x, y, (a + b) yaw)]; poses closer than it are a curve, a vertex next to a longer segment a corner
    max_cross_track_error: 0.1  # the pose source further from the path than this [m]: failed, the base stopped (WARN beyond half of it)
    progress_timeout: 5.0  # no progress along the path (or, holding, not at the goal) for this long [s]: failed, the base stopped
    corner_tolerance: 0.0  # how far from its vertex a corner may be blended [m]; 0: through the vertex, at rest there
    adapt_traction: true  # take the lower of traction_coefficient and the driver's estimate on `traction`, the rest of the path re-timed when it drops (a better floor trusted over 5 s)
