"""The message-level processing shared by the node and ``replay`` (no rclpy needed).

:class:`Pipeline` takes serialised ``sensor_msgs/Imu`` and ``sensor_msgs/MagneticField`` bytes,
checks them (stamps, frame ids, units, NaN, implausible magnitudes, "not provided"
covariances), runs the EKF, and returns the serialised ``sensor_msgs/Imu`` and
``nav_msgs/Odometry`` to publish. The node
publishes those bytes; ``replay`` writes them into a bag. Everything rejected is counted by
reason and warned about at most once per ``WARN_PERIOD`` seconds per reason.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any, Callable, Mapping

from . import cdr
from .cdr import is_finite
from ..core import CalibrationNotices, Estimate, Reject, Status, make_filter, rotation
from .params import defaults, ekf_params, validate
from .odometry import OdometryFields
from .limits import (ACC_LIMIT, GYRO_LIMIT, MAG_NORM_RANGE, acc_units_message, acc_units_off,
                     frame_id_message, frame_id_problem, mag_drop_advice)
from .timeline import BACKWARDS_RESET_NS, RESTART_CONFIRM, forward_limit, learn_period
from .summary import COUNT_PREFIX, GYRO_ONLY, summarise  # noqa: F401 (re-exported)
from .world import rotate_cov, world_rotation

WARN_PERIOD = 5.0
"""Seconds between two warnings of the same kind."""

FIFO_HINT = ('; a driver stamping a FIFO burst of samples with one read time? All but one of '
             'each burst are lost: stamp each at its own time (constant_dt is not supported)')
"""Added to the duplicate-stamp warning (review ux24 M4)."""

MAX_PENDING_MAG = 64
"""Magnetometer samples kept while waiting for the next IMU sample."""


class Pipeline:
    """Validate, filter and encode: one instance per input stream."""

    def __init__(self, values: Mapping[str, Any] | None = None,
                 warn: Callable[[str], None] | None = None) -> None:
        self.values = {**defaults(), **validate(values or {})}
        self.ekf = make_filter(ekf_params(self.values))
        self.model = self.values['model']
        self._world = world_rotation(self.values)
        self._ned_axes_only = (self.values['world_frame'] == 'ned'
                               and self.values['yaw_offset'] == self.values['declination'])
        self._odometry = OdometryFields(self._world)
        self._max_dt_ns = int(self.values['max_dt'] * 1e9)
        self._warn_cb = warn
        # False: skip the odometry (its bytes are None); the node clears it while nobody
        # subscribes to the odometry topic. The filter and the /tf pose are the same either way.
        self.want_odometry = True
        self._warned: dict[str, float] = {}
        self.counts: Counter[str] = Counter()
        # Totals since start (a reset keeps them).
        self.imu_in = 0
        self.imu_out = 0
        self.mag_in = 0
        self.mag_used = 0
        self.last_reset_reason = ''                # of the last reset() (the diagnostics')
        self.reset_state()

    # -- housekeeping --------------------------------------------------------------------------

    def reset_state(self) -> None:
        """Forget the time base, the frame and the filter state (parameters are kept)."""
        self.ekf.reset()
        self.epoch_ns: int | None = None
        self.last_imu_ns: int | None = None
        self.last_mag_ns: int | None = None
        self.frame_id: str | None = self.values['expected_frame_id'] or None
        self._frame_key: str | None = None           # frame_id_problem of frame_id, once known
        self.mag_pending: list[tuple[int, tuple[float, float, float]]] = []
        self.last_pose: tuple[tuple[float, ...], tuple[float, ...]] = (
            (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        self.last_estimate: Estimate | None = None     # of the last published sample
        self.held: list[cdr.ImuIn] = []
        # the outputs of the messages held until a new timeline was confirmed, released by the
        # last on_imu call before its own: (stamp ns, output, estimate, pose)
        self.released: list[tuple[int, tuple[bytes, bytes | None], Estimate, Any]] = []
        self.period_ns: float | None = None            # learned from the fused stamps
        self._forward_ns = self._max_dt_ns
        self._online_seen, self.notices = 0, CalibrationNotices()   # online changes seen
        self.imu_in_at_fuse = self.imu_in          # imu_in after the last fused message
        self.acc_units_norm = math.nan             # |acc| of the last acc_units sample, m/s²

    def snapshot(self) -> dict[str, Any]:
        """Return a copy of everything that decides the next outputs (compare: :func:`bit_equal`).

        The filter's model and front-end state, the online iron tests', its estimate and
        health, the time base, the frame, the pending magnetometer samples; not the counts,
        totals or held messages.
        """
        model, front, iron, ell = self.ekf.checkpoint()
        return {'model': model, 'front': front, 'hard_iron': None if iron is None else vars(iron),
                'ellipsoid': None if ell is None else vars(ell),
                'estimate': self.ekf.estimate(),
                'health': self.ekf.health(), 'epoch_ns': self.epoch_ns,
                'last_imu_ns': self.last_imu_ns, 'last_mag_ns': self.last_mag_ns,
                'period_ns': self.period_ns, 'frame_id': self.frame_id,
                'mag_pending': list(self.mag_pending), 'last_pose': self.last_pose}

    def reset(self, reason: str) -> None:
        """Reset and re-align (the node's reset service, a looped bag)."""
        self.counts['resets'] += 1
        self.last_reset_reason = reason
        self.warn('resets', f'filter reset: {reason}')       # (the key of the count: "N so far")
        frame = self.frame_id
        self.reset_state()
        if not self.values['expected_frame_id']:
            self.frame_id = frame

    def warn(self, key: str, message: str) -> None:
        """Warn through the callback, at most once per WARN_PERIOD per key."""
        now = time.monotonic()
        last = self._warned.get(key)
        if last is not None and now - last < WARN_PERIOD:
            return
        self._warned[key] = now
        if self._warn_cb is not None:
            n = self.counts.get(key, 0)
            self._warn_cb(message + (f' ({n} so far)' if n > 1 else ''))

    def _reject(self, key: str, message: str) -> None:
        self.counts[key] += 1
        self.warn(key, message)

    def guarded(self, what: str, work: Callable[..., Any], *args: Any) -> Any:
        """Return ``work(*args)``; an unexpected exception is counted, warned, and gives None.

        One bad message must never stop the node or a replay (``internal_error``).
        """
        try:
            return work(*args)
        except Exception as exc:                     # noqa: B902 (any bug: keep running)
            self._reject('internal_error', f'internal error in the {what} callback, message '
                         f'dropped: {type(exc).__name__}: {exc}')
            return None

    def set_tunables(self, changes: Mapping[str, Any]) -> None:
        """Apply tunable changes atomically; raise ``ParameterError``/``ValueError`` to refuse."""
        merged = validate({**self.values, **changes})
        new = ekf_params(merged)
        self.ekf.set_params(new)
        self.values = merged
        self._max_dt_ns = int(merged['max_dt'] * 1e9)
        self._forward_ns = forward_limit(self.period_ns, self._max_dt_ns)
        self.note_online_calibration()

    # -- inputs --------------------------------------------------------------------------------

    def on_imu(self, raw: bytes) -> tuple[bytes, bytes | None] | None:
        """Process one serialised ``sensor_msgs/Imu``; return ``(imu, odometry)`` bytes or None.

        ``odometry`` is None while :attr:`want_odometry` is false.
        """
        self.imu_in += 1
        if self.released:
            self.released = []
        try:
            m = cdr.decode_imu(raw)
        except cdr.CdrError as exc:
            self._reject('malformed', f'malformed Imu message dropped: {exc}')
            return None
        return self.on_imu_msg(m)

    def on_imu_msg(self, m: cdr.ImuIn) -> tuple[bytes, bytes | None] | None:
        """Process one decoded IMU message (see :meth:`on_imu`).

        A stamp that leaves the timeline (:mod:`.timeline`: more than ``BACKWARDS_RESET_NS``
        back, or ahead by more than ``FORWARD_PERIODS`` learned sample periods, at least
        ``FORWARD_MIN_NS``, at most ``max_dt``) is held: if ``RESTART_CONFIRM`` consecutive
        messages follow it on the new timeline, the source restarted (a looped bag) or paused,
        and the held messages are fused (after a reset when time went back); if a message on
        the old timeline comes first, the held ones were outliers and are dropped, the state
        untouched. (:meth:`on_imu` cleared :attr:`released`.)
        """
        if not self._check_frame(m.frame_id):
            return None
        ns = m.stamp_ns
        if ns == 0:
            self._reject('zero_stamp', 'IMU message with a zero stamp dropped (driver not '
                         'setting header.stamp?)')
            return None
        if m.gyr_cov0 == -1.0:
            self._reject('no_angular_velocity', 'IMU message without angular velocity '
                         '(angular_velocity_covariance[0] = -1) dropped')
            return None
        if not is_finite(m.gyr):
            self._reject('non_finite', 'IMU message with NaN/inf angular velocity dropped')
            return None
        w_norm = math.hypot(*m.gyr)                  # hypot: no overflow for 1e300
        acc = m.acc
        a_norm = (math.hypot(*acc) if m.acc_cov[0] != -1.0 and is_finite(acc) else 0.0)
        if w_norm > GYRO_LIMIT or a_norm > ACC_LIMIT:
            self._reject('implausible_value', f'IMU message dropped: |angular velocity| '
                         f'{w_norm:.3g} rad/s, |linear acceleration| {a_norm:.3g} m/s² '
                         f'(limits {GYRO_LIMIT:g} rad/s, {ACC_LIMIT:.4g} m/s²)')
            return None
        last = self.last_imu_ns
        if last is None:
            return self._fuse(m)
        if last < ns <= last + self._forward_ns:
            if self.held:
                self._drop_held('time_outlier')
            return self._fuse(m)
        if last - BACKWARDS_RESET_NS <= ns <= last:
            key = 'duplicate_stamp' if ns == last else 'out_of_order'
            self._reject(key, f'IMU message dropped: {key.replace("_", " ")} '
                         f'({(ns - last) * 1e-9:+.6f} s)' + (FIFO_HINT if ns == last else ''))
            return None
        held = self.held
        if held and not (held[-1].stamp_ns < ns <= held[-1].stamp_ns + self._max_dt_ns):
            self._drop_held('time_outlier')
            held = self.held
        held.append(m)
        if len(held) < RESTART_CONFIRM:
            return None
        self.held = []
        if ns < last:
            self.reset(f'IMU time jumped back by {(last - held[0].stamp_ns) * 1e-9:.3f} s, '
                       f'confirmed by {len(held)} messages (restarted or looped bag?)')
        else:
            self.warn('stamp_jump', self._step_message(held[0].stamp_ns - last, len(held)))
        return self._fuse_held(held)

    def _step_message(self, step_ns: int, n_held: int) -> str:
        """Describe a confirmed step ahead of ``step_ns``: a stall, or messages dropped between."""
        dropped = self.imu_in - self.imu_in_at_fuse - n_held   # arrived since, not fused
        step = f'IMU stamps stepped ahead by {step_ns * 1e-9:.3f} s'
        tail = f'confirmed by {n_held} messages, which are published late'
        if dropped <= 0:
            return f'{step} (a stalled driver, a pause), {tail}'
        span = (dropped + 1) * (self.period_ns or 0.0)
        if span and abs(step_ns - span) <= 0.5 * span:
            return (f'{step} over {dropped} IMU messages dropped in between (see their '
                    f'reasons; not a stall), {tail}')
        return (f'{step} ({dropped} IMU messages dropped in between, see their reasons; '
                f'the rest a stalled driver or a pause), {tail}')

    def _drop_held(self, key: str) -> None:
        """Count the held messages under ``key`` and forget them."""
        n = len(self.held)
        self.counts[key] += n
        last = (self.last_imu_ns or 0) * 1e-9
        self.warn(key, f'{n} IMU message(s) off the timeline dropped as outliers (stamp '
                  f'{self.held[0].stamp_ns * 1e-9:.3f} s, last {last:.3f} s)')
        self.held = []

    def _fuse_held(self, held: list[cdr.ImuIn]) -> tuple[bytes, bytes | None] | None:
        """Fuse the messages held while confirming a new timeline; return the last output.

        The earlier ones' outputs go to :attr:`released` (counted as ``published_late``). Each
        is guarded on its own: an internal error drops that message alone, not the rest.
        """
        out = None
        for k, h in enumerate(held):
            out = self.guarded('IMU', self._fuse, h)
            if k < len(held) - 1 and out is not None:
                self.counts['published_late'] += 1
                self.released.append((h.stamp_ns, out, self.last_estimate, self.last_pose))
        return out

    def on_time_jump(self, reason: str) -> tuple[bytes, bytes | None] | None:
        """Reset for a jump of the ROS clock itself (``use_sim_time``, a looped bag).

        Held messages are fused: the last one's output is returned, the others' go to
        :attr:`released`, to be published as :meth:`on_imu`'s are.
        """
        if self.released:
            self.released = []
        held, self.held = self.held, []
        self.reset(reason)
        return self._fuse_held(held) if held else None

    def _fuse(self, m: cdr.ImuIn) -> tuple[bytes, bytes | None] | None:
        """Run the filter on one IMU message whose frame, stamp and rate are checked."""
        ns = m.stamp_ns
        gyr, acc = m.gyr, m.acc
        no_acc = None
        if m.acc_cov[0] == -1.0:
            no_acc = 'no_linear_acceleration'
        elif not is_finite(acc):
            no_acc = 'non_finite_acc'
        elif acc[0] == 0.0 and acc[1] == 0.0 and acc[2] == 0.0:
            no_acc = 'zero_acc'
        if self.epoch_ns is None:
            if no_acc is not None:                   # dropped, so not counted as gyro-only
                self._reject('not_aligned_no_acc', f'IMU message without a usable linear '
                             f'acceleration ({no_acc}) dropped: the filter aligns on one')
                return None
            self.epoch_ns = ns
        if no_acc == 'no_linear_acceleration':
            self.counts[no_acc] += 1
        elif no_acc is not None:
            what = 'NaN/inf' if no_acc == 'non_finite_acc' else 'all-zero'
            self._reject(no_acc, f'{what} linear acceleration: gyro-only step')
        use_acc = no_acc is None
        f = self.ekf
        if self.mag_pending:
            self._flush_mag(ns)
        gaps = f.counters[Reject.GAP]
        if not f.update_imu((ns - self.epoch_ns) * 1e-9, gyr, acc if use_acc else None):
            self.counts['rejected_by_filter'] += 1
            return None
        if f.counters[Reject.GAP] != gaps:
            self._reject('gap', 'gap in IMU data longer than max_dt: re-aligning')
        if use_acc and f.at_rest:
            self._check_acc_units(acc)
        prev = self.last_imu_ns
        if prev is not None and 0 < ns - prev <= self._max_dt_ns:
            self.period_ns, self._forward_ns = learn_period(self.period_ns, ns - prev,
                                                            self._max_dt_ns)
        self.last_imu_ns = ns
        if self.frame_id is None:
            self.frame_id = m.frame_id               # the frame of the first fused message
        if self._frame_key is None:
            self._frame_key = frame_id_problem(self.frame_id) or ''
        if self._frame_key:                          # counted (used), warned every 5 s
            self._reject(self._frame_key, frame_id_message(self._frame_key, self.frame_id,
                                                           self.values['child_frame']))
        self.imu_out += 1
        self.imu_in_at_fuse = self.imu_in
        return self._encode(m)

    def _check_acc_units(self, acc: tuple[float, float, float]) -> None:
        """Count and warn of a sample at rest whose norm is not ``gravity`` (it is still used)."""
        a, g = math.hypot(*acc), self.values['gravity']
        if acc_units_off(a, g):
            self.acc_units_norm = a
            self._reject('acc_units', acc_units_message(a, g))

    def on_mag(self, raw: bytes) -> bool:
        """Queue one serialised ``sensor_msgs/MagneticField``; return whether it was accepted.

        It is fused before the next IMU sample with a later stamp (see :meth:`_flush_mag`).
        """
        self.mag_in += 1
        try:
            m = cdr.decode_mag(raw)
        except cdr.CdrError as exc:
            self._reject('mag_malformed', f'malformed MagneticField message dropped: {exc}')
            return False
        return self.on_mag_msg(m)

    def on_mag_msg(self, m: cdr.MagIn) -> bool:
        """Process one decoded magnetometer message (see :meth:`on_mag`)."""
        if not self.values['use_mag']:
            return False
        mx, my, mz = m.mag
        if not is_finite(m.mag):
            self._reject('mag_non_finite', 'magnetometer message with NaN/inf dropped')
            return False
        n = math.sqrt(mx * mx + my * my + mz * mz)
        if n == 0.0:
            self._reject('mag_zero', 'all-zero magnetic field dropped')
            return False
        lo, hi = MAG_NORM_RANGE
        if not (lo <= n <= hi):
            hint = ' (µT or gauss instead of tesla?)' if n > hi else ' (nT instead of tesla?)'
            self._reject('mag_units', f'magnetic field norm {n:.3g} T is implausible{hint}; '
                         'sensor_msgs/MagneticField is in tesla; message dropped; '
                         + mag_drop_advice('rescale the driver to tesla (1 µT = 1e-6 T, 1 G '
                                           '= 1e-4 T)', self.ekf.aligned))
            return False
        if self.epoch_ns is None:
            if not self.imu_unfused:
                self.counts['mag_before_imu'] += 1
            else:
                self._reject_mag_no_imu()
            return False
        frame = self.values['mag_frame_id'] or self.frame_id
        if m.frame_id != frame:
            fix = (f"-p mag_frame_id:={m.frame_id} if its axes are the IMU's, else fix the "
                   "driver's frame_id" if m.frame_id else "set the driver's frame_id")
            self._reject('mag_unexpected_frame', f'magnetometer message in frame '
                         f'{m.frame_id!r} dropped; expected {frame!r} (mag_frame_id); '
                         + mag_drop_advice(fix, self.ekf.aligned))
            return False
        ns = m.stamp_ns
        if ns == 0:
            self._reject('mag_zero_stamp', 'magnetometer message with a zero stamp dropped '
                         '(driver not setting header.stamp?)')
            return False
        last = self.last_imu_ns
        if last is not None and not (last - BACKWARDS_RESET_NS <= ns <= last + self._max_dt_ns):
            # (else one stray future stamp would make every later message "out of order")
            if ns > last and self.imu_unfused:
                self._reject_mag_no_imu()            # ahead of IMU messages being dropped
            else:
                self._reject('mag_time_outlier', 'magnetometer message off the IMU timeline '
                             f'({(ns - last) * 1e-9:+.3f} s) dropped')
            return False
        if self.last_mag_ns is not None and ns <= self.last_mag_ns:
            key = 'mag_duplicate_stamp' if ns == self.last_mag_ns else 'mag_out_of_order'
            self._reject(key, f'magnetometer message dropped: {key[4:].replace("_", " ")}')
            return False
        self.last_mag_ns = ns
        if self.last_imu_ns is not None and ns < self.last_imu_ns:
            self.counts['mag_late'] += 1
        if len(self.mag_pending) >= MAX_PENDING_MAG:
            self.mag_pending.pop(0)
            if not self.imu_unfused:
                self._reject('mag_overflow', 'magnetometer messages without IMU messages: '
                             'dropped')
            else:
                self._reject_mag_no_imu()
        self.mag_pending.append((ns, m.mag))
        return True

    @property
    def imu_unfused(self) -> bool:
        """Whether IMU messages came since the last fused one (all of them dropped)."""
        return self.imu_in != self.imu_in_at_fuse

    def _reject_mag_no_imu(self) -> None:
        self._reject('mag_imu_not_fused', 'magnetometer message dropped: IMU messages arrive '
                     'but none is fused (see their drop reasons)')

    def _flush_mag(self, imu_ns: int) -> None:
        """Fuse the pending magnetometer samples older than the IMU sample at ``imu_ns``.

        A magnetometer sample is fused right after the last IMU sample whose stamp is not
        later than its own, whatever order the two topics arrive in: this makes the live node
        deterministic and equal to ``replay`` and :func:`~..core.run_batch`.
        """
        pend = self.mag_pending
        k, epoch = 0, self.epoch_ns or 0
        while k < len(pend) and pend[k][0] < imu_ns:
            ns, mag = pend[k]
            self.mag_used += self.ekf.update_mag((ns - epoch) * 1e-9, mag)
            k += 1
        del pend[:k]
        if self.ekf.front.state.mag_online_changes != self._online_seen or self.notices.pending:
            self.note_online_calibration()

    def note_online_calibration(self) -> None:
        """Tell of an online magnetometer correction applied or dropped (not rate-limited)."""
        f = self.ekf
        self._online_seen, t = f.front.state.mag_online_changes, f.front.state.t
        msg = self.notices.check(0.0 if math.isnan(t) else t, f.mag_online_state(),
                                 f.mag_calibration)
        if msg and self._warn_cb is not None:
            self._warn_cb(msg)

    def _check_frame(self, frame: str) -> bool:
        """Return whether ``frame`` is the IMU frame (any frame until a message is fused)."""
        if self.frame_id is None:
            return True
        if frame != self.frame_id:
            self._reject('unexpected_frame', f'IMU message in frame {frame!r} dropped; '
                         f'expected {self.frame_id!r}')
            return False
        return True

    # -- outputs -------------------------------------------------------------------------------

    def _encode(self, m: cdr.ImuIn) -> tuple[bytes, bytes | None]:
        self.last_estimate = e = self.ekf.estimate()
        v = self.values
        c00, c01, c02, c11, c12, c22 = e.attitude_cov
        q = e.q
        if self._world is not None:
            q = rotation.mul(self._world[0], q)
            if self._ned_axes_only:
                # Covariance in NED axes: x↔y swapped, z negated (exactly).
                c00, c11, c01, c02, c12 = c11, c00, c01, -c12, -c02
            else:
                c00, c01, c02, c11, c12, c22 = rotate_cov(self._world[1], c00, c01, c02,
                                                          c11, c12, c22)
        if e.status == Status.RUNNING:
            ocov = (c00, c01, c02, c01, c11, c12, c02, c12, c22)
        else:
            ocov = (-1.0, c01, c02, c01, c11, c12, c02, c12, c22)
        w = e.rate
        gcov = e.rate_cov
        imu = cdr.encode_imu(m.stamp_ns, m.frame_id, q, ocov, w, gcov, m.acc, m.acc_cov)
        if not self.want_odometry:
            self.last_pose = (self._odometry.position(e), q)
            return imu, None
        position, pose_cov, velocity, twist_cov = self._odometry.fields(e, (c00, c01, c02, c11,
                                                                            c12, c22))
        self.last_pose = (position, q)
        odom = cdr.encode_odometry(m.stamp_ns, v['fixed_frame'], v['child_frame'] or m.frame_id,
                                   position, q, pose_cov, velocity, w, twist_cov)
        return imu, odom

    # -- diagnostics ---------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Return the numbers the diagnostics report (:func:`.summary.summarise`)."""
        return summarise(self)
