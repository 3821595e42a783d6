"""The bias estimate's check of a stand-still (core/restbias.py): 6D slow turns are not rests."""

import math

import numpy as np
import pytest

from orientation_estimator.core import make_filter
from orientation_estimator.core.params import EkfParams
from orientation_estimator.core.restbias import RestBiasCheck
from orientation_estimator.tools.sim import SimConfig, simulate

TURN = math.radians(1.0)


def _candidate(check, rate, seconds=1.5, dt=0.005):
    t = 0.0
    while t < seconds - 1e-9:
        t += dt
        check.add(dt, *rate, t)


def test_a_candidate_far_from_a_known_bias_is_refused():
    check = RestBiasCheck()
    bias = [0.01, -0.02, 0.015]
    var = (1e-8, 1e-8, 1e-8)
    # The first rest is read whatever it says (a turn-on bias is unknown).
    _candidate(check, [0.05, 0.0, 0.0])
    assert check.allows(bias, lambda: var, 0.004 ** 2, 11.3, True) and check.known
    # A rest that agrees with the bias passes; one off by 1°/s about an axis does not, and
    # stays refused for the rest of that candidate.
    _candidate(check, [0.0101, -0.0199, 0.015])
    assert check.allows(bias, lambda: var, 0.004 ** 2, 11.3, True)
    _candidate(check, [0.01, -0.02, 0.015 + TURN])
    assert not check.allows(bias, lambda: var, 0.004 ** 2, 11.3, True)
    assert not check.allows(bias, lambda: var, 0.004 ** 2, 11.3, True)
    assert check.refusals == 1
    # The bias's own variance widens the bar; the gate 0 and an unaligned filter test nothing.
    _candidate(check, [0.01, -0.02, 0.015 + TURN])
    assert check.allows(bias, lambda: (1e-3,) * 3, 0.004 ** 2, 11.3, True)
    for gate, running in ((0.0, True), (11.3, False)):
        _candidate(check, [0.01, -0.02, 0.015 + TURN])
        assert check.allows(bias, lambda: var, 0.004 ** 2, gate, running)


def _bias_error(rec, **values):
    f = make_filter(EkfParams.from_dict({'use_mag': False, **values}))
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
    return np.linalg.norm(f.gyro_bias() - rec.config.gyro_bias), f.health().rest_bias_refusals


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate', 'rigid_body'])
def test_6d_slow_turns_are_not_read_off_as_bias(model):
    rec = simulate(SimConfig(duration=35.0, seed=1, rest_turn_rate=TURN))
    err, refusals = _bias_error(rec, model=model)
    err_off, refusals_off = _bias_error(rec, model=model, rest_bias_gate=0.0)
    assert refusals >= 2 and refusals_off == 0
    assert err < math.radians(0.15) < math.radians(0.3) < err_off, (err, err_off)


def test_true_rests_are_all_read():
    rec = simulate(SimConfig(duration=40.0, seed=3, gyro_bias_walk=1e-4))
    err, refusals = _bias_error(rec)
    err_off, _ = _bias_error(rec, rest_bias_gate=0.0)
    assert refusals == 0 and err == err_off
