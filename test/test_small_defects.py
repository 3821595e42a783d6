"""Small defects of the tools, each pinned: replay --plot with a preset, demo, calibrate."""

from pathlib import Path

import pytest

from bagtools import write_sim_bag
from orientation_estimator.tools.replay import main as replay_main
from orientation_estimator.tools.sim import SimConfig, simulate
from conftest import import_rclpy

REPO = Path(__file__).resolve().parents[1]


def test_replay_plot_with_a_preset_that_omits_use_mag(tmp_path):
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=4.0, rate=100.0, seed=1))
    png = tmp_path / 'p.png'
    preset = REPO / 'config' / 'rigid_body_navigation.yaml'
    assert replay_main([str(bag), '--params-file', str(preset), '--plot', str(png),
                        '--no-progress']) == 0
    assert png.stat().st_size > 10_000


@pytest.mark.ros
def test_demo_on_a_bag_without_sidecar_checks_live_equals_offline(tmp_path, capsys,
                                                                  isolated_ros):
    import_rclpy()
    from orientation_estimator.tools.demo import main as demo_main
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=5.0, rate=100.0, seed=2))
    assert not list(tmp_path.glob('*.json'))
    code = demo_main(['--bag', str(bag), '--plot', str(tmp_path / 'd.png')])
    out = capsys.readouterr().out
    assert 'live == offline replay: True' in out, out
    assert code == 0


def test_calibrate_prints_no_offset_for_a_skipped_fit(tmp_path, capsys):
    from orientation_estimator.tools.calibrate import main as cal_main
    assert cal_main([str(REPO / 'data' / 'broad_sample'), '--output',
                     str(tmp_path / 'c.yaml')]) == 0
    out = capsys.readouterr()
    assert 'accelerometer calibration skipped' in out.err            # one pose only
    assert 'acc: offset' not in out.out and 'acc: not calibrated' in out.out
    assert 'mag: offset' not in out.out and 'mag: not calibrated' in out.out


def test_constraints_pin_every_requirement():
    """requirements.txt names packages; constraints.txt (make constraints) pins each exactly."""
    import re
    names = {re.split(r'[\[<>=~ ]', line.strip())[0].lower().replace('_', '-')
             for line in (REPO / 'requirements.txt').read_text().splitlines()
             if line.strip() and not line.startswith('#')}
    pins = {line.split('==')[0].lower().replace('_', '-')
            for line in (REPO / 'constraints.txt').read_text().splitlines() if '==' in line}
    assert names <= pins, f'not pinned (run make constraints): {sorted(names - pins)}'
    assert '-c $(CONSTRAINTS)' in (REPO / 'Makefile').read_text()


@pytest.mark.parametrize('ci', ['true', ''])
def test_a_missing_rclpy_fails_in_ci_and_skips_elsewhere(ci):
    import os
    import subprocess
    import sys
    code = ("import sys; sys.modules['rclpy'] = None; sys.path.insert(0, 'test')\n"
            'import conftest, _pytest.outcomes as o\n'
            'try:\n    conftest.import_rclpy()\n'
            "except o.Skipped:\n    print('skipped')\n"
            "except RuntimeError as e:\n    print('error', e)\n")
    r = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True, text=True,
                       env={**os.environ, 'CI': ci}, timeout=60)
    assert r.stdout.startswith('error' if ci else 'skipped'), r.stdout + r.stderr


@pytest.mark.parametrize('hard_iron', [(0.0, 0.0, 0.0), (5e-6, -3e-6, 2e-6)])
def test_a_zero_magnetometer_reading_is_counted_as_one_with_a_calibration(hard_iron):
    # With mag_hard_iron set, a zero reading used to become -M b after the calibration: it was
    # then rejected by the norm test (or, before the reference was learnt, learnt into it).
    import numpy as np
    from orientation_estimator.core import EkfParams, make_filter
    from orientation_estimator.core.estimate import Reject
    rec = simulate(SimConfig(duration=10.0, seed=1))
    f = make_filter(EkfParams(mag_hard_iron=hard_iron))
    zeros = 0
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
        zero = k % 50 == 0
        zeros += zero
        assert not f.update_mag(rec.t[k], np.zeros(3) if zero else rec.mag[k]) or not zero
    assert f.counters[Reject.ZERO_VECTOR] == zeros


def test_the_node_process_keeps_blas_to_one_thread():
    # Review ux22 H1: rigid_body's 21×21 products at the IMU rate kept an OpenBLAS worker
    # spinning (the node's CPU 3.5-4 times higher, messages lost). The node's module sets one
    # thread before numpy loads: its process has the threads of one with the variable set.
    import os
    import subprocess
    import sys
    code = ('{first}\nimport os, numpy as np\na = np.ones((400, 400))\na @ a\n'
            "print(len(os.listdir('/proc/self/task')))")
    plain = {k: v for k, v in os.environ.items()
             if k not in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')}
    counts = {}
    for name, first, env in (
            ('node first', 'import orientation_estimator.ros.node', plain),
            ('numpy first', 'import numpy\nimport orientation_estimator.ros.node', plain),
            ('numpy first, one thread', 'import numpy\nimport orientation_estimator.ros.node',
             {**plain, 'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1'})):
        r = subprocess.run([sys.executable, '-c', code.format(first=first)], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        counts[name] = int(r.stdout.split()[-1])
    if counts['numpy first'] == counts['numpy first, one thread']:
        pytest.skip(f'numpy starts no BLAS threads here ({counts}): nothing to prevent')
    assert counts['node first'] == counts['numpy first, one thread'], counts


def test_the_params_file_names_the_module_it_is_generated_from():
    """Review ux24 L1: it named orientation_estimator/params.py, which does not exist."""
    import re
    from conftest import REPO
    from orientation_estimator.ros.params import render_yaml
    m = re.search(r'generated from (\S+) \(SCHEMA\)', render_yaml())
    assert m and (REPO / m.group(1)).is_file(), m


def test_replay_warns_of_a_ned_world_under_an_enu_frame_name(tmp_path):
    """Review ux24 L7: the node warns, replay (the same values, warnings, errors) did not."""
    from bagtools import write_sim_bag
    from orientation_estimator.tools.playback import replay_bag
    from orientation_estimator.tools.sim import SimConfig
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=2.0))
    warned = []
    replay_bag(bag, {'world_frame': 'ned'}, warn=warned.append)
    assert any("fixed_frame 'odom' has no '_ned' suffix" in w for w in warned), warned
    warned.clear()
    replay_bag(bag, {}, warn=warned.append)
    assert not any('suffix' in w for w in warned), warned


def test_simulate_help_shows_the_defaults(capsys):
    """Review ux24 L8: `--duration DURATION  s`, no default."""
    import pytest
    from orientation_estimator.tools import simulate
    with pytest.raises(SystemExit):
        simulate.main(['--help'])
    out = capsys.readouterr().out
    assert '(default: 60.0)' in out and '(default: None)' not in out, out
