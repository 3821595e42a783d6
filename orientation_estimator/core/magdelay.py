"""The magnetometer's delay behind its stamps, estimated online (:func:`learn_delay`).

A magnetometer often measures some milliseconds before the stamp its sample carries (internal
filtering, a slower readout): on BROAD about 12 ms, the same on every trial. In fast motion that
turns the measured field by rate × delay (2° at 3 rad/s), which the heading follows and the
dip test rejects. :meth:`.FrontEnd.update_mag` rotates each sample on by the body rate over
the delay in use: ``mag_delay``, or this estimate once it is known.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .params import MAG_DELAY_RANGE, EkfParams

if TYPE_CHECKING:                                  # only for the annotations
    from .frontend import FrontState

DELAY_LP_TAU = 0.03
"""Time constant (s) of the low-pass on the delay estimate's residual and regressor (5 Hz:
slower than the motion that carries the information, faster than sensor noise)."""

DELAY_BLOCK = 2.0
"""Time (s) of magnetometer samples per block of the delay estimate (their spread gives its
standard error)."""

DELAY_STD_DONE = 0.0005
"""Standard error (s) at which the estimate is final until ``reset()``: the delay is a property
of the sensor, and more samples would move it by less (learning costs ~2 µs a sample)."""

DELAY_STD_USED = 0.002
"""Standard error (s) below which the online magnetometer-delay estimate replaces ``mag_delay``
(2 ms: 0.3° of heading at 3 rad/s)."""


def rotate_on(d: float, omega: list[float], mx: float, my: float, mz: float
              ) -> tuple[float, float, float]:
    """Return the body field ``m`` measured ``d`` s ago as it is now: ``exp(-[ω]× d) m``.

    A world-fixed field seen from the body turns as ``ḃ = -ω × b`` (``q_wb`` body → world,
    ``Ṙ = R [ω]×``); ``ω`` (rad/s, body) is taken as constant over ``d`` (Rodrigues, exact for
    that, so the norm is kept).
    """
    w0, w1, w2 = omega
    th = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * d
    if th == 0.0:
        return mx, my, mz
    inv = d / th
    k0, k1, k2 = w0 * inv, w1 * inv, w2 * inv      # unit axis (sign of d included)
    c, sn = math.cos(th), math.sin(th)
    kc0, kc1, kc2 = k1 * mz - k2 * my, k2 * mx - k0 * mz, k0 * my - k1 * mx   # k × m
    km = (k0 * mx + k1 * my + k2 * mz) * (1.0 - c)
    return (mx * c - kc0 * sn + k0 * km, my * c - kc1 * sn + k1 * km,
            mz * c - kc2 * sn + k2 * km)


def learn_delay(s: FrontState, p: EkfParams, omega: list[float], t: float, mx: float, my: float,
                mz: float) -> None:
    """Estimate how long before its stamp the magnetometer measured (``state.mag_delay``).

    A world-fixed field seen from the body changes as ``ḃ(t) = -ω(t - d) × b(t)`` for a
    field measured ``d`` late, so ``r = ḃ + ω × b ≈ d (ω̇ × b) = d g`` to first order: least
    squares over the samples that pass the norm test, ``r`` and ``g`` formed between
    consecutive magnetometer samples and then low-passed alike (``DELAY_LP_TAU``). Independent of
    the attitude estimate; the estimate replaces ``mag_delay`` once its standard error (from
    blocks of ``DELAY_BLOCK``) is below ``DELAY_STD_USED`` and it lies in
    ``MAG_DELAY_RANGE``.
    """
    lp = s.delay_lp
    w0, w1, w2 = omega
    dt = t - lp[0]
    if s.mag_ref_ok:
        n2 = mx * mx + my * my + mz * mz
        hi = s.mag_ref_norm * (1.0 + p.mag_norm_tolerance)
        lo = s.mag_ref_norm * max(0.0, 1.0 - p.mag_norm_tolerance)
        fit = lo * lo <= n2 <= hi * hi
    else:
        fit = False
    if not fit:
        return                                 # skipped: the next sample spans it
    if t - s.t > 1.5 * s.dt:
        lp[0] = math.nan                           # no IMU sample lately: the rate is stale
        return
    if not 0.0 < dt <= p.max_dt:
        # (Re)start: lp[1:7] the last field and rate, lp[7] when, lp[8:14] the filtered r, g.
        lp[:] = [t, mx, my, mz, w0, w1, w2, t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        return
    # r and g of the interval from the raw samples (field b and rate w at its midpoint, their
    # derivatives), low-passed only then: the relation r = d g is linear, so it holds for the
    # filtered pair too. (Low-passing b and w first and forming ω × b from them does not:
    # the low-pass of a product is not the product of the low-passes, which in fast motion,
    # 6.6 rad/s RMS, biased the estimate by -1.5 ms.)
    b0, b1, b2 = 0.5 * (mx + lp[1]), 0.5 * (my + lp[2]), 0.5 * (mz + lp[3])
    u0, u1, u2 = 0.5 * (w0 + lp[4]), 0.5 * (w1 + lp[5]), 0.5 * (w2 + lp[6])
    inv = 1.0 / dt
    e0, e1, e2 = (w0 - lp[4]) * inv, (w1 - lp[5]) * inv, (w2 - lp[6]) * inv
    r0 = (mx - lp[1]) * inv + u1 * b2 - u2 * b1
    r1 = (my - lp[2]) * inv + u2 * b0 - u0 * b2
    r2 = (mz - lp[3]) * inv + u0 * b1 - u1 * b0
    a = dt / (DELAY_LP_TAU + dt)
    r0, r1, r2 = lp[8] + a * (r0 - lp[8]), lp[9] + a * (r1 - lp[9]), lp[10] + a * (r2 - lp[10])
    g0 = lp[11] + a * (e1 * b2 - e2 * b1 - lp[11])
    g1 = lp[12] + a * (e2 * b0 - e0 * b2 - lp[12])
    g2 = lp[13] + a * (e0 * b1 - e1 * b0 - lp[13])
    lp[:] = [t, mx, my, mz, w0, w1, w2, lp[7], r0, r1, r2, g0, g1, g2]
    if t - lp[7] < 4.0 * DELAY_LP_TAU:
        # Both low-passes start at zero, so r = d g holds from the first sample (the same
        # linear filter on both); the wait is conservative, and costs 0.12 s a restart.
        return
    sm = s.delay_sums
    sm[0] += r0 * g0 + r1 * g1 + r2 * g2
    sm[1] += g0 * g0 + g1 * g1 + g2 * g2
    sm[2] += dt
    if sm[2] < DELAY_BLOCK:
        return
    # A block's estimate r·g / g·g has a variance of about σ²/g·g: the spread of the blocks
    # about their weighted mean estimates σ² (the residuals of neighbouring samples are
    # far from independent: the field's noise telescopes in the sum over a block).
    if sm[1] > 0.0:
        sm[3] += sm[1]
        sm[4] += sm[0]
        sm[5] += sm[0] * sm[0] / sm[1]
        sm[6] += 1.0
    sm[0] = sm[1] = sm[2] = 0.0
    if sm[6] < 4.0:
        return
    w, wd = sm[3], sm[4]
    var = max(sm[5] - wd * wd / w, 0.0) / ((sm[6] - 1.0) * w)
    s.delay_std = math.sqrt(var)
    # The estimate is the field's delay behind the rate; the filter takes a gyro sample as
    # the mean rate over the interval before its stamp, half an interval behind it.
    d = wd / w + 0.5 * s.dt
    if s.delay_std < DELAY_STD_USED and MAG_DELAY_RANGE[0] <= d <= MAG_DELAY_RANGE[1]:
        s.delay_est = s.mag_delay = d
