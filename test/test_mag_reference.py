"""The magnetometer reference (norm, dip) is learnt from a self-consistent field only."""

import math

import numpy as np
import pytest

from orientation_estimator.core import EkfParams, Reject, make_filter, run_batch
from orientation_estimator.core.rotation import quat_to_matrix
from orientation_estimator.eval.metrics import error_angles
from orientation_estimator.tools.sim import EARTH_FIELD_ENU, SimConfig, simulate

NORM = float(np.linalg.norm(EARTH_FIELD_ENU))
DIP = math.atan2(-EARTH_FIELD_ENU[2], math.hypot(*EARTH_FIELD_ENU[:2]))


def with_spike(rec, start, length=0.5, field=(15e-6, -10e-6, 8e-6)):
    """Add a world-fixed field change (T, ENU) to the magnetometer for ``length`` s."""
    mag = rec.mag.copy()
    k = (rec.t >= start) & (rec.t < start + length)
    for i in np.flatnonzero(k):
        mag[i] += quat_to_matrix(rec.q_true[i]).T @ np.array(field)
    return mag


@pytest.fixture(scope='module')
def rec():
    return simulate(SimConfig(duration=30.0, seed=2))


@pytest.mark.parametrize('start', [0.3, 0.9])
def test_a_spike_while_learning_does_not_become_the_reference(rec, start):
    # The reference is learnt once the tilt is aligned (within the first second here); a
    # spike then, taken into the mean, had set norm and dip wrong for the whole run.
    p = EkfParams()
    f = make_filter(p)
    r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, with_spike(rec, start), ekf=f)
    s = f.front.state
    assert s.mag_ref_ok
    assert abs(s.mag_ref_norm / NORM - 1.0) < 0.01
    assert abs(s.mag_ref_dip - DIP) < math.radians(0.5)
    # ... so the clean field afterwards is fused, and the heading is right.
    assert r.counters[Reject.MAG_NORM] + r.counters[Reject.MAG_DIP] < 0.05 * len(rec.t)
    late = rec.t > 5.0
    heading = np.degrees(error_angles(r.q[late], rec.q_true[late])[1])
    assert np.sqrt(np.mean(heading ** 2)) < 1.0


def test_a_field_disturbed_throughout_still_aligns(rec):
    # A field that never settles must not keep 9D aligning forever: after
    # MAG_REFERENCE_MAX_TIME the window is taken as it is.
    rng = np.random.default_rng(0)
    mag = rec.mag * (1.0 + 0.1 * np.sin(2 * math.pi * 0.7 * rec.t))[:, None] \
        + 1e-6 * rng.standard_normal(rec.mag.shape)
    p = EkfParams(mag_norm_tolerance=0.08)
    r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, mag)
    assert r.status[-1] == 2                   # RUNNING
    assert r.counters[Reject.MAG_BEFORE_ALIGNED] < 15.0 * 200
