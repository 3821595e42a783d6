"""BROAD's metrics against closed forms: the heading offset removed, the 2σ tilt coverage."""

import numpy as np
from scipy.spatial.transform import Rotation

from orientation_estimator.eval.metrics import (broad_metrics, inclination_within_2sigma,
                                                remove_heading_offset)


def _wxyz(r: Rotation) -> np.ndarray:
    return r.as_quat()[:, [3, 0, 1, 2]]


def test_the_heading_offset_removed_is_the_one_between_estimate_and_truth():
    truth = Rotation.random(500, random_state=3)
    est = Rotation.from_rotvec([0.0, 0.0, 0.4]) * truth              # turned about world up
    q_gt, q_est = _wxyz(truth), _wxyz(est)
    q_est[::2] *= -1.0                                                # either sign
    fixed = Rotation.from_quat(remove_heading_offset(q_est, q_gt)[:, [1, 2, 3, 0]])
    assert (fixed * truth.inv()).magnitude().max() < 1e-9
    assert broad_metrics(q_est, q_gt)['total'] > 22.0                 # 0.4 rad = 22.9°
    assert broad_metrics(q_est, q_gt, remove_heading=True)['total'] < 1e-6


def test_the_2sigma_share_of_gaussian_tilt_errors_is_95_4_percent():
    """Tilt errors drawn from the covariance they are scored against: χ²(2) ≤ 6.18 is 95.45 %."""
    rng = np.random.default_rng(5)
    n = 40000
    cov = np.array([[4e-4, 3e-4], [3e-4, 9e-4]])                     # rad², correlated x, y
    d = rng.multivariate_normal([0.0, 0.0], cov, size=n)
    truth = Rotation.random(n, random_state=6)
    est = Rotation.from_rotvec(np.c_[-d, np.zeros(n)]) * truth       # q_true = Exp(δθ) q_est
    q_est = _wxyz(est)
    q_est[::3] *= -1.0
    share = inclination_within_2sigma(q_est, _wxyz(truth), np.tile(cov, (n, 1, 1)))
    assert abs(share - (1.0 - np.exp(-6.18 / 2.0))) < 0.005, share   # σ of the share: 0.001
    swapped = np.tile(cov * [[1.0, -1.0], [-1.0, 1.0]], (n, 1, 1))    # the correlation's sign
    assert inclination_within_2sigma(q_est, _wxyz(truth), swapped) < 0.93
