"""Input checks of the pipeline: stamps off the timeline, the magnetometer frame."""

import pytest

from bagtools import imu_raw
from orientation_estimator.core import Status
from orientation_estimator.ros import cdr
from orientation_estimator.ros.compare import bit_equal
from orientation_estimator.ros.pipeline import Pipeline
from orientation_estimator.ros.timeline import RESTART_CONFIRM

T0 = 1_700_000_000_000_000_000


def still(n, t0=T0, rate=100.0):
    """Return ``n`` raw IMU messages of a level, still sensor from ``t0``."""
    return [imu_raw(t0 + int(k * 1e9 / rate), 'imu_link', [0.001, -0.002, 0.0005],
                    [0.0, 0.0, 9.81]) for k in range(n)]


def same(p, q):
    """Whether two pipelines are in the same state, to the bit (model, front end, time)."""
    return bit_equal(p.snapshot(), q.snapshot())


def test_bit_equal_sees_every_field():
    a, b = Pipeline({'use_mag': False}), Pipeline({'use_mag': False})
    for raw in still(50):
        a.on_imu(raw)
        b.on_imu(raw)
    assert same(a, b)
    kept = b.ekf.front.state.rest_time
    b.ekf.front.state.rest_time += 1e-12               # not q, P nor b
    assert not same(a, b)
    b.ekf.front.state.rest_time = kept
    assert same(a, b)
    b.ekf.front.state.rest_bias.sum[0] += 1e-12        # inside a __slots__ object
    assert not same(a, b)
    assert bit_equal(float('nan'), float('nan')) and not bit_equal(0.0, -0.0)


@pytest.mark.parametrize('offset_s', [-1.2, -3600.0, +0.05, +0.2, +0.45, +2.0, +1e6])
def test_one_stray_stamp_leaves_the_state_bit_identical(offset_s):
    good = still(400)
    ref = Pipeline({'use_mag': False})
    for raw in good:
        ref.on_imu(raw)
    p = Pipeline({'use_mag': False})
    outs = []
    for k, raw in enumerate(good):
        if k == 300:
            stray = imu_raw(T0 + int(3.0e9 + offset_s * 1e9), 'imu_link', [0.0, 0.0, 0.0],
                            [0.0, 0.0, 9.81])
            assert p.on_imu(stray) is None
        outs.append(p.on_imu(raw))
    assert same(p, ref)
    assert p.counts['time_outlier'] == 1 and p.counts['resets'] == 0
    assert all(o is not None for o in outs[300:])
    for o in outs[300:]:
        assert cdr.decode_imu_orientation(o[0])[2][0] != -1.0      # never "not aligned"


def test_a_looped_source_resets_once_confirmed():
    first, loop = still(300), still(20)                   # the same bag played again
    p = Pipeline({'use_mag': False})
    for raw in first:
        p.on_imu(raw)
    outs, released = [], []
    for raw in loop:
        outs.append(p.on_imu(raw))
        released += [out for _, out, _, _ in p.released]
    assert p.counts['resets'] == 1
    assert outs[:RESTART_CONFIRM - 1] == [None] * (RESTART_CONFIRM - 1)
    assert p.counts['published_late'] == RESTART_CONFIRM - 1
    fresh = Pipeline({'use_mag': False})
    ref = [fresh.on_imu(raw) for raw in loop]
    # After the reset the filter is exactly a fresh one on the loop's messages; the held ones
    # are released with the message that confirmed the loop, in order.
    assert released == ref[:RESTART_CONFIRM - 1]
    assert outs[RESTART_CONFIRM - 1:] == ref[RESTART_CONFIRM - 1:]
    assert same(p, fresh)


