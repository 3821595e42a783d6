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
accelerometer and the heading from the magnetometer as in :mod:`.orientation`, and at rest the
zero-rate pseudo-measurement ``ω = 0`` (``rest_rate_std``), through which the gyroscope reads
the bias off. With a large angular acceleration noise the model tends to
:class:`~.orientation.OrientationEKF` (gyro as input).

The 9×9 covariance is 45 Python floats (``state.P``, the packed upper triangle) updated by
straight-line code from :mod:`..codegen`; :meth:`OrientationRateEKF.full_covariance` returns it
as an array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import itemgetter

import numpy as np

from .common import propagate_attitude, rotation_noise
from ..codegen import gen_heading, gen_sequence, packed_index
from ..estimate import Estimate, Reject, Status
from ..filter import Filter
from ..rotation import from_up, inject

THETA = slice(0, 3)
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
_pick_att = itemgetter(_IDX[0][0], _IDX[0][1], _IDX[0][2], _IDX[1][1], _IDX[1][2],
                       _IDX[2][2])                                  # δθ block, upper triangle
_pick_w = itemgetter(*[_IDX[3 + i][3 + j] for i in range(3) for j in range(3)])


def _pack(P: np.ndarray) -> tuple[float, ...]:
    return tuple(float(P[i, j]) for i in range(ERROR_STATES) for j in range(i, ERROR_STATES))


@dataclass
class RateState:
    """The nominal state and its packed 9×9 covariance."""

    q: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])   # q_wb
    b: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])        # rad/s
    omega: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])    # rad/s, the state
    P: tuple[float, ...] = ()             # 45 floats: packed [δθ_w, δω, δb_g] covariance


