"""Score estimators on BROAD-style bags (a bag directory and a ``<trial>.json`` sidecar each).

Used by ``bench/accuracy.py``, the regression test and tuning. The estimate of each IMU sample
is compared with the ground truth at the same stamp, over the movement phases (BROAD's metric);
6D results have one heading offset per trial removed.
"""

from __future__ import annotations

from multiprocessing import Pool
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..tools.bagio import ImuRecording, read_recording
from ..core import Status, run_batch
from .groundtruth import GroundTruth, slerp_onto
from .metrics import broad_metrics, inclination_within_2sigma
from ..ros.params import ekf_params

Estimator = Callable[[ImuRecording, bool], tuple[np.ndarray, np.ndarray | None]]
"""``(recording, use_mag) -> (q (N, 4), tilt covariance (N, 2, 2) or None)``."""


def trial_dirs(folder: str | Path) -> list[Path]:
    """Return the bag directories of a BROAD folder (those with a sidecar), sorted."""
    f = Path(folder)
    return sorted(j.with_suffix('') for j in f.glob('*.json') if j.with_suffix('').is_dir())


def relative_times(rec: ImuRecording) -> tuple[np.ndarray, np.ndarray]:
    """Return IMU and magnetometer times in s since the first IMU stamp (exact from ns)."""
    t0 = rec.stamps_ns[0]
    return (rec.stamps_ns - t0) * 1e-9, (rec.mag_stamps_ns - t0) * 1e-9


class Ours:
    """This package's estimator with given parameters (defaults elsewhere); picklable.

    After a call, :attr:`aligned` (N,) tells which samples the node would have published.
    """

    def __init__(self, values: Mapping[str, Any] | None = None) -> None:
        self.values = dict(values or {})
        self.aligned = np.zeros(0, dtype=bool)

    def __call__(self, rec: ImuRecording, use_mag: bool) -> tuple[np.ndarray, np.ndarray]:
        t, tm = relative_times(rec)
        r = run_batch(ekf_params({**self.values, 'use_mag': use_mag}), t, rec.gyr, rec.acc,
                      tm, rec.mag)
        self.aligned = r.status == Status.RUNNING
        return r.q, r.cov[:, :2, :2]


ours = Ours


def score(rec: ImuRecording, q: np.ndarray, cov: np.ndarray | None,
          use_mag: bool, coverage_shift_ns: int = 0) -> dict[str, float]:
    """Return BROAD's RMSEs (deg) and the share of tilt errors inside 2σ (if ``cov``).

    ``coverage_shift_ns``: the 2σ share against the truth that many ns earlier (slerp), for a
    reference that leads the inertial data (``bench/gt_timing.py``); the RMSEs are always
    against the truth as recorded.
    """
    gt = rec.gt_at_imu()
    mask = rec.movement_mask(rec.t_imu)
    m = broad_metrics(q, gt, mask, remove_heading=not use_mag)
    if cov is not None:
        gc = gt if not coverage_shift_ns else slerp_onto(
            GroundTruth(rec.gt_stamps_ns, rec.q_gt), rec.stamps_ns - int(coverage_shift_ns))
        m['within_2sigma'] = inclination_within_2sigma(q, gc, cov, mask)
    return m


def _many(args: tuple[Path, Mapping[str, tuple[Estimator, tuple[bool, ...]]]]
          ) -> tuple[str, dict[str, dict[str, Any]]]:
    path, ests = args
    rec = read_recording(path)                  # once for every estimator
    out: dict[str, dict[str, Any]] = {}
    for name, (est, modes) in ests.items():
        res = out[name] = {}
        for use_mag in modes:
            q, cov = est(rec, use_mag)
            res['9D' if use_mag else '6D'] = score(rec, q, cov, use_mag)
    return path.name, out


def evaluate_many(folder: str | Path,
                  ests: Mapping[str, tuple[Estimator, tuple[bool, ...]]],
                  processes: int = 2, trials: list[Path] | None = None
                  ) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """Return ``{name: {trial: {'9D'|'6D': metrics}}}`` for ``ests`` ``{name: (est, modes)}``.

    Each trial's bag is read once for all of them (reading costs about two thirds of one run of
    the default model on it).
    """
    paths = trials if trials is not None else trial_dirs(folder)
    jobs = [(p, dict(ests)) for p in paths]
    if processes > 1:
        with Pool(processes) as pool:
            res = pool.map(_many, jobs)
    else:
        res = [_many(j) for j in jobs]
    return {name: {trial: out[name] for trial, out in res} for name in ests}


def evaluate(folder: str | Path, est: Estimator, modes: tuple[bool, ...] = (True, False),
             processes: int = 2, trials: list[Path] | None = None
             ) -> dict[str, dict[str, dict[str, float]]]:
    """Return ``{trial: {'9D'|'6D': metrics}}`` for every trial of ``folder``."""
    return evaluate_many(folder, {'': (est, modes)}, processes, trials)['']


def mean_over_trials(results: Mapping[str, Mapping[str, Mapping[str, float]]], mode: str,
                     key: str) -> float:
    """Return the mean over trials of one metric (BROAD's headline number)."""
    return float(np.mean([r[mode][key] for r in results.values() if mode in r]))
