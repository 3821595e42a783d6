"""The online magnetometer corrections told to the user as parameters that work from the start."""

import dataclasses
import re

import numpy as np
import pytest
import yaml

from bagtools import imu_raw, mag_raw
from orientation_estimator.core import EkfParams, make_filter, run_batch
from orientation_estimator.core.iron import (CalibrationNotices, apply_calibration,
                                             compose_calibration, format_calibration)
from orientation_estimator.eval.metrics import error_angles
from orientation_estimator.ros import cdr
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
    """Return the ``mag_hard_iron`` and ``mag_soft_iron`` a notice gives, read as YAML."""
    values = yaml.safe_load(re.search(r'\{mag_hard_iron: [^}]*\}', message).group(0))
    assert all(type(x) is float for v in values.values() for x in v)     # rcl: one type
    return values['mag_hard_iron'], values['mag_soft_iron']


def heading_rms(rec, **kw):
    """Heading RMS (deg) after 5 s with parameters ``kw``."""
    p = EkfParams(**kw)
    r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
    h = np.degrees(error_angles(r.q, rec.q_true)[1])[rec.t > 5.0]
    return float(np.sqrt(np.mean(h ** 2)))


def static(rec, message, online=False):
    """Heading RMS with the values ``message`` tells set as parameters."""
    hard, soft = told(message)
    return heading_rms(rec, mag_hard_iron=tuple(hard), mag_soft_iron=tuple(soft),
                       mag_hard_iron_online=online, mag_soft_iron_online=online)


def test_the_told_calibration_corrects_the_field_from_the_start(uncalibrated):
    """Set as parameters, the calibration in use makes the heading right from the first second.

    The notice tells it once the correction has held for 30 s, the same in the node's path and
    replay's runs; the diagnostics value, refined since, at the end. Measured (heading RMS
    after 5 s, seeds 1-4): online alone 16.2°, 5.3°, 17.4°, 28.6°; the notice's values set
    0.7°, 0.2°, 0.6°, 1.7° (with the online corrections off or on); the end's 1.4°, 0.4°,
    0.8°, 1.8°; neither 37-39°. This is seed 1.
    """
    rec, stream = uncalibrated
    p, said = notices(stream, runs=False)
    assert len(said) == 1 and 'looks uncalibrated' in said[0]
    assert notices(stream, runs=True)[1] == said
    online = heading_rms(rec)
    assert static(rec, p.summary()['mag_online_calibration']) < 3.0 and online > 10.0
    assert static(rec, said[0]) < 3.0 and static(rec, said[0], online=True) < 3.0


