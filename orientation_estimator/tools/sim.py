"""Simulated IMU recordings with disturbances, independent of the filter, for tests and benches.

The truth is a continuous-time trajectory: rests and smooth rotations (sums of sinusoids of the
body rate under a C¹ envelope), integrated with :data:`SUBSTEPS` exponential steps per sample
(vectorised, its own quaternion algebra: nothing of the filter's discretisation). The sensors
follow the slide "Sensor model for kinematic model", ``y_gyro = ω̄_b + b_gyro + e`` (ω̄: the
true mean rate over the sample period), ``y_acc = R_wbᵀ (a_w - g_w) + b_acc + e``,
``y_mag = S R_wbᵀ m_w(p) + h + e`` (ENU, SI units, tesla), plus the disturbances of
:class:`SimConfig`: a body-fixed hard/soft iron appearing at a chosen time, world-fixed dipoles
near the path, transient field spikes, taps, vibration and a gyro-bias random walk. With a
``lever_arm`` r the sensor sits at ``p + R_wb r`` from the translating point, so rotation
accelerates it (``ω̇ × r + ω × (ω × r)``) and the truth (``p``, ``v``, ``a``) is the sensor's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

GRAVITY_SIM = 9.80665
"""m/s², the simulated gravity (the filter's default)."""

Array = NDArray[np.float64]

EARTH_FIELD_ENU = np.array([0.0, 19e-6, -44e-6])
"""A mid-latitude field (T): 19 µT north, 44 µT down (dip ≈ 66.6°)."""

SUBSTEPS = 16
"""Integration steps per sample period (a power of two: the increments are reduced pairwise)."""

MU0_4PI = 1e-7
"""μ₀ / 4π, T·m/A."""


@dataclass
class SimConfig:
    """Trajectory, sensor and disturbance parameters (SI; noise as per-sample std)."""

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
    # m, body frame: where the sensor sits relative to the point that follows the translation
    # (a hand's wrist, a vehicle's centre of rotation): rotation then accelerates the sensor.
    lever_arm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    motion_ramp: float = 1.0          # s, raised-cosine start and end of each motion
    # Disturbances (all off by default).
    gyro_bias_walk: float = 0.0       # rad/s/√s, random walk of each gyro-bias axis
    gyro_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)         # scale-factor errors
    hard_iron: tuple[float, float, float] = (0.0, 0.0, 0.0)          # T, body-fixed offset
    soft_iron: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # row-major
    iron_start: float = 0.0           # s, when the hard/soft iron appears (0 = throughout)
    # World-fixed dipoles: each (x, y, z, mx, my, mz), position in m (ENU), moment in A·m².
    dipoles: tuple[tuple[float, ...], ...] = ()
    mag_spike_rate: float = 0.0       # 1/s, transient field changes (Poisson)
    mag_spike_duration: float = 0.3   # s
    mag_spike_amplitude: float = 20e-6  # T, world-fixed, random direction
    tap_rate: float = 0.0             # 1/s, taps on the housing (Poisson)
    tap_amplitude: float = 40.0       # m/s², peak of a tap's ringing (body, random direction)
    tap_gyro_amplitude: float = 0.5   # rad/s, peak of the gyroscope's ringing
    vibration_amplitude: float = 0.0  # m/s², of a body-fixed vibration
    vibration_gyro_amplitude: float = 0.0  # rad/s, its angular part (real motion)
    vibration_frequency: float = 27.0  # Hz
    vibration_burst: float = 0.0      # s on, s off; 0 = throughout
    mag_delay: float = 0.0            # s, the magnetometer measures this long before its stamp
    # Each magnetometer reading published for this many samples (a driver that sends a slower
    # magnetometer at the IMU rate and repeats its last reading); 1 = a fresh one every sample.
    mag_hold: int = 1
    # rad/s: during every rest after the first the body turns about the world vertical at this
    # constant rate instead of standing still (a turntable, a robot turning slowly in place):
    # below the stand-still detector's gyro threshold, so only the magnetometer tells it from
    # a gyro bias. Those periods are not rests in ``SimRecording.at_rest``.
    rest_turn_rate: float = 0.0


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
    # The sensor's position, velocity and acceleration (with a lever arm: not the translating
    # point's).
    p_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m, world
    v_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m/s, world
    a_true: Array = field(default_factory=lambda: np.zeros((0, 3)))      # m/s², world
    mag_disturbed: Array = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """Where the measured field differs from ``R_wbᵀ m_earth`` by more than 1 µT."""


# -- quaternion algebra of the simulator (vectorised, [w, x, y, z], Hamilton) -------------------

