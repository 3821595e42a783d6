"""What ``tune`` writes: the params file of the tuned set, Optuna's plots and its log."""

from __future__ import annotations

import logging
import sys
from typing import TYPE_CHECKING, Any, Sequence

from ..ros.params import SEARCH_SPACE, params_file_text, yaml_value

if TYPE_CHECKING:
    from .tune import Setup


def tuned_yaml(setup: Setup, tuned: dict[str, Any], lines: Sequence[str]) -> str:
    """Return the params file of the searched parameters' ``tuned`` values, ``lines`` on top.

    Only what was searched is written (a tuned value equal to the start too), so that the file
    loaded after the params files it was tuned on changes nothing else (a calibration, topics).
    """
    keys = list(setup.params)
    base = ('the params files ' + ', '.join(setup.params_files) if setup.params_files
            else 'the shipped defaults (no --params-file)')
    if setup.model != (setup.files_model or setup.model):
        keys.insert(0, 'model')                      # --model chose another one: it belongs
    mode = {'9D': '9D (use_mag true)', '6D': '6D (use_mag false)',
            'both': 'both 9D and 6D'}[setup.mode]
    head = list(lines) + [
        f'Only the {len(setup.params)} searched parameters are here'
        f'{" (and model)" if "model" in keys else ""}, tuned for the model {setup.model}',
        f'in {mode} on top of {base}.',
        'Load this file after those and after any calibration (later files win), e.g. '
        'replay --params-file', 'THOSE --params-file THIS: loaded first, they would override '
        'the tuned values.']
    entries = []
    for k in keys:
        if k in SEARCH_SPACE:
            r = SEARCH_SPACE[k]
            rng = (' | '.join(map(yaml_value, r.choices)) if r.choices is not None else
                   f'[{r.low:g}, {r.high:g}]{" log" if r.log else ""}')
            note = f'start {yaml_value(setup.start[k])}, searched {rng}'
        else:
            note = f'tuned with --model {setup.model}; {base} give {setup.files_model}'
        entries.append((k, tuned[k], note))
    return params_file_text(head, entries)


def plot_study(study, prefix: str) -> list[str]:
    """Write Optuna's optimisation history and parameter importances as PNGs; return paths."""
    import warnings

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import optuna.visualization.matplotlib as ovm
    from optuna.exceptions import ExperimentalWarning

    warnings.filterwarnings('ignore', category=ExperimentalWarning)
    out = []
    for what, fn in (('history', ovm.plot_optimization_history),
                     ('importances', ovm.plot_param_importances)):
        try:
            ax = fn(study)
        except (ValueError, RuntimeError) as exc:
            print(f'tune: no {what} plot: {exc}', file=sys.stderr)
            continue
        fig = ax.figure
        if what == 'history':
            ax.set_yscale('log')
            ax.set_ylabel('objective (deg, log scale)')
        fig.set_size_inches(7, 4)
        fig.tight_layout()
        path = f'{prefix}_{what}.png'
        fig.savefig(path, dpi=80)
        plt.close(fig)
        out.append(path)
    return out


class _QuietInterrupt(logging.Filter):
    """Drop Optuna's traceback of a trial that Ctrl-C stopped (``tune`` says so in one line)."""

    skip_next = False

    def filter(self, record: logging.LogRecord) -> bool:     # noqa: A003 - logging's name
        if record.exc_info and record.exc_info[0] is KeyboardInterrupt:
            self.skip_next = True                            # and its "failed with value" line
            return False
        if self.skip_next and 'failed with value' in record.getMessage():
            self.skip_next = False
            return False
        return True


QUIET_INTERRUPT = _QuietInterrupt()


def quiet_optuna() -> None:
    """Log Optuna's warnings only, without a traceback for a trial stopped by Ctrl-C."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.getLogger('optuna.study._optimize').addFilter(QUIET_INTERRUPT)
