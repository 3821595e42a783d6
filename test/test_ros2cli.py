"""The package driven by the real ROS 2 command line, as a user does (README, "In a workspace").

``../shared/ros2-cli`` (or ``ROS2_CLI_DIR``) holds ros2cli, launch and launch_ros built from
their jazzy branches; ``install.sh`` puts them into this venv. The package is built with colcon
in a temporary workspace; then ``ros2 launch`` with a params file, a preset layered on it, a
namespace and a remapping; ``ros2 param get/set``; ``ros2 topic echo --once``; ``ros2 run ...
replay``; and Ctrl-C as a terminal sends it (SIGINT to the whole process group). Every ``ros2``
command run here is in the README's section, verbatim. The transcript is written to
``ros2cli_transcript.txt`` in the test's temporary directory (the launch run's also to
``$ROS2CLI_TRANSCRIPT``).
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import REPO, import_rclpy, install_env

rclpy = import_rclpy()

pytestmark = [pytest.mark.ros, pytest.mark.slow]

CLI_DIR = Path(os.environ.get('ROS2_CLI_DIR', REPO.parent / 'shared' / 'ros2-cli'))
ROS2 = Path(sys.executable).parent / 'ros2'

MY_PARAMS = """\
/**:
  ros__parameters:
    use_sim_time: true        # the launch file must not override this
    camera_fps: 30            # another node's key in a shared bringup file: a warning
    max_dt: 1                 # an integer where a double is expected
"""

LAUNCH = ('ros2 launch orientation_estimator orientation_estimator.launch.py '
          'params_file:=my_params.yaml preset:=rigid_body_handheld namespace:=robot '
          'imu_in:=/driver/imu')
NODE = '/robot/orientation_estimator'
STEPS = [
    (f'ros2 param get {NODE} model', 'String value is: rigid_body'),
    (f'ros2 param get {NODE} use_sim_time', 'Boolean value is: True'),
    (f'ros2 param get {NODE} max_dt', 'Double value is: 1.0'),
    (f'ros2 param set {NODE} gyro_noise_density 0.005', 'Set parameter successful'),
    (f'ros2 param get {NODE} gyro_noise_density', 'Double value is: 0.005'),
    (f'ros2 param set {NODE} model orientation', 'Setting parameter failed'),
    ('ros2 topic echo --once /robot/imu/data', 'frame_id: imu_link'),
]
REPLAY = 'ros2 run orientation_estimator replay data/broad_sample --no-progress'
SIM_TIME = ('ros2 launch orientation_estimator orientation_estimator.launch.py '
            'use_sim_time:=True')


def readme_section() -> str:
    text = (REPO / 'README.md').read_text()
    m = re.search(r'^## In a ROS 2 Jazzy workspace\n(.*?)^## ', text, re.M | re.S)
    assert m, 'README has no "In a ROS 2 Jazzy workspace" section'
    return m.group(1)


def test_readme_shows_what_these_tests_run():
    sec = ' '.join(readme_section().replace('\\\n', ' ').split())
    for cmd in [LAUNCH, 'ros2 node list', *(c for c, _ in STEPS), REPLAY, SIM_TIME]:
        assert cmd in sec, f'README "In a ROS 2 Jazzy workspace" lacks: {cmd}'


@pytest.fixture(scope='module')
def cli_env(colcon_install, tmp_path_factory):
    """Install ../shared/ros2-cli into this venv; return (env, work dir) for ros2 commands."""
    if not (CLI_DIR / 'install.sh').is_file():
        pytest.skip(f'ros2 command line not found at {CLI_DIR} (set ROS2_CLI_DIR, or place '
                    '../shared/ros2-cli)')
    r = subprocess.run(['bash', str(CLI_DIR / 'install.sh'), sys.prefix], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    work = tmp_path_factory.mktemp('user')
    (work / 'my_params.yaml').write_text(MY_PARAMS)
    (work / 'data').symlink_to(REPO / 'data')
    ros = {'ROS_DOMAIN_ID': str(1 + os.getpid() % 100),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_HOME': str(tmp_path_factory.mktemp('ros_home'))}
    old = {k: os.environ.get(k) for k in ros}
    os.environ.update(ros)                      # the test's own driver node, too
    env = {**install_env(colcon_install), **ros,
           'PATH': f'{ROS2.parent}{os.pathsep}{os.environ.get("PATH", "")}'}
    yield env, work
    subprocess.run([str(ROS2), 'daemon', 'stop'], env=env, capture_output=True, timeout=60)
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


class Transcript:
    def __init__(self, path: Path, copy_to: str | None = None):
        self.path = path
        self.copy_to = copy_to
        self.lines: list[str] = []

    def add(self, text: str) -> None:
        self.lines.append(text.rstrip('\n'))
        self.path.write_text('\n'.join(self.lines) + '\n')
        if self.copy_to:
            shutil.copy(self.path, self.copy_to)


def run(cmd: str, env, cwd, log: Transcript, timeout=60.0) -> str:
    """Run a ros2 command; retry while the daemon's graph does not list the node yet."""
    for attempt in range(6):
        r = subprocess.run(cmd.split(), env=env, cwd=cwd, capture_output=True, text=True,
                           timeout=timeout)
        if 'Node not found' not in r.stdout + r.stderr:
            break
        time.sleep(1.0)
    again = f'(after {attempt} x "Node not found")\n' if attempt else ''
    log.add(f'$ {cmd}\n{again}{r.stdout}{r.stderr}')
    return r.stdout + r.stderr


def launch(cmd: str, env, cwd) -> tuple[subprocess.Popen, Path]:
    out = cwd / f'launch_{time.monotonic_ns()}.log'
    proc = subprocess.Popen(cmd.split(), env=env, cwd=cwd, stdout=out.open('w'),
                            stderr=subprocess.STDOUT, start_new_session=True)
    return proc, out


def wait_for(path: Path, needle: str, timeout: float) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        text = path.read_text()
        if needle in text:
            return text
        time.sleep(0.2)
    raise AssertionError(f'{needle!r} not in the launch log:\n{path.read_text()}')


def wait_node(name: str, env, cwd, log: Transcript, timeout: float = 30.0) -> None:
    """Poll ``ros2 node list`` until ``name`` is seen (the daemon's graph lags at first)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r = subprocess.run([str(ROS2), 'node', 'list'], env=env, cwd=cwd, capture_output=True,
                           text=True, timeout=60)
        if name in r.stdout.split():
            log.add(f'$ ros2 node list\n{r.stdout}')
            return
        time.sleep(0.5)
    raise AssertionError(f'{name} not in ros2 node list:\n{r.stdout}{r.stderr}')


def ctrl_c(proc: subprocess.Popen, log_path: Path) -> str:
    """Stop ``ros2 launch`` as Ctrl-C in a terminal does: SIGINT to its whole process group.

    The node gets SIGINT twice (from the "terminal" and from launch).
    """
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    return log_path.read_text()


def publish_imu(stop: threading.Event) -> None:
    """Publish a still IMU on /driver/imu at 100 Hz with wall-clock stamps until ``stop``."""
    from bagtools import imu_raw
    from rclpy.context import Context
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Imu
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node('driver', context=ctx)
    pub = node.create_publisher(Imu, '/driver/imu', QoSProfile(depth=10))
    try:
        while not stop.is_set():
            pub.publish(imu_raw(time.time_ns(), 'imu_link', [0.001, -0.002, 0.0005],
                                [0.0, 0.0, 9.81]))
            time.sleep(0.01)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_launch_param_topic_run(cli_env, tmp_path):
    env, work = cli_env
    log = Transcript(tmp_path / 'ros2cli_transcript.txt', os.environ.get('ROS2CLI_TRANSCRIPT'))
    proc, out = launch(LAUNCH, env, work)
    stop = threading.Event()
    driver = threading.Thread(target=publish_imu, args=(stop,), daemon=True)
    try:
        wait_for(out, 'estimating on', 60)
        log.add(f'$ {LAUNCH} &')
        driver.start()
        wait_node(NODE, env, work, log)
        for cmd, expect in STEPS:
            text = run(cmd, env, work, log)
            assert expect in text, (cmd, text)
    finally:
        stop.set()
        launch_log = ctrl_c(proc, out)
        driver.join(10)
        log.add('--- launch log (after Ctrl-C to the process group) ---\n' + launch_log)
    assert 'estimating on /robot/driver/imu' not in launch_log      # remapped absolutely
    assert 'estimating on /driver/imu + /robot/imu/mag' in launch_log
    assert "unknown parameter 'camera_fps' in a wildcard section ignored" in launch_log
    assert "parameters changed: {'gyro_noise_density': 0.005}" in launch_log
    assert 'process has finished cleanly' in launch_log, launch_log
    assert 'has died' not in launch_log and 'Traceback' not in launch_log, launch_log
    text = run(REPLAY, env, work, log, timeout=300)
    assert '17143/17143 IMU messages estimated' in text, text


def test_launch_use_sim_time_argument_reads_any_case(cli_env, tmp_path):
    env, work = cli_env
    log = Transcript(tmp_path / 'ros2cli_transcript.txt')
    proc, out = launch(SIM_TIME, env, work)
    try:
        wait_for(out, 'estimating on', 60)
        wait_node('/orientation_estimator', env, work, log)
        text = run('ros2 param get /orientation_estimator use_sim_time', env, work, log)
    finally:
        launch_log = ctrl_c(proc, out)
    assert 'Boolean value is: True' in text, text
    assert 'process has finished cleanly' in launch_log, launch_log
