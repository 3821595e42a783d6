"""The demo: the live node on the bundled 60 s BROAD sample, scored against its ground truth.

    make demo        (or: .venv/bin/python -m orientation_estimator.tools.demo)

Starts ``orientation_estimator_node`` as its own process with the shipped parameters, publishes
the sample's IMU and magnetometer messages into it over DDS (loopback only, a private domain),
collects every ``imu/data`` message, prints BROAD's error metrics, checks that the live output
equals the offline ``replay`` of the same bag, and writes a plot.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..ros import cdr
from ..eval.live import play, read_raw, ros_env, start_node, venv_executable
from ..ros.params import load_params_file, shipped_params_file
from .bagio import find_sidecar
from .playback import ReplayResult, plot, replay_bag, score

# The bundled sample lives in the repository (data/), not in the installed package.
SAMPLE = Path(__file__).resolve().parents[2] / 'data' / 'broad_sample'


def main(argv: list[str] | None = None) -> int:
    """Run the demo; exit code 0 when the node answered every message and live == offline."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bag', default=str(SAMPLE), help='bag to play (default: the sample)')
    ap.add_argument('--plot', default='demo.png', help='PNG to write (default: demo.png)')
    ap.add_argument('--domain-id', type=int, default=100 + os.getpid() % 100)
    a = ap.parse_args(argv)
    params = shipped_params_file()
    values = load_params_file(params)
    print(f'orientation_estimator demo: {a.bag}')
    msgs = read_raw(a.bag)
    with tempfile.TemporaryDirectory() as home:
        env = ros_env(a.domain_id, home)
        for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_HOME'):
            os.environ[k] = env[k]
        proc = start_node(venv_executable('orientation_estimator_node'), params, env)
        try:
            live = play(msgs, window=50)
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                out, _ = proc.communicate(timeout=15)
            except Exception:
                proc.kill()
                out, _ = proc.communicate()
    n_in = live.imu_sent
    print(f'published {n_in} IMU + {live.mag_sent} magnetometer messages; node answered '
          f'{len(live.imu_out)} imu/data and {live.odom_out} odometry/imu messages in '
          f'{live.wall_s:.1f} s (node exit code {proc.returncode})')
    res = ReplayResult()
    for raw in live.imu_out:
        ns, q, cov = cdr.decode_imu_orientation(raw)
        res.stamps_ns.append(ns)
        res.q.append(q)
        aligned = cov[0] != -1.0
        res.cov_xy.append((cov[0] if aligned else np.nan, cov[1], cov[4]))
        res.aligned.append(aligned)
    offline = replay_bag(a.bag, values)
    res.gt_ns, res.gt_q = offline.gt_ns, offline.gt_q
    if res.gt_ns:
        res.metrics = score(res, find_sidecar(Path(a.bag)), values['use_mag'])
        m = res.metrics
        print(f'accuracy over the {m["scored_over"]} ({m["samples_scored"]} samples): total '
              f'{m["total"]:.2f}°, heading {m["heading"]:.2f}°, inclination '
              f'{m["inclination"]:.2f}° RMSE; tilt error inside 2σ: '
              f'{100 * m["inclination_within_2sigma"]:.1f}%')
    same = len(offline.q) == len(res.q) > 0
    diff = float(np.max(np.abs(np.array(offline.q) - np.array(res.q)))) if same else float('nan')
    # DDS does not order the two topics: a magnetometer message that arrives after the next
    # IMU message is counted as mag_late and fused one step later than replay does.
    late = "'mag_late'" in (out or '')
    equal = same and (diff == 0.0 or (late and diff < 1e-9))
    print(f'live == offline replay: {equal} (max |Δq| = {diff:.1e}'
          + (', mag_late: equal to 1e-9, not to the bit)' if late else ')'))
    plot(res, a.plot, values['use_mag'], sidecar=find_sidecar(Path(a.bag)))
    print(f'wrote {a.plot}')
    answered = len(live.imu_out) == n_in and live.odom_out == n_in
    ok = answered and equal and proc.returncode == 0
    if not ok or os.environ.get('DEMO_VERBOSE'):
        print('node output (tail):\n' + (out or '')[-2000:], file=sys.stderr)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
