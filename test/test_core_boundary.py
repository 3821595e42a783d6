"""The core imports with numpy and scipy alone: no rclpy, no message packages."""

import subprocess
import sys

from conftest import REPO

BLOCK_ROS = r"""
import sys

class Block:
    def find_spec(self, name, path=None, target=None):
        root = name.split('.')[0]
        if root in ('rclpy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs', 'std_msgs',
                    'diagnostic_msgs', 'rosbags', 'builtin_interfaces'):
            raise ImportError(f'{name} is blocked in this test')
        return None

sys.meta_path.insert(0, Block())
import orientation_estimator.core as core
import orientation_estimator.core.kinematics.additive
import orientation_estimator.core.kinematics.motion
import orientation_estimator.core.kinematics.euler
import orientation_estimator.core.kinematics.discretize
import orientation_estimator.eval.metrics
f = core.make_filter(core.EkfParams(use_mag=False))
for i in range(10):
    f.update_imu(0.01 * i, [0.0, 0.0, 0.0], [0.0, 0.0, 9.81])
bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosbags')]
assert not bad, bad
print('ok')
"""


def test_core_imports_without_ros():
    r = subprocess.run([sys.executable, '-c', BLOCK_ROS], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'ok'
