"""``tune``: search the tunable parameters with Optuna for the set with the lowest RMSE.

    tune BAG_OR_FOLDER... [--validation BAG...] [--storage URL] [--study NAME] [--trials 100]
        [--jobs K] [--model orientation] [--mode both] [--params NAME ...] [--output tuned.yaml]
        [--params-file YAML ...] [--ground-truth TOPIC] [--align auto] [--plot PREFIX]

A study lives in an Optuna storage (default the SQLite file ``tune.db`` here; a path ending in
``.journal`` is a journal file; any URL Optuna accepts, e.g. PostgreSQL): started twice with the
same storage and study name, ``tune`` works on one study, on one machine or several. The
search space is :data:`~orientation_estimator.ros.params.SEARCH_SPACE` (every tunable the model
reads; magnetometer settings only with 9D), or ``--params``; the other parameters and the
topics come from the params files. The objective is the mean over the
training bags of the total RMSE (deg; 9D, 6D or their mean), scored as
:mod:`orientation_estimator.eval.groundtruth` does; after each bag the running mean is reported
so that clearly worse trials are pruned. Bags are held out for validation (every other one, or
``--validation``); both scores are reported, never the training score alone. The best set is
written as a params file of the searched parameters only, to be loaded after the params files
it was tuned on (and after a calibration).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .bagio import BagError, ImuRecording, find_sidecar, read_recording
from .playback import absolute_topic
from .tune_checks import (check_sampler, check_stored_study, check_writable, in_search_range,
                          split_bags, unread_reason)
from .tune_output import plot_study, quiet_optuna, tuned_yaml
from .tune_start import (ERROR, enqueue_start, failed_start_note, immediate_transactions,
                         requeue_callback, trial_counts)
from ..eval import groundtruth
from ..eval.broad import Ours
from ..ros.params import (MODELS, SEARCH_SPACE, ParameterError, defaults, load_params_files,
                          validate)

DEFAULT_STORAGE = 'sqlite:///tune.db'
NOT_ALIGNED = 180.0
"""The error (deg) of a bag where nothing was scored: the filter never aligned."""
MODES = {'9D': (True,), '6D': (False,), 'both': (True, False)}
IDENTITY_WORDS = {'train': 'training bags', 'params': 'searched parameters (--params)',
                  'gt_topic': 'ground-truth topic', 'align': 'alignment (--align)',
                  'imu_topic': 'imu_topic', 'mag_topic': 'mag_topic'}
"""How a refused worker's message names the keys of :meth:`Setup.identity`."""


@dataclass
class Setup:
    """What defines a study's objective (kept in the study; workers must agree)."""

    train: list[str]
    validation: list[str]
    model: str
    mode: str
    params: list[str]
    start: dict[str, Any]
    gt_topic: str
    align: str
    imu_topic: str = '/imu/data_raw'
    mag_topic: str = '/imu/mag'
    extra: dict[str, Any] = field(default_factory=dict)
    params_files: list[str] = field(default_factory=list)
    """The ``--params-file`` files the start came from (none: the shipped defaults)."""
    files_model: str = ''
    """The model those files select (the written file sets ``model`` if ``--model`` differs)."""

    def identity(self) -> dict[str, Any]:
        """Return the settings two workers on one study must share (JSON values).

        Besides the bags, model, mode, searched names, topics and alignment, the starting
        value of every parameter that is not searched: it is part of the objective, so two
        workers with different params files must not share a study.
        """
        fixed = {k: v for k, v in sorted(self.start.items()) if k not in self.params}
        return json.loads(json.dumps(
            {'train': self.train, 'model': self.model, 'mode': self.mode,
             'params': sorted(self.params), 'gt_topic': self.gt_topic, 'align': self.align,
             'imu_topic': self.imu_topic, 'mag_topic': self.mag_topic, 'start': fixed}))


def search_names(model: str, mode: str, only: Sequence[str] | None = None) -> list[str]:
    """Return the tunables searched for ``model`` and ``mode`` (``only``: a checked subset)."""
    names = [n for n, r in SEARCH_SPACE.items()
             if model in r.models and not (r.needs_mag and mode == '6D')]
    if only:
        bad = [n for n in only if n not in SEARCH_SPACE]
        if bad:
            raise ParameterError(f'not in the search space: {", ".join(bad)} (searchable: '
                                 f'{", ".join(SEARCH_SPACE)})')
        unread = [why for n in only if (why := unread_reason(n, model, mode))]
        if unread:
            raise ParameterError('--params names parameters the search would not change (every '
                                 'trial would score the same): ' + '; '.join(unread))
        names = list(only)
    return names


