"""The disturbance simulator against independent oracles (scipy, closed-form fields)."""

import dataclasses
import json

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.spatial.transform import Rotation

from orientation_estimator.core.rotation import quat_zoh_step
from orientation_estimator.tools import sim
from orientation_estimator.tools.sim import EARTH_FIELD_ENU, SimConfig, dipole_field, simulate


def coning(t):
    """Return a coning body rate (rad/s): the axis turns, so ZOH with the mean rate is inexact."""
    t = np.atleast_1d(t)
    return np.stack((2.0 * np.cos(2 * np.pi * 3 * t), 2.0 * np.sin(2 * np.pi * 3 * t),
                     0.5 + 0 * t), axis=1)


def test_fine_integration_matches_scipy_and_is_not_the_filters_zoh_step():
    rate, n = 100.0, 200
    t = np.arange(n) / rate

    def ode(tt, q):
        w = coning(tt)[0]
        p = np.array([0.0, *w])
        return 0.5 * np.array([q[0] * p[0] - q[1:] @ p[1:],
                               *(q[0] * p[1:] + p[0] * q[1:] + np.cross(q[1:], p[1:]))])

    ref = solve_ivp(ode, (0, t[-1]), [1.0, 0, 0, 0], t_eval=t, rtol=1e-12, atol=1e-12).y.T
    q, w_mean = sim.integrate(coning, t, 1 / rate, np.array([1.0, 0, 0, 0]))
    err = Rotation.from_quat(ref[:, [1, 2, 3, 0]]).inv() * Rotation.from_quat(q[:, [1, 2, 3, 0]])
    assert err.magnitude().max() < 1e-5
    for k in (1, 57, 199):                       # the gyroscope: the mean rate of each period
        exact = [quad(lambda s: coning(s)[0, i], t[k - 1], t[k])[0] * rate for i in range(3)]
        assert np.allclose(w_mean[k], exact, atol=1e-4)
    zoh = [q[0]]
    for k in range(1, n):
        zoh.append(quat_zoh_step(zoh[-1], w_mean[k], 1 / rate))
    zoh = np.array(zoh)
    e2 = Rotation.from_quat(ref[:, [1, 2, 3, 0]]).inv() * Rotation.from_quat(zoh[:, [1, 2, 3, 0]])
    assert e2.magnitude().max() > 20 * err.magnitude().max()   # the truth is not the filter's


def test_dipole_field_on_axis_and_equator():
    m = 2.0                                          # A·m² along z at the origin
    d = ((0.0, 0.0, 0.0, 0.0, 0.0, m),)
    p = np.array([[0.0, 0.0, 0.4], [0.4, 0.0, 0.0]])
    b = dipole_field(p, d)
    assert np.allclose(b[0], [0, 0, 1e-7 * 2 * m / 0.4 ** 3])
    assert np.allclose(b[1], [0, 0, -1e-7 * m / 0.4 ** 3])


def test_hard_iron_appears_at_its_time_and_a_sphere_explains_it():
    h = np.array([15e-6, -5e-6, 8e-6])
    rec = simulate(SimConfig(duration=40.0, seed=2, hard_iron=tuple(h), iron_start=20.0,
                             mag_noise=0.0))
    earth = np.linalg.norm(EARTH_FIELD_ENU)
    before, after = rec.t < 20.0, rec.t >= 20.0
    assert np.allclose(np.linalg.norm(rec.mag[before], axis=1), earth, rtol=1e-9)
    assert np.allclose(np.linalg.norm(rec.mag[after] - h, axis=1), earth, rtol=1e-9)
    assert np.ptp(np.linalg.norm(rec.mag[after], axis=1)) > 1e-5    # the norm follows attitude
    assert not rec.mag_disturbed[before].any() and rec.mag_disturbed[after].all()


def test_disturbances_leave_the_trajectory_alone_and_taps_touch_only_the_sensors():
    base = SimConfig(duration=20.0, seed=4)
    clean = simulate(base)
    dist = simulate(dataclasses.replace(base, tap_rate=1.0, mag_spike_rate=0.5,
                                        vibration_amplitude=3.0, gyro_bias_walk=1e-3))
    assert np.array_equal(clean.q_true, dist.q_true)
    d = np.linalg.norm(dist.acc - clean.acc, axis=1)
    assert d.max() > 20.0 and np.median(d) < 4.0           # tap peaks over a 3 m/s² vibration
    walk = simulate(dataclasses.replace(base, gyro_bias_walk=1e-3)).gyr - clean.gyr
    steps = np.diff(walk, axis=0)                          # the bias walk, nothing else
    assert abs(steps.std() / (1e-3 * np.sqrt(1 / base.rate)) - 1) < 0.05


def test_vibration_is_at_its_frequency():
    rec = simulate(SimConfig(duration=10.0, seed=1, max_rate=0.0, vibration_amplitude=2.0,
                             vibration_frequency=31.0, acc_noise=0.0))
    a = rec.acc - rec.acc.mean(axis=0)
    spec = np.abs(np.fft.rfft(np.linalg.norm(a, axis=1) * np.sign(a[:, 0] + 1e-12)))
    f = np.fft.rfftfreq(len(a), 1 / rec.config.rate)
    assert abs(f[np.argmax(spec)] - 31.0) < 0.5


