r"""The slides' quaternion EKF: ``q`` itself in the state, its norm kept by the slides' means.

The norm is kept by projection or by a virtual measurement (slide "Unit quaternions"). Kept to
compare with the default multiplicative filter (:mod:`..models.orientation`);
``bench/norm_handling.py`` runs both on BROAD.

State ``x = [q (4), b_g (3)]``, covariance 7×7 (numpy). Prediction with the gyroscope as input:
:math:`q_{k+1} = \Phi(\omega) q_k`, :math:`F = \begin{bmatrix}\Phi & -\tfrac T2 \bar S(q)\\
0 & I\end{bmatrix}`. The measurements are the multiplicative filter's world-frame tilt and
heading errors, linearised in ``q``: :math:`\delta\theta_w \approx H_q (q - \hat q)` with
:math:`H_q = 2[-\hat q_v \mid \hat q_0 I + [\hat q_v]_\times]`. No low-pass, gates or
disturbance tests: compare it with ``OrientationEKF`` run with ``acc_lowpass_tau = 0`` and
``mag_heading_gate = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from .norm import norm_virtual_measurement, project_quaternion
from ..estimate import Status
from ..models.orientation import OrientationEKF
from ..params import EkfParams
from ..rotation import omega_matrix, quat_to_matrix, skew, xi_matrix

NORM_METHODS = ('projection', 'virtual_measurement')


class AdditiveQuaternionEKF:
    """Additive quaternion EKF with gyro-bias states; ``norm`` one of :data:`NORM_METHODS`."""

    def __init__(self, params: EkfParams, norm: str = 'projection') -> None:
        if norm not in NORM_METHODS:
            raise ValueError(f'norm must be one of {NORM_METHODS}, got {norm!r}')
        self.p, self.norm = params, norm
        self.x = np.array([1.0, 0, 0, 0, 0, 0, 0])
        self.P = np.zeros((7, 7))
        self.t = math.nan
        self.status = Status.UNINITIALISED
        # Rest detection is the multiplicative filter's (same thresholds and low-pass).
        self._rest = OrientationEKF(params)

    def _Hq(self) -> np.ndarray:
        q = self.x[:4]
        H = np.empty((3, 4))
        H[:, 0] = -q[1:]
        H[:, 1:] = q[0] * np.eye(3) + skew(q[1:])
        return 2.0 * H

    def _update(self, H: np.ndarray, z: np.ndarray, r: float) -> None:
        if H.shape[1] == 4:                       # a Jacobian in q only
            H = np.hstack((H, np.zeros((H.shape[0], 3))))
        S = H @ self.P @ H.T + r * np.eye(len(z))
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ z
        IKH = np.eye(7) - K @ H
        self.P = IKH @ self.P @ IKH.T + r * K @ K.T
        if self.norm == 'projection':
            self.x, self.P = project_quaternion(self.x, self.P, slice(0, 4))
        else:
            self.x, self.P = norm_virtual_measurement(self.x, self.P, 1e-9, slice(0, 4))

    def update_imu(self, t: float, gyr, acc) -> None:
        """Process one IMU sample (as :meth:`OrientationEKF.update_imu`)."""
        p = self.p
        gyr, acc = np.asarray(gyr, float), np.asarray(acc, float)
        if self.status == Status.UNINITIALISED:
            self._rest.update_imu(t, gyr, acc)
            self.x[:4] = self._rest.quaternion()
            P = np.zeros((7, 7))
            Hp = np.linalg.pinv(self._Hq())               # δq from δθ, for the prior
            P[:4, :4] = Hp @ np.diag([p.init_tilt_std ** 2, p.init_tilt_std ** 2,
                                      p.init_heading_std ** 2]) @ Hp.T
            P[4:, 4:] = p.gyro_bias_init_std ** 2 * np.eye(3)
            self.P, self.t, self.status = P, t, Status.ALIGNING
            return
        dt = t - self.t
        if not dt > 0:
            return
        self.t = t
        rs = self._rest
        rs.front.detect_rest(dt, *gyr, *acc, list(self.x[4:]))
        w = gyr - self.x[4:]
        half = 0.5 * dt * np.linalg.norm(w)
        sinc = math.sin(half) / half if half > 1e-8 else 1.0
        Phi = math.cos(half) * np.eye(4) + 0.5 * dt * sinc * omega_matrix(w)
        q = self.x[:4]
        F = np.eye(7)
        F[:4, :4] = Phi
        F[:4, 4:] = -0.5 * dt * xi_matrix(q)
        Q = np.zeros((7, 7))
        X = xi_matrix(q)
        Q[:4, :4] = 0.25 * dt * p.gyro_noise_density ** 2 * X @ X.T
        Q[4:, 4:] = p.gyro_bias_random_walk ** 2 * dt * np.eye(3)
        self.x[:4] = Phi @ q
        self.P = F @ self.P @ F.T + Q
        R = quat_to_matrix(self.x[:4])
        u = R @ acc / p.gravity
        if self.status != Status.RUNNING:
            sh = math.hypot(u[0], u[1])
            if sh > 1e-9:
                u[:2] *= math.atan2(sh, u[2]) / sh
        ra = p.acc_noise_density ** 2 / (dt * p.gravity ** 2)
        self._update(self._Hq()[:2], np.array([u[1], -u[0]]), ra)
        if rs.front.state.at_rest:
            H = np.zeros((3, 7))
            H[:, 4:] = np.eye(3)
            self._update(H, gyr - self.x[4:], p.rest_bias_noise_density ** 2 / dt)
        tilt = self._Hq()[:2] @ self.P[:4, :4] @ self._Hq()[:2].T
        if self.status == Status.ALIGNING and np.all(np.diag(tilt) < p.aligned_tilt_std ** 2):
            self.status = Status.RUNNING

    def update_mag(self, t: float, mag) -> None:
        """Fuse one magnetometer sample (heading only, no disturbance tests)."""
        if self.status == Status.UNINITIALISED or not self.p.use_mag:
            return
        m = quat_to_matrix(self.x[:4]) @ np.asarray(mag, float)
        h = math.hypot(m[0], m[1])
        if h < 1e-9:
            return
        dt = 0.0035 if not math.isfinite(self.t) else max(1e-4, self._rest.front.state.dt)
        r = self.p.mag_noise_density ** 2 / (dt * h * h)
        self._update(self._Hq()[2:3], np.array([math.atan2(m[0], m[1])]), r)

    def quaternion(self) -> np.ndarray:
        """Return ``q_wb``, normalised."""
        return self.x[:4] / np.linalg.norm(self.x[:4])
