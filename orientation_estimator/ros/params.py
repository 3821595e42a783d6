"""The parameter schema, shared by the node, ``replay`` and the Python API.

One table (:data:`SCHEMA`) gives every parameter's default, type, unit, range and whether it is
structural (read-only in the node). ``config/orientation_estimator.yaml`` carries the same keys
with comments; a test keeps the two equal. Files are ROS params files
(``<node>: ros__parameters:``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import yaml

from ..core import MODELS, EkfParams

NODE_NAME = 'orientation_estimator'
_DEG = math.pi / 180.0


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


def _p(name: str, default: Any, description: str, low: float | None = None,
       high: float | None = None, choices: tuple[str, ...] | None = None,
       read_only: bool = False) -> Param:
    return Param(name, default, description, low, high, choices, read_only)


_E = EkfParams()
SCHEMA: tuple[Param, ...] = (
    # Structural: frames, topics, model (read-only in the node).
    _p('model', _E.model, 'estimator model (see the header above)',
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
    _p('acc_noise_density', _E.acc_noise_density,
       'accelerometer noise incl. unmodelled linear acceleration, m/s²/√Hz', 1e-4, 100.0),
    _p('acc_norm_tolerance', _E.acc_norm_tolerance,
       'skip the tilt update when ||acc| - gravity| exceeds this, m/s² (not rigid_body, '
       'which models the acceleration)', 0.01, 1000.0),
    _p('acc_gate_chi2', _E.acc_gate_chi2, 'innovation gate of the accelerometer update: χ²(2) '
       "on the tilt, χ²(3) on rigid_body's specific force; 0 = off",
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
       'after this long without a fused heading the gate opens, s', 0.0, 3600.0),
    _p('mag_disturbance_hold', _E.mag_disturbance_hold,
       'time after a norm or dip rejection during which the field is not fused, s', 0.0, 600.0),
    _p('mag_reference_norm', _E.mag_reference_norm,
       'Earth field strength, T (about 2.5e-5 to 6.5e-5); 0 = learn while aligning', 0.0, 1e-3),
    _p('mag_reference_dip', -100.0,
       'magnetic dip (inclination), rad, positive down; -100 = learn while aligning',
       -100.0, math.pi / 2),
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
    _p('acc_offset', list(_E.acc_offset), 'accelerometer offset, m/s² (x, y, z)', -20.0, 20.0),
    _p('acc_matrix', list(_E.acc_matrix),
       'accelerometer scale/misalignment correction, 3×3 row-major', -10.0, 10.0),
    _p('mag_hard_iron', list(_E.mag_hard_iron), 'magnetometer hard-iron offset, T (x, y, z)',
       -1e-3, 1e-3),
    _p('mag_soft_iron', list(_E.mag_soft_iron),
       'magnetometer soft-iron correction, 3×3 row-major', -10.0, 10.0),
    _p('mag_hard_iron_online', _E.mag_hard_iron_online,
       'refine the hard-iron offset online (sphere fit over distinct directions)'),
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
SEARCH_SPACE: dict[str, SearchRange] = {
    'gyro_noise_density': SearchRange(1e-4, 1e-1, True),
    'gyro_bias_random_walk': SearchRange(1e-7, 1e-2, True),
    'gyro_bias_init_std': SearchRange(1e-4, 1e-1, True),
    'gyro_scale_noise': SearchRange(0.0, 0.05),
    'acc_noise_density': SearchRange(1e-3, 10.0, True),
    'acc_norm_tolerance': SearchRange(0.5, 1000.0, True),
    'acc_gate_chi2': SearchRange(0.0, 50.0),
    'acc_lowpass_tau': SearchRange(0.0, 5.0),
    'gravity': SearchRange(9.76, 9.84),
    'mag_noise_density': SearchRange(1e-8, 1e-4, True, needs_mag=True),
    'mag_norm_tolerance': SearchRange(0.01, 1.0, True, needs_mag=True),
    'mag_dip_tolerance': SearchRange(0.01, 1.0, True, needs_mag=True),
    'mag_heading_gate': SearchRange(0.0, math.pi, needs_mag=True),
    'mag_gate_timeout': SearchRange(0.0, 60.0, needs_mag=True),
    'mag_disturbance_hold': SearchRange(0.0, 10.0, needs_mag=True),
    'mag_reference_time': SearchRange(0.1, 10.0, True, needs_mag=True),
    'rest_gyro_threshold': SearchRange(1e-3, 0.2, True),
    'rest_acc_threshold': SearchRange(0.01, 2.0, True),
    'rest_min_duration': SearchRange(0.0, 5.0),
    'rest_filter_tau': SearchRange(0.01, 2.0, True),
    'rest_bias_noise_density': SearchRange(1e-4, 1e-1, True),
    'init_tilt_std': SearchRange(0.01, 1.0, True),
    'init_heading_std': SearchRange(0.01, math.pi, True),
    'angular_acc_noise_density': SearchRange(0.1, 1000.0, True, _RATE_RB),
    'rest_rate_std': SearchRange(1e-4, 0.1, True, _RATE_RB),
    'rest_updates': SearchRange(models=_RATE_RB, choices=(True, False)),
    'jerk_noise_density': SearchRange(0.1, 1000.0, True, _RB),
    'acc_time_constant': SearchRange(0.01, 10.0, True, _RB),
    'velocity_time_constant': SearchRange(0.1, 100.0, True, _RB),
    'acc_bias_random_walk': SearchRange(1e-6, 1e-2, True, _RB),
    'acc_bias_init_std': SearchRange(1e-3, 1.0, True, _RB),
    'rest_velocity_std': SearchRange(1e-4, 0.1, True, _RB),
}
"""The search space of ``tune``: every tunable except those in :data:`NOT_SEARCHED`."""

NOT_SEARCHED: dict[str, str] = {
    'mag_reference_norm': 'a property of the site, learned while aligning',
    'mag_reference_dip': 'a property of the site, learned while aligning',
    'aligned_tilt_std': 'decides which samples are published, hence scored',
    'aligned_heading_std': 'decides which samples are published, hence scored',
    'max_dt': 'gap handling of the driver, not accuracy',
    'gyro_bias_init': 'calibration (calibrate)', 'acc_offset': 'calibration (calibrate)',
    'acc_matrix': 'calibration (calibrate)', 'mag_hard_iron': 'calibration (calibrate)',
    'mag_soft_iron': 'calibration (calibrate)', 'mag_hard_iron_online': 'calibration',
}
"""Tunables ``tune`` leaves alone, and why."""


class ParameterError(ValueError):
    """A parameter file or value that cannot be used; the message names the key."""


def defaults() -> dict[str, Any]:
    """Return every parameter's default value."""
    return {p.name: p.default for p in SCHEMA}


