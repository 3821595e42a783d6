"""The diagnostics name the real reason (review ux21 M1, M2, M6, L2), without ROS.

Before alignment the level said only "aligning (orientation not yet valid)" while every input
was dropped; zero or NaN accelerations, which are used (gyro-only), were reported as dropped;
an accelerometer in g passed silently; magnetometer drops had misleading reasons.
"""

from bagtools import imu_raw, mag_raw
from orientation_estimator.ros.batch import IMU, MAG, run_chunk
from orientation_estimator.ros.compare import bit_equal
from orientation_estimator.ros.diagnostics import OK, WARN, Diagnostics
from orientation_estimator.ros.pipeline import MAX_PENDING_MAG, Pipeline

T0 = 1_700_000_000_000_000_000
DT = 10_000_000                                   # 100 Hz
FIELD = [0.0, 20e-6, -44e-6]                      # T, level, x east


def stream(n, k0=0, acc=(0.0, 0.0, 9.81), frame='imu', mag=FIELD, mag_frame=None):
    """Return ``[(kind, raw)]``: a level IMU at rest, a magnetometer sample before each."""
    out = []
    for k in range(k0, k0 + n):
        ns = T0 + k * DT
        if mag is not None:
            out.append((MAG, mag_raw(ns, mag_frame or frame, list(mag))))
        out.append((IMU, imu_raw(ns, frame, [0.0, 0.0, 0.0], list(acc))))
    return out


def feed(p, items):
    for kind, raw in items:
        (p.on_mag if kind == MAG else p.on_imu)(raw)


def report_after(p, items, seconds):
    d = Diagnostics(p, 0)
    feed(p, items)
    d.imu_received(int(seconds * 1e9))
    return d.report(int(seconds * 1e9))


def test_all_imu_dropped_while_uninitialised_names_the_reason():
    # Review repro B: expected_frame_id set, every IMU message in another frame.
    p = Pipeline({'expected_frame_id': 'base_imu'})
    r = report_after(p, stream(100), 1.0)
    assert r.level == WARN
    assert r.message.startswith('uninitialised (orientation not yet valid); '), r.message
    assert 'unexpected_frame 100' in r.message, r.message
    # The magnetometer messages are dropped because no IMU message is fused, and say so.
    # (the first one came before any IMU message)
    assert p.counts['mag_imu_not_fused'] == 99 and p.counts['mag_before_imu'] == 1
    assert 'mag_imu_not_fused 99' in r.message, r.message
    assert '199 input messages dropped in the last 1.0 s' in r.message, r.message


def test_magnetometer_before_any_imu_message_is_still_before_imu():
    p = Pipeline({})
    feed(p, [(MAG, mag_raw(T0 - k * DT, 'imu', FIELD)) for k in range(5, 0, -1)])
    assert p.counts['mag_before_imu'] == 5 and 'mag_imu_not_fused' not in p.counts


def test_magnetometer_in_microtesla_while_aligning_says_so():
    # Review repro A: the magnetometer in µT from the start, so 9D never aligns.
    p = Pipeline({})
    r = report_after(p, stream(200, mag=[x * 1e6 for x in FIELD]), 2.0)
    assert p.ekf.health().status.name != 'RUNNING'
    assert r.level == WARN and 'orientation not yet valid); magnetometer not in tesla' in \
        r.message, r.message
    assert 'mag_units 200' in r.message, r.message


def test_gyro_only_messages_are_not_reported_as_dropped():
    p = Pipeline({'use_mag': False})
    d = Diagnostics(p, 0)
    feed(p, stream(300, mag=None))
    d.imu_received(3_000_000_000)
    assert d.report(3_000_000_000).level == OK
    bad = stream(50, k0=300, acc=(0.0, 0.0, 0.0), mag=None)
    bad += stream(10, k0=350, acc=(float('nan'), 0.0, 9.81), mag=None)
    feed(p, bad)
    assert p.imu_out == p.imu_in == 360                       # every message answered
    d.imu_received(4_000_000_000)
    r = d.report(4_000_000_000)
    assert r.level == WARN and 'dropped' not in r.message, r.message
    assert r.message == ('60 IMU messages used without their accelerometer (gyro-only) in the '
                         'last 1.0 s: non_finite_acc 10, zero_acc 50'), r.message
    assert r.values['window_dropped'] == 0
    s = p.summary()
    assert s['gyro_only_zero_acc'] == 50 and s['gyro_only_non_finite_acc'] == 10
    assert 'dropped_zero_acc' not in s


def test_zero_acceleration_before_alignment_is_a_drop_not_gyro_only():
    p = Pipeline({'use_mag': False})
    feed(p, stream(5, acc=(0.0, 0.0, 0.0), mag=None))
    assert p.imu_out == 0 and p.counts['not_aligned_no_acc'] == 5
    assert 'zero_acc' not in p.counts


def test_accelerometer_in_g_is_counted_and_warned_at_rest():
    warned = []
    p = Pipeline({'use_mag': False}, warn=warned.append)
    d = Diagnostics(p, 0)
    feed(p, stream(300, acc=(0.0, 0.0, 1.0), mag=None))           # 3 s at rest, in g
    d.imu_received(3_000_000_000)
    r = d.report(3_000_000_000)
    assert p.imu_out == 300                                        # still used
    assert p.ekf.at_rest and p.counts['acc_units'] > 0
    text = ('accelerometer reads 1.00 m/s² at rest, gravity 9.81 m/s²: not in m/s² (g?) or '
            '`gravity` wrong')
    assert sum(text in w for w in warned) == 1, warned             # throttled
    assert r.level == WARN and r.message == text, r.message
    assert r.values['window_dropped'] == 0 and p.summary()['used_acc_units'] > 0


