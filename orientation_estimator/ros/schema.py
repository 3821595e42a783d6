"""The parameter table: every parameter's default, unit, range, and where ``tune`` searches it.

:data:`SCHEMA` gives every parameter's default, type, unit, range and whether it is structural
(read-only in the node); :data:`SEARCH_SPACE` beside it gives the range ``tune`` searches for
each tunable, :data:`NOT_SEARCHED` the tunables it leaves alone and why. Validation, params
files and the generated ``config/orientation_estimator.yaml`` are in :mod:`.params`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..core import MAG_DELAY_RANGE, MODELS, EkfParams


@dataclass(frozen=True)
class Param:
    """One parameter: default, unit and meaning, allowed range or choices, structural or not."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False
    learn: float | None = None
    """This exact value (outside ``[low, high]``) means "learn it"; any other must be in range."""


def _p(name: str, default: Any, description: str, low: float | None = None,
       high: float | None = None, choices: tuple[str, ...] | None = None,
       read_only: bool = False, learn: float | None = None) -> Param:
    return Param(name, default, description, low, high, choices, read_only, learn)


_E = EkfParams()
SCHEMA: tuple[Param, ...] = (
    # Structural: frames, topics, model (read-only in the node).
    _p('model', _E.model, 'estimator model: orientation (q, gyro bias; the gyroscope as input), '
       'orientation_rate (q, body rate, gyro bias; the gyroscope as a measurement) or '
       'rigid_body (p, v, a, q, rate, acc and gyro biases; stand-still updates)',
       choices=MODELS, read_only=True),
    _p('world_frame', 'enu', 'axes of the published orientation: enu (REP-103), ned or nwu '
       "(imu_filter_madgwick's choices)", choices=('enu', 'ned', 'nwu'), read_only=True),
    _p('declination', 0.0, 'magnetic declination, rad, east positive: with it the published '
       'heading is relative to true north (as imu_filter_madgwick)', -math.pi, math.pi,
       read_only=True),
    _p('yaw_offset', 0.0, 'rotation about the world z axis added to the published '
       'orientation, rad (as imu_filter_madgwick: heading + yaw_offset - declination)',
       -math.pi, math.pi, read_only=True),
    _p('fixed_frame', 'odom', 'frame_id of the odometry header and the TF parent',
       read_only=True),
    _p('child_frame', '', 'child_frame_id of the odometry; empty = the IMU message frame_id',
       read_only=True),
    _p('expected_frame_id', '',
       'IMU messages in another frame_id are dropped with a warning; empty = the first seen',
       read_only=True),
    _p('mag_frame_id', '', 'magnetometer messages in another frame_id are dropped with a '
       'warning (no rotation is applied: its axes must be the IMU ones); empty = the IMU frame',
       read_only=True),
    _p('imu_topic', 'imu/data_raw', 'input sensor_msgs/Imu topic', read_only=True),
    _p('mag_topic', 'imu/mag', 'input sensor_msgs/MagneticField topic (tesla)', read_only=True),
    _p('output_imu_topic', 'imu/data', 'output sensor_msgs/Imu topic', read_only=True),
    _p('odometry_topic', 'odometry/imu', 'output nav_msgs/Odometry topic', read_only=True),
    _p('ground_truth_topic', '/ground_truth/orientation',
       'replay only: ground-truth orientation topic for the metrics', read_only=True),
    _p('publish_tf', True, 'broadcast fixed_frame → child_frame on /tf once aligned '
       '(tf2_msgs/TFMessage)', read_only=True),
    _p('reverse_tf', False, 'broadcast child_frame → fixed_frame instead (the inverse), for a '
       'tree where the IMU frame already has a parent (as imu_filter_madgwick)',
       read_only=True),
    _p('diagnostics_period', 1.0, 'period of /diagnostics, s', 0.05, 60.0, read_only=True),
    _p('executor', 'events', "rclpy executor of the node's process: events "
       '(rclpy.experimental.EventsExecutor, about half the CPU) or single '
       '(SingleThreadedExecutor, if the experimental one misbehaves)',
       choices=('events', 'single'), read_only=True),
    _p('hardware_id', '', 'hardware_id of the diagnostics; empty = expected_frame_id, else the '
       'IMU frame_id (the IMU topic until the first message)', read_only=True),
    _p('expected_imu_rate', 0.0, 'IMU rate the diagnostics expect, Hz (WARN below half of it); '
       '0 = learn it from the header stamps', 0.0, 1e5, read_only=True),
    _p('mag_timeout', 5.0, '9D: without magnetometer messages for this long, warn that heading '
       'cannot align (use_mag: false for a 6-axis IMU), s', 0.1, 3600.0, read_only=True),
    _p('use_mag', _E.use_mag, 'fuse the magnetometer (9D); false = 6D, heading drifts',
       read_only=True),
    # Tunables (live-settable, validated together).
    _p('gyro_noise_density', _E.gyro_noise_density, 'gyroscope white noise, rad/s/√Hz',
       1e-6, 1.0),
    _p('gyro_bias_random_walk', _E.gyro_bias_random_walk, 'gyroscope bias drift, rad/s²/√Hz',
       1e-9, 1e-1),
    _p('gyro_bias_init_std', _E.gyro_bias_init_std, 'prior std of each gyro-bias axis, rad/s',
       1e-6, 1.0),
    _p('gyro_scale_noise', _E.gyro_scale_noise,
       'gyro noise proportional to the rate (scale-factor, misalignment errors), √s', 0.0, 1.0),
    _p('heading_scale_noise', _E.heading_scale_noise,
       'heading process noise proportional to the rate (world-vertical axis only), √s; 0 = off',
       0.0, 1.0),
    _p('acc_noise_density', _E.acc_noise_density,
       'accelerometer noise incl. unmodelled linear acceleration, m/s²/√Hz', 1e-4, 100.0),
    _p('acc_norm_tolerance', _E.acc_norm_tolerance,
       'skip the tilt update when ||acc| - gravity| exceeds this, m/s² (not rigid_body, '
       'which models the acceleration)', 0.01, 1000.0),
    _p('acc_gate_chi2', _E.acc_gate_chi2, 'innovation gate of the accelerometer update: χ²(2) '
       "on the tilt, χ²(3) on rigid_body's specific force; 0 = off. The tilt's NIS is that of "
       'the low-passed innovation against the per-sample noise (about 1e-3), so with '
       'acc_lowpass_tau > 0 it gates nothing: it acts with acc_lowpass_tau 0 and in rigid_body',
       0.0, 1e6),
    _p('acc_lowpass_tau', _E.acc_lowpass_tau,
       'time constant of the 2nd-order low-pass on the world-frame tilt signal, s; 0 = off',
       0.0, 30.0),
    _p('gravity', _E.gravity, 'local gravity magnitude, m/s²', 1.0, 20.0),
    _p('mag_noise_density', _E.mag_noise_density,
       'magnetometer noise incl. small disturbances, T/√Hz', 1e-10, 1e-3),
    _p('mag_norm_tolerance', _E.mag_norm_tolerance,
       'skip the heading update when ||mag|/reference - 1| exceeds this (fraction)', 1e-3, 10.0),
    _p('mag_dip_tolerance', _E.mag_dip_tolerance,
       'skip the heading update when the dip differs from the reference by more, rad',
       1e-3, math.pi),
    _p('mag_heading_gate', _E.mag_heading_gate,
       'largest heading innovation fused (or 3σ of the heading if larger), rad; 0 = off',
       0.0, math.pi),
    _p('mag_gate_timeout', _E.mag_gate_timeout,
       'after this long without a fused heading one sample passes the gate (one sample of '
       'gain: the 3σ-of-heading bar of the gate is what lets a drifted heading back), s',
       0.0, 3600.0),
    _p('mag_disturbance_hold', _E.mag_disturbance_hold,
       'time after a norm or dip rejection during which the field is not fused, s', 0.0, 600.0),
    _p('mag_reference_norm', _E.mag_reference_norm,
       'Earth field strength, T (about 2.5e-5 to 6.5e-5); 0 = learn while aligning', 0.0, 1e-3),
    _p('mag_reference_dip', -100.0,
       'magnetic dip (inclination), rad, positive down, in [-π/2, π/2]; exactly -100 = learn '
       'while aligning', -math.pi / 2, math.pi / 2, learn=-100.0),
    _p('mag_reference_time', _E.mag_reference_time,
       'time of magnetometer samples averaged to learn the reference, s', 0.01, 600.0),
    _p('rest_gyro_threshold', _E.rest_gyro_threshold, 'rest detection: max gyro rate, rad/s',
       1e-4, 1.0),
    _p('rest_acc_threshold', _E.rest_acc_threshold,
       'rest detection: max acc deviation from its low-pass, m/s²', 1e-3, 10.0),
    _p('rest_min_duration', _E.rest_min_duration, 'rest detection: time below thresholds, s',
       0.0, 60.0),
    _p('rest_filter_tau', _E.rest_filter_tau, 'rest detection: low-pass time constant, s',
       1e-3, 10.0),
    _p('rest_mag_check', _E.rest_mag_check,
       '9D: a rest also needs the magnetometer field direction still (a slow turn under '
       'rest_gyro_threshold is not read off as gyro bias; core/magrest.py)'),
    _p('rest_bias_gate', _E.rest_bias_gate,
       'a rest whose mean rate is this far (χ², 3 dof) from the bias estimate, its variance '
       'and the read-off noise counted, is a slow turn, not read off (the first rest after '
       'alignment always is; core/restbias.py); 0 = off', 0.0, 1e6),
    _p('rest_bias_noise_density', _E.rest_bias_noise_density,
       'gyro noise assumed when reading off the bias at rest, rad/s/√Hz', 1e-6, 1.0),
    _p('init_tilt_std', _E.init_tilt_std, 'prior std of roll and pitch, rad', 1e-4, math.pi),
    _p('init_heading_std', _E.init_heading_std, 'prior std of heading, rad', 1e-4, 2 * math.pi),
    _p('aligned_tilt_std', _E.aligned_tilt_std, 'publish once the tilt std is below, rad',
       1e-4, math.pi),
    _p('aligned_heading_std', _E.aligned_heading_std,
       '9D: ... and the heading std is below, rad', 1e-4, 2 * math.pi),
    _p('max_dt', _E.max_dt, 'a gap between IMU samples longer than this re-aligns, s',
       1e-3, 60.0),
    # orientation_rate and rigid_body only (ignored by the orientation model).
    _p('angular_acc_noise_density', _E.angular_acc_noise_density,
       'orientation_rate, rigid_body: white angular acceleration driving the rate, '
       'rad/s²/√Hz', 1e-3, 1e4),
    _p('rest_rate_std', _E.rest_rate_std,
       'orientation_rate, rigid_body: std of the zero-rate update at rest, rad/s', 1e-6, 1.0),
    _p('rest_updates', _E.rest_updates,
       'orientation_rate, rigid_body: stand-still pseudo-measurements (zero rate; rigid_body '
       'also zero velocity and acceleration)'),
    _p('jerk_noise_density', _E.jerk_noise_density,
       'rigid_body: white jerk driving the linear acceleration, m/s³/√Hz', 1e-4, 1e4),
    _p('acc_time_constant', _E.acc_time_constant,
       'rigid_body: the linear acceleration decays toward 0 with this time constant (Singer '
       'model), s; 0 = random walk (the slides)', 0.0, 3600.0),
    _p('velocity_time_constant', _E.velocity_time_constant,
       'rigid_body: with acc_time_constant > 0, the velocity is stationary with this time '
       'constant (the motion stays bounded, which keeps the tilt observable without '
       'stand-stills), s; 0 = a free velocity, for dead reckoning between stand-stills '
       '(config/rigid_body_navigation.yaml)', 0.0, 3600.0),
    _p('acc_bias_random_walk', _E.acc_bias_random_walk,
       'rigid_body: accelerometer bias drift, m/s³/√Hz', 1e-9, 1.0),
    _p('acc_bias_init_std', _E.acc_bias_init_std,
       'rigid_body: prior std of each accelerometer-bias axis, m/s²', 1e-6, 10.0),
    _p('rest_velocity_std', _E.rest_velocity_std,
       'rigid_body: std of the zero-velocity update at rest, m/s (and of zero acceleration, '
       'm/s²)', 1e-6, 10.0),
    # Calibration (written by `calibrate`): corrected = matrix @ (raw - offset), row-major.
    _p('gyro_bias_init', list(_E.gyro_bias_init), 'initial gyro bias estimate, rad/s (x, y, z)',
       -1.0, 1.0),
    _p('gyro_matrix', list(_E.gyro_matrix),
       'gyroscope scale/misalignment correction, 3×3 row-major (corrected = matrix @ raw; the '
       'bias is of the corrected rate)', -10.0, 10.0),
    _p('acc_offset', list(_E.acc_offset), 'accelerometer offset, m/s² (x, y, z)', -20.0, 20.0),
    _p('acc_matrix', list(_E.acc_matrix),
       'accelerometer scale/misalignment correction, 3×3 row-major', -10.0, 10.0),
    _p('mag_hard_iron', list(_E.mag_hard_iron), 'magnetometer hard-iron offset, T (x, y, z)',
       -1e-3, 1e-3),
    _p('mag_soft_iron', list(_E.mag_soft_iron),
       'magnetometer soft-iron correction, 3×3 row-major', -10.0, 10.0),
    # issue 15: the online hard iron (core/iron.py BodyIronTest).
    _p('mag_hard_iron_online', _E.mag_hard_iron_online,
       'apply an online hard-iron offset where windowed sphere fits evidence a body-fixed '
       'field change (magnet attached to the sensor); needs the reference learnt, so it is '
       'inactive when both mag_reference_norm and mag_reference_dip are given (until an '
       'online ellipsoid correction is applied, on whose field its samples are then taken)'),
    _p('mag_iron_window', _E.mag_iron_window,
       'online hard iron: length of each sphere-fit window, s', 1.0, 600.0),
    _p('mag_iron_min_offset', _E.mag_iron_min_offset,
       'online hard iron: smallest offset applied, T (the distortion of the sensor itself is '
       'smaller)', 1e-7, 1e-3),
    # issue 15: the online soft iron (core/soft_iron.py BodyEllipsoidTest).
    _p('mag_soft_iron_online', _E.mag_soft_iron_online,
       'apply an online ellipsoid (soft- and hard-iron) correction where the last 60 s of '
       'the field fit a body-fixed ellipsoid clearly better than a sphere, the vertical '
       'component of the corrected field stays constant and the previous fit predicted the '
       'samples after it (an uncalibrated magnetometer; calibrate gives a lasting correction); '
       'diagnostics: mag_online_ellipsoid, and mag_online_calibration, the calibration in use '
       'as the parameters mag_hard_iron and mag_soft_iron'),
    # The magnetometer's delay (core/magdelay.py learn_delay, rotate_on).
    _p('mag_delay', _E.mag_delay,
       'time by which a magnetometer sample lags the IMU sample it is fused after (its stamp, '
       'for a magnetometer stamped with the IMU): internal filtering, readout; s. The sample '
       'is rotated on by the body rate. With mag_delay_online, the value used until the '
       'estimate is known (setting it later has no effect then)', *MAG_DELAY_RANGE),
    _p('mag_delay_online', _E.mag_delay_online,
       'estimate mag_delay from the data (field change against body rate, least squares); the '
       'estimate is used once its standard error is below 2 ms (diagnostics: mag_delay, '
       'mag_delay_estimate, mag_delay_std)'),
)
BY_NAME = {p.name: p for p in SCHEMA}
EKF_FIELDS = {f.name for f in dataclasses.fields(EkfParams)}


