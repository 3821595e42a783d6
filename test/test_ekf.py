"""The quaternion EKF on simulated data: poses by hand, convergence, biases, robustness."""

import dataclasses
import math

import numpy as np
import pytest

from orientation_estimator.core import EkfParams, Reject, Status, make_filter, run_batch
from orientation_estimator.core.models.orientation import OrientationEKF, unpack_covariance
from orientation_estimator.core.rotation import (quat_angle_between, quat_from_axis_angle,
                                                 quat_to_matrix)
from orientation_estimator.eval.metrics import broad_metrics, inclination_within_2sigma
from orientation_estimator.tools.sim import EARTH_FIELD_ENU, SimConfig, simulate

G = 9.80665
S = math.sqrt(0.5)
# Stationary poses, q_wb worked out by hand (ENU world, x east; body x forward, z up).
POSES = {
    'level': (1.0, 0.0, 0.0, 0.0),             # body x east, z up
    'upside_down': (0.0, 1.0, 0.0, 0.0),       # 180° about x: body z down, y west
    'on_its_side': (S, S, 0.0, 0.0),           # +90° about x: body y up
    'yawed_90': (S, 0.0, 0.0, S),              # +90° about z: body x north
    'nose_down': (S, 0.0, S, 0.0),             # +90° about y: body x down
}


def stationary(q, n=2000, rate=100.0, mag=True):
    R = quat_to_matrix(q)
    acc = np.tile(R.T @ np.array([0.0, 0.0, G]), (n, 1))
    m = np.tile(R.T @ EARTH_FIELD_ENU, (n, 1))
    t = np.arange(n) / rate
    return t, np.zeros((n, 3)), acc, (t, m) if mag else (None, None)


@pytest.mark.parametrize('pose', sorted(POSES))
def test_stationary_poses_enu_9d(pose):
    q = np.array(POSES[pose])
    t, gyr, acc, (tm, mag) = stationary(q)
    r = run_batch(EkfParams(), t, gyr, acc, tm, mag)
    assert r.status[-1] == Status.RUNNING
    assert math.degrees(quat_angle_between(r.q[-1], q)) < 0.05


@pytest.mark.parametrize('pose', sorted(POSES))
def test_stationary_poses_enu_6d_tilt(pose):
    q = np.array(POSES[pose])
    t, gyr, acc, _ = stationary(q, mag=False)
    r = run_batch(EkfParams(use_mag=False), t, gyr, acc)
    R = quat_to_matrix(r.q[-1])
    up_est = R.T @ np.array([0.0, 0.0, 1.0])
    up_true = quat_to_matrix(q).T @ np.array([0.0, 0.0, 1.0])
    assert math.degrees(math.acos(min(1.0, up_est @ up_true))) < 0.05


def test_alignment_status_and_published_covariance():
    t, gyr, acc, (tm, mag) = stationary(np.array(POSES['level']))
    r = run_batch(EkfParams(), t, gyr, acc, tm, mag)
    assert r.status[0] == Status.ALIGNING
    first_running = int(np.argmax(r.status == Status.RUNNING))
    assert 0 < first_running < 200
    std = np.degrees(np.sqrt(np.diagonal(r.cov[-1])))
    assert np.all(std < 3.0)


def test_6d_heading_variance_grows_honestly():
    t, gyr, acc, _ = stationary(np.array(POSES['level']), n=6000, rate=100.0, mag=False)
    gyr = gyr + 0.001 * np.random.default_rng(1).normal(size=gyr.shape)
    r = run_batch(EkfParams(use_mag=False), t, gyr, acc)
    var_z = r.cov[:, 2, 2]
    assert var_z[-1] > var_z[1000] > 0
    assert r.cov[-1, 0, 0] < 1e-3 * var_z[-1]


def sim_error_deg(r, rec, mask=None):
    err = np.array([quat_angle_between(a, b) for a, b in zip(r.q, rec.q_true)])
    if mask is not None:
        err = err[mask]
    return np.degrees(err)


def test_convergence_and_gyro_bias_recovery_9d():
    rec = simulate(SimConfig(duration=60.0, seed=3, rest_length=4.0))
    r = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
    late = rec.t > 20.0
    assert sim_error_deg(r, rec, late).max() < 1.5
    assert np.sqrt(np.mean(sim_error_deg(r, rec, late) ** 2)) < 0.6
    assert np.abs(r.bias[-1] - np.array(rec.config.gyro_bias)).max() < 1.5e-3
    assert r.at_rest[rec.at_rest].mean() > 0.25     # rests are detected (after 1.5 s) ...
    moving = np.linalg.norm(rec.omega_true, axis=1) > 2 * EkfParams().rest_gyro_threshold
    assert r.at_rest[moving].mean() < 0.01               # ... and motion hardly ever is rest


