"""replay's batch path (ros.batch) and its reading and writing processes equal the node's path.

The node feeds the pipeline one message at a time; replay hands it runs of messages
(:func:`run_chunk`) and falls back to one at a time for a run in which any check would fire.
Whatever the input, both give the same bytes, state, counts and totals.
"""

import subprocess
import sys

import numpy as np
import pytest

from bagtools import TS, imu_raw, mag_raw, write_sim_bag
from orientation_estimator.ros import cdr
from orientation_estimator.ros.batch import IMU, MAG, run_chunk
from orientation_estimator.ros.compare import bit_equal
from orientation_estimator.ros.pipeline import Pipeline
from orientation_estimator.tools.bagio import open_bag, iter_messages
from orientation_estimator.tools.demo import SAMPLE
from orientation_estimator.tools.playback import replay_bag
from orientation_estimator.tools.sim import SimConfig, simulate

T0 = 1_700_000_000_000_000_000


def sim_stream(seconds=6.0, rate=200.0, mag_every=2, seed=3):
    """Return ``[(kind, raw)]``: a simulated IMU with a magnetometer at rate / mag_every."""
    rec = simulate(SimConfig(duration=seconds, rate=rate, seed=seed))
    out = []
    for k, t in enumerate(rec.t):
        ns = T0 + int(round(t * 1e9))
        out.append((IMU, imu_raw(ns, 'imu_link', rec.gyr[k], rec.acc[k])))
        if k % mag_every == 0:
            out.append((MAG, mag_raw(ns, 'imu_link', rec.mag[k])))
    return out


def feed(p, stream, outs):
    """Give ``stream`` to ``p`` one message at a time (the node's path), outputs into ``outs``."""
    for kind, raw in stream:
        if kind == MAG:
            p.on_mag(raw)
        else:
            o = p.on_imu(raw)
            if o is not None:
                outs.append(o)


def one_at_a_time(values, stream):
    p = Pipeline(values)
    outs = []
    feed(p, stream, outs)
    return p, outs


def in_runs(values, stream, size):
    """Feed ``stream`` as replay does; return the pipeline, outputs and runs taken at once."""
    p = Pipeline(values)
    outs, batched = [], 0
    for s in range(0, len(stream), size):
        run = stream[s:s + size]
        got = run_chunk(p, [k for k, _ in run], [r for _, r in run])
        if got is not None:
            batched += 1
            outs.extend(zip(got.imu, got.odometry))
        else:
            feed(p, run, outs)
    return p, outs, batched


def assert_same(a, b):
    assert bit_equal(a.snapshot(), b.snapshot())
    assert a.counts == b.counts
    assert (a.imu_in, a.imu_out, a.mag_in, a.mag_used) == (b.imu_in, b.imu_out, b.mag_in,
                                                           b.mag_used)
    assert bit_equal(a.summary(), b.summary())


@pytest.mark.parametrize('values', [{}, {'use_mag': False}, {'model': 'orientation_rate'},
                                    {'expected_frame_id': 'imu_link'}])
