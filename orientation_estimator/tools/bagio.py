"""Read IMU recordings from rosbag2 bags (MCAP or sqlite3) into arrays, with rosbags.

No ROS installation is needed. Quaternions come out scalar-first ``[w, x, y, z]``.
"""

from __future__ import annotations

import json
import struct
from typing import Any
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..ros.cdr import GROUND_TRUTH_TYPES, CdrError, decode_imu, decode_mag, decode_orientation

Array = NDArray[np.float64]

IMU_TYPE = 'sensor_msgs/msg/Imu'
MAG_TYPE = 'sensor_msgs/msg/MagneticField'
GT_TYPES = GROUND_TRUTH_TYPES
"""Ground-truth orientation types: QuaternionStamped, PoseStamped, Odometry, Imu."""


class BagError(RuntimeError):
    """A bag that cannot be used, with a message that says why."""


@dataclass
class ImuRecording:
    """IMU, magnetometer and optional ground truth of one bag, as arrays (SI units)."""

    t_imu: Array                        # (N,) s, header stamps
    gyr: Array                          # (N, 3) rad/s
    acc: Array                          # (N, 3) m/s²
    t_mag: Array = field(default_factory=lambda: np.zeros(0))
    mag: Array = field(default_factory=lambda: np.zeros((0, 3)))   # (M, 3) T
    t_gt: Array = field(default_factory=lambda: np.zeros(0))
    q_gt: Array = field(default_factory=lambda: np.zeros((0, 4)))  # (K, 4) w, x, y, z
    frame_id: str = ''
    movement_intervals: list[tuple[float, float]] | None = None    # s, closed
    stamps_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    mag_stamps_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    gt_stamps_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    path: Path | None = None

    def movement_mask(self, t: Array) -> Array:
        """Return which of the times ``t`` lie in a movement interval (all, without sidecar)."""
        if not self.movement_intervals:
            return np.ones(len(t), dtype=bool)
        m = np.zeros(len(t), dtype=bool)
        for a, b in self.movement_intervals:
            m |= (t >= a - 1e-9) & (t <= b + 1e-9)
        return m

    def gt_at_imu(self) -> Array:
        """Return the ground truth at each IMU stamp (NaN where there is none), (N, 4)."""
        out = np.full((len(self.t_imu), 4), np.nan)
        if len(self.t_gt) == 0:
            return out
        idx = np.searchsorted(self.t_imu, self.t_gt)
        idx = np.clip(idx, 0, len(self.t_imu) - 1)
        same = np.abs(self.t_imu[idx] - self.t_gt) < 1e-6
        out[idx[same]] = self.q_gt[same]
        return out


def gt_quaternion(msg, msgtype: str) -> tuple[float, float, float, float]:
    """Return ``(w, x, y, z)`` of a deserialised ground-truth message (one of GT_TYPES)."""
    if msgtype == 'geometry_msgs/msg/QuaternionStamped':
        o = msg.quaternion
    elif msgtype in ('geometry_msgs/msg/PoseStamped', 'nav_msgs/msg/Odometry'):
        o = msg.pose.orientation if msgtype.startswith('geometry') else msg.pose.pose.orientation
    else:
        o = msg.orientation
    return o.w, o.x, o.y, o.z


def bag_path(path: str | Path) -> Path:
    """Return the bag directory (or file) for ``path``, with a clear error if it is missing."""
    p = Path(path)
    if not p.exists():
        raise BagError(f'no such bag: {p}')
    return p


def find_sidecar(path: str | Path) -> Path | None:
    """Return the BROAD-style sidecar ``<trial>.json`` beside the bag directory, if present."""
    p = Path(path)
    d = p.parent if p.is_file() else p
    for cand in (d.parent / f'{d.name}.json', d / f'{d.name}.json'):
        if cand.is_file():
            return cand
    return None


