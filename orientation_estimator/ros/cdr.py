"""Encode and decode the few messages on the hot path directly as CDR bytes (little endian).

The node and ``replay`` both read ``sensor_msgs/Imu`` and ``sensor_msgs/MagneticField`` and
write ``sensor_msgs/Imu`` and ``nav_msgs/Odometry`` through this module, so the live node
publishes byte for byte what ``replay`` writes into a bag. The layouts are those of ROS 2 Jazzy
(checked against rosbags' and rclpy's serialisers in ``test/test_cdr.py``); a field's offset
depends only on the length of the header's ``frame_id``, so each layout is built once per
frame_id and cached. Quaternions are reordered here, at the message boundary: the core's
``[w, x, y, z]`` becomes ROS's ``(x, y, z, w)``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

_HEADER = struct.Struct('<4siII')       # encapsulation, sec, nanosec, frame_id length
_ENCAPSULATION = b'\x00\x01\x00\x00'    # CDR_LE


class CdrError(ValueError):
    """Bytes that are not the expected message."""


def _align(pos: int, n: int) -> int:
    """Return ``pos`` (relative to the start of the payload) rounded up to a multiple of n."""
    return (pos + n - 1) // n * n


def _read_header(buf: bytes) -> tuple[int, int, str, int]:
    """Return ``(sec, nanosec, frame_id, payload offset after the string)``."""
    if len(buf) < 16 or buf[0:2] != b'\x00\x01':
        raise CdrError('not little-endian CDR (bad encapsulation header)')
    _, sec, nsec, n = _HEADER.unpack_from(buf, 0)
    end = 16 + n
    if n == 0 or end > len(buf):
        raise CdrError('truncated header frame_id')
    frame = buf[16:end - 1].decode('utf-8', errors='replace')
    return sec, nsec, frame, end - 4


@dataclass(slots=True)
class ImuIn:
    """The fields of an incoming ``sensor_msgs/Imu`` that the estimator uses."""

    stamp_ns: int
    frame_id: str
    gyr: tuple[float, float, float]
    acc: tuple[float, float, float]
    gyr_cov0: float
    acc_cov: tuple[float, ...]


@dataclass(slots=True)
class MagIn:
    """The fields of an incoming ``sensor_msgs/MagneticField``."""

    stamp_ns: int
    frame_id: str
    mag: tuple[float, float, float]


_IMU_BODY = struct.Struct('<4d9d3d9d3d9d')
_MAG_BODY = struct.Struct('<3d9d')


def decode_imu(buf: bytes) -> ImuIn:
    """Decode a serialised ``sensor_msgs/msg/Imu``."""
    sec, nsec, frame, pos = _read_header(buf)
    off = 4 + _align(pos, 8)
    if off + _IMU_BODY.size > len(buf):
        raise CdrError(f'sensor_msgs/Imu too short: {len(buf)} bytes')
    v = _IMU_BODY.unpack_from(buf, off)
    return ImuIn(sec * 1_000_000_000 + nsec, frame, (v[13], v[14], v[15]), (v[25], v[26], v[27]),
                 v[16], v[28:37])


def decode_mag(buf: bytes) -> MagIn:
    """Decode a serialised ``sensor_msgs/msg/MagneticField``."""
    sec, nsec, frame, pos = _read_header(buf)
    off = 4 + _align(pos, 8)
    if off + _MAG_BODY.size > len(buf):
        raise CdrError(f'sensor_msgs/MagneticField too short: {len(buf)} bytes')
    v = _MAG_BODY.unpack_from(buf, off)
    return MagIn(sec * 1_000_000_000 + nsec, frame, (v[0], v[1], v[2]))


def _string(pos: int, s: str) -> tuple[bytes, int]:
    """Return the CDR bytes of a string at payload offset ``pos`` (aligned) and the new offset."""
    raw = s.encode('utf-8') + b'\x00'
    pad = _align(pos, 4) - pos
    return b'\x00' * pad + struct.pack('<I', len(raw)) + raw, pos + pad + 4 + len(raw)


@lru_cache(maxsize=64)
def _imu_layout(frame_id: str) -> tuple[bytes, int]:
    """Return ``(header bytes up to the first float64, payload size)`` for an Imu frame_id."""
    s, pos = _string(8, frame_id)
    head = b'\x00' * 8 + s
    pad = _align(pos, 8) - pos
    return _ENCAPSULATION + head + b'\x00' * pad, pos + pad + _IMU_BODY.size


def encode_imu(stamp_ns: int, frame_id: str, q_wb: tuple[float, float, float, float],
               orientation_cov: tuple[float, ...], gyr: tuple[float, float, float],
               gyr_cov: tuple[float, ...], acc: tuple[float, float, float],
               acc_cov: tuple[float, ...]) -> bytes:
    """Return a serialised ``sensor_msgs/msg/Imu``; ``q_wb`` is ``[w, x, y, z]``, covs 9 each."""
    head, _ = _imu_layout(frame_id)
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    w, x, y, z = q_wb
    return b''.join((head[:4], struct.pack('<iI', sec, nsec), head[12:],
                     _IMU_BODY.pack(x, y, z, w, *orientation_cov, *gyr, *gyr_cov, *acc,
                                    *acc_cov)))


def encode_mag(stamp_ns: int, frame_id: str, mag: tuple[float, float, float],
               cov: tuple[float, ...] = (0.0,) * 9) -> bytes:
    """Return a serialised ``sensor_msgs/msg/MagneticField`` (field in tesla)."""
    head, _ = _imu_layout(frame_id)            # same header layout, float64 aligned
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return b''.join((head[:4], struct.pack('<iI', sec, nsec), head[12:],
                     _MAG_BODY.pack(*mag, *cov)))


_POSE = struct.Struct('<3d4d36d')
_TWIST = struct.Struct('<3d3d36d')


@lru_cache(maxsize=64)
def _odom_head(frame_id: str, child_frame_id: str) -> bytes:
    s1, pos = _string(8, frame_id)
    s2, pos = _string(pos, child_frame_id)
    pad = _align(pos, 8) - pos
    return _ENCAPSULATION + b'\x00' * 8 + s1 + s2 + b'\x00' * pad


def encode_odometry(stamp_ns: int, frame_id: str, child_frame_id: str,
                    position: tuple[float, float, float],
                    q_wb: tuple[float, float, float, float], pose_cov: tuple[float, ...],
                    linear: tuple[float, float, float], angular: tuple[float, float, float],
                    twist_cov: tuple[float, ...]) -> bytes:
    """Return a serialised ``nav_msgs/msg/Odometry``; covariances 36 each (x y z rx ry rz)."""
    head = _odom_head(frame_id, child_frame_id)
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    w, x, y, z = q_wb
    return b''.join((head[:4], struct.pack('<iI', sec, nsec), head[12:],
                     _POSE.pack(*position, x, y, z, w, *pose_cov),
                     _TWIST.pack(*linear, *angular, *twist_cov)))


def is_finite(v: tuple[float, float, float]) -> bool:
    """Return whether the three values of ``v`` are finite."""
    isf = math.isfinite
    return isf(v[0]) and isf(v[1]) and isf(v[2])


Orientation = tuple[float, float, float, float]


def decode_imu_orientation(buf: bytes) -> tuple[int, Orientation, tuple[float, ...]]:
    """Return ``(stamp_ns, q [w, x, y, z], orientation covariance (9))`` of a serialised Imu."""
    sec, nsec, _, pos = _read_header(buf)
    off = 4 + _align(pos, 8)
    v = _IMU_BODY.unpack_from(buf, off)
    return sec * 1_000_000_000 + nsec, (v[3], v[0], v[1], v[2]), v[4:13]


_QUAT = struct.Struct('<4d')

GROUND_TRUTH_TYPES = ('geometry_msgs/msg/QuaternionStamped', 'geometry_msgs/msg/PoseStamped',
                      'nav_msgs/msg/Odometry', 'sensor_msgs/msg/Imu')
"""Message types an orientation ground truth can come as (:func:`decode_orientation`)."""


def decode_orientation(buf: bytes, msgtype: str) -> tuple[int, Orientation]:
    """Return ``(header stamp ns, q [w, x, y, z])`` of a serialised ground-truth message.

    ``msgtype`` is one of :data:`GROUND_TRUTH_TYPES`: the quaternion of a QuaternionStamped,
    the pose orientation of a PoseStamped or an Odometry, the orientation of an Imu.
    """
    sec, nsec, _, pos = _read_header(buf)
    if msgtype == 'geometry_msgs/msg/PoseStamped':
        pos = _align(pos, 8) + 24                       # after the position (3 float64)
    elif msgtype == 'nav_msgs/msg/Odometry':
        pos = _align(pos, 4)                            # child_frame_id
        if pos + 8 > len(buf):
            raise CdrError('nav_msgs/Odometry too short')
        (n,) = struct.unpack_from('<I', buf, 4 + pos)
        pos = _align(pos + 4 + n, 8) + 24
    elif msgtype not in GROUND_TRUTH_TYPES:
        raise CdrError(f'{msgtype} carries no ground-truth orientation; expected one of '
                       f'{", ".join(GROUND_TRUTH_TYPES)}')
    off = 4 + _align(pos, 8)
    if off + 32 > len(buf):
        raise CdrError(f'{msgtype} too short: {len(buf)} bytes')
    x, y, z, w = _QUAT.unpack_from(buf, off)
    return sec * 1_000_000_000 + nsec, (w, x, y, z)


# -- many messages at once (replay's batch path: the same bytes as the functions above) ----------

def decode_batch(raws: list[bytes], body: struct.Struct) -> tuple[str, Any, Any] | None:
    """Decode messages of one layout at once: ``(frame_id, stamps ns (N,), floats (N, k))``.

    ``body`` is :data:`_IMU_BODY` or :data:`_MAG_BODY`. Returns None unless every message has
    the length, encapsulation and frame_id of the first with nothing after the body (then
    decode them one by one, as :func:`decode_imu` / :func:`decode_mag` do).
    """
    import numpy as np

    if not raws:
        return None
    first = raws[0]
    size = len(first)
    try:
        _, _, frame, pos = _read_header(first)
    except CdrError:
        return None
    off = 4 + _align(pos, 8)                      # as decode_imu / decode_mag
    if off + body.size != size or any(len(r) != size for r in raws):
        return None
    a = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), size)
    if not ((a[:, :4] == a[0, :4]).all() and (a[:, 12:off] == a[0, 12:off]).all()):
        return None
    sec = np.ascontiguousarray(a[:, 4:8]).view('<i4').ravel().astype(np.int64)
    nsec = np.ascontiguousarray(a[:, 8:12]).view('<u4').ravel().astype(np.int64)
    floats = np.ascontiguousarray(a[:, off:]).view('<f8')
    return frame, sec * 1_000_000_000 + nsec, floats


IMU_BODY, MAG_BODY = _IMU_BODY, _MAG_BODY


class Records:
    """Serialised messages of one length, back to back in one buffer: a sequence of bytes.

    (One object to keep, pickle or send, where a list would hold a bytes object per message.)
    """

    __slots__ = ('buf', 'width')

    def __init__(self, buf: bytes, width: int) -> None:
        self.buf, self.width = buf, width

    def __len__(self) -> int:
        return len(self.buf) // self.width

    def __getitem__(self, i: int) -> bytes:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(i)
        i %= n
        return self.buf[i * self.width:(i + 1) * self.width]

    def __iter__(self):
        buf, w = self.buf, self.width
        return (buf[i:i + w] for i in range(0, len(buf), w))


def _records(head: bytes, stamps_ns: Any, body: Any) -> Records:
    """Return ``head[:4] + sec + nsec + head[12:] + body row`` for every row (:class:`Records`)."""
    import numpy as np

    n = len(stamps_ns)
    h = len(head)
    rec = np.empty((n, h + 8 * body.shape[1]), dtype=np.uint8)
    rec[:, :h] = np.frombuffer(head, dtype=np.uint8)
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    rec[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
    rec[:, 8:12] = nsec.astype('<u4').view(np.uint8).reshape(n, 4)
    rec[:, h:] = np.ascontiguousarray(body, dtype='<f8').view(np.uint8)
    return Records(rec.tobytes(), rec.shape[1])


def encode_imu_batch(stamps_ns: Any, frame_id: str, body: Any) -> Records:
    """Return :func:`encode_imu` of every row: ``body`` is (N, 37) in the message's order.

    (x, y, z, w, orientation covariance 9, rate 3, its covariance 9, acceleration 3, its
    covariance 9.)
    """
    head, _ = _imu_layout(frame_id)
    return _records(head, stamps_ns, body)


def encode_odometry_batch(stamps_ns: Any, frame_id: str, child_frame_id: str,
                          body: Any) -> Records:
    """Return :func:`encode_odometry` of every row: ``body`` is (N, 85) in the message's order.

    (position 3, x y z w, pose covariance 36, linear 3, angular 3, twist covariance 36.)
    """
    return _records(_odom_head(frame_id, child_frame_id), stamps_ns, body)