def suggest(trial, names: Sequence[str]) -> dict[str, Any]:
    """Return the trial's values of ``names``, drawn from :data:`SEARCH_SPACE`."""
    out: dict[str, Any] = {}
    for n in names:
        r = SEARCH_SPACE[n]
        if r.choices is not None:
            out[n] = trial.suggest_categorical(n, list(r.choices))
        else:
            out[n] = trial.suggest_float(n, r.low, r.high, log=r.log)
    return out


class Data:
    """The bags of a study, read once per process, and the objective on them."""

    def __init__(self, setup: Setup, prune: bool = True) -> None:
        self.setup = setup
        self.prune = prune
        self.cache: dict[str, ImuRecording] = {}

    def recording(self, path: str) -> ImuRecording:
        """Return the recording of one bag (read on first use)."""
        rec = self.cache.get(path)
        if rec is None:
            s = self.setup
            rec = read_recording(path, s.imu_topic, s.mag_topic, s.gt_topic, require_gt=True)
            if len(rec.gt_stamps_ns) == 0:
                raise BagError(f'{path}: no ground-truth messages on {s.gt_topic}')
            self.cache[path] = rec
        return rec

    def bag_error(self, path: str, values: dict[str, Any]) -> float:
        """Return the total RMSE (deg) of one bag, averaged over the study's modes."""
        rec = self.recording(path)
        est = Ours(values)
        errs = []
        for use_mag in MODES[self.setup.mode]:
            q, _ = est(rec, use_mag)
            mask = rec.movement_mask(rec.t_imu) & est.aligned
            gt = groundtruth.GroundTruth(rec.gt_stamps_ns, rec.q_gt)
            align = groundtruth.effective_align(self.setup.align, use_mag,
                                                find_sidecar(rec.path) is not None)
            m = groundtruth.score(rec.stamps_ns, q, gt, mask, use_mag, align)
            # Nothing scored (the filter never aligned): the worst error there is.
            errs.append(m['total'] if math.isfinite(m['total']) else NOT_ALIGNED)
        return float(np.mean(errs))

    def mean_error(self, bags: Sequence[str], values: dict[str, Any], trial=None) -> float:
        """Return the mean over ``bags``; report each running mean to ``trial`` for pruning."""
        import optuna

        errs = []
        for k, b in enumerate(bags):
            errs.append(self.bag_error(b, values))
            if trial is not None and self.prune and errs[-1] >= NOT_ALIGNED:
                raise optuna.TrialPruned(f'the filter never aligned on {Path(b).name}')
            if trial is not None and self.prune:
                trial.report(float(np.mean(errs)), k)
                if trial.should_prune():
                    raise optuna.TrialPruned(f'pruned after {k + 1} of {len(bags)} bags')
        return float(np.mean(errs))

    def objective(self, trial) -> float:
        """Return the mean training error of the trial's parameters."""
        import optuna

        trial.set_user_attr('worker', f'{socket.gethostname()}:{os.getpid()}')
        values = {**self.setup.start, **suggest(trial, self.setup.params)}
        try:
            validate(values)
        except ParameterError as exc:
            raise optuna.TrialPruned(f'invalid parameters: {exc}') from exc
        try:
            return self.mean_error(self.setup.train, values, trial)
        except BagError as exc:              # the same on every run (see tune_start)
            trial.set_user_attr(ERROR, str(exc))
            raise


def open_storage(url: str):
    """Return an Optuna storage for ``url`` (a ``.journal`` path, or any RDB URL)."""
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    if '://' not in url:
        if url.endswith('.journal'):
            return JournalStorage(JournalFileBackend(url))
        raise ParameterError(f'storage {url!r}: expected a URL (sqlite:///FILE.db, '
                             'postgresql://...) or a FILE.journal path')
    from sqlalchemy.exc import SQLAlchemyError

    kw = {'connect_args': {'timeout': 120}} if url.startswith('sqlite') else {}
    for attempt in range(10):
        try:
            storage = optuna.storages.RDBStorage(url, engine_kwargs=kw)
            if url.startswith('sqlite'):
                immediate_transactions(storage.engine)   # one claim per waiting trial
            return storage
        except SQLAlchemyError:
            # Two workers creating one new database race on its schema: the loser retries.
            if attempt == 9:
                raise
            time.sleep(0.1 * (attempt + 1))


