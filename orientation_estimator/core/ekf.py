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

import copy
import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

MODELS = ('orientation', 'orientation_rate', 'rigid_body')
"""The selectable models (parameter ``model``): :class:`OrientationEKF`,
:class:`~.rate.OrientationRateEKF`, :class:`~.rigid_body.RigidBodyEKF`."""

# Error-state layout (named once; used by the YAML comments and the docs too).
THETA = slice(0, 3)
GYRO_BIAS = slice(3, 6)
ERROR_STATES = 6

_DEG = math.pi / 180.0
READOFF_PERIOD = 0.05
"""Seconds of rest data averaged into one gyroscope-bias read-off."""
MAG_GATE_TAU = 0.4
"""Time constant (s) of the low-passed heading innovation that the magnetometer gate tests."""


class Status(enum.IntEnum):
    """Filter status, as reported by the node's diagnostics."""

    UNINITIALISED = 0
    ALIGNING = 1
    RUNNING = 2


class Reject(enum.IntEnum):
    """Reasons why (part of) a sample was not used; indices into ``counters``."""

    NON_FINITE = 0
    ZERO_VECTOR = 1
    TIME_NOT_INCREASING = 2
    GAP = 3
    ACC_NORM = 4
    ACC_GATE = 5
    MAG_NORM = 6
    MAG_DIP = 7
    MAG_GATE = 8
    MAG_BEFORE_ALIGNED = 9
    MAG_HOLD = 10
    NUMERICAL = 11


