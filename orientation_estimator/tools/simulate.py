"""``simulate``: write a simulated IMU recording as a rosbag2 bag with its ground truth.

    ros2 run orientation_estimator simulate OUT [--duration 60] [--rate 200] [--translation 1]
        [--rest-every 10] [--rest-length 3] [--gyro-bias X Y Z] [--acc-bias X Y Z] ...
        [--hard-iron X Y Z --iron-start 30] [--dipole X Y Z MX MY MZ] [--mag-spike-rate 0.1]
        [--tap-rate 0.5] [--vibration-amplitude 3] [--gyro-bias-walk 1e-4] ...

Topics: ``/imu/data_raw`` (``sensor_msgs/Imu``, frame ``imu_link``), ``/imu/mag``
(``sensor_msgs/MagneticField``, tesla, at ``--mag-rate``), ``/ground_truth/orientation``
(``geometry_msgs/QuaternionStamped``, ENU; or, with ``--ground-truth-type PoseStamped``,
``/ground_truth/pose`` as ``geometry_msgs/PoseStamped`` with the position) and
``/ground_truth/odometry`` (``nav_msgs/Odometry``: pose in ``odom``, ENU; twist in ``imu_link``).
Beside the bag, ``OUT.json`` holds the movement intervals (BROAD's sidecar format), so that
``replay`` and the benchmarks score it like BROAD. The sensor models, noise, biases and
disturbances (body-fixed iron appearing at a chosen time, world-fixed dipoles, field spikes,
taps, vibration, bias random walk) are those of :mod:`orientation_estimator.tools.sim`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np

from ..core.rotation import quat_to_matrix
from .sim import SimConfig, SimRecording, simulate

T0_NS = 1_700_000_000_000_000_000
"""Stamp of the first sample (ns): a plausible wall-clock time, never zero."""

GROUND_TRUTH = {'QuaternionStamped': '/ground_truth/orientation',
                'PoseStamped': '/ground_truth/pose'}
"""The ground-truth orientation types ``simulate`` writes, and their topics."""


def _intervals(t: np.ndarray, mask: np.ndarray, t0_ns: int) -> list[list[int]]:
    """Return the closed ``[start, end]`` stamps (ns) of the runs of True in ``mask``."""
    out, k, n = [], 0, len(mask)
    while k < n:
        if not mask[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and mask[j + 1]:
            j += 1
        out.append([t0_ns + int(round(t[k] * 1e9)), t0_ns + int(round(t[j] * 1e9))])
        k = j + 1
    return out


def write_bag(path: str | Path, rec: SimRecording, mag_rate: float | None = None,
              storage: str = 'mcap', frame_id: str = 'imu_link', world_frame: str = 'odom',
              t0_ns: int = T0_NS, ground_truth_type: str = 'QuaternionStamped') -> Path:
    """Write ``rec`` as a bag at ``path`` (a new directory) and its sidecar ``path.json``.

    ``ground_truth_type``: ``QuaternionStamped`` or ``PoseStamped`` (see :data:`GROUND_TRUTH`).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    if ground_truth_type not in GROUND_TRUTH:
        raise ValueError(f'ground truth type must be one of {list(GROUND_TRUTH)}')
    gt_topic, gt_type = GROUND_TRUTH[ground_truth_type], f'geometry_msgs/msg/{ground_truth_type}'
    path = Path(path)
    if path.exists():
        raise FileExistsError(f'{path} exists; remove it or choose another name')
    cfg = rec.config
    n = len(rec.t)
    every = max(1, int(round(cfg.rate / mag_rate))) if mag_rate else 1
    z9 = np.zeros(9)
    zero36 = np.zeros(36)
    p = rec.p_true if len(rec.p_true) == n else np.zeros((n, 3))
    v = rec.v_true if len(rec.v_true) == n else np.zeros((n, 3))

    def header(ns: int, frame: str):
        sec, nsec = divmod(ns, 1_000_000_000)
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=frame)

    def vec(x):
        return T['geometry_msgs/msg/Vector3'](x=float(x[0]), y=float(x[1]), z=float(x[2]))

    def quat(q):
        return T['geometry_msgs/msg/Quaternion'](x=float(q[1]), y=float(q[2]), z=float(q[3]),
                                                 w=float(q[0]))

    ocov = z9.copy()
    ocov[0] = -1.0                                  # REP-145: orientation not provided
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        ci = w.add_connection('/imu/data_raw', 'sensor_msgs/msg/Imu', typestore=ts)
        cm = w.add_connection('/imu/mag', 'sensor_msgs/msg/MagneticField', typestore=ts)
        cq = w.add_connection(gt_topic, gt_type, typestore=ts)
        co = w.add_connection('/ground_truth/odometry', 'nav_msgs/msg/Odometry', typestore=ts)
        gv, av = cfg.gyro_noise ** 2, cfg.acc_noise ** 2
        gcov = np.diag([gv, gv, gv]).ravel()
        acov = np.diag([av, av, av]).ravel()
        mv = cfg.mag_noise ** 2
        mcov = np.diag([mv, mv, mv]).ravel()
        for k in range(n):
            ns = t0_ns + int(round(rec.t[k] * 1e9))
            imu = T['sensor_msgs/msg/Imu'](
                header=header(ns, frame_id), orientation=quat((0.0, 0.0, 0.0, 0.0)),
                orientation_covariance=ocov, angular_velocity=vec(rec.gyr[k]),
                angular_velocity_covariance=gcov, linear_acceleration=vec(rec.acc[k]),
                linear_acceleration_covariance=acov)
            w.write(ci, ns, bytes(ts.serialize_cdr(imu, 'sensor_msgs/msg/Imu')))
            if k % every == 0:
                mag = T['sensor_msgs/msg/MagneticField'](
                    header=header(ns, frame_id), magnetic_field=vec(rec.mag[k]),
                    magnetic_field_covariance=mcov)
                w.write(cm, ns, bytes(ts.serialize_cdr(mag, 'sensor_msgs/msg/MagneticField')))
            q = rec.q_true[k]
            point = T['geometry_msgs/msg/Point'](x=float(p[k, 0]), y=float(p[k, 1]),
                                                 z=float(p[k, 2]))
            if ground_truth_type == 'PoseStamped':
                gt = T[gt_type](header=header(ns, world_frame), pose=T['geometry_msgs/msg/Pose'](
                    position=point, orientation=quat(q)))
            else:
                gt = T[gt_type](header=header(ns, world_frame), quaternion=quat(q))
            w.write(cq, ns, bytes(ts.serialize_cdr(gt, gt_type)))
            v_b = quat_to_matrix(q).T @ v[k]           # REP-105: the twist in the child frame
            odom = T['nav_msgs/msg/Odometry'](
                header=header(ns, world_frame), child_frame_id=frame_id,
                pose=T['geometry_msgs/msg/PoseWithCovariance'](
                    pose=T['geometry_msgs/msg/Pose'](
                            position=point, orientation=quat(q)), covariance=zero36),
                twist=T['geometry_msgs/msg/TwistWithCovariance'](
                    twist=T['geometry_msgs/msg/Twist'](linear=vec(v_b),
                                                       angular=vec(rec.omega_true[k])),
                    covariance=zero36))
            w.write(co, ns, bytes(ts.serialize_cdr(odom, 'nav_msgs/msg/Odometry')))
    side = {
        'trial': path.name,
        'description': 'simulated by orientation_estimator simulate',
        'sampling_rate': cfg.rate,
        'config': dataclasses.asdict(cfg),
        'movement_intervals_ns': _intervals(rec.t, ~rec.at_rest, t0_ns),
        'message_counts': {'/imu/data_raw': n, '/imu/mag': (n + every - 1) // every,
                           gt_topic: n, '/ground_truth/odometry': n},
    }
    path.with_name(path.name + '.json').write_text(json.dumps(side, indent=1) + '\n')
    return path


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Help with each option's default, except the empty ones (None, a flag's False, [])."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        d = action.default
        if d is None or d is False or d == []:
            return action.help
        return super()._get_help_string(action)


