"""Accuracy on the 17 BROAD trials must not get worse (thresholds in data/broad_expected.yaml).

Skipped, with a message, where ../shared/broad is absent (set BROAD_DIR to point elsewhere).
"""

from pathlib import Path

import pytest
import yaml

from orientation_estimator.broad import evaluate, mean_over_trials, ours
from orientation_estimator.params import load_params_file, shipped_params_file

EXPECTED = yaml.safe_load((Path(__file__).parent / 'data' / 'broad_expected.yaml').read_text())

pytestmark = [pytest.mark.broad, pytest.mark.slow]


@pytest.fixture(scope='module')
def results(broad_dir):
    return evaluate(broad_dir, ours(load_params_file(shipped_params_file())))


def test_every_trial_was_scored(results):
    assert sorted(results) == sorted(EXPECTED['per_trial_total_max'])


@pytest.mark.parametrize('mode,limit', [('9D', 'mean_total_9d_max'), ('6D', 'mean_total_6d_max')])
def test_mean_total_rmse(results, mode, limit):
    m = mean_over_trials(results, mode, 'total')
    assert m <= EXPECTED[limit], f'{mode} mean total RMSE {m:.3f}° > {EXPECTED[limit]}°'


def test_per_trial_total_rmse(results):
    worse = {t: (mode, round(r[mode]['total'], 3), EXPECTED['per_trial_total_max'][t][mode])
             for t, r in results.items() for mode in ('9D', '6D')
             if r[mode]['total'] > EXPECTED['per_trial_total_max'][t][mode]}
    assert not worse, f'trials got worse: {worse}'
