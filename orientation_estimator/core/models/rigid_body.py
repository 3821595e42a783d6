r"""The slides' 22-state rigid-body model as an error-state EKF (model ``rigid_body``).

Nominal state (slide "Rigid body kinematics"): position ``p``, velocity ``v``, acceleration
``a`` (world, m, m/s, m/s²), ``q_wb``, body rate ``ω`` (rad/s), accelerometer bias ``b_acc``
(m/s²) and gyroscope bias ``b_g`` (rad/s): 22 states, ``q`` handled multiplicatively, so the
error state has 21 entries, ordered so that the rotational part matches
:mod:`.orientation_rate` (:data:`THETA`, :data:`OMEGA`, :data:`GYRO_BIAS`, then :data:`POSITION`,
:data:`VELOCITY`, :data:`ACCELERATION`, :data:`ACC_BIAS`).

Prediction: the ZOH of the triple integrator ``p, v, a`` driven by white jerk, discretised
exactly (Van Loan; with ``acc_time_constant`` τ > 0 the acceleration also decays toward 0, a
Singer model, and with ``velocity_time_constant`` the velocity too, which keeps the tilt
observable during long motions without stand-stills; both 0 is the slides' model, and
``config/rigid_body_navigation.yaml`` keeps the velocity free); the rotation as in
:mod:`.orientation_rate` (ZOH step with ω held, angular acceleration noise through the chain rule);
random-walk biases. The covariance is propagated as ``F (P + Q̃) Fᵀ`` (see
:meth:`RigidBodyEKF.discretise`). The slides' 22-state model writes ``q̇ = −½ S(ω) q``, which
integrates backwards in this package's convention (see :mod:`.conventions`): here
``q̇ = ½ S(ω) q``.

Measurements (slide "Sensor model for kinematic model"), every IMU sample:
``y_gyro = ω + b_g + e``, ``y_acc = R_wbᵀ (a − g_w) + b_acc + e``, and the heading from the
magnetometer as in :mod:`.orientation`. At rest (the stand-still detector of
:mod:`..frontend`) the
pseudo-measurements ``v = 0``, ``ω = 0`` and ``a = 0`` (slide "Stand-still detection") bound the
dead-reckoning drift and read the biases off; ``rest_updates: false`` turns them off.
``acc_gate_chi2`` gates the accelerometer's 3-axis innovation. The position is held at its
origin until the first alignment completes (:meth:`RigidBodyEKF._hold_origin`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_continuous_lyapunov
from scipy.linalg.lapack import dposv as _dposv

from .common import (REST_GATE_CHI2, align_attitude_rate, bias_readoff, propagate_attitude,
                     rest_candidate, rotation_noise)
from ..estimate import Estimate, Health, Reject, Status
from ..filter import Filter
from ..kinematics.discretize import van_loan
from ..params import EkfParams
from ..rotation import inject

Vec3 = tuple[float, float, float]

THETA = slice(0, 3)
OMEGA = slice(3, 6)
GYRO_BIAS = slice(6, 9)
POSITION = slice(9, 12)
VELOCITY = slice(12, 15)
ACCELERATION = slice(15, 18)
ACC_BIAS = slice(18, 21)
ERROR_STATES = 21
"""Error-state size: δθ_w, δω, δb_g, δp, δv, δa, δb_acc (3 each)."""

INIT_VELOCITY_STD = 1.0
"""m/s: prior std of the velocity (the start need not be at rest)."""

Array = np.ndarray

_I3 = np.eye(3)
_ACC_ROWS = slice(3, 6)
"""The accelerometer's rows of the stacked measurement (after the gyroscope's)."""
_ORIGIN_VAR = 1e-6
"""m²: position variance at the origin (exactly zero would make P singular)."""
_POSE_IX = np.ix_([9, 10, 11, 0, 1, 2], [9, 10, 11, 0, 1, 2])
"""The odometry's pose error [δp, δθ] in the error state."""
_TWIST_IX = np.ix_([12, 13, 14, 3, 4, 5], [12, 13, 14, 3, 4, 5])
"""The odometry's twist error [δv_w, δω] in the error state."""


