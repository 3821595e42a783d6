"""The diagnostics window without ROS: the expected rate, OK again once a condition clears."""

from bagtools import imu_raw, mag_raw
from orientation_estimator.core import Reject
from orientation_estimator.ros.diagnostics import ERROR, OK, WARN, Diagnostics
from orientation_estimator.ros.pipeline import Pipeline

T0 = 1_700_000_000_000_000_000


def feed(p, d, k0, n, clock_dt=10_000_000, clock_t0=None):
    """Feed samples k0 … at 100 Hz; the node clock reads ``clock_t0`` (default k0 × dt) first."""
    t0 = k0 * clock_dt if clock_t0 is None else clock_t0
    for k in range(k0, k0 + n):
        p.on_imu(imu_raw(T0 + k * 10_000_000, 'imu', [0.0] * 3, [0.0, 0.0, 9.81]))
        d.imu_received(t0 + (k - k0) * clock_dt)


def test_expected_rate_parameter_warns_below_half_of_it():
    for expected, level in ((1000.0, WARN), (120.0, OK)):
        p = Pipeline({'use_mag': False})
        d = Diagnostics(p, 0, expected_rate=expected)
        feed(p, d, 0, 300)                              # 100 Hz on the node's clock
        r = d.report(300 * 10_000_000)
        assert r.level == level, r
        assert level == OK or f'expected {expected:.1f} Hz' in r.message


def test_stale_then_back_to_ok():
    p = Pipeline({'use_mag': False})
    d = Diagnostics(p, 0)
    feed(p, d, 0, 300)
    assert d.report(3_000_000_000).level == OK
    assert d.report(6_000_000_000).level == ERROR          # 3 s without IMU on this clock
    feed(p, d, 300, 100, clock_t0=6_000_000_000)         # back after 3 s
    assert d.last_imu_ns == 6_990_000_000
    assert d.report(7_000_000_000).level == OK


def test_no_magnetometer_is_timed_from_the_first_imu_message():
    """Under use_sim_time the node starts at clock 0, the bag's first message reads 100 s."""
    p = Pipeline({})                                    # 9D, no magnetometer messages
    d = Diagnostics(p, 0, mag_timeout=5.0)
    feed(p, d, 0, 300, clock_t0=100_000_000_000)
    r = d.report(103_000_000_000)
    assert '9D' not in r.message, r                     # 3 s of data only
    feed(p, d, 300, 400, clock_t0=103_000_000_000)
    r = d.report(107_000_000_000)
    assert r.level == WARN and r.message.startswith('9D'), r


def test_the_node_notes_inputs_at_its_ticks():
    """No clock reading per message: the tick after messages arrived dates them."""
    p = Pipeline({'use_mag': False})
    d = Diagnostics(p, 0)
    d.note_inputs(500_000_000)
    assert d.report(500_000_000).message == 'no IMU messages received yet'
    feed_raw = [imu_raw(T0 + k * 10_000_000, 'imu', [0.0] * 3, [0.0, 0.0, 9.81])
                for k in range(100)]
    for raw in feed_raw:
        p.on_imu(raw)
    d.note_inputs(1_000_000_000)
    assert d.last_imu_ns == d.first_imu_ns == 1_000_000_000
    d.note_inputs(3_000_000_000)                        # nothing new since
    r = d.report(3_000_000_000)
    assert r.level == ERROR and r.message == 'no IMU messages for 2.0 s', r


def test_a_frozen_magnetometer_warns_and_is_not_fused():
    # A driver that hangs and republishes its last reading while the IMU turns at 1 rad/s: the
    # reading is skipped once the IMU has turned MAG_FROZEN_TURN (0.5 rad) without it changing,
    # and the diagnostics say so; a field that changes again clears it.
    p = Pipeline({})
    d = Diagnostics(p, 0, mag_timeout=5.0)
    for k in range(300):
        t = T0 + k * 10_000_000
        p.on_imu(imu_raw(t, 'imu', [0.0, 0.0, 1.0], [0.0, 0.0, 9.81]))
        p.on_mag(mag_raw(t, 'imu', [2e-5, 0.0, -4e-5]))
        d.imu_received(k * 10_000_000)
        d.mag_received(k * 10_000_000)
    r = d.report(3_000_000_000)
    assert r.level == WARN and 'frozen' in r.message, r
    h = p.ekf.health()
    assert h.mag_frozen and h.mag_frozen_turn > 2.5
    # 299 repeats: a few taken as new in the first 0.5 rad (every 0.1 s), none after
    assert h.counters[Reject.MAG_REPEATED] > 285, h.counters[Reject.MAG_REPEATED]
    for k in (300, 301):                      # the pipeline fuses a field after the IMU sample
        p.on_mag(mag_raw(T0 + k * 10_000_000, 'imu', [2e-5 + k * 1e-8, 0.0, -4e-5]))
        p.on_imu(imu_raw(T0 + k * 10_000_000, 'imu', [0.0, 0.0, 1.0], [0.0, 0.0, 9.81]))
    assert not p.ekf.health().mag_frozen
