"""The node's ``/diagnostics``: a level and a reason from the last window, totals as values.

Each report looks at what happened since the previous one (rates, drops and rejections by
reason), so a condition that clears returns the level to OK; the totals since start are
values. Times are the node's clock (``use_sim_time``: the bag's), so a paused bag is not
stale. No rclpy here: the node gives the clock readings and builds the message.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from .limits import acc_units_message
from .pipeline import GYRO_ONLY, Pipeline

OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels."""

STALE_AFTER = 1.0
"""Seconds (node clock) without IMU messages after which the level is ERROR (at least 5
expected sample periods)."""

RATE_LOW = 0.5
"""The IMU rate over a window below this share of the expected rate is a WARN."""

NOT_DROPS = ('resets', 'no_linear_acceleration', 'published_late', 'mag_before_imu',
             'acc_units', 'gap', 'stamp_jump', 'frame_id_empty', 'frame_id_slash') + GYRO_ONLY
"""Counts that are events or used messages, not dropped input."""


@dataclass
class Report:
    """One diagnostics report: level, reason and the key/value pairs."""

    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)


class Diagnostics:
    """Windowed diagnostics of a :class:`~.pipeline.Pipeline` (times in ns on one clock).

    ``expected_rate`` (Hz): 0 learns it from the header stamps.
    """

    def __init__(self, pipeline: Pipeline, start_ns: int, expected_rate: float = 0.0,
                 mag_timeout: float = 5.0, mag_topic: str = 'imu/mag') -> None:
        self.pl = pipeline
        self.expected_rate = expected_rate
        self.mag_timeout = mag_timeout
        self.mag_topic = mag_topic
        self.start_ns = start_ns
        self.first_imu_ns: int | None = None        # node clock at the first IMU message
        self.last_imu_ns: int | None = None         # node clock at the last IMU message
        self.last_mag_ns: int | None = None
        self._seen = (pipeline.imu_in, pipeline.mag_in)
        self._prev = (start_ns, 0, 0, Counter(pipeline.counts))
        self._stamps = (0, None)                    # (imu_out, last stamp) at the window start
        self._learned_rate = 0.0

    def imu_received(self, now_ns: int) -> None:
        """Note an IMU message at ``now_ns`` (node clock)."""
        if self.first_imu_ns is None:
            self.first_imu_ns = now_ns
        self.last_imu_ns = now_ns

    def mag_received(self, now_ns: int) -> None:
        """Note a magnetometer message at ``now_ns`` (node clock)."""
        self.last_mag_ns = now_ns

    def note_inputs(self, now_ns: int) -> None:
        """Note the messages the pipeline took since the last call as received at ``now_ns``.

        The node calls this at its diagnostics ticks instead of reading the clock for every
        message: the stale and no-magnetometer checks then have the tick's resolution.
        """
        if self.pl.imu_in != self._seen[0]:
            self.imu_received(now_ns)
        if self.pl.mag_in != self._seen[1]:
            self.mag_received(now_ns)
        self._seen = (self.pl.imu_in, self.pl.mag_in)

    def no_mag_for(self, now_ns: int) -> float | None:
        """Return how long 9D has had no magnetometer message, s, if over ``mag_timeout``.

        Timed from the first IMU message, not from the start: under ``use_sim_time`` the
        clock reads 0 until the bag's first /clock message.
        """
        if not self.pl.values['use_mag'] or self.first_imu_ns is None:
            return None
        since = (now_ns - (self.last_mag_ns or self.first_imu_ns)) * 1e-9
        return since if since > self.mag_timeout else None

    def report(self, now_ns: int) -> Report:
        """Return the report of the window since the previous call, and start a new one."""
        pl = self.pl
        t0, imu0, mag0, counts0 = self._prev
        dt = max((now_ns - t0) * 1e-9, 1e-9)
        counts = Counter(pl.counts)
        window = {k: n - counts0.get(k, 0) for k, n in counts.items() if n != counts0.get(k, 0)}
        self._prev = (now_ns, pl.imu_in, pl.mag_in, counts)
        imu_rate = (pl.imu_in - imu0) / dt
        mag_rate = (pl.mag_in - mag0) / dt
        # The sensor's own rate, from the header stamps of the window's estimates.
        n0, s0 = self._stamps
        if s0 is not None and pl.last_imu_ns and pl.imu_out - n0 >= 10 and pl.last_imu_ns > s0:
            self._learned_rate = (pl.imu_out - n0) / ((pl.last_imu_ns - s0) * 1e-9)
        self._stamps = (pl.imu_out, pl.last_imu_ns)
        expected = self.expected_rate or self._learned_rate
        dropped = {k: n for k, n in window.items() if k not in NOT_DROPS}
        gyro_only = {k: n for k, n in window.items() if k in GYRO_ONLY}
        why = {'gap': 'a gap in the IMU data longer than max_dt: re-aligned',
               'mag_units': 'magnetometer not in tesla (rescale the driver; use_mag: false '
                            'for 6D)',
               'frame_id_empty': 'IMU frame_id empty (tf2 rejects it: child_frame or the '
                                 'driver)',
               'frame_id_slash': "IMU frame_id starts with '/' (tf2 refuses it: child_frame or "
                                 'the driver)',
               'mag_unexpected_frame': "magnetometer frame_id not the IMU's (set mag_frame_id "
                                       "if its axes are the IMU's; use_mag: false for 6D)"}
        causes = [text for k, text in why.items() if window.get(k)]
        resets = window.get('resets')
        if resets:
            causes.append((f'{resets} filter resets, the last: ' if resets > 1 else
                           'filter reset: ') + pl.last_reset_reason)
        if window.get('acc_units'):
            causes.append(acc_units_message(pl.acc_units_norm, pl.values['gravity']))
        if dropped:
            what = ', '.join(f'{k} {n}' for k, n in sorted(dropped.items()))
            causes.append(f'{sum(dropped.values())} input messages dropped in the last '
                          f'{dt:.1f} s: {what}')
        if gyro_only:
            what = ', '.join(f'{k} {n}' for k, n in sorted(gyro_only.items()))
            causes.append(f'{sum(gyro_only.values())} IMU messages used without their '
                          f'accelerometer (gyro-only) in the last {dt:.1f} s: {what}')
        stale = max(STALE_AFTER, 5.0 / expected) if expected else STALE_AFTER
        summary = pl.summary()
        status = summary['status']
        no_mag = self.no_mag_for(now_ns)
        level, msg = OK, 'running'
        if self.last_imu_ns is None:
            level, msg = WARN, 'no IMU messages received yet'
        elif (now_ns - self.last_imu_ns) * 1e-9 > stale:
            level, msg = ERROR, (f'no IMU messages for '
                                 f'{(now_ns - self.last_imu_ns) * 1e-9:.1f} s')
        elif no_mag is not None:
            level, msg = WARN, (f'9D (use_mag: true) but no magnetometer message on '
                                f'{self.mag_topic} for {no_mag:.1f} s: heading cannot align; '
                                'set use_mag: false for a 6-axis IMU')
        elif summary['mag_frozen']:
            level, msg = WARN, (f'magnetometer reading unchanged on {self.mag_topic} while the '
                                f'IMU turned {math.degrees(summary["mag_frozen_turn"]):.0f}°: '
                                'a frozen driver? Its readings are not fused')
        elif status != 'running':
            # while aligning, a stream without its acceleration (REP-145's "not provided",
            # fine once running) is a likely reason too
            no_acc = window.get('no_linear_acceleration')
            level, msg = WARN, '; '.join(
                [f'{status} (orientation not yet valid)'] + causes
                + ([f'{no_acc} IMU messages without linear acceleration (covariance[0] = -1, '
                    'used gyro-only)'] if no_acc else []))
        elif causes:
            level, msg = WARN, '; '.join(causes)
        elif expected and imu_rate < RATE_LOW * expected:
            level, msg = WARN, f'IMU rate {imu_rate:.1f} Hz, expected {expected:.1f} Hz'
        elif summary['mag_online_calibration']:
            level, msg = WARN, ('magnetometer looks uncalibrated, corrected online: set '
                                'mag_online_calibration as parameters to correct it at once')
        values: dict[str, Any] = {
            'imu_rate_hz': imu_rate, 'mag_rate_hz': mag_rate, 'expected_imu_rate_hz': expected,
            'window_s': dt, 'window_dropped': sum(dropped.values()),
            **{f'window_{k}': n for k, n in sorted(window.items())},
        }
        return Report(level, msg, values)
