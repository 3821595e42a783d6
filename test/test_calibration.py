"""Calibration on simulated data with known distortions; calibrate and tune end to end."""

import json

import numpy as np
import pytest
import yaml

from bagtools import write_sim_bag
from orientation_estimator.tools import calibrate as cal_cli
from orientation_estimator.tools.bagio import read_recording
from orientation_estimator.core.calibration import (allan_deviation,
                                                    direction_coverage, fit_ellipsoid,
                                                    positive_factor,
                                                    gyro_bias_at_rest, noise_from_allan,
                                                    rest_segments, true_runs)
from orientation_estimator.core import EkfParams, run_batch
from orientation_estimator.core.soft_iron import BodyEllipsoidTest
from orientation_estimator.core.rotation import quat_angle_between
from orientation_estimator.ros.params import load_params_file
from orientation_estimator.tools.sim import SimConfig, simulate

B = np.array([12e-6, -8e-6, 20e-6])                           # hard iron, T
S = np.array([[1.05, 0.02, -0.01], [0.02, 0.97, 0.03], [-0.01, 0.03, 1.01]])   # soft iron


@pytest.fixture(scope='module', params=[0, 2, 4, 6])
def tumbling(request):
    # Seeds 0, 4 and 6 failed before the fit held the radius fixed while solving: with the
    # radius and A both free the solver shrank them to zero and past it (negative radius).
    return simulate(SimConfig(duration=120.0, seed=request.param, max_rate=2.0))


def distort(mag):
    return mag @ np.linalg.inv(S).T + B                      # raw = S⁻¹ m + b


def test_ellipsoid_recovers_hard_and_soft_iron(tumbling):
    fit = fit_ellipsoid(distort(tumbling.mag))
    norm = np.linalg.norm(tumbling.mag[0])
    assert np.linalg.norm(fit.offset - B) < 0.01 * norm                       # within 1%
    A_true = S / np.cbrt(np.linalg.det(S))
    assert np.abs(fit.matrix - A_true).max() < 0.02 * np.abs(A_true).max()   # within 2%
    assert fit.rms_after < 0.2 * fit.rms_before
    assert fit.radius > 0
    assert fit.coverage > 0.6


def test_accelerometer_fit_with_known_radius():
    rng = np.random.default_rng(2)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    bias = np.array([0.1, -0.2, 0.15])
    scale = np.diag([1.02, 0.98, 1.01])
    raw = (u * 9.80665) @ np.linalg.inv(scale).T + bias + rng.normal(scale=0.01, size=u.shape)
    fit = fit_ellipsoid(raw, radius=9.80665)
    assert np.abs(fit.offset - bias).max() < 0.01
    assert np.abs(fit.matrix - scale).max() < 0.005


def test_coverage_of_one_direction_is_small():
    v = np.tile([1.0, 0.0, 0.0], (100, 1)) + 0.01 * np.random.default_rng(0).normal(size=(100, 3))
    assert direction_coverage(v) < 0.1          # a few bins around one direction


def test_rest_detection_and_gyro_bias(tumbling):
    rest = rest_segments(tumbling.t, tumbling.gyr, tumbling.acc, gyro_threshold=0.05)
    # Motions start and end smoothly: no sample turning faster than twice the threshold is rest.
    moving = np.linalg.norm(tumbling.omega_true, axis=1) > 2 * 0.05
    assert rest.any() and not rest[moving].any()
    b, se = gyro_bias_at_rest(tumbling.gyr, rest)
    assert np.abs(b - np.array(tumbling.config.gyro_bias)).max() < 4 * se.max() + 1e-4


def test_allan_noise_density_within_10_percent():
    rate, n_dens = 200.0, 0.004                  # rad/s/√Hz
    rng = np.random.default_rng(4)
    white = rng.normal(scale=n_dens * np.sqrt(rate), size=(int(rate * 1800), 3))
    walk = np.cumsum(rng.normal(scale=1e-5 / np.sqrt(rate), size=white.shape), axis=0)
    tau, adev = allan_deviation(white + walk, rate)
    for k in range(3):
        dens, inst = noise_from_allan(tau, adev[:, k])
        assert abs(dens / n_dens - 1) < 0.10
        assert 0 < inst < dens


