"""The bias estimate's check of a stand-still (core/restbias.py): 6D slow turns are not rests."""

import math
from dataclasses import replace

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
    p = EkfParams()

    def allows(v=var, gate=11.3, running=True, t=0.0):
        return check.allows(bias, lambda: v, 0.004 ** 2, replace(p, rest_bias_gate=gate), t,
                            running)
    # The first rest is read whatever it says (a turn-on bias is unknown).
    _candidate(check, [0.05, 0.0, 0.0])
    assert allows() and check.known
    # A rest that agrees with the bias passes; one off by 1°/s about an axis does not, nor
    # the next if it begins at once (a turn that goes on), whatever it says.
    _candidate(check, [0.0101, -0.0199, 0.015])
    assert allows()
    _candidate(check, [0.01, -0.02, 0.015 + TURN])
    assert not allows() and check.refusals == 1
    _candidate(check, [0.01, -0.02, 0.015 + TURN])
    assert not allows() and check.refusals == 2
    # The bias's own variance widens the bar; the gate 0 and an unaligned filter test nothing.
    _candidate(check, [0.01, -0.02, 0.015 + TURN])
    assert allows(v=(1e-3,) * 3)
    for gate, running in ((0.0, True), (11.3, False)):
        _candidate(check, [0.01, -0.02, 0.015 + TURN])
        assert allows(gate=gate, running=running)


def test_two_refusals_that_agree_after_motion_are_a_bias_that_moved():
    check = RestBiasCheck()
    bias, var, p = [0.0, 0.0, 0.0], (1e-8,) * 3, EkfParams()
    _candidate(check, [0.0, 0.0, 0.0])
    assert check.allows(bias, lambda: var, 0.004 ** 2, p, 0.0, True)
    jumped = [0.0, 0.0, 0.02]
    _candidate(check, jumped)
    assert not check.allows(bias, lambda: var, 0.004 ** 2, p, 10.0, True)
    check.restarted = False                  # the next candidate follows motion
    _candidate(check, [0.0, 0.0, 0.0205])   # 0.03°/s apart: more than the bias walk in 10 s
    assert not check.allows(bias, lambda: var, 0.004 ** 2, p, 20.0, True)
    check.restarted = False
    _candidate(check, [0.0, 0.0, 0.0205])
    assert check.allows(bias, lambda: var, 0.004 ** 2, p, 30.0, True)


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


def _yawing(phases, model='orientation', use_mag=False, mag_every=1, **values):
    """Run a level body that yaws at the phases' rates ``[(seconds, rad/s), ...]`` at 200 Hz.

    Returns the filter (bias (0.01, -0.02, 0.015) rad/s; the field of the simulator).
    """
    from orientation_estimator.tools.sim import EARTH_FIELD_ENU
    rng = np.random.default_rng(0)
    bias, m_w, dt = np.array([0.01, -0.02, 0.015]), np.asarray(EARTH_FIELD_ENU), 0.005
    f = make_filter(EkfParams.from_dict({'model': model, 'use_mag': use_mag, **values}))
    psi, t, k = 0.0, 0.0, 0
    for seconds, w in phases:
        for _ in range(int(round(seconds / dt))):
            t, psi, k = t + dt, psi + w * dt, k + 1
            c, s = math.cos(psi), math.sin(psi)
            f.update_imu(t, np.array([0.0, 0.0, w]) + bias + rng.normal(scale=0.003, size=3),
                         np.array([0.0, 0.0, 9.80665]) + rng.normal(scale=0.03, size=3))
            if use_mag and k % mag_every == 0:
                m_b = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ m_w
                f.update_mag(t, m_b + rng.normal(scale=0.3e-6, size=3))
    return f, np.degrees(np.linalg.norm(f.gyro_bias() - bias))


MOVE = (1.0, math.radians(30.0))          # a yaw far above the stand-still threshold


@pytest.mark.parametrize('model', ['orientation', 'orientation_rate', 'rigid_body'])
def test_a_stop_right_after_a_slow_turn_is_read_on_its_own_samples(model):
    # review24 H1: a candidate ended by the field's check left the models' sums running, so
    # the stop's read-off took in the turn (0.18°/s of bias error)
    f, err = _yawing([(4.0, 0.0), MOVE, (6.0, TURN), (5.0, 0.0)], model, use_mag=True)
    assert f.health().rest_mag_ends >= 2 and err < 0.05, err


def test_a_slow_magnetometer_does_not_hold_rests_back():
    # review24 H2: at 4 Hz and slower the blocks held too few readings to test, and no rest
    # was confirmed (rigid_body 9.4° of attitude error at 2 Hz)
    phases = [(4.0, 0.0), MOVE, (4.0, 0.0), MOVE, (4.0, 0.0)]
    rests = {}
    for check in (True, False):
        f, _ = _yawing(phases, use_mag=True, mag_every=67, rest_mag_check=check)   # 3 Hz
        rests[check] = f.front.state.rest_time
    assert rests[True] == rests[False] > 2.0


def test_a_first_rest_that_was_a_turn_is_outvoted_by_two_rests_that_agree():
    # review24 M1: power-on on a turntable; the gate refused every true rest after it (6D:
    # 0.94°/s of bias error after 8 rests, 0.14°/s without the gate)
    phases = [(8.0, TURN)] + [MOVE, (5.0, 0.0)] * 8
    f, err = _yawing(phases)
    assert f.health().rest_bias_refusals <= 2 and err < 0.3, err


def test_a_turn_that_goes_on_is_never_read_off():
    # Refusals in a row without motion between are one turn, not a bias that moved.
    f, err = _yawing([(4.0, 0.0), MOVE, (15.0, TURN)])
    assert f.health().rest_bias_refusals >= 4 and err < 0.1, err
