"""Small bags built in tmp_path with rosbags, for the replay and node tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from orientation_estimator.tools.sim import SimConfig, simulate

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def imu_msg(ns: int, frame: str, gyr, acc, gyr_cov0=0.0, acc_cov0=0.0):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    cov = np.zeros(9)
    gc, ac = cov.copy(), cov.copy()
    gc[0], ac[0] = gyr_cov0, acc_cov0
    oc = cov.copy()
    oc[0] = -1.0
    return T['sensor_msgs/msg/Imu'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=frame),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=0.0),
        orientation_covariance=oc,
        angular_velocity=T['geometry_msgs/msg/Vector3'](x=gyr[0], y=gyr[1], z=gyr[2]),
        angular_velocity_covariance=gc,
        linear_acceleration=T['geometry_msgs/msg/Vector3'](x=acc[0], y=acc[1], z=acc[2]),
        linear_acceleration_covariance=ac)


def mag_msg(ns: int, frame: str, mag):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return T['sensor_msgs/msg/MagneticField'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=frame),
        magnetic_field=T['geometry_msgs/msg/Vector3'](x=mag[0], y=mag[1], z=mag[2]),
        magnetic_field_covariance=np.zeros(9))


def imu_raw(*args, **kw) -> bytes:
    return bytes(TS.serialize_cdr(imu_msg(*args, **kw), 'sensor_msgs/msg/Imu'))


def mag_raw(*args) -> bytes:
    return bytes(TS.serialize_cdr(mag_msg(*args), 'sensor_msgs/msg/MagneticField'))


def write_sim_bag(path: Path, cfg: SimConfig | None = None, storage: str = 'mcap',
                  imu_topic: str = '/imu/data_raw', with_mag: bool = True,
                  t0_ns: int = 1_700_000_000_000_000_000) -> Path:
    """Write a simulated recording as a bag (and its ground truth as QuaternionStamped)."""
    rec = simulate(cfg or SimConfig(duration=10.0))
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        ci = w.add_connection(imu_topic, 'sensor_msgs/msg/Imu', typestore=TS)
        cm = w.add_connection('/imu/mag', 'sensor_msgs/msg/MagneticField', typestore=TS)
        cg = w.add_connection('/ground_truth/orientation', 'geometry_msgs/msg/QuaternionStamped',
                              typestore=TS)
        for k, t in enumerate(rec.t):
            ns = t0_ns + int(round(t * 1e9))
            w.write(ci, ns, imu_raw(ns, 'imu_link', rec.gyr[k], rec.acc[k]))
            if with_mag:
                w.write(cm, ns, mag_raw(ns, 'imu_link', rec.mag[k]))
            q = rec.q_true[k]
            sec, nsec = divmod(ns, 1_000_000_000)
            gt = T['geometry_msgs/msg/QuaternionStamped'](
                header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                    sec=sec, nanosec=nsec), frame_id='enu'),
                quaternion=T['geometry_msgs/msg/Quaternion'](x=q[1], y=q[2], z=q[3], w=q[0]))
            w.write(cg, ns, bytes(TS.serialize_cdr(gt, 'geometry_msgs/msg/QuaternionStamped')))
    return path
