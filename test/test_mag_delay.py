"""A magnetometer that lags its stamps: the delay estimated online and compensated by the rate.

The simulator's magnetometer measures the body field ``mag_delay`` before its stamp; the
filter's estimate (``magdelay.learn_delay``) is independent of the attitude, so it is checked
against the simulated delay itself, and the compensation against the heading error.
"""

import dataclasses
import math

import numpy as np
import pytest

from scipy.spatial.transform import Rotation

from orientation_estimator.core import EkfParams, Reject, make_filter, run_batch
from orientation_estimator.core.magdelay import rotate_on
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
    # Once the estimate is in use (from about 9 s) the heading error comes close to that of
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
    assert abs(f.front.state.mag_delay) < 1e-3 and f.front.state.delay_std < 2e-3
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


def test_the_rotation_on_is_exp_of_minus_the_rate_times_the_delay():
    w, m = np.array([0.3, -1.2, 2.0]), np.array([2e-5, -1e-5, 4e-5])
    for d in (0.012, -0.03, 0.2):
        want = Rotation.from_rotvec(-w * d).apply(m)
        assert np.allclose(rotate_on(d, list(w), *m), want, rtol=0, atol=1e-15)
    assert rotate_on(0.01, [0.0, 0.0, 0.0], *m) == tuple(m)


def test_samples_failing_the_norm_test_do_not_spoil_the_estimate(late):
    # One 15 µT glitch per second: each fails the norm test and is skipped; the estimate's
    # differentiation spans it instead of restarting at it (which cost it its precision).
    bad = late.mag.copy()
    k = np.arange(100, len(bad), 200)
    bad[k] += 15e-6
    f, _ = run(dataclasses.replace(late, mag=bad))
    assert abs(f.front.state.mag_delay - 0.02) < 1e-3 and f.front.state.delay_std < 1e-3


def test_a_rate_gone_stale_in_an_imu_dropout_is_not_used(late):
    # The IMU drops 0.3 s every 5 s while the magnetometer goes on: the frozen rate (and its
    # jump back) would pull the estimate several ms low.
    keep = (late.t % 5.0) < 4.7
    p = EkfParams()
    f = make_filter(p)
    run_batch(p, late.t[keep], late.gyr[keep], late.acc[keep], late.t, late.mag, ekf=f)
    assert abs(f.front.state.mag_delay - 0.02) < 1.5e-3, f.front.state.mag_delay


def test_an_exactly_constant_gyro_at_rest_is_no_division_by_zero():
    n = 4000
    t = np.arange(n) * 0.005
    gyr = np.tile([0.001, -0.002, 0.0005], (n, 1))          # quantised: never changes
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    mag = np.tile([0.0, 2e-5, -4.5e-5], (n, 1))
    still = dataclasses.replace(simulate(FAST), t=t, gyr=gyr, acc=acc, mag=mag,
                                at_rest=np.ones(n, bool), q_true=np.tile([1.0, 0, 0, 0], (n, 1)))
    f, _ = run(still)
    assert f.front.state.mag_delay == 0.0 and not f.front.state.delay_std < 2e-3


def test_learning_stops_once_the_estimate_is_final(late):
    from orientation_estimator.core.magdelay import DELAY_STD_DONE
    p = EkfParams()
    f = make_filter(p)
    n = len(late.t)
    run_batch(p, late.t[:n // 2], late.gyr[:n // 2], late.acc[:n // 2], late.t[:n // 2],
              late.mag[:n // 2], ekf=f)
    s = f.front.state
    assert s.delay_std < DELAY_STD_DONE
    sums, est = list(s.delay_sums), s.mag_delay
    run_batch(p, late.t[n // 2:], late.gyr[n // 2:], late.acc[n // 2:], late.t[n // 2:],
              late.mag[n // 2:], ekf=f)
    assert s.delay_sums == sums and s.mag_delay == est


@pytest.mark.parametrize('delay', [0.0, 0.02])
def test_fast_hand_held_motion_does_not_bias_the_estimate(delay):
    # Up to 12 rad/s per axis (RMS 6.6 rad/s), the sensor 12 cm off the wrist. With field and
    # rate low-passed before ω × b was formed, the low-pass of a product is not the product of
    # the low-passes: with this seed the estimate read -1.2 ms for a magnetometer on time and
    # 18.9 ms for 20.
    rec = simulate(SimConfig(duration=60.0, seed=2, max_rate=12.0, lever_arm=(0.10, 0.03, 0.06),
                             mag_delay=delay))
    f, _ = run(rec)
    s = f.front.state
    assert abs(s.mag_delay - delay) < 5e-4 and s.delay_std < 5e-4, (s.mag_delay, s.delay_std)


def test_repeated_readings_are_not_fused_again_nor_taken_for_a_delay():
    # A driver that publishes a 67 Hz magnetometer at the 200 Hz IMU rate repeats each reading
    # three times: the repeats are counted and skipped, so the delay estimate is the sensor's
    # (none), not the repeats' mean age (5 ms), and the heading is that of the slower
    # magnetometer alone.
    held = simulate(dataclasses.replace(FAST, mag_hold=3))
    f, r = run(held)
    s = f.front.state
    assert s.counters[Reject.MAG_REPEATED] == pytest.approx(2 / 3 * len(held.t), abs=2)
    assert abs(s.mag_delay) < 1e-3 and s.delay_std < 2e-3, (s.mag_delay, s.delay_std)
    _, slow = run(simulate(FAST), every=3)
    assert heading_rms(held, r, 30.0) < 1.1 * heading_rms(held, slow, 30.0) + 0.02
