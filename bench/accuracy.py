"""Accuracy on BROAD: this estimator's models beside VQF and the ahrs package.

    .venv/bin/python bench/accuracy.py [--broad ../shared/broad] [--json out.json]

Prints per-trial and mean total / heading / inclination RMSE (deg, movement phases) in 9D and
6D (one heading offset removed) for each model (``--models``; ``rigid_body`` with
``config/rigid_body_handheld.yaml`` on top, as BROAD is hand-held motion, unless
``--rigid-defaults``), and the share of
samples whose tilt error lies inside each model's 2σ ellipse; then the same numbers as JSON.
Peers (``pip install -r bench/requirements.txt``): VQF real-time and offline (C++), ahrs'
Madgwick (gain 0.033, 9D and 6D) and EKF (9D), their outputs turned into body → ENU.
"""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.tools.bagio import ImuRecording  # noqa: E402
from orientation_estimator.eval.broad import evaluate, mean_over_trials, ours  # noqa: E402
from orientation_estimator.core import MODELS  # noqa: E402
from orientation_estimator.ros.params import load_params_file, shipped_params_file  # noqa: E402

from cost import HANDHELD  # noqa: E402


def vqf_rt(rec: ImuRecording, use_mag: bool):
    from vqf import VQF
    dt = float(np.median(np.diff(rec.t_imu)))
    v = VQF(dt)
    r = v.updateBatch(np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc),
                      np.ascontiguousarray(rec.mag * 1e6) if use_mag else None)
    return (r['quat9D'] if use_mag else r['quat6D']), None


def vqf_offline(rec: ImuRecording, use_mag: bool):
    from vqf import offlineVQF
    dt = float(np.median(np.diff(rec.t_imu)))
    r = offlineVQF(np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc),
                   np.ascontiguousarray(rec.mag * 1e6) if use_mag else None, dt)
    return (r['quat9D'] if use_mag else r['quat6D']), None


def ahrs_filter(rec: ImuRecording, use_mag: bool, kind: str):
    """Run an ahrs filter; its frames are converted to this package's (body → ENU)."""
    import ahrs.filters

    from orientation_estimator.eval.metrics import quat_mul_batch
    dt = float(np.median(np.diff(rec.t_imu)))
    s = np.sqrt(0.5)
    if kind == 'madgwick':
        # ahrs' Madgwick references the field to its x axis (north, z up: NWU); +90° about z.
        f = ahrs.filters.Madgwick(gyr=rec.gyr, acc=rec.acc,
                                  mag=rec.mag * 1e6 if use_mag else None, Dt=dt, gain=0.033)
        to_enu = np.array([s, 0.0, 0.0, s])
    else:
        # ahrs' EKF in NED expects the accelerometer to read +g down; field in nT.
        f = ahrs.filters.EKF(gyr=rec.gyr, acc=-rec.acc, mag=rec.mag * 1e9 if use_mag else None,
                             Dt=dt, frame='NED')
        to_enu = np.array([0.0, s, s, 0.0])
    return quat_mul_batch(np.tile(to_enu, (len(f.Q), 1)), f.Q), None


PEERS = {
    'vqf_realtime': (vqf_rt, (True, False)),
    'vqf_offline': (vqf_offline, (True, False)),
    'ahrs_madgwick': (partial(ahrs_filter, kind='madgwick'), (True, False)),
    'ahrs_ekf': (partial(ahrs_filter, kind='ekf'), (True,)),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(Path(__file__).resolve().parents[2] / 'shared'
                                           / 'broad'))
    ap.add_argument('--params-file', default=None, help='default: the shipped YAML')
    ap.add_argument('--peers', default=','.join(PEERS), help='comma-separated; empty: none')
    ap.add_argument('--models', default=','.join(MODELS),
                    help='comma-separated models of this package to run')
    ap.add_argument('--rigid-defaults', action='store_true',
                    help='run rigid_body with its shipped defaults, not the hand-held preset')
    ap.add_argument('--json', help='also write the JSON here')
    a = ap.parse_args()
    if not Path(a.broad).is_dir():
        print(f'no BROAD folder at {a.broad}', file=sys.stderr)
        return 2
    values = load_params_file(a.params_file or shipped_params_file())
    results = {}
    for model in [m for m in a.models.split(',') if m]:
        v = {**values, 'model': model}
        if model == 'rigid_body' and not a.rigid_defaults:
            v.update(load_params_file(HANDHELD))
        results[f'oe_{model}'] = evaluate(a.broad, ours(v))
    mine = list(results)
    for name in [p for p in a.peers.split(',') if p]:
        try:
            est, modes = PEERS[name]
            results[name] = evaluate(a.broad, est, modes)
        except ImportError as exc:
            print(f'skipping {name}: {exc} (pip install -r bench/requirements.txt)',
                  file=sys.stderr)
    trials = sorted(next(iter(results.values())))
    for mode in ('9D', '6D'):
        print(f'\n{mode}: total RMSE (deg) per trial, movement phases'
              + (', one heading offset removed' if mode == '6D' else ''))
        names = [n for n in results if mode in next(iter(results[n].values()))]
        print(f'{"trial":44s}' + ''.join(f'{n[:16]:>17s}' for n in names))
        for t in trials:
            print(f'{t[:44]:44s}' + ''.join(f'{results[n][t][mode]["total"]:17.2f}'
                                            for n in names))
        for key in ('total', 'heading', 'inclination'):
            print(f'{"mean " + key:44s}' + ''.join(
                f'{mean_over_trials(results[n], mode, key):17.3f}' for n in names))
        for n in mine:
            print(f'{n + ": tilt error inside 2σ":44s}'
                  f'{100 * mean_over_trials(results[n], mode, "within_2sigma"):17.1f} %')
    summary = {n: {m: {k: mean_over_trials(r, m, k) for k in ('total', 'heading', 'inclination')}
                   for m in ('9D', '6D') if m in next(iter(r.values()))}
               for n, r in results.items()}
    for n in mine:
        summary[n]['within_2sigma'] = {m: mean_over_trials(results[n], m, 'within_2sigma')
                                       for m in ('9D', '6D')}
    doc = {'summary': summary, 'per_trial': results}
    print('\n' + json.dumps(summary, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