def open_bag(path: str | Path):
    """Open a bag with rosbags (MCAP or sqlite3); a :class:`BagError` says why it cannot be."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = bag_path(path)
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises several types for unreadable bags
        raise BagError(f'cannot open bag {p}: {exc}') from exc
    return reader


def input_connections(reader, imu_topic: str, mag_topic: str, gt_topic: str,
                      require_gt: bool = False):
    """Return the ``(imu, mag or None, ground truth or None)`` connections, checking types.

    With ``require_gt`` a missing ground-truth topic, or one of a type without an orientation,
    is a :class:`BagError`; otherwise it is ignored.
    """
    conns = {c.topic: c for c in reader.connections}
    where = reader.paths[0]
    if imu_topic not in conns:
        raise BagError(f'bag {where} has no topic {imu_topic!r} (parameter imu_topic); '
                       f'topics: {sorted(conns)}')
    for topic, want in ((imu_topic, IMU_TYPE), (mag_topic, MAG_TYPE)):
        if topic in conns and conns[topic].msgtype != want:
            raise BagError(f'topic {topic!r} in {where} has type {conns[topic].msgtype}, '
                           f'expected {want}')
    gt = conns.get(gt_topic)
    if require_gt:
        if gt is None:
            raise BagError(f'bag {where} has no ground-truth topic {gt_topic!r}; topics: '
                           f'{sorted(conns)}')
        if gt.msgtype not in GT_TYPES:
            raise BagError(f'ground-truth topic {gt_topic!r} in {where} has type {gt.msgtype}, '
                           f'expected one of {", ".join(GT_TYPES)}')
    return conns[imu_topic], conns.get(mag_topic), (
        gt if gt is not None and gt.msgtype in GT_TYPES else None)


def read_recording(path: str | Path, imu_topic: str = '/imu/data_raw',
                   mag_topic: str = '/imu/mag',
                   gt_topic: str = '/ground_truth/orientation',
                   require_gt: bool = False) -> ImuRecording:
    """Read one bag into an :class:`ImuRecording` (no mag or ground truth: empty arrays).

    The ground truth may be any of :data:`GT_TYPES` (``require_gt``: see
    :func:`input_connections`).
    """
    p = bag_path(path)
    reader = open_bag(p)
    try:
        c_imu, c_mag, c_gt = input_connections(reader, imu_topic, mag_topic, gt_topic,
                                               require_gt)
        wanted = [c for c in (c_imu, c_mag, c_gt) if c is not None]
        imu, mag, gt = [], [], []
        frame_id = ''
        for conn, _, raw in reader.messages(connections=wanted):
            if conn.topic == imu_topic:
                m = decode_imu(raw)
                imu.append((m.stamp_ns, *m.gyr, *m.acc))
                frame_id = m.frame_id
                continue
            if conn.topic == mag_topic:
                mm = decode_mag(raw)
                mag.append((mm.stamp_ns, *mm.mag))
                continue
            try:
                gt.append(decode_orientation(raw, conn.msgtype))
            except CdrError as exc:
                raise BagError(f'{p}: ground truth on {conn.topic}: {exc}') from exc
    finally:
        reader.close()
    if not imu:
        raise BagError(f'topic {imu_topic!r} in {p} has no messages')
    a_imu = np.array(imu, dtype=float)
    stamps_ns = np.array([r[0] for r in imu], dtype=np.int64)
    mag_ns = np.array([r[0] for r in mag], dtype=np.int64)
    a_mag = np.array(mag, dtype=float).reshape(-1, 4)
    gt_ns = np.array([r[0] for r in gt], dtype=np.int64)
    q_gt = np.array([r[1] for r in gt], dtype=float).reshape(-1, 4)
    rec = ImuRecording(t_imu=stamps_ns * 1e-9, gyr=a_imu[:, 1:4], acc=a_imu[:, 4:7],
                       t_mag=mag_ns * 1e-9, mag=a_mag[:, 1:4], t_gt=gt_ns * 1e-9, q_gt=q_gt,
                       frame_id=frame_id, stamps_ns=stamps_ns, mag_stamps_ns=mag_ns,
                       gt_stamps_ns=gt_ns, path=p)
    side = find_sidecar(p)
    if side is not None:
        meta = json.loads(side.read_text())
        iv = meta.get('movement_intervals_ns')
        if iv:
            rec.movement_intervals = [(a * 1e-9, b * 1e-9) for a, b in iv]
    return rec


def iter_messages(reader, connections):
    """Yield ``(connection, log time ns, raw)`` of ``connections`` in log-time order.

    With one bag this reads through its rosbag2 reader directly, without AnyReader's merge of
    several bags (the same messages in the same order, about 15 % faster).
    """
    readers = getattr(reader, 'readers', None)
    if readers is not None and len(readers) == 1 and hasattr(readers[0], 'messages'):
        return readers[0].messages(connections=list(connections))
    return reader.messages(connections=connections)


_MCAP_MESSAGE = struct.Struct('<BQHIQQ')   # opcode, record length, channel, sequence, 2 times


class BagWriter:
    """An MCAP rosbag2 output bag written with rosbags, with a lean per-message path.

    rosbags' writer builds each message record from several small writes; :meth:`write` packs
    the same record (opcode 0x05, channel id, sequence 0, log and publish time, data) in one
    ``struct.pack`` and keeps the same chunk index and statistics, so the file is byte for byte
    what rosbags writes (tested). Where rosbags' internals differ from what this expects, it
    uses rosbags' own ``Writer.write``.
    """

    def __init__(self, path: str | Path, topics: list[tuple[str, str]]) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.connections = [self.writer.add_connection(t, m, typestore=ts) for t, m in topics]
        st = self.writer.storage
        self._fast = (all(hasattr(st, a) for a in ('chunk', 'channel_stats', 'close_chunk',
                                                   'message_start_time', 'message_end_time'))
                      and hasattr(self.writer, 'min_timestamp'))
        self._storage = st
        self._counts = self.writer.counts

    def write_runs(self, times: list[int], streams: list[tuple[int, Any]]) -> None:
        """Write, for each time ``times[k]``, message ``k`` of every ``(topic index, records)``."""
        for k, t in enumerate(times):
            for index, records in streams:
                self.write(index, t, records[k])

    def write_many(self, items: list[tuple[int, int, bytes]]) -> None:
        """Write ``(topic index, t ns, data)`` items in this order."""
        for index, t, data in items:
            self.write(index, t, data)

    def write(self, index: int, timestamp: int, data: bytes) -> None:
        """Write one serialised message on the ``index``-th topic at ``timestamp`` (ns)."""
        conn = self.connections[index]
        if not self._fast:
            self.writer.write(conn, timestamp, data)
            return
        st = self._storage
        cid = conn.id
        if timestamp < st.message_start_time:     # the storage's and the writer's span
            st.message_start_time = timestamp
        if timestamp > st.message_end_time:
            st.message_end_time = timestamp
        st.channel_stats[cid] += 1
        ch = st.chunk
        if timestamp < ch.message_start_time:
            ch.message_start_time = timestamp
        if timestamp > ch.message_end_time:
            ch.message_end_time = timestamp
        bio = ch.bio
        ch.msgs[cid].append((timestamp, bio.tell()))
        bio.write(_MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        self._counts[cid] += 1
        if bio.tell() > 1 << 20:
            st.close_chunk()

    def close(self) -> None:
        """Finish the bag (index, statistics, metadata.yaml)."""
        w, st = self.writer, self._storage
        if self._fast and sum(self._counts.values()):
            w.min_timestamp = min(w.min_timestamp, st.message_start_time)
            w.max_timestamp = max(w.max_timestamp, st.message_end_time)
        w.close()
