"""Accuracy on BROAD: this estimator's models beside VQF and the ahrs package.

    .venv/bin/python bench/accuracy.py [--broad ../shared/broad] [--json out.json]

Prints per-trial and mean total / heading / inclination RMSE (deg, movement phases) in 9D and
6D (one heading offset removed) for each model (``--models``; ``rigid_body`` with
``config/rigid_body_handheld.yaml`` on top, as BROAD is hand-held motion, unless
``--rigid-defaults``), and the share of
samples whose tilt error lies inside each model's 2σ ellipse; then the same numbers as JSON.
Peers (``pip install -r bench/requirements.txt``): VQF real-time and offline (C++), ahrs'
Madgwick (gain 0.033, 9D and 6D) and EKF (9D), their outputs turned into body → ENU.

    .venv/bin/python bench/accuracy.py --cv [--models orientation] [--peers vqf_realtime]
        [--cv-keys mag_norm_tolerance,...] [--cv-coverage 90,97]

``--cv``: leave-one-class-out cross-validation (a class: one kind of BROAD motion or
disturbance, see :func:`trial_class`). Every candidate (the shipped values, and each key of
:data:`CV_GRID` at half and twice its value) is scored once on every trial; for each class the
candidate best on the other classes is scored on it; only the candidates whose published 2σ
covers 90-97 % of the tilt errors on the other classes (``--cv-coverage``) compete, so that
accuracy is not bought with an overconfident covariance. Prints, per model and mode, the
shipped defaults' in-sample RMSE and 2σ coverage beside the out-of-fold ones, the peers in the
same run, and the 6D heading drift per minute of movement.
"""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from multiprocessing import Pool
from pathlib import Path
from typing import Any, Mapping

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.tools.bagio import ImuRecording, read_recording  # noqa: E402
from orientation_estimator.eval.broad import (Ours, evaluate, mean_over_trials,  # noqa: E402
                                              ours, score, trial_dirs)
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


# -- leave-one-class-out cross-validation (--cv) ----------------------------------------------

CV_GRID = {
    # Every default that was chosen by looking at BROAD results, each tried at half and twice
    # its shipped value (one at a time, the others at their shipped values).
    'gyro_noise_density': (0.5, 2.0),
    'gyro_scale_noise': (0.5, 2.0),
    'heading_scale_noise': (0.5, 2.0),
    'rest_bias_noise_density': (0.5, 2.0),
    'acc_noise_density': (0.5, 2.0),
    'acc_lowpass_tau': (0.5, 2.0),
    'mag_noise_density': (0.5, 2.0),
    'mag_norm_tolerance': (0.5, 2.0),
    'mag_dip_tolerance': (0.5, 2.0),
    'mag_heading_gate': (0.5, 2.0),
    'mag_gate_timeout': (0.5, 2.0),
    'mag_iron_window': (0.5, 2.0),
    'mag_iron_min_offset': (0.5, 2.0),
    'mag_hard_iron_online': (False,),
    'mag_soft_iron_online': (False,),
}
"""Keys searched by ``--cv`` and the factors applied to their shipped value (switches: the
values tried instead)."""


def trial_class(groups: list[str]) -> str:
    """Return a BROAD trial's class from its sidecar ``groups`` (e.g. ``slow_rotation``).

    Undisturbed trials are classed by speed and motion (``fast_combined``, ...), disturbed
    ones by the disturbance (``tapping``, ``vibration``, ``stationary_magnet``,
    ``attached_magnet``).
    """
    g = set(groups)
    if 'undisturbed' in g:
        speed = 'fast' if 'fast' in g else 'slow'
        motion = next((m for m in ('rotation', 'translation', 'combined') if m in g), 'other')
        return f'{speed}_{motion}'
    return next((x for x in groups if x not in ('all_trials', 'disturbed')), 'disturbed')


def trial_classes(folder: str | Path) -> dict[str, str]:
    """Return ``{trial: class}`` for every trial of a BROAD folder (from the sidecars)."""
    return {p.name: trial_class(json.loads(p.with_suffix('.json').read_text()).get('groups', []))
            for p in trial_dirs(folder)}