def test_clean_runs_are_taken_at_once_with_the_same_bytes(values):
    stream = sim_stream()
    ref, ref_out = one_at_a_time(values, stream)
    p, out, batched = in_runs(values, stream, 500)
    assert batched == -(-len(stream) // 500)           # every run at once
    assert [tuple(o) for o in out] == [tuple(o) for o in ref_out] and len(out) > 1000
    assert_same(ref, p)


def _disturbed():
    """Return a stream with, in different runs, what each check of the per-message path drops."""
    s = sim_stream(seconds=12.0)
    imu_at = [i for i, (k, _) in enumerate(s) if k == IMU]

    def stamp(i):
        return cdr.decode_imu(s[i][1]).stamp_ns
    bad = {
        imu_at[300]: (IMU, imu_raw(stamp(imu_at[300]), 'imu_link', [float('nan'), 0, 0],
                                   [0, 0, 9.81])),
        imu_at[700]: (IMU, imu_raw(stamp(imu_at[700]), 'imu_link', [0, 0, 0], [0, 0, 0])),
        imu_at[1100]: (IMU, imu_raw(stamp(imu_at[1100]) - 10**9, 'imu_link', [0, 0, 0],
                                    [0, 0, 9.81])),          # a stray stamp 1 s back
        imu_at[1500]: (IMU, imu_raw(stamp(imu_at[1500]), 'other_frame', [0, 0, 0],
                                    [0, 0, 9.81])),
        imu_at[1900]: (IMU, imu_raw(stamp(imu_at[1900]), 'imu_link', [0, 0, 0],
                                    [0, 0, 9.81], acc_cov0=-1.0)),
    }
    out = [bad.get(i, x) for i, x in enumerate(s)]
    mag_at = [i for i, (k, _) in enumerate(out) if k == MAG]
    out[mag_at[650]] = (MAG, mag_raw(T0 + 3 * 10**9, 'imu_link', [40.0, 0.0, -30.0]))  # µT
    late = mag_at[1000]
    out.insert(late + 1, out.pop(late))       # one magnetometer message after the next IMU
    # A pause of 2 s (a gap: re-align) in the middle of a run.
    k = imu_at[2200]
    shifted = []
    for kind, raw in out[k:]:
        m = cdr.decode_imu(raw) if kind == IMU else cdr.decode_mag(raw)
        ns = m.stamp_ns + 2 * 10**9
        shifted.append((kind, imu_raw(ns, m.frame_id, m.gyr, m.acc) if kind == IMU
                        else mag_raw(ns, m.frame_id, m.mag)))
    return out[:k] + shifted


@pytest.mark.parametrize('size', [64, 500, 4096])
def test_runs_where_a_check_fires_go_one_at_a_time_and_change_nothing(size):
    stream = _disturbed()
    ref, ref_out = one_at_a_time({}, stream)
    p, out, batched = in_runs({}, stream, size)
    n_runs = -(-len(stream) // size)
    assert [tuple(o) for o in out] == [tuple(o) for o in ref_out]
    assert_same(ref, p)
    for key in ('non_finite', 'zero_acc', 'out_of_order', 'unexpected_frame',
                'no_linear_acceleration', 'mag_units', 'mag_late', 'gap'):
        assert ref.counts[key] >= 1, key               # every check did fire
    if size < 4096:
        assert 0 < batched < n_runs


def test_a_run_given_up_midway_leaves_the_pipeline_untouched():
    stream = sim_stream()
    p = Pipeline({})
    head = stream[:400]
    assert run_chunk(p, [k for k, _ in head], [r for _, r in head]) is not None
    before = p.snapshot()
    counts = (dict(p.counts), p.imu_in, p.imu_out, p.mag_in, p.mag_used)
    # A jump of 1 s ahead at the 150th message: found by the loop, after 149 were fused.
    tail = stream[400:800]
    m = cdr.decode_imu(tail[150][1]) if tail[150][0] == IMU else cdr.decode_imu(tail[151][1])
    i = 150 if tail[150][0] == IMU else 151
    tail[i] = (IMU, imu_raw(m.stamp_ns + 10**9, 'imu_link', m.gyr, m.acc))
    assert run_chunk(p, [k for k, _ in tail], [r for _, r in tail]) is None
    assert bit_equal(p.snapshot(), before)
    assert (dict(p.counts), p.imu_in, p.imu_out, p.mag_in, p.mag_used) == counts


def test_batch_encoders_and_decoder_equal_the_single_ones():
    rng = np.random.default_rng(7)
    rows, raws = [], []
    for k in range(40):
        ns = T0 + 123_456_789 + k * 3_500_000
        v = rng.normal(size=37)
        raws.append(cdr.encode_imu(ns, 'imu_link', (v[3], v[0], v[1], v[2]), tuple(v[4:13]),
                                   tuple(v[13:16]), tuple(v[16:25]), tuple(v[25:28]),
                                   tuple(v[28:37])))
        rows.append(v)
    frame, stamps, body = cdr.decode_batch(raws, cdr.IMU_BODY)
    assert frame == 'imu_link' and np.array_equal(body, np.array(rows))
    assert stamps.tolist() == [cdr.decode_imu(r).stamp_ns for r in raws]
    recs = cdr.encode_imu_batch(stamps.tolist(), frame, body)
    assert list(recs) == raws and len(recs) == 40 and recs[7] == raws[7] and recs[-1] == raws[-1]
    with pytest.raises(IndexError):
        recs[40]
    odom = rng.normal(size=(3, 85))
    assert list(cdr.encode_odometry_batch(stamps[:3].tolist(), 'odom', 'imu_link', odom)) == [
        cdr.encode_odometry(int(t), 'odom', 'imu_link', tuple(o[0:3]), (o[6], o[3], o[4], o[5]),
                            tuple(o[7:43]), tuple(o[43:46]), tuple(o[46:49]), tuple(o[49:85]))
        for t, o in zip(stamps[:3].tolist(), odom)]
    assert cdr.decode_batch(raws[:3] + [raws[3] + b'\x00'], cdr.IMU_BODY) is None
    other = cdr.encode_imu(T0, 'imu', (1, 0, 0, 0), (0,) * 9, (0,) * 3, (0,) * 9, (0,) * 3,
                           (0,) * 9)
    assert cdr.decode_batch(raws[:3] + [other], cdr.IMU_BODY) is None      # another frame


def _bag_messages(path):
    r = open_bag(path)
    try:
        return [(c.topic, t, bytes(raw)) for c, t, raw in iter_messages(r, r.connections)]
    finally:
        r.close()


RUN_REPLAY = """
import hashlib, json, sys
from orientation_estimator.tools.bagruns import can_fork
from orientation_estimator.tools.playback import replay_bag
res = replay_bag(sys.argv[1], {}, sys.argv[2], fast=sys.argv[3] == 'fast')
print(json.dumps({'can_fork': can_fork(), 'q': hashlib.sha256(repr(res.q).encode()).hexdigest(),
                  'metrics': res.metrics, 'summary': res.summary}))
"""


def test_replay_with_reading_and_writing_processes_equals_one_message_at_a_time(tmp_path):
    # A fresh interpreter, where replay forks its reader and writer (no rclpy threads here).
    import json
    got = {}
    for mode in ('fast', 'slow'):
        out = tmp_path / mode
        r = subprocess.run([sys.executable, '-c', RUN_REPLAY, str(SAMPLE), str(out), mode],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        got[mode] = json.loads(r.stdout.splitlines()[-1]), _bag_messages(out)
    import os
    if (os.cpu_count() or 1) > 1:
        assert got['fast'][0]['can_fork']
    assert got['fast'][0] == got['slow'][0]
    assert got['fast'][1] == got['slow'][1] and len(got['fast'][1]) > 10000


def test_in_process_replay_equals_one_message_at_a_time(tmp_path):
    a = replay_bag(SAMPLE, {}, tmp_path / 'a')
    b = replay_bag(SAMPLE, {}, tmp_path / 'b', fast=False)
    for k in ('stamps_ns', 'q', 'cov_xy', 'aligned', 'gt_ns', 'gt_q', 'metrics', 'summary'):
        assert bit_equal(getattr(a, k), getattr(b, k)), k
    assert _bag_messages(tmp_path / 'a') == _bag_messages(tmp_path / 'b')


def test_a_broken_ground_truth_is_reported_by_the_reading_process(tmp_path):
    from rosbags.rosbag2 import Reader, Writer
    src = write_sim_bag(tmp_path / 'sim', SimConfig(duration=3.0))
    bad = tmp_path / 'bad'
    with Reader(src) as r, Writer(bad, version=9) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=TS)
                 for c in r.connections}
        for k, (c, t, raw) in enumerate(r.messages()):
            if c.topic == '/ground_truth/orientation' and k > 300:
                raw = raw[:10]                           # truncated
            w.write(conns[c.id], t, raw)
    code = ('import multiprocessing, sys\n'
            'from orientation_estimator.tools.playback import replay_bag\n'
            'from orientation_estimator.tools.bagio import BagError\n'
            'try:\n    replay_bag(sys.argv[1], {}, fast=sys.argv[2] == "fast")\n'
            'except BagError as e:\n    print("BagError:", e)\n'
            'print("children left:", len(multiprocessing.active_children()))\n')
    for mode in ('fast', 'slow'):
        r = subprocess.run([sys.executable, '-c', code, str(bad), mode], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert 'BagError:' in r.stdout and 'ground truth on /ground_truth/orientation' in r.stdout
        assert str(bad) in r.stdout and 'children left: 0' in r.stdout


def test_a_run_given_up_late_restores_the_online_hard_iron_test_too():
    # A hard iron appears at 25 s; one duplicated IMU stamp at 54.5 s makes the loop give up on
    # its run after the iron test has taken window decisions in it: they must be undone too.
    rec = simulate(SimConfig(duration=80.0, rate=100.0, seed=3,
                             hard_iron=(15e-6, -10e-6, 12e-6), iron_start=25.0))
    stream, prev = [], None
    for k, t in enumerate(rec.t):
        ns = T0 + int(round(t * 1e9))
        stream.append((IMU, imu_raw(prev if k == 5450 else ns, 'imu_link', rec.gyr[k],
                                    rec.acc[k])))
        if k % 2 == 0:
            stream.append((MAG, mag_raw(ns, 'imu_link', rec.mag[k])))
        prev = ns
    ref, ref_out = one_at_a_time({}, stream)
    p, out, batched = in_runs({}, stream, 4096)
    assert ref.counts['duplicate_stamp'] == 1 and 0 < batched < -(-len(stream) // 4096)
    assert ref.ekf.front.hard_iron.accepted > 0          # the iron test did decide
    assert [tuple(o) for o in out] == [tuple(o) for o in ref_out]
    assert_same(ref, p)                                  # the snapshot holds the iron test


CHILDREN = """
import multiprocessing, sys
from orientation_estimator.tools.bagio import BagError
from orientation_estimator.tools.playback import replay_bag
try:
    replay_bag(sys.argv[1], {}, sys.argv[2] if len(sys.argv) > 2 else None)
except BagError as e:
    print('BagError:', e)
print('children left:', len(multiprocessing.active_children()))
"""


def test_a_writer_that_fails_midway_is_reported_without_a_hang(tmp_path):
    # The forked writer inherits a BagWriter that fails after 5000 messages (a full disk).
    code = ('from orientation_estimator.tools import bagio\n'
            'w0, n = bagio.BagWriter.write, [0]\n'
            'def full(self, *a):\n'
            '    n[0] += 1\n'
            '    if n[0] > 5000:\n'
            '        raise OSError(28, "No space left on device")\n'
            '    w0(self, *a)\n'
            'bagio.BagWriter.write = full\n' + CHILDREN)
    r = subprocess.run([sys.executable, '-c', code, str(SAMPLE), str(tmp_path / 'out')],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'BagError: writing' in r.stdout and 'No space left on device' in r.stdout, r.stdout
    assert 'children left: 0' in r.stdout


def test_ctrl_c_ends_replay_with_its_processes_and_a_readable_output(tmp_path):
    import os
    import signal
    import time
    from orientation_estimator.eval.live import venv_executable
    # A replay that ends before the interrupt reaches it (a fast run, or the signal landing in
    # its last moments) has tested nothing: then again, on a recording four times as long.
    for duration in (120.0, 480.0):
        out = tmp_path / f'out{duration:.0f}'
        bag = write_sim_bag(tmp_path / f'long{duration:.0f}',
                            SimConfig(duration=duration, rate=400.0))
        # Ctrl-C's default action restored in the child: a SIGINT ignored by this process (a
        # test before this one can leave it so) is inherited, and Python then installs no
        # KeyboardInterrupt for it: replay ran to its end under the whole suite.
        p = subprocess.Popen([str(venv_executable('replay')), str(bag), '--output', str(out),
                              '--no-progress'], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        kids = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(kids) < 2 and p.poll() is None:
            kids = subprocess.run(['pgrep', '-P', str(p.pid)], capture_output=True,
                                  text=True).stdout.split()
            time.sleep(0.05)
        if len(kids) < 2 and p.poll() is not None:
            p.communicate()
            continue                                  # ended before it could be watched
        if len(kids) < 2:
            pytest.skip('replay did not fork its reader and writer here (one core?)')
        # Interrupt once the writer has written something or after 1 s, long before the end of
        # the longer recording (the writer may hold its first chunk until it closes).
        soon = time.monotonic() + 1.0
        while time.monotonic() < soon and p.poll() is None and not any(
                f.stat().st_size > 0 for f in out.glob('*.mcap')):
            time.sleep(0.02)
        p.send_signal(signal.SIGINT)
        text, _ = p.communicate(timeout=60)
        if p.returncode == 0:
            continue                                  # it had finished: try the longer one
        break
    assert p.returncode == 130, text
    assert 'interrupted' in text and 'Traceback' not in text, text
    time.sleep(0.5)
    assert not [k for k in kids if os.path.exists(f'/proc/{k}')]
    assert 0 < len(_bag_messages(out))                  # closed: a readable bag


@pytest.mark.parametrize('fast', [True, False])
def test_an_exception_in_replay_is_counted_and_the_replay_goes_on(tmp_path, monkeypatch, fast):
    # A bug hit by one message (here injected into the filter at the 300th sample) must not
    # abort a replay, as it does not stop the node: the message is dropped and counted.
    from orientation_estimator.core.models import OrientationEKF
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=3.0))
    clean = replay_bag(bag, {})
    update, t_bad = OrientationEKF.update_imu, clean.stamps_ns[299]

    def broken(self, t, gyr, acc):
        if abs(t - (t_bad - clean.stamps_ns[0]) * 1e-9) < 1e-6:
            raise ZeroDivisionError('injected')
        return update(self, t, gyr, acc)
    monkeypatch.setattr(OrientationEKF, 'update_imu', broken)
    warned = []
    res = replay_bag(bag, {}, tmp_path / 'out', warn=warned.append, fast=fast)
    # the batch path's fault is warned; its message, one at a time, is counted, as the node does
    assert res.summary['dropped_internal_error'] == 1, res.summary
    assert res.imu_out == clean.imu_out - 1 and t_bad not in res.stamps_ns
    assert any('injected' in w for w in warned)
    assert res.stamps_ns[:299] == clean.stamps_ns[:299]
    assert res.q[:299] == clean.q[:299]


def test_replay_writes_the_estimates_held_over_a_stall(tmp_path):
    # Review ux22 M3: the messages held to confirm a timeline after a 30 ms stall reach the
    # output bag and the scores (published late, as the node publishes them).
    from rosbags.rosbag2 import Writer
    rec = simulate(SimConfig(duration=4.0, rate=200.0, seed=2))
    bag = tmp_path / 'stall'
    with Writer(bag, version=9) as w:
        c = w.add_connection('/imu/data_raw', 'sensor_msgs/msg/Imu', typestore=TS)
        for k, t in enumerate(rec.t):
            ns = T0 + int(round(t * 1e9)) + (30_000_000 if k >= 400 else 0)
            w.write(c, ns, imu_raw(ns, 'imu_link', rec.gyr[k], rec.acc[k]))
    for fast in (True, False):
        res = replay_bag(bag, {'use_mag': False}, tmp_path / f'out{fast}', fast=fast)
        assert len(res.stamps_ns) == res.imu_out == len(rec.t), (fast, len(res.stamps_ns))
        assert res.summary['published_late'] == 4 and res.stamps_ns == sorted(res.stamps_ns)
        assert len(_bag_messages(tmp_path / f'out{fast}')) >= 2 * len(rec.t)


def test_an_exception_in_the_batch_encoder_leaves_the_pipeline_as_it_was(tmp_path, monkeypatch):
    # Review22: a bug in the batch path after its loop (in the bulk encoder) must leave the
    # pipeline as it found it, as the fault inside the loop does: the run then goes one message
    # at a time and gives every output of the clean replay, none dropped or held.
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=3.0))
    clean = replay_bag(bag, {})
    encode, calls = cdr.encode_imu_batch, []

    def broken(*args):
        calls.append(1)
        if len(calls) == 1:
            raise ZeroDivisionError('injected into the encoder')
        return encode(*args)
    monkeypatch.setattr(cdr, 'encode_imu_batch', broken)
    warned = []
    res = replay_bag(bag, {}, tmp_path / 'out', warn=warned.append, fast=True)
    assert any('injected' in w for w in warned)
    assert res.imu_out == clean.imu_out, res.summary
    assert res.stamps_ns == clean.stamps_ns
    assert np.array_equal(np.array(res.q), np.array(clean.q))


@pytest.mark.parametrize('frame', ['', '/imu_link'])
def test_a_frame_id_tf2_cannot_use_is_counted_on_the_batch_path_too(frame):
    """Review ux24 M6: the per-message path counts such a frame; replay's runs must as well."""
    stream = [(k, imu_raw(m.stamp_ns, frame, m.gyr, m.acc) if k == IMU
               else mag_raw(m.stamp_ns, frame, m.mag))
              for k, m in ((k, cdr.decode_imu(r) if k == IMU else cdr.decode_mag(r))
                           for k, r in sim_stream(seconds=3.0))]
    ref, ref_out = one_at_a_time({}, stream)
    p, out, _ = in_runs({}, stream, 500)
    assert [tuple(o) for o in out] == [tuple(o) for o in ref_out]
    assert_same(ref, p)
    assert ref.counts['frame_id_empty' if not frame else 'frame_id_slash'] == ref.imu_out
