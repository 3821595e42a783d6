"""The magnetometer's check of a stand-still (core/magrest.py) and the simulator's slow turns."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from orientation_estimator.core import make_filter
from orientation_estimator.core.magrest import MagRestCheck
from orientation_estimator.core.params import EkfParams
from orientation_estimator.tools.sim import SimConfig, simulate

TURN = math.radians(1.0)          # rad/s, half the stand-still detector's gyro threshold


def _turning(rec):
    """Where the body turns at exactly TURN about the vertical (the later rests)."""
    up_b = Rotation.from_quat(rec.q_true[:, [1, 2, 3, 0]]).inv().apply([0, 0, 1])
    return (rec.t > rec.config.first_rest) & ~rec.at_rest & (
        np.linalg.norm(rec.omega_true - TURN * up_b, axis=1) < 1e-9)


def test_simulated_slow_turn_is_what_the_gyroscope_integrates():
    """``rest_turn_rate`` turns the body about the vertical during the later rests only."""
    cfg = SimConfig(duration=30.0, seed=1, rest_turn_rate=TURN, gyro_noise=0.0)
    rec = simulate(cfg)
    R = Rotation.from_quat(rec.q_true[0, [1, 2, 3, 0]])
    for w in rec.gyr[1:] - np.asarray(cfg.gyro_bias):
        R = R * Rotation.from_rotvec(w / cfg.rate)
    end = Rotation.from_quat(rec.q_true[-1, [1, 2, 3, 0]])
    assert np.degrees((end.inv() * R).magnitude()) < 0.01
    yaw = Rotation.from_quat(rec.q_true[:, [1, 2, 3, 0]]).as_euler('ZYX')[:, 0]
    turning = _turning(rec)
    assert turning.sum() > 0.9 * 2 * cfg.rest_length * cfg.rate      # two later rests
    k = np.flatnonzero(turning)
    assert np.allclose(np.diff(np.unwrap(yaw))[k - 1], TURN / cfg.rate, atol=1e-9)
    # The first rest stands still, and with the option off nothing turns.
    assert np.allclose(rec.omega_true[rec.t < cfg.first_rest], 0.0)
    plain = simulate(SimConfig(duration=30.0, seed=1, gyro_noise=0.0))
    assert plain.at_rest.sum() > rec.at_rest.sum()


def _run(rec, **values):
    f = make_filter(EkfParams.from_dict(values) if values else EkfParams())
    rest = np.zeros(len(rec.t), dtype=bool)
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
        f.update_mag(rec.t[k], rec.mag[k])
        rest[k] = f.at_rest
    return f, rest


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate'])
def test_slow_turn_is_not_read_off_as_gyro_bias(model):
    rec = simulate(SimConfig(duration=35.0, seed=2, rest_turn_rate=TURN))
    true_bias = np.asarray(rec.config.gyro_bias)
    f, rest = _run(rec, model=model, rest_bias_gate=0.0)     # the field check alone
    off, rest_off = _run(rec, model=model, rest_mag_check=False, rest_bias_gate=0.0)
    turning = _turning(rec)
    assert not rest[turning].any()
    assert rest_off[turning].mean() > 0.05         # without the check: taken for rests
    assert np.linalg.norm(f.gyro_bias() - true_bias) < math.radians(0.1)
    assert np.linalg.norm(off.gyro_bias() - true_bias) > math.radians(0.3)
    assert f.health().rest_mag_ends == f.front.state.mag_rest.ends >= 2   # the diagnostics'
    assert off.health().rest_mag_ends == 0


def test_still_field_leaves_every_rest():
    """On the clean class the check ends no rest and the detector finds the same rests."""
    rec = simulate(SimConfig(duration=40.0, seed=3))
    f, rest = _run(rec)
    _, rest_off = _run(rec, rest_mag_check=False)
    assert f.front.state.mag_rest.ends == 0
    # The field's test ends before rest_min_duration: the rests are confirmed as without it.
    assert np.array_equal(rest, rest_off) and rest.sum() > 400


def _feed(check, t, u, rest_time):
    return check.update(t, *u, rest_time, 0.5)


def test_bar_follows_the_noise_adjacent_blocks_show():
    """Correlated noise (BROAD: 3x the white figure in 0.5 s means) raises the bar."""
    rng = np.random.default_rng(0)
    m = np.array([20e-6, 5e-6, -40e-6])
    dt = 0.005
    # Noise held for 0.1 s (correlated): white-noise sample differences understate it.
    held = np.repeat(rng.normal(scale=0.6e-6, size=(400, 3)), 20, axis=0)
    check = MagRestCheck()
    ends = [_feed(check, k * dt, m + held[k] + rng.normal(scale=0.05e-6, size=3),
                  max(0.0, k * dt - 0.01)) for k in range(len(held))]
    assert not any(ends)
    assert check.tested and check.count_blk >= 3
    # A noiseless, still field is still: no end, and confirmation after the test.
    still = MagRestCheck()
    assert not any(_feed(still, k * dt, m, k * dt) for k in range(1, 400))
    assert still.confirms(400 * dt, 0.5)
    # Without readings the field cannot object.
    assert MagRestCheck().confirms(1.0, 0.5)


def test_turning_field_ends_the_candidate_and_a_new_one_restarts_the_test():
    dt, rate = 0.005, math.radians(5.0)
    check = MagRestCheck()
    rng = np.random.default_rng(1)
    m = np.array([20e-6, 0.0, -40e-6])
    rest_time, ended = 0.0, []
    for k in range(1, 2400):
        t = k * dt
        turn = Rotation.from_rotvec([0, 0, rate * max(0.0, t - 4.0)])   # still for 4 s
        rest_time += dt
        if _feed(check, t, turn.apply(m) + rng.normal(scale=0.2e-6, size=3), rest_time):
            ended.append(t)
            rest_time = 0.0
    assert ended and ended[0] > 4.0 and ended[0] < 6.0
    assert not check.confirms(ended[0] + dt, 0.5)
