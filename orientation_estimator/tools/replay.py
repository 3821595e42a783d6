"""``replay``: run the estimator over rosbag2 bags offline, write its output, score it.

Usage (``ros2 run orientation_estimator replay ...`` in a colcon install, or
``.venv/bin/replay ...`` from the repository's venv)::

    replay INPUT_BAG [--params-file YAML] [-p name:=value ...] [--output OUT_BAG] [--plot PNG]
        [--ground-truth TOPIC] [--align auto|rotation|heading|none] [--mounting]
    replay BAG_OR_FOLDER... --output-dir DIR [--jobs K]      # many bags: a summary table

The same :class:`~orientation_estimator.ros.pipeline.Pipeline` as the node processes the messages,
in the bag's order, so the output equals what the live node publishes. The ground truth may be
a ``QuaternionStamped``, ``PoseStamped``, ``Odometry`` or ``Imu`` topic; it is scored as
:mod:`orientation_estimator.eval.groundtruth` describes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .bagio import BagError, bag_path, find_sidecar
from .playback import ReplayResult, load_values, plot, replay_bag
from ..eval import groundtruth
from ..ros.params import ParameterError, ekf_params


def is_bag(path: Path) -> bool:
    """Return whether ``path`` is a rosbag2 bag: a directory with metadata.yaml, or a bag file."""
    if path.is_dir():
        return (path / 'metadata.yaml').is_file()
    return path.suffix in ('.mcap', '.db3')


def expand_bags(paths: Iterable[str | Path]) -> list[Path]:
    """Return the bags named by ``paths``: bags as they are, folders by the bags inside them.

    A path that is neither is kept, so that the batch reports it as failed.
    """
    out: list[Path] = []
    for text in paths:
        p = Path(text)
        if p.is_dir() and not is_bag(p):
            out.extend(sorted(c for c in p.iterdir() if is_bag(c)))
        else:
            out.append(p)
    return out


SUMMARY_COLUMNS = ('bag', 'status', 'imu_in', 'imu_out', 'mag_used', 'duration_s', 'wall_s',
                   'speed_x', 'total_deg', 'heading_deg', 'inclination_deg', 'samples_scored',
                   'scored_over', 'alignment', 'world_alignment_deg', 'error')
"""Columns of ``summary.csv`` (one row per bag)."""


def _bag_name(path: Path) -> str:
    return path.stem if path.is_file() else path.name


def replay_one(job: tuple[Path, dict[str, Any], Path | None, str | None, str, bool]
               ) -> dict[str, Any]:
    """Replay one bag of a batch; return its summary row (status ``failed`` and the error)."""
    path, values, out_dir, gt_topic, align, mounting = job
    row: dict[str, Any] = {'bag': str(path), 'status': 'failed'}

    def warn(msg: str) -> None:                      # a single replay's warnings, named
        print(f'replay: warning: {_bag_name(path)}: {msg}', file=sys.stderr)
    try:
        out = out_dir / _bag_name(path) if out_dir is not None else None
        res = replay_bag(path, values, out, warn=warn, ground_truth=gt_topic, align=align,
                         mounting=mounting)
    except (BagError, ParameterError, OSError, ValueError) as exc:
        row['error'] = str(exc)
        return row
    except Exception as exc:  # noqa: BLE001 - one bad bag must not stop the batch
        row['error'] = f'{type(exc).__name__}: {exc}'
        return row
    row.update(result_row(res))
    return row


def result_row(res: ReplayResult) -> dict[str, Any]:
    """Return the summary-row fields (:data:`SUMMARY_COLUMNS`) of one successful replay."""
    m = res.metrics
    row: dict[str, Any] = {}
    row.update(status='ok', imu_in=res.imu_in, imu_out=res.imu_out, mag_used=res.mag_used,
               duration_s=round(res.bag_duration_s, 3), wall_s=round(res.wall_s, 3),
               speed_x=round(res.bag_duration_s / res.wall_s, 1) if res.wall_s > 0 else '',
               error='')
    for k in ('total', 'heading', 'inclination'):
        if k in m:
            row[k + '_deg'] = round(m[k], 4)
    for k in ('samples_scored', 'scored_over', 'alignment'):
        if k in m:
            row[k] = m[k]
    if 'world_alignment_deg' in m:
        row['world_alignment_deg'] = round(m['world_alignment_deg'], 3)
    return row


def check_batch(bags: Sequence[Path], output_dir: Path | None) -> None:
    """Refuse a batch that names one bag twice, or two bags whose outputs would collide.

    Raises :class:`ValueError` naming them: the output bags are written to
    ``output_dir / <bag name>`` and the rows are keyed by the bag's path.
    """
    seen: dict[Path, Path] = {}
    for b in bags:
        key = Path(b).resolve()
        if key in seen:
            raise ValueError(f'bag {b} is listed twice (as {seen[key]} and {b})')
        seen[key] = Path(b)
    if output_dir is None:
        return
    names: dict[str, Path] = {}
    for b in bags:
        n = _bag_name(Path(b))
        if n in names:
            raise ValueError(f'bags {names[n]} and {b} would both write {output_dir / n}: '
                             'rename one, or replay them into separate --output-dir')
        names[n] = Path(b)


def replay_many(bags: Sequence[Path], values: dict[str, Any], output_dir: Path | None,
                jobs: int = 1, ground_truth: str | None = None, align: str = 'auto',
                mounting: bool = False, log=None) -> list[dict[str, Any]]:
    """Replay ``bags`` with ``jobs`` processes; return one summary row per bag, in order.

    ``log(done, total, row)`` is called as each bag finishes (the batch's progress).
    """
    from multiprocessing import get_context

    check_batch(bags, output_dir)
    if output_dir is not None:
        output_dir.mkdir(parents=True, exist_ok=True)
    work = [(b, values, output_dir, ground_truth, align, mounting) for b in bags]
    rows: dict[str, dict[str, Any]] = {}
    done = 0

    def finished(row: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        rows[row['bag']] = row
        if log is not None:
            log(done, len(work), row)

    if jobs <= 1 or len(work) <= 1:
        for w in work:
            finished(replay_one(w))
    else:
        with get_context('spawn').Pool(min(jobs, len(work))) as pool:
            for row in pool.imap_unordered(replay_one, work):
                finished(row)
    return [rows[str(b)] for b in bags]


def write_summary(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """Write the batch's rows as CSV (:data:`SUMMARY_COLUMNS`)."""
    import csv

    with open(path, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction='ignore')
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, '') for k in SUMMARY_COLUMNS})


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Return the batch's rows as a text table (bag, status, speed, RMSEs)."""
    cols = (('bag', 'bag'), ('status', 'status'), ('imu_out', 'imu'), ('speed_x', 'x RT'),
            ('total_deg', 'total°'), ('heading_deg', 'heading°'),
            ('inclination_deg', 'incl.°'), ('scored_over', 'scored over'))
    table = [[h for _, h in cols]]
    for r in rows:
        line = []
        for k, _ in cols:
            v = r.get(k, '')
            if k == 'bag':
                v = _bag_name(Path(v))
            elif isinstance(v, float) and k != 'speed_x':
                v = f'{v:.3f}'
            line.append(str(v))
        if r.get('status') != 'ok':
            line[-1] = str(r.get('error', ''))[:70]
        table.append(line)
    # the mean of the bags that were scored (a bag whose filter never aligned has NaN)
    ok = [r for r in rows if r.get('status') == 'ok' and np.isfinite(r.get('total_deg', np.nan))]
    if ok:
        mean = ['mean', f'{len(ok)} scored', '', '']
        mean += [f'{np.mean([r[k] for r in ok]):.3f}'
                 for k in ('total_deg', 'heading_deg', 'inclination_deg')] + ['']
        table.append(mean)
    width = [max(len(r[k]) for r in table) for k in range(len(cols) - 1)]
    return '\n'.join('  '.join(c.ljust(width[k]) for k, c in enumerate(r[:-1])) + '  ' + r[-1]
                     for r in table)