def test_online_ellipsoid_fit_and_calibration_parameters(tumbling):
    raw = distort(tumbling.mag)
    # The online test's linear fit (pulled towards the sphere) on a minute, 10 samples per s.
    sub = raw[:int(60 * tumbling.config.rate):int(tumbling.config.rate / 10)] * 1e6
    b, A = BodyEllipsoidTest._fit(sub)
    norm = np.linalg.norm(tumbling.mag[0]) * 1e6
    assert np.linalg.norm(b - B * 1e6) < 0.03 * norm
    A_true = S / np.cbrt(np.linalg.det(S))
    assert np.abs(A - A_true).max() < 0.02
    # Without calibration the distorted field is rejected or misleads; with it, it works, and
    # so does the online correction once it has seen the field for a while.
    t = tumbling.t
    off = dict(mag_hard_iron_online=False, mag_soft_iron_online=False)
    plain = run_batch(EkfParams(**off), t, tumbling.gyr, tumbling.acc, t, raw)
    calib = run_batch(EkfParams(mag_hard_iron=tuple(B), mag_soft_iron=tuple(S.reshape(-1)),
                                **off), t, tumbling.gyr, tumbling.acc, t, raw)
    online = run_batch(EkfParams(), t, tumbling.gyr, tumbling.acc, t, raw)
    sphere = run_batch(EkfParams(mag_soft_iron_online=False), t, tumbling.gyr, tumbling.acc, t,
                       raw)

    def rms(r, after=20.0):
        e = np.degrees([quat_angle_between(a, b) for a, b in zip(r.q, tumbling.q_true)])
        return np.sqrt(np.mean(e[t > after] ** 2))
    assert rms(calib) < 1.0 < rms(plain)
    # The sphere alone leaves the soft iron: 2.3-6.4° on these seeds; the ellipsoid 0.21-1.38°.
    assert rms(online, 60.0) < 1.5 < rms(sphere, 60.0)


def test_calibrate_writes_a_params_file_that_loads(tmp_path, capsys):
    cfg = SimConfig(duration=90.0, seed=5, max_rate=2.0)
    bag = write_sim_bag(tmp_path / 'cal', cfg)
    rec = read_recording(bag)
    assert len(rec.mag) == len(rec.t_imu)
    out = tmp_path / 'cal.yaml'
    assert cal_cli.main([str(bag), '--output', str(out), '--plot', str(tmp_path / 'c.png'),
                         '--allan', str(tmp_path / 'a.png')]) == 0
    text = capsys.readouterr()
    assert 'residual RMS' in text.out and 'gyro bias at rest' in text.out
    values = load_params_file(out)
    assert np.allclose(values['gyro_bias_init'], cfg.gyro_bias, atol=1e-3)
    # No iron simulated: the raw field lies on a sphere, so no magnetometer fit is written.
    assert 'mag_hard_iron' not in values and 'looks calibrated' in text.err
    assert (tmp_path / 'c.png').stat().st_size > 5000
    assert (tmp_path / 'a.png').stat().st_size > 5000
    raw = yaml.safe_load(out.read_text())
    # the sensor's noise is reported, not written (review ux22 M5: set as the filter's noise
    # figures it made BROAD worse)
    assert set(raw['/**']['ros__parameters']) == {'gyro_bias_init'}
    assert 'not written' in text.out and f"wrote {tmp_path / 'a.png'}" in text.out
    # Forced (factor 1), the fit of the calibrated field is written and nearly the identity.
    assert cal_cli.main([str(bag), '--output', str(out), '--mag-min-improvement', '1']) == 0
    assert np.linalg.norm(load_params_file(out)['mag_hard_iron']) < 0.01 * 48e-6