def test_gyro_bias_recovery_6d_and_bias_std_shrinks():
    rec = simulate(SimConfig(duration=60.0, seed=4, gyro_bias=(-0.03, 0.01, 0.02)))
    f = OrientationEKF(EkfParams(use_mag=False))
    run_batch(f.params, rec.t, rec.gyr, rec.acc, ekf=f)
    assert np.abs(f.gyro_bias() - np.array(rec.config.gyro_bias)).max() < 2e-3
    assert np.all(np.sqrt(np.diag(f.bias_covariance())) < 2e-3)


def test_bias_read_off_uses_the_samples_that_confirmed_the_rest():
    # Level and still for 4 s, 6D: the vertical bias is seen only by the read-off, so its
    # variance after the rest says how many seconds were read off. The samples of the
    # rest_min_duration that confirmed the stand-still count, not only those after it.
    rate, n, bz = 100.0, 400, 0.02
    rng = np.random.default_rng(3)
    t = np.arange(n) / rate
    gyr = np.array([0.0, 0.0, bz]) + 0.003 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, G], (n, 1)) + 0.03 * rng.standard_normal((n, 3))
    p = EkfParams(use_mag=False)
    f = OrientationEKF(p)
    prior = None
    for k in range(n):
        f.update_imu(t[k], gyr[k], acc[k])
        if prior is None and f.front.state.rest_time > 0.0:
            prior = f.bias_covariance()[2, 2]            # before anything is read off
    fs = f.front.state
    assert fs.at_rest and fs.rest_time > p.rest_min_duration + 1.0
    read = fs.rest_time - f.state.rest_sum[3]              # seconds read off so far
    expected = 1.0 / (1.0 / prior + read / p.rest_bias_noise_density ** 2)
    assert f.bias_covariance()[2, 2] == pytest.approx(expected, rel=0.05)
    late = 1.0 / (1.0 / prior + (read - p.rest_min_duration) / p.rest_bias_noise_density ** 2)
    assert f.bias_covariance()[2, 2] < 0.8 * late          # what reading off late gives
    assert abs(f.gyro_bias()[2] - bz) < 4 * math.sqrt(f.bias_covariance()[2, 2])


@pytest.mark.parametrize('model', ['orientation_rate', 'rigid_body'])
def test_rate_models_read_the_confirming_samples_off_at_confirmation(model):
    # The rate models read the bias off by per-sample zero-rate updates from the
    # confirmation on; the rest_min_duration before it is one read-off at confirmation.
    from orientation_estimator.core import make_filter
    rate, n, bz = 100.0, 300, 0.02
    rng = np.random.default_rng(4)
    t = np.arange(n) / rate
    gyr = np.array([0.0, 0.0, bz]) + 0.003 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, G], (n, 1)) + 0.03 * rng.standard_normal((n, 3))
    p = EkfParams(model=model, use_mag=False)
    f = make_filter(p)
    j = 8                                       # δb_z, in both models' error state
    before = None
    for k in range(n):
        was = f.full_covariance()[j, j]
        f.update_imu(t[k], gyr[k], acc[k])
        if f.front.state.at_rest:
            before, after = was, f.full_covariance()[j, j]
            T = f.front.state.rest_time - 1.0 / rate             # the candidate's samples
            break
    assert before is not None
    r = p.gyro_noise_density ** 2 / T + p.rest_rate_std ** 2
    expected = 1.0 / (1.0 / before + 1.0 / r)                 # one read-off of T seconds
    assert 0.9 * expected < after < 1.1 * expected
    assert abs(f.gyro_bias()[2] - bz) < 4 * math.sqrt(after)


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate', 'rigid_body'])
def test_a_gap_inside_a_candidate_rest_drops_its_samples(model):
    # 1 s quiet at bias 0.015 (a candidate, not yet confirmed), a 2 s gap (a restart: the
    # bias changed to 0), then still: the read-off at the next rest holds none of the samples
    # from before the gap.
    from orientation_estimator.core import make_filter
    rate = 100.0
    rng = np.random.default_rng(5)
    t = np.r_[np.arange(100), np.arange(300, 600)] / rate
    bias = np.where(t < 2.0, 0.015, 0.0)
    gyr = np.c_[np.zeros((len(t), 2)), bias] + 0.003 * rng.standard_normal((len(t), 3))
    acc = np.tile([0.0, 0.0, G], (len(t), 1)) + 0.03 * rng.standard_normal((len(t), 3))
    f = make_filter(EkfParams(model=model, use_mag=False))
    for k in range(len(t)):
        f.update_imu(t[k], gyr[k], acc[k])
        summed = f.state.rest_sum if model == 'orientation' else f.state.rest_cand
        assert summed[3] <= f.front.state.rest_time + 1e-9
    assert f.front.state.at_rest


