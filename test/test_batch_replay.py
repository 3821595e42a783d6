"""``replay`` of many bags: folders, parallel jobs, a summary table, a failing bag skipped."""

import csv

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer

from bagtools import TS, write_sim_bag
from orientation_estimator.tools.replay import expand_bags, main
from orientation_estimator.tools.sim import SimConfig


def test_folder_and_bags_in_parallel_with_a_failing_bag_skipped(tmp_path, capsys):
    folder = tmp_path / 'fleet'
    folder.mkdir()
    for s in (1, 2):
        write_sim_bag(folder / f'sim{s}', SimConfig(duration=6.0, seed=s))
    broken = folder / 'broken'                 # a bag whose IMU topic has the wrong type
    with Writer(broken, version=9) as w:
        c = w.add_connection('/imu/data_raw', 'std_msgs/msg/String', typestore=TS)
        w.write(c, 1, bytes(TS.serialize_cdr(TS.types['std_msgs/msg/String'](data='x'),
                                             'std_msgs/msg/String')))
    (folder / 'notes.txt').write_text('not a bag')
    extra = write_sim_bag(tmp_path / 'extra', SimConfig(duration=4.0, seed=3), storage='sqlite3')
    assert [p.name for p in expand_bags([folder, extra])] == ['broken', 'sim1', 'sim2', 'extra']
    out = tmp_path / 'out'
    code = main([str(folder), str(extra), '--output-dir', str(out), '--jobs', '2',
                 '--no-progress'])
    assert code == 1                           # one failed, the others done
    cap = capsys.readouterr()
    assert 'broken' in cap.err and 'expected sensor_msgs/msg/Imu' in cap.err
    assert '3/4 bags replayed' in cap.err and '1 failed (skipped)' in cap.err
    assert 'mean' in cap.out and '3 scored' in cap.out
    with open(out / 'summary.csv') as f:
        rows = {r['bag'].rsplit('/', 1)[-1]: r for r in csv.DictReader(f)}
    assert list(rows) == ['broken', 'sim1', 'sim2', 'extra']
    assert rows['broken']['status'] == 'failed'
    assert 'sensor_msgs/msg/Imu' in rows['broken']['error']
    for name, n in (('sim1', 1200), ('sim2', 1200), ('extra', 800)):
        r = rows[name]
        assert r['status'] == 'ok' and int(r['imu_out']) == n, r
        assert 0 < float(r['total_deg']) < 2.0 and r['scored_over'] == 'all aligned samples'
        with AnyReader([out / name], default_typestore=TS) as rd:
            assert sum(c.msgcount for c in rd.connections if c.topic == '/imu/data') == n
    assert not (out / 'broken').exists()       # checked before an output is opened


def test_single_bag_options_refused_for_many(tmp_path, capsys):
    a = write_sim_bag(tmp_path / 'a', SimConfig(duration=2.0))
    b = write_sim_bag(tmp_path / 'b', SimConfig(duration=2.0))
    with pytest.raises(SystemExit) as exc:
        main([str(a), str(b), '--output', str(tmp_path / 'o')])
    assert exc.value.code == 2
    assert 'use --output-dir' in capsys.readouterr().err