def check_value(name: str, value: Any) -> Any:
    """Return ``value`` converted to the parameter's type, or raise :class:`ParameterError`."""
    spec = BY_NAME.get(name)
    if spec is None:
        raise ParameterError(f'unknown parameter {name!r}')
    d = spec.default
    if isinstance(d, list):
        if (not isinstance(value, (list, tuple)) or len(value) != len(d)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in value)):
            raise ParameterError(f'parameter {name!r} must be a list of {len(d)} numbers, '
                                 f'got {value!r}')
        vals = [float(v) for v in value]
        if not all(math.isfinite(v) and spec.low <= v <= spec.high for v in vals):
            raise ParameterError(f'parameter {name!r} = {vals} has a value outside '
                                 f'[{spec.low}, {spec.high}]')
        return vals
    if isinstance(d, bool):
        if not isinstance(value, bool):
            raise ParameterError(f'parameter {name!r} must be a bool, got {value!r}')
        return value
    if isinstance(d, str):
        if not isinstance(value, str):
            raise ParameterError(f'parameter {name!r} must be a string, got {value!r}')
        if spec.choices is not None and value not in spec.choices:
            raise ParameterError(f'parameter {name!r} must be one of {list(spec.choices)}, '
                                 f'got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'parameter {name!r} must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f'parameter {name!r} must be finite, got {value!r}')
    if (spec.low is not None and v < spec.low) or (spec.high is not None and v > spec.high):
        raise ParameterError(f'parameter {name!r} = {v} is outside [{spec.low}, {spec.high}]')
    return v