def test_a_stalled_driver_loses_no_estimate():
    # Review ux22 M3: a 30 ms stall at 200 Hz (more than 5 periods) held the next 4 messages
    # to confirm the new timeline, fused them and never published them, while counting them
    # as published. They are released, in order, with the message that confirms the timeline.
    stalled = [imu_raw(T0 + int(k * 5e6) + (30_000_000 if k >= 300 else 0), 'imu_link',
                       [0.001, -0.002, 0.0005], [0.0, 0.0, 9.81]) for k in range(400)]
    warned = []
    p = Pipeline({'use_mag': False}, warn=warned.append)
    stamps = []
    for raw in stalled:
        out = p.on_imu(raw)
        stamps += [ns for ns, _, _, _ in p.released]
        if out is not None:
            stamps.append(p.last_imu_ns)
    assert p.imu_out == p.imu_in == len(stamps) == 400, (p.imu_out, len(stamps))
    assert stamps == sorted(stamps) and p.counts['published_late'] == RESTART_CONFIRM - 1
    assert p.summary()['published_late'] == RESTART_CONFIRM - 1
    assert any('stepped ahead by 0.035 s' in w and 'published late' in w for w in warned)


def test_a_pause_longer_than_max_dt_is_a_gap_once_confirmed():
    p = Pipeline({'use_mag': False})
    for raw in still(300):
        p.on_imu(raw)
    after = still(10, t0=T0 + int(10e9))
    outs = [p.on_imu(raw) for raw in after]
    assert outs[RESTART_CONFIRM - 1] is not None and p.counts['gap'] == 1
    assert p.counts['resets'] == 0 and p.counts['time_outlier'] == 0


def test_a_magnetometer_in_a_foreign_frame_is_dropped():
    from bagtools import mag_raw
    p = Pipeline({})
    p.on_imu(still(1)[0])
    assert not p.on_mag(mag_raw(T0 + 5_000_000, 'other_link', [0.0, 19e-6, -44e-6]))
    assert p.counts['mag_unexpected_frame'] == 1 and not p.mag_pending
    assert p.on_mag(mag_raw(T0 + 6_000_000, 'imu_link', [0.0, 19e-6, -44e-6]))
    q = Pipeline({'mag_frame_id': 'mag_link'})
    q.on_imu(still(1)[0])
    assert q.on_mag(mag_raw(T0 + 5_000_000, 'mag_link', [0.0, 19e-6, -44e-6]))


def with_extra(inject, n=400, at=300):
    """Return ``(p, ref)``: ``n`` still samples, ``inject(p)`` called before sample ``at``."""
    good = still(n)
    ref = Pipeline({'use_mag': False})
    for raw in good:
        ref.on_imu(raw)
    p = Pipeline({'use_mag': False})
    for k, raw in enumerate(good):
        if k == at:
            inject(p)
        p.on_imu(raw)
    return p, ref


def test_two_unrelated_stray_stamps_in_a_row_are_both_dropped():
    def far_back_then_far_ahead(p):
        for off in (-50e9, +7e9):
            p.on_imu(imu_raw(T0 + int(3e9 + off), 'imu_link', [0.0] * 3, [0.0, 0.0, 9.81]))
    p, ref = with_extra(far_back_then_far_ahead)
    assert p.counts['time_outlier'] == 2 and not p.held
    assert same(p, ref)


@pytest.mark.parametrize('gyr, acc', [
    ([1e300, 0.0, 0.0], [0.0, 0.0, 9.81]),            # overflowed the rest detector
    ([0.0, -1e6, 0.0], [0.0, 0.0, 9.81]),             # was fused: q wrecked
    ([0.001, 0.0, 0.0], [0.0, 0.0, -1e300]),
    ([0.001, 0.0, 0.0], [1e5, 0.0, 9.81]),
])
def test_an_implausible_value_on_a_fresh_stamp_is_dropped(gyr, acc):
    def between_299_and_300(p):
        assert p.on_imu(imu_raw(T0 + 2_995_000_000, 'imu_link', gyr, acc)) is None
    p, ref = with_extra(between_299_and_300)
    assert p.counts['implausible_value'] == 1
    assert same(p, ref)


@pytest.mark.parametrize('gyr, acc, dropped', [
    ([69.0, 0.0, 0.0], [0.0, 0.0, 9.81], False), ([0.0, 71.0, 0.0], [0.0, 0.0, 9.81], True),
    ([0.001, 0.0, 0.0], [0.0, 0.0, 23.0 * 9.80665], False),
    ([0.001, 0.0, 0.0], [0.0, 25.0 * 9.80665, 0.0], True)])
