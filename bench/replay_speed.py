"""Replay speed: where the time of ``replay`` goes, beside a plain rosbags copy (the floor).

    .venv/bin/python bench/replay_speed.py [BAG] [--repeat 3] [-p name:=value ...]

On one bag (default BROAD trial 01), in one run, best of ``--repeat``:

* the floor: a plain rosbags read + write copy of the bag's input topics (raw bytes, MCAP out);
* ``replay`` as users run it (bag in, bag out, metrics), and ``replay`` without an output bag;
* ``replay`` one message at a time (``fast=False``: the node's per-message path, no runs and
  no reading process);
* the split: read (iterate the input messages), decode (the CDR decoders), filter
  (:func:`run_batch` on the decoded arrays: the same update calls), pipeline (the node's
  per-message path: checks, filter, encode), the same in runs
  (:mod:`orientation_estimator.ros.batch`, as ``replay`` feeds them), write (the encoded output
  into an MCAP bag with :class:`~orientation_estimator.tools.bagio.BagWriter`, as ``replay``
  writes it; beside it rosbags' own ``Writer.write``), compression (rosbags' writer with zstd
  chunks, the input bags' setting, over its uncompressed write).

Times are wall-clock on a machine shared with other work: compare the ratios printed in one
run, not figures across runs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from orientation_estimator.ros import cdr  # noqa: E402
from orientation_estimator.ros.params import ekf_params  # noqa: E402
from orientation_estimator.ros.pipeline import Pipeline  # noqa: E402
from orientation_estimator.tools.bagio import BagWriter, open_bag  # noqa: E402
from orientation_estimator.tools.playback import load_values, replay_bag  # noqa: E402

TRIAL_01 = (Path(__file__).resolve().parents[2] / 'shared' / 'broad'
            / '01_undisturbed_slow_rotation_A')
TOPICS = ('/imu/data_raw', '/imu/mag', '/ground_truth/orientation')


def best_of(fn, repeat: int) -> tuple[float, object]:
    """Return the shortest wall time of ``repeat`` calls of ``fn`` and its last result."""
    best, out = float('inf'), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def read_all(bag: Path) -> list[tuple[str, str, int, bytes]]:
    """Return ``(topic, msgtype, log time, raw)`` of the input topics, in bag order."""
    r = open_bag(bag)
    try:
        conns = [c for c in r.connections if c.topic in TOPICS]
        return [(c.topic, c.msgtype, t, raw) for c, t, raw in r.messages(connections=conns)]
    finally:
        r.close()


def copy_bag(bag: Path, out: Path, compress: bool = False) -> int:
    """Copy the input topics of ``bag`` to ``out`` with rosbags, raw bytes (the floor)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    r = open_bag(bag)
    w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    n = 0
    try:
        conns = [c for c in r.connections if c.topic in TOPICS]
        out_c = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in conns}
        for c, t, raw in r.messages(connections=conns):
            w.write(out_c[c.id], t, raw)
            n += 1
    finally:
        r.close()
        w.close()
    return n


def decode_all(msgs) -> tuple[list, list, list]:
    """Decode every message with the CDR decoders."""
    imu, mag, gt = [], [], []
    for topic, msgtype, _, raw in msgs:
        if topic == TOPICS[0]:
            imu.append(cdr.decode_imu(raw))
        elif topic == TOPICS[1]:
            mag.append(cdr.decode_mag(raw))
        else:
            gt.append(cdr.decode_orientation(raw, msgtype))
    return imu, mag, gt


def run_filter(values, imu, mag) -> None:
    """Run :func:`run_batch` on the decoded arrays (the filter's own time)."""
    from orientation_estimator.core import run_batch

    ns = np.array([m.stamp_ns for m in imu], dtype=np.int64)
    mns = np.array([m.stamp_ns for m in mag], dtype=np.int64)
    run_batch(ekf_params(values), (ns - ns[0]) * 1e-9, np.array([m.gyr for m in imu]),
              np.array([m.acc for m in imu]), (mns - ns[0]) * 1e-9,
              np.array([m.mag for m in mag]).reshape(-1, 3))


def run_pipeline(values, msgs) -> list[tuple[int, bytes, bytes]]:
    """Return the encoded output of the node's per-message path (checks, filter, encode)."""
    pipe = Pipeline(values)
    out = []
    for topic, _, t, raw in msgs:
        if topic == TOPICS[0]:
            o = pipe.on_imu(raw)
            if o is not None:
                out.append((t, o[0], o[1]))
        elif topic == TOPICS[1]:
            pipe.on_mag(raw)
    return out


