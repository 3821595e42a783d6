"""The slides' additive quaternion EKF (used for the norm-handling comparison)."""

import numpy as np
import pytest

from orientation_estimator.core.kinematics.additive import AdditiveQuaternionEKF
from orientation_estimator.core import EkfParams
from orientation_estimator.core.rotation import quat_angle_between
from orientation_estimator.tools.sim import SimConfig, simulate


@pytest.mark.parametrize('norm', ['projection', 'virtual_measurement'])
def test_additive_filter_keeps_the_norm_and_tracks(norm):
    rec = simulate(SimConfig(duration=20.0, seed=11))
    f = AdditiveQuaternionEKF(EkfParams(acc_lowpass_tau=0.0, mag_heading_gate=0.0,
                                        init_heading_std=0.5), norm)
    err = []
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
        f.update_mag(rec.t[k], rec.mag[k])
        assert abs(np.linalg.norm(f.x[:4]) - 1.0) < 1e-4
        err.append(quat_angle_between(f.quaternion(), rec.q_true[k]))
    late = np.degrees(np.array(err))[rec.t > 10]
    # The virtual measurement tracks worse: 1.7-6.2 deg over seeds 11-13 on either simulator
    # (projection 0.2-0.7); the former limit of 2 deg for both passed seed 11 by 0.2 deg.
    assert np.sqrt(np.mean(late ** 2)) < {'projection': 1.0, 'virtual_measurement': 3.0}[norm]
    assert np.linalg.eigvalsh(f.P).min() > -1e-12


def test_unknown_norm_method():
    with pytest.raises(ValueError, match='norm'):
        AdditiveQuaternionEKF(EkfParams(), 'renormalise')
