r"""The double-integrated quaternion model: ``q`` and ``ω`` as states, the gyroscope measured.

Model ``orientation_rate`` (slide "Kinematic model: double-integrated quaternion"). State
``q_wb``, body rate ``ω`` (rad/s) and gyroscope bias ``b_g``; error state
``[δθ_w (3), δω (3), δb_g (3)]`` (:data:`THETA`, :data:`OMEGA`, :data:`GYRO_BIAS`). The angular
acceleration is white noise ``v`` (density ``angular_acc_noise_density``). No closed form of
the discretised model exists (ω changes within the step), so, as the slides do, ``q`` takes the
ZOH step with ``ω`` held and the noise enters through the chain rule:

:math:`q_{k+1} = q_k \otimes \mathrm{Exp}(T\omega_k),\ \omega_{k+1} = \omega_k + T v_k,\
\delta\theta_{k+1} = \delta\theta_k + T R_{wb}\,\delta\omega_k + T^2 R_{wb} v_k`.

The slides' ``G = [T²/4 S̄(q); T I]`` would put ``T²/2`` where ``T²`` stands: it models a
gyroscope sampling the rate at the end of the step, while a MEMS gyroscope delivers the mean
rate over the step, which is what turned ``q`` (see :mod:`.conventions`).

Measurements, fused one scalar at a time (equivalent to the stacked update, as the noises are
independent and the Jacobians constant): the gyroscope ``y = ω + b_g + e``
(``gyro_noise_density``, plus ``gyro_scale_noise`` times the rate), the tilt from the
accelerometer and the heading from the magnetometer as in :mod:`.ekf`, and at rest the
zero-rate pseudo-measurement ``ω = 0`` (``rest_rate_std``), through which the gyroscope reads
the bias off. With a large angular acceleration noise the model tends to
:class:`~.ekf.OrientationEKF` (gyro as input).

The 9×9 covariance is 45 Python floats (``state.P_full``, the packed upper triangle) updated by
straight-line code from :mod:`.codegen`; :meth:`OrientationRateEKF.full_covariance` returns it
as an array.
"""

from __future__ import annotations

from operator import itemgetter

import numpy as np

from .codegen import gen_heading, gen_sequence, packed_index
from .ekf import Reject, Status, _inject
from .error_state import THETA, ErrorStateEKF

OMEGA = slice(3, 6)
GYRO_BIAS = slice(6, 9)
ERROR_STATES = 9

_IDX = packed_index(ERROR_STATES)
_ZERO = (0.0,) * ERROR_STATES
# Prediction (F (P + Q̃) Fᵀ, F = I + [T R on (θ, ω)], Q̃ on ω and b_g only) then the gyroscope
# rows ω_j + b_j; the tilt rows δθ_x,
# δθ_y; the zero-rate rows ω_j = 0 at rest. Each group unpacks and packs P once.
_predict_gyro = gen_sequence(ERROR_STATES, 'predict_gyro', [(3, 6), (4, 7), (5, 8)],
                             predict=((0, 1, 2), (3, 4, 5), (3, 4, 5, 6, 7, 8)))
_tilt = gen_sequence(ERROR_STATES, 'tilt', [(0,), (1,)])
_still = gen_sequence(ERROR_STATES, 'still', [(3,), (4,), (5,)])
_heading_prior, _heading_fuse = gen_heading(ERROR_STATES, consider=(0, 1))
_pick_21 = itemgetter(*[_IDX[a][b] for i, a in enumerate((0, 1, 2, 6, 7, 8))
                        for b in (0, 1, 2, 6, 7, 8)[i:]])                # [δθ, δb_g] block
_pick_w = itemgetter(*[_IDX[3 + i][3 + j] for i in range(3) for j in range(3)])


def _pack(P: np.ndarray) -> tuple[float, ...]:
    return tuple(float(P[i, j]) for i in range(ERROR_STATES) for j in range(i, ERROR_STATES))


