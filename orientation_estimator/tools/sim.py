"""Simulated IMU recordings from the seed's sensor models, for tests and benchmarks.

A trajectory alternates rests and smooth rotations (sums of sinusoids of the body rate); the
orientation is integrated with the closed-form ZOH step, and the sensors follow the slide
"Sensor model for kinematic model": ``y_gyro = ω_b + b_gyro + e``,
``y_acc = R_wb^T (a_w - g_w) + b_acc + e``, ``y_mag = R_wb^T m_w + e`` (ENU, SI units, tesla).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..core.conventions import GRAVITY
from ..core.rotation import quat_to_matrix, quat_zoh_step

Array = NDArray[np.float64]

EARTH_FIELD_ENU = np.array([0.0, 19e-6, -44e-6])
"""A mid-latitude field (T): 19 µT north, 44 µT down (dip ≈ 66.6°)."""


@dataclass
class SimConfig:
    """Trajectory and sensor parameters (SI units; noise as per-sample standard deviations)."""

    duration: float = 60.0            # s
    rate: float = 200.0               # Hz
    rest_every: float = 10.0          # s between the starts of two rests
    rest_length: float = 3.0          # s
    first_rest: float = 3.0           # s of rest at the start
    max_rate: float = 1.5             # rad/s, amplitude of each body-rate axis
    gyro_bias: tuple[float, float, float] = (0.01, -0.02, 0.015)     # rad/s
    acc_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)           # m/s²
    gyro_noise: float = 0.003         # rad/s
    acc_noise: float = 0.03           # m/s²
    mag_noise: float = 0.3e-6         # T
    mag_field: tuple[float, float, float] = tuple(EARTH_FIELD_ENU)   # T, ENU
    q0: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    translation: float = 0.0          # m, largest displacement per axis and motion segment
    seed: int = 0


@dataclass
class SimRecording:
    """Simulated samples and the truth (N samples)."""

    t: Array
    gyr: Array
    acc: Array
    mag: Array
    q_true: Array
    omega_true: Array
    at_rest: Array
    config: SimConfig = field(default_factory=SimConfig)
    p_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m, world
    v_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m/s, world
    a_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m/s², world


def body_rate(t: Array, cfg: SimConfig, rng: np.random.Generator) -> tuple[Array, Array]:
    """Return the true body rate (N, 3) and the rest mask of the trajectory."""
    rest = t < cfg.first_rest
    if cfg.rest_every > 0:
        phase = (t - cfg.first_rest) % cfg.rest_every
        rest |= (t >= cfg.first_rest) & (phase >= cfg.rest_every - cfg.rest_length)
    freqs = rng.uniform(0.1, 0.8, size=(3, 3))
    phases = rng.uniform(0, 2 * math.pi, size=(3, 3))
    w = np.zeros((len(t), 3))
    for k in range(3):
        w[:, k] = sum(np.sin(2 * math.pi * freqs[k, j] * t + phases[k, j]) for j in range(3))
    w *= cfg.max_rate / 3.0
    # Smooth transitions into and out of rest (1 s ramps) keep the motion physical.
    moving = (~rest).astype(float)
    n = max(int(cfg.rate), 1)
    kernel = np.ones(n) / n
    env = np.convolve(moving, kernel, mode='same')
    env[rest] = 0.0
    return w * env[:, None], rest


def translation(t: Array, rest: Array, amplitude: float, rng: np.random.Generator
                ) -> tuple[Array, Array, Array]:
    r"""Return world position, velocity and acceleration (N, 3) moving only outside ``rest``.

    Each motion segment of length L moves every axis by
    :math:`A (s - \sin(2\pi m s)/(2\pi m))`, ``s = (t - t_0)/L``: velocity and acceleration
    are zero at both ends, so the body is really still during the rests.
    """
    n = len(t)
    p, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    offset = np.zeros(3)
    k = 0
    while k < n:
        if rest[k]:
            p[k] = offset
            k += 1
            continue
        j = k
        while j < n and not rest[j]:
            j += 1
        t0 = t[k - 1] if k > 0 else t[k]
        L = max(t[j - 1] - t0, 1e-6)
        s = (t[k:j] - t0) / L
        A = rng.uniform(-amplitude, amplitude, size=3)
        m = rng.integers(1, 4, size=3)
        for ax in range(3):
            w = 2 * math.pi * m[ax]
            p[k:j, ax] = offset[ax] + A[ax] * (s - np.sin(w * s) / w)
            v[k:j, ax] = A[ax] / L * (1 - np.cos(w * s))
            a[k:j, ax] = A[ax] / L ** 2 * w * np.sin(w * s)
        offset = offset + A
        k = j
    return p, v, a


def simulate(cfg: SimConfig | None = None) -> SimRecording:
    """Simulate gyroscope, accelerometer and magnetometer samples of a rotating body."""
    cfg = cfg or SimConfig()
    rng = np.random.default_rng(cfg.seed)
    n = int(round(cfg.duration * cfg.rate))
    dt = 1.0 / cfg.rate
    t = np.arange(n) * dt
    w, rest = body_rate(t, cfg, rng)
    q = np.empty((n, 4))
    q[0] = cfg.q0
    for k in range(1, n):
        q[k] = quat_zoh_step(q[k - 1], w[k - 1], dt)
    up = np.array([0.0, 0.0, GRAVITY])
    m_w = np.asarray(cfg.mag_field)
    if cfg.translation > 0:
        p, v, a_w = translation(t, rest, cfg.translation, rng)
    else:
        p = v = a_w = np.zeros((n, 3))
    acc = np.empty((n, 3))
    mag = np.empty((n, 3))
    for k in range(n):
        R = quat_to_matrix(q[k])
        acc[k] = R.T @ (a_w[k] + up)          # y_acc = R_wb^T (a_w - g_w)
        mag[k] = R.T @ m_w
    # The gyroscope sample k is the mean rate over [t_k - dt, t_k] (what the ZOH step used).
    gyr = np.vstack((w[:1], w[:-1])) + np.asarray(cfg.gyro_bias)
    gyr += rng.normal(scale=cfg.gyro_noise, size=gyr.shape)
    acc += np.asarray(cfg.acc_bias) + rng.normal(scale=cfg.acc_noise, size=acc.shape)
    mag += rng.normal(scale=cfg.mag_noise, size=mag.shape)
    return SimRecording(t=t, gyr=gyr, acc=acc, mag=mag, q_true=q, omega_true=w, at_rest=rest,
                        config=cfg, p_true=p, v_true=v, a_true=a_w)
