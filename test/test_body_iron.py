"""The online iron (BodyIronTest, BodyEllipsoidTest): applied for body-fixed distortions only."""

import dataclasses

import numpy as np
import pytest

from orientation_estimator.core import EkfParams, make_filter, run_batch
from orientation_estimator.eval.metrics import error_angles
from orientation_estimator.tools.sim import SimConfig, random_dipoles, simulate

HARD = np.array([8e-6, -5e-6, 4e-6])              # T, bench/robustness.py's attached magnet
BASE = SimConfig(duration=60.0, seed=1, hard_iron=tuple(HARD), iron_start=25.0)


def run(rec, online=True):
    p = EkfParams(mag_hard_iron_online=online)
    f = make_filter(p)
    return f, run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)


@pytest.fixture(scope='module')
def appears():
    return simulate(BASE)


def test_an_offset_that_appears_is_found_and_corrects_the_heading(appears):
    f, r = run(appears)
    iron = f.front.hard_iron
    assert np.linalg.norm(np.array(iron.offset) - HARD) < 1e-6
    late = appears.t > 55.0                  # the heading then converges in some 10 s
    _, plain = run(appears, online=False)
    head_on = np.degrees(error_angles(r.q[late], appears.q_true[late])[1])
    head_off = np.degrees(error_angles(plain.q[late], appears.q_true[late])[1])
    assert np.sqrt(np.mean(head_on ** 2)) < 0.5 * np.sqrt(np.mean(head_off ** 2))


def test_no_offset_without_iron_at_rest_or_for_a_field_changed_in_the_world():
    quiet = simulate(dataclasses.replace(BASE, hard_iron=(0.0, 0.0, 0.0), rest_every=0.0,
                                         first_rest=60.0))          # at rest throughout
    f, _ = run(quiet)
    assert f.front.hard_iron.offset == (0.0, 0.0, 0.0) and f.front.hard_iron.accepted == 0
    # Moving near dipoles (bench/robustness.py's disturbed_throughout, seed 3): a sphere fits
    # one window there, the field's vertical does not agree with it.
    world = simulate(dataclasses.replace(BASE, seed=3, hard_iron=(0.0, 0.0, 0.0),
                                         translation=0.6, dipoles=random_dipoles(3)))
    seen = []
    f = make_filter(EkfParams())
    for k in range(len(world.t)):
        f.update_imu(world.t[k], world.gyr[k], world.acc[k])
        f.update_mag(world.t[k], world.mag[k])
        seen.append(f.front.hard_iron.offset)
    assert not np.any(seen)


def feed(iron, b, m_ref, n=2000):
    """Feed ``BodyIronTest`` a reference sample, then 2 windows of a tumbling body (T)."""
    from scipy.spatial.transform import Rotation
    earth = np.array([0.0, 19e-6, -44e-6])
    iron.note_reference(tuple(m_ref))
    R = Rotation.random(n, random_state=1).as_matrix()
    m_b = np.einsum('nji,j->ni', R, earth) + b + np.random.default_rng(2).normal(
        scale=0.3e-6, size=(n, 3))
    up_b = R[:, 2, :]
    for k in range(n):
        iron.update(0.011 * k, tuple(m_b[k]), float(np.linalg.norm(m_ref)), tuple(up_b[k]))
    return iron


@pytest.mark.parametrize('seed', range(4))
def test_a_window_that_spans_no_rotation_tells_no_offset(seed):
    """A sphere fit of a window without rotation tells no offset, and raises nothing.

    At rest, with the magnetometer's noise along one direction (found by a user's test): the
    sphere fit's normal matrix is all but singular, and its inverse had negative diagonal
    entries, so the offset's standard error took the root of a negative number and the filter
    raised ValueError (replay aborted; the node dropped the IMU message).
    """
    rng = np.random.default_rng(seed)
    n, rate = 4000, 200.0
    t = np.arange(n) / rate
    u = rng.uniform(-0.5, 0.5, n)
    mag = np.column_stack((0.1e-6 * u, 20e-6 - 0.1e-6 * u, -44e-6 + 0.05e-6 * u))
    gyr = rng.normal(0.0, 2e-3, (n, 3))
    acc = np.array([0.0, 0.0, 9.80665]) + rng.normal(0.0, 0.02, (n, 3))
    p = EkfParams()
    f = make_filter(p)
    r = run_batch(p, t, gyr, acc, t, mag, ekf=f)
    assert np.all(np.isfinite(r.q)) and not any(f.front.hard_iron.offset)


