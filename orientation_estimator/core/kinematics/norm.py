r"""The unit-norm constraint of an additive quaternion state (slide "Unit quaternions").

Projection or a virtual measurement; :mod:`.additive` runs a filter with each.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import conventions as cv
from ..rotation import quat_normalize

Array = NDArray[np.float64]


def project_quaternion(x: ArrayLike, P: ArrayLike, qslice: slice = cv.Q) -> tuple[Array, Array]:
    r"""Normalise the quaternion part of ``x`` and map the covariance through the projection.

    :math:`q \leftarrow q/\|q\|`, :math:`P \leftarrow J P J^T` with
    :math:`J = (I_4 - \hat q\hat q^T)/\|q\|` on the quaternion block (slide "Unit quaternions").
    """
    x = np.array(x, dtype=float)
    P = np.array(P, dtype=float)
    q = x[qslice]
    n = float(np.linalg.norm(q))
    qn = quat_normalize(q)
    J = np.eye(len(x))
    J[qslice, qslice] = (np.eye(4) - np.outer(qn, qn)) / n
    x[qslice] = qn
    P = J @ P @ J.T
    return x, 0.5 * (P + P.T)


def norm_virtual_measurement(x: ArrayLike, P: ArrayLike, r: float = 1e-6,
                             qslice: slice = cv.Q) -> tuple[Array, Array]:
    r"""Apply the virtual measurement :math:`1 = q^T q + e,\ e \sim N(0, r)` by one EKF update.

    ``H = 2 q^T`` on the quaternion block (slide "Unit quaternions"). A small ``r`` pulls the
    norm to 1 and removes the covariance along ``q``; ``r`` is dimensionless.
    """
    x = np.array(x, dtype=float)
    P = np.array(P, dtype=float)
    q = x[qslice]
    H = np.zeros(len(x))
    H[qslice] = 2.0 * q
    s = float(H @ P @ H) + r
    K = P @ H / s
    x = x + K * (1.0 - float(q @ q))
    IKH = np.eye(len(x)) - np.outer(K, H)
    P = IKH @ P @ IKH.T + r * np.outer(K, K)
    return x, 0.5 * (P + P.T)
