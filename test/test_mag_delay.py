"""A magnetometer that lags its stamps: the delay estimated online and compensated by the rate.

The simulator's magnetometer measures the body field ``mag_delay`` before its stamp; the
filter's estimate (``FrontEnd._learn_delay``) is independent of the attitude, so it is checked
against the simulated delay itself, and the compensation against the heading error.
"""

import dataclasses
import math

import numpy as np
import pytest

from orientation_estimator.core import EkfParams, make_filter, run_batch
from orientation_estimator.eval.metrics import error_angles
from orientation_estimator.tools.sim import SimConfig, simulate

FAST = SimConfig(duration=60.0, seed=2, max_rate=3.0)      # up to 3 rad/s per axis


def run(rec, every=1, **kw):
    p = EkfParams(**kw)
    f = make_filter(p)
    return f, run_batch(p, rec.t, rec.gyr, rec.acc, rec.t[::every], rec.mag[::every], ekf=f)


def heading_rms(rec, r, after=0.0):
    m = ~rec.at_rest & (rec.t > after)
    h = np.degrees(error_angles(r.q[m], rec.q_true[m])[1])
    return float(np.sqrt(np.mean(h ** 2)))


@pytest.fixture(scope='module')
def late():
    return simulate(dataclasses.replace(FAST, mag_delay=0.02))


def test_a_late_magnetometer_is_found_and_its_samples_rotated_on(late):
    f, r = run(late)
    s = f.front.state
    assert abs(s.mag_delay - 0.02) < 1e-3, s.mag_delay
    assert s.delay_std < 1e-3
    h = f.health()
    assert (h.mag_delay, h.mag_delay_std) == (s.mag_delay, s.delay_std)
    _, off = run(late, mag_delay_online=False)
    # Once the estimate is in use (after some 20 s) the heading error comes close to that of
    # a magnetometer on time (what is left: the early error decaying, and the rate taken as
    # constant over the 20 ms); uncompensated, 20 ms at up to 3 rad/s is several times larger.
    _, on_time = run(simulate(FAST), mag_delay_online=False)
    e_on, e_off, e_ideal = (heading_rms(late, x, 30.0) for x in (r, off, on_time))
    assert e_on - e_ideal < 0.25 * (e_off - e_ideal), (e_on, e_off, e_ideal)


def test_a_given_delay_is_used_from_the_start(late):
    _, fixed = run(late, mag_delay_online=False, mag_delay=0.02)
    _, off = run(late, mag_delay_online=False)
    assert heading_rms(late, fixed) < 0.4 * heading_rms(late, off)


def test_no_delay_is_invented_for_a_magnetometer_on_time():
    rec = simulate(FAST)
    f, r = run(rec)
    assert abs(f.front.state.mag_delay) < 1e-3
    _, off = run(rec, mag_delay_online=False)
    assert heading_rms(rec, r) < 1.2 * heading_rms(rec, off)


def test_a_slower_magnetometer_gives_the_same_estimate(late):
    f, _ = run(late, every=4)                                # 50 Hz
    assert abs(f.front.state.mag_delay - 0.02) < 1.5e-3, f.front.state.mag_delay


def test_without_motion_the_parameter_stays_in_use():
    still = simulate(dataclasses.replace(FAST, rest_every=0.0, first_rest=60.0, mag_delay=0.02))
    f, _ = run(still, mag_delay=0.005)
    assert f.front.state.mag_delay == 0.005
    assert not f.front.state.delay_std < 0.002


def test_an_offset_appearing_does_not_spoil_the_estimate():
    rec = simulate(dataclasses.replace(FAST, mag_delay=0.02, hard_iron=(8e-6, -5e-6, 4e-6),
                                       iron_start=25.0))
    f, _ = run(rec)
    assert any(f.front.hard_iron.offset)                     # the offset was applied
    assert abs(f.front.state.mag_delay - 0.02) < 1.5e-3, f.front.state.mag_delay


def test_retuning_switches_between_the_estimate_and_the_parameter(late):
    f, _ = run(late)
    est = f.front.state.mag_delay
    f.set_params(dataclasses.replace(f.params, mag_delay_online=False, mag_delay=0.001))
    assert f.front.state.mag_delay == 0.001
    f.set_params(dataclasses.replace(f.params, mag_delay_online=True))
    assert f.front.state.mag_delay == est                    # the estimate was kept
    f.reset()
    assert f.front.state.mag_delay == 0.001 and math.isinf(f.front.state.delay_std)


@pytest.mark.parametrize('bad', [math.nan, math.inf, 0.3, -0.06])
def test_an_implausible_delay_is_refused(bad):
    with pytest.raises(ValueError, match='mag_delay'):
        EkfParams(mag_delay=bad).validate()
