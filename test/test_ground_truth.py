"""Ground truth of any message type: raw decoding, slerp, world and mounting alignment."""

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from orientation_estimator.eval import groundtruth
from orientation_estimator.eval.metrics import quat_mul_batch
from orientation_estimator.ros import cdr

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _header(frame):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=1700000002, nanosec=987654321), frame_id=frame)


def _messages(frame, child, q):
    quat = T['geometry_msgs/msg/Quaternion'](x=q[1], y=q[2], z=q[3], w=q[0])
    pose = T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0),
                                       orientation=quat)
    vec = T['geometry_msgs/msg/Vector3'](x=0.1, y=0.2, z=0.3)
    zeros9, zeros36 = np.zeros(9), np.zeros(36)
    return {
        'geometry_msgs/msg/QuaternionStamped': T['geometry_msgs/msg/QuaternionStamped'](
            header=_header(frame), quaternion=quat),
        'geometry_msgs/msg/PoseStamped': T['geometry_msgs/msg/PoseStamped'](
            header=_header(frame), pose=pose),
        'nav_msgs/msg/Odometry': T['nav_msgs/msg/Odometry'](
            header=_header(frame), child_frame_id=child,
            pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=zeros36),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](
                twist=T['geometry_msgs/msg/Twist'](linear=vec, angular=vec),
                covariance=zeros36)),
        'sensor_msgs/msg/Imu': T['sensor_msgs/msg/Imu'](
            header=_header(frame), orientation=quat, orientation_covariance=zeros9,
            angular_velocity=vec, angular_velocity_covariance=zeros9,
            linear_acceleration=vec, linear_acceleration_covariance=zeros9),
    }


@pytest.mark.parametrize('frame,child', [('', ''), ('w', 'b'), ('world', 'imu_link'),
                                         ('mocap_world_frame', 'x')])
def test_decode_orientation_of_every_type_against_rosbags(frame, child, rng):
    q = rng.normal(size=4)
    for msgtype, msg in _messages(frame, child, q).items():
        raw = bytes(TS.serialize_cdr(msg, msgtype))
        assert cdr.decode_orientation(raw, msgtype) == (1700000002987654321, tuple(q)), msgtype
    with pytest.raises(cdr.CdrError, match='no ground-truth orientation'):
        cdr.decode_orientation(raw, 'sensor_msgs/msg/MagneticField')
    with pytest.raises(cdr.CdrError):
        cdr.decode_orientation(raw[:40], 'sensor_msgs/msg/Imu')


def _rot(rng, n=None):
    r = Rotation.random(n, random_state=rng.integers(1 << 31))
    q = r.as_quat()                                    # x, y, z, w
    return np.roll(q, 1, axis=-1)


def _close(q1, q2):
    """Return the largest angle (rad) between rows of two quaternion arrays (sign-blind)."""
    d = np.abs(np.sum(np.atleast_2d(q1) * np.atleast_2d(q2), axis=1))
    return float(np.max(2 * np.arccos(np.clip(d, 0, 1))))


def test_slerp_onto_against_scipy_exact_at_shared_stamps_and_none_across_gaps(rng):
    from scipy.spatial.transform import Slerp
    g_ns = np.arange(0, 2_000_000_000, 20_000_000, dtype=np.int64)       # 50 Hz
    g_ns = np.delete(g_ns, [40, 41, 42])                                  # a dropout
    q = _rot(rng, len(g_ns))
    q[::2] *= -1                                                          # either sign
    gt = groundtruth.GroundTruth(g_ns, q)
    t_ns = np.arange(-10_000_000, 2_100_000_000, 5_000_000, dtype=np.int64)
    out = groundtruth.slerp_onto(gt, t_ns)
    ref = Slerp(g_ns * 1e-9, Rotation.from_quat(np.roll(q, -1, axis=1)))
    inside = (t_ns >= g_ns[0]) & (t_ns <= g_ns[-1])
    gap = (t_ns > g_ns[39]) & (t_ns < g_ns[40])
    ok = inside & ~gap
    assert np.all(np.isnan(out[~ok])) and np.all(np.isfinite(out[ok]))
    want = np.roll(ref(t_ns[ok] * 1e-9).as_quat(), 1, axis=1)
    assert _close(out[ok], want) < 1e-6             # arccos near 1: ~1e-8 rad of rounding
    shared = np.isin(t_ns, g_ns)
    assert np.array_equal(out[shared], q[np.searchsorted(g_ns, t_ns[shared])])


