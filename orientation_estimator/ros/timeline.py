"""The IMU timeline's limits: how far a stamp may step back or ahead, the learned period."""

from __future__ import annotations

BACKWARDS_RESET_NS = 1_000_000_000
"""A stamp this much older than the last one leaves the timeline (smaller steps back: dropped)."""

FORWARD_PERIODS = 5
"""A step ahead longer than this many learned sample periods leaves the timeline (held)."""

FORWARD_MIN_NS = 20_000_000
"""... but a step ahead up to this long never does (timestamp jitter of fast IMUs)."""

PERIOD_GAIN = 0.05
"""Gain of the running mean of the sample period (steps up to ``max_dt`` between fused samples)."""

RESTART_CONFIRM = 5
"""Consecutive messages on a new timeline that confirm a restart (a looped bag) or a pause."""


def forward_limit(period_ns: float | None, max_dt_ns: int) -> int:
    """Return the longest step ahead that stays on the timeline, ns (``period_ns``: learned)."""
    if period_ns is None:
        return max_dt_ns
    return min(max_dt_ns, max(FORWARD_MIN_NS, int(FORWARD_PERIODS * period_ns)))


def learn_period(period_ns: float | None, dt_ns: int, max_dt_ns: int) -> tuple[float, int]:
    """Return the running mean period after a fused step of ``dt_ns``, and its forward limit."""
    period = float(dt_ns) if period_ns is None else period_ns + PERIOD_GAIN * (dt_ns - period_ns)
    return period, forward_limit(period, max_dt_ns)