def _batch_main(args: argparse.Namespace, values: dict[str, Any]) -> int:
    bags = expand_bags(args.bag)
    if not bags:
        print(f'replay: no bags in {" ".join(args.bag)}', file=sys.stderr)
        return 2
    out_dir = Path(args.output_dir) if args.output_dir else None
    t0 = time.monotonic()
    tty = sys.stderr.isatty() and not args.no_progress

    def log(done: int, total: int, row: dict[str, Any]) -> None:
        if args.no_progress:
            return
        el = time.monotonic() - t0
        eta = el / done * (total - done)
        what = (f'{row.get("total_deg", float("nan")):.3f}° total' if row['status'] == 'ok'
                else f'FAILED: {row.get("error", "")}')
        bar = '#' * int(30 * done / total)
        lead = f'\r[{bar:<30s}] {done}/{total} bags, {el:.0f} s, ~{eta:.0f} s left: '
        sys.stderr.write((lead if tty else f'[{done}/{total}] ')
                         + f'{_bag_name(Path(row["bag"]))} {what}' + ('\x1b[K' if tty else '\n'))
        sys.stderr.flush()

    try:
        check_batch(bags, out_dir)
    except ValueError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    try:
        rows = replay_many(bags, values, out_dir, args.jobs, args.ground_truth, args.align,
                           args.mounting, log)
    except KeyboardInterrupt:                        # ux22 L2: it was a traceback
        print(f'\nreplay: interrupted; the output bags finished so far are in {out_dir}'
              if out_dir is not None else '\nreplay: interrupted', file=sys.stderr)
        return 130
    if tty:
        sys.stderr.write('\n')
    summary = Path(args.summary) if args.summary else (
        out_dir / 'summary.csv' if out_dir is not None else None)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(format_table(rows))
    if summary is not None:
        write_summary(rows, summary)
        if not args.json:
            print(f'wrote {summary}')
    failed = [r for r in rows if r['status'] != 'ok']
    for r in failed:
        print(f'replay: {r["bag"]}: {r.get("error", "")}', file=sys.stderr)
    print(f'{len(rows) - len(failed)}/{len(rows)} bags replayed in {time.monotonic() - t0:.1f} s'
          + (f', {len(failed)} failed (skipped)' if failed else ''), file=sys.stderr)
    return 1 if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``replay``; exit code 0 on success, 2 on bad arguments, bags or parameters.

    With many bags (or ``--output-dir``): 0 when every bag was replayed, 1 when some failed
    (they are reported and skipped), 2 on bad arguments.
    """
    ap = argparse.ArgumentParser(
        prog='replay', description='Run the orientation estimator over rosbag2 bags '
        '(MCAP or sqlite3): write /imu/data and /odometry/imu, print metrics against a '
        'ground-truth topic when the bag has one. Many bags (or folders of bags) with '
        '--output-dir: one summary table.')
    ap.add_argument('bag', nargs='+', help='input bag directories or files, or folders of bags')
    ap.add_argument('--params-file', action='append', default=None,
                    help='ROS params YAML (repeatable, later files win; default: the shipped '
                    'config/orientation_estimator.yaml)')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help='override one parameter, as in ros2 run ... -p (repeatable)')
    ap.add_argument('--output', help='output bag directory to write (MCAP; one input bag)')
    ap.add_argument('--output-dir', help='many bags: write each output bag and summary.csv here')
    ap.add_argument('--jobs', type=int, default=1, help='bags replayed in parallel (processes)')
    ap.add_argument('--summary', help='the summary CSV (many bags: default DIR/summary.csv; '
                    'one bag: its one row)')
    ap.add_argument('--ground-truth', metavar='TOPIC',
                    help='ground-truth orientation topic (QuaternionStamped, PoseStamped, '
                    'Odometry or Imu); required to be present (default: the ground_truth_topic '
                    'parameter, scored when present)')
    ap.add_argument('--align', choices=groundtruth.ALIGNMENTS, default='auto',
                    help='world alignment: a fitted rotation (9D default; none when the bag has '
                    "a BROAD sidecar, BROAD's 9D metric), heading offset only (6D default), or "
                    'none')
    ap.add_argument('--mounting', action='store_true',
                    help='also fit a constant sensor-to-body (mounting) rotation')
    ap.add_argument('--plot', help='PNG file: estimate vs ground truth and the errors')
    ap.add_argument('--json', action='store_true', help='print the result as JSON')
    ap.add_argument('--no-progress', action='store_true', help='no progress bar')
    args = ap.parse_args(argv)
    try:
        values = load_values(args.params_file, args.param)
    except ParameterError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    if args.jobs < 1:
        ap.error('--jobs must be >= 1')
    batch = len(args.bag) > 1 or args.output_dir is not None or (
        Path(args.bag[0]).is_dir() and not is_bag(Path(args.bag[0])))
    if batch:
        if args.output or args.plot:
            ap.error('--output and --plot take one bag; use --output-dir for many')
        return _batch_main(args, values)

    def warn(msg: str) -> None:
        print(f'replay: warning: {msg}', file=sys.stderr)

    try:
        res = replay_bag(args.bag[0], values, args.output, progress=not args.no_progress,
                         warn=warn, ground_truth=args.ground_truth, align=args.align,
                         mounting=args.mounting)
    except BagError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        out = f'; {args.output} holds the outputs written so far' if args.output else ''
        print(f'replay: interrupted{out}', file=sys.stderr)
        return 130
    rate = res.bag_duration_s / res.wall_s if res.wall_s > 0 else float('inf')
    report = {'imu_in': res.imu_in, 'imu_out': res.imu_out, 'mag_in': res.mag_in,
              'mag_used': res.mag_used, 'wall_s': round(res.wall_s, 3),
              'bag_duration_s': round(res.bag_duration_s, 3),
              'speed_vs_real_time': round(rate, 1), 'metrics': res.metrics,
              'status': res.summary.get('status'),
              'mag_online_calibration': res.summary.get('mag_online_calibration', '')}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f'{res.imu_out}/{res.imu_in} IMU messages estimated, {res.mag_used}/{res.mag_in} '
              f'magnetometer messages fused, {res.wall_s:.2f} s for {res.bag_duration_s:.1f} s '
              f'of data ({rate:.0f}x real time)')
        if res.metrics:
            m = res.metrics
            six = {'rotation': f', worlds aligned by a fitted '
                   f'{m["world_alignment_deg"]:.2f}° rotation',
                   'heading': f', one heading offset ({m["world_alignment_deg"]:.2f}°) removed',
                   'none': ''}[m['alignment']]
            if args.mounting:
                six += f', mounting {m["mounting_deg"]:.2f}°'
            print(f'RMSE over {m["scored_over"]} ({m["samples_scored"]} samples{six}): '
                  f'total {m["total"]:.2f}°, heading {m["heading"]:.2f}°, '
                  f'inclination {m["inclination"]:.2f}°; tilt error inside 2σ: '
                  f'{100 * m["inclination_within_2sigma"]:.1f}%')
            if m['not_aligned_in_scope']:
                what = (' of the movement phases' if m['scored_over'] == 'movement phases'
                        else '')
                when = ('the filter never aligned' if not m['samples_scored']
                        else 'before the filter aligned')
                print(f'not scored: {m["not_aligned_in_scope"]} samples{what}, {when}')
        if 'position_rms_m' in res.metrics:
            m = res.metrics
            print(f'position error: RMS {m["position_rms_m"]:.2f} m, final '
                  f'{m["position_final_m"]:.2f} m')
        if report['mag_online_calibration']:
            print('the magnetometer was corrected online; to correct it from the start, set '
                  + report['mag_online_calibration'])
        if args.output:
            print(f'wrote {args.output}')
    if args.summary:
        write_summary([{'bag': args.bag[0], **result_row(res)}], Path(args.summary))
        if not args.json:
            print(f'wrote {args.summary}')
    if args.plot:
        plot(res, args.plot, ekf_params(values).use_mag, args.align, args.mounting,
             find_sidecar(bag_path(args.bag[0])))
        if not args.json:
            print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
