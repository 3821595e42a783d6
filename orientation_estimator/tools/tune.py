"""``tune``: search the tunable parameters for the one set that minimises the mean RMSE.

    tune BROAD_FOLDER [--budget 600] [--mode both] [--holdout] [--output tuned.yaml]

The search is coordinate descent in log space: each tunable in :data:`TUNABLES` is tried
multiplied and divided by a step factor (1.4, then 1.2, then 1.1 once no move helps); a move is
kept when it lowers the objective, the mean over trials of the total RMSE (deg; 9D, 6D, or
their average). It stops when the budget (s) is spent or the smallest step helps no more. With
``--holdout`` the trials are split in two halves (alternating by name): the search sees only
the first, and both the starting and the tuned parameters are then scored on the second.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ..eval.broad import evaluate, mean_over_trials, ours, trial_dirs
from ..ros.params import BY_NAME, check_value, defaults, load_params_file, render_yaml

TUNABLES = ('gyro_noise_density', 'gyro_scale_noise', 'gyro_bias_random_walk',
            'acc_noise_density', 'acc_lowpass_tau', 'mag_noise_density')
STEPS = (1.4, 1.2, 1.1)


def objective(folder: Path, values: dict[str, Any], trials: list[Path], mode: str) -> float:
    """Return the mean total RMSE (deg) over ``trials`` for ``mode`` ('9D', '6D', 'both')."""
    modes = {'9D': (True,), '6D': (False,), 'both': (True, False)}[mode]
    res = evaluate(folder, ours(values), modes=modes, trials=trials)
    vals = [mean_over_trials(res, m, 'total') for m in (('9D', '6D') if mode == 'both'
                                                        else (mode,))]
    return sum(vals) / len(vals)


def search(folder: Path, start: dict[str, Any], trials: list[Path], mode: str, budget: float,
           progress: bool = True, log=print) -> tuple[dict[str, Any], float, float]:
    """Return ``(best values, best objective, starting objective)``."""
    t_end = time.monotonic() + budget
    best = dict(start)
    f0 = f_best = objective(folder, best, trials, mode)
    log(f'start: {f_best:.4f}°')
    evals = 1
    for step in STEPS:
        improved = True
        while improved and time.monotonic() < t_end:
            improved = False
            for name in TUNABLES:
                for fac in (step, 1.0 / step):
                    if time.monotonic() >= t_end:
                        break
                    cand = dict(best)
                    v = best[name] * fac if best[name] > 0 else 1e-4
                    spec = BY_NAME[name]
                    cand[name] = min(max(v, spec.low), spec.high)
                    check_value(name, cand[name])
                    f = objective(folder, cand, trials, mode)
                    evals += 1
                    if progress and sys.stderr.isatty():
                        left = max(t_end - time.monotonic(), 0)
                        sys.stderr.write(f'\r{evals} evaluations, best {f_best:.4f}°, '
                                         f'{left:.0f} s left   ')
                        sys.stderr.flush()
                    if f < f_best - 1e-4:
                        best, f_best, improved = cand, f, True
                        log(f'{name} = {cand[name]:.4g}: {f:.4f}°')
                        break
    if progress and sys.stderr.isatty():
        sys.stderr.write('\n')
    return best, f_best, f0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tune``; exit code 0 on success, 2 on unusable input."""
    ap = argparse.ArgumentParser(prog='tune', description=__doc__.splitlines()[0])
    ap.add_argument('folder', help='folder of BROAD-style bags (bag dir + <trial>.json)')
    ap.add_argument('--params-file', help='starting parameters (default: the shipped ones)')
    ap.add_argument('--budget', type=float, default=600.0, help='seconds (default 600)')
    ap.add_argument('--mode', choices=('9D', '6D', 'both'), default='both')
    ap.add_argument('--holdout', action='store_true',
                    help='tune on half of the trials, score on the other half')
    ap.add_argument('--output', default='tuned.yaml')
    ap.add_argument('--no-progress', action='store_true')
    a = ap.parse_args(argv)
    folder = Path(a.folder)
    trials = trial_dirs(folder)
    if len(trials) < (2 if a.holdout else 1):
        print(f'tune: no BROAD-style trials (bag directory + sidecar) in {folder}',
              file=sys.stderr)
        return 2
    start = {**defaults(), **(load_params_file(a.params_file) if a.params_file else {})}
    train, test = (trials[0::2], trials[1::2]) if a.holdout else (trials, [])
    print(f'tuning {len(TUNABLES)} parameters on {len(train)} trials ({a.mode}), budget '
          f'{a.budget:.0f} s')
    best, f_best, f0 = search(folder, start, train, a.mode, a.budget, not a.no_progress)
    print(f'on the tuning trials: {f0:.4f}° → {f_best:.4f}° ({f_best - f0:+.4f}°)')
    changed = {k: best[k] for k in TUNABLES if not math.isclose(best[k], start[k])}
    print(f'changed: {changed or "nothing"}')
    if test:
        g0 = objective(folder, start, test, a.mode)
        g1 = objective(folder, best, test, a.mode)
        print(f'on the {len(test)} held-out trials: starting parameters {g0:.4f}°, tuned '
              f'{g1:.4f}° ({g1 - g0:+.4f}°)')
    text = render_yaml(best)
    Path(a.output).write_text(f'# Written by tune from {folder} ({a.mode}, {len(train)} '
                              f'trials): {f0:.4f}° → {f_best:.4f}°\n' + text)
    print(f'wrote {a.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