def cv_candidates(base: Mapping[str, Any], grid: Mapping[str, tuple[float, ...]]
                  ) -> dict[str, dict[str, Any]]:
    """Return the candidate parameter sets: ``base`` and each grid key scaled alone."""
    out = {'shipped': dict(base)}
    for key, factors in grid.items():
        for f in factors:
            if isinstance(base[key], bool):
                if f != base[key]:
                    out[f'{key}={f}'] = {**base, key: f}
            else:
                out[f'{key}×{f:g}'] = {**base, key: base[key] * f}
    return out


def heading_drift(rec: ImuRecording, q: np.ndarray) -> float:
    """Return the 6D heading drift, deg per minute of movement (|slope| of a line fit).

    The signed heading error (unwrapped) is fitted against the movement time accumulated over
    the movement phases, so that rests do not dilute the drift.
    """
    from orientation_estimator.eval.metrics import error_quaternion
    gt = rec.gt_at_imu()
    m = rec.movement_mask(rec.t_imu) & np.all(np.isfinite(gt), axis=1)
    if m.sum() < 10:
        return float('nan')
    e = error_quaternion(q[m], gt[m])
    ang = np.unwrap(2.0 * np.arctan2(e[:, 3], e[:, 0]))
    dt = np.diff(rec.t_imu, prepend=rec.t_imu[0])
    tm = np.cumsum(np.where(rec.movement_mask(rec.t_imu), dt, 0.0))[m]
    slope = np.polyfit(tm, ang, 1)[0]
    return float(abs(np.degrees(slope)) * 60.0)


def _cv_trial(job: tuple[Path, dict[str, dict[str, Any]], tuple[str, ...], int]
              ) -> tuple[str, dict[str, dict[str, dict[str, float]]]]:
    """Score every candidate (and each peer) on one trial, both modes."""
    path, cands, peers, shift_ns = job
    rec = read_recording(path)
    out: dict[str, dict[str, dict[str, float]]] = {}
    runs = [(name, Ours(v), (True, False)) for name, v in cands.items()]
    runs += [(name, PEERS[name][0], PEERS[name][1]) for name in peers]
    for name, est, modes in runs:
        out[name] = {}
        for use_mag in modes:
            q, cov = est(rec, use_mag)
            m = score(rec, q, cov, use_mag, coverage_shift_ns=shift_ns)
            if not use_mag:
                m['drift_deg_min'] = heading_drift(rec, q)
            out[name]['9D' if use_mag else '6D'] = m
    return path.name, out


def coverage_shortfall(scores: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]],
                       cand: str, trials: list[str], band: tuple[float, float]) -> float:
    """Return how far (share) ``cand``'s mean 2σ coverage on ``trials`` lies outside ``band``.

    The worse of the two modes; 0 when both means lie inside ``band = (low, high)``.
    """
    out = 0.0
    for mode in ('9D', '6D'):
        c = float(np.mean([scores[t][cand][mode]['within_2sigma'] for t in trials]))
        out = max(out, band[0] - c, c - band[1])
    return out


def cross_validate(scores: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]],
                   classes: Mapping[str, str], candidates: list[str],
                   coverage: tuple[float, float] | None = None
                   ) -> tuple[dict[str, str], dict[str, dict[str, float]]]:
    """Leave one class out: pick the candidate best on the others, score it on the one left out.

    ``scores[trial][candidate][mode]['total']``; the selection criterion is the mean over the
    training trials of the 9D and 6D total RMSE (one set of defaults serves both modes). With
    ``coverage = (low, high)`` only the candidates whose mean 2σ coverage of the tilt error
    (``'within_2sigma'``) on the training trials lies in that band in both modes compete (if
    none does, those nearest to it). Returns the candidate chosen per class and
    ``{trial: {mode: total, mode + ' 2σ': coverage}}`` out of fold.
    """
    def crit(cand: str, trials: list[str]) -> float:
        return float(np.mean([0.5 * (scores[t][cand]['9D']['total']
                                     + scores[t][cand]['6D']['total']) for t in trials]))

    chosen, oof = {}, {}
    for cls in sorted(set(classes.values())):
        train = [t for t in scores if classes[t] != cls]
        test = [t for t in scores if classes[t] == cls]
        pool = list(candidates)
        if coverage is not None:
            miss = {c: coverage_shortfall(scores, c, train, coverage) for c in pool}
            pool = [c for c in pool if miss[c] <= min(miss.values())]
        best = min(pool, key=lambda c: crit(c, train))
        chosen[cls] = best
        for t in test:
            oof[t] = {mode: scores[t][best][mode]['total'] for mode in ('9D', '6D')}
            oof[t].update({f'{mode} 2σ': scores[t][best][mode].get('within_2sigma', np.nan)
                           for mode in ('9D', '6D')})
    return chosen, oof