def add_disturbance_args(ap: argparse.ArgumentParser) -> None:
    """Add the disturbance options of :class:`~orientation_estimator.tools.sim.SimConfig`."""
    d = SimConfig()
    g = ap.add_argument_group('disturbances (all off by default)')
    g.add_argument('--motion-ramp', type=float, default=d.motion_ramp,
                   help='s, smooth start and end of each motion')
    g.add_argument('--gyro-bias-walk', type=float, default=d.gyro_bias_walk,
                   help='random walk of each gyro-bias axis, rad/s/√s')
    g.add_argument('--gyro-scale', type=float, nargs=3, default=d.gyro_scale,
                   metavar=('X', 'Y', 'Z'), help='gyro scale-factor errors (0.01 = 1 %%)')
    g.add_argument('--hard-iron', type=float, nargs=3, default=d.hard_iron,
                   metavar=('X', 'Y', 'Z'), help='body-fixed field offset, T')
    g.add_argument('--soft-iron', type=float, nargs=9, default=d.soft_iron,
                   metavar='M', help='body-fixed soft-iron matrix, row-major')
    g.add_argument('--iron-start', type=float, default=d.iron_start,
                   help='s, when the hard/soft iron appears (0 = throughout)')
    g.add_argument('--dipole', type=float, nargs=6, action='append', default=[],
                   metavar=('X', 'Y', 'Z', 'MX', 'MY', 'MZ'),
                   help='world-fixed dipole: position (m, ENU) and moment (A·m²); repeatable')
    g.add_argument('--mag-spike-rate', type=float, default=d.mag_spike_rate,
                   help='transient field changes per s (Poisson)')
    g.add_argument('--mag-spike-duration', type=float, default=d.mag_spike_duration, help='s')
    g.add_argument('--mag-spike-amplitude', type=float, default=d.mag_spike_amplitude, help='T')
    g.add_argument('--mag-delay', type=float, default=d.mag_delay,
                   help='s by which the magnetometer lags its stamps')
    g.add_argument('--mag-hold', type=int, default=d.mag_hold,
                   help='samples each magnetometer reading is published for (a driver that '
                   'repeats a slower magnetometer at the IMU rate; 1 = fresh every sample)')
    g.add_argument('--lever-arm', type=float, nargs=3, default=d.lever_arm,
                   metavar=('X', 'Y', 'Z'),
                   help="m, body frame: the sensor's offset from the translating point (a "
                   "hand's wrist): rotation then accelerates it, and the ground truth is the "
                   "sensor's (0.15 0.05 0.1 with --max-rate 3: BROAD's slow hand-held motion)")
    g.add_argument('--tap-rate', type=float, default=d.tap_rate, help='taps per s (Poisson)')
    g.add_argument('--tap-amplitude', type=float, default=d.tap_amplitude,
                   help='peak acceleration of a tap, m/s²')
    g.add_argument('--vibration-amplitude', type=float, default=d.vibration_amplitude,
                   help='m/s², body-fixed vibration')
    g.add_argument('--vibration-gyro-amplitude', type=float,
                   default=d.vibration_gyro_amplitude, help='rad/s, its angular part')
    g.add_argument('--vibration-frequency', type=float, default=d.vibration_frequency,
                   help='Hz')
    g.add_argument('--vibration-burst', type=float, default=d.vibration_burst,
                   help='s on then s off (0 = throughout)')