@dataclass(frozen=True)
class SearchRange:
    """Where ``tune`` searches one tunable: ``[low, high]`` (log-uniform if ``log``) or choices.

    ``models`` are the models that read it; ``needs_mag`` marks magnetometer settings (9D).
    """

    low: float = 0.0
    high: float = 0.0
    log: bool = False
    models: tuple[str, ...] = MODELS
    needs_mag: bool = False
    choices: tuple[Any, ...] | None = None


_RATE_RB = ('orientation_rate', 'rigid_body')
_RB = ('rigid_body',)
_TILT = ('orientation', 'orientation_rate')    # the tilt path rigid_body replaces
SEARCH_SPACE: dict[str, SearchRange] = {
    'gyro_noise_density': SearchRange(1e-4, 1e-1, True),
    'gyro_bias_random_walk': SearchRange(1e-7, 1e-2, True),
    'gyro_bias_init_std': SearchRange(1e-4, 1e-1, True),
    'gyro_scale_noise': SearchRange(0.0, 0.05),
    'heading_scale_noise': SearchRange(0.0, 0.05),
    'acc_noise_density': SearchRange(1e-3, 10.0, True),
    'acc_norm_tolerance': SearchRange(0.5, 1000.0, True, _TILT),
    'acc_gate_chi2': SearchRange(0.0, 50.0),
    'acc_lowpass_tau': SearchRange(0.0, 5.0, models=_TILT),
    'gravity': SearchRange(9.76, 9.84),
    'mag_noise_density': SearchRange(1e-8, 1e-4, True, needs_mag=True),
    'mag_norm_tolerance': SearchRange(0.01, 1.0, True, needs_mag=True),
    'mag_dip_tolerance': SearchRange(0.01, 1.0, True, needs_mag=True),
    'mag_heading_gate': SearchRange(0.0, math.pi, needs_mag=True),
    'mag_gate_timeout': SearchRange(0.0, 60.0, needs_mag=True),
    'mag_disturbance_hold': SearchRange(0.0, 10.0, needs_mag=True),
    'mag_reference_time': SearchRange(0.1, 10.0, True, needs_mag=True),
    'mag_iron_window': SearchRange(2.0, 60.0, True, needs_mag=True),
    'mag_iron_min_offset': SearchRange(1e-6, 2e-5, True, needs_mag=True),
    'rest_gyro_threshold': SearchRange(1e-3, 0.2, True),
    'rest_acc_threshold': SearchRange(0.01, 2.0, True),
    'rest_min_duration': SearchRange(0.0, 5.0),
    'rest_filter_tau': SearchRange(0.01, 2.0, True),
    # the orientation model's bias read-off (the rate models read rest_rate_std)
    'rest_bias_noise_density': SearchRange(1e-4, 1e-1, True, ('orientation',)),
    'init_tilt_std': SearchRange(0.01, 1.0, True),
    'init_heading_std': SearchRange(0.01, math.pi, True),
    'angular_acc_noise_density': SearchRange(0.1, 1000.0, True, _RATE_RB),
    'rest_rate_std': SearchRange(1e-4, 0.1, True, _RATE_RB),
    'rest_updates': SearchRange(models=_RATE_RB, choices=(True, False)),
    'jerk_noise_density': SearchRange(0.1, 1000.0, True, _RB),
    'acc_time_constant': SearchRange(0.01, 10.0, True, _RB),
    # log from 0.01 s (handheld preset 0.0625) to 1000 s, a velocity nearly free over any bag:
    # 0 (off, the navigation preset) is the limit of the top end, not of the bottom.
    'velocity_time_constant': SearchRange(0.01, 1000.0, True, _RB),
    'acc_bias_random_walk': SearchRange(1e-6, 1e-2, True, _RB),
    'acc_bias_init_std': SearchRange(1e-3, 1.0, True, _RB),
    'rest_velocity_std': SearchRange(1e-4, 0.1, True, _RB),
}
"""The search space of ``tune``: every tunable except those in :data:`NOT_SEARCHED`."""