def _qmul(p: Array, q: Array) -> Array:
    p0, p1, p2, p3 = np.moveaxis(p, -1, 0)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    return np.stack((p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
                     p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
                     p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
                     p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0), axis=-1)


def _qexp(v: Array) -> Array:
    """Return ``Exp(v)`` of rotation vectors ``v`` (..., 3), rad."""
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * a
    s = np.where(a > 1e-12, np.sin(half) / np.where(a > 1e-12, a, 1.0), 0.5 - a * a / 48.0)
    return np.concatenate((np.cos(half), s * v), axis=-1)


def _to_body(q: Array, v_w: Array) -> Array:
    """Return ``R_wbᵀ v_w`` row-wise (world vectors into the body frame)."""
    w, u = q[:, :1], -q[:, 1:]
    t = 2.0 * np.cross(u, v_w)
    return v_w + w * t + np.cross(u, t)


def _to_world(q: Array, v_b: Array) -> Array:
    """Rotate body vectors into the world: ``R(q) v`` row by row."""
    qc = q * np.array([1.0, -1.0, -1.0, -1.0])
    return _to_body(qc, v_b)


# -- trajectory ---------------------------------------------------------------------------------

def rest_mask(t: Array, cfg: SimConfig) -> Array:
    """Return which times lie in a rest."""
    rest = t < cfg.first_rest
    if cfg.rest_every > 0:
        phase = (t - cfg.first_rest) % cfg.rest_every
        rest |= (t >= cfg.first_rest) & (phase >= cfg.rest_every - cfg.rest_length)
    return rest


def envelope(t: Array, cfg: SimConfig, ramp: float = 1.0) -> Array:
    """Return the C¹ motion envelope: 0 at rest, raised-cosine ramps of ``ramp`` s, else 1."""
    t = np.asarray(t, dtype=float)
    if cfg.rest_every > 0:
        moving_len = cfg.rest_every - cfg.rest_length
        start = cfg.first_rest + np.floor((t - cfg.first_rest) / cfg.rest_every) * cfg.rest_every
        since, until = t - start, start + moving_len - t
    else:
        moving_len = math.inf
        since, until = t - cfg.first_rest, np.full_like(t, math.inf)
    r = max(min(ramp, moving_len / 2), 1e-9)
    x = np.clip(np.minimum(since, until) / r, 0.0, 1.0)
    env = 0.5 - 0.5 * np.cos(math.pi * x)
    env[rest_mask(t, cfg)] = 0.0
    return env


class _Rate:
    """The true body rate ω_b(t), rad/s: sums of sinusoids under the envelope, plus vibration."""

    def __init__(self, cfg: SimConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.freqs = rng.uniform(0.1, 0.8, size=(3, 3))
        self.phases = rng.uniform(0, 2 * math.pi, size=(3, 3))

    def __call__(self, t: Array) -> Array:
        c = self.cfg
        arg = 2 * math.pi * self.freqs[None] * t[:, None, None] + self.phases[None]
        w = np.sin(arg).sum(axis=2) * (c.max_rate / 3.0)
        return w * envelope(t, c, c.motion_ramp)[:, None]


def body_rate(t: Array, cfg: SimConfig, rng: np.random.Generator) -> tuple[Array, Array]:
    """Return the true body rate (N, 3) at ``t`` and the rest mask of the trajectory."""
    return _Rate(cfg, rng)(np.asarray(t, dtype=float)), rest_mask(t, cfg)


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


def integrate(rate, t: Array, dt: float, q0: Array, substeps: int = SUBSTEPS
              ) -> tuple[Array, Array]:
    """Integrate ``q̇ = ½ q ⊗ ω_b(t)`` finely; return q at ``t`` and the mean rates.

    Each sample period ``[t_k - dt, t_k]`` is cut into ``substeps`` midpoint exponential steps;
    the increments are multiplied pairwise (in time order) and then chained. The mean rate of
    period k is the average of its substep rates (the midpoint quadrature of the integral).
    """
    n = len(t)
    h = dt / substeps
    tau = (t[:, None] - dt + (np.arange(substeps) + 0.5)[None] * h).ravel()
    w = rate(tau).reshape(n, substeps, 3)
    inc = _qexp(w * h)
    while inc.shape[1] > 1:
        inc = _qmul(inc[:, 0::2], inc[:, 1::2])
    inc = inc[:, 0]
    q = np.empty((n, 4))
    q[0] = q0 / np.linalg.norm(q0)
    a = q[0].copy()
    for k in range(1, n):
        b = inc[k]
        a = np.array((a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                      a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                      a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                      a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]))
        a /= math.sqrt(a @ a)
        q[k] = a
    return q, w.mean(axis=1)


