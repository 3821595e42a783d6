"""Parameters shared by the node, ``replay`` and the Python API: validation and params files.

The table itself (:data:`SCHEMA`, and ``tune``'s :data:`SEARCH_SPACE` beside it) is in
:mod:`.schema`, re-exported here. ``config/orientation_estimator.yaml`` carries the same keys
with comments; a test keeps the two equal. Files are ROS params files
(``<node>: ros__parameters:``).
"""

from __future__ import annotations

import difflib
import logging
import math
import re
import textwrap
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import yaml

from ..core import MODELS, EkfParams  # noqa: F401 (MODELS: re-exported beside the schema)
from .schema import (AT_ALIGNMENT, BY_NAME, EKF_FIELDS, NOT_SEARCHED, SCHEMA,  # noqa: F401
                     SEARCH_SPACE, WHY, Param, SearchRange)

NODE_NAME = 'orientation_estimator'


class ParameterError(ValueError):
    """A parameter file or value that cannot be used; the message names the key."""


def _did_you_mean(name: str, lead: str = '') -> str:
    """Return '; did you mean ...?' for a key that is close to known ones, else ''."""
    close = difflib.get_close_matches(name, [*BY_NAME, *MAG_BIAS], n=1, cutoff=0.8)
    return f'; {lead}did you mean {close[0]!r}?' if close else ''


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
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError(f'parameter {name!r} = {vals} must be finite (it has a NaN '
                                 'or an infinity)')
        if not all(spec.low <= v <= spec.high for v in vals):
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
    if v == spec.learn:
        return v
    if (spec.low is not None and v < spec.low) or (spec.high is not None and v > spec.high):
        learn = '' if spec.learn is None else f' (or exactly {spec.learn:g}: learn it)'
        raise ParameterError(f'parameter {name!r} = {v} is outside [{spec.low}, {spec.high}]'
                             f'{learn}')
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
    for name, v in ekf.items():
        if v == BY_NAME[name].learn:                 # the "learn it" value: NaN in the core
            ekf[name] = math.nan
    return EkfParams.from_dict(ekf)


ROS_KEYS = ('use_sim_time', 'start_type_description_service')
"""Parameters rclpy declares itself: passed through, never checked here."""