@dataclass
class EkfParams:
    """Tunable and structural parameters; every field has its unit (see the YAML for ranges)."""

    model: str = 'orientation'                 # 'orientation' | 'orientation_rate' | 'rigid_body'
    use_mag: bool = True
    gyro_noise_density: float = 0.004          # rad/s/√Hz, gyroscope white noise
    gyro_bias_random_walk: float = 1.4e-5      # rad/s²/√Hz, bias drift
    gyro_bias_init_std: float = 0.01           # rad/s, prior std of each bias component
    gyro_scale_noise: float = 0.0012           # √s, rate-proportional gyro noise (scale errors)
    acc_noise_density: float = 0.12            # m/s²/√Hz, incl. unmodelled linear acceleration
    acc_norm_tolerance: float = 100.0          # m/s², reject acc when ||a| - g| exceeds it
    acc_gate_chi2: float = 0.0                 # acc innovation gate (χ²(2); rigid_body χ²(3))
    acc_lowpass_tau: float = 0.5               # s, 2nd-order low-pass of the world-frame tilt
    gravity: float = 9.80665                   # m/s², local gravity magnitude
    mag_noise_density: float = 2e-6            # T/√Hz, incl. small unmodelled disturbances
    mag_norm_tolerance: float = 0.08           # relative, reject mag when ||m|/ref - 1| exceeds it
    mag_dip_tolerance: float = 5.0 * _DEG      # rad, reject mag when |dip - ref| exceeds it
    mag_heading_gate: float = 20.0 * _DEG      # rad, largest heading innovation fused, 0 = off
    mag_gate_timeout: float = 20.0             # s without a fused heading: open the gate
    mag_disturbance_hold: float = 0.0          # s after a norm/dip rejection without fusing
    mag_reference_norm: float = 0.0            # T, 0 = learn during alignment
    mag_reference_dip: float = math.nan        # rad, NaN = learn during alignment
    mag_reference_time: float = 1.0            # s of accepted mag samples to learn the reference
    rest_gyro_threshold: float = 2.0 * _DEG    # rad/s, on the bias-corrected, low-passed rate
    rest_acc_threshold: float = 0.5            # m/s²
    rest_min_duration: float = 1.5             # s
    rest_filter_tau: float = 0.5               # s, low-pass for the rest detector
    rest_bias_noise_density: float = 0.004     # rad/s/√Hz, gyro noise used for bias read-off
    init_tilt_std: float = 30.0 * _DEG         # rad, prior std of roll and pitch
    init_heading_std: float = 180.0 * _DEG     # rad, prior std of heading
    aligned_tilt_std: float = 3.0 * _DEG       # rad, ALIGNING → RUNNING below this tilt std
    aligned_heading_std: float = 10.0 * _DEG   # rad, ... and this heading std (9D only)
    max_dt: float = 0.5                        # s, a longer gap re-aligns
    # orientation_rate and rigid_body only (the process noise of their extra states).
    angular_acc_noise_density: float = 30.0    # rad/s²/√Hz, white angular acceleration
    # rigid_body's motion model. The defaults hold up without aiding and without stand-stills
    # (velocity back toward 0 within about a second); config/rigid_body_navigation.yaml is
    # the slides' model for dead reckoning between stand-stills (README "Models").
    jerk_noise_density: float = 120.0          # m/s³/√Hz, white jerk
    acc_time_constant: float = 0.05            # s, a decays toward 0 (Singer); 0 = random walk
    velocity_time_constant: float = 1.0        # s, v decays toward 0 (stationary); 0 = off
    acc_bias_random_walk: float = 1e-4         # m/s³/√Hz, accelerometer bias drift
    acc_bias_init_std: float = 0.1             # m/s², prior std of each acc-bias axis
    rest_rate_std: float = 0.002               # rad/s, zero-rate pseudo-measurement at rest
    rest_velocity_std: float = 0.01            # m/s, zero-velocity pseudo-measurement at rest
    rest_updates: bool = True                  # the stand-still pseudo-measurements
    # Calibration (from `calibrate`): corrected = matrix @ (raw - offset); matrices row-major.
    gyro_bias_init: tuple[float, ...] = (0.0, 0.0, 0.0)                   # rad/s
    acc_offset: tuple[float, ...] = (0.0, 0.0, 0.0)                       # m/s²
    acc_matrix: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    mag_hard_iron: tuple[float, ...] = (0.0, 0.0, 0.0)                    # T
    mag_soft_iron: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    mag_hard_iron_online: bool = False         # refine the hard-iron offset online

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> 'EkfParams':
        """Build from a mapping, refusing unknown keys and wrong types with a clear message."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        out = cls()
        for key, value in values.items():
            if key not in known:
                raise KeyError(f'unknown estimator parameter {key!r}')
            default = getattr(out, key)
            if isinstance(default, tuple):
                if (not isinstance(value, (list, tuple)) or len(value) != len(default)
                        or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                   for v in value)):
                    raise TypeError(f'parameter {key!r} must be a list of {len(default)} '
                                    f'numbers, got {value!r}')
                setattr(out, key, tuple(float(v) for v in value))
                continue
            if isinstance(default, str):
                if not isinstance(value, str):
                    raise TypeError(f'parameter {key!r} must be a string, got {value!r}')
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError(f'parameter {key!r} must be a bool, got {value!r}')
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f'parameter {key!r} must be a number, got {value!r}')
            setattr(out, key, type(default)(value))
        out.validate()
        return out

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first parameter out of its range."""
        positive = ('gyro_noise_density', 'gyro_bias_random_walk', 'gyro_bias_init_std',
                    'acc_noise_density', 'acc_norm_tolerance', 'gravity', 'mag_noise_density',
                    'mag_norm_tolerance', 'mag_dip_tolerance', 'mag_reference_time',
                    'rest_gyro_threshold', 'rest_acc_threshold', 'rest_filter_tau',
                    'rest_bias_noise_density', 'init_tilt_std', 'init_heading_std',
                    'aligned_tilt_std', 'aligned_heading_std', 'max_dt',
                    'angular_acc_noise_density', 'jerk_noise_density', 'acc_bias_random_walk',
                    'acc_bias_init_std', 'rest_rate_std', 'rest_velocity_std')
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'parameter {name!r} must be finite and > 0, got {v!r}')
        for name in ('acc_gate_chi2', 'mag_reference_norm', 'rest_min_duration',
                     'gyro_scale_noise',
                     'acc_lowpass_tau', 'mag_heading_gate', 'mag_gate_timeout',
                     'mag_disturbance_hold', 'acc_time_constant',
                     'velocity_time_constant'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'parameter {name!r} must be finite and >= 0, got {v!r}')
        if self.model not in MODELS:
            raise ValueError(f"parameter 'model' must be one of {list(MODELS)}, "
                             f'got {self.model!r}')
        if not (0.0 < self.gravity < 100.0):
            raise ValueError(f"parameter 'gravity' must be in (0, 100) m/s², got {self.gravity}")
        if self.mag_reference_norm > 1e-3:
            raise ValueError("parameter 'mag_reference_norm' is in tesla (Earth: about 5e-5); "
                             f'got {self.mag_reference_norm}')
        for name in ('gyro_bias_init', 'acc_offset', 'acc_matrix', 'mag_hard_iron',
                     'mag_soft_iron'):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f'parameter {name!r} must be finite')
        if any(abs(v) > 1e-3 for v in self.mag_hard_iron):
            raise ValueError("parameter 'mag_hard_iron' is in tesla (|offset| < 1e-3)")
        d = self.mag_reference_dip
        if not math.isnan(d) and not (-math.pi / 2 <= d <= math.pi / 2):
            raise ValueError(f"parameter 'mag_reference_dip' must be in [-π/2, π/2] rad, got {d}")


@dataclass(frozen=True)
class EkfCoefficients:
    """Quantities derived once from :class:`EkfParams` for the hot path (squared densities)."""

    gyro_var: float            # (rad/s)²/Hz
    scale_var: float           # s
    bias_var: float            # (rad/s²)²/Hz
    acc_var_g2: float          # 1/Hz: acc noise density² / g²
    inv_gravity: float         # s²/m
    mag_var: float             # T²/Hz
    heading_gate2: float       # rad²
    rest_var: float            # (rad/s)²/Hz

    @classmethod
    def of(cls, p: EkfParams) -> 'EkfCoefficients':
        """Derive the coefficients of ``p``."""
        return cls(gyro_var=p.gyro_noise_density ** 2, scale_var=p.gyro_scale_noise ** 2,
                   bias_var=p.gyro_bias_random_walk ** 2,
                   acc_var_g2=(p.acc_noise_density / p.gravity) ** 2,
                   inv_gravity=1.0 / p.gravity, mag_var=p.mag_noise_density ** 2,
                   heading_gate2=p.mag_heading_gate ** 2,
                   rest_var=p.rest_bias_noise_density ** 2)


