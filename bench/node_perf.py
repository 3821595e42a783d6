"""Node performance over DDS: drops and latency at 1 kHz IMU + 100 Hz magnetometer, max rate.

    .venv/bin/python bench/node_perf.py [--seconds 10] [--profile]

Starts ``orientation_estimator_node`` as its own process and publishes from this process (two
processes, loopback, a private domain) simulated IMU messages stamped with the wall clock at
publish time, paced in real time. The node measures input stamp → publish itself and reports
it on /diagnostics (p50/p99/max); this script counts the ``imu/data`` answers (drops = sent -
answered). Then it raises the IMU rate until messages are dropped. ``--profile`` runs the node
under cProfile at 1 kHz and prints where its time goes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pstats
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.ros import cdr  # noqa: E402
from orientation_estimator.eval.live import ros_env, venv_executable  # noqa: E402
from orientation_estimator.ros.params import shipped_params_file  # noqa: E402
from orientation_estimator.tools.sim import SimConfig, simulate  # noqa: E402


def run_rate(rate: float, seconds: float, mag_every: int, env: dict, profile: str | None = None,
             executor: str = 'events') -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Imu, MagneticField

    cmd = [str(venv_executable('orientation_estimator_node')), '--ros-args', '--params-file',
           str(shipped_params_file()), '-p', 'diagnostics_period:=0.5', '-p',
           f'executor:={executor}']
    if profile:
        cmd = [sys.executable, '-m', 'cProfile', '-o', profile, '-m',
               'orientation_estimator.ros.node'] + cmd[1:]
    node_proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
    rec = simulate(SimConfig(duration=min(seconds, 60.0), rate=rate, seed=1))
    n = int(seconds * rate)
    ctx = Context()
    rclpy.init(context=ctx)
    out = {'rate_hz': rate, 'sent': 0}
    try:
        node = rclpy.create_node('perf_publisher', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        pub_imu = node.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
        pub_mag = node.create_publisher(MagneticField, '/imu/mag', qos_profile_sensor_data)
        got = [0]
        diags: list = []
        node.create_subscription(Imu, '/imu/data', lambda m: got.__setitem__(0, got[0] + 1),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True)
        node.create_subscription(DiagnosticArray, '/diagnostics', diags.append,
                                 QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
        end = time.monotonic() + 20
        while pub_imu.get_subscription_count() == 0 or node.count_publishers('/imu/data') == 0:
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > end:
                raise TimeoutError('node did not come up')
        time.sleep(0.5)
        # Nothing is spun while publishing (a second thread would take the GIL between a
        # message's stamp and its publish); answers and diagnostics queue up meanwhile.
        zeros = (0.0,) * 9
        period = 1.0 / rate
        t_next = time.perf_counter()
        m = len(rec.t)
        for k in range(n):
            while time.perf_counter() < t_next:
                pass
            t_next += period
            i = k % m
            ns = time.time_ns()
            pub_imu.publish(cdr.encode_imu(ns, 'imu_link', (0.0, 0.0, 0.0, 0.0),
                                           (-1.0,) + zeros[1:], tuple(rec.gyr[i]), zeros,
                                           tuple(rec.acc[i]), zeros))
            if k % mag_every == 0:
                pub_mag.publish(cdr.encode_mag(ns, 'imu_link', tuple(rec.mag[i])))
            out['sent'] += 1
        t_stop = time.monotonic()
        while time.monotonic() < t_stop + 1.5:
            ex.spin_once(timeout_sec=0.05)
        windows = [{kv.key: kv.value for kv in d.status[0].values} for d in diags]
        windows = [w for w in windows if int(w.get('latency_samples', 0)) > 0.4 * rate * 0.5]
        out['window_p99_ms'] = [float(w['latency_p99_ms']) for w in windows]
        vals = {}
        if windows:
            p50 = sorted(float(w['latency_p50_ms']) for w in windows)
            p99 = sorted(float(w['latency_p99_ms']) for w in windows)
            vals = {'latency_p50_ms': round(p50[len(p50) // 2], 3),
                    'latency_p99_ms': round(p99[len(p99) // 2], 3),
                    'latency_p99_worst_window_ms': round(p99[-1], 3),
                    'latency_max_ms': round(max(float(w['latency_max_ms']) for w in windows), 3),
                    'latency_samples': sum(int(w['latency_samples']) for w in windows)}
        last = {kv.key: kv.value for kv in diags[-1].status[0].values} if diags else {}
        out['node_received'] = int(last.get('imu_in', 0))
        out['node_published'] = int(last.get('imu_out', 0))
        out['dropped'] = out['sent'] - out['node_published']
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    # The latency window of the last diagnostics before the end of the run.
    node_proc.send_signal(signal.SIGINT)
    log, _ = node_proc.communicate(timeout=30)
    out['node_log_tail'] = log[-300:]
    out['latency'] = vals
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0)
    ap.add_argument('--profile', action='store_true')
    ap.add_argument('--executor', choices=('events', 'single'), default='events',
                    help="the node's executor parameter (default: the shipped events)")
    a = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as home:
        env = ros_env(180 + os.getpid() % 50, home)
        for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_HOME'):
            os.environ[k] = env[k]
        r = run_rate(1000.0, a.seconds, 10, env, executor=a.executor)
        results.append(r)
        lat = r['latency']
        print(f'executor {a.executor}: 1 kHz IMU + 100 Hz magnetometer, {a.seconds:.0f} s: '
              f'sent {r["sent"]}, node '
              f'received {r["node_received"]} and published {r["node_published"]} (dropped '
              f'{r["dropped"]}); input stamp → publish '
              f'p50 {lat.get("latency_p50_ms", "?")} ms, p99 {lat.get("latency_p99_ms", "?")} '
              f'ms (medians over 0.5 s windows; worst window p99 '
              f'{lat.get("latency_p99_worst_window_ms", "?")} ms, max '
              f'{lat.get("latency_max_ms", "?")} ms; {lat.get("latency_samples", "?")} samples)',
              flush=True)
        best = 1000.0
        for rate in (2000.0, 3000.0, 4000.0, 6000.0):
            r = run_rate(rate, 3.0, 10, env, executor=a.executor)
            results.append(r)
            ok = r['dropped'] == 0
            print(f'{rate:.0f} Hz IMU: sent {r["sent"]}, published {r["node_published"]}, '
                  f'dropped {r["dropped"]}, latency p50 {r["latency"].get("latency_p50_ms")} ms, '
                  f'p99 {r["latency"].get("latency_p99_ms")} ms'
                  f'{"" if ok else " (limit)"}', flush=True)
            if not ok:
                break
            best = rate
        print(f'highest IMU rate sustained without drops: {best:.0f} Hz')
        if a.profile:
            with tempfile.NamedTemporaryFile(suffix='.prof') as f:
                run_rate(1000.0, min(a.seconds, 5.0), 10, env, profile=f.name,
                         executor=a.executor)
                print('\nwhere the node spends its time at 1 kHz (cProfile, top 15 by own time):')
                st = pstats.Stats(f.name)
                st.sort_stats('tottime').print_stats(15)
    for r in results:
        r.pop('node_log_tail', None)
    print(json.dumps({'runs': results, 'max_rate_without_drops_hz': best}, indent=1,
                     default=lambda x: x if not isinstance(x, float) or math.isfinite(x) else
                     None))
    return 0


if __name__ == '__main__':
    sys.exit(main())
