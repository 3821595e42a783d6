"""Record (``--write``) or check the estimator's outputs bit for bit.

The outputs of :func:`orientation_estimator.core.run_batch` (every model, 9D and 6D) on three
BROAD trials, on the bundled sample and on simulated data (with a few non-default parameter sets,
a ``gyro_matrix`` among them, and a gap), and the bytes the
:class:`~orientation_estimator.ros.pipeline.Pipeline` publishes
(``imu/data`` and ``odometry/imu``, ENU and NED, every model) on the sample, each as the sha256
of the raw array bytes plus a few values for a readable diff. ``test_recorded_outputs.py``
compares them with ``test/data/recorded_outputs.json``; refactors must keep them identical.

    python test/record_outputs.py --write     # record (only before a deliberate change)
    python test/record_outputs.py             # compare and print what differs
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from functools import lru_cache, partial
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RECORD = HERE / 'data' / 'recorded_outputs.json'
BROAD = Path(os.environ.get('BROAD_DIR', REPO.parent / 'shared' / 'broad'))
SAMPLE = REPO / 'data' / 'broad_sample'
BROAD_TRIALS = ('01_undisturbed_slow_rotation_A', '24_disturbed_tapping_A',
                '32_disturbed_attached_magnet_1cm')
BROAD_SAMPLES = 20000
"""IMU samples from the start of each BROAD trial (keeps the check to seconds)."""
MODELS = ('orientation', 'orientation_rate', 'rigid_body')
CHECKPOINT_EVERY = 2000
"""Published messages between two decoded checkpoints of a pipeline entry."""
SIM_VARIANTS: dict[str, dict[str, Any]] = {
    'default': {},
    'gated': {'acc_gate_chi2': 6.0, 'mag_disturbance_hold': 0.5, 'acc_lowpass_tau': 0.0,
              'mag_heading_gate': 0.0},
    'calibrated': {'acc_offset': (0.01, -0.02, 0.03),
                   'acc_matrix': (1.01, 0.001, 0.0, 0.0, 0.99, 0.002, 0.0, 0.0, 1.0),
                   'mag_hard_iron': (1e-6, -2e-6, 0.5e-6), 'mag_hard_iron_online': True,
                   'gyro_bias_init': (0.005, 0.0, -0.005)},
    'no_rest_updates': {'rest_updates': False, 'mag_reference_norm': 5e-5,
                        'mag_reference_dip': 0.9},
    # calibrate's gyroscope correction: a 0.3 % scale and a small misalignment (~0.1-0.2 deg)
    'gyro_matrix': {'gyro_matrix': (1.003, -0.002, 0.001, 0.0025, 1.003, -0.0015,
                                    -0.001, 0.0015, 1.003)},
}


PLATFORM_KEY = '_platform'


def platform() -> str:
    """Return what decides the last bits of the outputs: CPU model, machine, numpy, BLAS.

    OpenBLAS picks its kernels by CPU, so another CPU rounds differently (an AMD EPYC gave
    1e-15 differences on 48 of 67 cases recorded elsewhere).
    """
    import platform as pf
    cpu = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        cpu = pf.processor()
    return f'{cpu} | {pf.machine()} | numpy {np.__version__}'


def same_within_rounding(now: Any, recorded: Any) -> bool:
    """Return whether two entries agree but for rounding: digests aside, numbers to 1e-9.

    For a platform other than the record's, where bit identity cannot hold; counters, flags
    and strings must still be equal.
    """
    if isinstance(now, dict) and isinstance(recorded, dict):
        return now.keys() == recorded.keys() and all(
            k.endswith('sha256') or same_within_rounding(now[k], recorded[k]) for k in now)
    if isinstance(now, list) and isinstance(recorded, list):
        return len(now) == len(recorded) and all(
            same_within_rounding(a, b) for a, b in zip(now, recorded))
    if isinstance(now, float) and isinstance(recorded, float):
        return bool(np.isclose(now, recorded, rtol=1e-9, atol=1e-12, equal_nan=True))
    if isinstance(now, str) and isinstance(recorded, str) and now != recorded:
        try:
            return same_within_rounding(float(now), float(recorded))
        except ValueError:
            return False
    return now == recorded


def digest(*arrays: Any) -> str:
    """Return the sha256 of the arrays' raw bytes (dtype and shape included)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f'{a.dtype.str}{a.shape}'.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def batch_entry(r: Any) -> dict[str, Any]:
    """Digest one ``BatchResult`` with a few readable values."""
    return {
        'sha256': digest(r.q, r.cov, r.bias, r.omega, r.status, r.at_rest, r.acc_rejected,
                         r.mag_rejected, r.used, np.array(r.counters, dtype=np.int64)),
        'q_last': [float(v) for v in r.q[-1]],
        'cov_diag_last': [float(v) for v in np.diag(r.cov[-1])],
        'bias_last': [float(v) for v in r.bias[-1]],
        'counters': [int(c) for c in r.counters],
    }