@pytest.mark.parametrize('share_at_reference', [0.0, 1.0, 0.55])
def test_an_offset_present_when_the_reference_was_learnt_relearns_it(share_at_reference):
    """Apply an offset; re-learn the reference only if it was there when that was learnt.

    ``share_at_reference`` of the offset was there when the reference was learnt: 0 (it
    appeared later: applied, reference kept), 1 (there from the start: applied at once, the
    reference re-learnt) or about half (the two hypotheses not told apart: not applied).
    """
    from orientation_estimator.core.iron import BodyIronTest
    b = np.array([10e-6, -6e-6, 5e-6])
    earth = np.array([0.0, 19e-6, -44e-6])
    iron = feed(BodyIronTest(window=10.0, norm_tolerance=0.2), b,
                earth + share_at_reference * b)
    assert iron.accepted >= 2
    if share_at_reference == 0.55:
        assert iron.offset == (0.0, 0.0, 0.0) and iron.relearn == 0.0
    else:
        assert np.linalg.norm(np.array(iron.offset) - b) < 0.3e-6
        # The heading change the offset can cause: |b| over the horizontal field.
        expect = np.arctan2(np.linalg.norm(b), 19e-6) ** 2 if share_at_reference else 0.0
        assert iron.relearn == pytest.approx(expect, rel=0.1)


def test_an_offset_present_from_the_start_is_found_and_the_reference_relearnt():
    """Find a magnet attached before the start; re-learn the reference; correct the heading.

    The reference norm/dip were learnt from the disturbed field and the heading aligned to it.
    Once a sphere fit puts the reference sample on the same sphere, the offset is applied,
    the reference re-learnt from corrected samples and the heading follows the corrected field.
    """
    rec = simulate(dataclasses.replace(BASE, iron_start=0.0))
    f, r = run(rec)
    front = f.front
    assert np.linalg.norm(np.array(front.hard_iron.offset) - HARD) < 1e-6
    # Found before the first window ends: the window so far is tested every second.
    early = rec.t < EkfParams().mag_iron_window
    e, _ = run(dataclasses.replace(rec, t=rec.t[early], gyr=rec.gyr[early], acc=rec.acc[early],
                                   mag=rec.mag[early]))
    assert any(e.front.hard_iron.offset)
    earth = np.linalg.norm(rec.mag[0] - HARD)               # the field without the magnet
    assert abs(front.state.mag_ref_norm / earth - 1) < 0.02 and front.state.mag_ref_ok
    late = rec.t > 30.0
    _, plain = run(rec, online=False)
    head_on = np.sqrt(np.mean(np.degrees(error_angles(r.q[late], rec.q_true[late])[1]) ** 2))
    head_off = np.sqrt(np.mean(np.degrees(
        error_angles(plain.q[late], rec.q_true[late])[1]) ** 2))
    assert head_on < 2.0 and head_off > 10.0


@pytest.mark.parametrize('change', [{'mag_norm_tolerance': 0.0808}, {'mag_iron_window': 12.0},
                                    {'mag_hard_iron_online': False}])
def test_a_retune_keeps_the_learnt_offset_or_relearns_the_reference(change):
    # ros2 param set while running: retuning the online test keeps its offset; switching
    # it off drops the offset and learns the reference again from the raw field. Either way
    # the field goes on being fused (a rebuilt test had lost the offset with the reference
    # still the corrected one: 81 of 6000 samples fused in the 30 s after). Switched off, the
    # magnet's offset is no longer removed, and the 10° heading gate holds off part of that
    # field: 2545 of 6000 fused (with the former 20° gate over 3000).
    rec = simulate(dataclasses.replace(BASE, iron_start=0.0))
    p = EkfParams()
    f = make_filter(p)
    half = rec.t < 30.0
    run_batch(p, rec.t[half], rec.gyr[half], rec.acc[half], rec.t[half], rec.mag[half], ekf=f)
    assert np.linalg.norm(np.array(f.front.hard_iron.offset) - HARD) < 1e-6
    f.set_params(dataclasses.replace(p, **change))
    used = f.front.state.mag_updates
    late = ~half
    run_batch(f.params, rec.t[late], rec.gyr[late], rec.acc[late], rec.t[late], rec.mag[late],
              ekf=f)
    assert f.front.state.mag_updates - used > 0.3 * late.sum()
    if f.front.hard_iron is not None:
        assert np.linalg.norm(np.array(f.front.hard_iron.offset) - HARD) < 1e-6
    else:
        raw = np.linalg.norm(rec.mag[late], axis=1).mean()
        assert abs(f.front.state.mag_ref_norm / raw - 1.0) < 0.1