@pytest.mark.parametrize('model', ['orientation_rate', 'rigid_body'])
def test_rest_updates_switched_off_during_a_candidate_leave_no_stale_sums(model):
    from orientation_estimator.core import make_filter
    rate = 100.0
    rng = np.random.default_rng(6)
    t = np.arange(400) / rate
    gyr = 0.003 * rng.standard_normal((400, 3))
    gyr[100:250] += 0.5                        # 1 s still, 1.5 s of rotation, still again
    acc = np.tile([0.0, 0.0, G], (400, 1)) + 0.03 * rng.standard_normal((400, 3))
    p = EkfParams(model=model, use_mag=False)
    f = make_filter(p)
    for k in range(400):
        if k in (90, 300):                     # off in the first candidate, on in the second
            f.set_params(dataclasses.replace(f.params, rest_updates=k == 300))
        f.update_imu(t[k], gyr[k], acc[k])
        assert f.state.rest_cand[3] <= f.front.state.rest_time + 1e-9


def test_covariance_stays_symmetric_positive_definite():
    rec = simulate(SimConfig(duration=30.0, seed=5))
    f = OrientationEKF(EkfParams())
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
        f.update_mag(rec.t[k], rec.mag[k])
        if k % 500 == 0:
            P = f.covariance()
            assert np.allclose(P, P.T)
            assert np.linalg.eigvalsh(P).min() > 0


def test_tapping_spikes_do_not_pull_the_estimate():
    rec = simulate(SimConfig(duration=40.0, seed=6))
    acc = rec.acc.copy()
    rng = np.random.default_rng(0)
    for k in range(400, len(acc), 100):          # a ~5 g tap every 0.5 s, 15 ms long
        acc[k:k + 3] += rng.normal(scale=30.0, size=3)
    late = rec.t > 15

    def rms(params, a):
        r = run_batch(params, rec.t, rec.gyr, a, rec.t, rec.mag)
        e = sim_error_deg(r, rec, late)
        return np.sqrt(np.mean(e ** 2)), e.max(), r

    clean, _, _ = rms(EkfParams(), rec.acc)
    # Defaults: taps enter the low-passed tilt signal (no rejection by |acc|, which biases the
    # tilt in fast translation; see the README). Stated bound: at most 3° RMS more, 6° worst.
    tapped, worst, _ = rms(EkfParams(), acc)
    assert tapped < clean + 3.0 and worst < 6.0
    # With acc_norm_tolerance the taps are rejected and cost almost nothing.
    gated, worst, r = rms(EkfParams(acc_norm_tolerance=20.0), acc)
    assert gated < clean + 0.5 and worst < 1.5
    assert r.counters[Reject.ACC_NORM] >= 0.6 * 3 * (len(acc) - 400) // 100


def test_magnetic_step_is_rejected():
    rec = simulate(SimConfig(duration=60.0, seed=7))
    mag = rec.mag.copy()
    step = (rec.t > 25) & (rec.t < 45)
    mag[step] += np.array([30e-6, -20e-6, 10e-6])   # a magnet near the sensor, in body frame
    r = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t, mag)
    assert r.counters[Reject.MAG_NORM] + r.counters[Reject.MAG_DIP] > 0.8 * step.sum()
    assert r.counters[Reject.MAG_GATE] > 0
    # Stated bound: 5° at worst during a 40 µT disturbance (69° without any rejection).
    assert sim_error_deg(r, rec, rec.t > 20).max() < 5.0
    assert sim_error_deg(r, rec, rec.t > 55).max() < 1.0     # and it recovers afterwards


