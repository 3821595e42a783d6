"""The magnetometer's check of a stand-still: a rest does not turn the field in the body frame.

The stand-still detector (slide "Stand-still detection") judges the gyroscope and the
accelerometer only, so a slow steady turn about the vertical below its gyro threshold (2°/s:
a turntable, a robot turning in place, a ship) passes for a rest, and the bias read-off then
takes the turn rate for a gyro bias. The accelerometer cannot tell: the vertical stays still
in the body frame. The magnetometer can: a rest leaves the measured field's direction fixed,
a turn about the vertical at ω rotates it at ω cos(dip). VQF's rest detection shares the gap
(``bench/robustness.py``, class ``slow_turns``).

While a rest candidate lasts, the mean field direction over each ``BLOCK`` is compared with
its mean over the candidate's first ``REF_BLOCK``; a change beyond ``K_SIGMA`` times the
scatter that adjacent blocks show at rest (so a noisy magnetometer sets its own bar) or
``MIN_ANGLE`` ends the candidate. What it catches follows from that bar: on the simulator's
magnetometer (0.3 µT) a 1°/s turn, on BROAD's (a bar near 1°) only turns of about 2°/s within
a confirmation; slower turns are read off as bias (0.5°/s gave 0.30°/s of bias error in
review24's test), and the bias's own check (``core/restbias.py``) covers 6D. Raw readings are
used: a body-fixed offset rotates with the body and does not move their direction at rest.
"""

from __future__ import annotations

import math

REF_BLOCK = 0.4
"""s: the candidate's first REF_BLOCK of readings is the reference."""
BLOCK = 0.5
"""s: each later block of readings is compared with the reference."""
CONFIRM_SPAN = REF_BLOCK + 2.0 * BLOCK
"""s into the candidate a block must end, matching the reference, before a rest is confirmed:
the test spans 0.95 s between the blocks' centres (0.5 s passed half the simulated 1°/s
turns: 0.25° of motion at 60° dip against a bar of 0.25°), and ends before the default
``rest_min_duration`` (1.5 s) at 20 Hz and faster, each block closed up to a reading late (a
rest confirmed 3 readings later moved rigid_body's 2σ coverage on one seed of test_ekf from
99 % to 78 %)."""
K_SIGMA = 5.0
"""The change, in its standard deviations, that ends a rest (a false end once in ~10⁵ tests)."""
MIN_ANGLE = math.radians(0.1)
"""rad, the least change that ends a rest (a noiseless or quantised magnetometer)."""
NOISE_TAU = 5.0
"""s, the time constant of the noise estimate (sample-to-sample scatter at rest)."""
MIN_RATE = 8.0
"""Hz: a slower magnetometer is not asked (4 readings per block at least)."""
MIN_NOISE_BLOCKS = 3
"""Pairs of adjacent blocks at rest before a rest is ended (their scatter is the bar's)."""


