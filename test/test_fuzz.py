"""10⁴ messages of bench/fuzz.py through the live node.

It survives, answers or counts every IMU message, and ends in the state of the valid samples
alone, bit for bit.
"""

import importlib.util

import pytest

from conftest import REPO, import_rclpy

import_rclpy()

pytestmark = pytest.mark.ros


def test_fuzz_10k(isolated_ros):
    spec = importlib.util.spec_from_file_location('fuzz', REPO / 'bench' / 'fuzz.py')
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    out = fuzz.run(10_000, seed=7)
    assert out['state_equal']
    assert out['imu_answered'] > 1000 and out['imu_rejected'] > 1000
    for key in ('malformed', 'non_finite', 'implausible_value', 'time_outlier',
                'unexpected_frame', 'mag_units',
                'mag_time_outlier', 'mag_unexpected_frame', 'no_angular_velocity'):
        assert out['counts'].get(key, 0) > 0, (key, out['counts'])
