"""Shared fixtures: where the BROAD bags live, random generators, ROS isolation."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BROAD = Path(os.environ.get('BROAD_DIR', REPO.parent / 'shared' / 'broad'))
ROS2_CLI_DIR = Path(os.environ.get('ROS2_CLI_DIR', REPO.parent / 'shared' / 'ros2-cli'))


def in_ci() -> bool:
    """Return whether the tests run under ``CI=true`` (skips of installed parts fail)."""
    return os.environ.get('CI', '').lower() in ('1', 'true', 'yes')


def load_bench(name: str):
    """Return the script ``bench/<name>.py`` as a module (the benches are not a package).

    ``bench/`` goes on ``sys.path`` as it does when a bench runs as a script, since some
    import their siblings (``accuracy`` takes ``cost.HANDHELD``).
    """
    if str(REPO / 'bench') not in sys.path:
        sys.path.append(str(REPO / 'bench'))
    spec = importlib.util.spec_from_file_location(name, REPO / 'bench' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def import_rclpy():
    """Return rclpy, or skip the calling test module without it.

    Under ``CI=true`` a missing rclpy is an error instead: a broken wheel must not silently
    skip every ROS test.
    """
    try:
        import rclpy
    except ImportError as exc:
        if in_ci():
            raise RuntimeError(f'CI=true but rclpy is not importable: {exc}') from exc
        pytest.skip(f'rclpy is not importable ({exc}); the ROS tests are skipped',
                    allow_module_level=True)
    return rclpy


def import_tf2_msgs():
    """Return ``tf2_msgs.msg``, or skip without it (``make venv`` installs its wheel).

    Under ``CI=true`` with ``ROS2_CLI_DIR`` present a missing tf2_msgs fails instead: the
    wheel is there, so the /tf test must run.
    """
    try:
        import tf2_msgs.msg
    except ImportError as exc:
        where = ROS2_CLI_DIR / 'wheels'
        if in_ci() and where.is_dir():
            pytest.fail(f'CI=true and {where} exists but tf2_msgs is not importable ({exc}); '
                        'run make venv')
        pytest.skip(f'tf2_msgs not installed ({exc}); make venv installs it from {where}')
    return tf2_msgs.msg


@pytest.fixture(scope='module')
def isolated_ros(tmp_path_factory):
    """Give the test module a domain of its own, loopback discovery and a temporary ROS_HOME."""
    keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_HOME')
    old = {k: os.environ.get(k) for k in keys}
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_HOME'] = str(tmp_path_factory.mktemp('ros_home'))
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def broad_trials() -> list[Path]:
    """Return the BROAD sidecar JSON paths, sorted (empty when the data set is absent)."""
    return sorted(BROAD.glob('*.json')) if BROAD.is_dir() else []


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope='session')
def broad_dir() -> Path:
    if not broad_trials():
        pytest.skip(f'BROAD bags not found at {BROAD} (set BROAD_DIR, or place ../shared/broad)')
    return BROAD


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _package_files() -> list[str]:
    r = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO,
                       capture_output=True, text=True, check=True)
    return [f for f in r.stdout.splitlines() if (REPO / f).is_file()]


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory) -> Path:
    """Build the package with colcon in a temporary workspace; return its install prefix."""
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'orientation_estimator'
    src.mkdir(parents=True)
    archive = ws / 'pkg.tar'
    with tarfile.open(archive, 'w') as tar:
        for f in _package_files():
            tar.add(REPO / f, arcname=f)
    with tarfile.open(archive) as tar:
        tar.extractall(src, filter='data')
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        pytest.fail(f'colcon is not installed beside {sys.executable}; run `make venv`')
    env = {**os.environ, 'COLCON_HOME': str(ws / '.colcon')}
    r = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=ws, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f'colcon build failed:\n{r.stdout}\n{r.stderr}'
    return ws / 'install' / 'orientation_estimator'


def install_env(prefix: Path) -> dict[str, str]:
    """Return the environment `source install/setup.bash` would give for this package."""
    site = next(prefix.glob('lib/python3*/site-packages'))
    return {**os.environ, 'AMENT_PREFIX_PATH': str(prefix), 'PYTHONPATH': str(site)}


def ros2_run_path(env: dict[str, str], package: str, exe: str) -> Path:
    """Find an executable the way `ros2 run` does: <prefix>/lib/<package>/<exe>."""
    code = ('from ament_index_python.packages import get_package_prefix\n'
            f"print(get_package_prefix('{package}'))")
    r = subprocess.run([sys.executable, '-c', code], env=env, cwd=env['AMENT_PREFIX_PATH'],
                       capture_output=True, text=True, check=True)
    return Path(r.stdout.strip()) / 'lib' / package / exe
