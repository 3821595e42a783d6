"""Replay one rosbag2 bag through the estimator: :func:`replay_bag`, its score and its plot.

The same :class:`~orientation_estimator.ros.pipeline.Pipeline` as the node processes the messages,
in the bag's order, so the output equals what the live node publishes. The ground truth may be
a ``QuaternionStamped``, ``PoseStamped``, ``Odometry`` or ``Imu`` topic; it is scored as
:mod:`orientation_estimator.eval.groundtruth` describes. The ``replay`` command line (one bag or
many) is :mod:`.replay`.
"""

from __future__ import annotations

import gc
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from numpy.typing import NDArray

from .bagio import (IMU_TYPE, BagError, BagWriter, bag_path, find_sidecar, input_connections,
                    open_bag)
from .bagruns import GROUND_TRUTH, OTHER, ForkedBagWriter, PrefetchedRuns, Run, can_fork, runs
from ..eval import groundtruth
from ..ros.params import load_params_files, parse_override, shipped_params_file
from ..ros.batch import IMU, MAG, run_chunk
from ..ros.pipeline import Pipeline
from ..ros.world import frame_convention_warning

ODOM_TYPE = 'nav_msgs/msg/Odometry'
GT_POSITION_TOPIC = '/ground_truth/odometry'
"""Ground-truth odometry (as ``simulate`` writes it): scores rigid_body's position."""

CHUNK = 4096
"""IMU and magnetometer messages in one run (:mod:`orientation_estimator.ros.batch`)."""


def absolute_topic(name: str) -> str:
    """Return a topic name as it is stored in a bag (relative names are under ``/``)."""
    return name if name.startswith('/') else '/' + name


@dataclass
class ReplayResult:
    """What :func:`replay_bag` produced: counts, per-sample estimates, metrics."""

    imu_in: int = 0
    imu_out: int = 0
    mag_in: int = 0
    mag_used: int = 0
    wall_s: float = 0.0
    bag_duration_s: float = 0.0
    stamps_ns: list[int] = field(default_factory=list)
    q: list[tuple[float, float, float, float]] = field(default_factory=list)
    cov_xy: list[tuple[float, float, float]] = field(default_factory=list)
    aligned: list[bool] = field(default_factory=list)
    gt_ns: list[int] = field(default_factory=list)
    gt_q: list[tuple[float, float, float, float]] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    position: list[tuple[float, float, float]] = field(default_factory=list)  # ENU, m
    position_origin: int = 0      # index (into stamps_ns) of the sample navigation started at
    gt_pos_ns: list[int] = field(default_factory=list)
    gt_pos: list[tuple[float, float, float]] = field(default_factory=list)


