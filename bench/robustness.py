"""Robustness: every disturbance class of the simulator, several seeds, every model beside VQF.

    .venv/bin/python bench/robustness.py [--seeds 3] [--seconds 60] [--classes a,b]
        [--models orientation,orientation_rate,rigid_body] [--params-file F] [--json out.json]

Each class is a :class:`~orientation_estimator.tools.sim.SimConfig` (the same recordings that
``simulate`` writes with the matching options) run with several seeds; each recording is
scored for this package's models (shipped parameters; ``rigid_body`` with the hand-held preset)
and for VQF (real-time, library defaults) on the same samples. Printed per class: total RMSE
(deg, movement phases) in 9D and 6D (one heading offset removed), mean over seeds, and for this
package the share of tilt errors inside the published 2σ ellipse (the target: 90-97 %).
"""

from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.core import MODELS, run_batch  # noqa: E402
from orientation_estimator.eval.metrics import (broad_metrics,  # noqa: E402
                                                inclination_within_2sigma)
from orientation_estimator.ros.params import (ekf_params, load_params_file,  # noqa: E402
                                              shipped_params_file)
from orientation_estimator.tools.sim import SimConfig, random_dipoles, simulate  # noqa: E402

from cost import HANDHELD  # noqa: E402


def classes(seed: int) -> dict[str, dict]:
    """Return the disturbance classes: ``{name: SimConfig keywords}`` for one seed."""
    hard = (8e-6, -5e-6, 4e-6)                 # T, a small magnet a few cm away
    soft = (1.04, 0.02, 0.0, 0.02, 0.97, 0.01, 0.0, 0.01, 1.01)
    soft_large = (1.15, 0.05, 0.0, 0.05, 0.90, 0.03, 0.0, 0.03, 1.02)
    # Hand-held motion at about BROAD's intensity (its gyro and ground truth, 17 trials, RMS
    # in motion): the sensor sits off the wrist, so rotation accelerates it (ω̇ × r +
    # ω × (ω × r)). Slow: |ω| 2.0 rad/s, linear acceleration 1.4 m/s² (BROAD's slow rotations:
    # 1.2-2.2 rad/s, 0.9-1.2 m/s²; its slow translations 1.4-2.7 m/s²); fast: 7.9 rad/s,
    # 9.0 m/s² (its fast rotations 7.5-8.6 rad/s, 3.0-4.6 m/s²; fast combined 7.1, 10.9).
    # The gyroscope has no scale errors here (those are gyro_errors').
    return {
        'clean': {},
        'gyro_errors': dict(gyro_scale=(0.01, -0.008, 0.012), gyro_bias_walk=1e-4),
        'iron_appears': dict(hard_iron=hard, soft_iron=soft, iron_start=25.0),
        'iron_throughout': dict(hard_iron=hard, soft_iron=soft),
        # An uncalibrated magnetometer: the same magnet with a soft iron of ±15 % (a sensor in
        # a steel-rich housing, never ellipsoid-fitted).
        'iron_uncalibrated': dict(hard_iron=hard, soft_iron=soft_large),
        'dipole_near_path': dict(translation=0.6, dipoles=((0.4, 0.2, 0.0, 0.0, 0.0, 2.0),)),
        'disturbed_throughout': dict(translation=0.6, dipoles=random_dipoles(seed)),
        'field_spikes': dict(mag_spike_rate=0.2, mag_spike_duration=0.5,
                             mag_spike_amplitude=20e-6),
        'taps': dict(tap_rate=0.5, tap_amplitude=40.0),
        'vibration': dict(vibration_amplitude=4.0, vibration_gyro_amplitude=0.3,
                          vibration_burst=5.0),
        'mag_delay': dict(mag_delay=0.02),      # a magnetometer 20 ms behind its stamps
        # The pauses are slow turns about the vertical (1°/s: a turntable, a robot turning in
        # place), which the stand-still detector's gyro threshold (2°/s) takes for rests.
        'slow_turns': dict(rest_turn_rate=0.0175),
        'hand_held': dict(lever_arm=(0.15, 0.05, 0.10), max_rate=3.0),
        'hand_held_fast': dict(lever_arm=(0.10, 0.03, 0.06), max_rate=12.0),
        # Other sampling rates (the noise per sample as at 200 Hz): a 40 Hz IMU moved fast by
        # hand through a field disturbed throughout (like a second data set the defaults never
        # saw: another IMU at 40 Hz in a lab whose field norm varies by up to 15 µT), the same
        # in a clean field, and a 1 kHz IMU moved by hand.
        'imu_40hz_disturbed': dict(rate=40.0, lever_arm=(0.10, 0.03, 0.06), max_rate=8.0,
                                   translation=0.6, dipoles=random_dipoles(seed)),
        'imu_40hz_fast': dict(rate=40.0, lever_arm=(0.10, 0.03, 0.06), max_rate=8.0),
        'imu_1khz': dict(rate=1000.0, lever_arm=(0.15, 0.05, 0.10), max_rate=3.0),
    }