def dipole_field(p_w: Array, dipoles) -> Array:
    r"""Return the field (T, world) of point dipoles at positions ``p_w`` (N, 3).

    :math:`B = \frac{\mu_0}{4\pi} \frac{3\hat r(\hat r \cdot m) - m}{|r|^3}` for each dipole
    ``(x, y, z, m_x, m_y, m_z)`` (m, A·m²).
    """
    out = np.zeros_like(p_w)
    for d in dipoles:
        r = p_w - np.asarray(d[:3])
        rn = np.linalg.norm(r, axis=1, keepdims=True)
        u = r / rn
        m = np.asarray(d[3:6])
        out += MU0_4PI * (3 * u * (u @ m)[:, None] - m) / rn ** 3
    return out


def random_dipoles(seed: int, count: int = 6) -> tuple[tuple[float, ...], ...]:
    """Return ``count`` dipoles 0.4-1.2 m off the origin, 1-3 A·m² (steel, speakers, ...)."""
    rng = np.random.default_rng([seed, 7])
    out = []
    for _ in range(count):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        p = u * rng.uniform(0.4, 1.2)
        m = rng.normal(size=3)
        m *= rng.uniform(1.0, 3.0) / np.linalg.norm(m)
        out.append((*(float(x) for x in p), *(float(x) for x in m)))
    return tuple(out)


def _events(rng: np.random.Generator, rate: float, duration: float) -> Array:
    """Return the times of a Poisson process (1/s) over ``[0, duration]``."""
    if rate <= 0:
        return np.zeros(0)
    return np.sort(rng.uniform(0, duration, size=rng.poisson(rate * duration)))


