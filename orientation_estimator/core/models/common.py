r"""What the models with a rate state share (``orientation_rate``, ``rigid_body``): functions.

Both start an IMU step alike (:func:`propagate_attitude`: the front end's checks and stand-still
detector, ``q`` stepped with the rate state held) and model the angular acceleration alike
(:func:`rotation_noise`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..params import EkfCoefficients, EkfParams
from ..rotation import from_up, rotation_rows, zoh_step


REST_GATE_CHI2 = 16.27
"""χ²(3) at 0.999: the rate models skip their stand-still pseudo-measurements when the rate's
normalised innovation (per axis, against its variance and ``rest_rate_std``) exceeds it: the
body has begun to move before the detector saw it."""


def rotation_noise(p: EkfParams, co: EkfCoefficients, dt: float
                   ) -> tuple[float, float, float, float]:
    r"""Return ``Q_θθ, Q_ωω, Q_bb`` (per axis) and ``c`` with ``Q_θω = c R_wb`` for ``dt``.

    Angular acceleration ``v`` (density σ) through ``G = [T² R_wb; T I]`` (the mean-rate
    gyroscope, see :mod:`.orientation_rate`): :math:`Q_{θθ} = σ^2T^3,\ Q_{θω} = σ^2T^2 R,\
    Q_{ωω} = σ^2T`; random walk on the gyroscope bias.
    """
    sa = p.angular_acc_noise_density ** 2
    return sa * dt ** 3, sa * dt, co.bias_var * dt, sa * dt * dt


def propagate_attitude(f: Any, t: float, gyr: ArrayLike, acc: ArrayLike | None) -> Any:
    r"""Start an IMU step of ``f``: checks, stand-still detector, ``q`` stepped with the rate.

    Returns ``(checked sample, (wx, wy, wz), q, R_wb rows, R_wb rows at mid-step)``, the sample
    being ``(dt, gx, gy, gz, ax, ay, az, |acc|²)`` as from :meth:`.FrontEnd.accept_imu`, whose
    bool result is returned instead when the sample ends there. ``f.state.q`` is not written; a
    new ``dt`` calls ``f.discretise(dt)`` first.

    The mid-step rotation is what ``F``'s ``δθ``–``δω`` block takes: the world-frame change of
    :math:`q \otimes \mathrm{Exp}(T\omega)` with ``ω`` is :math:`T R_{wb}(q_{k+1}) J_r(T\omega)
    = T R_{wb}(q \otimes \mathrm{Exp}(T\omega/2))` up to terms of second order in ``|ω| T``.
    With ``R_wb(q_{k+1})`` (wrong in the first order) each step's gyroscope correction, ``T``
    times the rate's change, was turned by half the step's rotation: at 40 Hz in fast rotation
    (8 rad/s) the inclination error of ``orientation_rate`` was 4 times the default model's,
    of ``rigid_body`` 10 times (``test_ekf``).
    """
    fe = f.front
    r = fe.accept_imu(f, t, gyr, acc)
    if r.__class__ is bool:
        return r
    dt, gx, gy, gz, ax, ay, az, _ = r
    s = f.state
    fe.state.t = t
    fe.detect_rest(dt, gx, gy, gz, ax, ay, az, s.b, f.bias_variances)
    if not abs(dt - f.dt_cached) < 1e-9:          # sample times jitter in ns only
        f.discretise(dt)
    w = s.omega
    q = zoh_step(s.q, w[0], w[1], w[2], dt)
    qm = zoh_step(s.q, w[0], w[1], w[2], 0.5 * dt)
    return r, (w[0], w[1], w[2]), q, rotation_rows(*q), rotation_rows(*qm)


def align_attitude_rate(s: Any, gyr: ArrayLike, acc: ArrayLike) -> None:
    """Set ``s.q`` from the first accelerometer sample and ``s.omega`` from the gyroscope.

    What the two rate-state models' ``align`` share; each then resets its covariance (and
    ``rigid_body`` its translational states).
    """
    s.q = from_up(*acc)
    s.omega = [gyr[0] - s.b[0], gyr[1] - s.b[1], gyr[2] - s.b[2]]


def rest_candidate(f: Any, gx: float, gy: float, gz: float, dt: float
                   ) -> tuple[float, tuple[float, float, float]] | None:
    """Sum the gyroscope over a candidate rest of model ``f``; at its confirmation, return it.

    The samples of ``rest_min_duration`` that confirmed a rest were at rest too; the models
    with a rate state read the bias off through per-sample zero-rate updates from the
    confirmation on, and take these at once: at the first sample at rest (and with
    ``rest_updates``) the read-off's variance and the candidate's mean rate (rad/s) for
    :func:`bias_readoff`. The sums (``f.state.rest_cand``: ``[Σ g dt, T]``) are kept whether
    or not ``rest_updates`` is on; ``realign`` clears them (a rest does not span a gap).
    """
    c, fs = f.state.rest_cand, f.front.state
    if fs.rest_time <= dt:           # none, or a new one (a check may end one at once)
        if c[3]:
            c[0] = c[1] = c[2] = c[3] = 0.0
        if fs.rest_time <= 0.0:
            return None
    if not fs.at_rest:
        c[0] += gx * dt
        c[1] += gy * dt
        c[2] += gz * dt
        c[3] += dt
        return None
    if not c[3]:
        return None
    T = c[3]
    g = (c[0] / T, c[1] / T, c[2] / T)
    c[0] = c[1] = c[2] = c[3] = 0.0
    if not f.params.rest_updates:
        return None
    return f.front.coef.gyro_var / T + f.params.rest_rate_std ** 2, g


def bias_readoff(P: np.ndarray, b: list[float], j0: int, r: float,
                 g: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Read the gyroscope bias (error states ``j0 .. j0+2``) off the mean rate ``g`` at rest.

    Three scalar updates ``g_j = b_j + e`` (variance ``r``), each at the state corrected so
    far; returns the new covariance and the total error-state correction.
    """
    dx = np.zeros(P.shape[0])
    for j in range(3):
        i = j0 + j
        h = P[:, i].copy()
        k = h / (h[i] + r)
        P = P - np.outer(k, h)
        dx += k * (g[j] - b[j] - dx[i])
    return 0.5 * (P + P.T), dx