def _vqf(rec, use_mag: bool) -> np.ndarray:
    from vqf import VQF
    v = VQF(1.0 / rec.config.rate)
    r = v.updateBatch(np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc),
                      np.ascontiguousarray(rec.mag * 1e6) if use_mag else None)
    return r['quat9D'] if use_mag else r['quat6D']


def _job(job: tuple) -> tuple[str, int, dict]:
    name, seed, kw, seconds, models, values, with_vqf = job
    cfg = SimConfig(duration=seconds, seed=seed, **kw)
    rec = simulate(cfg)
    moving = ~rec.at_rest
    out: dict[str, dict] = {}
    for model in models:
        v = {**values, 'model': model}
        if model == 'rigid_body':
            v.update(load_params_file(HANDHELD))
        out[model] = {}
        for use_mag in (True, False):
            r = run_batch(ekf_params({**v, 'use_mag': use_mag}), rec.t, rec.gyr, rec.acc,
                          rec.t, rec.mag)
            m = broad_metrics(r.q, rec.q_true, moving, remove_heading=not use_mag)
            m['within_2sigma'] = inclination_within_2sigma(r.q, rec.q_true, r.cov[:, :2, :2],
                                                           moving)
            out[model]['9D' if use_mag else '6D'] = m
    if with_vqf:
        out['vqf_realtime'] = {('9D' if u else '6D'): broad_metrics(
            _vqf(rec, u), rec.q_true, moving, remove_heading=not u) for u in (True, False)}
    out['mag_disturbed_share'] = float(np.mean(rec.mag_disturbed))
    return name, seed, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--classes', default='', help='comma-separated subset (default: all)')
    ap.add_argument('--models', default=','.join(MODELS))
    ap.add_argument('--params-file', default=None, help='default: the shipped YAML')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help='override a parameter (a YAML scalar: 0.5, true, ...)')
    ap.add_argument('--processes', type=int, default=2)
    ap.add_argument('--json', help='also write the JSON here')
    a = ap.parse_args()
    values = load_params_file(a.params_file or shipped_params_file())
    values.update({k: yaml.safe_load(v) for k, v in (x.split(':=', 1) for x in a.param)})
    models = [m for m in a.models.split(',') if m]
    try:
        import vqf  # noqa: F401
        with_vqf = True
    except ImportError:
        print('VQF not installed (pip install -r bench/requirements.txt): ours only',
              file=sys.stderr)
        with_vqf = False
    wanted = [c for c in a.classes.split(',') if c]
    for option, given, known in (('--classes', wanted, list(classes(0))),
                                 ('--models', models, MODELS)):
        unknown = [n for n in given if n not in known]
        if unknown:
            print(f'{option}: unknown {", ".join(unknown)} (known: {", ".join(known)})',
                  file=sys.stderr)
            return 2
    names = [c for c in classes(0) if not wanted or c in wanted]
    jobs = [(n, s, classes(s)[n], a.seconds, models, values, with_vqf)
            for n in names for s in range(1, a.seeds + 1)]
    with Pool(a.processes) as pool:
        res = pool.map(_job, jobs)
    table: dict[str, dict] = {}
    for name, seed, out in res:
        table.setdefault(name, {})[seed] = out
    ests = models + (['vqf_realtime'] if with_vqf else [])
    summary: dict[str, dict] = {}
    print(f'{a.seeds} seeds × {a.seconds:.0f} s per class; total RMSE (deg) over the movement, '
          f'mean over seeds; 2σ: share of tilt errors inside the published 2σ ellipse')
    head = f'{"class":22s}{"mode":>5s}' + ''.join(f'{e[:16]:>17s}' for e in ests)
    for mode in ('9D', '6D'):
        print('\n' + head)
        for name in names:
            runs = table[name].values()
            row = {e: float(np.mean([r[e][mode]['total'] for r in runs])) for e in ests}
            cover = {e: float(np.mean([r[e][mode]['within_2sigma'] for r in runs]))
                     for e in models}
            summary.setdefault(name, {})[mode] = {'total': row, 'within_2sigma': cover}
            print(f'{name:22s}{mode:>5s}' + ''.join(f'{row[e]:17.2f}' for e in ests))
            print(f'{"  2σ coverage %":27s}' + ''.join(f'{100 * cover[e]:17.1f}' for e in models))
    for name in names:
        summary[name]['mag_disturbed_share'] = float(np.mean(
            [r['mag_disturbed_share'] for r in table[name].values()]))
    print('\n' + json.dumps(summary, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps({'summary': summary, 'runs': {
            n: {str(s): o for s, o in v.items()} for n, v in table.items()}}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
