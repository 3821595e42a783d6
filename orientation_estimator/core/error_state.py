r"""Shared machinery of the models with more states than ``[δθ_w, δb_g]`` (numpy covariance).

:class:`ErrorStateEKF` extends :class:`~.ekf.OrientationEKF` with an ``n × n`` error-state
covariance (``state.P_full``) and further nominal states (``state.x``, ``state.omega``), and keeps
everything else of it: the input checks and calibration, the stand-still detector, the
magnetometer's reference learning, norm/dip tests, gate and Schmidt heading update, the tilt
innovation, alignment and status. After every change ``state.P`` holds the ``[δθ_w, δb_g]``
block packed as in :mod:`.ekf`, so diagnostics and outputs read every model alike.

Every error state starts with ``δθ_w`` (:data:`THETA`); ``q_true = Exp(δθ_w) ⊗ q`` as in
:mod:`.conventions`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from scipy.linalg.lapack import dposv as _dposv

from .ekf import THETA, EkfParams, OrientationEKF, Reject, _inject

Array = NDArray[np.float64]

__all__ = ['THETA', 'ErrorStateEKF', 'zoh_step', 'rotation_rows']


def zoh_step(q: list[float], wx: float, wy: float, wz: float,
             dt: float) -> tuple[float, float, float, float]:
    r"""Return the closed-form ZOH step :math:`q \otimes \mathrm{Exp}(\omega\,dt)` (normalised).

    Slide "Sampled form of quaternion dynamics"; ``ω`` (rad/s, body) held over ``dt`` (s). The
    default model's hot path (:meth:`.OrientationEKF.update_imu`) inlines the same step.
    """
    q0, q1, q2, q3 = q
    nw = math.sqrt(wx * wx + wy * wy + wz * wz)
    half = 0.5 * dt * nw
    if half > 1e-8:
        c = math.cos(half)
        k = math.sin(half) / nw
    else:
        c = 1.0 - 0.5 * half * half
        k = 0.5 * dt
    rx, ry, rz = k * wx, k * wy, k * wz
    r0 = q0 * c - q1 * rx - q2 * ry - q3 * rz
    r1 = q0 * rx + q1 * c + q2 * rz - q3 * ry
    r2 = q0 * ry - q1 * rz + q2 * c + q3 * rx
    r3 = q0 * rz + q1 * ry - q2 * rx + q3 * c
    n = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    return r0 * n, r1 * n, r2 * n, r3 * n


def rotation_rows(q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """Return ``R_wb`` of a unit quaternion, row-major (9 floats)."""
    return (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3),
            2 * (q1 * q3 + q0 * q2), 2 * (q1 * q2 + q0 * q3),
            q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1),
            2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


class ErrorStateEKF(OrientationEKF):
    """Base of :class:`~.rate.OrientationRateEKF` and :class:`~.rigid_body.RigidBodyEKF`.

    Subclasses set ``N`` (error-state size), ``W`` (slice of ``δω``), ``BG`` (slice of
    ``δb_g``), and implement :meth:`update_imu` (starting with :meth:`_propagate_attitude`),
    :meth:`_initial_full`, :meth:`_discretise` and :meth:`_correct`. The magnetometer corrects
    the heading only (a Schmidt update that considers every other state).
    """

    N = 9
    W = slice(3, 6)
    BG = slice(6, 9)

    def __init__(self, params: EkfParams | None = None) -> None:
        b = self.BG.start
        idx = [0, 1, 2, b, b + 1, b + 2]
        # Flat positions in P_full of the packed [δθ_w, δb_g] block (for ndarray.take).
        self._pk = np.array([idx[i] * self.N + idx[j] for i in range(6) for j in range(i, 6)])
        self._n_updates = 0
        self._dt_cached = math.nan
        super().__init__(params)

    def set_params(self, params: EkfParams) -> None:
        """Apply new parameters (see :meth:`.OrientationEKF.set_params`)."""
        super().set_params(params)
        self._dt_cached = math.nan            # the cached discretisation is stale

    def _discretise(self, dt: float) -> None:
        """Cache what depends on the step ``dt`` only (``F``, ``Q`` parts); set ``_dt_cached``."""
        raise NotImplementedError

    def _rotation_noise(self, dt: float) -> tuple[float, float, float, float]:
        r"""Return ``Q_θθ, Q_ωω, Q_bb`` (per axis) and ``c`` with ``Q_θω = c R_wb`` for ``dt``.

        Angular acceleration ``v`` (density σ) through ``G = [T² R_wb; T I]`` (the mean-rate
        gyroscope, see :mod:`.rate`): :math:`Q_{θθ} = σ^2T^3,\ Q_{θω} = σ^2T^2 R,\
        Q_{ωω} = σ^2T`; random walk on the gyroscope bias.
        """
        sa = self.params.angular_acc_noise_density ** 2
        return sa * dt ** 3, sa * dt, self.coef.bias_var * dt, sa * dt * dt

    def _propagate_attitude(self, t: float, gyr, acc):
        """Start an IMU step: checks, stand-still detector, ``q`` stepped with the rate state.

        Returns ``(checked sample, (wx, wy, wz), q, R_wb rows)``, the sample being
        ``(dt, gx, gy, gz, ax, ay, az, |acc|²)`` as from :meth:`_accept_imu`, whose bool result
        is returned instead when the sample ends there. ``state.q`` is not written.
        """
        r = self._accept_imu(t, gyr, acc)
        if r.__class__ is bool:
            return r
        dt, gx, gy, gz, ax, ay, az, _ = r
        s = self.state
        s.t = t
        self.detect_rest(dt, gx, gy, gz, ax, ay, az)
        if not abs(dt - self._dt_cached) < 1e-9:          # sample times jitter in ns only
            self._discretise(dt)
        w = s.omega
        q = zoh_step(s.q, w[0], w[1], w[2], dt)
        return r, (w[0], w[1], w[2]), q, rotation_rows(*q)

    # -- state handling ------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything but the parameters: the next IMU sample re-aligns."""
        super().reset()
        s = self.state
        s.x = self._initial_nominal()
        s.P_full = self._initial_full()
        self._sync()

    def _initial_nominal(self) -> list[float]:
        return []

    def _initial_full(self, keep: Array | None = None) -> Array:
        """Return the prior covariance; ``keep`` (an old one) keeps its bias variances."""
        raise NotImplementedError

    def _sync(self) -> None:
        """Copy the ``[δθ_w, δb_g]`` block of ``P_full`` into the packed ``state.P``."""
        self.state.P = tuple(self.state.P_full.take(self._pk).tolist())

    def full_covariance(self) -> Array:
        """Return the whole error-state covariance (``N × N``, SI units)."""
        return self.state.P_full.copy()

    def rate_covariance(self) -> Array:
        """Return the covariance of the body-rate estimate, (rad/s)²."""
        return self.state.P_full[self.W, self.W].copy()

    def rate_covariance_flat(self) -> tuple[float, ...]:
        """Return :meth:`rate_covariance` row-major as 9 floats (for the messages)."""
        return tuple(self.state.P_full[self.W, self.W].ravel().tolist())

    def _initialise(self, t: float, gyr: tuple[float, float, float],
                    acc: tuple[float, float, float]) -> None:
        super()._initialise(t, gyr, acc)
        s = self.state
        s.x = self._initial_nominal()
        s.P_full = self._initial_full()
        self._sync()

    def _realign(self, t: float, gyr: tuple[float, float, float],
                 acc: tuple[float, float, float]) -> None:
        """After a gap: keep the nominal state and the biases' variances, widen the rest."""
        super()._realign(t, gyr, acc)
        s = self.state
        s.P_full = self._initial_full(keep=s.P_full)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]
        self._sync()

    # -- updates -------------------------------------------------------------------------------

    def _correct(self, dx: list[float]) -> None:
        """Add the error-state correction ``dx`` (length ``N``) to the nominal state.

        ``dx`` holds ``δθ_w``, ``δω`` (at ``W``), ``δb_g`` (at ``BG``), then the further
        nominal states ``state.x`` in order.
        """
        s = self.state
        q0, q1, q2, q3 = s.q
        s.q = list(_inject(q0, q1, q2, q3, dx[0], dx[1], dx[2]))
        w, b = self.W.start, self.BG.start
        o = s.omega
        s.omega = [o[0] + dx[w], o[1] + dx[w + 1], o[2] + dx[w + 2]]
        bb = s.b
        s.b = [bb[0] + dx[b], bb[1] + dx[b + 1], bb[2] + dx[b + 2]]
        if s.x:
            s.x = [a + d for a, d in zip(s.x, dx[self.BG.stop:])]

    def _update(self, HT: Array, z: Array, r: Array, gate: float = 0.0,
                gated: slice = slice(0, 0)) -> list[float] | None:
        """Fuse ``z = H δx + e``, ``e ~ N(0, diag(r))``; return the applied correction.

        ``HT`` is ``Hᵀ`` (``N × m``, C-contiguous: ``np.dot`` on small contiguous arrays costs
        about a third of ``@``). With ``gate`` > 0, the three accelerometer rows ``gated`` are
        dropped when their innovation's NIS exceeds it (counted as ``Reject.ACC_GATE``). ``S``
        is solved by Cholesky (LAPACK ``dposv``); a non-positive-definite ``S`` (which only a
        corrupted covariance can produce) skips the update and is counted.
        """
        s = self.state
        P = s.P_full
        PHt = np.dot(P, HT)
        S = np.dot(HT.T, PHt)
        S.ravel()[::len(r) + 1] += r
        if gate > 0.0:
            (a, b, c), (_, d, e), (_, _, f) = S[gated, gated].tolist()
            z0, z1, z2 = z[gated].tolist()
            # zᵀ S⁻¹ z through the adjugate of the symmetric 3×3 block [[a b c] [b d e] [c e f]].
            A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
            D, E, G = a * f - c * c, b * c - a * e, a * d - b * b
            nis = (z0 * (A * z0 + B * z1 + C * z2) + z1 * (B * z0 + D * z1 + E * z2)
                   + z2 * (C * z0 + E * z1 + G * z2)) / (a * A + b * B + c * C)
            if not nis <= gate:
                s.counters[Reject.ACC_GATE] += 1
                s.acc_rejected = True
                keep = [i for i in range(len(r)) if not gated.start <= i < gated.stop]
                PHt, S, z = PHt[:, keep], S[np.ix_(keep, keep)], z[keep]
            else:
                s.acc_nis_sum += nis
        _, KT, info = _dposv(S, PHt.T)             # KT = S⁻¹ H P = Kᵀ
        if info != 0:
            s.counters[Reject.NUMERICAL] += 1
            return None
        P -= np.dot(PHt, KT)
        self._n_updates += 1
        if self._n_updates % 64 == 0:          # rounding makes P drift from symmetry, slowly
            P += P.T
            P *= 0.5
        dx = np.dot(z, KT).tolist()
        self._correct(dx)
        return dx

    def _heading_prior(self, jx: float, jy: float) -> float:
        P = self.state.P_full
        h = P[2] + jy * P[1]                         # P Hᵀ with the tilt Jacobian (P symmetric)
        if jx:
            h += jx * P[0]
        self._hf = h
        return jx * h.item(0) + jy * h.item(1) + h.item(2)

    def _heading_fuse(self, z: float, sv: float) -> float:
        """Fuse the heading innovation, correcting the heading only (Schmidt update).

        With the gain ``e_z h_z / S`` the Joseph form changes row and column 2 of ``P`` alone:
        ``P_2j ← P_2j − h_2 h_j / S``; every other state is considered, not corrected.
        """
        s = self.state
        P = s.P_full
        h = self._hf
        k2 = h.item(2) / sv
        row = P[2]                                   # a view: updates row 2 in place
        row -= k2 * h
        P[:, 2] = row
        d2 = k2 * z
        q0, q1, q2, q3 = s.q
        s.q = list(_inject(q0, q1, q2, q3, 0.0, 0.0, d2))
        self._sync()
        return d2
