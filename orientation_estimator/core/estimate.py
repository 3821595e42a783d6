"""What leaves a filter: its :class:`Status`, the :class:`Reject` reasons, an :class:`Estimate`.

The ROS layer (``ros/pipeline.py``) and the tools read only these values, never a filter's state
layout. Conventions in :mod:`.conventions`: ``q_wb`` scalar-first, world ENU, SI units.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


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
    MAG_REPEATED = 12


@dataclass(slots=True)
class Estimate:
    """The estimate after the latest IMU sample, with its covariances (SI units).

    ``attitude_cov`` is the upper triangle ``(xx, xy, xz, yy, yz, zz)`` of the attitude-error
    covariance about the world axes (rad²); ``rate_cov`` the body-rate covariance row-major
    ((rad/s)²). Models that estimate a position (``rigid_body``) also fill ``position`` and
    ``velocity`` (world, m and m/s), ``pose_cov`` (6×6 over ``[δp_w, δθ_w]``) and ``twist_cov``
    (6×6 over ``[δv_w, δω_b]``) and ``navigating`` (false until the first alignment: the
    position is held at the origin, not estimated); the others leave them ``None``.
    """

    t: float                                      # s, filter time of the sample
    status: Status
    q: tuple[float, float, float, float]          # q_wb, [w, x, y, z]
    attitude_cov: tuple[float, ...]               # 6 floats, rad², world axes
    rate: tuple[float, float, float]              # rad/s, body, bias-corrected
    rate_cov: tuple[float, ...]                   # 9 floats, (rad/s)²
    gyro_bias: tuple[float, float, float]         # rad/s, body
    at_rest: bool
    position: tuple[float, float, float] | None = None    # m, world
    velocity: tuple[float, float, float] | None = None    # m/s, world
    pose_cov: Array | None = None                 # (6, 6): [δp_w (m), δθ_w (rad)]
    twist_cov: Array | None = None                # (6, 6): [δv_w (m/s), δω_b (rad/s)]
    origin_t: float = float('nan')                # s, when the position origin was set
    navigating: bool | None = None                # rigid_body: aligned once, position valid

    @property
    def aligned(self) -> bool:
        """Whether the estimate is good enough to publish."""
        return self.status == Status.RUNNING


@dataclass(slots=True)
class Health:
    """What the diagnostics report about a filter (counters by :class:`Reject`, NIS sums)."""

    status: Status
    at_rest: bool
    gyro_bias: tuple[float, float, float]         # rad/s
    counters: tuple[int, ...]                     # indexed by Reject
    acc_nis_sum: float
    acc_updates: int
    mag_nis_sum: float
    mag_updates: int
    mag_reference_norm: float                     # T
    mag_reference_dip: float                      # rad
    mag_delay: float = 0.0                        # s, in use (parameter or online estimate)
    mag_delay_estimate: float = math.nan          # s, the online estimate (NaN: none usable)
    mag_delay_std: float = math.inf               # s, the online estimate's standard error
    mag_frozen_turn: float = 0.0                  # rad turned since the reading last changed
    mag_frozen: bool = False                      # so far that the reading is not fused
    rest_mag_ends: int = 0                        # rests the turning field ended (magrest)
    rest_bias_refusals: int = 0                   # rests too far from the bias (restbias)
    mag_online_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)   # T, BodyIronTest's
    mag_online_ellipsoid: bool = False            # BodyEllipsoidTest's correction applied
    navigating: bool | None = None                # rigid_body: the position integrates
    acc_bias: tuple[float, float, float] | None = None    # m/s², rigid_body
    speed: float | None = None                    # m/s, rigid_body
    position_std: float | None = None             # m, rigid_body: sqrt of the trace