_NEUTRAL = object()
MADGWICK: dict[str, tuple[Any, str]] = {
    # key: (the value at which it changes nothing here, why it has no counterpart)
    'gain': (_NEUTRAL, 'the EKF weighs the accelerometer by acc_noise_density instead'),
    'zeta': (_NEUTRAL, 'the gyro bias is a state here (gyro_bias_random_walk)'),
    'stateless': (False, 'this node always filters'),
    'constant_dt': (0.0, 'the time step always comes from header stamps (a driver stamping a '
                    'FIFO burst of samples with one time loses all but one of each burst, as '
                    'duplicate_stamp: stamp each sample at its own time)'),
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
            where: str = '', sources: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Return the validated parameters of ``(name, value, by_name)`` entries (later ones win).

    The one place that reads parameters for the node, ``replay`` and the API. Known keys are
    type-checked (an integer is a valid double); imu_filter_madgwick's keys are mapped or
    accepted with a warning (:data:`MADGWICK`); an unknown key stops start-up when it was
    addressed to this node by name (``by_name``) and is warned about and ignored when it only
    came from a wildcard section such as ``/**`` (a bringup file shared by several nodes).
    A name given several times (sections, files) is checked once, with its last value, as rcl
    gives the node; it is ``by_name`` when any of its entries is. Messages about a key name
    where it came from: ``sources[name]`` (the files that hold it), else ``where``.
    """
    warn = warn or _log_warning
    pre = f'{where}: ' if where else ''

    def pre_of(*names: str) -> str:
        w = ', '.join(dict.fromkeys((sources or {}).get(n, where) for n in names))
        return f'{w}: ' if w else ''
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
                    warn(f'{pre_of(name)}imu_filter_madgwick parameter {name!r} = {value!r} '
                         f'is accepted and ignored: {why}')
            elif by_name:
                unknown.append(name)
            else:
                warn(f'{pre_of(name)}unknown parameter {name!r} in a wildcard section '
                     f'ignored{_did_you_mean(name)}')
        except ParameterError as exc:
            raise ParameterError(f'{pre_of(name)}{exc}') from exc
    if unknown:
        hints = ''.join(_did_you_mean(n, n + ': ') for n in sorted(unknown))
        raise ParameterError(f'{pre_of(*sorted(unknown))}unknown parameter(s) '
                             f'{sorted(unknown)}{hints or f"; known: {sorted(BY_NAME)}"}')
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


def _default_of(name: str) -> Any:
    """Return a known parameter's default (None for an unknown name)."""
    spec = BY_NAME.get(name)
    return None if spec is None else spec.default


class RclYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, with YAML 1.2's floats as rcl reads them: ``1e-3`` is a double.

    PyYAML follows YAML 1.1, where a float needs a point (``1e-3`` was a string there, and the
    node read 0.001 from the same file: review ux22 M1).
    """


RclYamlLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list('-+0123456789.'))


def _rcl_kind(v: Any) -> type:
    """Return the type rcl gives a list item: YAML 1.1's others (a date, null) are strings."""
    return type(v) if isinstance(v, (bool, int, float, str, list, dict)) else str


def _one_type(path: Path, name: str, value: Any) -> None:
    """Refuse a list that mixes integers and decimals, as rcl does (with a traceback).

    And an empty list for one of this node's list parameters: rcl has no type for it, and the
    node's declaration failed with rclpy's traceback, not naming the key (review ux22 L7).
    """
    if isinstance(value, list) and not value and isinstance(
            _default_of(name), list):
        raise ParameterError(f'{path}: parameter {name!r}: an empty list has no type in rcl; '
                             f'write its {len(BY_NAME[name].default)} numbers (default '
                             f'{yaml_value(BY_NAME[name].default)})')
    if isinstance(value, list) and len({_rcl_kind(v) for v in value}) > 1:
        fixed = '[' + ', '.join(yaml_value(float(v)) if isinstance(v, (int, float))
                                and not isinstance(v, bool) else repr(v) for v in value) + ']'
        raise ParameterError(f'{path}: parameter {name!r}: a list mixes types ({value}); rcl '
                             f'(the node) refuses that: write {fixed}')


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
        doc = yaml.load(p.read_text(), Loader=RclYamlLoader) or {}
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
        params = _flatten('', sect['ros__parameters'] or {})
        for k, v in params:                          # rcl refuses the file, any section
            _one_type(p, k, v)
        if _pattern(key).match(fqn):
            by_name = '*' not in key.rstrip('/').rsplit('/', 1)[-1]
            out.extend((k, v, by_name) for k, v in params)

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
    holders: dict[str, list[str]] = {}
    for path in paths:
        got = file_entries(path, node_fqn)
        entries += got
        for k, _, _ in got:
            holders.setdefault(k, []).append(str(path))
    return resolve(entries, warn, ', '.join(str(p) for p in paths), file_sources(holders))


def file_sources(holders: Mapping[str, Sequence[str]]) -> dict[str, str]:
    """Return :func:`resolve`'s ``sources``: per key, the files that hold it, in order."""
    return {k: ', '.join(dict.fromkeys(files)) for k, files in holders.items()}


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
    value = yaml.load(raw, Loader=RclYamlLoader) if raw.strip() else ''
    if isinstance(value, int) and not isinstance(value, bool) and isinstance(
            _default_of(name), float):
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
# at start-up; the others can be set live with `ros2 param set` (validated together). Those
# marked [at reset] are read only when the filter (re-)aligns: a live change waits for the next
# reset (the node's ~/reset service) or re-alignment, and the node says so.
# This file is generated from orientation_estimator/ros/schema.py (SCHEMA):
#   python -m orientation_estimator.ros.params > config/orientation_estimator.yaml
"""


def params_file_text(header: Sequence[str], entries: Iterable[tuple[str, Any, str | None]]
                     ) -> str:
    """Return a params file (``/**: ros__parameters:``) of ``header`` and ``entries``.

    ``header``: comment lines on top; ``entries``: ``(key, value, comment or None)``, the
    comment on the line above its key.
    """
    lines = [f'# {ln}' for ln in header] + ['/**:', '  ros__parameters:']
    for k, v, note in entries:
        if note is not None:
            lines.append(f'    # {note}')
        lines.append(f'    {k}: {yaml_value(v)}')
    return '\n'.join(lines) + '\n'


def yaml_value(v: Any) -> str:
    """Return ``v`` as a params file writes it (every double with a point, rcl's typing)."""
    if isinstance(v, list):
        return '[' + ', '.join(yaml_value(x) for x in v) + ']'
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
            if p.learn is not None:
                rng += f' or exactly {p.learn:g} (learn it)'
        ro = ' [read-only]' if p.read_only else ' [at reset]' if p.name in AT_ALIGNMENT else ''
        lines.append(f'    # {p.description}{ro}')
        lines.append(f'    #   default {yaml_value(p.default)}{rng}')
        if p.name in WHY:
            lines += ['    #   ' + x for x in textwrap.wrap('why: ' + WHY[p.name], 91)]
        lines.append(f'    {p.name}: {yaml_value(values.get(p.name, p.default))}')
    return '\n'.join(lines) + '\n'


if __name__ == '__main__':
    print(render_yaml(), end='')