def test_a_zero_magnetometer_sample_is_counted_and_not_fitted():
    # Some drivers send zeros for an invalid reading: rejected as a zero vector before the
    # sphere fit sees it (it would inflate the window's residual).
    from orientation_estimator.core import Reject
    rec = simulate(dataclasses.replace(BASE, duration=8.0, iron_start=0.0))
    f, _ = run(rec)
    iron, n, zeros = f.front.hard_iron, f.front.hard_iron.n, f.counters[Reject.ZERO_VECTOR]
    t = rec.t[-1] + 1.0                    # past the test's next sample time
    f.update_imu(t, rec.gyr[-1], rec.acc[-1])
    assert not f.update_mag(t, (0.0, 0.0, 0.0))
    assert iron.n == n and f.counters[Reject.ZERO_VECTOR] == zeros + 1


# An uncalibrated magnetometer: the attached magnet with a soft iron of ±15 %
# (bench/robustness.py's iron_uncalibrated).
SOFT = (1.15, 0.05, 0.0, 0.05, 0.90, 0.03, 0.0, 0.03, 1.02)


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_an_uncalibrated_magnetometer_is_corrected_by_the_online_ellipsoid(seed):
    rec = simulate(SimConfig(duration=90.0, seed=seed, hard_iron=tuple(HARD), soft_iron=SOFT))
    late = rec.t > 50.0

    def heading_rms(on):
        p = EkfParams(mag_soft_iron_online=on)
        f = make_filter(p)
        r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
        h = np.degrees(error_angles(r.q[late], rec.q_true[late])[1])
        return f, float(np.sqrt(np.mean(h ** 2)))
    f, on = heading_rms(True)
    _, off = heading_rms(False)
    # Measured: 1.1°, 0.1°, 0.6° with it; 37°, 47°, 19° with the sphere alone.
    assert on < 3.0 and off > 15.0
    assert f.health().mag_online_ellipsoid


@pytest.mark.parametrize('seed', [1, 2, 3, 4, 11])
def test_no_ellipsoid_for_a_calibrated_field_or_one_changed_in_the_world(seed):
    # Moving among dipoles, slowly and hand-held (with BETTER 0.5, seed 2 hand-held applied a
    # correction at 20 s and the heading stayed 27° off: review19), or past one dipole (seed
    # 11 applied one while the refit trimmed down to 1 µT: review19b).
    for kw in ({}, dict(translation=0.6, dipoles=random_dipoles(seed)),
               dict(translation=0.6, dipoles=random_dipoles(seed), max_rate=3.0,
                    lever_arm=(0.15, 0.05, 0.10)),
               dict(translation=0.6, dipoles=((0.4, 0.2, 0.0, 0.0, 0.0, 2.0),))):
        rec = simulate(SimConfig(duration=90.0, seed=seed, **kw))
        p = EkfParams()
        f = make_filter(p)
        run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
        ell = f.front.ellipsoid
        assert ell.accepted == 0 and ell.cal is None and ell.rejected > 10, kw


def test_switching_the_online_ellipsoid_off_drops_it_and_relearns_the_reference():
    rec = simulate(SimConfig(duration=60.0, seed=2, hard_iron=tuple(HARD), soft_iron=SOFT))
    p = EkfParams()
    f = make_filter(p)
    run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag, ekf=f)
    assert f.front.ellipsoid.cal is not None and f.front.state.mag_ref_ok
    assert f.front.hard_iron.ref_sum[3] > 0
    f.set_params(dataclasses.replace(p, mag_soft_iron_online=False))
    assert f.front.ellipsoid is None and not f.front.state.mag_ref_ok
    assert not f.health().mag_online_ellipsoid
    # The sphere test's samples and sums were in the corrected frame: it starts afresh.
    hard = f.front.hard_iron
    assert hard.ref_sum[3] == 0 and hard.offset == (0.0, 0.0, 0.0)
    assert hard.n == 0 and hard.accepted == 0 and hard.pool is None


MORE = np.array([12e-6, -4e-6, 6e-6])             # T, a second magnet