def test_calibrate_writes_the_iron_of_a_sensor_that_needs_it(tmp_path, capsys):
    cfg = SimConfig(duration=90.0, seed=5, max_rate=2.0, hard_iron=(3e-6, -2e-6, 1e-6))
    out = tmp_path / 'cal.yaml'
    assert cal_cli.main([str(write_sim_bag(tmp_path / 'cal', cfg)), '--output', str(out)]) == 0
    capsys.readouterr()
    values = load_params_file(out)
    assert np.linalg.norm(np.array(values['mag_hard_iron']) - cfg.hard_iron) < 0.3e-6
    with pytest.raises(SystemExit):
        cal_cli.main([str(tmp_path / 'cal'), '--mag-min-improvement', '0.5'])


@pytest.mark.broad
@pytest.mark.slow
def test_calibrate_on_broad(broad_dir, tmp_path, capsys):
    trial = broad_dir / '01_undisturbed_slow_rotation_A'
    side = json.loads(trial.with_suffix('.json').read_text())
    out = tmp_path / 'cal.yaml'
    assert cal_cli.main([str(trial), '--output', str(out)]) == 0
    text = capsys.readouterr()
    values = load_params_file(out)
    # The bias read off at rest is the sidecar's rest mean (BROAD's own check).
    assert np.allclose(values['gyro_bias_init'], side['checks']['gyr_mean_rest_rad_s'],
                       atol=5e-4)
    # A calibrated magnetometer in a lab: the fit lowers the residual 1.27 times only (written,
    # it turned this trial's heading from 1.53° to 2.68°): not written, with the reason.
    assert 'mag_hard_iron' not in values and 'looks calibrated' in text.err
    assert 'residual RMS' in text.out
    # One pose at rest only: the accelerometer fit is refused with a warning.
    assert 'accelerometer calibration skipped' in text.err
    # An attached magnet for part of the trial: no single ellipsoid, no magnetometer fit.
    out2 = tmp_path / 'cal32.yaml'
    assert cal_cli.main([str(broad_dir / '32_disturbed_attached_magnet_1cm'),
                         '--output', str(out2)]) == 0
    assert 'do not lie on one ellipsoid' in capsys.readouterr().err
    assert 'mag_hard_iron' not in load_params_file(out2)


def test_an_indefinite_solution_is_taken_as_its_positive_factor():
    # The old fit ended on such matrices (eigenvalues -1.07, -0.87, 1.07: review19).
    rng = np.random.default_rng(3)
    V = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    A = V @ np.diag([-1.07, -0.87, 1.07]) @ V.T
    P = positive_factor(A)
    v = rng.normal(size=(50, 3))
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.allclose(np.linalg.norm(v @ P.T, axis=1), np.linalg.norm(v @ A.T, axis=1))


