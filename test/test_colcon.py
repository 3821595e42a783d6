"""A real colcon build of the package, and what `ros2 run` / `ros2 launch` rely on in it."""

import os
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

from conftest import REPO

EXECUTABLES = ['replay']


def _package_files() -> list[str]:
    r = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO,
                       capture_output=True, text=True, check=True)
    return [f for f in r.stdout.splitlines() if (REPO / f).is_file()]


@pytest.fixture(scope='module')
def install(tmp_path_factory) -> Path:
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


def _env(prefix: Path) -> dict[str, str]:
    site = next(prefix.glob('lib/python3*/site-packages'))
    return {**os.environ, 'AMENT_PREFIX_PATH': str(prefix), 'PYTHONPATH': str(site)}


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
    r = subprocess.run([sys.executable, '-c', code], env=_env(install), cwd=install,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    prefix, share = r.stdout.split()
    assert Path(prefix) == install
    assert Path(share) == install / 'share' / 'orientation_estimator'


def ros2_run_path(env: dict[str, str], package: str, exe: str) -> Path:
    """Find an executable the way `ros2 run` does: <prefix>/lib/<package>/<exe>."""
    code = ('import sys\nfrom ament_index_python.packages import get_package_prefix\n'
            f"print(get_package_prefix('{package}'))")
    r = subprocess.run([sys.executable, '-c', code], env=env, cwd=env['AMENT_PREFIX_PATH'],
                       capture_output=True, text=True, check=True)
    return Path(r.stdout.strip()) / 'lib' / package / exe


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_executables_start_from_the_install(install, exe):
    env = _env(install)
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