def run_cv(a: argparse.Namespace, values: Mapping[str, Any]) -> int:
    """Print out-of-fold beside in-sample means, per model and per mode, peers alongside."""
    classes = trial_classes(a.broad)
    grid = {k: v for k, v in CV_GRID.items() if not a.cv_keys or k in a.cv_keys.split(',')}
    band = None
    if a.cv_coverage:
        lo, hi = (float(x) / 100.0 for x in a.cv_coverage.split(','))
        band = (lo, hi)
    peers = tuple(p for p in a.peers.split(',') if p)
    try:
        for p in peers:
            PEERS[p][0]
        if 'vqf_realtime' in peers or 'vqf_offline' in peers:
            import vqf  # noqa: F401
    except ImportError as exc:
        print(f'peers unavailable: {exc} (pip install -r bench/requirements.txt)',
              file=sys.stderr)
        peers = ()
    doc: dict[str, Any] = {'classes': classes, 'grid': {k: list(v) for k, v in grid.items()},
                           'coverage_shift_ms': a.cv_coverage_shift}
    shift_ns = int(round(a.cv_coverage_shift * 1e6))
    for mi, model in enumerate([m for m in a.models.split(',') if m]):
        v = {**values, 'model': model}
        if model == 'rigid_body' and not a.rigid_defaults:
            v.update(load_params_file(HANDHELD))
        cands = cv_candidates(v, grid)
        jobs = [(p, cands, peers if mi == 0 else (), shift_ns) for p in trial_dirs(a.broad)]
        with Pool(a.processes) as pool:
            scores = dict(pool.imap_unordered(_cv_trial, jobs))
        if mi == 0:
            peer_scores = {t: {p: s[p] for p in peers} for t, s in scores.items()}
        chosen, oof = cross_validate(scores, classes, list(cands), band)
        trials = sorted(scores)
        pool = list(cands)
        if band is not None:
            miss = {c: coverage_shortfall(scores, c, trials, band) for c in pool}
            pool = [c for c in pool if miss[c] <= min(miss.values())]
        insample_best = min(pool, key=lambda c: np.mean(
            [0.5 * (scores[t][c]['9D']['total'] + scores[t][c]['6D']['total'])
             for t in trials]))
        print(f'\n== {model}: leave-one-class-out over {len(set(classes.values()))} classes, '
              f'{len(cands)} candidates (shipped values and one key changed: {", ".join(grid)})'
              + (f'; competing: mean 2σ coverage on the training classes in '
                 f'{100 * band[0]:g}-{100 * band[1]:g} %' if band else '')
              + (f' (coverage against the truth {a.cv_coverage_shift:g} ms earlier)'
                 if shift_ns else ''))
        print('chosen per left-out class: '
              + ', '.join(f'{c}: {k}' for c, k in chosen.items()))
        print(f'chosen on all trials (in-sample): {insample_best}')
        head = (f'{"trial":40s}{"class":>18s}' + ''.join(
            f'{x:>11s}' for x in ('shipped', 'OOF'))
            + ''.join(f'{p[:10]:>11s}' for p in peers))
        for mode in ('9D', '6D'):
            print(f'\n{model} {mode}: total RMSE (deg), movement phases'
                  + (', one heading offset removed' if mode == '6D' else ''))
            print(head)
            for t in trials:
                row = [scores[t]['shipped'][mode]['total'], oof[t][mode]]
                row += [peer_scores[t][p][mode]['total'] if mode in peer_scores[t][p]
                        else float('nan') for p in peers]
                print(f'{t[:40]:40s}{classes[t]:>18s}' + ''.join(f'{x:11.2f}' for x in row))
            means = [np.mean([scores[t]['shipped'][mode]['total'] for t in trials]),
                     np.mean([oof[t][mode] for t in trials])]
            means += [np.mean([peer_scores[t][p][mode]['total'] for t in trials
                               if mode in peer_scores[t][p]]) if any(
                mode in peer_scores[t][p] for t in trials) else float('nan') for p in peers]
            print(f'{"mean (in-sample shipped, out-of-fold)":58s}'
                  + ''.join(f'{x:11.3f}' for x in means))
            print(f'{"tilt error inside 2σ, % (in-sample shipped, out-of-fold)":58s}'
                  + ''.join(f'{100 * x:11.1f}' for x in (
                      np.mean([scores[t]['shipped'][mode]['within_2sigma'] for t in trials]),
                      np.mean([oof[t][f'{mode} 2σ'] for t in trials]))))
            if mode == '6D':
                dr = [scores[t]['shipped']['6D']['drift_deg_min'] for t in trials]
                dv = [peer_scores[t]['vqf_realtime']['6D']['drift_deg_min'] for t in trials] \
                    if 'vqf_realtime' in peers else None
                print('6D heading drift, deg per minute of movement (shipped'
                      + (' | vqf_realtime)' if dv else ')'))
                for k, t in enumerate(trials):
                    print(f'{t[:40]:40s}{dr[k]:11.2f}' + (f'{dv[k]:11.2f}' if dv else ''))
        doc[model] = {
            'chosen': chosen, 'chosen_in_sample': insample_best,
            'mean': {mode: {'in_sample_shipped': float(np.mean(
                [scores[t]['shipped'][mode]['total'] for t in trials])),
                'out_of_fold': float(np.mean([oof[t][mode] for t in trials])),
                'in_sample_shipped_2sigma': float(np.mean(
                    [scores[t]['shipped'][mode]['within_2sigma'] for t in trials])),
                'out_of_fold_2sigma': float(np.mean([oof[t][f'{mode} 2σ'] for t in trials]))}
                for mode in ('9D', '6D')},
            'per_trial': {t: {'shipped': scores[t]['shipped'], 'out_of_fold': oof[t]}
                          for t in trials}}
    doc['peers'] = {p: {('9D' if m else '6D'): float(np.mean(
        [peer_scores[t][p]['9D' if m else '6D']['total'] for t in peer_scores]))
        for m in PEERS[p][1]} for p in peers}
    doc['peers_per_trial'] = peer_scores
    summary = {m: doc[m]['mean'] for m in doc if isinstance(doc[m], dict) and 'mean' in doc[m]}
    print('\n' + json.dumps({**summary, 'peers': doc['peers']}, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return 0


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
    ap.add_argument('--cv', action='store_true',
                    help='leave-one-class-out cross-validation of the BROAD-chosen defaults')
    ap.add_argument('--cv-keys', default='',
                    help=f'comma-separated subset of the searched keys (default all: '
                         f'{", ".join(CV_GRID)})')
    ap.add_argument('--cv-coverage-shift', type=float, default=0.0, metavar='MS',
                    help='--cv: score the 2σ coverage (not the RMSE) against the truth MS ms '
                    'earlier, for a reference that leads the IMU (bench/gt_timing.py: 2.5 on '
                    'BROAD); default 0, the truth as recorded')
    ap.add_argument('--cv-coverage', default='90,97', metavar='LOW,HIGH',
                    help='--cv: only candidates whose mean 2σ coverage of the tilt error (%%) '
                         'on the training classes lies in LOW-HIGH in 9D and 6D compete (the '
                         'nearest if none does); empty: accuracy alone (default 90,97, the '
                         "issue's target)")
    ap.add_argument('--processes', type=int, default=2)
    a = ap.parse_args()
    if not Path(a.broad).is_dir():
        print(f'no BROAD folder at {a.broad}', file=sys.stderr)
        return 2
    for option, given, known in (('--peers', a.peers, PEERS), ('--models', a.models, MODELS)):
        unknown = [n for n in given.split(',') if n and n not in known]
        if unknown:
            print(f'{option}: unknown {", ".join(unknown)} (known: {", ".join(known)})',
                  file=sys.stderr)
            return 2
    values = load_params_file(a.params_file or shipped_params_file())
    if a.cv:
        return run_cv(a, values)
    results = {}
    for model in [m for m in a.models.split(',') if m]:
        v = {**values, 'model': model}
        if model == 'rigid_body' and not a.rigid_defaults:
            v.update(load_params_file(HANDHELD))
        results[f'oe_{model}'] = evaluate(a.broad, ours(v), processes=a.processes)
    mine = list(results)
    for name in [p for p in a.peers.split(',') if p]:
        try:
            est, modes = PEERS[name]
            results[name] = evaluate(a.broad, est, modes, processes=a.processes)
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