def test_accelerometer_in_m_s2_is_not_flagged():
    p = Pipeline({'use_mag': False})
    feed(p, stream(300, acc=(0.3, -0.2, 9.79), mag=None))
    assert p.ekf.at_rest and 'acc_units' not in p.counts


def test_magnetometer_zero_stamp_and_duplicate_have_their_own_reasons():
    p = Pipeline({})
    feed(p, stream(10))
    feed(p, [(MAG, mag_raw(0, 'imu', FIELD)),
             (MAG, mag_raw(T0 + 9 * DT, 'imu', FIELD))])                # the last one again
    assert p.counts['mag_zero_stamp'] == 1 and p.counts['mag_duplicate_stamp'] == 1
    assert 'mag_time_outlier' not in p.counts and 'mag_out_of_order' not in p.counts


def test_magnetometer_during_an_imu_outage_of_bad_messages_is_not_overflow():
    # Aligned, then IMU messages keep arriving but are all NaN: the magnetometer queue (at
    # 300 Hz) fills within max_dt.
    p = Pipeline({})
    feed(p, stream(100))
    bad = []
    for k in range(100, 140):
        ns = T0 + k * DT
        bad += [(MAG, mag_raw(ns + j * 3_000_000, 'imu', FIELD)) for j in range(3)]
        bad.append((IMU, imu_raw(ns, 'imu', [float('nan')] * 3, [0.0, 0.0, 9.81])))
    feed(p, bad)
    assert p.counts['non_finite'] == 40 and 'mag_time_outlier' not in p.counts
    # (the field stamped with the last good IMU sample was pending too)
    assert p.counts['mag_imu_not_fused'] == 121 - MAX_PENDING_MAG
    assert 'mag_overflow' not in p.counts
    # An outage longer than max_dt (0.5 s): the field is not a time outlier either.
    bad = []
    for k in range(140, 200):
        ns = T0 + k * DT
        bad += [(MAG, mag_raw(ns, 'imu', FIELD)),
                (IMU, imu_raw(ns, 'imu', [float('nan')] * 3, [0.0, 0.0, 9.81]))]
    feed(p, bad)
    assert 'mag_time_outlier' not in p.counts and p.counts['mag_imu_not_fused'] == 57 + 60
    # A stray magnetometer stamp while the IMU is fused is one.
    feed(p, stream(5, k0=200, mag=None) + [(MAG, mag_raw(T0 + 300 * DT, 'imu', FIELD))])
    assert p.counts['mag_time_outlier'] == 1


def _one_by_one_and_in_runs(values, items, size=40):
    a, b = Pipeline(values), Pipeline(values)
    feed(a, items)
    batched = 0
    for s in range(0, len(items), size):
        run = items[s:s + size]
        if run_chunk(b, [k for k, _ in run], [r for _, r in run]) is None:
            feed(b, run)
        else:
            batched += 1
    assert bit_equal(a.snapshot(), b.snapshot()) and a.counts == b.counts
    assert bit_equal(a.summary(), b.summary())
    return a, batched


def test_replays_batch_path_counts_the_new_reasons_alike():
    # g units at rest (the batch path falls back), then clean data (it takes the runs).
    a, batched = _one_by_one_and_in_runs({'use_mag': False},
                                         stream(300, acc=(0.0, 0.0, 1.0), mag=None)
                                         + stream(300, k0=300, mag=None))
    assert a.counts['acc_units'] > 0 and batched > 0
    # The IMU messages all dropped, the magnetometer with them; then in the right frame.
    a, _ = _one_by_one_and_in_runs({'expected_frame_id': 'imu'},
                                   stream(100, frame='other', mag_frame='imu')
                                   + stream(100, k0=100))
    assert a.counts['mag_imu_not_fused'] > 0 and a.imu_out == 100


def test_a_gap_is_an_event_not_a_drop():
    # The message after a gap longer than max_dt is fused (the filter re-aligns): it was listed
    # among "input messages dropped" (diag21's report).
    p = Pipeline({'use_mag': False})
    items = stream(300, mag=None) + stream(300, k0=400, mag=None)     # 1 s without messages
    rep = report_after(p, items, 7.0)
    assert p.counts['gap'] == 1
    assert 'gap in the IMU data' in rep.message and 'dropped' not in rep.message, rep.message
    assert rep.values['window_dropped'] == 0


def test_messages_without_linear_acceleration_are_gyro_only_and_named_while_aligning():
    # review21 D2: REP-145's "not provided" (linear_acceleration_covariance[0] = -1) was listed
    # as dropped_no_linear_acceleration, and while aligning the status did not mention it.
    p = Pipeline({'use_mag': False, 'model': 'rigid_body'})
    d = Diagnostics(p, 0)
    items = [(IMU, imu_raw(T0, 'imu', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81]))]
    items += [(IMU, imu_raw(T0 + k * DT, 'imu', [0.0, 0.0, 0.0], [0.0, 0.0, 9.81],
                            acc_cov0=-1.0)) for k in range(1, 101)]
    feed(p, items)
    d.imu_received(T0 + 100 * DT)
    r = d.report(1_000_000_000)
    assert p.ekf.health().status.name == 'ALIGNING'
    assert r.level == WARN and ('100 IMU messages without linear acceleration (covariance[0] = '
                                '-1, used gyro-only)') in r.message, r.message
    s = p.summary()
    assert s['gyro_only_no_linear_acceleration'] == 100, s
    assert 'dropped_no_linear_acceleration' not in s