class _Progress:
    """A one-line progress bar on stderr, only when it is a terminal."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = max(total, 1)
        self.enabled = enabled and sys.stderr.isatty()
        self.last = 0.0

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last < 0.2 and done < self.total:
            return
        self.last = now
        frac = min(done / self.total, 1.0)
        bar = '#' * int(30 * frac)
        sys.stderr.write(f'\r[{bar:<30s}] {100 * frac:5.1f}% {done}/{self.total} messages')
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write('\n')


def _feed(pipe: Pipeline, run: Run, res: ReplayResult, writer, fast: bool, nav: bool) -> None:
    """Give the IMU and magnetometer messages of ``run`` to ``pipe``; keep and write outputs."""
    out = None
    if fast and run.kinds:
        try:
            out = run_chunk(pipe, run.kinds, run.raws)
        except Exception as exc:                    # noqa: B902 (a bug: one at a time instead)
            # warned, not counted: nothing is dropped, and the counts stay the node's
            pipe.warn('internal_error_batch', f'internal error in the batch path, its '
                      f'{len(run.raws)} messages go one at a time: {type(exc).__name__}: {exc}')
    items: list[tuple[int, int, bytes]] = []
    if out is not None:
        res.stamps_ns.extend(out.stamps_ns)
        res.q.extend(map(tuple, out.q.tolist()))
        res.cov_xy.extend(map(tuple, out.attitude_cov[:, [0, 1, 3]].tolist()))
        res.aligned.extend(out.aligned.tolist())
        if writer is not None:
            t_imu = [t for k, t in zip(run.kinds, run.times) if k == IMU]
            writer.write_runs(t_imu, [(0, out.imu), (1, out.odometry)])
    else:
        for k, t_ns, raw in zip(run.kinds, run.times, run.raws):
            if k == MAG:
                pipe.guarded('magnetometer', pipe.on_mag, raw)
                continue
            out_msgs = pipe.guarded('IMU', pipe.on_imu, raw)
            done = list(pipe.released)               # held until a new timeline was confirmed
            if out_msgs is not None:
                done.append((pipe.last_imu_ns, out_msgs, pipe.last_estimate, pipe.last_pose))
            for stamp, msgs, e, _ in done:
                res.stamps_ns.append(stamp)
                res.q.append(e.q)
                c = e.attitude_cov
                res.cov_xy.append((c[0], c[1], c[3]))
                res.aligned.append(e.aligned)
                if nav:
                    if e.origin_t == e.t:
                        res.position_origin = len(res.position)
                    # the core's ENU position, as the ground truth (the published one is
                    # in world_frame's axes, turned by declination and yaw_offset)
                    res.position.append(e.position or (0.0, 0.0, 0.0))
                if writer is not None:
                    items.append((0, t_ns, msgs[0]))
                    items.append((1, t_ns, msgs[1]))
    if items:
        writer.write_many(items)


def replay_bag(path: str | Path, values: dict[str, Any] | None = None,
               output: str | Path | None = None, progress: bool = False,
               warn=None, ground_truth: str | None = None, align: str = 'auto',
               mounting: bool = False, fast: bool = True) -> ReplayResult:
    """Run the pipeline over a bag; write an MCAP output bag when ``output`` is given.

    ``ground_truth`` names the ground-truth topic (then it must be there; default: the
    ``ground_truth_topic`` parameter, scored when present); ``align`` and ``mounting`` as in
    :func:`orientation_estimator.eval.groundtruth.score`. ``fast=False`` feeds every message
    one at a time (the node's path) instead of in runs (:mod:`orientation_estimator.ros.batch`,
    the same outputs).
    """
    p = bag_path(path)
    pipe = Pipeline(values or {}, warn=warn)
    v = pipe.values
    frame_note = frame_convention_warning(v)         # as the node warns at start-up
    if frame_note and warn is not None:
        warn(frame_note)
    reader = open_bag(p)
    res = ReplayResult()
    writer = None
    prefetched = None
    t0 = time.perf_counter()
    # The loop makes no reference cycles, but its hundreds of thousands of live tuples make the
    # cyclic collector re-scan them again and again (~15 % of the replay): pause it meanwhile.
    gc_was = gc.isenabled()
    gc.disable()
    try:
        gt_topic = absolute_topic(ground_truth or v['ground_truth_topic'])
        c_imu, c_mag, gt_conn = input_connections(reader, absolute_topic(v['imu_topic']),
                                                  absolute_topic(v['mag_topic']), gt_topic,
                                                  require_gt=ground_truth is not None)
        if (c_mag is None or not c_mag.msgcount) and v['use_mag']:
            # 9D never aligns the heading without it: every output would be "not aligned"
            raise BagError(f'bag {p} has no magnetometer messages on '
                           f'{absolute_topic(v["mag_topic"])!r} (parameter mag_topic) and '
                           'use_mag is true: the heading cannot align; for a 6-axis IMU set '
                           'use_mag:=false')
        pos_conn = None
        if v['model'] == 'rigid_body':
            pos_conn = next((c for c in reader.connections if c.topic == GT_POSITION_TOPIC
                             and c.msgtype == ODOM_TYPE), None)
        wanted = [c for c in (c_imu, c_mag, gt_conn, pos_conn) if c is not None]
        total = sum(c.msgcount for c in wanted)
        forked = fast and can_fork()
        kinds = {c_imu.id: IMU}
        if c_mag is not None:
            kinds[c_mag.id] = MAG
        if gt_conn is not None:
            kinds[gt_conn.id] = GROUND_TRUTH
        if pos_conn is not None:
            kinds[pos_conn.id] = OTHER
        gt_type = gt_conn.msgtype if gt_conn is not None else None
        # The reading process is forked first (here), before the writer's: forked later, it
        # would inherit the writer's queue.
        if forked:
            prefetched = PrefetchedRuns(p, kinds, gt_type, CHUNK)
            bag_runs = iter(prefetched)
        else:
            bag_runs = runs(reader, wanted, kinds, gt_type, CHUNK, str(p))
        if output is not None:
            out = Path(output)
            if out.exists():
                raise BagError(f'output {out} exists; remove it or choose another --output')
            topics = [(absolute_topic(v['output_imu_topic']), IMU_TYPE),
                      (absolute_topic(v['odometry_topic']), ODOM_TYPE)]
            writer = ForkedBagWriter(out, topics) if forked else BagWriter(out, topics)
        bar = _Progress(total, progress)
        done = 0
        nav = v['model'] == 'rigid_body'
        pipe.want_odometry = writer is not None
        for run in bag_runs:
            done += run.count
            # Each run of IMU and magnetometer messages at once where ros.batch can (the same
            # bytes and state), else one message at a time.
            _feed(pipe, run, res, writer, fast, nav)
            for ns, q in run.gt:
                res.gt_ns.append(ns)
                res.gt_q.append(q)
            for _, _, raw in run.other:                    # /ground_truth/odometry
                msg = reader.deserialize(raw, ODOM_TYPE)
                st = msg.header.stamp
                res.gt_pos_ns.append(st.sec * 1_000_000_000 + st.nanosec)
                pp = msg.pose.pose.position
                res.gt_pos.append((pp.x, pp.y, pp.z))
            bar.update(done)
        bar.update(total)
        bar.close()
        res.bag_duration_s = reader.duration * 1e-9
    finally:
        if gc_was:
            gc.enable()
        if prefetched is not None:
            prefetched.close()
        reader.close()
        if writer is not None:
            writer.close()
    res.wall_s = time.perf_counter() - t0
    res.imu_in, res.imu_out = pipe.imu_in, pipe.imu_out
    res.mag_in, res.mag_used = pipe.mag_in, pipe.mag_used
    res.summary = pipe.summary()
    if res.gt_ns and res.stamps_ns:
        res.metrics = score(res, find_sidecar(p), use_mag=v['use_mag'], align=align,
                            mounting=mounting)
    if res.gt_pos and res.position:
        res.metrics.update(position_errors(res))
    return res


def position_errors(res: ReplayResult) -> dict[str, float]:
    """Return rigid_body's position error (m) against ``/ground_truth/odometry``.

    The estimate is 0 where navigation started (once aligned), so the ground truth is taken
    relative to its value there; the metrics are the RMS over the samples from there on and
    the final error.
    """
    st = np.array(res.stamps_ns, dtype=np.int64)[res.position_origin:]
    gns = np.array(res.gt_pos_ns, dtype=np.int64)
    idx = np.searchsorted(gns, st)
    ok = (idx < len(gns)) & (gns[np.clip(idx, 0, len(gns) - 1)] == st)
    if not ok.any():
        return {}
    est = np.array(res.position[res.position_origin:])[ok]
    gt = np.array(res.gt_pos)[idx[ok]]
    gt = gt - gt[0]
    err = np.linalg.norm(est - gt, axis=1)
    return {'position_rms_m': float(np.sqrt(np.mean(err ** 2))),
            'position_final_m': float(err[-1])}


def _scored(res: ReplayResult, sidecar: Path | None
            ) -> tuple[NDArray[np.int64], NDArray[np.bool_], str, groundtruth.GroundTruth, int]:
    """Return the stamps, the mask scored, its scope, the ground truth and the unaligned count.

    The last is how many samples of the scope came before the filter aligned (not scored).
    """
    st = np.array(res.stamps_ns, dtype=np.int64)
    aligned = np.array(res.aligned, dtype=bool)
    scope = np.ones(len(st), dtype=bool)
    where = 'all aligned samples'
    if sidecar is not None:
        iv = json.loads(sidecar.read_text()).get('movement_intervals_ns')
        if iv:
            scope[:] = False
            for a, b in iv:
                scope |= (st >= a) & (st <= b)
            where = 'movement phases'
    mask = aligned & scope
    gt = groundtruth.GroundTruth(np.array(res.gt_ns, dtype=np.int64), np.array(res.gt_q))
    return st, mask, where, gt, int(np.count_nonzero(scope & ~aligned))


def score(res: ReplayResult, sidecar: Path | None, use_mag: bool, align: str = 'auto',
          mounting: bool = False) -> dict[str, Any]:
    """Return the metrics of a replay against its ground truth (movement phases if known).

    The ground truth is slerped onto the estimates and the worlds aligned (``align``, and the
    mounting if asked) as :func:`orientation_estimator.eval.groundtruth.score` does; ``auto``
    with a BROAD sidecar in 9D aligns nothing (its ground truth is ENU: BROAD's own metric).
    """
    st, mask, where, gt, unaligned = _scored(res, sidecar)
    align = groundtruth.effective_align(align, use_mag, sidecar is not None)
    c = np.array(res.cov_xy)
    cov = np.stack((np.stack((c[:, 0], c[:, 1]), 1), np.stack((c[:, 1], c[:, 2]), 1)), 1)
    m: dict[str, Any] = groundtruth.score(st, np.array(res.q), gt, mask, use_mag, align,
                                          mounting, cov)
    m['scored_over'] = where
    m['not_aligned_in_scope'] = unaligned         # samples of that scope not scored: aligning
    m['alignment'] = align
    return m


def plot(res: ReplayResult, path: str | Path, use_mag: bool, align: str = 'auto',
         mounting: bool = False, sidecar: Path | None = None) -> NDArray[np.float64] | None:
    """Draw estimate vs ground truth (Euler angles) and the errors into a PNG.

    With a ground truth the estimate is drawn as scored (:func:`score`: slerped ground truth,
    the world aligned by ``align``, the mounting if asked), in the ground truth's world; the
    total error drawn (deg, (N,), NaN without ground truth) is returned.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..core.kinematics.euler import euler_from_quat
    from ..eval.metrics import error_angles

    st = np.array(res.stamps_ns, dtype=np.int64)
    t = (st - st[0]) * 1e-9
    q = np.array(res.q)
    drawn = None
    a = None
    if res.gt_ns:
        _, mask, _, gt, _ = _scored(res, sidecar)
        a = groundtruth.align_to(st, q, gt, mask, use_mag,
                                 groundtruth.effective_align(align, use_mag,
                                                             sidecar is not None), mounting)
        q = a.q_est
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    eul = np.degrees(np.array([euler_from_quat(x) for x in q[::10]]))
    names = ('roll', 'pitch', 'yaw')
    for k in range(3):
        axes[0].plot(t[::10], eul[:, k], lw=0.8, label=f'{names[k]} estimate')
    if a is not None:
        gq = a.q_gt
        have = np.all(np.isfinite(gq), axis=1)
        sub = np.flatnonzero(have)[::10]
        geul = np.degrees(np.array([euler_from_quat(x) for x in gq[sub]]).reshape(-1, 3))
        for k in range(3):
            axes[0].plot(t[sub], geul[:, k], 'k--', lw=0.6,
                         label='ground truth' if k == 0 else None)
        gq_or_q = np.where(have[:, None], gq, q)          # no NaN into arccos
        tot, head, inc = (np.degrees(e) for e in error_angles(q, gq_or_q))
        tot, head, inc = (np.where(have, e, np.nan) for e in (tot, head, inc))
        drawn = tot
        axes[1].plot(t, tot, lw=0.6, label='total')
        axes[1].plot(t, head, lw=0.6, label='heading')
        axes[1].plot(t, inc, lw=0.6, label='inclination')
        axes[1].set_ylabel('error (deg)')
        axes[1].legend(loc='upper right')
        if res.metrics:
            axes[1].set_title('RMSE {total:.2f}° total, {heading:.2f}° heading, '
                              '{inclination:.2f}° inclination ({scored_over})'.format(
                                  **res.metrics))
    c = np.array(res.cov_xy)
    axes[2].plot(t, np.degrees(np.sqrt(c[:, 0] + c[:, 2])), lw=0.8, label='tilt σ (x²+y²)')
    axes[2].set_ylabel('std (deg)')
    axes[2].set_xlabel('time (s)')
    axes[2].legend(loc='upper right')
    axes[0].set_ylabel('Euler xyz (deg)')
    axes[0].legend(loc='upper right', fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return drawn


def load_values(params_files: str | Sequence[str] | None, overrides: Iterable[str]
                ) -> dict[str, Any]:
    """Return the parameters: the shipped file (or the given files, in order), then ``-p``."""
    if isinstance(params_files, str):
        params_files = [params_files]
    values = load_params_files(list(params_files or [shipped_params_file()]),
                               warn=lambda m: print(f'replay: warning: {m}', file=sys.stderr))
    for text in overrides:
        k, val = parse_override(text)
        values[k] = val
    return values