def test_the_told_calibration_set_while_running_is_not_applied_twice(uncalibrated):
    """Set at 60 s (ros2 param set), the online corrections start afresh on the new field.

    Before, the ellipsoid fitted to the old field stayed applied on top (the calibration in use
    then had 16 µT of offset for 7.7 µT, review20).
    """
    rec, stream = uncalibrated
    p = Pipeline({})
    half = len(stream) // 3 * 2                           # 60 s of 90
    for kind, raw in stream[:half]:
        p.on_mag(raw) if kind == MAG else p.on_imu(raw)
    hard, soft = told(p.summary()['mag_online_calibration'])
    p.set_tunables({'mag_hard_iron': hard, 'mag_soft_iron': soft})
    assert p.ekf.mag_calibration() is None                # the online ones restarted
    quats = []
    for kind, raw in stream[half:]:
        out = p.on_mag(raw) if kind == MAG else p.on_imu(raw)
        if kind == IMU and out is not None:
            quats.append(cdr.decode_imu_orientation(out[0])[1])        # w, x, y, z
    late = rec.q_true[len(rec.t) - len(quats):]
    h = np.degrees(error_angles(np.array(quats), late)[1])
    assert float(np.sqrt(np.mean(h[len(h) // 3:] ** 2))) < 3.0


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
    assert levels[-1][0] == WARN and levels[-1][1].startswith('{mag_hard_iron: [')
    assert all((lv == WARN) == bool(cal) for lv, cal in levels[1:])


@pytest.mark.parametrize('iron', ['ellipsoid', 'offset'])
def test_the_calibration_in_use_composes_the_parameters_and_the_online_corrections(
        uncalibrated, iron):
    """With half the offset given as a parameter, the online corrections add the rest.

    The uncalibrated magnetometer (an ellipsoid, and a sphere offset on it if any), or a magnet
    alone (the sphere test's offset).
    """
    rec = uncalibrated[0] if iron == 'ellipsoid' else simulate(SimConfig(
        duration=60.0, seed=1, hard_iron=HARD))
    p = EkfParams(mag_hard_iron=tuple(0.5 * np.array(HARD)))
    f = make_filter(p)
    assert f.mag_calibration() is None                      # nothing online yet
    run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    b, M = f.mag_calibration()
    fe = f.front
    steps = [fe.mag_cal, fe.ellipsoid.cal_rows, (fe.hard_iron.offset, np.eye(3).ravel())]
    assert (steps[1] is not None) == (iron == 'ellipsoid')
    assert any(fe.hard_iron.offset) or iron == 'ellipsoid'
    for m in rec.mag[::997]:
        x = tuple(m)
        for cal in steps:
            x = x if cal is None else apply_calibration(cal, *x)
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


def check(n, t, cal, ellipsoid):
    """``n.check`` at ``t`` with the calibration in use ``cal`` (None: none)."""
    return n.check(t, (cal is not None, ellipsoid and cal is not None), lambda: cal)


def test_only_a_correction_held_for_30_s_is_told_and_its_drop():
    """A transient correction and refinements are not told; one held 30 s, and its drop, are.

    The hold starts at every change of state: an ellipsoid that follows a sphere offset is
    held 30 s of its own (review20b: told after 13-16 s, as the offset's time counted).
    """
    eye = tuple(np.eye(3).ravel())
    cal = ((8e-6, -5e-6, 4e-6), eye)
    n = CalibrationNotices()
    assert check(n, 0.0, None, False) is None and not n.pending
    assert all(check(n, t, cal, False) is None for t in (10.0, 15.0, 20.0))
    assert check(n, 25.0, None, False) is None and not n.pending     # gone after 15 s
    assert check(n, 30.0, cal, False) is None and n.pending
    assert check(n, 45.0, cal, True) is None                 # an ellipsoid at 45 s ...
    assert check(n, 65.0, cal, True) is None                 # ... not held 30 s yet
    assert 'looks uncalibrated' in check(n, 75.0, cal, True) and not n.pending
    assert check(n, 80.0, ((9e-6, -3e-6, 5e-6), eye), True) is None      # a refinement
    assert check(n, 90.0, cal, False) is None                # an offset alone for 1 s ...
    assert check(n, 91.0, cal, True) is None and not n.pending          # ... is not told
    assert check(n, 120.0, None, False) is None
    assert 'no longer applied' in check(n, 150.0, None, False)


def test_the_values_read_back_as_floats():
    """Exact zeros, ones and 4e-06 read back as floats (rcl refuses lists of mixed types)."""
    text = format_calibration(((4e-6, 0.0, -1e-5), (1.0, 0.0, 0.0) * 3))
    values = yaml.safe_load(text)
    assert values['mag_hard_iron'] == [4e-6, 0.0, -1e-5]
    assert all(type(x) is float for v in values.values() for x in v)


def test_a_new_calibration_relearns_the_reference_the_same_one_does_not():
    """The reference was of the old calibration's field: learnt anew (the online ones off too)."""
    rec = simulate(SimConfig(duration=10.0, seed=1))
    p = EkfParams(mag_hard_iron_online=False, mag_soft_iron_online=False)
    f = make_filter(p)
    run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    assert f.front.state.mag_ref_ok
    f.set_params(dataclasses.replace(p, gyro_noise_density=0.005))            # not the field
    assert f.front.state.mag_ref_ok
    f.set_params(dataclasses.replace(p, mag_hard_iron=(1e-6, 0.0, 0.0)))
    assert not f.front.state.mag_ref_ok