READ_BY: dict[str, tuple[str, ...]] = {
    k: r.models for k, r in SEARCH_SPACE.items() if r.models != MODELS}
"""Tunables only some models read, and which; every other tunable is read by every model (both
checked for every tunable by running each model with it changed: ``test_params``). The node
notes a live change the running model ignores."""

NOT_SEARCHED: dict[str, str] = {
    'mag_reference_norm': 'a property of the site, learned while aligning',
    'mag_reference_dip': 'a property of the site, learned while aligning',
    'aligned_tilt_std': 'decides which samples are published, hence scored',
    'aligned_heading_std': 'decides which samples are published, hence scored',
    'max_dt': 'gap handling of the driver, not accuracy',
    'gyro_bias_init': 'calibration (calibrate)', 'gyro_matrix': 'calibration (calibrate)',
    'acc_offset': 'calibration (calibrate)',
    'acc_matrix': 'calibration (calibrate)', 'mag_hard_iron': 'calibration (calibrate)',
    'mag_soft_iron': 'calibration (calibrate)', 'mag_hard_iron_online': 'calibration',
    'mag_soft_iron_online': 'calibration',
    'mag_delay': 'a property of the sensor, estimated online (mag_delay_online)',
    'mag_delay_online': 'a sensor property learnt from the data, not a tuning choice',
    'rest_mag_check': 'a physical check (a rest does not turn the field), not a tuning choice',
    'rest_bias_gate': 'a consistency gate (χ² at 1 %), not a tuning choice',
}
"""Tunables ``tune`` leaves alone, and why."""