@dataclass
class EkfState:
    """Everything that evolves; ``get_state``/``set_state`` round-trip it (e.g. for tests)."""

    q: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    b: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    P: tuple[float, ...] = ()
    status: Status = Status.UNINITIALISED
    t: float = math.nan
    dt: float = 0.01
    t_mag: float = math.nan
    t_mag_fused: float = -math.inf
    t_mag_disturbed: float = -math.inf
    mag_z_lp: float = 0.0
    dt_mag_last: float = 0.01
    omega: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    gyr_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rest_time: float = 0.0
    rest_sum: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    tilt_lp: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    tilt_lp_ok: bool = False
    at_rest: bool = False
    acc_rejected: bool = False
    mag_rejected: bool = False
    mag_ref_norm: float = 0.0
    mag_ref_dip: float = math.nan
    mag_ref_sum: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    mag_ref_ok: bool = False
    counters: list[int] = field(default_factory=lambda: [0] * len(Reject))
    x: list[float] = field(default_factory=list)      # further nominal states (other models)
    P_full: Any = None       # their n×n covariance (numpy; orientation_rate: 45 packed floats)
    origin_t: float = math.nan   # rigid_body: when the position origin was set (s)
    navigating: bool = False     # rigid_body: aligned once, the position integrates
    acc_nis_sum: float = 0.0
    acc_updates: int = 0
    mag_nis_sum: float = 0.0
    mag_updates: int = 0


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