def test_simulate_writes_the_disturbances_into_the_bag(tmp_path):
    from orientation_estimator.tools.bagio import read_recording
    from orientation_estimator.tools.simulate import main
    out = tmp_path / 'dist'
    assert main([str(out), '--duration', '3', '--translation', '0', '--hard-iron', '1e-5', '0',
                 '0', '--iron-start', '1.5', '--dipole', '0.5', '0', '0', '0', '0', '1',
                 '--tap-rate', '2']) == 0
    side = json.loads((tmp_path / 'dist.json').read_text())['config']
    assert side['hard_iron'] == [1e-5, 0, 0] and side['dipoles'] == [[0.5, 0, 0, 0, 0, 1]]
    cfg = SimConfig(**{k: tuple(map(tuple, v)) if k == 'dipoles' else
                       tuple(v) if isinstance(v, list) else v for k, v in side.items()})
    rec, bag = simulate(cfg), read_recording(out)
    assert np.allclose(bag.mag, rec.mag) and np.allclose(bag.acc, rec.acc)


def test_a_lever_arm_accelerates_the_sensor_as_its_world_position_says():
    # The specific force of a sensor 0.3 m from the translating point, checked against the second
    # difference of its world position p + R r (which the simulator never computes that way);
    # the truth is the sensor's, and a dipole is felt where the sensor is.
    r = np.array([0.3, -0.1, 0.2])
    dip = ((0.5, 0.0, 0.0, 0.0, 0.0, 1.0),)
    base = SimConfig(duration=12.0, rate=400.0, seed=3, translation=0.5, max_rate=3.0,
                     acc_noise=0.0, gyro_noise=0.0, mag_noise=0.0, dipoles=dip)
    plain = simulate(base)
    rec = simulate(dataclasses.replace(base, lever_arm=tuple(r)))
    assert np.array_equal(plain.q_true, rec.q_true) and np.array_equal(plain.gyr, rec.gyr)
    R = Rotation.from_quat(rec.q_true[:, [1, 2, 3, 0]]).as_matrix()
    p = plain.p_true + R @ r
    assert np.allclose(rec.p_true, p, atol=1e-12)
    dt = 1.0 / base.rate
    a_w = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt ** 2
    assert np.abs(np.gradient(p, dt, axis=0) - rec.v_true)[1:-1].max() < 0.01
    assert np.abs(a_w - rec.a_true[1:-1]).max() < 0.02
    expected = np.einsum('nji,nj->ni', R[1:-1], a_w + np.array([0.0, 0.0, sim.GRAVITY_SIM]))
    err = np.linalg.norm(rec.acc[1:-1] - expected, axis=1)
    lever = np.linalg.norm(rec.acc - plain.acc, axis=1)
    assert lever.max() > 3.0                       # the lever arm's own part is large ...
    assert err.max() < 0.02 * lever.max()          # ... and it is the position's
    field_w = EARTH_FIELD_ENU + dipole_field(p, dip)
    assert np.abs(rec.mag - np.einsum('nji,nj->ni', R, field_w)).max() < 1e-15
    assert np.abs(rec.mag - plain.mag).max() > 1e-7


def test_simulate_takes_teslas_in_scientific_notation(tmp_path):
    # Review ux22 L9: argparse took -6e-6 for an option ("expected 3 arguments").
    import json
    from orientation_estimator.tools.simulate import main as simulate_main
    out = tmp_path / 'sim'
    assert simulate_main([str(out), '--duration', '2', '--hard-iron', '10e-6', '-6e-6',
                          '4e-6']) == 0
    side = json.loads(out.with_suffix('.json').read_text())
    assert json.dumps(side).count('-6e-06') >= 1, side


def test_simulate_refuses_a_magnetometer_rate_it_would_not_write(tmp_path, capsys):
    # audit24: --mag-rate 150 at 200 Hz was written at 200 Hz (every IMU sample), 80 at 100 Hz
    from rosbags.rosbag2 import Reader
    from orientation_estimator.tools.simulate import main as simulate_main
    for rate in ('150', '80'):
        with pytest.raises(SystemExit) as exc:
            simulate_main([str(tmp_path / f'sim{rate}'), '--duration', '1', '--mag-rate', rate])
        assert exc.value.code == 2 and not (tmp_path / f'sim{rate}').exists()
        assert 'whole number' in capsys.readouterr().err
    for rate, expected in (('100', 100), ('66.667', 67), ('200', 200)):
        out = tmp_path / f'ok{rate}'
        assert simulate_main([str(out), '--duration', '1', '--mag-rate', rate]) == 0
        with Reader(out) as r:
            counts = {c.topic: c.msgcount for c in r.connections}
        assert counts['/imu/mag'] == expected and counts['/imu/data_raw'] == 200, counts
