"""``replay``: run the estimator over a rosbag2 bag offline, write its output, score it.

Usage (``ros2 run orientation_estimator replay ...`` in a colcon install, or
``.venv/bin/replay ...`` from the repository's venv)::

    replay INPUT_BAG [--params-file YAML] [-p name:=value ...] [--output OUT_BAG] [--plot PNG]

The same :class:`~orientation_estimator.ros.pipeline.Pipeline` as the node processes the messages,
in the bag's order, so the output equals what the live node publishes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .bagio import (IMU_TYPE, BagError, bag_path, find_sidecar, gt_quaternion,
                    input_connections, open_bag)
from ..eval.metrics import broad_metrics, inclination_within_2sigma
from ..ros.params import (ParameterError, ekf_params, load_params_file, parse_override,
                          shipped_params_file)
from ..ros.pipeline import Pipeline

ODOM_TYPE = 'nav_msgs/msg/Odometry'
GT_POSITION_TOPIC = '/ground_truth/odometry'
"""Ground-truth odometry (as ``simulate`` writes it): scores rigid_body's position."""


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
    position: list[tuple[float, float, float]] = field(default_factory=list)    # rigid_body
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


def replay_bag(path: str | Path, values: dict[str, Any] | None = None,
               output: str | Path | None = None, progress: bool = False,
               warn=None) -> ReplayResult:
    """Run the pipeline over a bag; write an MCAP output bag when ``output`` is given."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    p = bag_path(path)
    pipe = Pipeline(values or {}, warn=warn)
    v = pipe.values
    reader = open_bag(p)
    ts = get_typestore(Stores.ROS2_JAZZY)
    res = ReplayResult()
    writer = None
    t0 = time.perf_counter()
    try:
        c_imu, c_mag, gt_conn = input_connections(reader, absolute_topic(v['imu_topic']),
                                                  absolute_topic(v['mag_topic']),
                                                  absolute_topic(v['ground_truth_topic']))
        pos_conn = None
        if v['model'] == 'rigid_body':
            pos_conn = next((c for c in reader.connections if c.topic == GT_POSITION_TOPIC
                             and c.msgtype == ODOM_TYPE), None)
        wanted = [c for c in (c_imu, c_mag, gt_conn, pos_conn) if c is not None]
        total = sum(c.msgcount for c in wanted)
        if output is not None:
            out = Path(output)
            if out.exists():
                raise BagError(f'output {out} exists; remove it or choose another --output')
            writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.open()
            c_imu = writer.add_connection(absolute_topic(v['output_imu_topic']), IMU_TYPE,
                                          typestore=ts)
            c_odom = writer.add_connection(absolute_topic(v['odometry_topic']), ODOM_TYPE,
                                           typestore=ts)
        bar = _Progress(total, progress)
        done = 0
        imu_id = c_imu.id
        gt_id = gt_conn.id if gt_conn is not None else -1
        pos_id = pos_conn.id if pos_conn is not None else -1
        nav = v['model'] == 'rigid_body'
        for conn, t_ns, raw in reader.messages(connections=wanted):
            done += 1
            if conn.id == imu_id:
                out_msgs = pipe.on_imu(raw)
                if out_msgs is not None:
                    e = pipe.ekf.estimate()
                    res.stamps_ns.append(pipe.last_imu_ns)
                    res.q.append(e.q)
                    c = e.attitude_cov
                    res.cov_xy.append((c[0], c[1], c[3]))
                    res.aligned.append(e.aligned)
                    if nav:
                        if e.origin_t == e.t:
                            res.position_origin = len(res.position)
                        res.position.append(pipe.last_pose[0])
                    if writer is not None:
                        writer.write(c_imu, t_ns, out_msgs[0])
                        writer.write(c_odom, t_ns, out_msgs[1])
            elif conn.id == gt_id:
                msg = reader.deserialize(raw, conn.msgtype)
                st = msg.header.stamp
                res.gt_ns.append(st.sec * 1_000_000_000 + st.nanosec)
                res.gt_q.append(gt_quaternion(msg, conn.msgtype))
            elif conn.id == pos_id:
                msg = reader.deserialize(raw, conn.msgtype)
                st = msg.header.stamp
                res.gt_pos_ns.append(st.sec * 1_000_000_000 + st.nanosec)
                pp = msg.pose.pose.position
                res.gt_pos.append((pp.x, pp.y, pp.z))
            else:
                pipe.on_mag(raw)
            if done % 2000 == 0:
                bar.update(done)
        bar.update(total)
        bar.close()
        res.bag_duration_s = reader.duration * 1e-9
    finally:
        reader.close()
        if writer is not None:
            writer.close()
    res.wall_s = time.perf_counter() - t0
    res.imu_in, res.imu_out = pipe.imu_in, pipe.imu_out
    res.mag_in, res.mag_used = pipe.mag_in, pipe.mag_used
    res.summary = pipe.summary()
    if res.gt_ns and res.stamps_ns:
        res.metrics = score(res, find_sidecar(p), use_mag=v['use_mag'])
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


def score(res: ReplayResult, sidecar: Path | None, use_mag: bool) -> dict[str, float]:
    """Return BROAD's metrics of a replay against its ground truth (movement phases if known)."""
    st = np.array(res.stamps_ns, dtype=np.int64)
    q = np.array(res.q)
    gt = np.full_like(q, np.nan)
    gns = np.array(res.gt_ns, dtype=np.int64)
    idx = np.clip(np.searchsorted(st, gns), 0, len(st) - 1)
    same = st[idx] == gns
    gt[idx[same]] = np.array(res.gt_q)[same]
    mask = np.array(res.aligned, dtype=bool)
    where = 'all aligned samples'
    if sidecar is not None:
        iv = json.loads(sidecar.read_text()).get('movement_intervals_ns')
        if iv:
            mv = np.zeros(len(st), dtype=bool)
            for a, b in iv:
                mv |= (st >= a) & (st <= b)
            mask &= mv
            where = 'movement phases'
    m = broad_metrics(q, gt, mask, remove_heading=not use_mag)
    c = np.array(res.cov_xy)
    cov = np.stack((np.stack((c[:, 0], c[:, 1]), 1), np.stack((c[:, 1], c[:, 2]), 1)), 1)
    m['inclination_within_2sigma'] = inclination_within_2sigma(q, gt, cov, mask)
    m['samples_scored'] = int(np.sum(mask & np.all(np.isfinite(gt), axis=1)))
    m['scored_over'] = where  # type: ignore[assignment]
    return m


