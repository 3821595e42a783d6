"""Small defects of the tools, each pinned: replay --plot with a preset, demo, calibrate."""

from pathlib import Path

from bagtools import write_sim_bag
from orientation_estimator.tools.replay import main as replay_main
from orientation_estimator.tools.sim import SimConfig

REPO = Path(__file__).resolve().parents[1]


def test_replay_plot_with_a_preset_that_omits_use_mag(tmp_path):
    bag = write_sim_bag(tmp_path / 'sim', SimConfig(duration=4.0, rate=100.0, seed=1))
    png = tmp_path / 'p.png'
    preset = REPO / 'config' / 'rigid_body_navigation.yaml'
    assert replay_main([str(bag), '--params-file', str(preset), '--plot', str(png),
                        '--no-progress']) == 0
    assert png.stat().st_size > 10_000
