"""world_frame enu | ned | nwu and declination / yaw_offset, as imu_filter_madgwick has them."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bagtools import imu_raw, mag_raw
from orientation_estimator.ros import cdr
from orientation_estimator.ros.pipeline import Pipeline

T0 = 1_700_000_000_000_000_000
# Axes of each world frame in ENU coordinates (the oracle, written independently).
AXES = {'enu': np.eye(3), 'ned': np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]]),
        'nwu': np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]])}


def run(values):
    p = Pipeline({'model': 'orientation', **values})
    out = None
    for k in range(400):
        ns = T0 + k * 10_000_000
        r = p.on_imu(imu_raw(ns, 'imu', [0.001, -0.002, 0.0005], [0.3, -0.2, 9.8]))
        p.on_mag(mag_raw(ns, 'imu', [12e-6, 15e-6, -40e-6]))
        out = r or out
    _, q_wxyz, cov = cdr.decode_imu_orientation(out[0])
    return Rotation.from_quat(q_wxyz, scalar_first=True).as_matrix(), np.reshape(cov, (3, 3))


@pytest.mark.parametrize('frame', ['ned', 'nwu'])
@pytest.mark.parametrize('declination,yaw_offset', [(0.0, 0.0), (0.2, 0.0), (0.1, -0.4)])
def test_published_orientation_and_covariance_in_the_world_frame(frame, declination,
                                                                 yaw_offset):
    R_enu, P_enu = run({})
    R_w, P_w = run({'world_frame': frame, 'declination': declination,
                    'yaw_offset': yaw_offset})
    C = AXES[frame] @ Rotation.from_euler('z', yaw_offset - declination).as_matrix()
    assert np.allclose(R_w, C @ R_enu, atol=1e-12)
    assert np.allclose(P_w, C @ P_enu @ C.T, rtol=1e-12, atol=1e-20)


def test_declination_turns_the_heading_to_true_north():
    R_mag, _ = run({})
    R_true, _ = run({'declination': math.radians(10.0)})   # magnetic north 10° east of true
    yaw = [Rotation.from_matrix(R).as_euler('ZYX')[0] for R in (R_mag, R_true)]
    assert math.degrees(yaw[1] - yaw[0]) == pytest.approx(-10.0, abs=1e-9)