class OrientationRateEKF(Filter):
    """Quaternion and body-rate EKF (model ``orientation_rate``)."""

    state: RateState

    def __init__(self, params=None) -> None:
        self.dt_cached = math.nan
        super().__init__(params)

    def set_params(self, params) -> None:
        """Apply new parameters (see :meth:`.Filter.set_params`)."""
        super().set_params(params)
        self.dt_cached = math.nan            # the cached discretisation is stale

    def discretise(self, dt: float) -> None:
        """Cache the process noise of a step of ``dt`` s as ``Q̃`` on ``δω``, ``δb_g``.

        ``F (P + Q̃) Fᵀ = F P Fᵀ + Q`` for the rotational noise of :func:`.rotation_noise` (see
        :meth:`.RigidBodyEKF.discretise`): the rate steps at the start of the step, is held.
        """
        _, qw, qb, _ = rotation_noise(self.params, self.front.coef, dt)
        self._q_diag = (qw,) * 3 + (qb,) * 3
        self.dt_cached = dt

    def _initial_state(self) -> RateState:
        return RateState(b=list(self.params.gyro_bias_init), P=self._initial_full())

    def align(self, t, gyr, acc) -> None:
        """Attitude from the first accelerometer sample, rate from the gyroscope; wide P."""
        s = self.state
        s.q = from_up(*acc)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]
        s.P = self._initial_full()

    def realign(self, t, gyr, acc) -> None:
        """After a gap: keep q and the bias (and its variance), widen the rest."""
        s = self.state
        s.P = self._initial_full(keep=s.P)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]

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

    def full_covariance(self) -> np.ndarray:
        """Return the whole error-state covariance (9 × 9: δθ_w, δω, δb_g)."""
        return self._unpack(self.state.P)

    def rate_covariance(self) -> np.ndarray:
        """Return the covariance of the body-rate estimate, (rad/s)²."""
        return np.array(_pick_w(self.state.P)).reshape(3, 3)

    def estimate(self) -> Estimate:
        """Return the estimate; the rate and its covariance are states here."""
        s, fs = self.state, self.front.state
        q, w, b = s.q, s.omega, s.b
        return Estimate(fs.t, fs.status, (q[0], q[1], q[2], q[3]), _pick_att(s.P),
                        (w[0], w[1], w[2]), _pick_w(s.P), (b[0], b[1], b[2]), fs.at_rest)

    def attitude_variances(self) -> tuple[float, float, float]:
        """Return the attitude-error variances about world x, y, z (rad²)."""
        P = self.state.P
        return P[0], P[9], P[17]

    def attitude_cov_rows(self) -> tuple[tuple[float, ...], ...]:
        """Return the 3×3 attitude covariance as rows."""
        P = self.state.P
        return ((P[0], P[1], P[2]), (P[1], P[9], P[10]), (P[2], P[10], P[17]))

    def heading_prior(self, jx: float, jy: float) -> float:
        h, hph = _heading_prior(self.state.P, jx, jy)
        self._hf = h
        return hph

    def heading_fuse(self, z: float, sv: float) -> float:
        s = self.state
        h = self._hf
        w = 1.0 / sv
        s.P = _heading_fuse(s.P, h, w)
        g = z * w
        _, _, d2, d3, d4, d5, d6, d7, d8 = h
        q0, q1, q2, q3 = s.q
        s.q = list(inject(q0, q1, q2, q3, 0.0, 0.0, d2 * g))
        o, b = s.omega, s.b
        s.omega = [o[0] + d3 * g, o[1] + d4 * g, o[2] + d5 * g]
        s.b = [b[0] + d6 * g, b[1] + d7 * g, b[2] + d8 * g]
        return d2 * g

    def update_imu(self, t, gyr, acc) -> bool:
        """Process one IMU sample (see :meth:`.Filter.update_imu`)."""
        r = propagate_attitude(self, t, gyr, acc)
        if r.__class__ is bool:
            return r
        (dt, gx, gy, gz, ax, ay, az, an2), (wx, wy, wz), (q0, q1, q2, q3), Rw = r
        fe = self.front
        s, fs, p, co = self.state, fe.state, self.params, fe.coef

        # Prediction (F (P + Q̃) Fᵀ, F = I + [T R on (θ, ω)]) and the gyroscope rows in one
        # generated step, then the other rows. Scalar updates in sequence: D accumulates the
        # error-state correction, so each innovation is taken at the state corrected so far.
        b0, b1, b2 = s.b
        rg = (co.gyro_var + co.scale_var * (wx * wx + wy * wy + wz * wz)) / dt
        P, D = _predict_gyro(s.P, _ZERO, (gx - wx - b0, gy - wy - b1, gz - wz - b2), rg,
                             Rw, dt, self._q_diag)
        zt = fe.tilt_innovation(dt, acc is None, an2, ax, ay, az, *Rw)
        if zt is not None:
            ra = co.acc_var_g2 / dt
            z0, z1 = zt[0] - D[0], zt[1] - D[1]
            i00, i01, i11 = P[0] + ra, P[1], P[9] + ra          # S of the tilt pair
            nis = (i11 * z0 * z0 - 2 * i01 * z0 * z1 + i00 * z1 * z1) / (i00 * i11 - i01 * i01)
            if p.acc_gate_chi2 > 0 and nis > p.acc_gate_chi2 and fs.status == Status.RUNNING:
                fs.counters[Reject.ACC_GATE] += 1
                fs.acc_rejected = True
                zt = None
            else:
                fs.acc_nis_sum += nis
                fs.acc_updates += 1
                P, D = _tilt(P, D, (zt[0], zt[1]), ra)
        if fs.at_rest and p.rest_updates:
            P, D = _still(P, D, (-wx, -wy, -wz), p.rest_rate_std ** 2)
        s.P = P
        s.q = list(inject(q0, q1, q2, q3, D[0], D[1], D[2]))
        s.omega = [wx + D[3], wy + D[4], wz + D[5]]
        s.b = [b0 + D[6], b1 + D[7], b2 + D[8]]
        if zt is not None and zt[2]:
            fe.tilt_lowpass_correct(D[0], D[1])
        if fs.status != Status.RUNNING:
            fe.update_status(self)
        return True
