"""The trials of a ``tune`` study: the start tried once, a dead worker's trial run again once.

The start (the parameters of the params files) is enqueued as a study's first trial and is
tried again only when its trial was interrupted (Ctrl-C). Tried means: complete, pruned (the
pruner's verdict, the same on the same data), waiting or running, or failed by an error the
objective caught (:data:`ERROR`; the same on every run). Two processes that both found no start
both enqueue it (Optuna's ``skip_if_exists`` has the same race); each then fails the waiting
start trials after the first (:data:`DUPLICATE`), claiming each one as Optuna claims a waiting
trial, so that only one process can. A duplicate that a process already runs is run twice.

Optuna claims a waiting trial by reading its state and then writing RUNNING. On SQLite the read
takes no lock, so two processes reading at once both claimed it (both ran the start; the later
one then stopped on "Trial#0 has already finished"): :func:`immediate_transactions` makes each
transaction take SQLite's write lock first.

A worker killed outright (``kill -9``, the OOM killer) leaves its trial RUNNING for good, and a
running start counts as tried: it was never run again. :func:`requeue_dead` fails each RUNNING
trial whose worker (``host:pid``) is this host's and no longer alive, and queues it again once
with the same parameters (:data:`RETRY_OF`); a retry left by a dead worker is not queued again.
A worker on another host cannot be checked: its trial stays RUNNING.
"""

from __future__ import annotations

import os
import socket
import sys
from typing import Any, Sequence

START = 'start'
"""User attribute of a start trial."""
ERROR = 'error'
"""User attribute of a trial the objective failed with a caught error (its message)."""
DUPLICATE = 'duplicate_of'
"""User attribute of a start trial failed as a duplicate (the number of the one kept)."""
DEAD = 'dead_worker'
"""User attribute of a trial failed because its worker died (that worker, ``host:pid``)."""
RETRY_OF = 'retry_of'
"""User attribute of a trial queued for one whose worker died (that trial's number)."""


def immediate_transactions(engine) -> None:
    """Begin every transaction of an SQLite ``engine`` with ``BEGIN IMMEDIATE`` (the write lock).

    SQLAlchemy's recipe for pysqlite: the driver's own transaction handling off, SQLAlchemy's
    begin emitting the statement. The pooled connections, made without it, are closed.
    """
    from sqlalchemy import event

    def no_driver_begin(dbapi_connection, _record) -> None:
        dbapi_connection.isolation_level = None

    def begin_immediate(connection) -> None:
        connection.exec_driver_sql('BEGIN IMMEDIATE')

    event.listen(engine, 'connect', no_driver_begin)
    event.listen(engine, 'begin', begin_immediate)
    engine.dispose()


def _tried(trial) -> bool:
    from optuna.trial import TrialState as S

    # A dead worker's start is queued again once (that copy counts), its retry is not.
    return (trial.state in (S.COMPLETE, S.WAITING, S.RUNNING, S.PRUNED)
            or (trial.state == S.FAIL and (ERROR in trial.user_attrs or (
                DEAD in trial.user_attrs and RETRY_OF in trial.user_attrs))))


def enqueue_start(storage, name: str, params: dict[str, Any]) -> bool:
    """Enqueue the start ``params`` in study ``name`` unless tried; return whether enqueued.

    ``storage`` is an Optuna storage. After enqueuing, the duplicates of the start are failed
    (:func:`drop_duplicate_starts`).
    """
    from optuna.trial import TrialState, create_trial

    study_id = storage.get_study_id_from_name(name)
    if any(t.user_attrs.get(START) and _tried(t) for t in storage.get_all_trials(study_id)):
        return False
    trial = create_trial(state=TrialState.WAITING, system_attrs={'fixed_params': params},
                         user_attrs={START: True})
    storage.create_new_trial(study_id, template_trial=trial)  # as Study.enqueue_trial does
    drop_duplicate_starts(storage, name)
    return True


def drop_duplicate_starts(storage, name: str) -> list[int]:
    """Fail the waiting start trials after the first tried one; return their numbers."""
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState

    trials = storage.get_all_trials(storage.get_study_id_from_name(name))
    starts = sorted((t for t in trials if t.user_attrs.get(START) and _tried(t)),
                    key=lambda t: t.number)
    dropped = []
    for t in starts[1:]:
        if t.state != TrialState.WAITING:
            continue                       # already run by some process: it counts
        try:
            # Claimed as Optuna claims a waiting trial: only one process succeeds.
            if not storage.set_trial_state_values(t._trial_id, TrialState.RUNNING):
                continue
        except UpdateFinishedTrialError:
            continue
        try:
            storage.set_trial_user_attr(t._trial_id, DUPLICATE, starts[0].number)
            storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        except UpdateFinishedTrialError:     # (a storage that let another claim it too)
            continue
        dropped.append(t.number)
    return dropped


