"""The replay executable: bags in (MCAP, sqlite3), bags out, metrics, plots, clear errors."""

import json
import math

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer

from bagtools import TS, write_sim_bag
from orientation_estimator.tools.demo import SAMPLE
from orientation_estimator.tools.playback import replay_bag
from orientation_estimator.tools.replay import main
from orientation_estimator.tools.sim import SimConfig


def test_sample_replay_writes_one_output_per_imu_message(tmp_path, capsys):
    out = tmp_path / 'out'
    assert main([str(SAMPLE), '--output', str(out), '--plot', str(tmp_path / 'p.png'),
                 '--no-progress', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['imu_in'] == report['imu_out'] == 17143
    m = report['metrics']
    assert m['scored_over'] == 'movement phases'
    assert m['total'] < 3.0 and m['inclination'] < 2.0
    assert (tmp_path / 'p.png').stat().st_size > 10_000
    with AnyReader([SAMPLE], default_typestore=TS) as r:
        stamps = [t for c, t, _ in r.messages() if c.topic == '/imu/data_raw']
    with AnyReader([out], default_typestore=TS) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        assert topics == {'/imu/data': 'sensor_msgs/msg/Imu',
                          '/odometry/imu': 'nav_msgs/msg/Odometry'}
        imu = [(t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()
               if c.topic == '/imu/data']
        odom = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()
                if c.topic == '/odometry/imu']
    assert [t for t, _ in imu] == stamps and len(odom) == len(stamps)
    first, last = imu[0][1], imu[-1][1]
    assert first.header.frame_id == 'imu_link'
    assert first.orientation_covariance[0] == -1.0          # not aligned yet
    assert last.orientation_covariance[0] > 0
    q = last.orientation
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-12)
    assert odom[-1].header.frame_id == 'odom' and odom[-1].child_frame_id == 'imu_link'
    assert odom[-1].pose.covariance[0] == 1e6               # position unknown


def test_sqlite3_bag_and_parameter_override(tmp_path, capsys):
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=20.0, seed=2), storage='sqlite3')
    assert main([str(bag), '-p', 'use_mag:=false', '--no-progress', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['mag_used'] == 0 and report['imu_out'] == 4000
    assert report['metrics']['scored_over'] == 'all aligned samples'
    assert report['metrics']['inclination'] < 1.0


def test_offline_equals_core_batch(tmp_path):
    from orientation_estimator.core import run_batch
    from orientation_estimator.ros.params import ekf_params
    from orientation_estimator.tools.sim import simulate
    cfg = SimConfig(duration=15.0, seed=4)
    bag = write_sim_bag(tmp_path / 'sim', cfg)
    res = replay_bag(bag)
    rec = simulate(cfg)
    ns = np.round(rec.t * 1e9).astype(np.int64)          # the stamps written to the bag
    t = (ns - ns[0]) * 1e-9
    r = run_batch(ekf_params({}), t, rec.gyr, rec.acc, t, rec.mag)
    assert np.abs(np.array(res.q) - r.q).max() < 1e-9


def test_errors_are_clear(tmp_path, capsys):
    assert main([str(tmp_path / 'missing'), '--no-progress']) == 2
    assert 'no such bag' in capsys.readouterr().err
    bag = write_sim_bag(tmp_path / 'other', SimConfig(duration=2.0), imu_topic='/imu/other')
    assert main([str(bag), '--no-progress']) == 2
    err = capsys.readouterr().err
    assert "no topic '/imu/data_raw'" in err and '/imu/other' in err
    wrong = tmp_path / 'wrong'
    with Writer(wrong, version=9) as w:
        c = w.add_connection('/imu/data_raw', 'std_msgs/msg/String', typestore=TS)
        w.write(c, 1, bytes(TS.serialize_cdr(TS.types['std_msgs/msg/String'](data='x'),
                                             'std_msgs/msg/String')))
    assert main([str(wrong), '--no-progress']) == 2
    assert 'expected sensor_msgs/msg/Imu' in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    gyro_noise_densty: 0.1\n')
    assert main([str(bag), '--params-file', str(bad)]) == 2
    assert 'gyro_noise_densty' in capsys.readouterr().err
    assert main([str(bag), '-p', 'acc_noise_density:=-1.0']) == 2
    assert 'acc_noise_density' in capsys.readouterr().err
    out = tmp_path / 'exists'
    out.mkdir()
    assert main([str(SAMPLE), '--output', str(out), '--no-progress']) == 2
    assert 'exists' in capsys.readouterr().err


def test_output_bag_equals_the_core_run_on_the_same_input(tmp_path):
    # The messages written to the output bag, read back with rosbags' own deserialiser, carry
    # what run_batch (no Pipeline, no encoder) computes on the same samples.
    from orientation_estimator.core import EkfParams, Status, run_batch
    from orientation_estimator.tools.sim import simulate
    cfg = SimConfig(duration=12.0, seed=6)
    bag = write_sim_bag(tmp_path / 'sim', cfg)
    out = tmp_path / 'out'
    assert main([str(bag), '--output', str(out), '--no-progress']) == 0
    with AnyReader([out], default_typestore=TS) as r:
        imu = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()
               if c.topic == '/imu/data']
        odom = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()
                if c.topic == '/odometry/imu']
    rec = simulate(cfg)
    ns = np.round(rec.t * 1e9).astype(np.int64)
    t = (ns - ns[0]) * 1e-9
    ref = run_batch(EkfParams(), t, rec.gyr, rec.acc, t, rec.mag)
    assert len(imu) == len(odom) == len(t)
    q = np.array([(m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z)
                  for m in imu])
    assert np.array_equal(q, ref.q)
    cov = np.array([m.orientation_covariance for m in imu]).reshape(-1, 3, 3)
    running = ref.status == Status.RUNNING
    assert running[-1] and not running[0]
    assert np.array_equal(cov[running], ref.cov[running])
    assert np.all(cov[~running, 0, 0] == -1.0)
    w = np.array([(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z)
                  for m in imu])
    assert np.array_equal(w, ref.omega)
    qo = np.array([(m.pose.pose.orientation.w, m.pose.pose.orientation.x,
                    m.pose.pose.orientation.y, m.pose.pose.orientation.z) for m in odom])
    assert np.array_equal(qo, ref.q)
    wo = np.array([(m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z)
                   for m in odom])
    assert np.array_equal(wo, ref.omega)
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in imu])
    assert np.array_equal(stamps - stamps[0], ns - ns[0])


