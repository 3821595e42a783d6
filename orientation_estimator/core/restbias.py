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

from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:                                  # only for the annotations
    from .params import EkfParams


class RestBiasCheck:
    """The candidate's mean rate and the decision at its confirmation.

    A refused candidate ends (the front end starts the next at once), so that a stop that
    follows a turn is tested on its own samples. A refused candidate whose mean rate agrees
    with the last refused one's, within their own scatter (the gyro samples', not the
    read-off's shipped noise) and the bias walk between them, with motion between, is a bias
    that really moved (or a first rest that was itself a turn): it is read off. Two turns
    agree so only at the same rate about the same body axis (0.5° of tilt between two rests
    is 0.009°/s at 1°/s; one rest's mean is good to about 0.005°/s on the simulator's gyro),
    and a turn that goes on (the next candidate begins at once, no motion between) never
    counts.
    """

    __slots__ = ('sum', 'known', 'decided', 'refusals', 'last', 'moved', 'restarted')

    def __init__(self) -> None:
        self.sum = [0.0] * 8              # Σ g dt (rad), T (s), Σ g² dt, n over the candidate
        self.known = False                # a rest was read off since alignment
        self.decided = False              # this candidate was tested
        self.refusals = 0                 # candidates taken for turns
        self.last: tuple[float, ...] | None = None   # the last refusal: mean (3), var (3), t
        self.moved = False                # motion since that refusal
        self.restarted = False            # the current candidate began at a refusal

    def add(self, dt: float, gx: float, gy: float, gz: float, rest_time: float) -> None:
        """Sum one sample of a candidate (``rest_time`` after it: ``dt`` at its start)."""
        c = self.sum
        if rest_time <= dt:
            c[:] = [0.0] * 8
            self.decided = False
            self.moved = self.moved or not self.restarted
            self.restarted = False
        c[0] += gx * dt
        c[1] += gy * dt
        c[2] += gz * dt
        c[3] += dt
        c[4] += gx * gx * dt
        c[5] += gy * gy * dt
        c[6] += gz * gz * dt
        c[7] += 1.0

    def allows(self, b: list[float], bias_var: Callable[[], tuple[float, float, float]] | None,
               readoff_var: float, p: EkfParams, t: float, running: bool) -> bool:
        """Return whether the candidate, now confirmed by the detector, may be read off.

        ``bias_var``: the model's bias variances ((rad/s)²; None: not tested);
        ``readoff_var``: the read-off's noise density squared ((rad/s)²/Hz); ``t``: s, now.
        False ends the candidate (the caller restarts it).
        """
        if self.decided:
            return True
        self.decided = True
        c = self.sum
        T = c[3]
        gate, walk_var = p.rest_bias_gate, p.gyro_bias_random_walk ** 2
        if self.known and running and bias_var is not None and gate > 0.0 and T > 0.0:
            v = bias_var()
            r = readoff_var / T
            m = (c[0] / T, c[1] / T, c[2] / T)
            if sum((m[j] - b[j]) ** 2 / (v[j] + r) for j in range(3)) > gate:
                # the mean's own variance: the samples' scatter over their number
                own = tuple(max(c[4 + j] / T - m[j] ** 2, 0.0) / max(c[7], 1.0)
                            for j in range(3))
                last = self.last
                if last is None or not self.moved or sum(
                        (m[j] - last[j]) ** 2 / (own[j] + last[3 + j] + walk_var * (t - last[6])
                                                 + 1e-30) for j in range(3)) > gate:
                    self.refusals += 1
                    self.last = m + own + (t,)
                    self.moved, self.restarted = False, True
                    return False
        self.known = True
        self.last = None
        return True
