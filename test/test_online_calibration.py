"""The online magnetometer corrections told to the user as parameters that work from the start."""

import re

import numpy as np
import pytest

from bagtools import imu_raw, mag_raw
from orientation_estimator.core import EkfParams, make_filter, run_batch
from orientation_estimator.core.iron import (apply_calibration, calibration_notice,
                                             compose_calibration)
from orientation_estimator.eval.metrics import error_angles
from orientation_estimator.ros.batch import IMU, MAG, run_chunk
from orientation_estimator.ros.diagnostics import OK, WARN, Diagnostics
from orientation_estimator.ros.pipeline import Pipeline
from orientation_estimator.tools.sim import SimConfig, simulate

T0 = 1_700_000_000_000_000_000
HARD = (8e-6, -5e-6, 4e-6)                       # bench/robustness.py's iron_uncalibrated
SOFT = (1.15, 0.05, 0.0, 0.05, 0.90, 0.03, 0.0, 0.03, 1.02)


@pytest.fixture(scope='module')
def uncalibrated():
    """Return 90 s of an uncalibrated magnetometer (200 Hz) and its message stream."""
    rec = simulate(SimConfig(duration=90.0, seed=1, hard_iron=HARD, soft_iron=SOFT))
    stream = []
    for k, t in enumerate(rec.t):
        ns = T0 + int(round(t * 1e9))
        stream.append((IMU, imu_raw(ns, 'imu_link', rec.gyr[k], rec.acc[k])))
        stream.append((MAG, mag_raw(ns, 'imu_link', rec.mag[k])))
    return rec, stream


def notices(stream, runs):
    """Feed ``stream`` to a pipeline (one at a time, or in runs as replay).

    Return the pipeline and its warnings of the magnetometer.
    """
    said = []
    p = Pipeline({}, warn=said.append)
    size = 500 if runs else 1
    for s in range(0, len(stream), size):
        run = stream[s:s + size]
        if runs and run_chunk(p, [k for k, _ in run], [r for _, r in run]) is not None:
            continue
        for kind, raw in run:
            p.on_mag(raw) if kind == MAG else p.on_imu(raw)
    return p, [m for m in said if 'magnetometer' in m]


def told(message):
    """Return the ``mag_hard_iron`` and ``mag_soft_iron`` values a notice gives."""
    hard, soft = re.search(r'mag_hard_iron: \[([^]]*)\], mag_soft_iron: \[([^]]*)\]',
                           message).groups()
    return [float(x) for x in hard.split(',')], [float(x) for x in soft.split(',')]


def test_the_told_calibration_corrects_the_field_from_the_start(uncalibrated):
    """Set as parameters, the calibration in use makes the heading right from the first second.

    The warning tells it when the correction is applied (the node's path and replay's runs
    alike); the diagnostics value, refined since, at the end. Measured (seed 1, heading RMS
    after 5 s): online alone 18°; the warning's (the first fit, at 30 s) 8.1°; the end's 1.5°.
    """
    rec, stream = uncalibrated
    p, said = notices(stream, runs=False)
    assert said and 'looks uncalibrated' in said[0]
    assert notices(stream, runs=True)[1][0] == said[0]

    def heading_rms(**kw):
        p = EkfParams(**kw)
        r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
        h = np.degrees(error_angles(r.q, rec.q_true)[1])[rec.t > 5.0]
        return float(np.sqrt(np.mean(h ** 2)))

    def static(message):
        hard, soft = told(message)
        return heading_rms(mag_hard_iron=tuple(hard), mag_soft_iron=tuple(soft),
                           mag_hard_iron_online=False, mag_soft_iron_online=False)
    online = heading_rms()
    assert static(p.summary()['mag_online_calibration']) < 3.0 and online > 10.0
    assert static(said[0]) < 0.6 * online


def test_the_diagnostics_warn_while_a_correction_applies(uncalibrated):
    """WARN with the calibration as a value while corrected online; OK before it applies."""
    _, stream = uncalibrated
    p = Pipeline({})
    d = Diagnostics(p, 0)
    levels = []
    for k, (kind, raw) in enumerate(stream):
        p.on_mag(raw) if kind == MAG else p.on_imu(raw)
        if k % 2000 == 1999:                              # every 5 s of data
            d.note_inputs(k * 2_500_000)
            r = d.report(k * 2_500_000)
            levels.append((r.level, p.summary()['mag_online_calibration']))
    assert levels[1] == (OK, '')                          # 10 s: nothing applied yet
    assert levels[-1][0] == WARN and levels[-1][1].startswith('mag_hard_iron: [')
    assert all((lv == WARN) == bool(cal) for lv, cal in levels[1:])


def test_the_calibration_in_use_composes_the_parameters_and_the_online_corrections(
        uncalibrated):
    """With half the offset given as a parameter, the online corrections add the rest."""
    rec, _ = uncalibrated
    p = EkfParams(mag_hard_iron=tuple(0.5 * np.array(HARD)))
    f = make_filter(p)
    assert f.mag_calibration() is None                      # nothing online yet
    run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    b, M = f.mag_calibration()
    fe = f.front
    steps = [fe.mag_cal, fe.ellipsoid.cal_rows, (fe.hard_iron.offset, np.eye(3).ravel())]
    for m in rec.mag[::997]:
        x = tuple(m)
        for cal in steps:
            x = apply_calibration(cal, *x)
        assert np.allclose(apply_calibration((b, M), *m), x, rtol=0, atol=1e-12)


def test_compose_calibration_applies_each_in_turn():
    """``M₂ (M₁ (m - b₁) - b₂)`` as one offset and matrix."""
    rng = np.random.default_rng(0)
    cals = [(tuple(rng.normal(size=3)), tuple(np.eye(3).ravel() + 0.1 * rng.normal(size=9)))
            for _ in range(3)]
    one = compose_calibration(cals)
    for m in rng.normal(size=(5, 3)):
        x = tuple(m)
        for cal in cals:
            x = apply_calibration(cal, *x)
        assert np.allclose(apply_calibration(one, *m), x, rtol=0, atol=1e-12)


def test_only_an_applied_changed_or_dropped_correction_is_told():
    """Refinements (offset within 1 µT, matrix within 0.01) are not told; a drop is."""
    eye = tuple(np.eye(3).ravel())
    cal = ((8e-6, -5e-6, 4e-6), eye)
    assert calibration_notice(None, None) is None
    assert 'looks uncalibrated' in calibration_notice(None, cal)
    assert calibration_notice(cal, ((8.9e-6, -5e-6, 4e-6), eye)) is None
    assert calibration_notice(cal, ((9.1e-6, -5e-6, 4e-6), eye)) is not None
    assert calibration_notice(cal, ((8e-6, -5e-6, 4e-6), (1.02,) + eye[1:])) is not None
    assert 'dropped' in calibration_notice(cal, None)
