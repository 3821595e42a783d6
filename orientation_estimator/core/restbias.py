"""The bias estimate's check of a stand-still: a rest does not move the gyro bias by much.

Without a magnetometer (6D) nothing tells a steady turn about the vertical under the
stand-still detector's gyro threshold (2°/s) from a gyro bias that jumped by the turn rate:
only how far the bias can have moved. Once one rest has been read off, a candidate's mean
rate is tested at its confirmation against the bias estimate and its variance plus the
read-off's own (``rest_bias_noise_density``): beyond ``rest_bias_gate`` (χ², 3 degrees of
freedom, diagonal) it is a turn, not a rest, and is not read off. The first rest after
alignment is always read (a turn-on bias is unknown). The read-off's shipped noise (0.19°/s
per axis over 1.5 s, 40 times the sensor's: see its reason in the params file) dominates, so
the default 11.3 (χ² at 1 %) ends near 0.6°/s of turn, and true rests stay far below it: on
BROAD's 59 tested rests the largest value was 0.31 (orientation; rigid_body 0.09). The bias
moves by ``gyro_bias_random_walk`` (1.4e-5 rad/s²/√Hz: 4e-5 rad/s in 10 s), which the
variance carries. A bias that really jumped by more (a gyro heated suddenly) is then refused
at every rest: that is the price, counted in the diagnostics (``rest_bias_refusals``);
``rest_bias_gate: 0`` turns the test off.
"""

from __future__ import annotations

from typing import Callable


class RestBiasCheck:
    """The candidate's mean rate and the decision at its confirmation."""

    __slots__ = ('sum', 'known', 'decided', 'refused', 'refusals')

    def __init__(self) -> None:
        self.sum = [0.0, 0.0, 0.0, 0.0]   # Σ g dt (rad), T (s) over the candidate
        self.known = False                # a rest was read off since alignment
        self.decided = False              # this candidate was tested
        self.refused = False              # ... and taken for a turn
        self.refusals = 0                 # candidates taken for turns

    def add(self, dt: float, gx: float, gy: float, gz: float, rest_time: float) -> None:
        """Sum one sample of a candidate (``rest_time`` after it: ``dt`` at its start)."""
        c = self.sum
        if rest_time <= dt:
            c[0] = c[1] = c[2] = c[3] = 0.0
            self.decided = self.refused = False
        c[0] += gx * dt
        c[1] += gy * dt
        c[2] += gz * dt
        c[3] += dt

    def allows(self, b: list[float], bias_var: Callable[[], tuple[float, float, float]] | None,
               readoff_var: float, gate: float, running: bool) -> bool:
        """Return whether the candidate, now confirmed by the detector, may be read off.

        ``bias_var``: the model's bias variances ((rad/s)²; None: not tested);
        ``readoff_var``: the read-off's noise density squared ((rad/s)²/Hz).
        """
        if self.decided:
            return not self.refused
        self.decided = True
        T = self.sum[3]
        if self.known and running and bias_var is not None and gate > 0.0 and T > 0.0:
            v = bias_var()
            r = readoff_var / T
            nis = sum((self.sum[j] / T - b[j]) ** 2 / (v[j] + r) for j in range(3))
            if nis > gate:
                self.refused = True
                self.refusals += 1
                return False
        self.known = True
        return True