def test_replay_says_how_much_of_the_movement_came_before_alignment(tmp_path, capsys):
    # A short first rest and a tight alignment bound: the filter aligns at the second rest, and
    # the movement samples before are not scored; replay says how many (review ux21: it did
    # not).
    from orientation_estimator.tools.simulate import main as simulate_main
    bag = tmp_path / 'sim'                  # simulate writes the movement phases' sidecar
    assert simulate_main([str(bag), '--duration', '20', '--seed', '3', '--first-rest',
                          '0.3']) == 0
    capsys.readouterr()
    tight = ['-p', 'aligned_tilt_std:=0.01', '-p', 'use_mag:=false']
    assert main([str(bag), *tight, '--no-progress', '--json']) == 0
    m = json.loads(capsys.readouterr().out)['metrics']
    assert m['not_aligned_in_scope'] > 0 and m['samples_scored'] > 0, m
    assert main([str(bag), *tight, '--no-progress']) == 0
    text = capsys.readouterr().out
    assert f'not scored: {m["not_aligned_in_scope"]} samples of the movement phases' in text
    assert main([str(bag), '--no-progress', '--json']) == 0
    # With the shipped bounds (9D: the heading too) it aligns within the first second of motion.
    assert json.loads(capsys.readouterr().out)['metrics']['not_aligned_in_scope'] < 200 < m[
        'not_aligned_in_scope']
