"""Ground truth of any message type: raw decoding, slerp, world and mounting alignment."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from orientation_estimator.ros import cdr

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _header(frame):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=1700000002, nanosec=987654321), frame_id=frame)


def _messages(frame, child, q):
    quat = T['geometry_msgs/msg/Quaternion'](x=q[1], y=q[2], z=q[3], w=q[0])
    pose = T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0),
                                       orientation=quat)
    vec = T['geometry_msgs/msg/Vector3'](x=0.1, y=0.2, z=0.3)
    zeros9, zeros36 = np.zeros(9), np.zeros(36)
    return {
        'geometry_msgs/msg/QuaternionStamped': T['geometry_msgs/msg/QuaternionStamped'](
            header=_header(frame), quaternion=quat),
        'geometry_msgs/msg/PoseStamped': T['geometry_msgs/msg/PoseStamped'](
            header=_header(frame), pose=pose),
        'nav_msgs/msg/Odometry': T['nav_msgs/msg/Odometry'](
            header=_header(frame), child_frame_id=child,
            pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=zeros36),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](
                twist=T['geometry_msgs/msg/Twist'](linear=vec, angular=vec),
                covariance=zeros36)),
        'sensor_msgs/msg/Imu': T['sensor_msgs/msg/Imu'](
            header=_header(frame), orientation=quat, orientation_covariance=zeros9,
            angular_velocity=vec, angular_velocity_covariance=zeros9,
            linear_acceleration=vec, linear_acceleration_covariance=zeros9),
    }


@pytest.mark.parametrize('frame,child', [('', ''), ('w', 'b'), ('world', 'imu_link'),
                                         ('mocap_world_frame', 'x')])
def test_decode_orientation_of_every_type_against_rosbags(frame, child, rng):
    q = rng.normal(size=4)
    for msgtype, msg in _messages(frame, child, q).items():
        raw = bytes(TS.serialize_cdr(msg, msgtype))
        assert cdr.decode_orientation(raw, msgtype) == (1700000002987654321, tuple(q)), msgtype
    with pytest.raises(cdr.CdrError, match='no ground-truth orientation'):
        cdr.decode_orientation(raw, 'sensor_msgs/msg/MagneticField')
    with pytest.raises(cdr.CdrError):
        cdr.decode_orientation(raw[:40], 'sensor_msgs/msg/Imu')
