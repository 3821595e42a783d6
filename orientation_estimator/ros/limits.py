"""What an input message's values may be: plausibility limits and the units check."""

from __future__ import annotations

GYRO_LIMIT = 70.0
"""Largest plausible angular rate norm, rad/s: twice a 2000 °/s full scale (4000 °/s parts fit).

Above it the message is corrupt (a driver bug, a bit flip) and is dropped as
``implausible_value``: fused, 1e6 rad/s would wreck q, and 1e300 overflows the rest detector.
"""

ACC_LIMIT = 24.0 * 9.80665
"""Largest plausible specific force norm, m/s²: a 16 g full scale × 1.5 (dropped above it)."""

MAG_NORM_RANGE = (1e-7, 1e-3)
"""Plausible magnetic field norms in tesla (Earth: 2.5e-5 to 6.5e-5)."""

ACC_UNITS_TOLERANCE = 0.3
"""At rest, |acc| this far from ``gravity`` (a share of it) is counted ``acc_units`` (g?)."""


def acc_units_off(a: float, g: float) -> bool:
    """Return whether ``a`` (|acc| at rest, m/s²) is too far from ``g`` to be in m/s²."""
    return abs(a - g) > ACC_UNITS_TOLERANCE * g


def acc_units_message(a: float, g: float) -> str:
    """Return the warning (and diagnostics reason) of ``acc_units``."""
    return (f'accelerometer reads {a:.2f} m/s² at rest, gravity {g:.2f} m/s²: not in m/s² (g?) '
            'or `gravity` wrong')


def mag_drop_advice(fix: str, aligned: bool) -> str:
    """Return what dropping every magnetometer message does (9D), and ``fix`` with the 6D way.

    Appended to the ``mag_units`` and ``mag_unexpected_frame`` warnings (review ux24 M2, M3).
    """
    if aligned:
        return f'the heading is not corrected while they are dropped: {fix}'
    return (f'while every one is dropped the orientation never becomes valid (use_mag: true; '
            f'no TF): {fix}, or use_mag:=false for 6D output')


def frame_id_problem(frame: str) -> str | None:
    """Return the count key of an IMU frame_id that tf2 cannot use, or None (review ux24 M6)."""
    if not frame:
        return 'frame_id_empty'
    return 'frame_id_slash' if frame.startswith('/') else None


def frame_id_message(key: str, frame: str, child_frame: str) -> str:
    """Return the warning of a :func:`frame_id_problem` ``key`` of the IMU ``frame``."""
    if key == 'frame_id_empty':
        what = ('IMU frame_id is empty: tf2 listeners reject a transform without a child frame '
                '(TF_NO_CHILD_FRAME_ID)')
    else:
        what = (f"IMU frame_id {frame!r} starts with '/': tf2 frame ids cannot (a lookup of "
                'it fails)')
    if child_frame:
        return (f'{what}; /tf and odometry use child_frame {child_frame!r}, imu/data carries '
                "the driver's frame_id: fix the driver")
    return (f'{what}, and /tf, odometry and imu/data carry it: set child_frame (-p '
            'child_frame:=imu_link) for /tf and odometry, or fix the driver')