def test_out_of_order_and_duplicate_ground_truth_stamps_are_sorted_first(rng):
    g_ns = np.arange(0, 1_000_000_000, 20_000_000, dtype=np.int64)
    q = _rot(rng, len(g_ns))
    t_ns = np.arange(0, 1_000_000_000, 7_000_000, dtype=np.int64)
    want = groundtruth.slerp_onto(groundtruth.GroundTruth(g_ns, q), t_ns)
    order = rng.permutation(len(g_ns))
    dup = order[:5]                                   # five samples recorded twice
    gt = groundtruth.GroundTruth(np.concatenate((g_ns[order], g_ns[dup])),
                                 np.concatenate((q[order], q[dup])))
    assert np.array_equal(gt.stamps_ns, g_ns)
    out = groundtruth.slerp_onto(gt, t_ns)
    assert np.array_equal(np.isnan(out), np.isnan(want))
    assert np.allclose(out[np.isfinite(out)], want[np.isfinite(want)], atol=1e-12)


def test_fit_alignment_recovers_world_and_mounting(rng):
    q_est = _rot(rng, 500)
    A, M = _rot(rng), _rot(rng)
    n = len(q_est)
    q_gt = quat_mul_batch(quat_mul_batch(np.tile(A, (n, 1)), q_est), np.tile(M, (n, 1)))
    al = groundtruth.fit_alignment(q_est, q_gt, 'rotation', mounting=True)
    assert _close(al.world, A) < 1e-6 and _close(al.mounting, M) < 1e-6
    assert _close(al.apply(q_est), q_gt) < 1e-6
    # Heading only (6D): a rotation about the vertical is found, a tilt is not absorbed.
    psi = 1.2
    Rz = np.array([np.cos(psi / 2), 0, 0, np.sin(psi / 2)])
    q_h = quat_mul_batch(np.tile(Rz, (n, 1)), q_est)
    assert _close(groundtruth.fit_alignment(q_est, q_h, 'heading').world, Rz) < 1e-9
    tilt = np.array([np.cos(0.05), np.sin(0.05), 0, 0])
    q_t = quat_mul_batch(np.tile(tilt, (n, 1)), q_h)
    m = groundtruth.score(np.arange(n), q_est, groundtruth.GroundTruth(np.arange(n), q_t),
                          np.ones(n, bool), use_mag=False)
    assert m['inclination'] == pytest.approx(np.degrees(0.1), rel=0.05)
    m9 = groundtruth.score(np.arange(n), q_est, groundtruth.GroundTruth(np.arange(n), q_t),
                           np.ones(n, bool), use_mag=True)
    assert m9['total'] < 1e-4 and m9['world_alignment_deg'] > 60       # deg


def test_plot_draws_the_aligned_estimate(tmp_path, rng):
    from orientation_estimator.tools.playback import plot, replay_bag
    from orientation_estimator.tools.sim import SimConfig, simulate
    rec = simulate(SimConfig(duration=10.0, rate=100.0, seed=4))
    A, M = _rot(rng), _rot(rng)
    bag = _write_gt_bag(tmp_path / 'bag', rec, 'sensor_msgs/msg/Imu', '/mocap/orientation', A, M)
    res = replay_bag(bag, ground_truth='/mocap/orientation', mounting=True)
    png = tmp_path / 'p.png'
    err = plot(res, png, use_mag=True, mounting=True)
    assert png.stat().st_size > 10_000
    ok = np.isfinite(err) & np.array(res.aligned)
    assert ok.sum() > 500
    # The errors drawn are the ones scored: their RMS is the replay's total RMSE.
    assert np.sqrt(np.mean(err[ok] ** 2)) == pytest.approx(res.metrics['total'], rel=1e-6)
    assert res.metrics['total'] < 1.0