def test_rest_segments_keep_a_noisy_rest_whole():
    # ux22 L10: a 40 s rest with 0.01 rad/s of per-sample gyro noise (norm of three axes above
    # the 0.035 rad/s threshold now and then) was cut into 6 pieces of 1.5-3 s (15 s of the
    # 40 s in all) by a per-sample test, so calibrate --allan read a "bias instability" off 3 s.
    rate = 200.0
    rng = np.random.default_rng(3)
    n = int(40 * rate)
    t = np.arange(n) / rate
    gyr = rng.normal(scale=0.01, size=(n, 3)) + [0.002, -0.001, 0.0005]
    acc = rng.normal(scale=0.02, size=(n, 3)) + [0.0, 0.0, 9.81]
    assert (np.linalg.norm(gyr - gyr.mean(0), axis=1) > 0.035).sum() > 10
    runs = true_runs(rest_segments(t, gyr, acc))
    assert len(runs) == 1 and runs[0][1] - runs[0][0] > 0.97 * n, runs
    # A real motion in the middle still ends the rest.
    gyr[n // 2:n // 2 + 200, 2] += 0.5
    runs = true_runs(rest_segments(t, gyr, acc))
    assert len(runs) == 2, runs


@pytest.mark.parametrize('bias', [0.04, 0.06, 0.15])
def test_calibrate_reads_a_gyro_bias_above_the_rest_threshold(tmp_path, capsys, bias):
    # ux23 M6: rests were required to have a mean rate below 0.035 rad/s, and the mean at rest
    # is the bias: 0.04 and 0.06 rad/s gave "no stand-still segment found"
    bag = write_sim_bag(tmp_path / 'b', SimConfig(duration=40.0, seed=7,
                                                  gyro_bias=(bias, 0.0, 0.0)))
    out = tmp_path / 'c.yaml'
    assert cal_cli.main([str(bag), '--output', str(out)]) == 0
    cap = capsys.readouterr()
    assert 'gyro bias at rest' in cap.out and 'more than 2°/s' in cap.err, cap
    assert np.allclose(load_params_file(out)['gyro_bias_init'], [bias, 0.0, 0.0], atol=1e-3)


def test_rests_above_the_plausible_bias_are_a_turn():
    # a steady turn at 0.3 rad/s about the vertical varies neither rate nor acceleration
    t = np.arange(0.0, 10.0, 0.005)
    gyr = np.tile([0.0, 0.0, 0.3], (len(t), 1))
    acc = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    assert not rest_segments(t, gyr, acc).any()
    assert rest_segments(t, gyr * 0.5, acc)[100:-100].all()     # 0.15 rad/s: a plausible bias


def test_calibrate_writes_the_reference_fits_bias_without_a_rest(tmp_path, capsys):
    # ux23 M6: with --reference and no stand-still, the fit's constant bias was not written
    bias = (0.05, -0.02, 0.01)
    bag = write_sim_bag(tmp_path / 'b', SimConfig(duration=40.0, seed=2, max_rate=2.0,
                                                  first_rest=0.0, rest_every=0.0,
                                                  gyro_scale=(0.01,) * 3, gyro_bias=bias))
    out = tmp_path / 'c.yaml'
    assert cal_cli.main([str(bag), '--output', str(out), '--reference',
                         '/ground_truth/orientation']) == 0
    cap = capsys.readouterr()
    assert 'gyro bias from the reference fit' in cap.out, cap
    p = load_params_file(out)
    g = np.reshape(p['gyro_matrix'], (3, 3))
    assert np.allclose(p['gyro_bias_init'], g @ bias, atol=2e-3), (p['gyro_bias_init'], g @ bias)


@pytest.mark.broad
def test_allan_rest_leaves_the_motion_onset_out(broad_dir):
    # review23: calibrate --allan read BROAD 14's gyro white noise off the whole detected rest,
    # whose end reaches into the motion's onset: ending it 0.1 s later raised the y figure by
    # 22 %. longest_rest now cuts REST_MARGIN off each end, so that 0.1 s changes nothing.
    from orientation_estimator.tools.bagio import read_recording
    from orientation_estimator.tools.calibrate import longest_rest
    rec = read_recording(broad_dir / '14_undisturbed_slow_translation_with_breaks_B')
    seg = longest_rest(rec)
    rate = 1.0 / float(np.median(np.diff(rec.t_imu)))

    def white(a, b):
        x = rec.gyr[a:b]
        tau, ad = allan_deviation(x - x.mean(axis=0), rate)
        return np.array([noise_from_allan(tau, ad[:, k])[0] for k in range(3)])
    used = white(seg.start, seg.stop)
    later = white(seg.start, seg.stop + int(0.1 * rate))
    assert np.abs(later / used - 1).max() < 0.02, (used, later)


def _turn_then_rest(seed):
    """Return 30 s of a steady 0.08 rad/s turn about the vertical, then a 10 s rest (200 Hz).

    ``(rng, rate, bias, t, gyr, acc, q_true)``; the rng goes on from where the data left it.
    """
    from orientation_estimator.core.rotation import quat_from_rotvec_batch
    rng = np.random.default_rng(seed)
    rate, bias, w = 200.0, np.array([0.01, 0.0, 0.0]), 0.08
    n1, n2 = int(30 * rate), int(10 * rate)
    t = np.arange(n1 + n2) / rate
    gyr = bias + rng.normal(scale=0.005, size=(n1 + n2, 3))
    gyr[:n1, 2] += w
    acc = np.tile([0.0, 0.0, 9.81], (n1 + n2, 1)) + rng.normal(scale=0.02, size=(n1 + n2, 3))
    yaw = np.where(t < 30.0, w * t, w * 30.0)
    q = quat_from_rotvec_batch(np.stack([0 * yaw, 0 * yaw, yaw], axis=1))
    return rng, rate, bias, t, gyr, acc, q


def test_a_slow_steady_turn_is_not_read_as_the_bias_when_a_reference_shows_it():
    # review23b: 30 s of a steady 0.08 rad/s turn about the vertical beside a 10 s rest: the
    # accelerometer is still and the gyroscope steady, so the detector took the turn for a
    # rest and wrote a bias of 0.08 rad/s about z. The reference turns there: not a rest.
    from orientation_estimator.tools.bagio import ImuRecording
    from orientation_estimator.tools.calibrate import calibrate
    rng, rate, bias, t, gyr, acc, q = _turn_then_rest(1)
    rec = ImuRecording(t_imu=t, gyr=gyr, acc=acc)
    # without a reference the turn is read as a rest (warned about: 2°/s)
    warnings = []
    assert abs(calibrate(rec, warn=warnings.append)['params']['gyro_bias_init'][2]) > 0.03
    rec.t_gt, rec.q_gt = t[::2], q[::2]                  # a 100 Hz reference
    warnings = []
    b = calibrate(rec, warn=warnings.append)['params']['gyro_bias_init']
    assert np.abs(np.array(b) - bias).max() < 0.002, b
    assert any('not a rest' in m for m in warnings), warnings


def test_the_reference_turning_check_keeps_to_the_references_time_span_and_stamp_order():
    # review23c: reference_turning held the reference's last speed past its end (np.interp's
    # edge value), so a reference that ended in a turn took every later rest: the 10 s rest
    # after a reference that stops at 29 s was dropped and no bias read at all. Its samples
    # in bag order (not stamp order) went to np.interp unsorted: no bias read either.
    from orientation_estimator.tools.bagio import ImuRecording
    from orientation_estimator.tools.calibrate import calibrate
    rng, rate, bias, t, gyr, acc, q = _turn_then_rest(2)
    shuffled = np.arange(0, len(t), 2)[rng.permutation(len(t) // 2)]   # 100 Hz
    for sel in (slice(0, int(29 * rate), 2), shuffled):
        rec = ImuRecording(t_imu=t, gyr=gyr, acc=acc)
        rec.t_gt, rec.q_gt = t[sel], q[sel]
        b = calibrate(rec, warn=lambda m: None)['params'].get('gyro_bias_init')
        assert b is not None and np.abs(np.array(b) - bias).max() < 0.002, b


def test_the_bias_read_at_rest_is_written_of_the_corrected_rate(tmp_path):
    # audit24: gyro_bias_init written as the raw rate's bias beside a gyro_matrix (the filter
    # subtracts it from the corrected rate) passed every test: the one test of it had no rest
    bias = np.array([0.1, -0.08, 0.05])
    cfg = SimConfig(duration=25.0, rate=100.0, seed=2, max_rate=2.0, gyro_scale=(0.03,) * 3,
                    gyro_bias=tuple(bias))
    bag = write_sim_bag(tmp_path / 'b', cfg)
    out = tmp_path / 'c.yaml'
    assert cal_cli.main([str(bag), '--output', str(out), '--reference',
                         '/ground_truth/orientation']) == 0
    p = load_params_file(out)
    g = np.reshape(p['gyro_matrix'], (3, 3))
    assert abs(np.trace(g) / 3.0 - 1.0 / 1.03) < 2e-3, g
    assert np.abs(np.asarray(p['gyro_bias_init']) - g @ bias).max() < 5e-4, p['gyro_bias_init']


def test_calibrate_fits_the_accelerometer_to_the_gravity_it_is_given():
    # audit24: calibrate --gravity could be ignored (the fit's radius held at 9.80665) unseen
    from orientation_estimator.tools.bagio import ImuRecording
    sim = simulate(SimConfig(duration=30.0, rate=50.0, seed=5, max_rate=2.0))
    rec = ImuRecording(sim.t, sim.gyr, sim.acc)
    fits = [cal_cli.calibrate(rec, gravity, warn=lambda m: None)['fits']['acc']
            for gravity in (9.80665, 9.7)]
    assert np.allclose(fits[1].matrix, fits[0].matrix * 9.7 / 9.80665, rtol=1e-3)