@lru_cache(maxsize=None)
def _broad_inputs(name: str) -> tuple:
    from orientation_estimator.tools.bagio import read_recording
    rec = read_recording(BROAD / name)
    n = min(BROAD_SAMPLES, len(rec.stamps_ns))
    ns = rec.stamps_ns[:n]
    t0 = ns[0]
    keep = rec.mag_stamps_ns < (ns[-1] + 1)
    return ((ns - t0) * 1e-9, rec.gyr[:n], rec.acc[:n], (rec.mag_stamps_ns[keep] - t0) * 1e-9,
            rec.mag[keep])


@lru_cache(maxsize=None)
def _sample_inputs() -> tuple:
    from orientation_estimator.tools.bagio import read_recording
    rec = read_recording(SAMPLE)
    t0 = rec.stamps_ns[0]
    return ((rec.stamps_ns - t0) * 1e-9, rec.gyr, rec.acc, (rec.mag_stamps_ns - t0) * 1e-9,
            rec.mag)


@lru_cache(maxsize=None)
def _sim_inputs(gap: bool = False) -> tuple:
    from orientation_estimator.tools.sim import SimConfig, simulate
    rec = simulate(SimConfig(duration=40.0, seed=7, translation=0.3))
    t = rec.t
    keep = np.ones(len(t), dtype=bool)
    if gap:
        keep &= ~((t > 21.0) & (t < 22.0))           # longer than max_dt: a re-alignment
    return t[keep], rec.gyr[keep], rec.acc[keep], t, rec.mag


def batch_cases(with_broad: bool) -> Iterator[tuple[str, Callable[[], dict[str, Any]]]]:
    """Yield ``(key, compute)`` for every recorded ``run_batch`` output."""
    from orientation_estimator.core import EkfParams, run_batch

    def case(inputs: Callable[[], tuple], model: str, use_mag: bool, extra: dict[str, Any]
             ) -> Callable[[], dict[str, Any]]:
        def compute() -> dict[str, Any]:
            p = EkfParams.from_dict({'model': model, 'use_mag': use_mag, **extra})
            return batch_entry(run_batch(p, *inputs()))
        return compute

    sources: list[tuple[str, Callable[[], tuple], dict[str, dict[str, Any]]]] = []
    if with_broad:
        sources += [(f'broad/{name}', partial(_broad_inputs, name), {'default': {}})
                    for name in BROAD_TRIALS]
    sources.append(('sample', _sample_inputs, {'default': {}}))
    sources.append(('sim', _sim_inputs, SIM_VARIANTS))
    sources.append(('sim_gap', partial(_sim_inputs, True), {'default': {}}))
    for src, inputs, variants in sources:
        for vname, extra in variants.items():
            for model in MODELS:
                for use_mag in (True, False):
                    key = f'batch/{src}/{vname}/{model}/{"9D" if use_mag else "6D"}'
                    yield key, case(inputs, model, use_mag, extra)


