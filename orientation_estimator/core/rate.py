r"""The double-integrated quaternion model: ``q`` and ``ω`` as states, the gyroscope measured.

Model ``orientation_rate`` (slide "Kinematic model: double-integrated quaternion"). State
``q_wb``, body rate ``ω`` (rad/s) and gyroscope bias ``b_g``; error state
``[δθ_w (3), δω (3), δb_g (3)]`` (:data:`THETA`, :data:`OMEGA`, :data:`GYRO_BIAS`). The angular
acceleration is white noise ``v`` (density ``angular_acc_noise_density``). No closed form of
the discretised model exists (ω changes within the step), so, as the slides do, ``q`` takes the
ZOH step with ``ω`` held and the noise enters through the chain rule:

:math:`q_{k+1} = q_k \otimes \mathrm{Exp}(T\omega_k),\ \omega_{k+1} = \omega_k + T v_k`, with
the slides' ``G = [T²/4 S̄(q); T I]`` written for the rotation-vector error:
:math:`\delta\theta_{k+1} = \delta\theta_k + T R_{wb}\,\delta\omega_k + \tfrac{T^2}{2} R_{wb} v_k`.

Measurements: the gyroscope ``y = ω + b_g + e`` (``gyro_noise_density``, plus
``gyro_scale_noise`` times the rate), the tilt from the accelerometer and the heading from the
magnetometer as in :mod:`.ekf`, and at rest the zero-rate pseudo-measurement ``ω = 0``
(``rest_rate_std``), through which the gyroscope reads the bias off. With a large angular
acceleration noise the model tends to :class:`~.ekf.OrientationEKF` (gyro as input).
"""

from __future__ import annotations

import math


import numpy as np

from .ekf import Reject, Status
from .error_state import THETA, ErrorStateEKF, rotation_rows, zoh_step

OMEGA = slice(3, 6)
GYRO_BIAS = slice(6, 9)
ERROR_STATES = 9


class OrientationRateEKF(ErrorStateEKF):
    """Quaternion and body-rate EKF (model ``orientation_rate``); same API as the default."""

    N = ERROR_STATES
    W = OMEGA
    BG = GYRO_BIAS

    def __init__(self, params=None) -> None:
        # Rows: gyroscope (3), tilt (2), zero rate (3); H for each combination, built once.
        Hg = np.zeros((8, ERROR_STATES))
        Hg[0:3, OMEGA] = np.eye(3)
        Hg[0:3, GYRO_BIAS] = np.eye(3)
        Hg[3, 0] = Hg[4, 1] = 1.0
        Hg[5:8, OMEGA] = np.eye(3)
        self._rows = {(a, b): Hg[[0, 1, 2] + ([3, 4] if a else []) + ([5, 6, 7] if b else [])]
                      for a in (False, True) for b in (False, True)}
        self._F = np.eye(ERROR_STATES)
        self._dt_cached = math.nan
        super().__init__(params)

    def _discretise(self, dt: float) -> None:
        """Cache the process noise of a step of ``dt`` s (its R-free part and a factor).

        Angular acceleration ``v`` (density σ) through ``G = [T² R; T I]``:
        ``Q_θθ = σ²T³ I``, ``Q_θω = σ²T² R``, ``Q_ωω = σ²T I``; bias random walk on ``b_g``.
        """
        sa = self.params.angular_acc_noise_density ** 2
        d = np.zeros(ERROR_STATES)
        d[THETA] = sa * dt ** 3
        d[OMEGA] = sa * dt
        d[GYRO_BIAS] = self.coef.bias_var * dt
        self._q_diag = d
        self._q_theta_omega = sa * dt * dt
        self._dt_cached = dt

    def set_params(self, params) -> None:
        """Apply new parameters (see :meth:`.OrientationEKF.set_params`)."""
        super().set_params(params)
        self._dt_cached = math.nan

    def _initial_full(self, keep=None) -> np.ndarray:
        p = self.params
        d = np.zeros(ERROR_STATES)
        d[THETA] = (p.init_tilt_std ** 2, p.init_tilt_std ** 2, p.init_heading_std ** 2)
        d[OMEGA] = p.gyro_noise_density ** 2 * 100.0      # one gyro sample's worth at 100 Hz
        d[GYRO_BIAS] = p.gyro_bias_init_std ** 2
        P = np.diag(d)
        if keep is not None:
            P[GYRO_BIAS, GYRO_BIAS] = keep[GYRO_BIAS, GYRO_BIAS]
        return P

    def update_imu(self, t, gyr, acc) -> bool:
        """Process one IMU sample (see :meth:`.OrientationEKF.update_imu`)."""
        r = self._accept_imu(t, gyr, acc)
        if r.__class__ is bool:
            return r
        dt, gx, gy, gz, ax, ay, az, an2 = r
        s, p, co = self.state, self.params, self.coef
        s.t = t
        self.detect_rest(dt, gx, gy, gz, ax, ay, az)

        # Prediction: q with ω held (ZOH step), then F P Fᵀ + G Q_v Gᵀ.
        wx, wy, wz = s.omega
        q0, q1, q2, q3 = zoh_step(s.q, wx, wy, wz, dt)
        s.q = [q0, q1, q2, q3]
        Rw = rotation_rows(q0, q1, q2, q3)
        R = np.array(Rw).reshape(3, 3)
        F = self._F
        if not abs(dt - self._dt_cached) < 1e-9:          # sample times jitter in ns only
            self._discretise(dt)
        F[THETA, OMEGA] = dt * R
        P = F @ s.P_full @ F.T
        P.flat[::ERROR_STATES + 1] += self._q_diag
        cR = self._q_theta_omega * R
        P[THETA, OMEGA] += cR
        P[OMEGA, THETA] += cR.T
        s.P_full = P

        # Measurements: gyroscope, tilt, zero rate at rest, in one update.
        b0, b1, b2 = s.b
        nw2 = wx * wx + wy * wy + wz * wz
        rg = (co.gyro_var + co.scale_var * nw2) / dt
        z = [gx - wx - b0, gy - wy - b1, gz - wz - b2]
        rv = [rg, rg, rg]
        zt = self._tilt_innovation(dt, acc is None, an2, ax, ay, az, *Rw)
        tilt = zt is not None
        if tilt:
            ra = co.acc_var_g2 / dt
            z0, z1 = zt[0], zt[1]
            s00, s01, s11 = P[0, 0] + ra, P[0, 1], P[1, 1] + ra
            nis = float((s11 * z0 * z0 - 2 * s01 * z0 * z1 + s00 * z1 * z1)
                        / (s00 * s11 - s01 * s01))
            if p.acc_gate_chi2 > 0 and nis > p.acc_gate_chi2 and s.status == Status.RUNNING:
                s.counters[Reject.ACC_GATE] += 1
                s.acc_rejected = True
                tilt = False
            else:
                s.acc_nis_sum += nis
                s.acc_updates += 1
                z += [z0, z1]
                rv += [ra, ra]
        rest = s.at_rest and p.rest_updates
        if rest:
            z += [-wx, -wy, -wz]
            rr = p.rest_rate_std ** 2
            rv += [rr, rr, rr]
        dx = self._update(self._rows[(tilt, rest)], np.array(z), np.array(rv))
        if tilt and zt[2] and dx is not None:
            self._tilt_lowpass_correct(dx[0], dx[1])
        self._sync()
        if s.status != Status.RUNNING:
            self._update_status()
        return True