def test_the_plausibility_limits_are_70_rad_s_and_24_g(gyr, acc, dropped):
    # audit24: the limits README states (|ω| > 70 rad/s, |a| > 24 g) were tested only far
    # beyond them (1e6, 1e300): a limit of 700 rad/s passed every test
    p = Pipeline({'use_mag': False})
    for raw in still(300):
        p.on_imu(raw)
    out = p.on_imu(imu_raw(T0 + 2_995_000_000, 'imu_link', gyr, acc))
    assert (out is None) == dropped and p.counts['implausible_value'] == int(dropped)


def test_a_duplicate_stamp_and_a_missing_angular_velocity_are_dropped_by_name():
    # audit24: a duplicate taken for a stamp off the timeline (held), or a message whose
    # angular_velocity_covariance[0] is -1 fused, passed every pure test
    def duplicate_then_no_rate(p):
        assert p.on_imu(imu_raw(p.last_imu_ns, 'imu_link', [0.5, 0.0, 0.0], [0.0, 0.0, 9.81]))\
            is None
        assert p.on_imu(imu_raw(p.last_imu_ns + 5_000_000, 'imu_link', [0.5, 0.0, 0.0],
                                [0.0, 0.0, 9.81], gyr_cov0=-1.0)) is None
    p, ref = with_extra(duplicate_then_no_rate)
    assert p.counts['duplicate_stamp'] == 1 and p.counts['no_angular_velocity'] == 1
    assert not p.held and p.counts['time_outlier'] == 0
    assert same(p, ref)


def test_held_messages_dropped_as_outliers_are_each_counted():
    # audit24: three messages on a stray timeline counted as one time_outlier passed the tests
    def three_ahead(p):
        for k in range(3):
            p.on_imu(imu_raw(T0 + int(9e9) + k * 10_000_000, 'imu_link', [0.0] * 3,
                             [0.0, 0.0, 9.81]))
        assert len(p.held) == 3
    p, ref = with_extra(three_ahead)
    assert p.counts['time_outlier'] == 3 and not p.held
    assert same(p, ref)


def test_five_messages_confirm_a_new_timeline():
    # README: "if 5 consecutive messages confirm the new timeline"; the looped-source tests
    # count in RESTART_CONFIRM, so RESTART_CONFIRM = 3 passed them
    p = Pipeline({'use_mag': False})
    for raw in still(300):
        p.on_imu(raw)
    outs = [p.on_imu(raw) for raw in still(6)]
    assert outs[:4] == [None] * 4 and outs[4] is not None and p.counts['resets'] == 1


def test_the_orientation_is_marked_unknown_until_aligned():
    # audit24: orientation_covariance[0] = -1 (not aligned) replaced by the variance while
    # aligning passed every test but the node's
    p = Pipeline({'use_mag': False})
    flags = [cdr.decode_imu_orientation(p.on_imu(raw)[0])[2][0] == -1.0 for raw in still(300)]
    first = flags.index(False)
    assert 0 < first and all(flags[:first]) and not any(flags[first:])
    assert p.ekf.estimate().status == Status.RUNNING


def test_a_warning_of_one_kind_is_given_at_most_every_5_s(monkeypatch):
    # README: bad input "is counted and warned about at most every 5 s" (wall clock)
    from orientation_estimator.ros import pipeline
    now = [100.0]
    monkeypatch.setattr(pipeline.time, 'monotonic', lambda: now[0])
    warned = []
    p = Pipeline({'use_mag': False}, warn=warned.append)
    for raw in still(300):
        p.on_imu(raw)
    for k, clock in enumerate((100.0, 104.9, 105.1, 109.0, 110.2)):
        now[0] = clock
        p.on_imu(imu_raw(T0 + 3_000_000_000 + k, 'imu_link', [float('nan')] * 3,
                         [0.0, 0.0, 9.81]))
    nan = [w for w in warned if 'NaN/inf angular velocity' in w]
    assert p.counts['non_finite'] == 5 and len(nan) == 3, warned


