"""The 22-state rigid-body EKF (work in progress): stand-still updates bound the drift."""

import numpy as np

from orientation_estimator.core.quaternion import quat_angle_between
from orientation_estimator.core.rigid_body import RigidBodyEKF, RigidBodyParams
from orientation_estimator.sim import SimConfig, simulate


def test_translation_is_still_during_rests():
    rec = simulate(SimConfig(duration=30.0, translation=1.0, seed=1))
    assert np.abs(rec.v_true[rec.at_rest]).max() == 0.0
    dv = np.gradient(rec.v_true, rec.t, axis=0)
    assert np.abs(dv - rec.a_true)[~rec.at_rest].max() < 0.01


def test_stand_still_updates_make_position_drift_10x_smaller():
    # 60 s, a rest every 10 s, accelerometer bias: the slide's claim, cubic vs linear drift.
    rec = simulate(SimConfig(duration=60.0, translation=1.0, rest_every=10.0, rest_length=3.0,
                             acc_bias=(0.05, -0.03, 0.02), seed=2))
    final = {}
    for zupt in (True, False):
        f = RigidBodyEKF(RigidBodyParams(zupt=zupt))
        for k in range(len(rec.t)):
            f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
            f.update_mag(rec.t[k], rec.mag[k])
        final[zupt] = np.linalg.norm(f.position() - (rec.p_true[-1] - rec.p_true[0]))
        if zupt:
            assert f.zupts > 0
            assert np.degrees(quat_angle_between(f.quaternion(), rec.q_true[-1])) < 3.0
            assert np.abs(f.ba - np.array(rec.config.acc_bias)).max() < 0.02
    assert final[True] * 10 < final[False]
