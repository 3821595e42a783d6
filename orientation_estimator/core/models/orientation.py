r"""Multiplicative quaternion EKF with gyroscope-bias states (the package's default estimator).

State: the nominal ``q_wb`` and gyroscope bias ``b_g`` (rad/s); error state
``x = [δθ_w (3), δb_g (3)]`` with ``q_true = Exp(δθ_w) ⊗ q_est`` (world-frame, left
perturbation; :mod:`.conventions`). The gyroscope is the input of the closed-form ZOH step
(slide "Sampled form of quaternion dynamics"), so the error dynamics over one step are

:math:`\delta\theta_{k+1} = \delta\theta_k - T R_{wb,k+1}(\delta b_k + n_g),\
\delta b_{k+1} = \delta b_k + n_b`.

Measurements, all in the world frame so that their Jacobians are constant selections:

* accelerometer → the tilt error ``(δθ_x, δθ_y)``: the rotation taking the measured specific
  force, rotated into the world, onto the vertical (slide sensor model with ``a = 0``);
* magnetometer → the heading error ``δθ_z``: the angle between the horizontal part of the
  rotated field and magnetic north. Through the dip a tilt error moves that angle too, so ``H``
  has tilt entries (taken at the reference field once it is known), but the tilt gain is held
  at zero (a Schmidt update: heading only, so a disturbed field cannot tilt the estimate, and
  the covariance stays consistent);
* at rest, the gyroscope → the bias ``δb`` (slide "Stand-still detection").

Noise parameters are densities, so the behaviour does not depend on the sample rate. The
covariance (6×6) is kept as 21 Python floats on the hot path, which is what makes one sample cost
a few microseconds; :meth:`OrientationEKF.covariance` returns it as an array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..estimate import Estimate, Reject, Status
from ..filter import Filter
from ..rotation import from_up, inject

Array = NDArray[np.float64]

# Error-state layout (named once; used by the YAML comments and the docs too).
THETA = slice(0, 3)
GYRO_BIAS = slice(3, 6)
ERROR_STATES = 6

READOFF_PERIOD = 0.05
"""Seconds of rest data averaged into one gyroscope-bias read-off."""


@dataclass
class OrientationState:
    """The nominal state, its packed covariance and the bias read-off's running sums."""

    q: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])   # q_wb
    b: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])        # rad/s
    omega: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])    # rad/s, gyr - b
    P: tuple[float, ...] = ()              # 21 floats: packed [δθ_w, δb_g] covariance
    rest_sum: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])


# Index of (i, j) in the 21-float packed symmetric 6×6 covariance.
_PACK = [[0] * 6 for _ in range(6)]
_k = 0
for _i in range(6):
    for _j in range(_i, 6):
        _PACK[_i][_j] = _PACK[_j][_i] = _k
        _k += 1
del _k, _i, _j


def pack_covariance(P: ArrayLike) -> tuple[float, ...]:
    """Pack a symmetric 6×6 array into the 21-float upper-triangle tuple used internally."""
    P = np.asarray(P, dtype=float)
    return tuple(float(P[i, j]) for i in range(6) for j in range(i, 6))


def unpack_covariance(p: tuple[float, ...]) -> Array:
    """Unpack the 21-float tuple into a symmetric 6×6 array."""
    return np.array([[p[_PACK[i][j]] for j in range(6)] for i in range(6)])


def _sym_update(p: tuple[float, ...], k: list[float], h: list[float]) -> tuple[float, ...]:
    """Return ``P - k h^T`` (packed) for a rank-one update with ``h = P e_j`` (unrolled)."""
    k0, k1, k2, k3, k4, k5 = k
    h0, h1, h2, h3, h4, h5 = h
    return (
        p[0] - k0 * h0, p[1] - k0 * h1, p[2] - k0 * h2, p[3] - k0 * h3, p[4] - k0 * h4,
        p[5] - k0 * h5, p[6] - k1 * h1, p[7] - k1 * h2, p[8] - k1 * h3, p[9] - k1 * h4,
        p[10] - k1 * h5, p[11] - k2 * h2, p[12] - k2 * h3, p[13] - k2 * h4, p[14] - k2 * h5,
        p[15] - k3 * h3, p[16] - k3 * h4, p[17] - k3 * h5, p[18] - k4 * h4, p[19] - k4 * h5,
        p[20] - k5 * h5,
    )