def run_batch_path(values, msgs) -> None:
    """Feed the IMU and magnetometer messages in runs, as ``replay`` does (the batch path)."""
    from orientation_estimator.ros.batch import IMU, MAG, run_chunk
    from orientation_estimator.tools.playback import CHUNK

    pipe = Pipeline(values)
    sensor = [(IMU if m[0] == TOPICS[0] else MAG, m[3]) for m in msgs if m[0] != TOPICS[2]]
    for s in range(0, len(sensor), CHUNK):
        run = sensor[s:s + CHUNK]
        if run_chunk(pipe, [k for k, _ in run], [r for _, r in run]) is None:
            raise RuntimeError('a run fell back to the per-message path')


def write_out(encoded, out: Path) -> None:
    """Write the encoded output into an MCAP bag with :class:`BagWriter`, as ``replay`` does."""
    w = BagWriter(out, [('/imu/data', 'sensor_msgs/msg/Imu'),
                        ('/odometry/imu', 'nav_msgs/msg/Odometry')])
    try:
        for t, a, b in encoded:
            w.write(0, t, a)
            w.write(1, t, b)
    finally:
        w.close()


def write_out_rosbags(encoded, out: Path, compress: bool = False) -> None:
    """Write the encoded output with rosbags' own ``Writer`` (the writer's floor, and zstd)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    ci = w.add_connection('/imu/data', 'sensor_msgs/msg/Imu', typestore=ts)
    co = w.add_connection('/odometry/imu', 'nav_msgs/msg/Odometry', typestore=ts)
    for t, a, b in encoded:
        w.write(ci, t, a)
        w.write(co, t, b)
    w.close()


def main(argv: list[str] | None = None) -> int:
    """Print the split and the floor."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('bag', nargs='?', default=str(TRIAL_01))
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE')
    a = ap.parse_args(argv)
    bag = Path(a.bag)
    if not bag.exists():
        print(f'replay_speed: no bag at {bag} (BROAD lives in ../shared/broad)', file=sys.stderr)
        return 2
    values = load_values(None, a.param)
    rep = a.repeat
    with tempfile.TemporaryDirectory() as tmp:
        k = [0]

        def fresh() -> Path:
            k[0] += 1
            return Path(tmp) / f'o{k[0]}'

        t_floor, n_msgs = best_of(lambda: copy_bag(bag, fresh()), rep)
        t_replay, res = best_of(lambda: replay_bag(bag, values, fresh()), rep)
        t_noout, _ = best_of(lambda: replay_bag(bag, values), rep)
        t_slow, _ = best_of(lambda: replay_bag(bag, values, fresh(), fast=False), rep)
        t_read, msgs = best_of(lambda: read_all(bag), rep)
        t_dec, (imu, mag, _) = best_of(lambda: decode_all(msgs), rep)
        sensor = [m for m in msgs if m[0] != TOPICS[2]]
        t_dec_in, _ = best_of(lambda: decode_all(sensor), rep)
        t_filt, _ = best_of(lambda: run_filter(values, imu, mag), rep)
        t_pipe, enc = best_of(lambda: run_pipeline(values, msgs), rep)
        t_batch, _ = best_of(lambda: run_batch_path(values, msgs), rep)
        t_write, _ = best_of(lambda: write_out(enc, fresh()), rep)
        t_write_rb, _ = best_of(lambda: write_out_rosbags(enc, fresh()), rep)
        t_zstd, _ = best_of(lambda: write_out_rosbags(enc, fresh(), True), rep)
        t_floor_z, _ = best_of(lambda: copy_bag(bag, fresh(), True), rep)
    dur = res.bag_duration_s
    print(f'{bag.name}: {dur:.1f} s of data, {n_msgs} input messages, {res.imu_out} IMU '
          f'outputs (x2 messages), model {res.summary.get("model", values.get("model"))}; '
          f'best of {rep}, wall clock (a shared machine: compare within this run)')
    rows = [
        ('floor: rosbags read + write copy of the input', t_floor),
        ('floor with zstd chunks', t_floor_z),
        ('replay, bag in, bag out (as users run it)', t_replay),
        ('replay without an output bag', t_noout),
        ('replay one message at a time (fast=False: no runs, no prefetch)', t_slow),
        ('  read (iterate the input messages)', t_read),
        ('  decode (CDR decoders, all topics)', t_dec),
        ('  filter (run_batch on the arrays)', t_filt),
        ('  pipeline (decode + checks + filter + encode), per message', t_pipe),
        ('  the same in runs (ros.batch.run_chunk, as replay)', t_batch),
        ('  encode + checks (pipeline - filter - IMU/mag decode)', t_pipe - t_filt - t_dec_in),
        ('  write the output (BagWriter, as replay; MCAP, uncompressed)', t_write),
        ('    the same with rosbags Writer.write (its floor)', t_write_rb),
        ('    compression (rosbags, zstd chunks, extra)', t_zstd - t_write_rb),
    ]
    for name, t in rows:
        print(f'{name:62s} {t:7.3f} s  {dur / t if t > 0 else float("inf"):7.1f}x real time')
    print(f'replay / floor = {t_replay / t_floor:.2f}; replay: {dur / t_replay:.0f}x real time '
          f'(target 100x)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
