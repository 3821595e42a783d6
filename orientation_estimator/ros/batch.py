"""Many messages through a :class:`Pipeline` at once, with the bytes and state of one at a time.

``replay`` hands runs of messages (in bag order) to :func:`run_chunk`. Where none of the
per-message checks of :class:`Pipeline` would drop, warn or hold anything, it decodes the run
with numpy (:func:`.cdr.decode_batch`), calls the filter's ``update_imu`` / ``update_mag`` in
the order :meth:`Pipeline.on_imu` / :meth:`Pipeline.on_mag` call them, and encodes the outputs
with numpy (:func:`.cdr.encode_imu_batch`): the per-message layers (decoding into objects, the
checks, the encoders) cost about as much as the filter itself. It leaves the pipeline in the
state the per-message path leaves it (``test_batch_path``: outputs, :meth:`Pipeline.snapshot`,
counts and totals, bit for bit).

Anything else makes it return None with the pipeline untouched, and the caller feeds that run
one message at a time: a check that would fire (NaN, zero vectors, implausible values, units,
frames, a "not provided" covariance, a stamp off the timeline, a gap, an accelerometer off
``gravity`` at rest, a magnetometer sample out of order, zero-stamped, late beyond the timeline
or taken while the IMU messages are all dropped, more pending magnetometer samples than the
pipeline keeps), messages that do not all share one layout, held messages, and the outputs it
does not encode in bulk (``rigid_body``'s navigation, a published world other than ENU).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import cdr
from ..core import Reject, Status
from .odometry import UNKNOWN_VARIANCE
from .limits import ACC_LIMIT, GYRO_LIMIT, MAG_NORM_RANGE, acc_units_off, frame_id_problem
from .pipeline import MAX_PENDING_MAG, Pipeline
from .timeline import BACKWARDS_RESET_NS, learn_period

IMU, MAG = 0, 1
"""Kinds of the messages of a run."""

_MARGIN = 1.0 - 1e-9
"""Limits are tested with numpy's sums, not ``math.hypot``: a value this close falls back."""


@dataclass
class ChunkOutput:
    """What :func:`run_chunk` gives for each IMU message of the run (all were answered)."""

    stamps_ns: list[int]
    imu: cdr.Records                   # a sequence of bytes, one Imu message each
    odometry: cdr.Records | None       # None where the pipeline does not want odometry
    q: np.ndarray                      # (N, 4) [w, x, y, z]
    attitude_cov: np.ndarray           # (N, 6)
    aligned: np.ndarray                # (N,) bool


class _Abort(Exception):
    """A check of the per-message path would fire: not a run for the batch path."""


def _imu_ok(pipe: Pipeline, frame: str, ns: np.ndarray, f: np.ndarray) -> bool:
    """Whether no stateless check of ``on_imu_msg`` / ``_fuse`` fires for these IMU rows."""
    if (pipe.frame_id is not None and frame != pipe.frame_id) or frame_id_problem(frame):
        return False                                 # (the latter counted per message)
    gyr, acc, acc_cov0 = f[:, 13:16], f[:, 25:28], f[:, 28]
    if not (np.all(ns != 0) and np.all(f[:, 16] != -1.0) and np.all(acc_cov0 != -1.0)
            and np.isfinite(gyr).all() and np.isfinite(acc).all()):
        return False
    w2 = gyr[:, 0] ** 2 + gyr[:, 1] ** 2 + gyr[:, 2] ** 2
    a2 = acc[:, 0] ** 2 + acc[:, 1] ** 2 + acc[:, 2] ** 2
    return bool(np.all(w2 < (GYRO_LIMIT * _MARGIN) ** 2)
                and np.all(a2 < (ACC_LIMIT * _MARGIN) ** 2) and np.all(a2 > 0.0))


def _mag_ok(pipe: Pipeline, imu_frame: str, frame: str, f: np.ndarray) -> bool:
    """Whether no stateless check of ``on_mag_msg`` fires for these magnetometer rows."""
    m = f[:, 0:3]
    if not np.isfinite(m).all():
        return False
    n = np.sqrt(m[:, 0] * m[:, 0] + m[:, 1] * m[:, 1] + m[:, 2] * m[:, 2])
    lo, hi = MAG_NORM_RANGE
    return bool(np.all(n >= lo) and np.all(n <= hi)
                and frame == (pipe.values['mag_frame_id'] or pipe.frame_id or imu_frame))