def _write_gt_bag(path, rec, msgtype, topic, A, M, every=4):
    """Write IMU and magnetometer of ``rec``, and A ⊗ q_true ⊗ M as ``msgtype`` every 4th."""
    from rosbags.rosbag2 import Writer

    from bagtools import imu_raw, mag_raw
    n = len(rec.t)
    q_gt = quat_mul_batch(quat_mul_batch(np.tile(A, (n, 1)), rec.q_true), np.tile(M, (n, 1)))
    with Writer(path, version=9) as w:
        ci = w.add_connection('/imu/data_raw', 'sensor_msgs/msg/Imu', typestore=TS)
        cm = w.add_connection('/imu/mag', 'sensor_msgs/msg/MagneticField', typestore=TS)
        cg = w.add_connection(topic, msgtype, typestore=TS)
        for k, t in enumerate(rec.t):
            ns = 1_700_000_000_000_000_000 + int(round(t * 1e9))
            w.write(ci, ns, imu_raw(ns, 'imu_link', rec.gyr[k], rec.acc[k]))
            w.write(cm, ns, mag_raw(ns, 'imu_link', rec.mag[k]))
            if k % every == 0:
                msg = _messages('mocap', 'body', q_gt[k])[msgtype]
                sec, nsec = divmod(ns, 1_000_000_000)
                msg.header.stamp = T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)
                w.write(cg, ns + 1000, bytes(TS.serialize_cdr(msg, msgtype)))
    return path


@pytest.mark.parametrize('msgtype', ['nav_msgs/msg/Odometry', 'sensor_msgs/msg/Imu'])
def test_replay_scores_a_rotated_world_and_mounting_at_its_own_rate(tmp_path, msgtype, rng,
                                                                    capsys):
    from orientation_estimator.tools.replay import main
    from orientation_estimator.tools.sim import SimConfig, simulate
    rec = simulate(SimConfig(duration=15.0, rate=100.0, seed=3))
    A, M = _rot(rng), _rot(rng)
    bag = _write_gt_bag(tmp_path / 'bag', rec, msgtype, '/mocap/orientation', A, M)
    args = [str(bag), '--ground-truth', '/mocap/orientation', '--no-progress', '--json']
    assert main(args + ['--mounting']) == 0
    m = json.loads(capsys.readouterr().out)['metrics']
    assert m['total'] < 1.0 and m['scored_over'] == 'all aligned samples', m
    assert m['world_alignment_deg'] == pytest.approx(np.degrees(_close(A, [1, 0, 0, 0])),
                                                     abs=1.0)
    assert m['mounting_deg'] == pytest.approx(np.degrees(_close(M, [1, 0, 0, 0])), abs=1.0)
    assert main(args) == 0                            # without the mounting: far off
    assert json.loads(capsys.readouterr().out)['metrics']['total'] > 10.0
    assert main([str(bag), '--ground-truth', '/imu/mag', '--no-progress']) == 2
    assert 'has type sensor_msgs/msg/MagneticField' in capsys.readouterr().err


def test_simulated_pose_stamped_ground_truth_in_replay_and_tune(tmp_path, capsys):
    from orientation_estimator.tools import replay, simulate, tune
    bags = []
    for s in (1, 2):
        bags.append(str(tmp_path / f'b{s}'))
        assert simulate.main([bags[-1], '--duration', '8', '--rate', '100', '--seed', str(s),
                              '--ground-truth-type', 'PoseStamped']) == 0
    with AnyReader([Path(bags[0])], default_typestore=TS) as r:
        types = {c.topic: c.msgtype for c in r.connections}
    assert types['/ground_truth/pose'] == 'geometry_msgs/msg/PoseStamped'
    assert '/ground_truth/orientation' not in types
    capsys.readouterr()
    assert replay.main([bags[0], '--ground-truth', '/ground_truth/pose', '--json',
                        '--no-progress']) == 0
    m = json.loads(capsys.readouterr().out)['metrics']
    assert m['scored_over'] == 'movement phases' and m['total'] < 1.0, m
    assert tune.main(bags + ['--ground-truth', '/ground_truth/pose', '--trials', '2',
                             '--storage', f'sqlite:///{tmp_path / "t.db"}', '--params',
                             'acc_noise_density', '--output', str(tmp_path / 't.yaml'),
                             '--no-progress']) == 0
    assert 'ground truth /ground_truth/pose' in (tmp_path / 't.yaml').read_text()


def _late_recording():
    """Return a simulated recording and an estimate that is its truth 3 ms late."""
    from orientation_estimator.tools.bagio import ImuRecording
    from orientation_estimator.tools.sim import SimConfig, simulate
    sim = simulate(SimConfig(duration=6.0, rate=1000.0, seed=2, max_rate=4.0))
    ns = np.round(sim.t * 1e9).astype(np.int64)
    late = groundtruth.slerp_onto(groundtruth.GroundTruth(ns, sim.q_true), ns - 3_000_000)
    ok = np.all(np.isfinite(late), axis=1)
    rec = ImuRecording(t_imu=sim.t[ok], gyr=sim.gyr[ok], acc=sim.acc[ok], stamps_ns=ns[ok],
                       t_gt=sim.t, q_gt=sim.q_true, gt_stamps_ns=ns,
                       movement_intervals=[(3.5, 5.5)])
    return rec, late[ok]