def disturbance_kwargs(a: argparse.Namespace) -> dict:
    """Return the :class:`SimConfig` keywords of the options of :func:`add_disturbance_args`."""
    for name in ('mag_spike_duration', 'vibration_frequency'):
        if not getattr(a, name) > 0:
            raise ValueError(f'--{name.replace("_", "-")} must be > 0')
    if not 0.0 <= a.mag_delay <= 1.0:
        raise ValueError(f'--mag-delay must be in [0, 1] s, got {a.mag_delay}')
    if not 1 <= a.mag_hold <= 1000:
        raise ValueError(f'--mag-hold must be in [1, 1000] samples, got {a.mag_hold}')
    if not all(math.isfinite(x) and abs(x) <= 10.0 for x in a.lever_arm):
        raise ValueError(f'--lever-arm must be finite and within ±10 m, got {a.lever_arm}')
    return dict(motion_ramp=a.motion_ramp, gyro_bias_walk=a.gyro_bias_walk,
                gyro_scale=tuple(a.gyro_scale), hard_iron=tuple(a.hard_iron),
                soft_iron=tuple(a.soft_iron), iron_start=a.iron_start,
                dipoles=tuple(tuple(x) for x in a.dipole), mag_spike_rate=a.mag_spike_rate,
                mag_spike_duration=a.mag_spike_duration,
                mag_spike_amplitude=a.mag_spike_amplitude, tap_rate=a.tap_rate,
                tap_amplitude=a.tap_amplitude, vibration_amplitude=a.vibration_amplitude,
                vibration_gyro_amplitude=a.vibration_gyro_amplitude,
                vibration_frequency=a.vibration_frequency,
                vibration_burst=a.vibration_burst, mag_delay=a.mag_delay,
                mag_hold=a.mag_hold, lever_arm=tuple(a.lever_arm))


