"""The estimator's parameters (:class:`EkfParams`, validated) and what the hot path derives."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

MODELS = ('orientation', 'orientation_rate', 'rigid_body')
"""The selectable models (parameter ``model``), implemented in :mod:`.models`."""

_DEG = math.pi / 180.0

MAG_DELAY_RANGE = (-0.05, 0.25)
"""Plausible magnetometer delays (s) behind the IMU stamp; an online estimate outside is unused."""

IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
"""The 3×3 identity, row-major (the default calibration matrices)."""


@dataclass
class EkfParams:
    """Tunable and structural parameters; every field has its unit (see the YAML for ranges)."""

    model: str = 'orientation'                 # 'orientation' | 'orientation_rate' | 'rigid_body'
    use_mag: bool = True
    gyro_noise_density: float = 0.004          # rad/s/√Hz, gyroscope white noise
    gyro_bias_random_walk: float = 1.4e-5      # rad/s²/√Hz, bias drift
    gyro_bias_init_std: float = 0.01           # rad/s, prior std of each bias component
    gyro_scale_noise: float = 0.0012           # √s, rate-proportional gyro noise (scale errors)
    heading_scale_noise: float = 0.002         # √s, rate-proportional heading process noise
    acc_noise_density: float = 0.12            # m/s²/√Hz, incl. unmodelled linear acceleration
    acc_norm_tolerance: float = 100.0          # m/s², reject acc when ||a| - g| exceeds it
    acc_gate_chi2: float = 0.0                 # acc innovation gate (χ²(2); rigid_body χ²(3))
    acc_lowpass_tau: float = 0.5               # s, 2nd-order low-pass of the world-frame tilt
    gravity: float = 9.80665                   # m/s², local gravity magnitude
    mag_noise_density: float = 2e-6            # T/√Hz, incl. small unmodelled disturbances
    mag_norm_tolerance: float = 0.08           # relative, reject mag when ||m|/ref - 1| exceeds it
    mag_dip_tolerance: float = 5.0 * _DEG      # rad, reject mag when |dip - ref| exceeds it
    mag_heading_gate: float = 10.0 * _DEG      # rad, largest heading innovation fused, 0 = off
    mag_gate_timeout: float = 20.0             # s without a fused heading: open the gate
    mag_disturbance_hold: float = 0.0          # s after a norm/dip rejection without fusing
    mag_reference_norm: float = 0.0            # T, 0 = learn during alignment
    mag_reference_dip: float = math.nan        # rad, NaN = learn during alignment
    mag_reference_time: float = 1.0            # s of accepted mag samples to learn the reference
    mag_delay: float = 0.0                     # s, a mag sample is the field this long before
    mag_delay_online: bool = True              # estimate mag_delay from the data
    rest_gyro_threshold: float = 2.0 * _DEG    # rad/s, on the bias-corrected, low-passed rate
    rest_acc_threshold: float = 0.5            # m/s²
    rest_min_duration: float = 1.5             # s
    rest_filter_tau: float = 0.5               # s, low-pass for the rest detector
    rest_mag_check: bool = True                # 9D: a rest leaves the field's direction still
    rest_bias_gate: float = 11.3               # χ² (3 dof): a rest's mean rate against the bias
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
    # the gyroscope's scale/misalignment (corrected = matrix @ raw, no offset: the bias states,
    # gyro_bias_init among them, are of the corrected rate); `calibrate --reference` fits it
    gyro_matrix: tuple[float, ...] = IDENTITY3
    acc_offset: tuple[float, ...] = (0.0, 0.0, 0.0)                       # m/s²
    acc_matrix: tuple[float, ...] = IDENTITY3
    mag_hard_iron: tuple[float, ...] = (0.0, 0.0, 0.0)                    # T
    mag_soft_iron: tuple[float, ...] = IDENTITY3
    mag_hard_iron_online: bool = True          # online hard iron where evidenced (BodyIronTest)
    mag_iron_window: float = 10.0              # s, window of each online sphere fit
    mag_iron_min_offset: float = 3e-6          # T, smallest online offset applied
    mag_soft_iron_online: bool = True          # online ellipsoid where evidenced (soft_iron.py)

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
                    'acc_bias_init_std', 'rest_rate_std', 'rest_velocity_std',
                    'mag_iron_window', 'mag_iron_min_offset')
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'parameter {name!r} must be finite and > 0, got {v!r}')
        for name in ('acc_gate_chi2', 'rest_bias_gate', 'mag_reference_norm',
                     'rest_min_duration', 'gyro_scale_noise', 'heading_scale_noise',
                     'acc_lowpass_tau', 'mag_heading_gate', 'mag_gate_timeout',
                     'mag_disturbance_hold', 'acc_time_constant',
                     'velocity_time_constant'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'parameter {name!r} must be finite and >= 0, got {v!r}')
        if not (math.isfinite(self.mag_delay) and MAG_DELAY_RANGE[0] <= self.mag_delay
                <= MAG_DELAY_RANGE[1]):
            raise ValueError(f"parameter 'mag_delay' must be in [{MAG_DELAY_RANGE[0]}, "
                             f'{MAG_DELAY_RANGE[1]}] s, got {self.mag_delay!r}')
        if self.model not in MODELS:
            raise ValueError(f"parameter 'model' must be one of {list(MODELS)}, "
                             f'got {self.model!r}')
        if not (0.0 < self.gravity < 100.0):
            raise ValueError(f"parameter 'gravity' must be in (0, 100) m/s², got {self.gravity}")
        if self.mag_reference_norm > 1e-3:
            raise ValueError("parameter 'mag_reference_norm' is in tesla (Earth: about 5e-5); "
                             f'got {self.mag_reference_norm}')
        for name in ('gyro_bias_init', 'gyro_matrix', 'acc_offset', 'acc_matrix',
                     'mag_hard_iron', 'mag_soft_iron'):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ValueError(f'parameter {name!r} must be finite')
        for name in ('gyro_matrix', 'acc_matrix', 'mag_soft_iron'):
            # a singular correction would zero a direction of the measurement without a word
            m = getattr(self, name)
            det = (m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
                   + m[2] * (m[3] * m[7] - m[4] * m[6]))
            if not abs(det) > 1e-6:
                raise ValueError(f'parameter {name!r} is singular (determinant {det:.3g}): a '
                                 'correction matrix must keep every direction (identity: none)')
            if name == 'gyro_matrix' and det < 0:    # every rotation's sense reversed
                raise ValueError("parameter 'gyro_matrix' must keep the axes' handedness "
                                 f'(determinant > 0), got determinant {det:.3g}')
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
    heading_scale_var: float   # s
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
                   heading_scale_var=p.heading_scale_noise ** 2,
                   bias_var=p.gyro_bias_random_walk ** 2,
                   acc_var_g2=(p.acc_noise_density / p.gravity) ** 2,
                   inv_gravity=1.0 / p.gravity, mag_var=p.mag_noise_density ** 2,
                   heading_gate2=p.mag_heading_gate ** 2,
                   rest_var=p.rest_bias_noise_density ** 2)
