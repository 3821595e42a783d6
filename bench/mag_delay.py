"""The magnetometer's delay on BROAD: the filter's online estimate beside the ground truth's.

    .venv/bin/python bench/mag_delay.py [--broad ../shared/broad]

Per trial: the online estimate (``mag_delay_online``, the shipped defaults, 9D) with its
standard error; from the ground truth, the lag (2.5 ms steps) at which the magnetometer's field,
rotated into the world by the true attitude, is most nearly constant in direction, and the lag
at which the gyroscope best matches the true attitude's rate (central differences); and the 9D
total RMSE with the online estimate and with ``mag_delay_online: false``. On the filter's
timeline (a gyro sample is the mean rate over the interval before its stamp) the expected
estimate is the magnetometer's lag minus the gyroscope's, plus half an IMU interval.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.core import make_filter, run_batch  # noqa: E402
from orientation_estimator.core.rotation import quat_conj_batch, quat_mul_batch  # noqa: E402
from orientation_estimator.eval.broad import relative_times, score, trial_dirs  # noqa: E402
from orientation_estimator.ros.params import (ekf_params, load_params_file,  # noqa: E402
                                              shipped_params_file)
from orientation_estimator.tools.bagio import read_recording  # noqa: E402

LAGS = np.arange(-0.04, 0.0401, 0.0025)


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body vectors ``v`` (N, 3) into the world by ``q`` (N, 4, scalar first)."""
    p = np.concatenate([np.zeros((len(v), 1)), v], axis=1)
    return quat_mul_batch(quat_mul_batch(q, p), quat_conj_batch(q))[:, 1:]


def truth_lags(rec) -> tuple[float, float]:
    """Return the lags (s) of the magnetometer and of the gyroscope behind the ground truth."""
    t = rec.t_imu
    gt = rec.gt_at_imu()
    ok = np.all(np.isfinite(gt), axis=1) & rec.movement_mask(t)
    tm, m = rec.t_mag, rec.mag
    field = _rotate(gt[ok], np.stack([np.interp(t[ok], tm, m[:, i]) for i in range(3)], 1))
    ref = np.median(field, axis=0)
    ref /= np.linalg.norm(ref)
    # The true body rate at t from q(t - h)* q(t + h), one sample either side.
    dq = quat_mul_batch(quat_conj_batch(gt[:-2]), gt[2:])
    dq *= np.sign(dq[:, :1])
    w = 2.0 * dq[:, 1:] / (t[2:] - t[:-2])[:, None]
    tw = t[1:-1]
    okw = ok[:-2] & ok[2:] & ok[1:-1] & (np.linalg.norm(w, axis=1) < 15.0)
    mag_cost, gyr_cost = [], []
    for lag in LAGS:
        mb = np.stack([np.interp(t[ok] + lag, tm, m[:, i]) for i in range(3)], 1)
        d = _rotate(gt[ok], mb)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        mag_cost.append(np.mean(np.arccos(np.clip(d @ ref, -1.0, 1.0)) ** 2))
        gy = np.stack([np.interp(tw[okw] + lag, t, rec.gyr[:, i]) for i in range(3)], 1)
        e = gy - w[okw]
        gyr_cost.append(np.mean(np.sum((e - np.median(e, axis=0)) ** 2, axis=1)))
    return float(LAGS[np.argmin(mag_cost)]), float(LAGS[np.argmin(gyr_cost)])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--broad', default=str(Path(__file__).resolve().parents[2] / 'shared'
                                           / 'broad'))
    a = ap.parse_args()
    trials = trial_dirs(a.broad)
    if not trials:
        print(f'no BROAD trials in {a.broad}', file=sys.stderr)
        return 1
    values = load_params_file(shipped_params_file())
    print('trial                                  estimate ms (SE)   truth: mag  gyro  '
          'expected   9D online  off')
    rows = []
    for path in trials:
        rec = read_recording(path)
        t, tm = relative_times(rec)
        tot = {}
        for online in (True, False):
            p = ekf_params({**values, 'use_mag': True, 'mag_delay_online': online})
            f = make_filter(p)
            r = run_batch(p, t, rec.gyr, rec.acc, tm, rec.mag, ekf=f)
            tot[online] = score(rec, r.q, None, True)['total']
            if online:
                fs = f.front.state
                est, se = fs.delay_est, fs.delay_std
        lag_m, lag_g = truth_lags(rec)
        expected = lag_m - lag_g + 0.5 * float(np.median(np.diff(t)))
        rows.append((est, expected, tot[True], tot[False]))
        print(f'{path.name[:38]:38s} {1000 * est:8.1f} ({1000 * se:3.1f})   '
              f'{1000 * lag_m:10.1f} {1000 * lag_g:5.1f} {1000 * expected:9.1f}'
              f'   {tot[True]:9.2f} {tot[False]:4.2f}', flush=True)
    r = np.array(rows)
    print(f'{"mean":38s} {1000 * np.nanmean(r[:, 0]):8.1f}{"":27s}{1000 * r[:, 1].mean():9.1f}'
          f'   {r[:, 2].mean():9.3f} {r[:, 3].mean():.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
