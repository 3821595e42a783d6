"""Cost per IMU sample of the per-sample APIs, and replay speed, beside VQF and ahrs.

    .venv/bin/python bench/cost.py [--bag BAG] [--samples N] [--json out.json]

Each estimator is driven one sample at a time from Python on the same data (the first N
samples of the bag; default the bundled sample): this estimator's ``update_imu`` +
``update_mag`` for each model (``rigid_body`` with ``config/rigid_body_handheld.yaml``), VQF's
``update`` (C++ core), ahrs' ``Madgwick.updateMARG``/``updateIMU`` and ``EKF.update``. The
best of three runs is reported in µs per sample. For this estimator's models the cost is also
split into the samples taken at rest (where ``orientation_rate`` and ``rigid_body`` add their
stand-still pseudo-measurements) and the moving ones, timed call by call (the timer's own cost
subtracted), with the share of rest samples in the window: the first 10000 samples of a BROAD
trial are mostly the rest before the movement. Then ``replay`` runs over the whole bag (bag
read, filter, bag write) and its speed is reported as a multiple of real time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.tools.bagio import read_recording  # noqa: E402
from orientation_estimator.eval.broad import relative_times  # noqa: E402
from orientation_estimator.core import MODELS, make_filter  # noqa: E402
from orientation_estimator.tools.demo import SAMPLE  # noqa: E402
from orientation_estimator.ros.params import (ekf_params, load_params_file,  # noqa: E402
                                              shipped_params_file)
from orientation_estimator.tools.replay import replay_bag  # noqa: E402


HANDHELD = Path(__file__).resolve().parents[1] / 'config' / 'rigid_body_handheld.yaml'


def model_values(model: str, handheld: bool = True) -> dict:
    """Return the shipped parameters for ``model`` (``rigid_body``: hand-held preset on top)."""
    values = {**load_params_file(shipped_params_file()), 'model': model}
    if model == 'rigid_body' and handheld:
        values.update(load_params_file(HANDHELD))
    return values


def best_of(fn, runs: int = 3) -> float:
    best = float('inf')
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def ours(t, gyr, acc, mag, use_mag, values):
    def run():
        f = make_filter(ekf_params({**values, 'use_mag': use_mag}))
        up_imu, up_mag = f.update_imu, f.update_mag
        if use_mag:
            for k in range(len(t)):
                up_imu(t[k], gyr[k], acc[k])
                up_mag(t[k], mag[k])
        else:
            for k in range(len(t)):
                up_imu(t[k], gyr[k], acc[k])
    return run


def split(t, gyr, acc, mag, use_mag, values, runs: int = 3):
    """Return µs per sample at rest and moving (best of ``runs``), and the share at rest."""
    pc = time.perf_counter
    t0 = pc()
    for _ in range(len(t)):
        a = pc()
        pc() - a
    timer = (pc() - t0) / len(t)              # the loop and two timer calls, per sample
    best_rest = best_moving = float('inf')
    for _ in range(runs):
        f = make_filter(ekf_params({**values, 'use_mag': use_mag}))
        up_imu, up_mag, s = f.update_imu, f.update_mag, f.state
        sums, counts = [0.0, 0.0], [0, 0]
        for k in range(len(t)):
            rest = int(s.at_rest)
            a = pc()
            up_imu(t[k], gyr[k], acc[k])
            if use_mag:
                up_mag(t[k], mag[k])
            sums[rest] += pc() - a
            counts[rest] += 1
        best_moving = min(best_moving, sums[0] / max(counts[0], 1) - timer)
        best_rest = min(best_rest, sums[1] / max(counts[1], 1) - timer)
    return best_rest * 1e6, best_moving * 1e6, counts[1] / len(t)


def vqf(dt, gyr, acc, mag, use_mag):
    from vqf import VQF

    def run():
        v = VQF(dt)
        if use_mag:
            for k in range(len(gyr)):
                v.update(gyr[k], acc[k], mag[k])
        else:
            for k in range(len(gyr)):
                v.update(gyr[k], acc[k])
    return run


def ahrs_run(dt, gyr, acc, mag, use_mag, kind):
    import ahrs.filters

    def run():
        q = np.array([1.0, 0.0, 0.0, 0.0])
        if kind == 'madgwick':
            f = ahrs.filters.Madgwick(Dt=dt, gain=0.033)
            for k in range(len(gyr)):
                q = f.updateMARG(q, gyr[k], acc[k], mag[k]) if use_mag else f.updateIMU(
                    q, gyr[k], acc[k])
        else:
            # Built on two samples so that it sets itself up for 9D; then one sample at a time.
            f = ahrs.filters.EKF(gyr=gyr[:2], acc=-acc[:2], mag=mag[:2], Dt=dt, frame='NED')
            for k in range(len(gyr)):
                q = f.update(q, gyr[k], -acc[k], mag[k] if use_mag else None)
    return run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bag', default=str(SAMPLE))
    ap.add_argument('--samples', type=int, default=10000, help='0: the whole bag')
    ap.add_argument('--json', help='also write the JSON here')
    a = ap.parse_args()
    rec = read_recording(a.bag)
    n = min(a.samples or len(rec.t_imu), len(rec.t_imu))
    t, _ = relative_times(rec)
    t = t[:n].tolist()
    dt = float(np.median(np.diff(rec.t_imu)))
    gyr_l, acc_l, mag_l = (x[:n].tolist() for x in (rec.gyr, rec.acc, rec.mag))
    gyr_a, acc_a = (np.ascontiguousarray(x[:n]) for x in (rec.gyr, rec.acc))
    mag_ut = np.ascontiguousarray(rec.mag[:n] * 1e6)
    values = load_params_file(shipped_params_file())
    per_model = {m: model_values(m) for m in MODELS}
    rows, splits = {}, {}
    for use_mag in (True, False):
        mode = '9D' if use_mag else '6D'
        for m in MODELS:
            rows[f'orientation_estimator {m} {mode}'] = best_of(
                ours(t, gyr_l, acc_l, mag_l, use_mag, per_model[m])) / n * 1e6
            splits[f'orientation_estimator {m} {mode}'] = split(
                t, gyr_l, acc_l, mag_l, use_mag, per_model[m])
        for name, fn in (('vqf (C++)', lambda: vqf(dt, gyr_a, acc_a, mag_ut, use_mag)),
                         ('ahrs Madgwick', lambda: ahrs_run(dt, gyr_a, acc_a, mag_ut, use_mag,
                                                            'madgwick')),
                         ('ahrs EKF', lambda: ahrs_run(dt, gyr_a, acc_a, rec.mag[:n] * 1e9,
                                                       use_mag, 'ekf'))):
            if name == 'ahrs EKF' and not use_mag:
                continue                      # its per-sample update is set up for 9D
            try:
                runs = 1 if name == 'ahrs EKF' else 3
                rows[f'{name} {mode}'] = best_of(fn(), runs) / n * 1e6
            except ImportError as exc:
                print(f'skipping {name}: {exc}', file=sys.stderr)
    print(f'cost per IMU sample, per-sample API from Python, {n} samples of {a.bag}')
    for k, v in rows.items():
        print(f'  {k:45s} {v:8.2f} µs')
    share = next(iter(splits.values()))[2]
    print(f'this estimator, timed call by call: at rest ({share:.0%} of the samples) / moving')
    for k, (rest, moving, _) in splits.items():
        print(f'  {k:45s} {rest:8.2f} / {moving:.2f} µs')
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = replay_bag(a.bag, values, output=Path(d) / 'out')
        wall = time.perf_counter() - t0
    speed = res.bag_duration_s / wall
    print(f'replay (read + filter + write MCAP) of {res.imu_in} IMU and {res.mag_in} '
          f'magnetometer messages, {res.bag_duration_s:.1f} s of data: {wall:.2f} s, '
          f'{speed:.0f}x real time')
    doc = {'us_per_sample': rows,
           'us_per_sample_rest_moving': {k: v[:2] for k, v in splits.items()},
           'rest_share': share,
           'replay': {'wall_s': wall, 'data_s': res.bag_duration_s,
                      'speed_vs_real_time': speed, 'imu_messages': res.imu_in}}
    print(json.dumps(doc, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