WHY: dict[str, str] = {
    'rest_bias_gate':
        'in 6D nothing else tells a steady turn under rest_gyro_threshold from a bias jump. '
        'bench/robustness.py slow_turns (1°/s, 3 seeds), 6D: orientation 5.26° → 0.19°, '
        'orientation_rate 0.21°, rigid_body 0.34° (VQF 3.03°); at 21.1 rigid_body let a 1°/s '
        'turn through (χ² 20.5). The largest value at a BROAD rest: 0.31; BROAD and the other '
        'simulated classes unchanged. The read-off noise in it is rest_bias_noise_density, so '
        'the value is not a true χ²: it ends near 0.6°/s of turn',
    'rest_mag_check':
        'the stand-still detector judges gyroscope and accelerometer only, so a steady turn '
        'about the vertical under rest_gyro_threshold (a turntable, a robot turning in place) '
        'passed for a rest and its rate was read off as bias. bench/robustness.py slow_turns '
        '(1°/s, 3 seeds): 9D 3.14° → 0.19° (VQF 1.89°); the other classes and BROAD (1.423°) '
        'unchanged. false: for a magnetometer disturbed at rest by the platform itself',
    'gyro_noise_density':
        "~35x the sensor's white noise (calibrate --allan on the 17 BROAD rests: 1.1e-4 "
        'rad/s/√Hz, median of 51 axes) on purpose: in motion it also carries what the ZOH step '
        'leaves out that is not proportional to the rate. 1e-3 and 2e-3 gave 6D 2.158° and '
        '2.167° (2.193° with 0.004) but 84.7 % and 87.9 % of BROAD tilt errors inside 2σ (target '
        '90-97 %); bench/accuracy.py --cv (×0.5, ×2) does not choose a change',
    'gyro_bias_random_walk':
        'from the Allan bias instability (8.1e-5 rad/s, median of the BROAD rests): the walk '
        'reaches it in about 30 s (1.4e-5·√30 = 7.7e-5 rad/s)',
    'gyro_scale_noise':
        'the unmodelled scale-factor and misalignment errors as white noise proportional to '
        'the rate (0.12 % of the rate over 1 s). 0.0006 is more accurate on BROAD (9D 1.654°, '
        '6D 2.150°) but its 2σ covers 86 % of the tilt errors; 0.0009 with acc_noise_density '
        '0.15 (9D 1.660°, 6D 2.180°, 92 %; the pair 6 of 9 cross-validation folds chose, out '
        'of fold 1.765° / 2.170° against 1.886° / 2.193°) costs the simulator (6D 0.27° → '
        '0.31° on the clean classes) and fails test_ekf / test_body_iron bounds: not shipped. '
        "Its size is BROAD's gyroscope's: its common scale reads +0.115 % slow against the "
        'reference (per trial, spread 0.124 %: bench/gyro_calibration.py); with a gyro_matrix '
        'from calibrate --reference the error it stands for is smaller (not re-tuned for that)',
    'heading_scale_noise':
        'the errors that come with motion reach heading and tilt alike, but gravity holds the '
        'tilt at every sample; a clean field then corrects the heading in motion at once. The '
        'value is the best of an in-sample grid: BROAD 9D 1.555° without, 1.508° / 1.460° / '
        '1.496° at 0.001 / 0.002 / 0.004 (a constant heading noise, two values tried: 1.519° / '
        '1.506°); out of fold 1.490° (kept in every fold); 6D and the tilt coverage unchanged. '
        'Only its order has a physical reading (6D drift in motion 0.01-0.18°/s, RMS rate 3.7 '
        'rad/s, 20 s of mag_gate_timeout: 0.0002-0.004), and that drift does not track the '
        'rate across trials. In simulation the gyro-error class gains 0.01°, the appearing '
        'magnet loses 0.05°',
    'mag_heading_gate':
        'chosen by bench/accuracy.py --cv (issue 15, fifth session, once repeated magnetometer '
        'readings were skipped): 10° instead of 20° in 8 of 9 folds and on all 17 trials, '
        'in-sample 9D 1.464° → 1.423°, out of fold 1.490°. On BROAD the gain is on the '
        'attached magnets (34: 1.27° → 1.02°, 36: 2.04° → 1.54°; the fold that leaves them out '
        'does not choose it), 21 and 26 lose 0.03°; in simulation (bench/robustness.py) the '
        'same physics on other classes: a magnet appearing 1.33° → 0.50°, attached throughout '
        '10.75° → 10.55°, a field disturbed throughout 2.25° → 2.20°, field spikes 0.96° → '
        '0.90°, the rest unchanged (rigid_body loses on the spikes, 3.09° → 4.44°: a seed '
        'whose early spikes enter its reference); on an uncalibrated magnetometer (±8 % or ±15 '
        '% soft iron, with and without the magnet; 3 seeds) 10° and 20° are within 0.5° either '
        'way. The gate widens to 3σ of the heading when that is larger, and opens after '
        'mag_gate_timeout',
    'acc_noise_density':
        "the sensor's white noise is 0.003 m/s²/√Hz (Allan, BROAD rests); the rest is the "
        'unmodelled linear acceleration of hand-held motion, which also sets the published '
        'tilt covariance (92 % of BROAD tilt errors inside 2σ; 0.18: 96 %). See '
        'gyro_scale_noise for the pair not shipped',
    'rest_bias_noise_density':
        "~40x the gyro's white noise, which is the read-off's real noise at detected rests "
        '(1.06e-4 rad/s/√Hz: 0.05 s means about each rest mean on BROAD), on purpose: it keeps '
        'the bias uncertain after a rest, standing in for the change of the effective bias in '
        'motion (scale/misalignment) that has no state; through it the accelerometer corrects '
        'the 6D heading. 1.1e-4: 6D 2.245°; 1e-3: 2.237° (shipped 2.193°); keeping that '
        'correction out (a heading-Schmidt tilt update): 2.240°',
}
"""Why a tunable has its default (measured on BROAD; rendered into the params file)."""