def test_lean_writer_writes_what_rosbags_writes(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from orientation_estimator.tools.bagio import BagWriter, iter_messages, open_bag
    from orientation_estimator.tools.demo import SAMPLE
    r = open_bag(SAMPLE)
    conns = list(r.connections)
    msgs = [(c.topic, t, raw) for c, t, raw in iter_messages(r, conns)]
    with AnyReader([SAMPLE], default_typestore=TS) as ar:
        assert [(c.topic, t, raw) for c, t, raw in ar.messages(connections=ar.connections)
                ] == msgs                           # the direct read: same messages, same order
    r.close()
    topics = [(c.topic, c.msgtype) for c in conns]
    k = {c.topic: i for i, c in enumerate(conns)}
    w = Writer(tmp_path / 'ref', version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    cs = [w.add_connection(t, m, typestore=TS) for t, m in topics]
    for topic, t, raw in msgs:
        w.write(cs[k[topic]], t, raw)
    w.close()
    lean = BagWriter(tmp_path / 'new', topics)
    assert lean._fast
    for topic, t, raw in msgs:
        lean.write(k[topic], t, raw)
    lean.close()
    ref = (tmp_path / 'ref' / 'ref.mcap').read_bytes()
    new = (tmp_path / 'new' / 'new.mcap').read_bytes()
    assert len(ref) > 3 << 20                        # several chunks
    assert new == ref.replace(b'ref.mcap', b'new.mcap')
    meta = (tmp_path / 'ref' / 'metadata.yaml').read_text().replace('ref.mcap', 'new.mcap')
    assert (tmp_path / 'new' / 'metadata.yaml').read_text() == meta


def test_single_bag_summary_is_written(tmp_path, capsys):
    a = write_sim_bag(tmp_path / 'a', SimConfig(duration=2.0))
    summary = tmp_path / 'one.csv'
    assert main([str(a), '--summary', str(summary), '--no-progress']) == 0
    assert f'wrote {summary}' in capsys.readouterr().out
    with open(summary) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and rows[0]['bag'] == str(a) and rows[0]['status'] == 'ok'
    assert int(rows[0]['imu_out']) == 400 and float(rows[0]['total_deg']) > 0


def test_batch_refuses_colliding_output_names_and_a_bag_listed_twice(tmp_path, capsys):
    for d in ('x', 'y'):
        (tmp_path / d).mkdir()
    a = write_sim_bag(tmp_path / 'x' / 'run', SimConfig(duration=2.0))
    b = write_sim_bag(tmp_path / 'y' / 'run', SimConfig(duration=2.0, seed=2))
    out = tmp_path / 'out'
    assert main([str(a), str(b), '--output-dir', str(out), '--no-progress']) == 2
    assert 'would both write' in capsys.readouterr().err
    assert not out.exists()                    # refused before anything was written
    assert main([str(a), str(tmp_path / 'x' / '..' / 'x' / 'run'), '--no-progress']) == 2
    assert 'listed twice' in capsys.readouterr().err


def test_a_bag_without_magnetometer_fails_by_name_and_the_mean_skips_the_unscored(tmp_path,
                                                                                  capsys):
    # Review ux22 M4: a bag without /imu/mag was "ok" with NaN scores (9D never aligns), which
    # made the batch mean NaN; the batch also dropped every per-bag warning.
    folder = tmp_path / 'fleet'
    folder.mkdir()
    write_sim_bag(folder / 'good', SimConfig(duration=6.0, seed=1))
    write_sim_bag(folder / 'nomag', SimConfig(duration=6.0, seed=2), with_mag=False)
    write_sim_bag(folder / 'ut', SimConfig(duration=6.0, seed=3, mag_field=(0.0, 20.0, -44.0)))
    code = main([str(folder), '--output-dir', str(tmp_path / 'out'), '--no-progress'])
    cap = capsys.readouterr()
    assert code == 1
    assert "no magnetometer messages on '/imu/mag'" in cap.err and 'use_mag:=false' in cap.err
    assert 'replay: warning: ut: ' in cap.err and 'tesla' in cap.err, cap.err
    mean = [ln for ln in cap.out.splitlines() if ln.startswith('mean')][0]
    assert 'nan' not in mean and '1 scored' in mean, cap.out
    assert main([str(folder / 'nomag'), '-p', 'use_mag:=false']) == 0
    capsys.readouterr()
    assert main([str(folder / 'nomag')]) == 2


def test_a_batch_interrupted_by_ctrl_c_says_so(tmp_path, capsys, monkeypatch):
    # ux22 L2: Ctrl-C on a batch gave a traceback and rc -2
    from orientation_estimator.tools import replay

    def interrupted(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(replay, 'replay_many', interrupted)
    folder = tmp_path / 'fleet'
    folder.mkdir()
    write_sim_bag(folder / 'a', SimConfig(duration=2.0))
    assert main([str(folder), '--output-dir', str(tmp_path / 'out'), '--no-progress']) == 130
    assert 'replay: interrupted' in capsys.readouterr().err