class OrientationEKF:
    """Quaternion EKF: feed samples with :meth:`update_imu` and :meth:`update_mag`.

    Example (no ROS needed)::

        ekf = OrientationEKF(EkfParams(use_mag=False))
        for t, gyr, acc in samples:
            ekf.update_imu(t, gyr, acc)
        q_wb, cov = ekf.quaternion(), ekf.orientation_covariance()
    """

    def __init__(self, params: EkfParams | None = None) -> None:
        self.params = params if params is not None else EkfParams()
        self.params.validate()
        self.state = EkfState()
        self.reset()

    # -- state handling ------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything but the parameters: the next IMU sample re-aligns."""
        p = self.params
        self.state = EkfState()
        self.state.b = list(p.gyro_bias_init)
        self._calibration()
        self.state.mag_ref_norm = p.mag_reference_norm
        self.state.mag_ref_dip = p.mag_reference_dip
        self.state.mag_ref_ok = p.mag_reference_norm > 0 and not math.isnan(p.mag_reference_dip)
        self.state.P = self._initial_covariance()

    def _calibration(self) -> None:
        """Derive what the hot path needs from the parameters (coefficients, calibration)."""
        p = self.params
        self.coef = EkfCoefficients.of(p)
        eye = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._acc_cal = (p.acc_offset, p.acc_matrix) if (
            any(p.acc_offset) or p.acc_matrix != eye) else None
        self._mag_cal = (p.mag_hard_iron, p.mag_soft_iron) if (
            any(p.mag_hard_iron) or p.mag_soft_iron != eye or p.mag_hard_iron_online) else None
        if p.mag_hard_iron_online:
            from .calibration import HardIronEstimator
            self.hard_iron = HardIronEstimator()
        else:
            self.hard_iron = None

    def get_state(self) -> EkfState:
        """Return a deep copy of the state."""
        return copy.deepcopy(self.state)

    def set_state(self, state: EkfState) -> None:
        """Replace the state (a copy is taken)."""
        self.state = copy.deepcopy(state)

    def set_params(self, params: EkfParams) -> None:
        """Apply new parameters atomically (validated first; the state is kept)."""
        params.validate()
        if params.use_mag != self.params.use_mag:
            raise ValueError('use_mag cannot change while running; create a new filter')
        self.params = params
        self._calibration()
        s = self.state
        if params.mag_reference_norm > 0 and not math.isnan(params.mag_reference_dip):
            s.mag_ref_norm, s.mag_ref_dip, s.mag_ref_ok = (
                params.mag_reference_norm, params.mag_reference_dip, True)

    def _initial_covariance(self, bias_var: tuple[float, float, float] | None = None,
                            ) -> tuple[float, ...]:
        p = self.params
        P = np.zeros((6, 6))
        P[0, 0] = P[1, 1] = p.init_tilt_std ** 2
        P[2, 2] = p.init_heading_std ** 2
        bv = bias_var if bias_var is not None else (p.gyro_bias_init_std ** 2,) * 3
        P[3, 3], P[4, 4], P[5, 5] = bv
        return pack_covariance(P)

    # -- outputs -------------------------------------------------------------------------------

    def quaternion(self) -> Array:
        """Return ``q_wb`` as ``[w, x, y, z]``."""
        return np.array(self.state.q)

    def gyro_bias(self) -> Array:
        """Return the gyroscope-bias estimate (rad/s, body frame)."""
        return np.array(self.state.b)

    def angular_rate(self) -> Array:
        """Return the latest bias-corrected body rate (rad/s)."""
        return np.array(self.state.omega)

    def covariance(self) -> Array:
        """Return the 6×6 error-state covariance ``[δθ_w, δb_g]`` (rad², rad²/s², rad²/s)."""
        return unpack_covariance(self.state.P)

    def orientation_covariance(self) -> Array:
        """Return the 3×3 covariance (rad²) of the attitude error about the world x, y, z axes."""
        return self.covariance()[THETA, THETA]

    def bias_covariance(self) -> Array:
        """Return the 3×3 covariance ((rad/s)²) of the gyroscope bias."""
        return self.covariance()[GYRO_BIAS, GYRO_BIAS]

    @property
    def aligned(self) -> bool:
        """Whether the estimate is good enough to publish."""
        return self.state.status == Status.RUNNING

    # -- the filter ----------------------------------------------------------------------------

    def update_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike | None) -> bool:
        """Process one IMU sample: time ``t`` (s), ``gyr`` (rad/s, body), ``acc`` (m/s², body).

        ``acc=None`` (not provided) propagates with the gyroscope only. Returns whether the
        sample was used. A non-finite value or a time that does not increase rejects the sample
        (counted in ``state.counters``) and leaves the state unchanged.
        """
        r = self._accept_imu(t, gyr, acc)
        if r.__class__ is bool:
            return r
        dt, gx, gy, gz, ax, ay, az, an2 = r
        s, p = self.state, self.params
        s.t = t
        self.detect_rest(dt, gx, gy, gz, ax, ay, az)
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
        # errors (so fast rotations are honestly less certain).
        co = self.coef
        qg = (co.gyro_var + co.scale_var * nw * nw) * dt
        qb = co.bias_var * dt
        a00 += 2 * m00 + qg
        a01 += m01 + m10
        a02 += m02 + m20
        a11 += 2 * m11 + qg
        a12 += m12 + m21
        a22 += 2 * m22 + qg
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

        # Accelerometer → tilt (the world-frame tilt error, see _tilt_innovation).
        zt = self._tilt_innovation(dt, acc is None, an2, ax, ay, az,
                                   r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if zt is not None:
            z0, z1, lowpass = zt
            ra = co.acc_var_g2 / dt
            s00, s01, s11 = a00 + ra, a01, a11 + ra
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            nis = z0 * (i00 * z0 + i01 * z1) + z1 * (i01 * z0 + i11 * z1)
            if p.acc_gate_chi2 > 0 and nis > p.acc_gate_chi2 and s.status == Status.RUNNING:
                s.counters[Reject.ACC_GATE] += 1
                s.acc_rejected = True
            else:
                s.acc_nis_sum += nis
                s.acc_updates += 1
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
                q0, q1, q2, q3 = _inject(q0, q1, q2, q3, d0, d1, d2)
                s.b = [b0 + u3 * z0 + v3 * z1, b1 + u4 * z0 + v4 * z1, b2 + u5 * z0 + v5 * z1]
                if lowpass:
                    self._tilt_lowpass_correct(d0, d1)

        s.P = (a00, a01, a02, c00, c01, c02, a11, a12, c10, c11, c12, a22, c20, c21, c22,
               b00, b01, b02, b11, b12, b22)
        n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        s.q = [q0 * n, q1 * n, q2 * n, q3 * n]
        if s.at_rest:
            # Bias read-off from the mean rate over READOFF_PERIOD (the same information as
            # every sample for white gyro noise, at a fraction of the cost).
            acc_r = s.rest_sum
            acc_r[0] += gx * dt
            acc_r[1] += gy * dt
            acc_r[2] += gz * dt
            acc_r[3] += dt
            if acc_r[3] >= READOFF_PERIOD:
                T = acc_r[3]
                self._bias_readoff(T, acc_r[0] / T, acc_r[1] / T, acc_r[2] / T)
                acc_r[0] = acc_r[1] = acc_r[2] = acc_r[3] = 0.0
        elif s.rest_sum[3]:
            s.rest_sum = [0.0, 0.0, 0.0, 0.0]
        if s.status != Status.RUNNING:
            self._update_status()
        return True

    def update_mag(self, t: float, mag: ArrayLike) -> bool:
        """Fuse one magnetometer sample ``mag`` (T, body) at the current state (heading only).

        Returns whether it was used; the reasons for not using it are counted.
        """
        s, p = self.state, self.params
        if not p.use_mag:
            return False
        mx, my, mz = float(mag[0]), float(mag[1]), float(mag[2])
        if not math.isfinite(mx + my + mz):
            s.counters[Reject.NON_FINITE] += 1
            return False
        if self._mag_cal is not None:
            cal = self._mag_cal
            if self.hard_iron is not None:
                self.hard_iron.update((mx, my, mz))
                if self.hard_iron.ready:
                    cal = (tuple(self.hard_iron.offset()), cal[1])
            mx, my, mz = _apply(cal, mx, my, mz)
        mn = math.sqrt(mx * mx + my * my + mz * mz)
        if mn < 1e-9:
            s.counters[Reject.ZERO_VECTOR] += 1
            return False
        if s.status == Status.UNINITIALISED:
            s.counters[Reject.MAG_BEFORE_ALIGNED] += 1
            return False
        q0, q1, q2, q3 = s.q
        # World-frame field: rows of R_wb applied to m.
        wx = ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * mx + 2 * (q1 * q2 - q0 * q3) * my
              + 2 * (q1 * q3 + q0 * q2) * mz)
        wy = (2 * (q1 * q2 + q0 * q3) * mx + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * my
              + 2 * (q2 * q3 - q0 * q1) * mz)
        wz = (2 * (q1 * q3 - q0 * q2) * mx + 2 * (q2 * q3 + q0 * q1) * my
              + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * mz)
        hn = math.sqrt(wx * wx + wy * wy)
        dip = math.atan2(-wz, hn)
        s.mag_rejected = True
        if not s.mag_ref_ok:
            if not self._tilt_known():
                s.counters[Reject.MAG_BEFORE_ALIGNED] += 1
                return False
            self._learn_mag_reference(mn, dip)
        elif abs(mn / s.mag_ref_norm - 1.0) > p.mag_norm_tolerance:
            s.counters[Reject.MAG_NORM] += 1
            s.t_mag_disturbed = t
            return False
        elif abs(dip - s.mag_ref_dip) > p.mag_dip_tolerance:
            s.counters[Reject.MAG_DIP] += 1
            s.t_mag_disturbed = t
            return False
        elif t - s.t_mag_disturbed < p.mag_disturbance_hold:
            # Norm and dip look right again, but the field was disturbed a moment ago.
            s.counters[Reject.MAG_HOLD] += 1
            return False
        if hn < 1e-9:
            return False
        # Heading error: the world z rotation taking the horizontal field onto north (+y).
        z = math.atan2(wx, wy)
        dt_m = self._mag_interval(t)
        r = self.coef.mag_var / (dt_m * hn * hn)
        # H = [jx, jy, 1, 0, ...]: through the dip, a tilt error moves the horizontal field
        # too (tilt along the field's horizontal direction n: jx, jy = tan(dip) n). Once the
        # reference is known, H is taken there (north along +y, the reference dip) rather than
        # at the estimated field: at the estimate, a heading error leaks into jx and the filter
        # gains tilt information it does not have; with rigid_body (whose tilt is held only
        # weakly) the Monte Carlo attitude NEES was 10.6 that way and 2.7 this way.
        if s.mag_ref_ok:
            hph = self._heading_prior(0.0, math.tan(s.mag_ref_dip))
        else:
            tn = -wz / (hn * hn)
            hph = self._heading_prior(tn * wx, tn * wy)
        sv = hph + r
        nis = z * z / sv
        if p.mag_heading_gate > 0 and s.status == Status.RUNNING:
            # The gate looks at the heading innovation low-passed over about a second: a
            # consistent offset is a disturbed field that passed the norm and dip tests, while
            # sample-to-sample noise is not. Beyond the gate (or 3σ of the heading, if larger)
            # the sample is not fused; after mag_gate_timeout without a fused sample the gate
            # opens, so that a heading that really drifted can be corrected.
            zl = s.mag_z_lp + dt_m / (MAG_GATE_TAU + dt_m) * (z - s.mag_z_lp)
            s.mag_z_lp = zl
            if (zl * zl > max(self.coef.heading_gate2, 9.0 * hph)
                    and t - s.t_mag_fused < p.mag_gate_timeout):
                s.counters[Reject.MAG_GATE] += 1
                return False
        else:
            s.mag_z_lp = 0.0
        d2 = self._heading_fuse(z, sv)
        s.mag_rejected = False
        s.t_mag_fused = t
        s.mag_z_lp -= d2
        s.mag_nis_sum += nis
        s.mag_updates += 1
        if s.status != Status.RUNNING:
            self._update_status()
        return True

    # -- helpers -------------------------------------------------------------------------------

    def _heading_prior(self, jx: float, jy: float) -> float:
        """Return ``H P Hᵀ`` for the heading row ``H = [jx, jy, 1, 0, 0, 0]`` (rad²)."""
        P = self.state.P
        h = [jx * P[0] + jy * P[1] + P[2], jx * P[1] + jy * P[6] + P[7],
             jx * P[2] + jy * P[7] + P[11], jx * P[3] + jy * P[8] + P[12],
             jx * P[4] + jy * P[9] + P[13], jx * P[5] + jy * P[10] + P[14]]   # P H^T
        self._h = h
        return jx * h[0] + jy * h[1] + h[2]

    def _heading_fuse(self, z: float, sv: float) -> float:
        """Fuse the heading innovation ``z`` (rad, variance ``sv``); return the correction.

        A Schmidt ("consider") update: the tilt is not corrected by the magnetometer (heading
        only), yet its uncertainty is counted in ``sv``. With a zero tilt gain the Joseph form
        reduces to the optimal update everywhere but the tilt block, which stays unchanged.
        """
        s, h, P = self.state, self._h, self.state.P
        k = [x / sv for x in h]
        Pn = list(_sym_update(P, k, h))
        Pn[0], Pn[1], Pn[6] = P[0], P[1], P[6]
        s.P = tuple(Pn)
        d2 = k[2] * z
        q0, q1, q2, q3 = s.q
        s.q = list(_inject(q0, q1, q2, q3, 0.0, 0.0, d2))
        b = s.b
        s.b = [b[0] + k[3] * z, b[1] + k[4] * z, b[2] + k[5] * z]
        return d2

    def _mag_interval(self, t: float) -> float:
        """Return the time since the previous magnetometer sample (the IMU's dt if unknown)."""
        s = self.state
        dt = t - s.t_mag
        s.t_mag = t
        if not (dt > 0.0) or dt > self.params.max_dt:
            dt = s.dt
        s.dt_mag_last = dt
        return dt

    def _tilt_known(self) -> bool:
        P = self.state.P
        lim = self.params.aligned_tilt_std ** 2
        return P[_PACK[0][0]] < lim and P[_PACK[1][1]] < lim

    def _learn_mag_reference(self, norm: float, dip: float) -> None:
        s, p = self.state, self.params
        acc = s.mag_ref_sum
        acc[0] += norm
        acc[1] += dip
        acc[2] += 1.0
        n_needed = max(1.0, p.mag_reference_time / s.dt_mag_last)
        if p.mag_reference_norm > 0:
            s.mag_ref_norm = p.mag_reference_norm
        else:
            s.mag_ref_norm = acc[0] / acc[2]
        if math.isnan(p.mag_reference_dip):
            s.mag_ref_dip = acc[1] / acc[2]
        else:
            s.mag_ref_dip = p.mag_reference_dip
        if acc[2] >= n_needed:
            s.mag_ref_ok = True

    def _initialise(self, t: float, gyr: tuple[float, float, float],
                    acc: tuple[float, float, float]) -> None:
        """Set the attitude from one accelerometer sample (heading 0); P stays wide."""
        s = self.state
        ax, ay, az = acc
        n = math.sqrt(ax * ax + ay * ay + az * az)
        ux, uy, uz = ax / n, ay / n, az / n
        # Shortest rotation taking the body-frame "up" u onto world +z: q = [1 + uz, uy, -ux, 0].
        if uz > -0.999999:
            q = [1.0 + uz, uy, -ux, 0.0]
        else:
            q = [0.0, 1.0, 0.0, 0.0]
        qn = math.sqrt(sum(x * x for x in q))
        s.q = [x / qn for x in q]
        s.t = t
        s.acc_lp = [ax, ay, az]
        s.gyr_lp = list(gyr)
        s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]
        s.status = Status.ALIGNING

    def _realign(self, t: float, gyr: tuple[float, float, float],
                 acc: tuple[float, float, float]) -> None:
        """After a gap: keep q and the bias, widen the attitude covariance, align again."""
        s = self.state
        P = unpack_covariance(s.P)
        bias_var = (P[3, 3], P[4, 4], P[5, 5])
        s.P = self._initial_covariance(bias_var)
        s.t = t
        s.rest_time = 0.0
        s.at_rest = False
        s.tilt_lp_ok = False
        s.status = Status.ALIGNING
        s.acc_lp = list(acc)
        s.gyr_lp = list(gyr)

    def _tilt_innovation(self, dt: float, missing: bool, an2: float, ax: float, ay: float,
                         az: float, r00: float, r01: float, r02: float, r10: float, r11: float,
                         r12: float, r20: float, r21: float, r22: float
                         ) -> tuple[float, float, bool] | None:
        """Return the tilt innovation ``(z0, z1, low-passed)`` (rad, world x/y) or None.

        The specific force rotated into the world by ``R_wb`` (rows ``r..``) over g: its
        horizontal part is the tilt error for small errors, linear in the acceleration so that
        linear accelerations average out (and the 2nd-order low-pass removes the rest). None
        (counted) when the sample is missing, zero or fails the norm test.
        """
        s, p = self.state, self.params
        s.acc_rejected = True
        an = math.sqrt(an2)
        if missing:
            return None
        if an < 1e-3:
            s.counters[Reject.ZERO_VECTOR] += 1
            return None
        if abs(an - p.gravity) > p.acc_norm_tolerance:
            s.counters[Reject.ACC_NORM] += 1
            return None
        s.acc_rejected = False
        ig = self.coef.inv_gravity
        ux = (r00 * ax + r01 * ay + r02 * az) * ig
        uy = (r10 * ax + r11 * ay + r12 * az) * ig
        if s.status != Status.RUNNING:
            # Large errors while aligning: the exact rotation taking u onto +z.
            uz = (r20 * ax + r21 * ay + r22 * az) * ig
            sh = math.sqrt(ux * ux + uy * uy)
            scale = math.atan2(sh, uz) / sh if sh > 1e-9 else 1.0
            ux, uy = ux * scale, uy * scale
        z0, z1 = uy, -ux                           # rotation vector taking u onto +z
        lowpass = p.acc_lowpass_tau > 0.0 and s.status == Status.RUNNING
        if lowpass:
            lp = s.tilt_lp
            if not s.tilt_lp_ok:            # start the filter at the current signal
                lp[0] = lp[2] = z0
                lp[1] = lp[3] = z1
                s.tilt_lp_ok = True
            al = dt / (p.acc_lowpass_tau + dt)
            lp[0] += al * (z0 - lp[0])
            lp[1] += al * (z1 - lp[1])
            lp[2] += al * (lp[0] - lp[2])
            lp[3] += al * (lp[1] - lp[3])
            z0, z1 = lp[2], lp[3]
        return z0, z1, lowpass

    def _tilt_lowpass_correct(self, d0: float, d1: float) -> None:
        """Correct the filtered tilt error by the applied correction (same world frame)."""
        lp = self.state.tilt_lp
        lp[0] -= d0
        lp[1] -= d1
        lp[2] -= d0
        lp[3] -= d1

    def _accept_imu(self, t: float, gyr: ArrayLike, acc: ArrayLike | None
                    ) -> tuple[float, ...] | bool:
        """Apply the checks every model shares to one IMU sample (calibration, NaN, time).

        Returns ``(dt, gx, gy, gz, ax, ay, az, |acc|²)`` to go on with, or the bool that
        :meth:`update_imu` returns (the first sample aligns, a gap re-aligns).
        """
        s = self.state
        gx, gy, gz = float(gyr[0]), float(gyr[1]), float(gyr[2])
        if acc is None:
            if s.status == Status.UNINITIALISED:
                return False
            ax = ay = az = 0.0
        else:
            ax, ay, az = float(acc[0]), float(acc[1]), float(acc[2])
            if self._acc_cal is not None:
                ax, ay, az = _apply(self._acc_cal, ax, ay, az)
        if not math.isfinite(gx + gy + gz + ax + ay + az + t):
            s.counters[Reject.NON_FINITE] += 1
            return False
        an2 = ax * ax + ay * ay + az * az
        if s.status == Status.UNINITIALISED:
            if an2 < 1e-6:
                s.counters[Reject.ZERO_VECTOR] += 1
                return False
            self._initialise(t, (gx, gy, gz), (ax, ay, az))
            return True
        dt = t - s.t
        if not dt > 0.0:
            s.counters[Reject.TIME_NOT_INCREASING] += 1
            return False
        if dt > self.params.max_dt:
            s.counters[Reject.GAP] += 1
            self._realign(t, (gx, gy, gz), (ax, ay, az))
            return True
        return dt, gx, gy, gz, ax, ay, az, an2

    def detect_rest(self, dt: float, gx: float, gy: float, gz: float,
                    ax: float, ay: float, az: float) -> None:
        """Advance the stand-still detector by one sample (rad/s, m/s²; shared by all filters).

        Sets ``state.at_rest`` after ``rest_min_duration`` below the thresholds.
        """
        s, p = self.state, self.params
        s.dt = dt
        alpha = dt / (p.rest_filter_tau + dt)
        gl, al = s.gyr_lp, s.acc_lp
        gl[0] += alpha * (gx - gl[0])
        gl[1] += alpha * (gy - gl[1])
        gl[2] += alpha * (gz - gl[2])
        al[0] += alpha * (ax - al[0])
        al[1] += alpha * (ay - al[1])
        al[2] += alpha * (az - al[2])
        thg = p.rest_gyro_threshold * p.rest_gyro_threshold
        tha = p.rest_acc_threshold * p.rest_acc_threshold
        dg = (gx - gl[0]) ** 2 + (gy - gl[1]) ** 2 + (gz - gl[2]) ** 2
        da = (ax - al[0]) ** 2 + (ay - al[1]) ** 2 + (az - al[2]) ** 2
        b = s.b
        ng = (gl[0] - b[0]) ** 2 + (gl[1] - b[1]) ** 2 + (gl[2] - b[2]) ** 2
        if dg < thg and ng < thg and da < tha:
            s.rest_time += dt
        else:
            s.rest_time = 0.0
        s.at_rest = s.rest_time >= p.rest_min_duration

    def _bias_readoff(self, dt: float, gx: float, gy: float, gz: float) -> None:
        """At rest the gyroscope measures its bias: three scalar updates on ``δb``.

        ``gx, gy, gz`` is the mean rate (rad/s) over the last ``dt`` seconds.
        """
        s = self.state
        r = self.coef.rest_var / dt
        P = s.P
        q0, q1, q2, q3 = s.q
        for j, g in ((3, gx), (4, gy), (5, gz)):
            h = [P[_PACK[j][i]] for i in range(6)]
            sv = h[j] + r
            z = g - s.b[j - 3]
            k = [x / sv for x in h]
            P = _sym_update(P, k, h)
            d = [x * z for x in k]
            q0, q1, q2, q3 = _inject(q0, q1, q2, q3, d[0], d[1], d[2])
            s.b = [s.b[0] + d[3], s.b[1] + d[4], s.b[2] + d[5]]
        s.P = P
        s.q = [q0, q1, q2, q3]
        s.omega = [gx - s.b[0], gy - s.b[1], gz - s.b[2]]

    def _update_status(self) -> None:
        s, p = self.state, self.params
        if s.status != Status.ALIGNING:
            return
        P = s.P
        ok = self._tilt_known()
        if p.use_mag:
            ok = ok and P[_PACK[2][2]] < p.aligned_heading_std ** 2 and s.mag_ref_ok
        if ok:
            s.status = Status.RUNNING


