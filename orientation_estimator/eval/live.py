"""Play a bag into a running node over DDS and collect what it publishes (needs rclpy).

Used by the demo, the live tests and ``bench/node_perf.py``. Messages are published as the bag's
raw CDR bytes, in bag order. With ``window`` set, at most that many IMU messages are in flight
(published but not yet answered on both ``imu/data`` and ``odometry/imu``), so no queue
overflows and no message is lost however fast the bag is played.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from ..tools.bagio import BagError, bag_path

IMU_TOPIC, MAG_TOPIC = '/imu/data_raw', '/imu/mag'


@dataclass
class LiveResult:
    """What came back from the node: raw output bytes in arrival order, and timings."""

    imu_sent: int = 0
    mag_sent: int = 0
    imu_out: list[bytes] = field(default_factory=list)
    odom_out: int = 0
    latency_ns: list[int] = field(default_factory=list)
    wall_s: float = 0.0


def spin_until(executor: Any, cond: Callable[[], bool], timeout: float,
               step: float = 0.01) -> bool:
    """Spin ``executor`` until ``cond()`` holds; return False after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not cond():
        executor.spin_once(timeout_sec=step)
        if time.monotonic() > end:
            return False
    return True


def read_raw(path: str | Path, topics: Sequence[str] = (IMU_TOPIC, MAG_TOPIC)
             ) -> list[tuple[str, bytes]]:
    """Return ``(topic, raw CDR)`` of the bag's messages on ``topics``, in bag order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = []
    with AnyReader([bag_path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic in topics]
        if not any(c.topic == topics[0] for c in conns):
            raise BagError(f'bag {path} has no topic {topics[0]!r}')
        for c, _, raw in r.messages(connections=conns):
            out.append((c.topic, bytes(raw)))
    return out


def ros_env(domain_id: int, ros_home: str | Path) -> dict[str, str]:
    """Return an environment isolating a ROS graph on this machine (loopback, own domain)."""
    return {**os.environ, 'ROS_DOMAIN_ID': str(domain_id),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_HOME': str(ros_home),
            'PYTHONUNBUFFERED': '1'}


def start_node(executable: str | Path, params_file: str | Path | None, env: dict[str, str],
               extra: Sequence[str] = ()) -> subprocess.Popen:
    """Start ``orientation_estimator_node`` as its own process (as ``ros2 run`` would)."""
    cmd = [str(executable), '--ros-args']
    if params_file is not None:
        cmd += ['--params-file', str(params_file)]
    cmd += list(extra)
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def venv_executable(name: str) -> Path:
    """Return the installed executable ``name`` beside this interpreter (venv or colcon lib)."""
    for cand in (Path(sys.prefix) / 'lib' / 'orientation_estimator' / name,
                 Path(sys.executable).parent / name):
        if cand.exists():
            return cand
    raise FileNotFoundError(f'{name} is not installed beside {sys.executable}')


def play(messages: Sequence[tuple[str, bytes]], window: int | None = 50,
         rate_hz: float | None = None, timeout: float = 60.0,
         discovery_timeout: float = 20.0, namespace: str = '') -> LiveResult:
    """Publish ``messages`` into a node, collect its ``imu/data`` and ``odometry/imu``.

    ``rate_hz`` paces the IMU messages in wall time (None: as fast as ``window`` allows).
    ``rclpy`` must be initialised by the caller's process; a private context is used.
    """
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, MagneticField

    ctx = Context()
    rclpy.init(context=ctx)
    res = LiveResult()
    try:
        node = rclpy.create_node('orientation_estimator_player', context=ctx,
                                 namespace=namespace)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        ns = namespace.rstrip('/')
        pub_imu = node.create_publisher(Imu, ns + IMU_TOPIC, qos)
        pub_mag = node.create_publisher(MagneticField, ns + MAG_TOPIC, qos)
        sent_at: dict[int, int] = {}

        def on_imu(raw: bytes) -> None:
            res.imu_out.append(raw)
            sec, nsec = int.from_bytes(raw[4:8], 'little'), int.from_bytes(raw[8:12], 'little')
            t = sent_at.pop(sec * 1_000_000_000 + nsec, None)
            if t is not None:
                res.latency_ns.append(time.perf_counter_ns() - t)

        def on_odom(raw: bytes) -> None:
            res.odom_out += 1

        sub_imu = node.create_subscription(Imu, ns + '/imu/data', on_imu, qos, raw=True)
        sub_odom = node.create_subscription(Odometry, ns + '/odometry/imu', on_odom, qos,
                                            raw=True)
        # Matched both ways, not only seen on the graph: an output published before the node's
        # publishers match these subscriptions is lost (volatile), and the node publishes
        # odometry only once its publisher has a match.
        if not spin_until(ex, lambda: (pub_imu.get_subscription_count() > 0
                                       and sub_imu.get_publisher_count() > 0
                                       and sub_odom.get_publisher_count() > 0),
                          discovery_timeout, 0.05):
            raise TimeoutError('the node did not appear on the ROS graph')
        time.sleep(0.3)
        ex.spin_once(timeout_sec=0.05)
        t0 = time.perf_counter()
        period = 1.0 / rate_hz if rate_hz else 0.0
        next_t = time.perf_counter()
        for topic, raw in messages:
            if topic == IMU_TOPIC:
                if window is not None and not spin_until(
                        ex, lambda: res.imu_sent - min(len(res.imu_out), res.odom_out) < window,
                        timeout):
                    raise TimeoutError('the node stopped answering')
                if period:
                    while time.perf_counter() < next_t:
                        ex.spin_once(timeout_sec=0.0)
                    next_t += period
                sec = int.from_bytes(raw[4:8], 'little')
                nsec = int.from_bytes(raw[8:12], 'little')
                sent_at[sec * 1_000_000_000 + nsec] = time.perf_counter_ns()
                pub_imu.publish(raw)
                res.imu_sent += 1
            else:
                pub_mag.publish(raw)
                res.mag_sent += 1
            ex.spin_once(timeout_sec=0.0)
        deadline = time.monotonic() + timeout
        quiet_since = time.monotonic()
        last = -1
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            count = len(res.imu_out) + res.odom_out
            if count != last:
                last, quiet_since = count, time.monotonic()
            if len(res.imu_out) >= res.imu_sent and res.odom_out >= res.imu_sent:
                break
            if time.monotonic() - quiet_since > 3.0:
                break
        res.wall_s = time.perf_counter() - t0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return res
