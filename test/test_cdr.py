"""CDR encoders and decoders against rosbags' serialiser (and rclpy's, where installed)."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from orientation_estimator.ros import cdr

TS = get_typestore(Stores.ROS2_JAZZY)
Header = TS.types['std_msgs/msg/Header']
Time = TS.types['builtin_interfaces/msg/Time']
Quaternion = TS.types['geometry_msgs/msg/Quaternion']
Vector3 = TS.types['geometry_msgs/msg/Vector3']
Point = TS.types['geometry_msgs/msg/Point']
Pose = TS.types['geometry_msgs/msg/Pose']
PoseCov = TS.types['geometry_msgs/msg/PoseWithCovariance']
Twist = TS.types['geometry_msgs/msg/Twist']
TwistCov = TS.types['geometry_msgs/msg/TwistWithCovariance']
Imu = TS.types['sensor_msgs/msg/Imu']
Mag = TS.types['sensor_msgs/msg/MagneticField']
Odometry = TS.types['nav_msgs/msg/Odometry']

FRAMES = ['', 'a', 'imu', 'imu_link', 'imu_link_x', 'base_link/imu_0123456']


def header(frame, sec=1700000001, nsec=123456789):
    return Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame)


@pytest.mark.parametrize('frame', FRAMES)
def test_imu_roundtrip_against_rosbags(frame, rng):
    v = rng.normal(size=40)
    msg = Imu(header=header(frame), orientation=Quaternion(x=v[0], y=v[1], z=v[2], w=v[3]),
              orientation_covariance=v[4:13], angular_velocity=Vector3(x=v[13], y=v[14], z=v[15]),
              angular_velocity_covariance=v[16:25],
              linear_acceleration=Vector3(x=v[25], y=v[26], z=v[27]),
              linear_acceleration_covariance=v[28:37])
    raw = bytes(TS.serialize_cdr(msg, Imu.__msgtype__))
    d = cdr.decode_imu(raw)
    assert d.stamp_ns == 1700000001123456789 and d.frame_id == frame
    assert d.gyr == tuple(v[13:16]) and d.acc == tuple(v[25:28])
    assert d.gyr_cov0 == v[16] and d.acc_cov == tuple(v[28:37])
    mine = cdr.encode_imu(d.stamp_ns, frame, (v[3], v[0], v[1], v[2]), tuple(v[4:13]),
                          tuple(v[13:16]), tuple(v[16:25]), tuple(v[25:28]), tuple(v[28:37]))
    assert mine == raw


@pytest.mark.parametrize('frame', FRAMES)
def test_mag_decode(frame):
    msg = Mag(header=header(frame, 5, 7), magnetic_field=Vector3(x=1e-5, y=-2e-5, z=3e-5),
              magnetic_field_covariance=np.zeros(9))
    raw = bytes(TS.serialize_cdr(msg, Mag.__msgtype__))
    d = cdr.decode_mag(raw)
    assert d.stamp_ns == 5_000_000_007 and d.frame_id == frame
    assert d.mag == (1e-5, -2e-5, 3e-5)
    assert cdr.encode_mag(5_000_000_007, frame, (1e-5, -2e-5, 3e-5)) == raw


@pytest.mark.parametrize('frame,child', [('odom', 'imu_link'), ('', ''), ('map', 'a'),
                                         ('world_frame', 'base_link_123')])
def test_odometry_encode_against_rosbags(frame, child, rng):
    v = rng.normal(size=90)
    msg = Odometry(header=header(frame, 3, 999999999), child_frame_id=child,
                   pose=PoseCov(pose=Pose(position=Point(x=v[0], y=v[1], z=v[2]),
                                          orientation=Quaternion(x=v[3], y=v[4], z=v[5],
                                                                 w=v[6])),
                                covariance=v[7:43]),
                   twist=TwistCov(twist=Twist(linear=Vector3(x=v[43], y=v[44], z=v[45]),
                                              angular=Vector3(x=v[46], y=v[47], z=v[48])),
                                  covariance=v[49:85]))
    raw = bytes(TS.serialize_cdr(msg, Odometry.__msgtype__))
    mine = cdr.encode_odometry(3_999_999_999, frame, child, tuple(v[0:3]),
                               (v[6], v[3], v[4], v[5]), tuple(v[7:43]), tuple(v[43:46]),
                               tuple(v[46:49]), tuple(v[49:85]))
    assert mine == raw


def test_bad_bytes_raise():
    with pytest.raises(cdr.CdrError):
        cdr.decode_imu(b'\x00\x01\x00\x00' + b'\x00' * 8)
    with pytest.raises(cdr.CdrError):
        cdr.decode_imu(b'\x01\x00\x00\x00' + b'\x00' * 300)


def test_matches_rclpy_serialiser_when_available():
    serialization = pytest.importorskip('rclpy.serialization')
    from sensor_msgs.msg import Imu as RImu
    m = RImu()
    m.header.frame_id = 'imu_link'
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 34
    m.orientation.w = 0.5
    m.orientation.x = 0.5
    m.angular_velocity.z = 1.25
    m.orientation_covariance[0] = -1.0
    raw = serialization.serialize_message(m)
    mine = cdr.encode_imu(12_000_000_034, 'imu_link', (0.5, 0.5, 0.0, 0.0),
                          (-1.0,) + (0.0,) * 8, (0.0, 0.0, 1.25), (0.0,) * 9, (0.0,) * 3,
                          (0.0,) * 9)
    # rclpy leaves padding bytes uninitialised: compare what each side decodes.
    assert len(mine) == len(raw)
    back = serialization.deserialize_message(mine, RImu)
    assert back == m
    d = cdr.decode_imu(raw)
    assert d.stamp_ns == 12_000_000_034 and d.gyr == (0.0, 0.0, 1.25)