def translation_discrete(T: float, tau_a: float, tau_v: float, jerk_density: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    r"""Return ``F`` and ``Q`` (3×3, one axis of ``p, v, a``) of one step of ``T`` seconds.

    :math:`\dot p = v,\ \dot v = a,\ \dot a = -a/\tau_a - v/(\tau_a\tau_v) + w` with white
    jerk ``w`` (density ``jerk_density``, m/s³/√Hz), discretised exactly (ZOH of the linear
    part, Van Loan for ``Q``). ``tau_a = tau_v = 0`` is the slides' triple integrator; ``tau_a``
    alone makes ``a`` a Gauss-Markov (Singer) process; with ``tau_v`` too the velocity is
    stationary, so that the acceleration averages to zero and the tilt stays observable from
    the accelerometer during long motions without stand-stills.
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    if tau_a > 0:
        A[2, 2] = -1.0 / tau_a
        if tau_v > 0:
            A[2, 1] = -1.0 / (tau_a * tau_v)
    return van_loan(A, np.array([[0.0], [0.0], [1.0]]), np.array([[jerk_density ** 2]]), T)


@dataclass
class RigidBodyState:
    """The nominal state and the 21×21 error-state covariance (numpy)."""

    q: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])   # q_wb
    b: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])        # rad/s, gyro bias
    omega: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])    # rad/s, the state
    x: list[float] = field(default_factory=lambda: [0.0] * 12)   # p, v, a (world), b_acc
    P: np.ndarray = field(default_factory=lambda: np.zeros((ERROR_STATES, ERROR_STATES)))
    origin_t: float = math.nan   # s, when the position origin was set
    navigating: bool = False     # aligned once: the position integrates
    rest_cand: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])


class RigidBodyEKF(Filter):
    """Position, velocity, acceleration, orientation, rate and both biases (``rigid_body``)."""

    state: RigidBodyState
    # The magnetometer corrects the heading only (as in every model): letting it move
    # the weakly held tilt / acceleration / acc-bias combination made the filter overconfident
    # in simulation (6 runs, mean attitude NEES 40–400); heading only, with the heading Jacobian
    # taken at the reference field (see .ekf), 50 runs give 2.7 (3 expected).

    def __init__(self, params: EkfParams | None = None) -> None:
        self._F = np.eye(ERROR_STATES)
        # Flat positions (in F, and in each Hᵀ below) of the blocks set per sample from R_wb.
        self._iF = np.array([i * ERROR_STATES + 3 + j for i in range(3) for j in range(3)])
        H = np.zeros((15, ERROR_STATES))
        H[0:3, OMEGA] = _I3                 # gyroscope
        H[0:3, GYRO_BIAS] = _I3
        H[3:6, ACC_BIAS] = _I3              # accelerometer (θ_x, θ_y and a blocks per sample)
        H[6:9, VELOCITY] = _I3              # at rest: v = 0, ω = 0, a = 0
        H[9:12, OMEGA] = _I3
        H[12:15, ACCELERATION] = _I3
        # Hᵀ of each combination (accelerometer used, at rest), C-contiguous.
        self._HT = {(a, b): np.ascontiguousarray(
            H[[0, 1, 2] + ([3, 4, 5] if a else []) + (list(range(6, 15)) if b else [])].T)
            for a in (False, True) for b in (False, True)}
        m = {k: v.shape[1] for k, v in self._HT.items()}
        self._iH = {k: np.array([i * m[k] + 3 + j for i in (0, 1) for j in range(3)]
                                + [(15 + i) * m[k] + 3 + j for i in range(3) for j in range(3)])
                    for k in self._HT if k[0]}
        self.zupts = 0
        self._n_updates = 0
        self.dt_cached = math.nan
        super().__init__(params)

    def set_params(self, params: EkfParams) -> None:
        """Apply new parameters (see :meth:`.Filter.set_params`)."""
        super().set_params(params)
        self.dt_cached = math.nan            # the cached discretisation is stale

    def discretise(self, dt: float) -> None:
        r"""Set the parts of ``F`` and ``Q`` that depend on ``dt`` only (cached per ``dt``).

        The prediction is computed as :math:`F (P + \tilde Q) F^T` with
        :math:`\tilde Q = F^{-1} Q F^{-T}`, which equals :math:`F P F^T + Q` and has no
        ``R``-dependent block: the rotational noise :math:`[σ^2T^3 I, σ^2T^2 R; σ^2T^2 R^T,
        σ^2T I]` (see :func:`.rotation_noise`) is the rate stepping by ``T v`` at the start of
        the step and being held, i.e. ``σ²T`` on ``δω`` before ``F``; the translational part
        is ``F₃⁻¹ Q₃ F₃⁻ᵀ`` per axis.
        """
        p = self.params
        F3, Q3 = translation_discrete(dt, p.acc_time_constant, p.velocity_time_constant,
                                      p.jerk_noise_density)
        self._F[9:18, 9:18] = np.kron(F3, _I3)
        self._F3 = F3.ravel().tolist()
        F3i = np.linalg.inv(F3)
        Q = np.zeros((ERROR_STATES, ERROR_STATES))
        Q[9:18, 9:18] = np.kron(F3i @ Q3 @ F3i.T, _I3)
        _, qw, qb, _ = rotation_noise(p, self.front.coef, dt)
        d = np.zeros(ERROR_STATES)
        d[OMEGA], d[GYRO_BIAS] = qw, qb
        d[ACC_BIAS] = p.acc_bias_random_walk ** 2 * dt
        Q += np.diag(d)
        self._Q = Q
        self.dt_cached = dt

    def _hold_origin(self, t: float) -> None:
        """Put the position origin here: ``p = 0``, known exactly, uncorrelated.

        Until the first alignment completes the position stays at the origin: before the
        attitude is known, dead reckoning only accumulates an error whose covariance the
        linearisation gets wrong (in simulation the position NEES was 10 of 3 after the first
        alignment at rest, 2–3 later); navigation starts from where the body is once aligned,
        as inertial navigators do after their alignment. Later re-alignments (after gaps)
        keep the position.
        """
        s = self.state
        s.x[0:3] = [0.0, 0.0, 0.0]
        P = s.P
        P[POSITION, :] = 0.0
        P[:, POSITION] = 0.0
        P[POSITION, POSITION] = _ORIGIN_VAR * _I3
        s.origin_t = t

    def _initial_state(self) -> RigidBodyState:
        return RigidBodyState(b=list(self.params.gyro_bias_init), P=self._initial_full())

    def align(self, t: float, gyr: Vec3, acc: Vec3) -> None:
        """Attitude from the first accelerometer sample, rate from the gyroscope; wide P."""
        s = self.state
        align_attitude_rate(s, gyr, acc)
        s.x = [0.0] * 12
        s.P = self._initial_full()

    def realign(self, t: float, gyr: Vec3, acc: Vec3) -> None:
        """After a gap: keep the nominal state and the biases' and position's variances."""
        s = self.state
        s.rest_cand = [0.0, 0.0, 0.0, 0.0]          # a rest does not span a gap
        s.P = self._initial_full(keep=s.P)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]

    def _initial_full(self, keep: np.ndarray | None = None) -> np.ndarray:
        p = self.params
        d = np.zeros(ERROR_STATES)
        d[THETA] = (p.init_tilt_std ** 2, p.init_tilt_std ** 2, p.init_heading_std ** 2)
        d[OMEGA] = p.gyro_noise_density ** 2 * 100.0
        d[GYRO_BIAS] = p.gyro_bias_init_std ** 2
        d[POSITION] = _ORIGIN_VAR
        d[VELOCITY] = INIT_VELOCITY_STD ** 2
        tau = p.acc_time_constant
        d[ACCELERATION] = (p.jerk_noise_density ** 2 * tau / 2 if tau > 0 else 1.0)
        if tau > 0 and p.velocity_time_constant > 0:
            # Stationary velocity and acceleration: their variance solves A P + P Aᵀ + G Gᵀ q = 0.
            A = np.array([[0.0, 1.0], [-1.0 / (tau * p.velocity_time_constant), -1.0 / tau]])
            Ps = solve_continuous_lyapunov(A, -np.diag([0.0, p.jerk_noise_density ** 2]))
            d[VELOCITY], d[ACCELERATION] = Ps[0, 0], Ps[1, 1]
        d[ACC_BIAS] = p.acc_bias_init_std ** 2
        P = np.diag(d)
        if keep is not None:
            for sl in (GYRO_BIAS, ACC_BIAS, POSITION):
                P[sl, sl] = keep[sl, sl]
        return P

    # -- the filter ----------------------------------------------------------------------------

    def update_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike | None) -> bool:
        """Process one IMU sample (see :meth:`.Filter.update_imu`)."""
        r = propagate_attitude(self, t, gyr, acc)
        if r.__class__ is bool:
            return r
        (dt, gx, gy, gz, ax, ay, az, _), (wx, wy, wz), q, Rw, Rm = r
        fe = self.front
        s, fs, p, co = self.state, fe.state, self.params, fe.coef
        s.q = list(q)

        # Prediction of p, v, a.
        x = s.x
        f0, f1, f2, f3, f4, f5, f6, f7, f8 = self._F3
        for i in range(3):
            pi, vi, ai = x[i], x[3 + i], x[6 + i]
            x[i] = f0 * pi + f1 * vi + f2 * ai
            x[3 + i] = f3 * pi + f4 * vi + f5 * ai
            x[6 + i] = f6 * pi + f7 * vi + f8 * ai

        # Covariance: F (P + Q̃) Fᵀ (see _discretise); F's θω block is T R_wb at mid-step
        # (see propagate_attitude).
        self._F.ravel()[self._iF] = [dt * r for r in Rm]
        P = s.P + self._Q
        P = np.dot(np.dot(self._F, P), self._F.T)
        nw2 = wx * wx + wy * wy + wz * wz
        if co.heading_scale_var:             # the heading's own (see heading_scale_noise)
            P[2, 2] += co.heading_scale_var * nw2 * dt
        s.P = P

        # Measurements: gyroscope and accelerometer; at rest zero velocity, rate, acceleration.
        use_acc = acc is not None
        b0, b1, b2 = s.b
        rg = (co.gyro_var + co.scale_var * nw2) / dt
        rest = fs.at_rest and p.rest_updates
        if rest:
            # The stand-still rows, unless the gyroscope says the body turns (as in
            # orientation_rate): its reading less the bias against its noise, the bias's
            # variance and rest_rate_std, per axis. A motion that starts slowly stays under the
            # detector's thresholds for a while (matched simulation, bench/nees.py: attitude
            # NEES 16.7 of 3 without this gate, 4.2 with it).
            v0, v1, v2 = s.P.diagonal()[GYRO_BIAS].tolist()
            rw0 = p.rest_rate_std ** 2 + rg
            nis = ((gx - b0) ** 2 / (rw0 + v0) + (gy - b1) ** 2 / (rw0 + v1)
                   + (gz - b2) ** 2 / (rw0 + v2))
            rest = nis < REST_GATE_CHI2
        key = (use_acc, rest)
        HT = self._HT[key]
        z = [gx - wx - b0, gy - wy - b1, gz - wz - b2]
        rv = [rg, rg, rg]
        fs.acc_rejected = not use_acc
        if use_acc:
            ux, uy, uz = x[6], x[7], x[8] + p.gravity          # u = a - g_w
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = Rw
            # Predicted specific force R^T u + b_acc; H: ∂/∂δθ = R^T [u]×, ∂/∂δa = R^T.
            fx = r00 * ux + r10 * uy + r20 * uz + x[9]
            fy = r01 * ux + r11 * uy + r21 * uz + x[10]
            fz = r02 * ux + r12 * uy + r22 * uz + x[11]
            # Columns θ_x, θ_y of R^T [u]×, stored transposed (rows of -[u]× R). No heading
            # from the accelerometer (θ_z column zero): through the estimated world
            # acceleration the full Jacobian would claim some, which the data do not hold (a
            # classic EKF inconsistency; in simulation the attitude NEES was 100–900 with it,
            # 0.1–2.5 without, magnetometer off).
            HT.ravel()[self._iH[key]] = (
                uz * r10 - uy * r20, uz * r11 - uy * r21, uz * r12 - uy * r22,
                ux * r20 - uz * r00, ux * r21 - uz * r01, ux * r22 - uz * r02) + Rw
            z += [ax - fx, ay - fy, az - fz]
            ra = co.acc_var_g2 * p.gravity * p.gravity / dt
            rv += [ra, ra, ra]
        if rest:
            rw, rvel = p.rest_rate_std ** 2, p.rest_velocity_std ** 2
            z += [-x[3], -x[4], -x[5], -wx, -wy, -wz, -x[6], -x[7], -x[8]]
            rv += [rvel] * 3 + [rw] * 3 + [rvel] * 3     # a = 0: std rest_velocity_std per s
            self.zupts += 1
        gate = p.acc_gate_chi2 if use_acc and fs.status == Status.RUNNING else 0.0
        zr = np.array((z, rv))
        self._update(HT, zr[0], zr[1], gate, _ACC_ROWS)
        if not fs.acc_rejected:
            fs.acc_updates += 1
        cand = rest_candidate(self, gx, gy, gz, dt)
        if cand is not None:                  # the rest's confirming samples, at once
            s.P, dx = bias_readoff(s.P, s.b, GYRO_BIAS.start, *cand)
            self._correct(dx.tolist())      # Python floats, not numpy scalars (speed)
        if fs.status != Status.RUNNING:
            fe.update_status(self)
        if not s.navigating:                  # not aligned yet, or aligned just now
            self._hold_origin(fs.t)
            s.navigating = fs.status == Status.RUNNING
        return True

    # -- outputs -------------------------------------------------------------------------------

    def position(self) -> np.ndarray:
        """Return where the body is (m, world frame), relative to where the filter started."""
        return np.array(self.state.x[0:3])

    def velocity(self) -> np.ndarray:
        """Return how fast the body moves (m/s, world frame)."""
        return np.array(self.state.x[3:6])

    def acceleration(self) -> np.ndarray:
        """Return the estimated specific force minus gravity: m/s², world frame."""
        return np.array(self.state.x[6:9])

    def acc_bias(self) -> np.ndarray:
        """Return the accelerometer-bias estimate (m/s², body frame)."""
        return np.array(self.state.x[9:12])

    def position_covariance(self) -> np.ndarray:
        """Return the 3×3 position covariance (m², world axes)."""
        return self.state.P[POSITION, POSITION].copy()

    def velocity_covariance(self) -> np.ndarray:
        """Return the 3×3 velocity covariance ((m/s)², world axes)."""
        return self.state.P[VELOCITY, VELOCITY].copy()

    def full_covariance(self) -> np.ndarray:
        """Return the whole error-state covariance (21 × 21, SI units)."""
        return self.state.P.copy()

    def rate_covariance(self) -> np.ndarray:
        """Return the covariance of the body-rate estimate, (rad/s)²."""
        return self.state.P[OMEGA, OMEGA].copy()

    def estimate(self) -> Estimate:
        """Return the estimate with position, velocity and their covariances (world axes)."""
        s, fs = self.state, self.front.state
        P, x, q, w, b = s.P, s.x, s.q, s.omega, s.b
        return Estimate(
            fs.t, fs.status, (q[0], q[1], q[2], q[3]),
            (P.item(0, 0), P.item(0, 1), P.item(0, 2), P.item(1, 1), P.item(1, 2),
             P.item(2, 2)),
            (w[0], w[1], w[2]), tuple(P[OMEGA, OMEGA].ravel().tolist()), (b[0], b[1], b[2]),
            fs.at_rest, (x[0], x[1], x[2]), (x[3], x[4], x[5]), P[_POSE_IX], P[_TWIST_IX],
            s.origin_t, s.navigating)

    def health(self) -> Health:
        """Return the diagnostics (see :meth:`.Filter.health`) with the navigation's."""
        h = super().health()
        s = self.state
        x = s.x
        h.navigating = s.navigating
        h.acc_bias = (x[9], x[10], x[11])
        h.speed = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2)
        h.position_std = math.sqrt(max(0.0, float(s.P[9, 9] + s.P[10, 10] + s.P[11, 11])))
        return h

    def bias_variances(self) -> tuple[float, float, float]:
        """Return the gyro-bias variances, (rad/s)² (body x, y, z)."""
        v0, v1, v2 = self.state.P.diagonal()[GYRO_BIAS].tolist()
        return v0, v1, v2

    def attitude_variances(self) -> tuple[float, float, float]:
        """Return the attitude-error variances about world x, y, z (rad²)."""
        P = self.state.P
        return P.item(0, 0), P.item(1, 1), P.item(2, 2)

    def attitude_cov_rows(self) -> tuple[tuple[float, ...], ...]:
        """Return the 3×3 attitude covariance as rows, from its upper triangle (symmetric)."""
        P = self.state.P
        a, b, c = P.item(0, 0), P.item(0, 1), P.item(0, 2)
        d, e, f = P.item(1, 1), P.item(1, 2), P.item(2, 2)
        return ((a, b, c), (b, d, e), (c, e, f))

    # -- the update (numpy) --------------------------------------------------------------------

    def _correct(self, dx: list[float]) -> None:
        """Add the error-state correction ``dx`` (length ``N``) to the nominal state.

        ``dx`` holds ``δθ_w``, ``δω`` (at ``W``), ``δb_g`` (at ``BG``), then the further
        nominal states ``state.x`` in order.
        """
        s = self.state
        q0, q1, q2, q3 = s.q
        s.q = list(inject(q0, q1, q2, q3, dx[0], dx[1], dx[2]))
        w, b = OMEGA.start, GYRO_BIAS.start
        o = s.omega
        s.omega = [o[0] + dx[w], o[1] + dx[w + 1], o[2] + dx[w + 2]]
        bb = s.b
        s.b = [bb[0] + dx[b], bb[1] + dx[b + 1], bb[2] + dx[b + 2]]
        if s.x:
            s.x = [a + d for a, d in zip(s.x, dx[GYRO_BIAS.stop:])]

    def _update(self, HT: Array, z: Array, r: Array, gate: float = 0.0,
                gated: slice = slice(0, 0)) -> list[float] | None:
        """Fuse ``z = H δx + e``, ``e ~ N(0, diag(r))``; return the applied correction.

        ``HT`` is ``Hᵀ`` (``N × m``, C-contiguous: ``np.dot`` on small contiguous arrays costs
        about a third of ``@``). With ``gate`` > 0, the three accelerometer rows ``gated`` are
        dropped when their innovation's NIS exceeds it (counted as ``Reject.ACC_GATE``). ``S``
        is solved by Cholesky (LAPACK ``dposv``); a non-positive-definite ``S`` (which only a
        corrupted covariance can produce) skips the update and is counted.
        """
        s, fs = self.state, self.front.state
        P = s.P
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
                fs.counters[Reject.ACC_GATE] += 1
                fs.acc_rejected = True
                keep = [i for i in range(len(r)) if not gated.start <= i < gated.stop]
                PHt, S, z = PHt[:, keep], S[np.ix_(keep, keep)], z[keep]
            else:
                fs.acc_nis_sum += nis
        _, KT, info = _dposv(S, PHt.T)             # KT = S⁻¹ H P = Kᵀ
        if info != 0:
            fs.counters[Reject.NUMERICAL] += 1
            return None
        P -= np.dot(PHt, KT)
        self._n_updates += 1
        if self._n_updates % 64 == 0:          # rounding makes P drift from symmetry, slowly
            P += P.T
            P *= 0.5
        dx = np.dot(z, KT).tolist()
        self._correct(dx)
        return dx

    def heading_prior(self, jx: float, jy: float) -> float:
        """Return ``H P Hᵀ`` of the heading row; keep ``P Hᵀ`` for :meth:`heading_fuse`."""
        P = self.state.P
        h = P[2] + jy * P[1]                         # P Hᵀ with the tilt Jacobian (P symmetric)
        if jx:
            h += jx * P[0]
        self._hf = h
        return jx * h.item(0) + jy * h.item(1) + h.item(2)

    def widen_heading(self, var: float) -> None:
        """Add ``var`` (rad²) to the heading's variance."""
        self.state.P[2, 2] += var

    def heading_fuse(self, z: float, sv: float) -> float:
        """Fuse the heading innovation, correcting the heading only (Schmidt update).

        With the gain ``e_z h_z / S`` the Joseph form changes row and column 2 of ``P`` alone:
        ``P_2j ← P_2j − h_2 h_j / S``; every other state is considered, not corrected.
        """
        s = self.state
        P = s.P
        h = self._hf
        k2 = h.item(2) / sv
        row = P[2]                                   # a view: updates row 2 in place
        row -= k2 * h
        P[:, 2] = row
        d2 = k2 * z
        q0, q1, q2, q3 = s.q
        s.q = list(inject(q0, q1, q2, q3, 0.0, 0.0, d2))
        return d2
