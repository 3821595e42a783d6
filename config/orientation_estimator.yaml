# Parameters of orientation_estimator: the node, `replay` and the Python API read this file.
# ROS params-file form; `/**` applies to the node whatever its name or namespace.
#
# Frames and conventions (REP-103, REP-105, REP-145):
# * The estimate is the orientation of the IMU frame (the frame_id of the incoming Imu messages)
#   in a world frame that is ENU (x east, y north, z up) by default, or NED / NWU with
#   world_frame: ned | nwu. Heading is relative to magnetic north with the magnetometer (9D),
#   to true north with declination set; without it (use_mag: false, 6D) heading starts at 0
#   and drifts, and its variance grows accordingly.
# * imu_filter_madgwick's keys are accepted (README: "A drop-in for imu_filter_madgwick");
#   unknown keys stop start-up when addressed to this node by name, and are warned about and
#   ignored under a wildcard section such as /** (a bringup file shared by several nodes).
# * Quaternions in messages are (x, y, z, w); the accelerometer reads +9.81 m/s² up at rest.
# * The published orientation covariance is that of the attitude error about the world x, y, z
#   axes (rad²); orientation_covariance[0] = -1 until the filter has aligned.
# * Odometry: header.frame_id = fixed_frame, child_frame_id = child_frame (or the IMU frame).
#   Only model: rigid_body estimates position (relative to the start, in fixed_frame) and
#   linear velocity (in child_frame, as REP-105 twists are), with covariances from the filter;
#   the other models publish them as 0 with a variance of 1e6.
# * model (read-only): orientation (q, gyro bias; the gyroscope as input; the default),
#   orientation_rate (q, body rate, gyro bias; the gyroscope as a measurement), rigid_body
#   (the slides' 22 states: p, v, a, q, rate, acc and gyro biases; stand-still updates).
# * Magnetic field in tesla (sensor_msgs/MagneticField); µT input is refused with a warning.
#
# Every key: meaning, unit, default, range. Keys marked [read-only] are structural: set them
# at start-up; the others can be set live with `ros2 param set` (validated together). Those
# marked [at reset] are read only when the filter (re-)aligns: a live change waits for the next
# reset (the node's ~/reset service) or re-alignment, and the node says so.
# This file is generated from orientation_estimator/ros/schema.py (SCHEMA):
#   python -m orientation_estimator.ros.params > config/orientation_estimator.yaml