class OrientationRateEKF(ErrorStateEKF):
    """Quaternion and body-rate EKF (model ``orientation_rate``); same API as the default."""

    N = ERROR_STATES
    W = OMEGA
    BG = GYRO_BIAS

    def _discretise(self, dt: float) -> None:
        """Cache the process noise of a step of ``dt`` s as ``Q̃`` on ``δω``, ``δb_g``.

        ``F (P + Q̃) Fᵀ = F P Fᵀ + Q`` for the rotational noise of :meth:`_rotation_noise` (see
        :meth:`.RigidBodyEKF._discretise`): the rate steps at the start of the step, is held.
        """
        _, qw, qb, _ = self._rotation_noise(dt)
        self._q_diag = (qw,) * 3 + (qb,) * 3
        self._dt_cached = dt

    def _initial_full(self, keep=None) -> tuple[float, ...]:
        p = self.params
        d = np.zeros(ERROR_STATES)
        d[THETA] = (p.init_tilt_std ** 2, p.init_tilt_std ** 2, p.init_heading_std ** 2)
        d[OMEGA] = p.gyro_noise_density ** 2 * 100.0      # one gyro sample's worth at 100 Hz
        d[GYRO_BIAS] = p.gyro_bias_init_std ** 2
        P = np.diag(d)
        if keep is not None:
            P[GYRO_BIAS, GYRO_BIAS] = self._unpack(keep)[GYRO_BIAS, GYRO_BIAS]
        return _pack(P)

    @staticmethod
    def _unpack(P: tuple[float, ...]) -> np.ndarray:
        return np.array([[P[_IDX[i][j]] for j in range(ERROR_STATES)]
                         for i in range(ERROR_STATES)])

    def _sync(self) -> None:
        self.state.P = _pick_21(self.state.P_full)

    def full_covariance(self) -> np.ndarray:
        """Return the whole error-state covariance (9 × 9: δθ_w, δω, δb_g)."""
        return self._unpack(self.state.P_full)

    def rate_covariance(self) -> np.ndarray:
        """Return the covariance of the body-rate estimate, (rad/s)²."""
        return np.array(_pick_w(self.state.P_full)).reshape(3, 3)

    def rate_covariance_flat(self) -> tuple[float, ...]:
        """Return :meth:`rate_covariance` row-major as 9 floats (for the messages)."""
        return _pick_w(self.state.P_full)

    def _heading_prior(self, jx: float, jy: float) -> float:
        h, hph = _heading_prior(self.state.P_full, jx, jy)
        self._hf = h
        return hph

    def _heading_fuse(self, z: float, sv: float) -> float:
        s = self.state
        h = self._hf
        w = 1.0 / sv
        s.P_full = _heading_fuse(s.P_full, h, w)
        g = z * w
        _, _, d2, d3, d4, d5, d6, d7, d8 = h
        q0, q1, q2, q3 = s.q
        s.q = list(_inject(q0, q1, q2, q3, 0.0, 0.0, d2 * g))
        o, b = s.omega, s.b
        s.omega = [o[0] + d3 * g, o[1] + d4 * g, o[2] + d5 * g]
        s.b = [b[0] + d6 * g, b[1] + d7 * g, b[2] + d8 * g]
        self._sync()
        return d2 * g

    def update_imu(self, t, gyr, acc) -> bool:
        """Process one IMU sample (see :meth:`.OrientationEKF.update_imu`)."""
        r = self._propagate_attitude(t, gyr, acc)
        if r.__class__ is bool:
            return r
        (dt, gx, gy, gz, ax, ay, az, an2), (wx, wy, wz), (q0, q1, q2, q3), Rw = r
        s, p, co = self.state, self.params, self.coef

        # Prediction (F (P + Q̃) Fᵀ, F = I + [T R on (θ, ω)]) and the gyroscope rows in one
        # generated step, then the other rows. Scalar updates in sequence: D accumulates the
        # error-state correction, so each innovation is taken at the state corrected so far.
        b0, b1, b2 = s.b
        rg = (co.gyro_var + co.scale_var * (wx * wx + wy * wy + wz * wz)) / dt
        P, D = _predict_gyro(s.P_full, _ZERO, (gx - wx - b0, gy - wy - b1, gz - wz - b2), rg,
                             Rw, dt, self._q_diag)
        zt = self._tilt_innovation(dt, acc is None, an2, ax, ay, az, *Rw)
        if zt is not None:
            ra = co.acc_var_g2 / dt
            z0, z1 = zt[0] - D[0], zt[1] - D[1]
            i00, i01, i11 = P[0] + ra, P[1], P[9] + ra          # S of the tilt pair
            nis = (i11 * z0 * z0 - 2 * i01 * z0 * z1 + i00 * z1 * z1) / (i00 * i11 - i01 * i01)
            if p.acc_gate_chi2 > 0 and nis > p.acc_gate_chi2 and s.status == Status.RUNNING:
                s.counters[Reject.ACC_GATE] += 1
                s.acc_rejected = True
                zt = None
            else:
                s.acc_nis_sum += nis
                s.acc_updates += 1
                P, D = _tilt(P, D, (zt[0], zt[1]), ra)
        if s.at_rest and p.rest_updates:
            P, D = _still(P, D, (-wx, -wy, -wz), p.rest_rate_std ** 2)
        s.P_full = P
        s.q = list(_inject(q0, q1, q2, q3, D[0], D[1], D[2]))
        s.omega = [wx + D[3], wy + D[4], wz + D[5]]
        s.b = [b0 + D[6], b1 + D[7], b2 + D[8]]
        if zt is not None and zt[2]:
            self._tilt_lowpass_correct(D[0], D[1])
        self._sync()
        if s.status != Status.RUNNING:
            self._update_status()
        return True