def failed_start_note(trials, name: str) -> str | None:
    """Return what to say of a start that failed with a caught error (else None)."""
    from optuna.trial import TrialState

    for t in trials:
        if t.user_attrs.get(START) and t.state == TrialState.FAIL and ERROR in t.user_attrs:
            return (f'the start (trial #{t.number}) failed: {t.user_attrs[ERROR]}; it is not '
                    f'tried again in study {name!r} (another --study tries it)')
    return None


def _alive(pid: int) -> bool:
    """Return whether process ``pid`` of this host runs (a zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:                  # another user's process
        return True
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rpartition(')')[2].split()[0] != 'Z'
    except (OSError, IndexError):
        return True


def dead_worker(trial) -> str | None:
    """Return the worker (``host:pid``) of ``trial`` if it is a process of this host now gone."""
    worker = str(trial.user_attrs.get('worker', ''))
    host, _, pid = worker.rpartition(':')
    if host != socket.gethostname() or not pid.isdigit() or _alive(int(pid)):
        return None
    return worker


def requeue_dead(storage, name: str) -> list[str]:
    """Fail the RUNNING trials of dead workers of this host, each queued again once.

    ``storage`` is an Optuna storage. Returns one message per trial failed. Two processes
    doing this at once: the one whose FAIL is written queues the copy.
    """
    from optuna.exceptions import UpdateFinishedTrialError
    from optuna.trial import TrialState, create_trial

    study_id = storage.get_study_id_from_name(name)
    notes = []
    for t in storage.get_all_trials(study_id, states=(TrialState.RUNNING,)):
        worker = dead_worker(t)
        if worker is None:
            continue
        try:
            storage.set_trial_user_attr(t._trial_id, DEAD, worker)
            if not storage.set_trial_state_values(t._trial_id, TrialState.FAIL):
                continue
        except UpdateFinishedTrialError:     # another process failed it first
            continue
        what = f'trial #{t.number}{" (the start)" if t.user_attrs.get(START) else ""}'
        if RETRY_OF in t.user_attrs:
            notes.append(f'{what}, a retry of #{t.user_attrs[RETRY_OF]}, was left running by a '
                         f'dead worker ({worker}) too: failed, not queued again')
            continue
        attrs = {RETRY_OF: t.number, **({START: True} if t.user_attrs.get(START) else {})}
        params = {**t.system_attrs.get('fixed_params', {}), **t.params}
        copy = create_trial(state=TrialState.WAITING, system_attrs={'fixed_params': params},
                            user_attrs=attrs)
        number = storage.get_trial_number_from_id(
            storage.create_new_trial(study_id, template_trial=copy))
        notes.append(f'{what} was left running by a dead worker ({worker}): failed, and queued '
                     f'again as trial #{number} (once)')
    return notes


def requeue_callback(storage, name: str):
    """Return an Optuna callback that runs :func:`requeue_dead` and prints its messages."""
    def callback(_study, _trial) -> None:
        for note in requeue_dead(storage, name):
            print(f'tune: note: {note}', file=sys.stderr)
    return callback


def trial_counts(trials: Sequence[Any]) -> str:
    """Return how many ``trials`` there are, by outcome: a duplicate start is no failure."""
    from optuna.trial import TrialState as S

    kinds = {'complete': 0, 'pruned': 0, 'failed': 0, 'duplicate start': 0,
             'left by a dead worker': 0, 'running or waiting': 0}
    for t in trials:
        if t.state == S.COMPLETE:
            kinds['complete'] += 1
        elif t.state == S.PRUNED:
            kinds['pruned'] += 1
        elif t.state != S.FAIL:
            kinds['running or waiting'] += 1
        elif DUPLICATE in t.user_attrs:
            kinds['duplicate start'] += 1
        elif DEAD in t.user_attrs:
            kinds['left by a dead worker'] += 1
        else:
            kinds['failed'] += 1
    shown = [f'{n} {k}' for k, n in kinds.items() if n or k in ('complete', 'pruned')]
    return f'{len(trials)} trials: {", ".join(shown)}'