RESET_HINT = ('call the reset service to apply now (ros2 service call {node}/reset '
              'std_srvs/srv/Trigger)')
"""What the node says after a live change of a key in :data:`AT_ALIGNMENT` (``{node}``: its
fully qualified name)."""

AT_ALIGNMENT: dict[str, str] = {
    'init_tilt_std': 'the next reset or re-alignment (a gap over max_dt)',
    'init_heading_std': 'the next reset or re-alignment (a gap over max_dt)',
    'gyro_bias_init': 'the next reset (a re-alignment keeps the bias estimate)',
    'gyro_bias_init_std': 'the next reset (a re-alignment keeps the bias variance)',
    'acc_bias_init_std': 'the next reset (a re-alignment keeps the bias variance)',
    'mag_reference_time': 'the next learning of the magnetometer reference (a reset, or a new '
                          'mag_hard_iron / mag_soft_iron)',
}
"""Tunables read only when the filter (re-)aligns: a live change is kept for then (checked by
changing each live and after a reset: ``test_node_notices``); the node says so."""


def alignment_notes(changed: dict[str, Any], values: dict[str, Any]) -> list[str]:
    """Return a note for each key of ``changed`` that takes effect only at a (re-)alignment.

    ``values`` are all the parameters after the change. ``mag_reference_norm`` and
    ``mag_reference_dip`` apply at once when both are given, else at the next reset.
    """
    when = {k: AT_ALIGNMENT[k] for k in changed if k in AT_ALIGNMENT}
    given = values['mag_reference_norm'] > 0 and values['mag_reference_dip'] != -100.0
    pair = ('mag_reference_norm', 'mag_reference_dip')
    for k, other in zip(pair, pair[::-1]):
        if k in changed and not given:
            when[k] = (f'the next reset (the reference is learnt then; with {other} also '
                       'given it applies at once)')
    return [f'{k} applies at {w}' for k, w in when.items()]