def run_chunk(pipe: Pipeline, kinds: list[int], raws: list[bytes]) -> ChunkOutput | None:
    """Run the messages ``raws`` (``kinds``: :data:`IMU` or :data:`MAG`, in bag order) at once.

    Returns their outputs, or None (nothing changed) where they must go one at a time.
    """
    if (pipe.held or pipe.model == 'rigid_body' or pipe._world is not None
            or (pipe.frame_id is None and pipe.epoch_ns is not None)):
        # (the last: a first IMU message rejected by the filter left the magnetometer's
        # expected frame unset, which the per-message path checks as such)
        return None
    imu_raw = [r for k, r in zip(kinds, raws) if k == IMU]
    mag_raw = [r for k, r in zip(kinds, raws) if k == MAG]
    if not imu_raw:
        return None
    di = cdr.decode_batch(imu_raw, cdr.IMU_BODY)
    if di is None or not _imu_ok(pipe, di[0], di[1], di[2]):
        return None
    frame, imu_ns_a, fi = di
    use_mag = bool(pipe.values['use_mag'])
    mag_ns: list[int] = []
    mag_v: list[list[float]] = []
    if mag_raw:
        dm = cdr.decode_batch(mag_raw, cdr.MAG_BODY)
        if dm is None:
            return None
        if use_mag:
            if not _mag_ok(pipe, frame, dm[0], dm[2]):
                return None
            mag_ns, mag_v = dm[1].tolist(), dm[2][:, 0:3].tolist()
    saved = pipe.ekf.checkpoint()
    try:
        out = _run(pipe, kinds, frame, imu_ns_a.tolist(), fi, use_mag, mag_ns, mag_v)
    except Exception as exc:                        # noqa: B902 (a bug too leaves no trace)
        pipe.ekf.restore(saved)
        if isinstance(exc, _Abort):
            return None
        raise
    pipe.imu_in += len(imu_raw)
    pipe.mag_in += len(mag_raw)
    pipe.imu_in_at_fuse = pipe.imu_in                # every IMU message of the run was fused
    return out