/**:
  ros__parameters:
    # estimator model: orientation (q, gyro bias; the gyroscope as input), orientation_rate (q, body rate, gyro bias; the gyroscope as a measurement) or rigid_body (p, v, a, q, rate, acc and gyro biases; stand-still updates) [read-only]
    #   default orientation, one of orientation | orientation_rate | rigid_body
    model: orientation
    # axes of the published orientation: enu (REP-103), ned or nwu (imu_filter_madgwick's choices) [read-only]
    #   default enu, one of enu | ned | nwu
    world_frame: enu
    # magnetic declination, rad, east positive: with it the published heading is relative to true north (as imu_filter_madgwick) [read-only]
    #   default 0.0, range [-3.14159, 3.14159]
    declination: 0.0
    # rotation about the world z axis added to the published orientation, rad (as imu_filter_madgwick: heading + yaw_offset - declination) [read-only]
    #   default 0.0, range [-3.14159, 3.14159]
    yaw_offset: 0.0
    # frame_id of the odometry header and the TF parent [read-only]
    #   default odom
    fixed_frame: odom
    # child_frame_id of the odometry; empty = the IMU message frame_id [read-only]
    #   default ''
    child_frame: ''
    # IMU messages in another frame_id are dropped with a warning; empty = the first seen [read-only]
    #   default ''
    expected_frame_id: ''
    # magnetometer messages in another frame_id are dropped with a warning (no rotation is applied: its axes must be the IMU ones); empty = the IMU frame [read-only]
    #   default ''
    mag_frame_id: ''
    # input sensor_msgs/Imu topic [read-only]
    #   default imu/data_raw
    imu_topic: imu/data_raw
    # input sensor_msgs/MagneticField topic (tesla) [read-only]
    #   default imu/mag
    mag_topic: imu/mag
    # output sensor_msgs/Imu topic [read-only]
    #   default imu/data
    output_imu_topic: imu/data
    # output nav_msgs/Odometry topic [read-only]
    #   default odometry/imu
    odometry_topic: odometry/imu
    # replay only: ground-truth orientation topic for the metrics [read-only]
    #   default /ground_truth/orientation
    ground_truth_topic: /ground_truth/orientation
    # broadcast fixed_frame → child_frame on /tf once aligned (tf2_msgs/TFMessage) [read-only]
    #   default true
    publish_tf: true
    # broadcast child_frame → fixed_frame instead (the inverse), for a tree where the IMU frame already has a parent (as imu_filter_madgwick) [read-only]
    #   default false
    reverse_tf: false
    # period of /diagnostics, s [read-only]
    #   default 1.0, range [0.05, 60]
    diagnostics_period: 1.0
    # rclpy executor of the node's process: events (rclpy.experimental.EventsExecutor, about half the CPU) or single (SingleThreadedExecutor, if the experimental one misbehaves) [read-only]
    #   default events, one of events | single
    executor: events
    # hardware_id of the diagnostics; empty = expected_frame_id, else the IMU frame_id (the IMU topic until the first message) [read-only]
    #   default ''
    hardware_id: ''
    # IMU rate the diagnostics expect, Hz (WARN below half of it); 0 = learn it from the header stamps [read-only]
    #   default 0.0, range [0, 100000]
    expected_imu_rate: 0.0
    # 9D: without magnetometer messages for this long, warn that heading cannot align (use_mag: false for a 6-axis IMU), s [read-only]
    #   default 5.0, range [0.1, 3600]
    mag_timeout: 5.0
    # fuse the magnetometer (9D); false = 6D, heading drifts [read-only]
    #   default true
    use_mag: true
    # gyroscope white noise, rad/s/√Hz
    #   default 0.004, range [1e-06, 1]
    #   why: ~35x the sensor's white noise (calibrate --allan on the 17 BROAD rests: 1.1e-4
    #   rad/s/√Hz, median of 51 axes) on purpose: in motion it also carries what the ZOH step
    #   leaves out that is not proportional to the rate. 1e-3 and 2e-3 gave 6D 2.158° and 2.167°
    #   (2.193° with 0.004) but 84.7 % and 87.9 % of BROAD tilt errors inside 2σ (target 90-97 %);
    #   bench/accuracy.py --cv (×0.5, ×2) does not choose a change
    gyro_noise_density: 0.004
    # gyroscope bias drift, rad/s²/√Hz
    #   default 1.4e-05, range [1e-09, 0.1]
    #   why: from the Allan bias instability (8.1e-5 rad/s, median of the BROAD rests): the walk
    #   reaches it in about 30 s (1.4e-5·√30 = 7.7e-5 rad/s)
    gyro_bias_random_walk: 1.4e-05
    # prior std of each gyro-bias axis, rad/s [at reset]
    #   default 0.01, range [1e-06, 1]
    gyro_bias_init_std: 0.01
    # gyro noise proportional to the rate (scale-factor, misalignment errors), √s
    #   default 0.0012, range [0, 1]
    #   why: the unmodelled scale-factor and misalignment errors as white noise proportional to the
    #   rate (0.12 % of the rate over 1 s). 0.0006 is more accurate on BROAD (9D 1.654°, 6D 2.150°)
    #   but its 2σ covers 86 % of the tilt errors; 0.0009 with acc_noise_density 0.15 (9D 1.660°,
    #   6D 2.180°, 92 %; the pair 6 of 9 cross-validation folds chose, out of fold 1.765° / 2.170°
    #   against 1.886° / 2.193°) costs the simulator (6D 0.27° → 0.31° on the clean classes) and
    #   fails test_ekf / test_body_iron bounds: not shipped. Its size is BROAD's gyroscope's: its
    #   common scale reads +0.115 % slow against the reference (per trial, spread 0.124 %:
    #   bench/gyro_calibration.py); with a gyro_matrix from calibrate --reference the error it
    #   stands for is smaller (not re-tuned for that)
    gyro_scale_noise: 0.0012
    # heading process noise proportional to the rate (world-vertical axis only), √s; 0 = off
    #   default 0.002, range [0, 1]
    #   why: the errors that come with motion reach heading and tilt alike, but gravity holds the
    #   tilt at every sample; a clean field then corrects the heading in motion at once. The value
    #   is the best of an in-sample grid: BROAD 9D 1.555° without, 1.508° / 1.460° / 1.496° at
    #   0.001 / 0.002 / 0.004 (a constant heading noise, two values tried: 1.519° / 1.506°); out of
    #   fold 1.490° (kept in every fold); 6D and the tilt coverage unchanged. Only its order has a
    #   physical reading (6D drift in motion 0.01-0.18°/s, RMS rate 3.7 rad/s, 20 s of
    #   mag_gate_timeout: 0.0002-0.004), and that drift does not track the rate across trials. In
    #   simulation the gyro-error class gains 0.01°, the appearing magnet loses 0.05°
    heading_scale_noise: 0.002
    # accelerometer noise incl. unmodelled linear acceleration, m/s²/√Hz
    #   default 0.12, range [0.0001, 100]
    #   why: the sensor's white noise is 0.003 m/s²/√Hz (Allan, BROAD rests); the rest is the
    #   unmodelled linear acceleration of hand-held motion, which also sets the published tilt
    #   covariance (92 % of BROAD tilt errors inside 2σ; 0.18: 96 %). See gyro_scale_noise for the
    #   pair not shipped
    acc_noise_density: 0.12
    # skip the tilt update when ||acc| - gravity| exceeds this, m/s² (not rigid_body, which models the acceleration)
    #   default 100.0, range [0.01, 1000]
    acc_norm_tolerance: 100.0
    # innovation gate of the accelerometer update: χ²(2) on the tilt, χ²(3) on rigid_body's specific force; 0 = off. The tilt's NIS is that of the low-passed innovation against the per-sample noise (about 1e-3), so with acc_lowpass_tau > 0 it gates nothing: it acts with acc_lowpass_tau 0 and in rigid_body
    #   default 0.0, range [0, 1e+06]
    acc_gate_chi2: 0.0
    # time constant of the 2nd-order low-pass on the world-frame tilt signal, s; 0 = off
    #   default 0.5, range [0, 30]
    acc_lowpass_tau: 0.5
    # local gravity magnitude, m/s²
    #   default 9.80665, range [1, 20]
    gravity: 9.80665
    # magnetometer noise incl. small disturbances, T/√Hz
    #   default 2.0e-06, range [1e-10, 0.001]
    mag_noise_density: 2.0e-06
    # skip the heading update when ||mag|/reference - 1| exceeds this (fraction)
    #   default 0.08, range [0.001, 10]
    mag_norm_tolerance: 0.08
    # skip the heading update when the dip differs from the reference by more, rad
    #   default 0.08726646259971647, range [0.001, 3.14159]
    mag_dip_tolerance: 0.08726646259971647
    # largest heading innovation fused (or 3σ of the heading if larger), rad; 0 = off
    #   default 0.17453292519943295, range [0, 3.14159]
    #   why: chosen by bench/accuracy.py --cv (issue 15, fifth session, once repeated magnetometer
    #   readings were skipped): 10° instead of 20° in 8 of 9 folds and on all 17 trials, in-sample
    #   9D 1.464° → 1.423°, out of fold 1.490°. On BROAD the gain is on the attached magnets (34:
    #   1.27° → 1.02°, 36: 2.04° → 1.54°; the fold that leaves them out does not choose it), 21 and
    #   26 lose 0.03°; in simulation (bench/robustness.py) the same physics on other classes: a
    #   magnet appearing 1.33° → 0.50°, attached throughout 10.75° → 10.55°, a field disturbed
    #   throughout 2.25° → 2.20°, field spikes 0.96° → 0.90°, the rest unchanged (rigid_body loses
    #   on the spikes, 3.09° → 4.44°: a seed whose early spikes enter its reference); on an
    #   uncalibrated magnetometer (±8 % or ±15 % soft iron, with and without the magnet; 3 seeds)
    #   10° and 20° are within 0.5° either way. The gate widens to 3σ of the heading when that is
    #   larger, and opens after mag_gate_timeout
    mag_heading_gate: 0.17453292519943295
    # after this long without a fused heading one sample passes the gate (one sample of gain: the 3σ-of-heading bar of the gate is what lets a drifted heading back), s
    #   default 20.0, range [0, 3600]
    mag_gate_timeout: 20.0
    # time after a norm or dip rejection during which the field is not fused, s
    #   default 0.0, range [0, 600]
    mag_disturbance_hold: 0.0
    # Earth field strength, T (about 2.5e-5 to 6.5e-5); 0 = learn while aligning
    #   default 0.0, range [0, 0.001]
    mag_reference_norm: 0.0
    # magnetic dip (inclination), rad, positive down, in [-π/2, π/2]; exactly -100 = learn while aligning
    #   default -100.0, range [-1.5708, 1.5708] or exactly -100 (learn it)
    mag_reference_dip: -100.0
    # time of magnetometer samples averaged to learn the reference, s [at reset]
    #   default 1.0, range [0.01, 600]
    mag_reference_time: 1.0
    # rest detection: max gyro rate, rad/s
    #   default 0.03490658503988659, range [0.0001, 1]
    rest_gyro_threshold: 0.03490658503988659
    # rest detection: max acc deviation from its low-pass, m/s²
    #   default 0.5, range [0.001, 10]
    rest_acc_threshold: 0.5
    # rest detection: time below thresholds, s
    #   default 1.5, range [0, 60]
    rest_min_duration: 1.5
    # rest detection: low-pass time constant, s
    #   default 0.5, range [0.001, 10]
    rest_filter_tau: 0.5
    # 9D: a rest also needs the magnetometer field direction still (a slow turn under rest_gyro_threshold is not read off as gyro bias; core/magrest.py)
    #   default true
    #   why: the stand-still detector judges gyroscope and accelerometer only, so a steady turn
    #   about the vertical under rest_gyro_threshold (a turntable, a robot turning in place) passed
    #   for a rest and its rate was read off as bias. bench/robustness.py slow_turns (1°/s, 3
    #   seeds): 9D 3.14° → 0.19° (VQF 1.89°); the other classes and BROAD (1.423°) unchanged.
    #   false: for a magnetometer disturbed at rest by the platform itself
    rest_mag_check: true
    # a rest whose mean rate is this far (χ², 3 dof) from the bias estimate, its variance and the read-off noise counted, is a slow turn, not read off (the first rest after alignment always is; core/restbias.py); 0 = off
    #   default 11.3, range [0, 1e+06]
    #   why: in 6D nothing else tells a steady turn under rest_gyro_threshold from a bias jump.
    #   bench/robustness.py slow_turns (1°/s, 3 seeds), 6D: orientation 5.26° → 0.19°,
    #   orientation_rate 0.21°, rigid_body 0.34° (VQF 3.03°); at 21.1 rigid_body let a 1°/s turn
    #   through (χ² 20.5). The largest value at a BROAD rest: 0.31; BROAD and the other simulated
    #   classes unchanged. The read-off noise in it is rest_bias_noise_density, so the value is not
    #   a true χ²: it ends near 0.6°/s of turn
    rest_bias_gate: 11.3
    # gyro noise assumed when reading off the bias at rest, rad/s/√Hz
    #   default 0.004, range [1e-06, 1]
    #   why: ~40x the gyro's white noise, which is the read-off's real noise at detected rests
    #   (1.06e-4 rad/s/√Hz: 0.05 s means about each rest mean on BROAD), on purpose: it keeps the
    #   bias uncertain after a rest, standing in for the change of the effective bias in motion
    #   (scale/misalignment) that has no state; through it the accelerometer corrects the 6D
    #   heading. 1.1e-4: 6D 2.245°; 1e-3: 2.237° (shipped 2.193°); keeping that correction out (a
    #   heading-Schmidt tilt update): 2.240°
    rest_bias_noise_density: 0.004
    # prior std of roll and pitch, rad [at reset]
    #   default 0.5235987755982988, range [0.0001, 3.14159]
    init_tilt_std: 0.5235987755982988
    # prior std of heading, rad [at reset]
    #   default 3.141592653589793, range [0.0001, 6.28319]
    init_heading_std: 3.141592653589793
    # publish once the tilt std is below, rad
    #   default 0.05235987755982989, range [0.0001, 3.14159]
    aligned_tilt_std: 0.05235987755982989
    # 9D: ... and the heading std is below, rad
    #   default 0.17453292519943295, range [0.0001, 6.28319]
    aligned_heading_std: 0.17453292519943295
    # a gap between IMU samples longer than this re-aligns, s
    #   default 0.5, range [0.001, 60]
    max_dt: 0.5
    # orientation_rate, rigid_body: white angular acceleration driving the rate, rad/s²/√Hz
    #   default 30.0, range [0.001, 10000]
    angular_acc_noise_density: 30.0
    # orientation_rate, rigid_body: std of the zero-rate update at rest, rad/s
    #   default 0.002, range [1e-06, 1]
    rest_rate_std: 0.002
    # orientation_rate, rigid_body: stand-still pseudo-measurements (zero rate; rigid_body also zero velocity and acceleration)
    #   default true
    rest_updates: true
    # rigid_body: white jerk driving the linear acceleration, m/s³/√Hz
    #   default 120.0, range [0.0001, 10000]
    jerk_noise_density: 120.0
    # rigid_body: the linear acceleration decays toward 0 with this time constant (Singer model), s; 0 = random walk (the slides)
    #   default 0.05, range [0, 3600]
    acc_time_constant: 0.05
    # rigid_body: with acc_time_constant > 0, the velocity is stationary with this time constant (the motion stays bounded, which keeps the tilt observable without stand-stills), s; 0 = a free velocity, for dead reckoning between stand-stills (config/rigid_body_navigation.yaml)
    #   default 1.0, range [0, 3600]
    velocity_time_constant: 1.0
    # rigid_body: accelerometer bias drift, m/s³/√Hz
    #   default 0.0001, range [1e-09, 1]
    acc_bias_random_walk: 0.0001
    # rigid_body: prior std of each accelerometer-bias axis, m/s² [at reset]
    #   default 0.1, range [1e-06, 10]
    acc_bias_init_std: 0.1
    # rigid_body: std of the zero-velocity update at rest, m/s (and of zero acceleration, m/s²)
    #   default 0.01, range [1e-06, 10]
    rest_velocity_std: 0.01
    # initial gyro bias estimate, rad/s (x, y, z) [at reset]
    #   default [0.0, 0.0, 0.0], range [-1, 1]
    gyro_bias_init: [0.0, 0.0, 0.0]
    # gyroscope scale/misalignment correction, 3×3 row-major (corrected = matrix @ raw; the bias is of the corrected rate)
    #   default [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], range [-10, 10]
    gyro_matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    # accelerometer offset, m/s² (x, y, z)
    #   default [0.0, 0.0, 0.0], range [-20, 20]
    acc_offset: [0.0, 0.0, 0.0]
    # accelerometer scale/misalignment correction, 3×3 row-major
    #   default [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], range [-10, 10]
    acc_matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    # magnetometer hard-iron offset, T (x, y, z)
    #   default [0.0, 0.0, 0.0], range [-0.001, 0.001]
    mag_hard_iron: [0.0, 0.0, 0.0]
    # magnetometer soft-iron correction, 3×3 row-major
    #   default [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], range [-10, 10]
    mag_soft_iron: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    # apply an online hard-iron offset where windowed sphere fits evidence a body-fixed field change (magnet attached to the sensor); needs the reference learnt, so it is inactive when both mag_reference_norm and mag_reference_dip are given (until an online ellipsoid correction is applied, on whose field its samples are then taken)
    #   default true
    mag_hard_iron_online: true
    # online hard iron: length of each sphere-fit window, s
    #   default 10.0, range [1, 600]
    mag_iron_window: 10.0
    # online hard iron: smallest offset applied, T (the distortion of the sensor itself is smaller)
    #   default 3.0e-06, range [1e-07, 0.001]
    mag_iron_min_offset: 3.0e-06
    # apply an online ellipsoid (soft- and hard-iron) correction where the last 60 s of the field fit a body-fixed ellipsoid clearly better than a sphere, the vertical component of the corrected field stays constant and the previous fit predicted the samples after it (an uncalibrated magnetometer; calibrate gives a lasting correction); diagnostics: mag_online_ellipsoid, and mag_online_calibration, the calibration in use as the parameters mag_hard_iron and mag_soft_iron
    #   default true
    mag_soft_iron_online: true
    # time by which a magnetometer sample lags the IMU sample it is fused after (its stamp, for a magnetometer stamped with the IMU): internal filtering, readout; s. The sample is rotated on by the body rate. With mag_delay_online, the value used until the estimate is known (setting it later has no effect then)
    #   default 0.0, range [-0.05, 0.25]
    mag_delay: 0.0
    # estimate mag_delay from the data (field change against body rate, least squares); the estimate is used once its standard error is below 2 ms (diagnostics: mag_delay, mag_delay_estimate, mag_delay_std)
    #   default true
    mag_delay_online: true