def main(argv: list[str] | None = None) -> int:
    """Run the ``simulate`` command line."""
    d = SimConfig()
    ap = argparse.ArgumentParser(prog='simulate', description=__doc__.splitlines()[0],
                                 formatter_class=_DefaultsHelp)
    # teslas come as -6e-6: argparse takes only -6 and -0.5 for negative numbers, not options
    ap._negative_number_matcher = re.compile(r'^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$')
    ap.add_argument('output', help='bag directory to write (must not exist)')
    ap.add_argument('--duration', type=float, default=d.duration, help='s')
    ap.add_argument('--rate', type=float, default=d.rate, help='IMU rate, Hz')
    ap.add_argument('--mag-rate', type=float, default=None,
                    help='magnetometer rate, Hz: the IMU rate divided by a whole number '
                    '(default: the IMU rate)')
    ap.add_argument('--rest-every', type=float, default=d.rest_every,
                    help='s between the starts of two rests (0 = no rests after the first)')
    ap.add_argument('--rest-length', type=float, default=d.rest_length, help='s')
    ap.add_argument('--first-rest', type=float, default=d.first_rest, help='s')
    ap.add_argument('--max-rate', type=float, default=d.max_rate,
                    help='amplitude of each body-rate axis, rad/s')
    ap.add_argument('--translation', type=float, default=1.0,
                    help='largest displacement per axis and motion segment, m (0 = rotation only)')
    ap.add_argument('--gyro-bias', type=float, nargs=3, default=d.gyro_bias,
                    metavar=('X', 'Y', 'Z'),
                    help='rad/s')
    ap.add_argument('--acc-bias', type=float, nargs=3, default=d.acc_bias,
                    metavar=('X', 'Y', 'Z'),
                    help='m/s²')
    ap.add_argument('--gyro-noise', type=float, default=d.gyro_noise, help='per sample, rad/s')
    ap.add_argument('--acc-noise', type=float, default=d.acc_noise, help='per sample, m/s²')
    ap.add_argument('--mag-noise', type=float, default=d.mag_noise, help='per sample, T')
    ap.add_argument('--seed', type=int, default=d.seed, help='random seed')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                    help='bag storage format')
    ap.add_argument('--ground-truth-type', choices=tuple(GROUND_TRUTH),
                    default='QuaternionStamped',
                    help='ground-truth message: QuaternionStamped on /ground_truth/orientation '
                    '(default) or PoseStamped on /ground_truth/pose')
    ap.add_argument('--force', action='store_true', help='replace OUT if it exists')
    add_disturbance_args(ap)
    a = ap.parse_args(argv)
    for name in ('duration', 'rate'):
        if not getattr(a, name) > 0:
            ap.error(f'--{name} must be > 0')
    if a.mag_rate is not None and not 0 < a.mag_rate <= a.rate:
        ap.error('--mag-rate must be in (0, --rate]')
    if a.mag_rate is not None:
        # the magnetometer samples with every k-th IMU sample: a rate that is not --rate / k
        # was written as the nearest one (150 at 200 Hz: 200 Hz, as if not given)
        k = max(1, round(a.rate / a.mag_rate))
        if abs(a.rate / k - a.mag_rate) > 1e-3 * a.mag_rate:
            ap.error(f'--mag-rate must be --rate divided by a whole number (the magnetometer '
                     f'samples with every k-th IMU sample): {a.mag_rate:g} Hz is not; '
                     f'{a.rate / k:g} Hz is the nearest')
    try:
        disturbances = disturbance_kwargs(a)
    except ValueError as exc:
        ap.error(str(exc))
    cfg = SimConfig(duration=a.duration, rate=a.rate, rest_every=a.rest_every,
                    rest_length=a.rest_length, first_rest=a.first_rest, max_rate=a.max_rate,
                    gyro_bias=tuple(a.gyro_bias), acc_bias=tuple(a.acc_bias),
                    gyro_noise=a.gyro_noise, acc_noise=a.acc_noise, mag_noise=a.mag_noise,
                    translation=a.translation, seed=a.seed, **disturbances)
    out = Path(a.output)
    if out.exists() and a.force:
        shutil.rmtree(out)
    try:
        write_bag(out, simulate(cfg), mag_rate=a.mag_rate, storage=a.storage,
                  ground_truth_type=a.ground_truth_type)
    except FileExistsError as exc:
        print(f'simulate: {exc} (or pass --force)', file=sys.stderr)
        return 1
    print(f'wrote {out} ({cfg.duration:.0f} s at {cfg.rate:g} Hz) and {out.name}.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
