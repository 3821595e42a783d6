"""The checks ``tune`` makes before its first trial: bags, output paths, sampler, stored study.

Each raises :class:`~orientation_estimator.ros.params.ParameterError` with the message that
``tune`` prints (exit code 2), so that nothing fails after the trials have run.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any, Callable, Sequence

from .replay import expand_bags
from ..ros.params import SEARCH_SPACE, ParameterError


def _unique(bags: Sequence[str], what: str) -> dict[Path, str]:
    """Return ``bags`` keyed by their resolved path; refuse one bag named twice."""
    seen: dict[Path, str] = {}
    for b in bags:
        key = Path(b).resolve()
        if key in seen:
            raise ParameterError(f'bag {b} is listed twice in {what} (as {seen[key]} and {b}): '
                                 'each bag counts once')
        seen[key] = b
    return seen


def split_bags(bags: Sequence[str], validation: Sequence[str] | None
               ) -> tuple[list[str], list[str], list[str]]:
    """Return the training bags, the validation bags and the bags of ``bags`` held out.

    Folders are expanded, ``bags`` sorted by name. Without ``validation`` every other bag is
    held out. Bags are compared by their resolved path (``a/../s3`` is ``s3``): a bag named
    twice is refused, and a ``validation`` bag also in ``bags`` is held out, never trained on
    (the third list names those).
    """
    names = sorted((str(b) for b in expand_bags(bags)), key=lambda b: (Path(b).name, b))
    _unique(names, 'BAGS')
    if not validation:
        return names[0::2], names[1::2], []
    val = [str(b) for b in expand_bags(validation)]
    held = _unique(val, '--validation')
    train = [b for b in names if Path(b).resolve() not in held]
    return train, val, [b for b in names if Path(b).resolve() in held]


def check_writable(option: str, path: Path) -> None:
    """Refuse an output ``path`` whose folder is missing or not writable."""
    folder = path.parent
    if not folder.is_dir():
        raise ParameterError(f'{option} {path}: no folder {folder} (create it first)')
    if not os.access(folder, os.W_OK):
        raise ParameterError(f'{option} {path}: folder {folder} is not writable')


def check_sampler(name: str) -> None:
    """Refuse a sampler whose package is missing (Optuna would fail at the second trial)."""
    if name == 'cmaes' and importlib.util.find_spec('cmaes') is None:
        raise ParameterError('--sampler cmaes needs the cmaes package: pip install cmaes '
                             '(or use --sampler tpe or random)')


def check_stored_study(url: str, name: str, open_storage: Callable[[str], Any]) -> None:
    """Refuse ``--trials 0`` (report only) when ``url`` holds no study ``name``.

    ``open_storage(url)`` returns the Optuna storage (not called for a missing file).
    """
    import optuna

    if '://' not in url and not url.endswith('.journal'):
        open_storage(url)                            # its message: not a storage
    file = url[len('sqlite:///'):] if url.startswith('sqlite:///') else (
        url if '://' not in url else None)
    if file is not None and not Path(file).exists():
        names: list[str] = []
    else:
        names = optuna.study.get_all_study_names(storage=open_storage(url))
    if name not in names:
        raise ParameterError(f'--trials 0 reports from a stored study, but {url} holds no study '
                             f'{name!r}' + (f' (it holds {", ".join(names)})' if names else '')
                             + ': run some trials first (--trials N)')


def unread_reason(name: str, model: str, mode: str) -> str | None:
    """Return why ``model`` in ``mode`` never reads the tunable ``name`` (None: it does)."""
    r = SEARCH_SPACE[name]
    if model not in r.models:
        return f'{name} is read by the model {" and ".join(r.models)} only, not by {model}'
    if r.needs_mag and mode == '6D':
        return f'{name} is a magnetometer setting, which --mode 6D never reads (use 9D or both)'
    return None


def in_search_range(name: str, value: Any) -> bool:
    """Return whether ``value`` lies in the search range of ``name`` (the first trial's test)."""
    r = SEARCH_SPACE[name]
    if r.choices is not None:
        return value in r.choices
    return r.low <= value <= r.high