def validate(values: Mapping[str, Any]) -> dict[str, Any]:
    """Check every value and the filter's joint constraints; return the converted mapping."""
    out = {k: check_value(k, v) for k, v in values.items()}
    try:
        ekf_params(out)
    except (ValueError, TypeError, KeyError) as exc:
        raise ParameterError(str(exc)) from exc
    return out


def ekf_params(values: Mapping[str, Any]) -> EkfParams:
    """Return the :class:`EkfParams` of a full or partial mapping (defaults for the rest)."""
    merged = {**defaults(), **values}
    ekf = {k: v for k, v in merged.items() if k in EKF_FIELDS}
    if ekf['mag_reference_dip'] < -10.0:
        ekf['mag_reference_dip'] = math.nan
    return EkfParams.from_dict(ekf)


ROS_KEYS = ('use_sim_time', 'start_type_description_service')
"""Parameters rclpy declares itself: passed through, never checked here."""

_NEUTRAL = object()
MADGWICK: dict[str, tuple[Any, str]] = {
    # key: (the value at which it changes nothing here, why it has no counterpart)
    'gain': (_NEUTRAL, 'the EKF weighs the accelerometer by acc_noise_density instead'),
    'zeta': (_NEUTRAL, 'the gyro bias is a state here (gyro_bias_random_walk)'),
    'stateless': (False, 'this node always filters'),
    'constant_dt': (0.0, 'the time step always comes from header stamps'),
    'publish_debug_topics': (False, 'the diagnostics carry the filter internals'),
    'orientation_stddev': (0.0, "the published orientation covariance is the EKF's own"),
    'remove_gravity_vector': (False, 'linear_acceleration is passed through as measured'),
    'use_magnetic_field_msg': (True, 'the magnetometer is always sensor_msgs/MagneticField'),
}
"""imu_filter_madgwick keys accepted with a warning (where they would change something)."""

MAG_BIAS = ('mag_bias_x', 'mag_bias_y', 'mag_bias_z')
"""imu_filter_madgwick's hard-iron offset, T: the three components of ``mag_hard_iron``."""

Warn = Callable[[str], None]


def _log_warning(message: str) -> None:
    logging.getLogger('orientation_estimator').warning(message)


def _passthrough(name: str) -> bool:
    return name in ROS_KEYS or name.startswith('qos_overrides.')