def _run(pipe: Pipeline, kinds: list[int], frame: str, imu_ns: list[int], fi: np.ndarray,
         use_mag: bool, mag_ns: list[int], mag_v: list[list[float]]) -> ChunkOutput:
    """Run the loop of :func:`run_chunk`: the pipeline's sequential checks, the filter calls."""
    f = pipe.ekf
    update_imu, update_mag, estimate = f.update_imu, f.update_mag, f.estimate
    counters, fs = f.counters, f.front.state
    gyr, acc = fi[:, 13:16].tolist(), fi[:, 25:28].tolist()
    epoch, last, last_mag = pipe.epoch_ns, pipe.last_imu_ns, pipe.last_mag_ns
    period, fwd = pipe.period_ns, pipe._forward_ns
    max_dt, g = pipe._max_dt_ns, pipe.values['gravity']
    pend = list(pipe.mag_pending)
    counts: dict[str, int] = {}
    mag_used = 0
    est = []
    i = j = 0
    for kind in kinds:
        if kind == MAG:
            k, j = j, j + 1
            if not use_mag:
                continue
            ns = mag_ns[k]
            if epoch is None:
                if pipe.imu_unfused:
                    raise _Abort                    # IMU messages came, none fused: warned
                counts['mag_before_imu'] = counts.get('mag_before_imu', 0) + 1
                continue
            if ns == 0 or (last is not None
                           and not (last - BACKWARDS_RESET_NS <= ns <= last + max_dt)):
                raise _Abort
            if last_mag is not None and ns <= last_mag:
                raise _Abort
            last_mag = ns
            if last is not None and ns < last:
                counts['mag_late'] = counts.get('mag_late', 0) + 1
            if len(pend) >= MAX_PENDING_MAG:
                raise _Abort
            m = mag_v[k]
            pend.append((ns, (m[0], m[1], m[2])))
            continue
        ns = imu_ns[i]
        if last is not None and not (last < ns <= last + fwd):
            raise _Abort
        if epoch is None:
            epoch = ns
        if pend:
            n_done = 0
            while n_done < len(pend) and pend[n_done][0] < ns:
                mns, mv = pend[n_done]
                mag_used += update_mag((mns - epoch) * 1e-9, mv)
                n_done += 1
            del pend[:n_done]
            if fs.mag_online_changes != pipe._online_seen or pipe.notices.pending:
                pipe.note_online_calibration()      # as Pipeline._flush_mag, at the same sample
        gaps = counters[Reject.GAP]
        if not update_imu((ns - epoch) * 1e-9, gyr[i], acc[i]) or counters[Reject.GAP] != gaps:
            raise _Abort
        if f.at_rest and acc_units_off(math.hypot(*acc[i]), g):
            raise _Abort                            # acc_units: counted and warned one by one
        if last is not None and 0 < ns - last <= max_dt:
            period, fwd = learn_period(period, ns - last, max_dt)
        last = ns
        est.append(estimate())
        i += 1
    # encoded before the pipeline changes: a bug in the encoder leaves it for the fallback
    chunk = _encode(pipe, frame, imu_ns, fi, est)
    e_last = est[-1]
    pipe.epoch_ns, pipe.last_imu_ns, pipe.last_mag_ns = epoch, last, last_mag
    pipe.period_ns, pipe._forward_ns = period, fwd
    if pipe.frame_id is None:
        pipe.frame_id = frame
    pipe.mag_pending = pend
    pipe.mag_used += mag_used
    pipe.imu_out += len(est)
    for key, n in counts.items():
        pipe.counts[key] += n
    pipe.last_estimate = e_last
    pipe.last_pose = ((0.0, 0.0, 0.0), e_last.q)
    return chunk


def _encode(pipe: Pipeline, frame: str, imu_ns: list[int], fi: np.ndarray,
            est: list[Any]) -> ChunkOutput:
    """Encode the outputs of ``est`` as :meth:`Pipeline._encode` does, all at once."""
    n = len(est)
    q = np.array([e.q for e in est])
    c = np.array([e.attitude_cov for e in est])
    rate = np.array([e.rate for e in est])
    rate_cov = np.array([e.rate_cov for e in est])
    aligned = np.array([e.status == Status.RUNNING for e in est])
    c00, c01, c02, c11, c12, c22 = c.T
    body = np.empty((n, 37))
    body[:, 0:3], body[:, 3] = q[:, 1:4], q[:, 0]
    body[:, 4:13] = np.stack((np.where(aligned, c00, -1.0), c01, c02, c01, c11, c12, c02, c12,
                              c22), axis=1)
    body[:, 13:16], body[:, 16:25] = rate, rate_cov
    body[:, 25:37] = fi[:, 25:37]                     # the input's acceleration and covariance
    imu = cdr.encode_imu_batch(imu_ns, frame, body)
    odom = None
    if pipe.want_odometry:
        u = UNKNOWN_VARIANCE
        ob = np.zeros((n, 85))
        ob[:, 3:6], ob[:, 6] = q[:, 1:4], q[:, 0]
        pose = ob[:, 7:43]
        pose[:, 0] = pose[:, 7] = pose[:, 14] = u
        pose[:, [21, 22, 23, 27, 28, 29, 33, 34, 35]] = np.stack(
            (c00, c01, c02, c01, c11, c12, c02, c12, c22), axis=1)
        ob[:, 46:49] = rate
        twist = ob[:, 49:85]
        twist[:, 0] = twist[:, 7] = twist[:, 14] = u
        twist[:, [21, 22, 23, 27, 28, 29, 33, 34, 35]] = rate_cov
        v = pipe.values
        odom = cdr.encode_odometry_batch(imu_ns, v['fixed_frame'], v['child_frame'] or frame, ob)
    return ChunkOutput(imu_ns, imu, odom, q, c, aligned)