# The packed covariance is the row-wise upper triangle of P over [δθ, δb], i.e. the order
# (A00 A01 A02 C00 C01 C02 A11 A12 C10 C11 C12 A22 C20 C21 C22 B00 B01 B02 B11 B12 B22)
# with A = P[θ,θ], C = P[θ,b], B = P[b,b]; the hot path unpacks it in that order.
def _apply(cal: tuple[tuple[float, ...], tuple[float, ...]], x: float, y: float,
           z: float) -> tuple[float, float, float]:
    """Return ``M @ (v - offset)`` for ``cal = (offset, M row-major)``."""
    (o0, o1, o2), m = cal
    x, y, z = x - o0, y - o1, z - o2
    return (m[0] * x + m[1] * y + m[2] * z, m[3] * x + m[4] * y + m[5] * z,
            m[6] * x + m[7] * y + m[8] * z)


def _inject(q0: float, q1: float, q2: float, q3: float,
            dx: float, dy: float, dz: float) -> tuple[float, float, float, float]:
    """Return ``Exp(δθ) ⊗ q`` (world-frame correction), first-order exponential, normalised."""
    hx, hy, hz = 0.5 * dx, 0.5 * dy, 0.5 * dz
    r0 = q0 - hx * q1 - hy * q2 - hz * q3
    r1 = q1 + hx * q0 + hy * q3 - hz * q2
    r2 = q2 - hx * q3 + hy * q0 + hz * q1
    r3 = q3 + hx * q2 - hy * q1 + hz * q0
    n = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    return r0 * n, r1 * n, r2 * n, r3 * n