def resolve(entries: Iterable[tuple[str, Any, bool]], warn: Warn | None = None,
            where: str = '') -> dict[str, Any]:
    """Return the validated parameters of ``(name, value, by_name)`` entries (later ones win).

    The one place that reads parameters for the node, ``replay`` and the API. Known keys are
    type-checked (an integer is a valid double); imu_filter_madgwick's keys are mapped or
    accepted with a warning (:data:`MADGWICK`); an unknown key stops start-up when it was
    addressed to this node by name (``by_name``) and is warned about and ignored when it only
    came from a wildcard section such as ``/**`` (a bringup file shared by several nodes).
    A name given several times (sections, files) is checked once, with its last value, as rcl
    gives the node; it is ``by_name`` when any of its entries is.
    """
    warn = warn or _log_warning
    pre = f'{where}: ' if where else ''
    merged: dict[str, tuple[Any, bool]] = {}
    for name, value, by_name in entries:
        merged[name] = (value, by_name or merged.get(name, (None, False))[1])
    values: dict[str, Any] = {}
    bias: dict[str, Any] = {}
    unknown: list[str] = []
    for name, (value, by_name) in merged.items():
        if _passthrough(name):
            continue
        try:
            if name in BY_NAME:
                values[name] = check_value(name, value)
            elif name in MAG_BIAS:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ParameterError(f'parameter {name!r} must be a number, got {value!r}')
                bias[name] = float(value)
            elif name in MADGWICK:
                neutral, why = MADGWICK[name]
                if neutral is _NEUTRAL or value != neutral:
                    warn(f'{pre}imu_filter_madgwick parameter {name!r} = {value!r} is accepted '
                         f'and ignored: {why}')
            elif by_name:
                unknown.append(name)
            else:
                warn(f'{pre}unknown parameter {name!r} in a wildcard section ignored')
        except ParameterError as exc:
            raise ParameterError(f'{pre}{exc}') from exc
    if unknown:
        raise ParameterError(f'{pre}unknown parameter(s) {sorted(unknown)}; known: '
                             f'{sorted(BY_NAME)} (and imu_filter_madgwick keys)')
    if bias:
        if 'mag_hard_iron' in values:
            raise ParameterError(f'{pre}give mag_hard_iron or {"/".join(MAG_BIAS)}, not both')
        values['mag_hard_iron'] = check_value(
            'mag_hard_iron', [bias.get(k, 0.0) for k in MAG_BIAS])
    try:
        return validate(values)
    except ParameterError as exc:
        raise ParameterError(f'{pre}{exc}') from exc


def _pattern(key: str) -> re.Pattern[str]:
    """Return rcl's regular expression of a node-name key (``/*``: one token, ``/**``: any)."""
    key = key if key.startswith('/') else '/' + key
    return re.compile(key.replace('/**', '(/\\w+)*').replace('/*', '(/\\w+)') + '$')


def _flatten(prefix: str, params: Mapping[str, Any]) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in params.items():
        if isinstance(v, dict):
            out += _flatten(f'{prefix}{k}.', v)
        else:
            out.append((prefix + str(k), v))
    return out


def file_entries(path: str | Path, node_fqn: str = '/' + NODE_NAME, require: bool = True
                 ) -> list[tuple[str, Any, bool]]:
    """Return the ``(name, value, by_name)`` entries of a params file for the node ``node_fqn``.

    rcl's rules: a section key (``/**``, ``/ns/node``, ``node``, ``/**/node``, ``/ns/*``, or
    nested ``ns: node:``) applies when it matches the node's fully qualified name; sections
    apply in file order, later ones win; nested parameter maps become dotted names. A key is
    ``by_name`` when the section names the node (its last token is not a wildcard). Without
    a section for the node: :class:`ParameterError` if ``require``, else no entries.
    """
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f'no such params file: {p}')
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ParameterError(f'{p}: not valid YAML: {exc}') from exc
    if not isinstance(doc, dict):
        raise ParameterError(f'{p}: expected a mapping of node names')
    fqn = node_fqn if node_fqn.startswith('/') else '/' + node_fqn
    out: list[tuple[str, Any, bool]] = []

    def walk(key: str, sect: Any) -> None:
        if not isinstance(sect, dict):
            raise ParameterError(f'{p}: section {key!r} has no ros__parameters')
        if 'ros__parameters' not in sect:
            for k, v in sect.items():
                walk(f'{key}/{k}', v)
            return
        if _pattern(key).match(fqn):
            by_name = '*' not in key.rstrip('/').rsplit('/', 1)[-1]
            out.extend((k, v, by_name) for k, v in _flatten('', sect['ros__parameters'] or {}))

    for key, sect in doc.items():
        walk(str(key), sect)
    if require and not any(_pattern(k).match(fqn) for k in _section_keys(doc)):
        raise ParameterError(f'{p}: no section for node {fqn!r} (or /**)')
    return out