@pytest.mark.parametrize('frame,field,fix', [
    ('mag_link', [2e-5, 0.0, -4e-5], '-p mag_frame_id:=mag_link if its axes are the IMU'),
    ('imu_link', [20.0, 0.0, -40.0], 'rescale the driver to tesla'),          # µT
])
def test_a_magnetometer_always_dropped_says_what_it_costs_and_the_fix(frame, field, fix):
    """Review ux24 M2, M3: a foreign frame_id or µT gave no valid orientation, and one hint."""
    from bagtools import mag_raw
    from orientation_estimator.ros.diagnostics import Diagnostics
    warned = []
    p = Pipeline({}, warn=warned.append)
    d = Diagnostics(p, 0, 0.0, 5.0, '/imu/mag')
    for k, raw in enumerate(still(300)):
        p.on_imu(raw)
        if k % 10 == 5:
            p.on_mag(mag_raw(T0 + int(k * 1e7) + 1, frame, field))
    d.note_inputs(3_000_000_000)
    msg = d.report(3_000_000_000).message
    assert not p.ekf.aligned and p.mag_used == 0
    assert len(warned) == 1, warned
    assert 'the orientation never becomes valid' in warned[0], warned[0]
    assert fix in warned[0] and 'or use_mag:=false for 6D output' in warned[0], warned[0]
    assert msg.startswith('aligning (orientation not yet valid); magnetometer ') and (
        'use_mag: false for 6D' in msg), msg


def test_a_fifo_burst_stamped_with_one_time_is_named_with_constant_dt():
    """Review ux24 M4: 4 samples per read, one stamp: 3 of 4 dropped as a bare "duplicate"."""
    from orientation_estimator.ros.params import resolve
    warned = []
    p = Pipeline({'use_mag': False}, warn=warned.append)
    for k in range(40):
        p.on_imu(imu_raw(T0 + (k // 4) * 40_000_000, 'imu_link', [0.001, -0.002, 0.0005],
                         [0.0, 0.0, 9.81]))
    assert p.counts['duplicate_stamp'] == 30 and p.imu_out == 10
    assert len(warned) == 1 and 'FIFO burst' in warned[0], warned
    assert 'constant_dt is not supported' in warned[0], warned
    at_start = []
    resolve([('constant_dt', 0.01, True)], at_start.append)
    assert len(at_start) == 1 and 'FIFO burst' in at_start[0] and 'duplicate_stamp' in (
        at_start[0]), at_start


@pytest.mark.parametrize('frame,child,key,says', [
    ('', '', 'frame_id_empty', 'set child_frame (-p child_frame:=imu_link)'),
    ('/imu_link', '', 'frame_id_slash', "starts with '/'"),
    ('', 'imu', 'frame_id_empty', "/tf and odometry use child_frame 'imu'"),
])
def test_a_frame_id_tf2_cannot_use_is_warned_and_counted(frame, child, key, says):
    """Review ux24 M6: an empty frame_id went out on /tf and imu/data without a word."""
    from orientation_estimator.ros.diagnostics import Diagnostics
    warned = []
    p = Pipeline({'use_mag': False, 'child_frame': child}, warn=warned.append)
    d = Diagnostics(p, 0, 0.0, 5.0, '/imu/mag')
    for k in range(300):
        p.on_imu(imu_raw(T0 + k * 10_000_000, frame, [0.001, -0.002, 0.0005], [0.0, 0.0, 9.81]))
    assert p.imu_out == 300 and p.counts[key] == 300
    assert len(warned) == 1 and says in warned[0] and 'tf2' in warned[0], warned
    assert p.summary()[f'used_{key}'] == 300
    d.note_inputs(3_000_000_000)
    rep = d.report(3_000_000_000)
    assert 'IMU frame_id' in rep.message and 'dropped' not in rep.message, rep.message
    assert rep.values[f'window_{key}'] == 300


def test_a_usable_frame_id_gives_no_frame_warning():
    warned = []
    p = Pipeline({'use_mag': False}, warn=warned.append)
    for raw in still(50):
        p.on_imu(raw)
    assert warned == [] and not any(k.startswith('frame_id') for k in p.counts)