def _unit(rng: np.random.Generator, n: int) -> Array:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def simulate(cfg: SimConfig | None = None) -> SimRecording:
    """Simulate gyroscope, accelerometer and magnetometer samples of a moving body."""
    cfg = cfg or SimConfig()
    rng = np.random.default_rng(cfg.seed)
    n = int(round(cfg.duration * cfg.rate))
    dt = 1.0 / cfg.rate
    t = np.arange(n) * dt
    rate = _Rate(cfg, rng)
    rest = rest_mask(t, cfg)
    if cfg.translation > 0:
        p, v, a_w = translation(t, rest, cfg.translation, rng)
    else:
        p = v = a_w = np.zeros((n, 3))
    # Disturbance draws come after the trajectory's, so that the trajectory of a seed does not
    # depend on which disturbances are switched on.
    drng = np.random.default_rng([cfg.seed, 1])
    vib_axis, vib_gaxis = _unit(drng, 2)
    vib_phase = drng.uniform(0, 2 * math.pi)
    vib_gain = np.zeros(n)
    if cfg.vibration_amplitude > 0 or cfg.vibration_gyro_amplitude > 0:
        on = np.ones(n, dtype=bool) if cfg.vibration_burst <= 0 else (
            (t % (2 * cfg.vibration_burst)) >= cfg.vibration_burst)
        vib_gain = on.astype(float)

    def true_rate(tau: Array) -> Array:
        w = rate(tau)
        if cfg.vibration_gyro_amplitude > 0:
            g = (np.interp(tau, t, vib_gain) * cfg.vibration_gyro_amplitude
                 * np.sin(2 * math.pi * cfg.vibration_frequency * tau + vib_phase))
            w = w + g[:, None] * vib_gaxis
        return w

    q, w_mean = integrate(true_rate, t, dt, np.asarray(cfg.q0, dtype=float))
    w_mean[0] = true_rate(t[:1])[0]
    omega = true_rate(t)
    turning = np.zeros(n, dtype=bool)
    if cfg.rest_turn_rate != 0.0:
        # A turn about the world vertical pre-multiplies q and leaves the body's vertical
        # R_wbᵀ e_z unchanged, so the motion's body rates stay as integrated; the turn adds
        # R_wbᵀ e_z · rate over each sample period that lies wholly in a later rest.
        turning[1:] = rest[1:] & rest[:-1] & (t[1:] >= cfg.first_rest + dt)
        half = 0.5 * cfg.rest_turn_rate * dt * np.cumsum(turning)
        q = _qmul(np.stack((np.cos(half), 0 * half, 0 * half, np.sin(half)), axis=1), q)
        up_b = _to_body(q, np.tile([0.0, 0.0, 1.0], (n, 1)))
        w_mean = w_mean + cfg.rest_turn_rate * turning[:, None] * up_b
        omega = omega + cfg.rest_turn_rate * turning[:, None] * up_b
    # Accelerometer: specific force of the true motion (a body-fixed vibration included).
    up = np.array([0.0, 0.0, GRAVITY_SIM])
    acc = _to_body(q, a_w + up)
    r = np.asarray(cfg.lever_arm, dtype=float)
    if np.any(r != 0.0):
        # The sensor at r from the translating point: it adds ω̇ × r + ω × (ω × r) (body frame;
        # ω̇ by a central difference far below the sample period) to the acceleration and
        # sits at p + R r, where the dipoles are felt. The truth is the sensor's from here on.
        h = 1e-5
        w_dot = (true_rate(t + h) - true_rate(t - h)) / (2 * h)
        lever = np.cross(w_dot, r) + np.cross(omega, np.cross(omega, r))
        acc += lever
        p = p + _to_world(q, np.tile(r, (n, 1)))
        v = v + _to_world(q, np.cross(omega, r))
        a_w = a_w + _to_world(q, lever)
    if cfg.vibration_amplitude > 0:
        acc += (vib_gain * cfg.vibration_amplitude
                * np.sin(2 * math.pi * cfg.vibration_frequency * t + vib_phase))[:, None] \
            * vib_axis
    # Magnetometer: the Earth field plus world-fixed dipoles and spikes, then body-fixed iron.
    m_w = np.tile(np.asarray(cfg.mag_field, dtype=float), (n, 1))
    if cfg.dipoles:
        m_w += dipole_field(p, cfg.dipoles)
    spikes = _events(drng, cfg.mag_spike_rate, cfg.duration)
    for ts, u in zip(spikes, _unit(drng, len(spikes))):
        x = (t - ts) / cfg.mag_spike_duration
        bump = np.where((x >= 0) & (x <= 1), np.sin(math.pi * np.clip(x, 0, 1)) ** 2, 0.0)
        m_w += bump[:, None] * cfg.mag_spike_amplitude * u
    mag_clean = _to_body(q, np.tile(np.asarray(cfg.mag_field, dtype=float), (n, 1)))
    mag = _to_body(q, m_w)
    iron = t >= cfg.iron_start
    S = np.asarray(cfg.soft_iron, dtype=float).reshape(3, 3)
    mag[iron] = mag[iron] @ S.T + np.asarray(cfg.hard_iron)
    disturbed = np.linalg.norm(mag - mag_clean, axis=1) > 1e-6
    if cfg.mag_delay != 0.0:
        # A magnetometer that lags (internal filter, readout): the body field at t - delay,
        # interpolated between samples (the motion is smooth on that scale).
        mag = np.stack([np.interp(t - cfg.mag_delay, t, mag[:, i]) for i in range(3)], axis=1)
    # Gyroscope: the true mean rate, scale errors, a bias that walks, white noise.
    bias = np.tile(np.asarray(cfg.gyro_bias, dtype=float), (n, 1))
    if cfg.gyro_bias_walk > 0:
        steps = drng.normal(scale=cfg.gyro_bias_walk * math.sqrt(dt), size=(n, 3))
        steps[0] = 0.0
        bias += np.cumsum(steps, axis=0)
    gyr = w_mean * (1.0 + np.asarray(cfg.gyro_scale)) + bias
    # Taps: the housing rings for a few tens of ms (sensor only, no net motion).
    taps = _events(drng, cfg.tap_rate, cfg.duration)
    for ts, u, ug in zip(taps, _unit(drng, len(taps)), _unit(drng, len(taps))):
        k = slice(int(np.searchsorted(t, ts)), int(np.searchsorted(t, ts + 0.1)))
        s = t[k] - ts
        ring = np.exp(-s / 0.008) * np.sin(2 * math.pi * 60.0 * s)
        acc[k] += ring[:, None] * cfg.tap_amplitude * u
        gyr[k] += ring[:, None] * cfg.tap_gyro_amplitude * ug
    gyr += rng.normal(scale=cfg.gyro_noise, size=gyr.shape)
    acc += np.asarray(cfg.acc_bias) + rng.normal(scale=cfg.acc_noise, size=acc.shape)
    mag += rng.normal(scale=cfg.mag_noise, size=mag.shape)
    hold = int(cfg.mag_hold)
    if hold != cfg.mag_hold or hold < 1:
        raise ValueError(f'mag_hold must be a whole number of samples >= 1, got {cfg.mag_hold}')
    if hold > 1:
        mag = mag[(np.arange(n) // hold) * hold]
    return SimRecording(t=t, gyr=gyr, acc=acc, mag=mag, q_true=q, omega_true=omega,
                        at_rest=rest & ~turning, config=cfg, p_true=p, v_true=v, a_true=a_w,
                        mag_disturbed=disturbed)
