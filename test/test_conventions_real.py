"""The sign conventions pinned on real data: the bundled BROAD excerpt (always present).

BROAD's ground truth rotates IMU-frame vectors into ENU. Integrating its gyroscope with the
slides' +½S(ω)q from the ground truth must follow the ground truth; the 22-state slide's
-½S(ω)q must not (see orientation_estimator.core.conventions).
"""

import math

import numpy as np
import pytest

from orientation_estimator.tools.bagio import read_recording
from orientation_estimator.core.kinematics import motion as models
from orientation_estimator.core.rotation import (omega_matrix, quat_angle_between,
                                                 quat_to_matrix, quat_zoh_step)
from orientation_estimator.tools.demo import SAMPLE


@pytest.fixture(scope='module')
def rec():
    return read_recording(SAMPLE)


def integrate(q, gyr, dt, sign):
    for w in gyr:
        if sign > 0:
            q = quat_zoh_step(q, w, dt)
        else:
            q = q + dt * (-0.5) * omega_matrix(w) @ q
            q = q / np.linalg.norm(q)
    return q


def test_plus_half_S_follows_the_ground_truth(rec):
    gt = rec.gt_at_imu()
    dt = float(np.median(np.diff(rec.t_imu)))
    n = int(2.0 / dt)
    starts = [int(np.searchsorted(rec.t_imu, a + 1.0)) for a, _ in rec.movement_intervals]
    for i0 in starts:
        assert np.all(np.isfinite(gt[i0])) and np.all(np.isfinite(gt[i0 + n]))
        rotated = math.degrees(quat_angle_between(gt[i0], gt[i0 + n]))
        assert rotated > 30.0          # the sensor really turned in these 2 s
        plus = integrate(gt[i0], rec.gyr[i0 + 1:i0 + n + 1], dt, +1)
        minus = integrate(gt[i0], rec.gyr[i0 + 1:i0 + n + 1], dt, -1)
        assert math.degrees(quat_angle_between(plus, gt[i0 + n])) < 3.0
        assert math.degrees(quat_angle_between(minus, gt[i0 + n])) > rotated / 2


def test_accelerometer_reads_plus_g_up_and_field_points_north(rec):
    gt = rec.gt_at_imu()
    rest = rec.t_imu < rec.movement_intervals[0][0] - 1.0
    ok = rest & np.all(np.isfinite(gt), axis=1)
    up, north = [], []
    for q, a, m in zip(gt[ok][::50], rec.acc[ok][::50], rec.mag[ok][::50]):
        R = quat_to_matrix(q)                  # R_wb: body → ENU
        up.append(R @ a)
        north.append(R @ m)
    up, north = np.mean(up, axis=0), np.mean(north, axis=0)
    assert up[2] > 9.7 and abs(up[0]) < 0.2 and abs(up[1]) < 0.2
    assert north[1] > 0 and abs(math.degrees(math.atan2(north[0], north[1]))) < 5.0
    assert north[2] < 0                          # northern hemisphere: the field dips down
    # The accelerometer model of the slides predicts the same (a = 0, no bias).
    g_w = np.array([0.0, 0.0, -9.81])
    q = gt[ok][0]
    assert np.allclose(models.accelerometer_model(q, np.zeros(3), np.zeros(3), g_w),
                       quat_to_matrix(q).T @ np.array([0, 0, 9.81]))
