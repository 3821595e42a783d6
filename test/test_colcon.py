"""A real colcon build of the package, and what `ros2 run` / `ros2 launch` rely on in it."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, install_env, ros2_run_path

EXECUTABLES = ['replay', 'orientation_estimator_node']


@pytest.fixture(scope='module')
def install(colcon_install) -> Path:
    return colcon_install


def test_install_tree(install):
    assert (install / 'share/ament_index/resource_index/packages/orientation_estimator').is_file()
    assert (install / 'share/orientation_estimator/package.xml').is_file()
    assert (install / 'share/orientation_estimator/config/orientation_estimator.yaml').is_file()
    assert (install / 'share/orientation_estimator/launch/orientation_estimator.launch.py'
            ).is_file()
    for exe in EXECUTABLES:
        path = install / 'lib' / 'orientation_estimator' / exe
        assert path.is_file() and os.access(path, os.X_OK), path


def test_ament_index_finds_the_install(install):
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory\n'
            "print(get_package_prefix('orientation_estimator'))\n"
            "print(get_package_share_directory('orientation_estimator'))\n")
    r = subprocess.run([sys.executable, '-c', code], env=install_env(install), cwd=install,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    prefix, share = r.stdout.split()
    assert Path(prefix) == install
    assert Path(share) == install / 'share' / 'orientation_estimator'


@pytest.mark.parametrize('exe', ['replay'])
def test_executables_start_from_the_install(install, exe):
    env = install_env(install)
    path = ros2_run_path(env, 'orientation_estimator', exe)
    r = subprocess.run([str(path), '--help'], env=env, cwd=install, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert 'usage' in r.stdout.lower()
    # The code that ran is the installed copy, not the source tree.
    code = 'import orientation_estimator as o; print(o.__file__)'
    r = subprocess.run([sys.executable, '-c', code],
                       env=env, cwd=install, capture_output=True, text=True, check=True)
    assert str(install) in r.stdout


def test_installed_config_is_the_shipped_one(install):
    shipped = (REPO / 'config' / 'orientation_estimator.yaml').read_text()
    assert (install / 'share/orientation_estimator/config/orientation_estimator.yaml'
            ).read_text() == shipped


def test_node_starts_from_the_install_and_ctrl_c_exits_zero(install, tmp_path):
    env = install_env(install)
    env.update({'ROS_DOMAIN_ID': str(150 + os.getpid() % 50), 'ROS_HOME': str(tmp_path),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    path = ros2_run_path(env, 'orientation_estimator', 'orientation_estimator_node')
    share = install / 'share/orientation_estimator/config/orientation_estimator.yaml'
    p = subprocess.Popen([str(path), '--ros-args', '--params-file', str(share)], env=env,
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    out = ''
    deadline = time.monotonic() + 30
    while 'estimating on' not in out and time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        out += line
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=20)
    assert 'estimating on /imu/data_raw + /imu/mag' in out, out + rest
    assert p.returncode == 0, out + rest


def test_a_second_sigint_during_shutdown_is_harmless(install, tmp_path):
    """Ctrl-C under `ros2 launch` reaches the node twice (terminal and launch)."""
    env = install_env(install)
    env.update({'ROS_DOMAIN_ID': str(150 + os.getpid() % 50), 'ROS_HOME': str(tmp_path),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    path = ros2_run_path(env, 'orientation_estimator', 'orientation_estimator_node')
    p = subprocess.Popen([str(path)], env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    out = ''
    for needle in ('estimating on', 'messages in'):
        while needle not in out:
            line = p.stdout.readline()
            assert line, out
            out += line
        if needle == 'estimating on':
            time.sleep(1.0)               # spinning by now
        p.send_signal(signal.SIGINT)      # the first stops spinning; the second lands in
    rest, _ = p.communicate(timeout=20)   # the clean-up that follows the summary line
    assert p.returncode == 0, out + rest
    assert 'Traceback' not in out + rest, out + rest


def test_launch_file_compiles_and_is_installed(install):
    src = (install / 'share/orientation_estimator/launch/orientation_estimator.launch.py')
    compile(src.read_text(), str(src), 'exec')
    assert 'orientation_estimator_node' in src.read_text()