class MagRestCheck:
    """The field direction's change over a rest candidate (one instance per front end).

    Box means, not a low-pass: a low-pass's memory of the motion before the rest decays for
    seconds (1 rad/s × 0.5 s of lag is still 0.9° after 1.7 s) and read as a turn.
    """

    __slots__ = ('ref', 'blk', 'prev', 't_blk', 'u', 't', 'rest_time', 'var', 'count',
                 'var_blk', 'count_blk', 'tested', 'ends', 'slow')

    def __init__(self) -> None:
        self.ref = [0.0, 0.0, 0.0, 0.0]   # Σu, count over the candidate's first REF_BLOCK
        self.blk = [0.0, 0.0, 0.0, 0.0]   # Σu, count over the current later BLOCK
        self.t_blk = math.nan             # s, when the current block began
        self.u: tuple[float, float, float] | None = None
        self.t = math.nan
        self.rest_time = 0.0              # s, the candidate's age at the last reading
        self.var = 0.0                  # rad², per-axis variance of one reading's direction
        self.count = 0
        self.prev: tuple[float, float, float] | None = None   # the last block's mean
        self.var_blk = 0.0              # rad², per-axis variance of adjacent blocks' difference
        self.count_blk = 0
        self.tested = False             # a later block matched the reference
        self.ends = 0                   # rest candidates ended by a turning field
        self.slow = False               # the last interval was longer than 1 / MIN_RATE

    def confirms(self, t: float, max_dt: float) -> bool:
        """Return whether the field allows a rest at ``t``.

        Always without recent readings, and for a magnetometer slower than ``MIN_RATE`` (its
        blocks would hold too few readings to test: at 4 Hz rests were rarely confirmed).
        """
        return self.tested or not t - self.t <= max_dt or self.slow

    def _restart(self) -> None:
        self.ref = [0.0, 0.0, 0.0, 0.0]
        self.blk = [0.0, 0.0, 0.0, 0.0]
        self.prev = None
        self.tested = False

    def update(self, t: float, mx: float, my: float, mz: float, rest_time: float,
               max_dt: float) -> bool:
        """Take one fresh reading (T, body, nonzero); return whether it ends the rest candidate.

        ``rest_time``: s the detector's candidate has lasted (0: none).
        """
        n = 1.0 / math.sqrt(mx * mx + my * my + mz * mz)
        ux, uy, uz = mx * n, my * n, mz * n
        dt = t - self.t
        self.t = t
        self.slow = dt * MIN_RATE > 1.0
        u, self.u = self.u, (ux, uy, uz)
        new = rest_time < self.rest_time            # the detector began another candidate
        self.rest_time = rest_time
        if new or rest_time <= 0.0 or u is None or not 0.0 < dt <= max_dt:
            if self.ref[3]:
                self._restart()
            if rest_time <= 0.0 or u is None or not 0.0 < dt <= max_dt:
                return False
        # |u_k - u_{k-1}|² of white direction noise is 4 σ² (two axes, two readings).
        d2 = (ux - u[0]) ** 2 + (uy - u[1]) ** 2 + (uz - u[2]) ** 2
        self.var += max(dt / NOISE_TAU, 1.0 / (self.count + 1)) * (0.25 * d2 - self.var)
        self.count += 1
        if rest_time <= REF_BLOCK:
            acc = self.ref
        else:
            acc = self.blk
            if not acc[3]:
                self.t_blk = t
        acc[0] += ux
        acc[1] += uy
        acc[2] += uz
        acc[3] += 1.0
        if acc is self.ref or t - self.t_blk < BLOCK:
            return False
        b, r = self.blk, self.ref
        na, nb = r[3], b[3]
        self.blk = [0.0, 0.0, 0.0, 0.0]
        mx, my, mz = b[0] / nb, b[1] / nb, b[2] / nb
        prev, self.prev = self.prev, (mx, my, mz)
        if na < 2 or nb < 2:
            return False
        # The bar: the reference and a block differ per axis by σ √(1/na + 1/nb) for white
        # noise, and by what two adjacent blocks' means scatter for the noise a magnetometer
        # really has (BROAD: 3 times the white figure, the same at 0.5 s and 4 s apart).
        bar2 = max(MIN_ANGLE * MIN_ANGLE, K_SIGMA * K_SIGMA * max(
            self.var * (1.0 / na + 1.0 / nb), self.var_blk))
        dx, dy, dz = mx - r[0] / na, my - r[1] / na, mz - r[2] / na
        if dx * dx + dy * dy + dz * dz > bar2 and self.count_blk >= MIN_NOISE_BLOCKS:
            self._restart()
            self.rest_time = 0.0
            self.ends += 1
            return True
        if prev is not None:
            # |Δ|² over two axes; learnt from the blocks of a rest that the test let stand.
            d2 = (mx - prev[0]) ** 2 + (my - prev[1]) ** 2 + (mz - prev[2]) ** 2
            self.var_blk += max(0.05, 1.0 / (self.count_blk + 1)) * (0.5 * d2 - self.var_blk)
            self.count_blk += 1
        self.tested = self.tested or rest_time >= CONFIRM_SPAN
        return False