def plot(res: ReplayResult, path: str | Path, use_mag: bool) -> None:
    """Draw estimate vs ground truth (Euler angles) and the errors into a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ..core.kinematics.euler import euler_from_quat
    from ..eval.metrics import error_angles, remove_heading_offset

    st = np.array(res.stamps_ns, dtype=np.int64)
    t = (st - st[0]) * 1e-9
    q = np.array(res.q)
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    eul = np.degrees(np.array([euler_from_quat(x) for x in q[::10]]))
    names = ('roll', 'pitch', 'yaw')
    for k in range(3):
        axes[0].plot(t[::10], eul[:, k], lw=0.8, label=f'{names[k]} estimate')
    if res.gt_ns:
        gns = np.array(res.gt_ns, dtype=np.int64)
        gq = np.array(res.gt_q)
        tg = (gns - st[0]) * 1e-9
        geul = np.degrees(np.array([euler_from_quat(x) for x in gq[::10]]))
        for k in range(3):
            axes[0].plot(tg[::10], geul[:, k], 'k--', lw=0.6,
                         label='ground truth' if k == 0 else None)
        idx = np.clip(np.searchsorted(st, gns), 0, len(st) - 1)
        qe = q[idx]
        if not use_mag:
            qe = remove_heading_offset(qe, gq)
        tot, head, inc = (np.degrees(e) for e in error_angles(qe, gq))
        axes[1].plot(tg, tot, lw=0.6, label='total')
        axes[1].plot(tg, head, lw=0.6, label='heading')
        axes[1].plot(tg, inc, lw=0.6, label='inclination')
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


def load_values(params_files: str | Sequence[str] | None, overrides: Iterable[str]
                ) -> dict[str, Any]:
    """Return the parameters: the shipped file (or the given files, in order), then ``-p``."""
    if isinstance(params_files, str):
        params_files = [params_files]
    values: dict[str, Any] = {}
    for f in params_files or [shipped_params_file()]:
        values.update(load_params_file(f))
    for text in overrides:
        k, val = parse_override(text)
        values[k] = val
    return values


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``replay``; exit code 0 on success, 2 on bad arguments, bags or parameters."""
    ap = argparse.ArgumentParser(
        prog='replay', description='Run the orientation estimator over a rosbag2 bag '
        '(MCAP or sqlite3): write /imu/data and /odometry/imu, print metrics against a '
        'ground-truth topic when the bag has one.')
    ap.add_argument('bag', help='input bag directory or file')
    ap.add_argument('--params-file', action='append', default=None,
                    help='ROS params YAML (repeatable, later files win; default: the shipped '
                    'config/orientation_estimator.yaml)')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help='override one parameter, as in ros2 run ... -p (repeatable)')
    ap.add_argument('--output', help='output bag directory to write (MCAP)')
    ap.add_argument('--plot', help='PNG file: estimate vs ground truth and the errors')
    ap.add_argument('--json', action='store_true', help='print the result as JSON')
    ap.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = ap.parse_args(argv)
    try:
        values = load_values(args.params_file, args.param)
    except ParameterError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2

    def warn(msg: str) -> None:
        print(f'replay: warning: {msg}', file=sys.stderr)

    try:
        res = replay_bag(args.bag, values, args.output, progress=not args.no_progress, warn=warn)
    except BagError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    rate = res.bag_duration_s / res.wall_s if res.wall_s > 0 else float('inf')
    report = {'imu_in': res.imu_in, 'imu_out': res.imu_out, 'mag_in': res.mag_in,
              'mag_used': res.mag_used, 'wall_s': round(res.wall_s, 3),
              'bag_duration_s': round(res.bag_duration_s, 3),
              'speed_vs_real_time': round(rate, 1), 'metrics': res.metrics,
              'status': res.summary.get('status')}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f'{res.imu_out}/{res.imu_in} IMU messages estimated, {res.mag_used}/{res.mag_in} '
              f'magnetometer messages fused, {res.wall_s:.2f} s for {res.bag_duration_s:.1f} s '
              f'of data ({rate:.0f}x real time)')
        if res.metrics:
            m = res.metrics
            six = '' if ekf_params(values).use_mag else ', one heading offset removed (6D)'
            print(f'RMSE over {m["scored_over"]} ({m["samples_scored"]} samples{six}): '
                  f'total {m["total"]:.2f}°, heading {m["heading"]:.2f}°, '
                  f'inclination {m["inclination"]:.2f}°; tilt error inside 2σ: '
                  f'{100 * m["inclination_within_2sigma"]:.1f}%')
        if 'position_rms_m' in res.metrics:
            m = res.metrics
            print(f'position error: RMS {m["position_rms_m"]:.2f} m, final '
                  f'{m["position_final_m"]:.2f} m')
        if args.output:
            print(f'wrote {args.output}')
    if args.plot:
        plot(res, args.plot, values['use_mag'])
        if not args.json:
            print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
