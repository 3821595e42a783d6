"""The quaternion norm: multiplicative error state vs the slides' projection / virtual measurement.

    .venv/bin/python bench/norm_handling.py [--broad ../shared/broad] [--trials N]

All variants use the same measurements without low-pass, gates or disturbance tests
(``acc_lowpass_tau = 0``, ``mag_heading_gate = 0``) and a heading prior of 0.5 rad (the additive
filter cannot linearise a 180° prior), so only the handling of the unit norm
differs; the shipped default (multiplicative, with those features) is shown for reference.
Prints mean total / inclination RMSE (deg) in 9D and 6D and the cost per sample, then JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.tools.bagio import ImuRecording  # noqa: E402
from orientation_estimator.eval.broad import (evaluate, mean_over_trials, ours,  # noqa: E402
                                              relative_times, trial_dirs)
from orientation_estimator.core.kinematics.additive import AdditiveQuaternionEKF  # noqa: E402
from orientation_estimator.ros.params import ekf_params  # noqa: E402

PLAIN = {'acc_lowpass_tau': 0.0, 'mag_heading_gate': 0.0, 'init_heading_std': 0.5,
         'heading_scale_noise': 0.0}   # the additive filter has no heading process noise


class Additive:
    """Picklable estimator wrapper for the additive filter."""

    def __init__(self, norm: str) -> None:
        self.norm = norm
        self.us_per_sample = float('nan')

    def __call__(self, rec: ImuRecording, use_mag: bool):
        f = AdditiveQuaternionEKF(ekf_params({**PLAIN, 'use_mag': use_mag}), self.norm)
        t, tm = relative_times(rec)
        q = np.empty((len(t), 4))
        gyr, acc, mag = rec.gyr.tolist(), rec.acc.tolist(), rec.mag.tolist()
        for k in range(len(t)):
            f.update_imu(t[k], gyr[k], acc[k])
            q[k] = f.quaternion()
            if use_mag and k < len(mag):
                f.update_mag(tm[k], mag[k])
        return q, None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(Path(__file__).resolve().parents[2] / 'shared'
                                           / 'broad'))
    ap.add_argument('--trials', type=int, default=0, help='only the first N trials (0: all)')
    a = ap.parse_args()
    trials = trial_dirs(a.broad)
    if not trials:
        print(f'no BROAD trials at {a.broad}', file=sys.stderr)
        return 2
    if a.trials:
        trials = trials[:a.trials]
    variants = {
        'multiplicative (plain)': ours(PLAIN),
        'additive + projection': Additive('projection'),
        'additive + virtual measurement': Additive('virtual_measurement'),
        'multiplicative (shipped defaults)': ours({}),
    }
    out = {}
    for name, est in variants.items():
        t0 = time.perf_counter()
        res = evaluate(a.broad, est, trials=trials)
        wall = time.perf_counter() - t0
        out[name] = {m: {k: mean_over_trials(res, m, k) for k in ('total', 'inclination')}
                     for m in ('9D', '6D')}
        out[name]['wall_s'] = wall
        print(f'{name:36s} 9D {out[name]["9D"]["total"]:6.3f}° (incl '
              f'{out[name]["9D"]["inclination"]:.3f}°)  6D {out[name]["6D"]["total"]:6.3f}° '
              f'(incl {out[name]["6D"]["inclination"]:.3f}°)  [{wall:.0f} s for '
              f'{len(trials)} trials x 2 modes]', flush=True)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