class OrientationEKF(Filter):
    """Quaternion EKF with the gyroscope as input (model ``orientation``)."""

    state: OrientationState

    # -- state handling ------------------------------------------------------------------------

    def _initial_state(self) -> OrientationState:
        s = OrientationState(b=list(self.params.gyro_bias_init))
        s.P = self._initial_covariance()
        return s

    def _initial_covariance(self, bias_var: tuple[float, float, float] | None = None,
                            ) -> tuple[float, ...]:
        p = self.params
        P = np.zeros((6, 6))
        P[0, 0] = P[1, 1] = p.init_tilt_std ** 2
        P[2, 2] = p.init_heading_std ** 2
        bv = bias_var if bias_var is not None else (p.gyro_bias_init_std ** 2,) * 3
        P[3, 3], P[4, 4], P[5, 5] = bv
        return pack_covariance(P)

    def align(self, t: float, gyr: tuple[float, float, float],
              acc: tuple[float, float, float]) -> None:
        """Set the attitude from one accelerometer sample (heading 0); P stays wide."""
        s = self.state
        s.q = from_up(*acc)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]

    def realign(self, t: float, gyr: tuple[float, float, float],
                acc: tuple[float, float, float]) -> None:
        """After a gap: keep q and the bias, widen the attitude covariance."""
        s = self.state
        s.rest_sum = [0.0, 0.0, 0.0, 0.0]          # a rest does not span a gap
        P = unpack_covariance(s.P)
        s.P = self._initial_covariance((P[3, 3], P[4, 4], P[5, 5]))

    # -- outputs -------------------------------------------------------------------------------

    def estimate(self) -> Estimate:
        """Return the estimate; the rate's covariance is the gyro noise plus the bias's."""
        s, fs = self.state, self.front.state
        P = s.P
        gv = self.front.coef.gyro_var / fs.dt
        q, w, b = s.q, s.omega, s.b
        return Estimate(fs.t, fs.status, (q[0], q[1], q[2], q[3]),
                        (P[0], P[1], P[2], P[6], P[7], P[11]), (w[0], w[1], w[2]),
                        (gv + P[15], P[16], P[17], P[16], gv + P[18], P[19], P[17], P[19],
                         gv + P[20]), (b[0], b[1], b[2]), fs.at_rest)

    def covariance(self) -> Array:
        """Return the 6×6 error-state covariance ``[δθ_w, δb_g]`` (rad², rad²/s², rad²/s)."""
        return unpack_covariance(self.state.P)

    def bias_covariance(self) -> Array:
        """Return the 3×3 covariance ((rad/s)²) of the gyroscope bias."""
        return self.covariance()[GYRO_BIAS, GYRO_BIAS]

    def bias_variances(self) -> tuple[float, float, float]:
        """Return the gyro-bias variances, (rad/s)² (body x, y, z)."""
        P = self.state.P
        return P[15], P[18], P[20]

    def attitude_variances(self) -> tuple[float, float, float]:
        """Return the attitude-error variances about world x, y, z (rad²)."""
        P = self.state.P
        return P[0], P[6], P[11]

    def attitude_cov_rows(self) -> tuple[tuple[float, ...], ...]:
        """Return the 3×3 attitude covariance as rows."""
        P = self.state.P
        return ((P[0], P[1], P[2]), (P[1], P[6], P[7]), (P[2], P[7], P[11]))

    # -- the filter ----------------------------------------------------------------------------

    def update_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike | None) -> bool:
        """Process one IMU sample: time ``t`` (s), ``gyr`` (rad/s, body), ``acc`` (m/s², body).

        ``acc=None`` (not provided) propagates with the gyroscope only. Returns whether the
        sample was used. A non-finite value or a time that does not increase rejects the sample
        (counted in :attr:`counters`) and leaves the state unchanged.
        """
        fe = self.front
        r = fe.accept_imu(self, t, gyr, acc)
        if r.__class__ is bool:
            return r
        dt, gx, gy, gz, ax, ay, az, an2 = r
        s, fs, p = self.state, fe.state, self.params
        fs.t = t
        fe.detect_rest(dt, gx, gy, gz, ax, ay, az, s.b, self.bias_variances)
        b0, b1, b2 = s.b
        wx, wy, wz = gx - b0, gy - b1, gz - b2
        s.omega = [wx, wy, wz]

        # Closed-form ZOH quaternion step q ← q ⊗ Exp(ω dt).
        q0, q1, q2, q3 = s.q
        nw = math.sqrt(wx * wx + wy * wy + wz * wz)
        half = 0.5 * dt * nw
        if half > 1e-8:
            c = math.cos(half)
            k = math.sin(half) / nw
        else:
            c = 1.0 - 0.5 * half * half
            k = 0.5 * dt
        rx, ry, rz = k * wx, k * wy, k * wz
        q0, q1, q2, q3 = (q0 * c - q1 * rx - q2 * ry - q3 * rz,
                          q0 * rx + q1 * c + q2 * rz - q3 * ry,
                          q0 * ry - q1 * rz + q2 * c + q3 * rx,
                          q0 * rz + q1 * ry - q2 * rx + q3 * c)

        # R_wb of the propagated quaternion.
        r00 = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
        r11 = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
        r22 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
        r01, r10 = 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q2 + q0 * q3)
        r02, r20 = 2 * (q1 * q3 + q0 * q2), 2 * (q1 * q3 - q0 * q2)
        r12, r21 = 2 * (q2 * q3 - q0 * q1), 2 * (q2 * q3 + q0 * q1)

        # Covariance: A' = A + G C^T + C G^T + qg I, C' = C + G B, B' = B + qb I, G = -dt R.
        # (The O(dt²) term G B G^T is dropped: ~1e-11 rad² a step; its sum is carried by C.)
        (a00, a01, a02, c00, c01, c02, a11, a12, c10, c11, c12, a22, c20, c21, c22,
         b00, b01, b02, b11, b12, b22) = s.P
        g00, g01, g02 = -dt * r00, -dt * r01, -dt * r02
        g10, g11, g12 = -dt * r10, -dt * r11, -dt * r12
        g20, g21, g22 = -dt * r20, -dt * r21, -dt * r22
        # M = G C^T (M[i][j] = Σ_k G[i][k] C[j][k])
        m00 = g00 * c00 + g01 * c01 + g02 * c02
        m01 = g00 * c10 + g01 * c11 + g02 * c12
        m02 = g00 * c20 + g01 * c21 + g02 * c22
        m10 = g10 * c00 + g11 * c01 + g12 * c02
        m11 = g10 * c10 + g11 * c11 + g12 * c12
        m12 = g10 * c20 + g11 * c21 + g12 * c22
        m20 = g20 * c00 + g21 * c01 + g22 * c02
        m21 = g20 * c10 + g21 * c11 + g22 * c12
        m22 = g20 * c20 + g21 * c21 + g22 * c22
        # Gyro white noise, plus rate-proportional noise for scale-factor and misalignment
        # errors (so fast rotations are honestly less certain); the heading has more of the
        # latter (heading_scale_noise): its error is not bounded by gravity.
        co = fe.coef
        qg = (co.gyro_var + co.scale_var * nw * nw) * dt
        qb = co.bias_var * dt
        a00 += 2 * m00 + qg
        a01 += m01 + m10
        a02 += m02 + m20
        a11 += 2 * m11 + qg
        a12 += m12 + m21
        a22 += 2 * m22 + qg + co.heading_scale_var * nw * nw * dt
        # C' = C + G B
        c00, c01, c02 = (c00 + g00 * b00 + g01 * b01 + g02 * b02,
                         c01 + g00 * b01 + g01 * b11 + g02 * b12,
                         c02 + g00 * b02 + g01 * b12 + g02 * b22)
        c10, c11, c12 = (c10 + g10 * b00 + g11 * b01 + g12 * b02,
                         c11 + g10 * b01 + g11 * b11 + g12 * b12,
                         c12 + g10 * b02 + g11 * b12 + g12 * b22)
        c20, c21, c22 = (c20 + g20 * b00 + g21 * b01 + g22 * b02,
                         c21 + g20 * b01 + g21 * b11 + g22 * b12,
                         c22 + g20 * b02 + g21 * b12 + g22 * b22)
        b00 += qb
        b11 += qb
        b22 += qb

        # Accelerometer → tilt (the world-frame tilt error, see FrontEnd.tilt_innovation).
        zt = fe.tilt_innovation(dt, acc is None, an2, ax, ay, az,
                                r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if zt is not None:
            z0, z1, lowpass = zt
            ra = co.acc_var_g2 / dt
            s00, s01, s11 = a00 + ra, a01, a11 + ra
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            nis = z0 * (i00 * z0 + i01 * z1) + z1 * (i01 * z0 + i11 * z1)
            if p.acc_gate_chi2 > 0 and nis > p.acc_gate_chi2 and fs.status == Status.RUNNING:
                fs.counters[Reject.ACC_GATE] += 1
                fs.acc_rejected = True
            else:
                fs.acc_nis_sum += nis
                fs.acc_updates += 1
                # Gain K = P H^T S^-1 with P H^T = columns 0 and 1 of P; then P ← P - K H P.
                u0 = a00 * i00 + a01 * i01
                v0 = a00 * i01 + a01 * i11
                u1 = a01 * i00 + a11 * i01
                v1 = a01 * i01 + a11 * i11
                u2 = a02 * i00 + a12 * i01
                v2 = a02 * i01 + a12 * i11
                u3 = c00 * i00 + c10 * i01
                v3 = c00 * i01 + c10 * i11
                u4 = c01 * i00 + c11 * i01
                v4 = c01 * i01 + c11 * i11
                u5 = c02 * i00 + c12 * i01
                v5 = c02 * i01 + c12 * i11
                (a00, a01, a02, c00, c01, c02, a11, a12, c10, c11, c12, a22, c20, c21, c22, b00,
                 b01, b02, b11, b12, b22) = (
                 a00 - u0 * a00 - v0 * a01, a01 - u0 * a01 - v0 * a11, a02 - u0 * a02 - v0 * a12,
                 c00 - u0 * c00 - v0 * c10, c01 - u0 * c01 - v0 * c11, c02 - u0 * c02 - v0 * c12,
                 a11 - u1 * a01 - v1 * a11, a12 - u1 * a02 - v1 * a12, c10 - u1 * c00 - v1 * c10,
                 c11 - u1 * c01 - v1 * c11, c12 - u1 * c02 - v1 * c12, a22 - u2 * a02 - v2 * a12,
                 c20 - u2 * c00 - v2 * c10, c21 - u2 * c01 - v2 * c11, c22 - u2 * c02 - v2 * c12,
                 b00 - u3 * c00 - v3 * c10, b01 - u3 * c01 - v3 * c11, b02 - u3 * c02 - v3 * c12,
                 b11 - u4 * c01 - v4 * c11, b12 - u4 * c02 - v4 * c12, b22 - u5 * c02 - v5 * c12)
                d0, d1, d2 = u0 * z0 + v0 * z1, u1 * z0 + v1 * z1, u2 * z0 + v2 * z1
                q0, q1, q2, q3 = inject(q0, q1, q2, q3, d0, d1, d2)
                s.b = [b0 + u3 * z0 + v3 * z1, b1 + u4 * z0 + v4 * z1, b2 + u5 * z0 + v5 * z1]
                if lowpass:
                    fe.tilt_lowpass_correct(d0, d1)

        s.P = (a00, a01, a02, c00, c01, c02, a11, a12, c10, c11, c12, a22, c20, c21, c22,
               b00, b01, b02, b11, b12, b22)
        n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        s.q = [q0 * n, q1 * n, q2 * n, q3 * n]
        if fs.rest_time > 0.0:
            # Bias read-off from the mean rate over READOFF_PERIOD (the same information as
            # every sample for white gyro noise, at a fraction of the cost). The samples of a
            # candidate rest are summed too and read off at once when the detector confirms
            # it: the rest_min_duration that proved the stand-still was still. Read off
            # from confirmation only, a 3 s rest gave 0.5 s of data (the detector's low-pass
            # settling plus the 1.5 s), and the 6D heading drifted from the bias that was
            # left (bench/robustness.py, 3 seeds: 6D clean 0.27 -> 0.18 deg).
            acc_r = s.rest_sum                # (realign clears it: a rest does not span a gap)
            if fs.rest_time <= dt:            # a new candidate (a check may end one at once)
                acc_r[0] = acc_r[1] = acc_r[2] = acc_r[3] = 0.0
            acc_r[0] += gx * dt
            acc_r[1] += gy * dt
            acc_r[2] += gz * dt
            acc_r[3] += dt
            if fs.at_rest and acc_r[3] >= READOFF_PERIOD:
                T = acc_r[3]
                self._bias_readoff(T, acc_r[0] / T, acc_r[1] / T, acc_r[2] / T)
                acc_r[0] = acc_r[1] = acc_r[2] = acc_r[3] = 0.0
        elif s.rest_sum[3]:                   # the candidate ended before confirmation
            s.rest_sum = [0.0, 0.0, 0.0, 0.0]
        if fs.status != Status.RUNNING:
            fe.update_status(self)
        return True

    def heading_prior(self, jx: float, jy: float) -> float:
        """Return ``H P Hᵀ`` for the heading row ``H = [jx, jy, 1, 0, 0, 0]`` (rad²)."""
        P = self.state.P
        h = [jx * P[0] + jy * P[1] + P[2], jx * P[1] + jy * P[6] + P[7],
             jx * P[2] + jy * P[7] + P[11], jx * P[3] + jy * P[8] + P[12],
             jx * P[4] + jy * P[9] + P[13], jx * P[5] + jy * P[10] + P[14]]   # P H^T
        self._h = h
        return jx * h[0] + jy * h[1] + h[2]

    def widen_heading(self, var: float) -> None:
        """Add ``var`` (rad²) to the heading's variance."""
        P = self.state.P
        self.state.P = tuple(P[:11]) + (P[11] + var,) + tuple(P[12:])

    def heading_fuse(self, z: float, sv: float) -> float:
        """Fuse the heading innovation ``z`` (rad, variance ``sv``); return the correction.

        A Schmidt ("consider") update: the tilt is not corrected by the magnetometer (heading
        only), yet its uncertainty is counted in ``sv``. With a zero tilt gain the Joseph form
        reduces to the optimal update everywhere but the tilt block, which stays unchanged.
        """
        s = self.state
        p = s.P
        h0, h1, h2, h3, h4, h5 = self._h
        k0, k1, k2, k3, k4, k5 = h0 / sv, h1 / sv, h2 / sv, h3 / sv, h4 / sv, h5 / sv
        # P - k hᵀ (as _sym_update), the tilt block (entries 0, 1, 6) kept.
        s.P = (
            p[0], p[1], p[2] - k0 * h2, p[3] - k0 * h3, p[4] - k0 * h4,
            p[5] - k0 * h5, p[6], p[7] - k1 * h2, p[8] - k1 * h3, p[9] - k1 * h4,
            p[10] - k1 * h5, p[11] - k2 * h2, p[12] - k2 * h3, p[13] - k2 * h4, p[14] - k2 * h5,
            p[15] - k3 * h3, p[16] - k3 * h4, p[17] - k3 * h5, p[18] - k4 * h4, p[19] - k4 * h5,
            p[20] - k5 * h5,
        )
        d2 = k2 * z
        q0, q1, q2, q3 = s.q
        s.q = list(inject(q0, q1, q2, q3, 0.0, 0.0, d2))
        b = s.b
        s.b = [b[0] + k3 * z, b[1] + k4 * z, b[2] + k5 * z]
        return d2

    def _bias_readoff(self, dt: float, gx: float, gy: float, gz: float) -> None:
        """At rest the gyroscope measures its bias: three scalar updates on ``δb``.

        ``gx, gy, gz`` is the mean rate (rad/s) over the last ``dt`` seconds.
        """
        s = self.state
        r = self.front.coef.rest_var / dt
        P = s.P
        q0, q1, q2, q3 = s.q
        for j, g in ((3, gx), (4, gy), (5, gz)):
            h = [P[_PACK[j][i]] for i in range(6)]
            sv = h[j] + r
            z = g - s.b[j - 3]
            k = [x / sv for x in h]
            P = _sym_update(P, k, h)
            d = [x * z for x in k]
            q0, q1, q2, q3 = inject(q0, q1, q2, q3, d[0], d[1], d[2])
            s.b = [s.b[0] + d[3], s.b[1] + d[4], s.b[2] + d[5]]
        s.P = P
        s.q = [q0, q1, q2, q3]
        s.omega = [gx - s.b[0], gy - s.b[1], gz - s.b[2]]