def pipeline_entry(model: str, world_frame: str) -> dict[str, Any]:
    """Run the Pipeline over the sample's messages; digest every published byte."""
    from orientation_estimator.ros.cdr import decode_imu_orientation, decode_orientation
    from orientation_estimator.ros.pipeline import Pipeline
    from orientation_estimator.tools.bagio import open_bag
    pipe = Pipeline({'model': model, 'world_frame': world_frame})
    h_imu, h_odom = hashlib.sha256(), hashlib.sha256()
    n = 0
    last: tuple[bytes, bytes] | None = None
    # Decoded values every CHECKPOINT_EVERY messages: what a platform other than the record's,
    # where the digests cannot match, still compares (to 1e-9; review24: the digests alone left
    # the pipeline entries checking only counts there, and an NED output left in ENU passed).
    checkpoints: list[list[float]] = []

    def checkpoint(out: tuple[bytes, bytes]) -> None:
        _, q, cov = decode_imu_orientation(out[0])
        _, q_odom = decode_orientation(out[1], 'nav_msgs/msg/Odometry')
        checkpoints.append([float(v) for v in (*q, cov[0], cov[4], cov[8], *q_odom)])
    reader = open_bag(SAMPLE)
    try:
        for conn, _, raw in reader.messages():
            if conn.topic == '/imu/data_raw':
                out = pipe.on_imu(bytes(raw))
                if out is not None:
                    h_imu.update(out[0])
                    h_odom.update(out[1])
                    if n % CHECKPOINT_EVERY == 0:
                        checkpoint(out)
                    n += 1
                    last = out
            elif conn.topic == '/imu/mag':
                pipe.on_mag(bytes(raw))
    finally:
        reader.close()
    summary = pipe.summary()
    if last is not None:
        checkpoint(last)
    return {'imu_sha256': h_imu.hexdigest(), 'odometry_sha256': h_odom.hexdigest(),
            'checkpoints': checkpoints,
            'messages': n, 'last_imu_sha256': hashlib.sha256(last[0]).hexdigest() if last else '',
            'summary': {k: (repr(v) if isinstance(v, float) else v)
                        for k, v in sorted(summary.items())}}


def pipeline_cases() -> Iterator[tuple[str, Callable[[], dict[str, Any]]]]:
    """Yield ``(key, compute)`` for every recorded Pipeline output."""
    for model in MODELS:
        for frame in ('enu', 'ned'):
            yield f'pipeline/sample/{model}/{frame}', (
                lambda m=model, f=frame: pipeline_entry(m, f))


def all_cases(with_broad: bool) -> Iterator[tuple[str, Callable[[], dict[str, Any]]]]:
    """Yield every recorded case."""
    yield from batch_cases(with_broad)
    yield from pipeline_cases()


def broad_available() -> bool:
    """Whether the three BROAD trials are where the tests look for them."""
    return all((BROAD / name).is_dir() for name in BROAD_TRIALS)


def main(argv: list[str] | None = None) -> int:
    """Write or compare the record; return 0 when everything is identical."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--write', action='store_true', help='record instead of comparing')
    args = ap.parse_args(argv)
    with_broad = broad_available()
    if args.write and not with_broad:
        print(f'BROAD trials not found under {BROAD}: not recording', file=sys.stderr)
        return 2
    out = {key: compute() for key, compute in all_cases(with_broad)}
    if args.write:
        out[PLATFORM_KEY] = platform()
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        RECORD.write_text(json.dumps(out, indent=1, sort_keys=True) + '\n')
        print(f'recorded {len(out)} outputs in {RECORD}')
        return 0
    rec = json.loads(RECORD.read_text())
    exact = rec.get(PLATFORM_KEY) == platform()
    bad = [k for k in out if out[k] != rec.get(k)
           and (exact or not same_within_rounding(out[k], rec.get(k)))]
    if not exact:
        print(f'recorded on {rec.get(PLATFORM_KEY)!r}, this is {platform()!r}: '
              'compared to 1e-9, not bit for bit')
    for k in bad:
        print(f'DIFFERS {k}:\n  recorded {rec.get(k)}\n  now      {out[k]}')
    print(f'{len(out) - len(bad)} of {len(out)} outputs identical'
          + ('' if with_broad else ' (BROAD absent: not checked)'))
    return 1 if bad else 0


if __name__ == '__main__':
    sys.path.insert(0, str(REPO))
    sys.exit(main())
