"""BROAD with the gyroscope's scale calibrated from the other trials' reference, out of fold.

    .venv/bin/python bench/gyro_calibration.py [--broad ../shared/broad] [--processes 2]
        [--json out.json]

All 17 trials come from one sensor. For each, the common scale of its gyroscope is fitted to its
own optical reference (:func:`orientation_estimator.core.gyro_fit.fit_gyro_matrix`, what
``calibrate --reference`` does). Each trial is then run with ``gyro_matrix`` = the mean scale of
the trials of the *other* classes (:func:`accuracy.trial_class`): the calibration a user would
have made on other recordings of the sensor, never on the one scored. Printed per trial and as
means: the shipped defaults without and with that calibration, and VQF real-time on the raw
gyroscope and on the same calibrated one (9D and 6D total RMSE, 6D heading drift per minute
of movement, this filter's 2σ coverage). The shipped defaults themselves stay uncalibrated
(identity): a new sensor has its own scale.
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from orientation_estimator.eval.broad import Ours, score, trial_dirs  # noqa: E402
from orientation_estimator.ros.params import load_params_file, shipped_params_file  # noqa: E402
from orientation_estimator.tools.bagio import read_recording  # noqa: E402
from orientation_estimator.tools.calibrate import reference_fit  # noqa: E402

from accuracy import heading_drift, trial_classes, vqf_rt  # noqa: E402


def fit_trial(path: Path) -> tuple[str, dict[str, float]]:
    """Fit one trial's common gyroscope scale to its reference."""
    f = reference_fit(read_recording(path), 'scale')
    return path.name, {'scale': f.scale, 'stderr': float(f.stderr[0]),
                       'mounting_deg': float(np.degrees(np.linalg.norm(f.misalignment))),
                       'lag_ms': 1000.0 * f.lag}


def run_trial(job: tuple[Path, float]) -> tuple[str, dict[str, dict[str, float]]]:
    """Score the shipped defaults and VQF on one trial, raw and with the scale ``s``."""
    path, s = job
    rec = read_recording(path)
    base = load_params_file(shipped_params_file())
    raw = rec.gyr.copy()
    out: dict[str, dict[str, float]] = {}
    for name, est, gyr in (
            ('ours', Ours(base), raw),
            ('ours calibrated', Ours({**base, 'gyro_matrix': (s * np.eye(3)).ravel().tolist()}),
             raw),
            ('vqf', vqf_rt, raw),
            ('vqf calibrated', vqf_rt, raw * s)):
        rec.gyr = gyr
        for use_mag in (True, False):
            q, cov = est(rec, use_mag)
            m = score(rec, q, cov, use_mag)
            mode = '9D' if use_mag else '6D'
            out[f'{name} {mode}'] = m['total']
            if cov is not None:
                out[f'{name} {mode} 2σ'] = m['within_2sigma']
            if not use_mag:
                out[f'{name} drift'] = heading_drift(rec, q)
    return path.name, out


def main() -> int:
    """Fit, pool out of fold, score; print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(ROOT.parent / 'shared' / 'broad'))
    ap.add_argument('--processes', type=int, default=2)
    ap.add_argument('--json')
    a = ap.parse_args()
    paths = trial_dirs(a.broad)
    if not paths:
        print(f'no BROAD trials in {a.broad}', file=sys.stderr)
        return 2
    cls = trial_classes(a.broad)
    with Pool(a.processes) as pool:
        fits = dict(pool.map(fit_trial, paths))
        pooled = {p.name: float(np.mean([fits[t]['scale'] for t in fits
                                         if cls[t] != cls[p.name]])) for p in paths}
        scores = dict(pool.map(run_trial, [(p, pooled[p.name]) for p in paths]))
    print("gyroscope common scale fitted to each trial's reference, %, and the out-of-fold mean "
          'applied to it')
    print(f'{"trial":36s}{"fitted":>9s}{"± se":>7s}{"mount°":>8s}{"lag ms":>8s}{"applied":>9s}')
    for t in fits:
        f = fits[t]
        print(f'{t[:36]:36s}{100 * (f["scale"] - 1):+9.3f}{100 * f["stderr"]:7.3f}'
              f'{f["mounting_deg"]:8.2f}{f["lag_ms"]:+8.2f}{100 * (pooled[t] - 1):+9.3f}')
    s = np.array([fits[t]['scale'] for t in fits])
    print(f'mean {100 * (s.mean() - 1):+.3f} %, spread {100 * s.std(ddof=1):.3f} %, median '
          f'standard error {100 * np.median([f["stderr"] for f in fits.values()]):.3f} %')
    cols = ['ours 9D', 'ours calibrated 9D', 'vqf 9D', 'vqf calibrated 9D',
            'ours 6D', 'ours calibrated 6D', 'vqf 6D', 'vqf calibrated 6D']
    print("\ntotal RMSE, deg (calibrated: the other classes' mean scale)")
    print(f'{"trial":36s}' + ''.join(f'{c.replace("calibrated", "cal"):>13s}' for c in cols))
    for t, sc in scores.items():
        print(f'{t[:36]:36s}' + ''.join(f'{sc[c]:13.2f}' for c in cols))
    print(f'{"mean":36s}' + ''.join(f'{np.mean([sc[c] for sc in scores.values()]):13.3f}'
                                    for c in cols))
    cov = ['ours 9D 2σ', 'ours calibrated 9D 2σ', 'ours 6D 2σ', 'ours calibrated 6D 2σ']
    print('tilt error inside 2σ, %: ' + ', '.join(
        f'{c[:-3]} {100 * np.mean([sc[c] for sc in scores.values()]):.1f}' for c in cov))
    drift = ['ours drift', 'ours calibrated drift', 'vqf drift', 'vqf calibrated drift']
    print('\n6D heading drift, deg per minute of movement')
    print(f'{"trial":36s}' + ''.join(f'{c.replace("calibrated", "cal"):>16s}' for c in drift))
    for t, sc in scores.items():
        print(f'{t[:36]:36s}' + ''.join(f'{sc[c]:16.2f}' for c in drift))
    worse = [t for t, sc in scores.items()
             if sc['ours calibrated drift'] > sc['vqf calibrated drift']]
    print(f'trials where the calibrated filter drifts more than calibrated VQF: {len(worse)} '
          f'{worse}')
    if a.json:
        Path(a.json).write_text(json.dumps({'fits': fits, 'applied': pooled, 'scores': scores},
                                           indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