def test_nan_samples_are_rejected_and_leave_the_state_alone():
    f = OrientationEKF(EkfParams(use_mag=False))
    for k in range(300):
        f.update_imu(0.01 * k, [0.0, 0.0, 0.0], [0.0, 0.0, G])
    before, _ = f.get_state()
    assert not f.update_imu(3.0, [math.nan, 0.0, 0.0], [0.0, 0.0, G])
    assert not f.update_imu(3.0, [0.0, 0.0, 0.0], [0.0, math.inf, G])
    assert not f.update_imu(2.5, [0.0, 0.0, 0.0], [0.0, 0.0, G])       # time backwards
    assert not f.update_imu(2.99, [0.0, 0.0, 0.0], [0.0, 0.0, G])      # duplicate stamp
    after, front = f.get_state()
    assert after.q == before.q and after.P == before.P and after.b == before.b
    assert front.counters[Reject.NON_FINITE] == 2
    assert front.counters[Reject.TIME_NOT_INCREASING] == 2
    assert not f.update_mag(3.0, [math.nan, 1e-5, 1e-5])


def test_gap_realigns_and_recovers():
    q = quat_from_axis_angle([1.0, 0.0, 0.0], 0.5)
    R = quat_to_matrix(q)
    f = OrientationEKF(EkfParams(use_mag=False))
    for k in range(300):
        f.update_imu(0.01 * k, [0.0, 0.0, 0.0], [0.0, 0.0, G])
    assert f.aligned
    a = R.T @ np.array([0.0, 0.0, G])
    f.update_imu(10.0, [0.0, 0.0, 0.0], a)                   # 7 s gap, sensor turned meanwhile
    assert f.status == Status.ALIGNING
    assert f.counters[Reject.GAP] == 1
    for k in range(1, 300):
        f.update_imu(10.0 + 0.01 * k, [0.0, 0.0, 0.0], a)
    assert f.aligned
    up = quat_to_matrix(f.quaternion()).T @ np.array([0.0, 0.0, 1.0])
    assert math.degrees(math.acos(min(1.0, up @ (R.T @ np.array([0, 0, 1.0]))))) < 0.5


