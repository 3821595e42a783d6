"""How much of BROAD's tilt error is timing: each estimate scored against a time-shifted truth.

    .venv/bin/python bench/gt_timing.py [--broad ../shared/broad] [--trials 07,21]
        [--shifts=-2:6:0.5] [--no-vqf]

For each trial, the shipped ``orientation`` model (6D: the tilt is the accelerometer's in both
modes) and VQF real-time (6D, library defaults) are scored as BROAD scores them, except that the
estimate at stamp t is compared with the ground truth at t - s (slerp between its samples), for
every shift s of the grid (ms). Printed per trial: the inclination RMSE during movement at
s = 0 and at the best s, that s, the mean body rate, and for this package the share of tilt
errors inside its published 2σ at both shifts. A best s > 0 that is the same for both
estimators is a lag of the inertial data behind the ground truth (the gyroscope's internal
filter, the two clocks' synchronisation, or the convention both share that a gyro sample is
the mean rate over the interval before its stamp, worth up to half a sample period): the IMU
data do not show it, so the error it causes (about rate × s) is in every figure scored
against this ground truth.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.eval.broad import Ours, trial_dirs  # noqa: E402
from orientation_estimator.eval.groundtruth import GroundTruth, slerp_onto  # noqa: E402
from orientation_estimator.eval.metrics import (broad_metrics,  # noqa: E402
                                                inclination_within_2sigma)
from orientation_estimator.ros.params import load_params_file, shipped_params_file  # noqa: E402
from orientation_estimator.tools.bagio import read_recording  # noqa: E402

DEFAULT_BROAD = Path(__file__).resolve().parents[2] / 'shared' / 'broad'


def shifted_scores(rec, q: np.ndarray, cov: np.ndarray | None, shifts_ms: np.ndarray
                   ) -> list[tuple[float, float]]:
    """Return (inclination RMSE deg, 2σ share or NaN) of ``q`` for each shift of the truth."""
    gt = GroundTruth(rec.gt_stamps_ns, rec.q_gt)
    moving = rec.movement_mask(rec.t_imu)
    out = []
    for s in shifts_ms:
        g = slerp_onto(gt, rec.stamps_ns - int(round(s * 1e6)))
        m = broad_metrics(q, g, moving, remove_heading=True)
        c = (inclination_within_2sigma(q, g, cov[:, :2, :2], moving) if cov is not None
             else float('nan'))
        out.append((m['inclination'], c))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(DEFAULT_BROAD))
    ap.add_argument('--trials', default='', help='comma-separated trial numbers (default: all)')
    ap.add_argument('--shifts', default='-2:6:0.5',
                    help='first:last:step, ms (a negative first: --shifts=-2:6:0.5)')
    ap.add_argument('--no-vqf', action='store_true')
    a = ap.parse_args()
    if not Path(a.broad).is_dir():
        print(f'no BROAD trials at {a.broad} (--broad DIR)', file=sys.stderr)
        return 2
    try:
        lo, hi, step = (float(x) for x in a.shifts.split(':'))
    except ValueError:
        ap.error(f'--shifts: first:last:step in ms, got {a.shifts!r}')
    if not (step > 0 and hi >= lo and (hi - lo) / step <= 1000):
        ap.error(f'--shifts: need step > 0, last >= first and at most 1000 steps, got {a.shifts}')
    # s = 0 is always scored (BROAD's own figure), whatever the grid.
    shifts = np.unique(np.append(np.arange(lo, hi + step / 2, step), 0.0))
    zero = int(np.flatnonzero(shifts == 0.0)[0])
    vqf = None
    if not a.no_vqf:
        try:
            from vqf import VQF as vqf
        except ImportError:
            print('VQF not installed (pip install -r bench/requirements.txt): ours only',
                  file=sys.stderr)
    ours = Ours(load_params_file(shipped_params_file()))
    want = [t for t in a.trials.split(',') if t]
    print('inclination RMSE (deg) during movement against the truth at t - s; best s (ms); '
          '2σ: share of tilt errors inside the published 2σ')
    head = (f'{"trial":28s}{"|ω| rad/s":>10s}{"ours s=0":>10s}{"best":>7s}{"at s":>6s}'
            f'{"2σ s=0":>8s}{"2σ best":>8s}')
    if vqf:
        head += f'{"VQF s=0":>9s}{"best":>7s}{"at s":>6s}'
    print(head)
    best_s: dict[str, list[float]] = {'ours': [], 'vqf': []}
    gain: dict[str, list[tuple[float, float]]] = {'ours': [], 'vqf': []}
    for path in trial_dirs(a.broad):
        if want and path.name[:2] not in want:
            continue
        rec = read_recording(path)
        moving = rec.movement_mask(rec.t_imu)
        rate = float(np.mean(np.linalg.norm(rec.gyr[moving], axis=1)))
        q, cov = ours(rec, False)
        r = shifted_scores(rec, q, cov, shifts)
        k = int(np.argmin([x[0] for x in r]))
        best_s['ours'].append(shifts[k])
        gain['ours'].append((r[zero][0], r[k][0]))
        line = (f'{path.name[:28]:28s}{rate:10.2f}{r[zero][0]:10.2f}{r[k][0]:7.2f}'
                f'{shifts[k]:6.1f}{100 * r[zero][1]:8.1f}{100 * r[k][1]:8.1f}')
        if vqf:
            dt = float(np.median(np.diff(rec.t_imu)))
            qv = vqf(dt).updateBatch(np.ascontiguousarray(rec.gyr),
                                     np.ascontiguousarray(rec.acc))['quat6D']
            rv = shifted_scores(rec, qv, None, shifts)
            kv = int(np.argmin([x[0] for x in rv]))
            best_s['vqf'].append(shifts[kv])
            gain['vqf'].append((rv[zero][0], rv[kv][0]))
            line += f'{rv[zero][0]:9.2f}{rv[kv][0]:7.2f}{shifts[kv]:6.1f}'
        print(line, flush=True)
    for name in ('ours', 'vqf'):
        if gain[name]:
            g = np.array(gain[name])
            print(f'{name}: best shift median {np.median(best_s[name]):.1f} ms '
                  f'(range {min(best_s[name]):.1f} to {max(best_s[name]):.1f}); inclination '
                  f'mean {g[:, 0].mean():.3f}° at s = 0, {g[:, 1].mean():.3f}° at each best s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
