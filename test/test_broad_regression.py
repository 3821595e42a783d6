"""A regression guard: BROAD accuracy must not get worse (thresholds in data/broad_expected.yaml).

The defaults were chosen on these trials, so passing says nothing about unseen recordings:
``bench/accuracy.py --cv`` gives the out-of-fold figures. Skipped, with a message, where
../shared/broad is absent (set BROAD_DIR to point elsewhere).
"""

from pathlib import Path

import pytest
import yaml

from orientation_estimator.eval.broad import evaluate_many, mean_over_trials, ours
from orientation_estimator.ros.params import load_params_file, shipped_params_file

EXPECTED = yaml.safe_load((Path(__file__).parent / 'data' / 'broad_expected.yaml').read_text())

pytestmark = [pytest.mark.broad, pytest.mark.slow]


def _values(model=None, preset=None):
    values = load_params_file(shipped_params_file())
    if model:
        values['model'] = model
    if preset:
        values.update(load_params_file(Path(__file__).parents[1] / 'config' / f'{preset}.yaml'))
    return values


@pytest.fixture(scope='module')
def runs(broad_dir):
    """Every estimate the tests below score, each bag read once for all of them."""
    return evaluate_many(broad_dir, {
        'default': (ours(_values()), (True, False)),
        'orientation_rate': (ours(_values('orientation_rate')), (True,)),
        # rigid_body with its hand-held preset (BROAD is hand-held motion), and without
        'rigid_body': (ours(_values('rigid_body', 'rigid_body_handheld')), (True,)),
        'rigid_body_defaults': (ours(_values('rigid_body')), (True,))})


@pytest.fixture(scope='module')
def results(runs):
    return runs['default']


def test_every_trial_was_scored(results):
    assert sorted(results) == sorted(EXPECTED['per_trial_total_max'])


@pytest.mark.parametrize('mode,limit', [('9D', 'mean_total_9d_max'), ('6D', 'mean_total_6d_max')])
def test_mean_total_rmse(results, mode, limit):
    m = mean_over_trials(results, mode, 'total')
    assert m <= EXPECTED[limit], f'{mode} mean total RMSE {m:.3f}° > {EXPECTED[limit]}°'


@pytest.mark.parametrize('model', ['orientation_rate', 'rigid_body'])
def test_other_models_within_half_a_degree_of_the_default(runs, results, model):
    # The target; rigid_body with its hand-held preset (BROAD is hand-held motion).
    m = mean_over_trials(runs[model], '9D', 'total')
    base = mean_over_trials(results, '9D', 'total')
    assert m <= EXPECTED['mean_total_9d_max_' + model], f'{model}: {m:.3f}°'
    assert m <= base + 0.5, f'{model} {m:.3f}° vs orientation {base:.3f}°'


def test_rigid_body_shipped_defaults_hold_up_on_hand_held_motion(runs):
    # No preset: the defaults must not lose the tilt during long motions without stand-stills.
    m = mean_over_trials(runs['rigid_body_defaults'], '9D', 'total')
    assert m <= EXPECTED['mean_total_9d_max_rigid_body_defaults'], f'{m:.3f}°'


def test_per_trial_total_rmse(results):
    worse = {t: (mode, round(r[mode]['total'], 3), EXPECTED['per_trial_total_max'][t][mode])
             for t, r in results.items() for mode in ('9D', '6D')
             if r[mode]['total'] > EXPECTED['per_trial_total_max'][t][mode]}
    assert not worse, f'trials got worse: {worse}'
