r"""The slides' 22-state rigid-body model as an error-state EKF (work in progress, issue 5).

Nominal state ``p, v, a`` (world, m, m/s, m/s²), ``q_wb``, ``ω`` (body, rad/s), ``b_acc``,
``b_gyro``: the 22 states of slide "Rigid body kinematics", with ``q`` handled multiplicatively,
so the error state has 21 entries (:data:`ERR`). Prediction: the exact ZOH of the triple
integrator and the closed-form quaternion step with ω held; noise: jerk on ``a``, angular
acceleration on ``ω``, random walks on the biases (the slides' noise structure). Every IMU sample
is a measurement: ``y_gyro = ω + b_gyro``, ``y_acc = R_wb^T (a - g_w) + b_acc``; the
magnetometer corrects heading as in :mod:`.ekf`. At rest (the same detector as :mod:`.ekf`)
zero-velocity, zero-rate and zero-acceleration pseudo-measurements bound the dead-reckoning
drift (slide "Stand-still detection").

Error-state convention: ``q_true = Exp(δθ_w) ⊗ q``, so over one step
``δθ' = δθ + T R_wb δω``. Not yet selectable in the node; the Python API is complete.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conventions import GRAVITY
from .ekf import EkfParams, OrientationEKF, Status
from .quaternion import quat_mul, quat_to_matrix, skew

Array = NDArray[np.float64]

P_, V_, A_, TH, W_, BA, BG = (slice(3 * k, 3 * k + 3) for k in range(7))
ERR = 21
"""Error-state size: δp, δv, δa, δθ_w, δω, δb_acc, δb_gyro (3 each)."""


@dataclass
class RigidBodyParams:
    """Noise densities (per axis) and priors of the rigid-body model, SI units."""

    jerk_density: float = 10.0           # m/s³/√Hz, drives a
    angular_acc_density: float = 20.0    # rad/s²/√Hz, drives ω
    acc_bias_walk: float = 1e-4          # m/s²/√s
    gyro_bias_walk: float = 1e-5         # rad/s/√s
    gyro_noise_density: float = 0.004    # rad/s/√Hz, the gyroscope as a measurement
    acc_noise_density: float = 0.05      # m/s²/√Hz, the accelerometer as a measurement
    mag_noise_density: float = 2e-6      # T/√Hz, heading only
    zupt: bool = True                    # stand-still pseudo-measurements
    zupt_std: float = 0.01               # m/s, rad/s, m/s²: their standard deviation
    init_velocity_std: float = 0.1       # m/s
    init_acc_std: float = 1.0            # m/s²
    init_tilt_std: float = 0.5           # rad
    init_heading_std: float = math.pi    # rad
    acc_bias_init_std: float = 0.1       # m/s²
    gyro_bias_init_std: float = 0.01     # rad/s
    gravity: float = GRAVITY             # m/s²
    use_mag: bool = True


class RigidBodyEKF:
    """Feed :meth:`update_imu` and :meth:`update_mag`; read pose, velocity and covariances."""

    def __init__(self, params: RigidBodyParams | None = None) -> None:
        self.p = params or RigidBodyParams()
        self.x_p, self.x_v, self.x_a = np.zeros(3), np.zeros(3), np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.w, self.ba, self.bg = np.zeros(3), np.zeros(3), np.zeros(3)
        self.P = np.zeros((ERR, ERR))
        self.t = math.nan
        self.status = Status.UNINITIALISED
        self.g_w = np.array([0.0, 0.0, -self.p.gravity])
        # The stand-still detector of the orientation filter (same thresholds).
        self._rest = OrientationEKF(EkfParams(use_mag=False))
        self.zupts = 0

    def _init(self, t: float, gyr: Array, acc: Array) -> None:
        self._rest.update_imu(t, gyr, acc)
        self.q = self._rest.quaternion()
        p = self.p
        d = np.zeros(ERR)
        d[P_] = 1e-6
        d[V_] = p.init_velocity_std ** 2
        d[A_] = p.init_acc_std ** 2
        d[TH] = (p.init_tilt_std ** 2, p.init_tilt_std ** 2, p.init_heading_std ** 2)
        d[W_] = 0.1 ** 2
        d[BA] = p.acc_bias_init_std ** 2
        d[BG] = p.gyro_bias_init_std ** 2
        self.P = np.diag(d)
        self.w = np.asarray(gyr, float).copy()
        self.t, self.status = t, Status.ALIGNING

    def _correct(self, dx: Array) -> None:
        self.x_p += dx[P_]
        self.x_v += dx[V_]
        self.x_a += dx[A_]
        h = 0.5 * dx[TH]
        self.q = quat_mul(np.array([1.0, h[0], h[1], h[2]]), self.q)
        self.q /= np.linalg.norm(self.q)
        self.w += dx[W_]
        self.ba += dx[BA]
        self.bg += dx[BG]

    def _update(self, H: Array, z: Array, r: Array) -> None:
        PHt = self.P @ H.T
        S = H @ PHt + np.diag(r)
        K = np.linalg.solve(S, PHt.T).T
        self._correct(K @ z)
        IKH = np.eye(ERR) - K @ H
        self.P = IKH @ self.P @ IKH.T + (K * r) @ K.T

    def predict(self, dt: float) -> None:
        """Advance the state and covariance by ``dt`` seconds."""
        p = self.p
        self.x_p += self.x_v * dt + 0.5 * dt * dt * self.x_a
        self.x_v += self.x_a * dt
        ang = np.linalg.norm(self.w) * dt
        axis = self.w / np.linalg.norm(self.w) if ang > 1e-12 else np.zeros(3)
        dq = np.concatenate(([math.cos(ang / 2)], math.sin(ang / 2) * axis))
        self.q = quat_mul(self.q, dq)
        self.q /= np.linalg.norm(self.q)
        R = quat_to_matrix(self.q)
        I3 = np.eye(3)
        F = np.eye(ERR)
        F[P_, V_] = dt * I3
        F[P_, A_] = 0.5 * dt * dt * I3
        F[V_, A_] = dt * I3
        F[TH, W_] = dt * R
        Q = np.zeros((ERR, ERR))
        qj = p.jerk_density ** 2
        T2, T3, T4, T5 = dt ** 2, dt ** 3, dt ** 4, dt ** 5
        blocks = ((P_, P_, T5 / 20), (P_, V_, T4 / 8), (P_, A_, T3 / 6), (V_, V_, T3 / 3),
                  (V_, A_, T2 / 2), (A_, A_, dt))
        for a, b, c in blocks:
            Q[a, b] = qj * c * I3
            Q[b, a] = qj * c * I3
        qw = p.angular_acc_density ** 2
        Q[W_, W_] = qw * dt * I3
        Q[TH, TH] = qw * T3 / 3 * I3
        Q[TH, W_] = qw * T2 / 2 * R
        Q[W_, TH] = Q[TH, W_].T
        Q[BA, BA] = p.acc_bias_walk ** 2 * dt * I3
        Q[BG, BG] = p.gyro_bias_walk ** 2 * dt * I3
        self.P = F @ self.P @ F.T + Q

    def update_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike) -> bool:
        """Predict to ``t`` (s) and fuse one gyroscope (rad/s) and accelerometer (m/s²) sample."""
        gyr, acc = np.asarray(gyr, float), np.asarray(acc, float)
        if not (np.all(np.isfinite(gyr)) and np.all(np.isfinite(acc)) and math.isfinite(t)):
            return False
        if self.status == Status.UNINITIALISED:
            self._init(t, gyr, acc)
            return True
        dt = t - self.t
        if not dt > 0:
            return False
        self.t = t
        rs = self._rest
        rs.state.b = list(self.bg)
        rs.detect_rest(dt, *gyr, *acc)
        self.predict(dt)
        p = self.p
        R = quat_to_matrix(self.q)
        u = self.x_a - self.g_w
        H = np.zeros((6, ERR))
        H[0:3, W_] = np.eye(3)
        H[0:3, BG] = np.eye(3)
        H[3:6, TH] = R.T @ skew(u)
        H[3:6, A_] = R.T
        H[3:6, BA] = np.eye(3)
        z = np.concatenate((gyr - (self.w + self.bg), acc - (R.T @ u + self.ba)))
        r = np.concatenate((np.full(3, p.gyro_noise_density ** 2 / dt),
                            np.full(3, p.acc_noise_density ** 2 / dt)))
        self._update(H, z, r)
        if p.zupt and rs.state.at_rest:
            H = np.zeros((9, ERR))
            H[0:3, V_] = np.eye(3)
            H[3:6, W_] = np.eye(3)
            H[6:9, A_] = np.eye(3)
            z = -np.concatenate((self.x_v, self.w, self.x_a))
            self._update(H, z, np.full(9, p.zupt_std ** 2))
            self.zupts += 1
        if self.status == Status.ALIGNING and np.all(np.diag(self.P)[9:11] < (3 * math.pi
                                                                              / 180) ** 2):
            self.status = Status.RUNNING
        return True

    def update_mag(self, t: float, mag: ArrayLike) -> bool:
        """Fuse one magnetometer sample (T) as a heading measurement."""
        if not self.p.use_mag or self.status == Status.UNINITIALISED:
            return False
        m = quat_to_matrix(self.q) @ np.asarray(mag, float)
        h = math.hypot(m[0], m[1])
        if h < 1e-9 or not np.all(np.isfinite(m)):
            return False
        H = np.zeros((1, ERR))
        H[0, 11] = 1.0
        dt = self._rest.state.dt
        self._update(H, np.array([math.atan2(m[0], m[1])]),
                     np.array([self.p.mag_noise_density ** 2 / (dt * h * h)]))
        return True

    def quaternion(self) -> Array:
        """Return ``q_wb`` ``[w, x, y, z]``."""
        return self.q.copy()

    def position(self) -> Array:
        """Return where the body is (m, world), relative to the start."""
        return self.x_p.copy()

    def velocity(self) -> Array:
        """Return how fast the body moves (m/s, world)."""
        return self.x_v.copy()