def test_any_rate_and_missing_magnetometer():
    for rate in (50.0, 400.0, 1000.0):
        rec = simulate(SimConfig(duration=30.0, rate=rate, seed=8))
        keep = np.arange(0, len(rec.t), int(rate // 25))   # magnetometer at 25 Hz
        r = run_batch(EkfParams(), rec.t, rec.gyr, rec.acc, rec.t[keep], rec.mag[keep])
        assert np.sqrt(np.mean(sim_error_deg(r, rec, rec.t > 15) ** 2)) < 1.0, rate


def test_state_roundtrip_and_reset():
    f = OrientationEKF(EkfParams())
    rec = simulate(SimConfig(duration=5.0, seed=9))
    run_batch(f.params, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    st = f.get_state()
    g = OrientationEKF(EkfParams())
    g.set_state(st)
    assert np.array_equal(g.quaternion(), f.quaternion())
    assert np.array_equal(unpack_covariance(g.state.P), f.covariance())
    f.reset()
    assert f.status == Status.UNINITIALISED


def test_parameter_validation_names_the_key():
    with pytest.raises(KeyError, match='no_such'):
        EkfParams.from_dict({'no_such': 1.0})
    with pytest.raises(TypeError, match='use_mag'):
        EkfParams.from_dict({'use_mag': 1})
    with pytest.raises(ValueError, match='gyro_noise_density'):
        EkfParams.from_dict({'gyro_noise_density': -1.0})
    with pytest.raises(ValueError, match='tesla'):
        EkfParams.from_dict({'mag_reference_norm': 45.0})


# The same poses in NED (world x north, y east, z down), worked out by hand from where the
# body axes point: level (x east, y north, z up) has columns (0,1,0), (1,0,0), (0,0,-1): a
# half turn about the north-east diagonal; yawed 90° (x north, y west, z up) is a half turn
# about north; upside down (x east, y south, z down) is +90° about down.
NED_POSES = {
    'level': (0.0, S, S, 0.0),
    'yawed_90': (0.0, 1.0, 0.0, 0.0),
    'upside_down': (S, 0.0, 0.0, S),
}


@pytest.mark.parametrize('pose', sorted(NED_POSES))
def test_stationary_poses_ned_through_the_pipeline(pose):
    from bagtools import imu_raw, mag_raw
    from orientation_estimator.ros import cdr
    from orientation_estimator.ros.pipeline import Pipeline
    q_enu = np.array(POSES[pose])
    t, gyr, acc, (_, mag) = stationary(q_enu, n=1500)
    outs = {}
    for frame in ('enu', 'ned'):
        p = Pipeline({'world_frame': frame})
        out = None
        for k in range(len(t)):
            ns = 1_700_000_000_000_000_000 + int(t[k] * 1e9)
            out = p.on_imu(imu_raw(ns, 'imu', gyr[k], acc[k])) or out
            p.on_mag(mag_raw(ns, 'imu', mag[k]))
        outs[frame] = cdr.decode_imu_orientation(out[0])
    _, q, cov = outs['ned']
    assert math.degrees(quat_angle_between(q, NED_POSES[pose])) < 0.05
    # The covariance about NED's axes is the ENU one with x and y swapped and z negated:
    # C_ned = T C_enu Tᵀ, T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]] (exact: a signed permutation).
    C_enu = np.reshape(outs['enu'][2], (3, 3))
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    assert np.array_equal(np.reshape(cov, (3, 3)), T @ C_enu @ T.T) and C_enu[0, 0] > 0


def test_ned_covariance_is_the_enu_one_in_ned_axes_while_moving():
    # In motion the tilt and heading errors correlate, so a sign slip in the swap shows.
    from bagtools import imu_raw, mag_raw
    from orientation_estimator.ros import cdr
    from orientation_estimator.ros.pipeline import Pipeline
    rec = simulate(SimConfig(duration=12.0, seed=5))
    T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    pipes = {f: Pipeline({'world_frame': f}) for f in ('enu', 'ned')}
    n = 0
    for k in range(len(rec.t)):
        ns = 1_700_000_000_000_000_000 + int(round(rec.t[k] * 1e9))
        out = {f: p.on_imu(imu_raw(ns, 'imu', rec.gyr[k], rec.acc[k])) for f, p in pipes.items()}
        for p in pipes.values():
            p.on_mag(mag_raw(ns, 'imu', rec.mag[k]))
        enu, ned = (np.reshape(cdr.decode_imu_orientation(out[f][0])[2], (3, 3))
                    for f in ('enu', 'ned'))
        if enu[0, 0] < 0:                              # not aligned yet: -1 marks it
            continue
        assert np.array_equal(ned, T @ enu @ T.T)
        n += abs(enu[0, 2]) > 1e-9 and abs(enu[1, 2]) > 1e-9
    assert n > 500


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate', 'rigid_body'])
def test_heading_scale_noise_widens_the_heading_alone_by_its_rate(model):
    # heading_scale_noise adds q_h |ω|² dt to the heading's variance each step and nothing to
    # the tilt's: the same rotation with and without it, gyroscope only after the alignment.
    from orientation_estimator.core import make_filter
    w, dt, n = np.array([0.3, -0.5, 1.2]), 0.005, 400
    grown = {}
    for hs in (0.0, 0.01):
        f = make_filter(EkfParams(model=model, use_mag=False, heading_scale_noise=hs))
        t = 0.0
        for _ in range(400):
            f.update_imu(t, (0.0, 0.0, 0.0), (0.0, 0.0, G))
            t += dt
        assert f.front.state.status == Status.RUNNING
        v0 = np.array(f.attitude_variances())
        for _ in range(n):
            f.update_imu(t, tuple(w), None)
            t += dt
        grown[hs] = np.array(f.attitude_variances()) - v0
    extra = grown[0.01] - grown[0.0]
    expected = 0.01 ** 2 * float(w @ w) * dt * n
    assert abs(extra[2] / expected - 1.0) < 0.02          # the rate models' ω settles first
    assert np.all(np.abs(extra[:2]) < 1e-6 * expected)


def test_rate_models_hold_up_in_fast_motion_at_low_rates():
    """The rate-state models keep up with the default model in fast motion at low rates.

    Fast hand-held motion (8 rad/s; the lever arm accelerates the sensor) at 100 Hz and 40 Hz,
    and fast rotation alone at 40 Hz, 6D, against the default model (gyroscope as input). Two
    things made them fall behind (the ratios of inclination errors here before and after; 2σ
    coverage of the tilt errors):

    - ``orientation_rate``'s tilt low-pass lost each step's gyroscope correction from its
      memory (3.0, 6.2 and 4.0 times; 47 % inside 2σ at 40 Hz);
    - then ``F``'s ``δθ``-``δω`` block took ``R_wb`` at the step's end, not mid-step:
      ``orientation_rate`` 1.08, 2.4 and 4.1 times, ``rigid_body`` 1.4, 5.7 and 10 times;
      now 1.03-1.06 and 0.95-1.9 times.
    """
    arm = (0.10, 0.03, 0.06)
    for rate, lever in ((100.0, arm), (40.0, arm), (40.0, (0.0, 0.0, 0.0))):
        rec = simulate(SimConfig(duration=40.0, seed=1, rate=rate, lever_arm=lever,
                                 max_rate=8.0))
        moving = ~rec.at_rest
        incl, cover = {}, {}
        for model in ('orientation', 'orientation_rate', 'rigid_body'):
            r = run_batch(EkfParams(model=model, use_mag=False), rec.t, rec.gyr, rec.acc)
            incl[model] = broad_metrics(r.q, rec.q_true, moving, remove_heading=True)[
                'inclination']
            cover[model] = inclination_within_2sigma(r.q, rec.q_true, r.cov[:, :2, :2], moving)
        assert incl['orientation_rate'] < 1.3 * incl['orientation'], (rate, lever, incl)
        assert incl['rigid_body'] < 2.5 * incl['orientation'], (rate, lever, incl)
        assert min(cover.values()) > 0.9, (rate, lever, cover)


@pytest.mark.parametrize('model, mean_min, min_min',
                         [('orientation_rate', 0.9, 0.8), ('rigid_body', 0.85, 0.7)])
def test_rate_models_stand_still_updates_yield_to_a_motion_that_starts_slowly(
        model, mean_min, min_min):
    """The stand-still pseudo-measurements are skipped when the rate's innovation says it moves.

    A motion that starts smoothly stays under the stand-still detector's thresholds for a
    while; holding the rate at 0 then made the rate models overconfident. With the noise
    matched to the simulation (as ``bench/nees.py``), their 2σ held, on these seeds, 78-90 %
    of ``orientation_rate``'s tilt errors (mean 84 %) and 4-74 % of ``rigid_body``'s (mean
    50 %, translating); with the gate 84-99 % (94 %) and 74-100 % (93 %).
    """
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
    from nees import matched_params
    cover = []
    for seed in range(1000, 1006):
        cfg = SimConfig(duration=30.0, seed=seed,
                        translation=1.0 if model == 'rigid_body' else 0.0)
        rec = simulate(cfg)
        r = run_batch(matched_params(model, cfg), rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
        running = r.status == Status.RUNNING
        cover.append(inclination_within_2sigma(r.q, rec.q_true, r.cov[:, :2, :2], running))
    assert np.mean(cover) > mean_min and min(cover) > min_min, cover


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate', 'rigid_body'])
def test_samples_without_acceleration_do_not_reset_the_stand_still_detector(model):
    # Review21: the core took a missing acceleration as zeros, which reset the rest; with 2 % of
    # such samples no rest was found (no bias read-off) and rigid_body aligned at 31 s, not
    # 1.6 s; with 5 % it never did.
    rec = simulate(SimConfig(duration=40.0, seed=1, rate=100.0))
    drop = np.random.default_rng(0).random(len(rec.t)) < 0.05
    f = make_filter(EkfParams(model=model, use_mag=False))
    rest, aligned_at = 0, None
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], None if drop[k] else rec.acc[k])
        rest += f.at_rest
        if aligned_at is None and f.aligned:
            aligned_at = rec.t[k]
    assert rest > 300 and aligned_at is not None and aligned_at < 3.0, (rest, aligned_at)


def test_rate_model_low_pass_bookkeeping_when_the_accelerometer_is_not_fused():
    # The tilt low-pass is moved by the gyroscope rows' correction on every step, also when
    # the accelerometer sample is rejected (norm test) and no low-passed sample is fused
    # (review21: the old end-of-step rule there gave 0.445° against 0.367°).
    rec = simulate(SimConfig(duration=40.0, seed=1, rate=100.0, lever_arm=(0.10, 0.03, 0.06),
                             max_rate=4.0))
    moving = ~rec.at_rest
    incl = {}
    for model in ('orientation', 'orientation_rate'):
        r = run_batch(EkfParams(model=model, use_mag=False, acc_norm_tolerance=1.0), rec.t,
                      rec.gyr, rec.acc)
        assert r.counters[Reject.ACC_NORM] > 0.1 * len(rec.t)
        incl[model] = broad_metrics(r.q, rec.q_true, moving, remove_heading=True)['inclination']
    assert incl['orientation_rate'] < 1.1 * incl['orientation'], incl