def _gt_timing_bench():
    from conftest import load_bench
    return load_bench('gt_timing')


def test_gt_timing_bench_finds_a_lag_of_the_estimate():
    # bench/gt_timing.py scores an estimate against the truth at t - s: an estimate that is the
    # truth 3 ms late has its smallest inclination error at s = 3 ms, and none there.
    bench = _gt_timing_bench()
    rec, late = _late_recording()
    shifts = np.arange(0.0, 6.01, 1.0)
    r = bench.shifted_scores(rec, late, None, shifts)
    incl = [x[0] for x in r]
    assert int(np.argmin(incl)) == 3 and incl[3] < 1e-6 < 0.1 < incl[0]


def test_gt_timing_bench_reports_no_lag_where_there_is_none(tmp_path, monkeypatch, capsys):
    # The whole bench on a simulated bag in BROAD's layout: the simulator's gyro sample is the
    # mean rate over the interval before its stamp, as the filter takes it, so the estimate
    # does not lag its truth and the best shift of the grid is 0.
    from orientation_estimator.tools.simulate import main as simulate_main
    assert simulate_main([str(tmp_path / '01_sim'), '--duration', '20', '--rate', '400',
                          '--max-rate', '4', '--translation', '0']) == 0
    bench = _gt_timing_bench()
    monkeypatch.setattr('sys.argv', ['gt_timing.py', '--broad', str(tmp_path), '--no-vqf',
                                     '--shifts=-1.5:1.5:0.75'])
    assert bench.main() == 0
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.startswith('01_sim'))
    rate, at0, best, s, cov0, covb = (float(x) for x in row.split()[1:7])
    assert s == 0.0 and best == at0 and rate > 1.0
    assert 'ours: best shift median 0.0 ms' in out


def test_broad_score_takes_the_coverage_against_a_shifted_truth_only():
    # eval.broad.score(coverage_shift_ns=...): an estimate that is the truth 3 ms late, with a
    # tiny published covariance, is covered nowhere against the truth as recorded and
    # everywhere against the truth 3 ms earlier; its RMSEs stay those of the recorded truth.
    from orientation_estimator.eval.broad import score
    rec, late = _late_recording()
    cov = np.tile(np.eye(2) * 1e-10, (len(late), 1, 1))     # tilt (x, y), rad²
    plain = score(rec, late, cov, True)
    shifted = score(rec, late, cov, True, coverage_shift_ns=3_000_000)
    assert plain['within_2sigma'] < 0.05 and shifted['within_2sigma'] > 0.99
    assert shifted['total'] == plain['total'] > 0.1


def test_evaluate_many_reads_each_bag_once_and_scores_as_evaluate(tmp_path, monkeypatch):
    # The BROAD regression test scores four estimators per trial in one pass (each bag read
    # once): each must score what evaluate() gives that estimator alone.
    from orientation_estimator.eval import broad
    from orientation_estimator.tools import bagio
    from orientation_estimator.tools.sim import SimConfig, simulate
    from orientation_estimator.tools.simulate import write_bag
    folder = tmp_path / 'trials'
    folder.mkdir()
    for s in (1, 2):                          # BROAD-style: each bag with its sidecar
        write_bag(folder / f'b{s}', simulate(SimConfig(duration=6.0, rate=100.0, seed=s)))
    ests = {'orientation': (broad.ours({}), (True, False)),
            'rate': (broad.ours({'model': 'orientation_rate'}), (True,))}
    reads = []

    def counted(path, *a, **kw):
        reads.append(path)
        return bagio.read_recording(path, *a, **kw)
    with monkeypatch.context() as m:
        m.setattr(broad, 'read_recording', counted)
        many = broad.evaluate_many(folder, ests, processes=1)
    assert sorted(p.name for p in reads) == ['b1', 'b2']
    for name, (est, modes) in ests.items():
        assert many[name] == broad.evaluate(folder, est, modes, processes=1), name
    assert set(many['orientation']['b1']) == {'9D', '6D'} and set(many['rate']['b2']) == {'9D'}