def make_filter(params: EkfParams | None = None) -> OrientationEKF:
    """Return the filter of ``params.model`` (see :data:`MODELS`); all share this API."""
    p = params if params is not None else EkfParams()
    if p.model == 'orientation_rate':
        from .rate import OrientationRateEKF
        return OrientationRateEKF(p)
    if p.model == 'rigid_body':
        from .rigid_body import RigidBodyEKF
        return RigidBodyEKF(p)
    return OrientationEKF(p)


@dataclass
class BatchResult:
    """Per-IMU-sample outputs of :func:`run_batch` (N samples)."""

    q: Array            # (N, 4) q_wb, [w, x, y, z]
    cov: Array          # (N, 3, 3) attitude-error covariance, rad², world axes
    bias: Array         # (N, 3) gyroscope bias, rad/s
    omega: Array        # (N, 3) bias-corrected rate, rad/s
    status: Array       # (N,) Status values
    at_rest: Array      # (N,) bool
    acc_rejected: Array  # (N,) bool
    mag_rejected: Array  # (N,) bool, for the latest magnetometer sample
    used: Array         # (N,) bool, whether the IMU sample was accepted
    counters: list[int]


def run_batch(params: EkfParams, t_imu: ArrayLike, gyr: ArrayLike, acc: ArrayLike,
              t_mag: ArrayLike | None = None, mag: ArrayLike | None = None,
              ekf: OrientationEKF | None = None) -> BatchResult:
    """Run the filter over arrays: times in s (increasing), ``gyr`` rad/s, ``acc`` m/s², ``mag`` T.

    A magnetometer sample is fused right after the last IMU sample whose stamp is not later
    than its own (so an IMU sample comes before a magnetometer sample with the same stamp): the
    same sequence of :meth:`OrientationEKF.update_imu` / :meth:`~OrientationEKF.update_mag`
    calls as the node and ``replay`` make, whatever order the messages arrive in.
    """
    f = ekf if ekf is not None else make_filter(params)
    t_imu = np.asarray(t_imu, dtype=float)
    gyr_l = np.asarray(gyr, dtype=float).tolist()
    acc_l = np.asarray(acc, dtype=float).tolist()
    n = len(t_imu)
    if t_mag is None or mag is None or not params.use_mag:
        t_m, mag_l = np.zeros(0), []
    else:
        t_m = np.asarray(t_mag, dtype=float)
        mag_l = np.asarray(mag, dtype=float).tolist()
    # After IMU sample i, fuse the magnetometer samples older than IMU sample i + 1.
    mag_end = np.searchsorted(t_m, np.append(t_imu[1:], np.inf), side='left').tolist()
    q = np.empty((n, 4))
    cov = np.empty((n, 3, 3))
    bias = np.empty((n, 3))
    omega = np.empty((n, 3))
    status = np.empty(n, dtype=np.int8)
    flags = np.empty((n, 4), dtype=bool)
    tl = t_imu.tolist()
    tm = t_m.tolist()
    j = 0
    s = f.state
    for i in range(n):
        used = f.update_imu(tl[i], gyr_l[i], acc_l[i])
        # The outputs of sample i are those published for it: before later magnetometer data.
        s = f.state
        q[i] = s.q
        P = s.P
        cov[i] = ((P[0], P[1], P[2]), (P[1], P[6], P[7]), (P[2], P[7], P[11]))
        bias[i] = s.b
        omega[i] = s.omega
        status[i] = s.status
        flags[i] = (s.at_rest, s.acc_rejected, s.mag_rejected, used)
        end = mag_end[i]
        while j < end:
            f.update_mag(tm[j], mag_l[j])
            j += 1
    return BatchResult(q=q, cov=cov, bias=bias, omega=omega, status=status, at_rest=flags[:, 0],
                       acc_rejected=flags[:, 1], mag_rejected=flags[:, 2], used=flags[:, 3],
                       counters=list(s.counters))