def tumble_with_iron(after, spikes=0.0, n=1200):
    """Return a tumbling body's field (T) and attitudes ``q_wb``, 10 per s.

    The magnet with the soft iron for the first half, then ``after`` ('none': nothing;
    'magnet': the magnet alone; 'more': a second magnet added; 'world': as before, moving
    through a field changed in the world; 'gone_world': the iron removed, moving through a
    field changed in the world by 4 µT, vertically too; 'world_4': the iron stays, in that
    field); a share ``spikes`` of the samples gets a 20 µT spike per axis.
    """
    from scipy.spatial.transform import Rotation
    earth = np.array([0.0, 19e-6, -44e-6])
    S = np.array(SOFT).reshape(3, 3)
    rot = Rotation.random(n, random_state=1)
    R, q = rot.as_matrix(), rot.as_quat()[:, [3, 0, 1, 2]]        # R_wb; q_wb (w, x, y, z)
    rng = np.random.default_rng(2)
    m_w = np.einsum('nji,j->ni', R, earth) + rng.normal(scale=0.3e-6, size=(n, 3))
    t = 0.1 * np.arange(n)
    world = 15e-6 * np.stack((np.sin(0.3 * t), np.cos(0.2 * t), 0 * t), axis=1)
    mild = 4e-6 * np.stack((np.sin(0.3 * t), np.cos(0.2 * t), np.sin(0.5 * t)), axis=1)
    m_mild = m_w + np.einsum('nji,nj->ni', R, mild)
    late = {'none': m_w, 'magnet': m_w + HARD,
            # a second magnet added to the uncalibrated sensor
            'more': m_w @ S.T + HARD + MORE,
            # the iron stays, the sensor moves through a field changed in the world
            'world': (m_w + np.einsum('nji,nj->ni', R, world)) @ S.T + HARD,
            'gone_world': m_mild, 'world_4': m_mild @ S.T + HARD}[after]
    m_b = np.where((np.arange(n) < n // 2)[:, None], m_w @ S.T + HARD, late)
    hit = rng.random(n) < spikes
    m_b[hit] += rng.normal(scale=20e-6, size=(int(hit.sum()), 3))
    return m_b, q


@pytest.mark.parametrize('after', ['none', 'magnet', 'gone_world'])
def test_the_ellipsoid_is_dropped_when_the_soft_iron_is_removed(after):
    """Drop the correction once the soft iron (and maybe the magnet) is gone.

    Once the raw field, or the raw field less a sphere's offset (a magnet left behind: the
    sphere test's case), explains the last 15 s; the second did not drop before review19, the
    third (a field disturbed in the world as well) not while the raw field also had to meet
    the ellipsoid's residual and vertical bounds.
    """
    from orientation_estimator.core.soft_iron import BodyEllipsoidTest
    m_b, q = tumble_with_iron(after)
    n = len(m_b)
    S = np.array(SOFT).reshape(3, 3)
    ell = BodyEllipsoidTest()
    ell.note_reference(tuple(m_b[0]))
    changes = []
    for k in range(n):
        if ell.update(0.1 * k, tuple(m_b[k]), tuple(q[k])):
            changes.append((0.1 * k, ell.cal is not None))
        if k == n // 2 - 1:
            assert ell.cal is not None
            assert np.linalg.norm(ell.cal[0] - HARD * 1e6) < 0.5       # µT
            Si = np.linalg.inv(S)                  # raw = S m + b: A ∝ S⁻¹ (det A = 1)
            assert np.abs(ell.cal[1] - Si / np.cbrt(np.linalg.det(Si))).max() < 0.01
    assert ell.cal is None and ell.dropped == 1 and ell.relearn > 0    # the reference anew
    # Applied once it could be (15 s of samples and a prediction), dropped once the last 15 s
    # are without it.
    assert changes[0][0] <= 25.0 and changes[-1][1] is False and 60.0 < changes[-1][0] <= 80.0


def test_the_ellipsoid_is_found_through_field_spikes():
    """Find the soft iron though 10 % of the samples are spiked.

    The fit is refitted without the samples it leaves far off; without that refit none of the
    9 fits was applied.
    """
    from orientation_estimator.core.soft_iron import BodyEllipsoidTest
    m_b, q = tumble_with_iron('none', spikes=0.1, n=600)
    ell = BodyEllipsoidTest()
    ell.note_reference(tuple(m_b[0]))
    for k in range(len(m_b)):
        ell.update(0.1 * k, tuple(m_b[k]), tuple(q[k]))
    assert ell.accepted >= 1 and np.linalg.norm(ell.cal[0] - HARD * 1e6) < 1.0


@pytest.mark.parametrize('after', ['more', 'world', 'world_4'])
def test_the_ellipsoid_stays_for_an_added_magnet_or_a_field_changed_in_the_world(after):
    """Keep the correction while the iron stays.

    A magnet added is the sphere test's offset on the corrected field (dropping the correction
    for the raw field left the heading 100-120° off for 10 s: review19b); a field changed in
    the world explains neither hypothesis.
    """
    from orientation_estimator.core.soft_iron import BodyEllipsoidTest
    m_b, q = tumble_with_iron(after)
    ell = BodyEllipsoidTest()
    ell.note_reference(tuple(m_b[0]))
    for k in range(len(m_b)):
        ell.update(0.1 * k, tuple(m_b[k]), tuple(q[k]))
        if k == len(m_b) // 2 - 1:
            assert ell.cal is not None
    assert ell.dropped == 0 and ell.cal is not None


def test_a_sphere_offset_on_the_corrected_field_needs_the_field_to_show_it():
    """Take an offset beside the ellipsoid only where the field has it (``supports``)."""
    from orientation_estimator.core.soft_iron import BodyEllipsoidTest
    m_b, q = tumble_with_iron('more', n=700)          # the second magnet from 35 s
    ell = BodyEllipsoidTest()
    ell.note_reference(tuple(m_b[0]))
    for k in range(len(m_b)):
        ell.update(0.1 * k, tuple(m_b[k]), tuple(q[k]))
        if k == 340:                                  # 34 s: corrected, no second magnet yet
            b, A = ell.cal
            o = tuple(A @ MORE)                       # the second magnet, corrected
            assert not ell.supports(o) and not ell.supports((3e-6, 0.0, 0.0))
    assert ell.supports(o) and not ell.supports((3e-6, 0.0, 0.0))


@pytest.mark.parametrize('seed', [2, 3])
def test_a_magnet_added_to_an_uncalibrated_sensor_keeps_the_heading(seed):
    # The uncalibrated sensor, corrected; a second magnet from 90 s. Dropping the correction
    # for the raw field there (before review19b) gave 68.6° and 55.7° over 90-135 s; kept, the
    # sphere test finds the magnet on the corrected field: 2.8° and 0.1°.
    rec = simulate(SimConfig(duration=180.0, seed=seed, hard_iron=tuple(HARD), soft_iron=SOFT))
    mag = rec.mag + np.where((rec.t >= 90.0)[:, None], MORE, 0.0)
    p = EkfParams()
    f = make_filter(p)
    r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, mag, ekf=f)
    after = (rec.t >= 90.0) & (rec.t < 135.0)
    h = np.degrees(error_angles(r.q[after], rec.q_true[after])[1])
    assert f.front.ellipsoid.dropped == 0 and np.sqrt(np.mean(h ** 2)) < 5.0


def test_a_creeping_correction_relearns_the_reference():
    """Re-learn the reference once refinements, each within 2 µT, add up.

    They are compared with the correction the reference was learnt under; compared step by
    step (before review19) they never re-learnt.
    """
    from scipy.spatial.transform import Rotation

    from orientation_estimator.core.soft_iron import BodyEllipsoidTest
    earth = np.array([0.0, 19e-6, -44e-6])
    S = np.array(SOFT).reshape(3, 3)
    n = 2400
    rot = Rotation.random(n, random_state=1)
    R, q = rot.as_matrix(), rot.as_quat()[:, [3, 0, 1, 2]]
    t = 0.1 * np.arange(n)
    creep = np.clip((t - 60.0) / 120.0, 0.0, 1.0)[:, None] * np.array([6e-6, 0.0, 0.0])
    m_b = ((np.einsum('nji,j->ni', R, earth) + np.random.default_rng(2).normal(
        scale=0.3e-6, size=(n, 3))) @ S.T + HARD + creep)
    ell = BodyEllipsoidTest()
    ell.note_reference(tuple(m_b[0]))
    relearnt = []
    for k in range(n):
        if ell.update(t[k], tuple(m_b[k]), tuple(q[k])) and ell.relearn > 0:
            relearnt.append(t[k])
            ell.relearn, ell.ref_sum = 0.0, [0.0, 0.0, 0.0, 0.0]   # as the front end does
            ell.note_reference(tuple(m_b[k]))
    assert relearnt[0] < 30.0                       # the first correction
    assert any(60.0 < x for x in relearnt[1:])      # the creep, 6 µT over 120 s
