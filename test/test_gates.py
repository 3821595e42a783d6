"""The magnetometer's and the accelerometer's gates, each on its own (pure core, simulated).

audit24: each of these was changed by hand and no test failed; the field is changed so that one
test alone can see it.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from orientation_estimator.core import EkfParams, Reject, run_batch
from orientation_estimator.ros.params import defaults, ekf_params, validate
from orientation_estimator.ros.schema import BY_NAME
from orientation_estimator.tools.sim import EARTH_FIELD_ENU, SimConfig, simulate


def world_change(rec, field_w, window):
    """Return ``rec.mag`` with the world field ``field_w`` (T, ENU) inside ``window``."""
    R = Rotation.from_quat(rec.q_true[:, [1, 2, 3, 0]]).as_matrix()          # R_wb
    change = np.einsum('nji,j->ni', R, np.asarray(field_w) - EARTH_FIELD_ENU)
    return rec.mag + np.where(window[:, None], change, 0.0)


def about(axis, angle):
    """Return the matrix turning world vectors by ``angle`` (rad) about ``axis``."""
    return Rotation.from_rotvec(np.asarray(axis, dtype=float) * angle).as_matrix()


@pytest.mark.parametrize('dip_change_deg, rejected', [(15.0, True), (3.0, False)])
def test_a_field_whose_dip_alone_changes_is_rejected_beyond_the_dip_tolerance(
        dip_change_deg, rejected):
    """From 20 s to 35 s the world field tilts about east: norm and heading stay the same.

    Beyond ``mag_dip_tolerance`` (5°) the dip test rejects the samples, within it they are fused
    (with the tolerance 10 times wider every test passed).
    """
    rec = simulate(SimConfig(duration=40.0, seed=7))
    window = (rec.t > 20.0) & (rec.t < 35.0)
    tilted = about([1, 0, 0], np.radians(dip_change_deg)) @ EARTH_FIELD_ENU
    r = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t, world_change(rec, tilted, window))
    base = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
    dip = r.counters[Reject.MAG_DIP] - base.counters[Reject.MAG_DIP]
    assert r.counters[Reject.MAG_NORM] == base.counters[Reject.MAG_NORM]
    assert (dip > 0.9 * window.sum()) if rejected else (dip < 0.01 * window.sum()), dip


def test_the_heading_gate_opens_after_mag_gate_timeout():
    """A field turned by 40° in the world at 10 s passes norm and dip; the gate holds it.

    Once ``mag_gate_timeout`` has passed without a fused heading the gate lets a sample through
    (and closes again behind it while the innovation stays large): with 5 s, samples are fused
    every 5 s from 15 s; with the shipped 20 s, none before 30 s (with a gate that never
    opened every test passed).
    """
    rec = simulate(SimConfig(duration=29.5, seed=3))
    turned = rec.t > 10.0
    mag = world_change(rec, about([0, 0, 1], 0.7) @ EARTH_FIELD_ENU, turned)
    for timeout, fused_after_15s in ((5.0, True), (20.0, False)):
        r = run_batch(EkfParams(mag_gate_timeout=timeout), rec.t, rec.gyr, rec.acc, rec.t, mag)
        assert r.mag_rejected[turned & (rec.t < 14.5)].mean() > 0.95
        fused = np.flatnonzero(~r.mag_rejected & (rec.t > 14.5))
        assert (len(fused) >= 2) == fused_after_15s, rec.t[fused]


def test_mag_disturbance_hold_keeps_the_field_out_after_a_rejection():
    """A 2 s magnet in the body (norm test) at 20 s; with a 1 s hold the next second is held."""
    rec = simulate(SimConfig(duration=30.0, seed=4))
    near = (rec.t > 20.0) & (rec.t < 22.0)
    mag = rec.mag + np.where(near[:, None], [30e-6, -20e-6, 10e-6], 0.0)
    held = run_batch(EkfParams(mag_disturbance_hold=1.0), rec.t, rec.gyr, rec.acc, rec.t, mag)
    free = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t, mag)
    after = (rec.t > 22.05) & (rec.t < 22.95)
    assert free.counters[Reject.MAG_HOLD] == 0
    assert held.counters[Reject.MAG_HOLD] > 0.9 * after.sum()
    assert held.mag_rejected[after].all() and free.mag_rejected[after].mean() < 0.1


def test_acc_gate_chi2_acts_only_without_the_tilt_low_pass():
    """The tilt gate tests the low-passed innovation against the per-sample noise.

    With the shipped ``acc_lowpass_tau`` (0.5 s) that NIS stays near 1e-3, so not even a bound
    of 0.01 rejects a sample of a body tapped at 40 m/s²; with ``acc_lowpass_tau: 0`` the gate
    acts. The parameter's description says so.
    """
    rec = simulate(SimConfig(duration=12.0, seed=1, tap_rate=0.5, tap_amplitude=40.0))
    for model in ('orientation', 'orientation_rate'):
        def run(**kw):
            p = ekf_params(validate({**defaults(), 'model': model, **kw}))
            return run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
        lowpassed = run(acc_gate_chi2=0.01)
        assert lowpassed.counters[Reject.ACC_GATE] == 0
        assert np.array_equal(lowpassed.q, run().q)
        raw = run(acc_lowpass_tau=0.0, acc_gate_chi2=6.0)
        assert raw.counters[Reject.ACC_GATE] > 0
        assert not np.array_equal(raw.q, run(acc_lowpass_tau=0.0).q)
    assert 'acc_lowpass_tau' in BY_NAME['acc_gate_chi2'].description