def _section_keys(doc: Mapping[str, Any], prefix: str = '') -> list[str]:
    keys = []
    for k, v in doc.items():
        key = f'{prefix}/{k}' if prefix else str(k)
        if isinstance(v, dict) and 'ros__parameters' not in v:
            keys += _section_keys(v, key)
        else:
            keys.append(key)
    return keys


def load_params_files(paths: Sequence[str | Path], node_fqn: str = '/' + NODE_NAME,
                      warn: Warn | None = None) -> dict[str, Any]:
    """Return the validated parameters of params files for ``node_fqn``; later files win.

    The same rules and messages as the node (:func:`file_entries`, :func:`resolve`): wrong
    types, out-of-range values and unknown keys addressed to the node raise
    :class:`ParameterError` naming the key and the file.
    """
    entries: list[tuple[str, Any, bool]] = []
    for path in paths:
        entries += file_entries(path, node_fqn)
    return resolve(entries, warn, ', '.join(str(p) for p in paths))


def load_params_file(path: str | Path, node_fqn: str = '/' + NODE_NAME,
                     warn: Warn | None = None) -> dict[str, Any]:
    """Return the parameters of one params file (see :func:`load_params_files`)."""
    return load_params_files([path], node_fqn, warn)


def ros_params_files(args: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` paths of a command line's ``--ros-args`` sections."""
    out, ros = [], False
    it = iter(args)
    for a in it:
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a == '--params-file':
            out.append(next(it, ''))
    return [f for f in out if f]


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``name:=value`` (value in YAML syntax, as ``ros2 run ... -p``) into a checked pair."""
    if ':=' not in text:
        raise ParameterError(f'expected name:=value, got {text!r}')
    name, raw = text.split(':=', 1)
    value = yaml.safe_load(raw) if raw.strip() else ''
    if isinstance(value, int) and not isinstance(value, bool) and isinstance(
            BY_NAME.get(name, Param('', 0.0, '')).default, float):
        value = float(value)
    return name, check_value(name, value)


def shipped_params_file() -> Path:
    """Return the installed (or source-tree) ``config/orientation_estimator.yaml``."""
    here = Path(__file__).resolve().parent
    src = here.parents[1] / 'config' / 'orientation_estimator.yaml'
    if src.is_file():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('orientation_estimator'))
        return share / 'config' / 'orientation_estimator.yaml'
    except Exception as exc:  # ament_index raises PackageNotFoundError or LookupError
        raise ParameterError('cannot find config/orientation_estimator.yaml (neither in the '
                             'source tree nor through ament_index)') from exc


YAML_HEADER = """\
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
# at start-up; the others can be changed live with `ros2 param set` (validated together).
# This file is generated from orientation_estimator/params.py (SCHEMA):
#   python -m orientation_estimator.ros.params > config/orientation_estimator.yaml
"""


def _yaml_value(v: Any) -> str:
    if isinstance(v, list):
        return '[' + ', '.join(_yaml_value(x) for x in v) + ']'
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return f"'{v}'" if v == '' else v
    text = repr(float(v))
    if 'e' in text and '.' not in text.split('e')[0]:
        text = text.replace('e', '.0e')   # YAML 1.1 reads 2e-05 as a string
    return text


def render_yaml(values: Mapping[str, Any] | None = None) -> str:
    """Return the commented params file of ``values`` (default: config/orientation_estimator.yaml).

    Comments always give the defaults; keys not in ``values`` keep their default.
    """
    values = values or {}
    lines = [YAML_HEADER, '/**:', '  ros__parameters:']
    for p in SCHEMA:
        rng = ''
        if p.choices is not None:
            rng = ', one of ' + ' | '.join(p.choices)
        elif p.low is not None:
            rng = f', range [{p.low:g}, {p.high:g}]'
        ro = ' [read-only]' if p.read_only else ''
        lines.append(f'    # {p.description}{ro}')
        lines.append(f'    #   default {_yaml_value(p.default)}{rng}')
        lines.append(f'    {p.name}: {_yaml_value(values.get(p.name, p.default))}')
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    print(render_yaml(), end='')
