r"""BROAD's orientation-error metrics (Laidig et al. 2021), on ``q = [w, x, y, z]`` arrays.

For an estimate and a ground truth, both body → ENU, the error quaternion in the earth frame is
:math:`e = q_{est} \otimes q_{gt}^*`; total error :math:`2\arccos|e_w|`, heading error
:math:`2\arctan|e_z/e_w|`, inclination error :math:`2\arccos\sqrt{e_w^2 + e_z^2}` (rad).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..core.rotation import quat_conj_batch, quat_mul_batch

Array = NDArray[np.float64]


def error_quaternion(q_est: Array, q_gt: Array) -> Array:
    """Return ``q_est ⊗ q_gt*`` row-wise, (N, 4)."""
    conj = quat_conj_batch(q_gt)
    return quat_mul_batch(np.asarray(q_est, dtype=float), np.asarray(conj, dtype=float))


def error_angles(q_est: Array, q_gt: Array) -> tuple[Array, Array, Array]:
    """Return ``(total, heading, inclination)`` errors in rad, each (N,)."""
    e = error_quaternion(q_est, q_gt)
    w, z = np.abs(e[:, 0]), e[:, 3]
    total = 2.0 * np.arccos(np.clip(w, 0.0, 1.0))
    heading = 2.0 * np.arctan(np.abs(z) / np.maximum(w, 1e-300))
    incl = 2.0 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + z ** 2), 0.0, 1.0))
    return total, heading, incl


def remove_heading_offset(q_est: Array, q_gt: Array, mask: Array | None = None) -> Array:
    """Return ``q_est`` turned about the world vertical by the one offset that best fits ``q_gt``.

    The offset is the mean heading of the error quaternions (over ``mask``), as in BROAD's 6D
    evaluation.
    """
    e = error_quaternion(q_est, q_gt)
    if mask is not None:
        e = e[mask]
    e = e[np.all(np.isfinite(e), axis=1)]
    # Heading part of each error: rotation about z with angle 2 atan2(e_z, e_w).
    ang = 2.0 * np.arctan2(e[:, 3], e[:, 0])
    offset = float(np.arctan2(np.mean(np.sin(ang)), np.mean(np.cos(ang))))
    corr = np.array([np.cos(-offset / 2), 0.0, 0.0, np.sin(-offset / 2)])
    return quat_mul_batch(np.tile(corr, (len(q_est), 1)), np.asarray(q_est, dtype=float))


def rmse_deg(err: Array, mask: Array | None = None) -> float:
    """Return the RMSE in degrees over the finite values of ``err`` (rad) inside ``mask``."""
    e = err if mask is None else err[mask]
    e = e[np.isfinite(e)]
    return float(np.degrees(np.sqrt(np.mean(e ** 2)))) if len(e) else float('nan')


def broad_metrics(q_est: Array, q_gt: Array, mask: Array | None = None,
                  remove_heading: bool = False) -> dict[str, float]:
    """Return total/heading/inclination RMSE (deg) over ``mask``, optionally heading-aligned."""
    ok = np.all(np.isfinite(q_gt), axis=1) & np.all(np.isfinite(q_est), axis=1)
    m = ok if mask is None else (ok & mask)
    if remove_heading:
        q_est = remove_heading_offset(q_est, q_gt, m)
    total, heading, incl = error_angles(q_est, q_gt)
    return {'total': rmse_deg(total, m), 'heading': rmse_deg(heading, m),
            'inclination': rmse_deg(incl, m)}


def inclination_within_2sigma(q_est: Array, q_gt: Array, cov_xy: Array,
                              mask: Array | None = None) -> float:
    """Return the share of samples whose tilt error lies inside the 2σ (95.4 %) ellipse.

    The tilt error is the world x/y part of ``Log(q_gt ⊗ q_est*)``, the EKF's error-state
    convention; ``cov_xy`` is (N, 2, 2) in rad². The chi-square(2) bound for 95.4 % is 6.18.
    """
    e = error_quaternion(q_gt, q_est)            # q_true = Exp(δθ) ⊗ q_est
    e = e * np.sign(e[:, :1] + 1e-300)
    d = 2.0 * e[:, 1:3]                          # small-angle rotation vector, x and y
    ok = np.all(np.isfinite(d), axis=1) & np.all(np.isfinite(cov_xy.reshape(-1, 4)), axis=1)
    if mask is not None:
        ok &= mask
    d, c = d[ok], cov_xy[ok]
    det = c[:, 0, 0] * c[:, 1, 1] - c[:, 0, 1] ** 2
    m2 = (c[:, 1, 1] * d[:, 0] ** 2 - 2 * c[:, 0, 1] * d[:, 0] * d[:, 1]
          + c[:, 0, 0] * d[:, 1] ** 2) / det
    return float(np.mean(m2 <= 6.18)) if len(m2) else float('nan')