def make_sampler(name: str, seed: int | None):
    """Return the Optuna sampler ``tpe``, ``random`` or ``cmaes`` (needs the cmaes package)."""
    import optuna

    if name == 'tpe':
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=8)
    if name == 'random':
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)


def load_study(storage_url: str, name: str, setup: Setup, sampler: str, seed: int | None,
               prune: bool):
    """Create or open the study; refuse one whose objective is not ``setup``'s."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)
              if prune else optuna.pruners.NopPruner())
    from sqlalchemy.exc import SQLAlchemyError

    storage = open_storage(storage_url)
    for attempt in range(10):
        try:
            study = optuna.create_study(storage=storage, study_name=name,
                                        direction='minimize', load_if_exists=True,
                                        sampler=make_sampler(sampler, seed), pruner=pruner)
            break
        except SQLAlchemyError:
            # Two workers creating one new study race on its rows: the loser retries.
            if attempt == 9 or '://' not in storage_url:
                raise
            time.sleep(0.1 * (attempt + 1))
    mine = setup.identity()
    theirs = study.user_attrs.get('setup')
    if theirs is None:
        study.set_user_attr('setup', mine)
    elif theirs != mine:
        diff = sorted(k for k in mine if theirs.get(k) != mine[k])
        if 'start' in diff:
            old = theirs.get('start') or {}
            names = sorted(k for k in set(old) | set(mine['start'])
                           if old.get(k) != mine['start'].get(k))
            diff[diff.index('start')] = 'starting values of ' + ', '.join(names)
        diff = [IDENTITY_WORDS.get(k, k) for k in diff]
        raise ParameterError(f'study {name!r} in {storage_url} was started with other '
                             f'{", ".join(diff)}; use another --study (or the same settings)')
    return study


def _worker(job: tuple[str, str, Setup, str, int | None, bool, int, float | None]) -> int:
    storage, name, setup, sampler, seed, prune, n_trials, timeout = job
    quiet_optuna()
    try:
        study = load_study(storage, name, setup, sampler, seed, prune)
        requeue = requeue_callback(open_storage(storage), name)
        study.optimize(Data(setup, prune).objective, n_trials=n_trials, timeout=timeout,
                       catch=(BagError,), callbacks=[requeue])
    except KeyboardInterrupt:                # Ctrl-C: the parent says so, once
        return 0
    return n_trials


def run_study(storage: str, name: str, setup: Setup, trials: int, jobs: int = 1,
              sampler: str = 'tpe', seed: int | None = None, prune: bool = True,
              timeout: float | None = None, progress=None):
    """Add ``trials`` trials to the study with ``jobs`` processes; return the study.

    ``progress(study, trial)`` is called after each trial with one process only (``jobs`` 1):
    worker processes do not report back.
    """
    from multiprocessing import active_children, get_context

    import optuna

    study = load_study(storage, name, setup, sampler, seed, prune)
    requeue = requeue_callback(open_storage(storage), name)    # a dead worker's trials
    requeue(study, None)
    # The start is tried first, once (again only after a Ctrl-C; see tune_start). A start
    # outside the search range (velocity_time_constant 0 = off) is left to the sampler: Optuna
    # would warn, and a log-scaled sampler cannot take 0.
    enqueue_start(open_storage(storage), name, {n: setup.start[n] for n in setup.params
                                                if in_search_range(n, setup.start[n])})
    jobs = max(1, min(jobs, trials))
    share = [trials // jobs + (k < trials % jobs) for k in range(jobs)]
    work = [(storage, name, setup, sampler, None if seed is None else seed + k, prune, n,
             timeout) for k, n in enumerate(share)]
    if jobs == 1:
        cb = [requeue] + ([progress] if progress is not None else [])
        data = Data(setup, prune)
        quiet_optuna()
        study.optimize(data.objective, n_trials=trials, timeout=timeout, callbacks=cb,
                       catch=(BagError,))
    else:
        with get_context('spawn').Pool(jobs) as pool:
            done = pool.map_async(_worker, work)
            try:
                done.get()
            except KeyboardInterrupt:
                # Ctrl-C reaches the workers too: give them a moment to mark their trials
                # failed; the trials of those the pool then kills are marked here.
                workers = {f'{socket.gethostname()}:{p.pid}' for p in active_children()}
                done.wait(5.0)
                pool.terminate()
                pool.join()
                fail_running(storage, name, workers)
                raise
    study = optuna.load_study(study_name=name, storage=open_storage(storage))
    note = failed_start_note(study.trials, name)
    if note:
        print(f'tune: note: {note}', file=sys.stderr)
    return study


def fail_running(storage: str, name: str, workers: set[str]) -> None:
    """Mark failed the trials of study ``name`` that ``workers`` (host:pid) left RUNNING."""
    from optuna.trial import TrialState

    st = open_storage(storage)
    for t in st.get_all_trials(st.get_study_id_from_name(name), states=(TrialState.RUNNING,)):
        if t.user_attrs.get('worker') in workers:
            st.set_trial_state_values(t._trial_id, TrialState.FAIL)


def _names(bags: Sequence[str]) -> str:
    return ', '.join(Path(b).name for b in bags)


def report(study, setup: Setup, storage: str, output: Path, data: Data | None = None
           ) -> dict[str, float]:
    """Score the best set and the start on both bag sets, write the params file, print both."""
    import optuna

    data = data or Data(setup)
    if not any(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials):
        raise ParameterError(
            f'study {study.study_name!r} in {storage} has no complete trial to report '
            f'({trial_counts(study.trials)}): run more --trials')
    best = study.best_trial
    tuned = {**setup.start, **best.params}
    figs = {
        'train_start': data.mean_error(setup.train, setup.start),
        'train_tuned': float(best.value),
        'validation_start': data.mean_error(setup.validation, setup.start),
        'validation_tuned': data.mean_error(setup.validation, tuned),
    }
    what = {'9D': 'total RMSE in 9D', '6D': 'total RMSE in 6D (heading offset removed)',
            'both': 'mean of the 9D and 6D total RMSE'}[setup.mode]
    lines = [f'Written by tune: study {study.study_name!r} in {storage}, model {setup.model}, '
             f'mode {setup.mode};',
             f'{trial_counts(study.trials)}; best #{best.number}.',
             f'Objective: mean over bags of the {what}, deg',
             f'(alignment {setup.align}, ground truth {setup.gt_topic}).',
             f'training bags ({len(setup.train)}): {_names(setup.train)}',
             f'validation bags ({len(setup.validation)}): {_names(setup.validation)}',
             f'training:   start {figs["train_start"]:.4f}, tuned {figs["train_tuned"]:.4f}',
             f'validation: start {figs["validation_start"]:.4f}, tuned '
             f'{figs["validation_tuned"]:.4f} (held out)',
             'tuned: ' + ', '.join(f'{k} = {tuned[k]:.6g} (was {setup.start[k]:.6g})'
                                   if not isinstance(tuned[k], bool) else f'{k} = {tuned[k]}'
                                   for k in best.params)]
    output.write_text(tuned_yaml(setup, tuned, lines))
    for ln in lines[1:]:
        print(ln)
    return figs


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tune``; exit code 0 on success, 2 on unusable input."""
    ap = argparse.ArgumentParser(prog='tune', description=__doc__.splitlines()[0])
    ap.add_argument('bags', nargs='+', help='bags or folders of bags with a ground truth')
    ap.add_argument('--validation', nargs='+', metavar='BAG',
                    help='held-out bags (default: every other one of BAGS, sorted by name)')
    ap.add_argument('--storage', default=DEFAULT_STORAGE,
                    help=f'Optuna storage URL or FILE.journal (default {DEFAULT_STORAGE})')
    ap.add_argument('--study', default=None, help='study name (default: MODEL-MODE)')
    ap.add_argument('--trials', type=int, default=100, help='trials this run adds')
    ap.add_argument('--jobs', type=int, default=1,
                    help='worker processes (more than 1: no per-trial progress lines)')
    ap.add_argument('--timeout', type=float, default=None, help='s per worker')
    ap.add_argument('--model', choices=MODELS, default=None,
                    help='estimator model (default: that of --params-file, else orientation)')
    ap.add_argument('--mode', choices=tuple(MODES), default='both')
    ap.add_argument('--params', nargs='+', metavar='NAME', help='search only these tunables')
    ap.add_argument('--params-file', action='append', default=None,
                    help='starting parameters (repeatable, later files win; default: the '
                    'shipped ones)')
    ap.add_argument('--ground-truth', default=None, metavar='TOPIC',
                    help='ground-truth topic (QuaternionStamped, PoseStamped, Odometry, Imu; '
                    'default: the ground_truth_topic parameter)')
    ap.add_argument('--align', choices=groundtruth.ALIGNMENTS, default='auto',
                    help='world alignment (default: rotation in 9D, heading in 6D)')
    ap.add_argument('--sampler', choices=('tpe', 'random', 'cmaes'), default='tpe')
    ap.add_argument('--seed', type=int, default=None)
    ap.add_argument('--no-prune', action='store_true',
                    help=f'do not prune trials (a bag where the filter never aligns then '
                    f'counts {NOT_ALIGNED:.0f} deg)')
    ap.add_argument('--output', default='tuned.yaml', help='params file of the best set')
    ap.add_argument('--plot', metavar='PREFIX',
                    help='write PREFIX_history.png and PREFIX_importances.png')
    ap.add_argument('--no-progress', action='store_true')
    a = ap.parse_args(argv)
    if a.trials < 0 or a.jobs < 1:
        ap.error('--trials must be >= 0 and --jobs >= 1')
    try:
        return _run(a)
    except (BagError, ParameterError) as exc:
        print(f'tune: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        name = a.study or '(MODEL-MODE, as --study is not given)'
        print(f'tune: interrupted; the trials finished so far stay in study {name} in '
              f'{a.storage}: the same command with --trials 0 reports from it (scores its best '
              'set and writes --output)', file=sys.stderr)
        return 130


def _run(a: argparse.Namespace) -> int:
    """Run ``tune`` with the parsed arguments ``a`` (see :func:`main`)."""
    check_sampler(a.sampler)
    check_writable('--output', Path(a.output))
    if a.plot:
        check_writable('--plot', Path(f'{a.plot}_history.png'))
    start = {**defaults(), **(load_params_files(a.params_file) if a.params_file else {})}
    files_model = start['model']
    model = a.model or files_model
    start['model'] = model
    if a.mode != 'both':
        start['use_mag'] = a.mode == '9D'
    train, val, held = split_bags(a.bags, a.validation)
    if not train or not val:
        print('tune: needs held-out bags to report a validation score: pass two or more '
              'bags (every other one is held out) or --validation BAG...', file=sys.stderr)
        return 2
    setup = Setup(train=train, validation=val, model=model, mode=a.mode,
                  params=search_names(model, a.mode, a.params), start=start,
                  gt_topic=absolute_topic(a.ground_truth or start['ground_truth_topic']),
                  align=a.align, imu_topic=absolute_topic(start['imu_topic']),
                  mag_topic=absolute_topic(start['mag_topic']),
                  params_files=list(a.params_file or []), files_model=files_model)
    name = a.study = a.study or f'{model}-{a.mode}'       # for main's Ctrl-C message
    if a.trials == 0:
        check_stored_study(a.storage, name, open_storage)
    data = Data(setup)
    for b in train + val:
        data.recording(b)                                # clear errors before the study
    print(f'tuning {len(setup.params)} parameters of {model} ({a.mode}) on {len(train)} '
          f'bags, {len(val)} held out; study {name!r} in {a.storage}')
    if held:
        print(f'held out, not trained on (named in BAGS and --validation): {_names(held)}')
    for n in setup.params:
        if not in_search_range(n, start[n]):
            r = SEARCH_SPACE[n]
            print(f'tune: note: the start {n} = {start[n]:g} is outside the search range '
                  f'[{r.low:g}, {r.high:g}]: the sampler draws it in the first trial too (the '
                  'start is still scored and reported)', file=sys.stderr)
    t0 = time.monotonic()

    def progress(study, trial) -> None:
        if a.no_progress:
            return
        try:
            best = f'{study.best_value:.4f}°'
        except ValueError:
            best = '-'
        val_s = (f'{trial.value:.4f}°' if trial.state.name == 'COMPLETE'
                 else trial.state.name.lower())
        sys.stderr.write(f'trial {trial.number}: {val_s}; best {best}; '
                         f'{time.monotonic() - t0:.0f} s\n')

    study = run_study(a.storage, name, setup, a.trials, a.jobs, a.sampler, a.seed,
                      not a.no_prune, a.timeout, progress)
    report(study, setup, a.storage, Path(a.output), data)
    print(f'wrote {a.output}')
    if a.plot:
        for p in plot_study(study, a.plot):
            print(f'wrote {p}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
