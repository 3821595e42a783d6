"""``tune`` on Optuna: a shared study, a known optimum found, held-out scores, the search space."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import optuna
import pytest

from orientation_estimator.ros.params import (NOT_SEARCHED, SCHEMA, SEARCH_SPACE,
                                              ParameterError, defaults, load_params_file,
                                              load_params_files)
from orientation_estimator.tools.sim import SimConfig, simulate
from orientation_estimator.tools.simulate import write_bag
from orientation_estimator.tools.tune import Data, Setup, main, search_names

REPO = Path(__file__).resolve().parents[1]
SCHEMA_BY_NAME = {p.name: p for p in SCHEMA}


def _bags(folder: Path, n: int = 3, **kw) -> list[Path]:
    folder.mkdir()
    cfg = dict(duration=12.0, rate=100.0, gyro_noise=0.02, translation=1.0)
    cfg.update(kw)
    return [write_bag(folder / f'b{s}', simulate(SimConfig(seed=s, **cfg))) for s in range(n)]


def test_every_tunable_has_a_search_range_or_a_reason():
    for p in SCHEMA:
        if p.read_only:
            continue
        assert (p.name in SEARCH_SPACE) != (p.name in NOT_SEARCHED), p.name
        r = SEARCH_SPACE.get(p.name)
        if r is not None and r.choices is None:
            assert p.low <= r.low < r.high <= p.high, p.name
            assert not r.log or r.low > 0, p.name
    assert 'mag_noise_density' in search_names('orientation', '9D')
    assert 'mag_noise_density' not in search_names('orientation', '6D')
    assert 'jerk_noise_density' in search_names('rigid_body', 'both')
    assert 'jerk_noise_density' not in search_names('orientation_rate', 'both')


@pytest.mark.slow
def test_two_processes_share_one_sqlite_study(tmp_path):
    _bags(tmp_path / 'bags')
    db = f'sqlite:///{tmp_path / "study.db"}'
    outs = [tmp_path / 'a.yaml', tmp_path / 'b.yaml']
    cmd = [sys.executable, '-m', 'orientation_estimator.tools.tune', str(tmp_path / 'bags'),
           '--storage', db, '--study', 'shared', '--trials', '4', '--mode', '9D',
           '--params', 'gyro_noise_density', 'acc_noise_density', '--no-progress']
    procs = [subprocess.Popen(cmd + ['--output', str(o), '--seed', str(k)], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for k, o in enumerate(outs)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], '\n'.join(logs)
    study = optuna.load_study(study_name='shared', storage=db)
    # (both may enqueue the start at once: then one copy is failed as a duplicate, not run)
    dup = [t for t in study.trials if 'duplicate_of' in t.user_attrs]
    done = [t for t in study.trials if t.state.is_finished() and t not in dup]
    assert len(done) == 8 and len(dup) <= 1, [(t.number, t.state.name, t.user_attrs)
                                              for t in study.trials]
    assert sum(1 for t in done if t.user_attrs.get('start')) == 1
    workers = {t.user_attrs['worker'] for t in done}
    assert len(workers) == 2, workers                 # both processes added trials
    # Each writes the best of the study as it was when it finished; the later one, the best.
    last = max(outs, key=lambda o: o.stat().st_mtime_ns)
    tuned = load_params_file(last)
    for k, v in study.best_params.items():
        assert tuned[k] == pytest.approx(v, rel=1e-12), k
    text = last.read_text()
    assert f'best #{study.best_trial.number}' in text and 'validation:' in text


@pytest.mark.slow
def test_tune_finds_the_known_best_within_its_budget(tmp_path):
    bags = [str(b) for b in _bags(tmp_path / 'bags')]
    # The optimum, known by brute force over the search range on the training bags.
    setup = Setup(train=bags[0::2], validation=bags[1::2], model='orientation', mode='9D',
                  params=['gyro_noise_density'], start=dict(load_params_file(
                      REPO / 'config' / 'orientation_estimator.yaml'), use_mag=True),
                  gt_topic='/ground_truth/orientation', align='rotation')
    data = Data(setup)
    grid = np.logspace(-3, -1, 17)
    errs = [data.mean_error(setup.train, {**setup.start, 'gyro_noise_density': g})
            for g in grid]
    k = int(np.argmin(errs))
    assert 0 < k < len(grid) - 1, errs                # an interior optimum
    assert min(errs) < errs[0] - 0.03 and min(errs) < errs[-1] - 0.03, errs
    out = tmp_path / 'tuned.yaml'
    db = f'sqlite:///{tmp_path / "t.db"}'
    # align rotation: with 'auto' the simulated bags' sidecar means BROAD's metric (no world
    # fitted), where a constant world offset of ~2 deg (seed 0) swamps the optimum.
    assert main(bags + ['--storage', db, '--trials', '30', '--mode', '9D', '--seed', '3',
                        '--align', 'rotation',
                        '--params', 'gyro_noise_density', '--output', str(out),
                        '--no-progress']) == 0
    study = optuna.load_study(study_name='orientation-9D', storage=db)
    best = load_params_file(out)['gyro_noise_density']
    assert best == study.best_params['gyro_noise_density']
    assert study.best_value <= min(errs) + 0.003, (study.best_value, min(errs))
    assert abs(np.log10(best / grid[k])) <= 0.25, (best, grid[k])


def test_refuses_without_held_out_bags_and_on_a_changed_study(tmp_path, capsys):
    bags = [str(b) for b in _bags(tmp_path / 'bags', n=2, duration=6.0)]
    db = f'sqlite:///{tmp_path / "t.db"}'
    assert main([bags[0], '--storage', db, '--trials', '1', '--no-progress']) == 2
    assert 'held-out' in capsys.readouterr().err
    out = tmp_path / 'o.yaml'
    assert main([bags[0], '--validation', bags[1], '--storage', db, '--trials', '2',
                 '--mode', '9D', '--params', 'acc_noise_density', '--study', 's',
                 '--output', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert 'training:' in text and 'validation:' in text
    assert main([bags[0], '--validation', bags[1], '--storage', db, '--trials', '1',
                 '--mode', '6D', '--params', 'acc_noise_density', '--study', 's',
                 '--no-progress']) == 2
    assert 'other mode' in capsys.readouterr().err
    assert main([bags[1], '--validation', bags[0], '--storage', db, '--trials', '1',
                 '--mode', '9D', '--params', 'acc_noise_density', '--study', 's',
                 '--no-progress']) == 2
    assert 'other training bags;' in capsys.readouterr().err
    assert main([bags[0], '--validation', bags[1], '--ground-truth', '/nope',
                 '--storage', db, '--no-progress']) == 2
    assert "no ground-truth topic '/nope'" in capsys.readouterr().err


def test_journal_storage_and_plots(tmp_path):
    bags = [str(b) for b in _bags(tmp_path / 'bags', n=2, duration=6.0)]
    journal = tmp_path / 'study.journal'
    prefix = tmp_path / 'plot'
    env_cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        assert main(bags + ['--storage', str(journal), '--trials', '3', '--mode', '6D',
                            '--params', 'acc_noise_density', 'gyro_noise_density',
                            '--plot', str(prefix), '--no-progress', '--seed', '1']) == 0
    finally:
        os.chdir(env_cwd)
    assert journal.stat().st_size > 0
    for what in ('history', 'importances'):
        assert Path(f'{prefix}_{what}.png').stat().st_size > 5_000


@pytest.mark.parametrize('mode', ['9D', '6D'])
def test_tune_objective_equals_replay_total_on_the_sample_bag(mode):
    from orientation_estimator.tools.playback import load_values, replay_bag
    bag = str(REPO / 'data' / 'broad_sample')
    start = dict(load_values(None, []), use_mag=mode == '9D')
    setup = Setup(train=[bag], validation=[bag], model=start['model'], mode=mode,
                  params=['gyro_noise_density'], start=start,
                  gt_topic='/ground_truth/orientation', align='auto')
    objective = Data(setup).bag_error(bag, start)
    res = replay_bag(bag, start)
    assert res.metrics['alignment'] == ('none' if mode == '9D' else 'heading')
    assert objective == pytest.approx(res.metrics['total'], abs=1e-6), (objective, res.metrics)


def _params_file(path: Path, **values) -> str:
    path.write_text('/**:\n  ros__parameters:\n' + ''.join(
        f'    {k}: {v}\n' for k, v in values.items()))
    return str(path)


def test_topics_come_from_the_params_file(tmp_path, capsys):
    from bagtools import write_sim_bag
    bags = []
    for s in (1, 2):
        bags.append(str(write_sim_bag(tmp_path / f'b{s}', SimConfig(duration=4.0, seed=s),
                                      imu_topic='/sensor/imu')))
    pf = _params_file(tmp_path / 'p.yaml', imu_topic='/sensor/imu',
                      ground_truth_topic='/ground_truth/orientation')
    args = bags + ['--trials', '1', '--mode', '9D', '--params', 'acc_noise_density',
                   '--storage', f'sqlite:///{tmp_path / "t.db"}', '--no-progress',
                   '--output', str(tmp_path / 'o.yaml')]
    assert main(args + ['--params-file', pf]) == 0
    pf2 = _params_file(tmp_path / 'p2.yaml', imu_topic='/sensor/imu',
                       ground_truth_topic='/nope')
    assert main(args + ['--params-file', pf2, '--study', 'other']) == 2
    assert "no ground-truth topic '/nope'" in capsys.readouterr().err


def test_a_study_refuses_other_fixed_starting_values(tmp_path, capsys):
    bags = [str(b) for b in _bags(tmp_path / 'bags', n=2, duration=4.0)]
    args = bags + ['--trials', '1', '--mode', '9D', '--params', 'acc_noise_density',
                   '--storage', f'sqlite:///{tmp_path / "t.db"}', '--study', 's',
                   '--no-progress', '--output', str(tmp_path / 'o.yaml')]
    a = _params_file(tmp_path / 'a.yaml', gyro_noise_density=0.004)
    b = _params_file(tmp_path / 'b.yaml', gyro_noise_density=0.008)
    assert main(args + ['--params-file', a]) == 0
    assert main(args + ['--params-file', a]) == 0            # the same settings: one study
    capsys.readouterr()
    assert main(args + ['--params-file', b]) == 2
    assert 'starting values of gyro_noise_density' in capsys.readouterr().err
    # The searched parameter's start is the study's first trial, not part of its identity.
    c = _params_file(tmp_path / 'c.yaml', gyro_noise_density=0.004, acc_noise_density=0.01)
    assert main(args + ['--params-file', c]) == 0


class _NeverAligns(Data):
    def bag_error(self, path, values):
        return 180.0


def test_no_prune_keeps_a_never_aligning_trial():
    setup = Setup(train=['a', 'b'], validation=['c'], model='orientation', mode='9D',
                  params=[], start={}, gt_topic='/gt', align='auto')
    study = optuna.create_study()
    with pytest.raises(optuna.TrialPruned):
        _NeverAligns(setup).mean_error(setup.train, {}, study.ask())
    assert _NeverAligns(setup, prune=False).mean_error(setup.train, {}, study.ask()) == 180.0


def test_explicit_bags_sorted_and_params_files_repeated(tmp_path, capsys):
    bags = [str(b) for b in _bags(tmp_path / 'bags', n=2, duration=4.0)]
    a = _params_file(tmp_path / 'a.yaml', gyro_noise_density=0.004)
    b = _params_file(tmp_path / 'b.yaml', acc_lowpass_tau=0.02)
    out = tmp_path / 'o.yaml'
    assert main(bags[::-1] + ['--trials', '1', '--mode', '9D', '--params', 'acc_noise_density',
                              '--storage', f'sqlite:///{tmp_path / "t.db"}', '--no-progress',
                              '--params-file', a, '--params-file', b, '--output',
                              str(out)]) == 0
    text = capsys.readouterr().out
    assert 'training bags (1): b0' in text and 'validation bags (1): b1' in text, text
    start = optuna.load_study(study_name='orientation-9D', storage=f'sqlite:///{tmp_path / "t.db"}'
                              ).user_attrs['setup']['start']
    assert start['gyro_noise_density'] == 0.004 and start['acc_lowpass_tau'] == 0.02
    assert f'the params files {a}, {b}' in out.read_text()


def _tune(bags, tmp_path, *extra, db='t.db', trials='1'):
    return main([str(b) for b in bags] + [
        '--trials', trials, '--storage', f'sqlite:///{tmp_path / db}', '--no-progress',
        '--output', str(tmp_path / 'o.yaml'), *extra])


def test_output_holds_only_the_searched_parameters_to_load_after_a_calibration(tmp_path):
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    cal = _params_file(tmp_path / 'cal.yaml', mag_hard_iron='[1.0e-6, 0.0, 0.0]',
                       gyro_bias_init='[0.01, 0.0, 0.0]')
    # One trial: the start, so the tuned value equals the start and is written all the same.
    assert _tune(bags, tmp_path, '--mode', '6D', '--params', 'acc_noise_density') == 0
    out = tmp_path / 'o.yaml'
    assert load_params_file(out) == {'acc_noise_density': 0.12}      # no use_mag: false
    merged = load_params_files([cal, out])
    assert merged['mag_hard_iron'] == [1e-6, 0.0, 0.0] and merged['gyro_bias_init'][0] == 0.01
    text = out.read_text()
    assert 'the model orientation' in text and '6D (use_mag false)' in text
    assert 'shipped defaults' in text and 'Load this file after those' in text
    # --model other than the params files': the model is written too, and the files named.
    pf = _params_file(tmp_path / 'p.yaml', gyro_noise_density=0.004)
    assert _tune(bags, tmp_path, '--mode', '9D', '--params', 'angular_acc_noise_density',
                 '--model', 'orientation_rate', '--params-file', pf, '--study', 'rate') == 0
    assert load_params_file(out) == {'model': 'orientation_rate', 'angular_acc_noise_density':
                                     defaults()['angular_acc_noise_density']}
    assert f'the params files {pf}' in out.read_text()


def test_bags_are_compared_by_their_resolved_path(tmp_path, capsys):
    b0, b1, b2 = _bags(tmp_path / 'bags', n=3, duration=4.0)
    other = tmp_path / 'bags' / '..' / 'bags' / 'b2'             # b2, spelt otherwise
    args = ('--mode', '9D', '--params', 'acc_noise_density')
    assert _tune([b0, b1, b2], tmp_path, '--validation', str(other), *args) == 0
    text = capsys.readouterr().out
    assert 'training bags (2): b0, b1' in text, text
    assert 'held out, not trained on (named in BAGS and --validation): b2' in text
    assert _tune([b0, other, b2], tmp_path, *args, db='u.db') == 2
    assert 'listed twice in BAGS' in capsys.readouterr().err
    assert _tune([b0, b1], tmp_path, '--validation', str(b2), str(other), *args,
                 db='u.db') == 2
    assert 'listed twice in --validation' in capsys.readouterr().err
    assert _tune([b0, tmp_path / 'bags'], tmp_path, *args, db='u.db') == 2   # b0 via its folder
    assert not (tmp_path / 'u.db').exists()


def test_cmaes_missing_is_refused_before_the_first_trial(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'cmaes', None)                 # not installed
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    assert _tune(bags, tmp_path, '--sampler', 'cmaes', '--trials', '3', '--mode', '9D',
                 '--params', 'gyro_noise_density') == 2
    assert 'pip install cmaes' in capsys.readouterr().err
    assert not (tmp_path / 't.db').exists()


def test_params_the_model_or_mode_never_reads_are_refused(tmp_path, capsys):
    with pytest.raises(ParameterError, match='mag_noise_density is a magnetometer setting'):
        search_names('orientation', '6D', ['gyro_noise_density', 'mag_noise_density'])
    with pytest.raises(ParameterError, match='angular_acc_noise_density is read by the model '
                                             'orientation_rate and rigid_body only'):
        search_names('orientation', '9D', ['angular_acc_noise_density'])
    # --mode both reads a magnetometer setting in its 9D half.
    assert search_names('orientation', 'both', ['mag_noise_density']) == ['mag_noise_density']
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    assert _tune(bags, tmp_path, '--mode', '6D', '--params', 'mag_noise_density') == 2
    err = capsys.readouterr().err
    assert 'mag_noise_density' in err and '6D' in err
    assert not (tmp_path / 't.db').exists()


def test_shipped_presets_start_inside_the_search_range_or_at_zero_off(tmp_path, capsys):
    for preset in sorted((REPO / 'config').glob('*.yaml')):
        values = load_params_file(preset)
        for k in search_names(values.get('model', 'orientation'), 'both'):
            r = SEARCH_SPACE[k]
            if k in values and r.choices is None and not r.low <= values[k] <= r.high:
                assert values[k] == 0.0 and '0 = ' in SCHEMA_BY_NAME[k].description, (preset, k)
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    for preset, db in (('rigid_body_handheld', 'h.db'), ('rigid_body_navigation', 'n.db')):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            assert _tune(bags, tmp_path, '--mode', '9D', '--params', 'velocity_time_constant',
                         '--no-prune',
                         '--params-file', str(REPO / 'config' / f'{preset}.yaml'), db=db) == 0
        assert not [w for w in caught if 'out of range' in str(w.message)], preset
    # The navigation preset's 0 (off) is outside the log range: said, and drawn instead.
    assert 'the start velocity_time_constant = 0 is outside' in capsys.readouterr().err


def test_missing_output_folders_are_refused_before_the_trials(tmp_path, capsys):
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    args = ('--mode', '9D', '--params', 'acc_noise_density')
    for extra in (('--output', str(tmp_path / 'nodir' / 'o.yaml')),
                  ('--plot', str(tmp_path / 'nodir' / 'p'))):
        assert main([str(b) for b in bags] + ['--storage', f'sqlite:///{tmp_path / "t.db"}',
                                              '--trials', '1', '--no-progress', *args,
                                              *extra]) == 2
        assert f'no folder {tmp_path / "nodir"}' in capsys.readouterr().err
    assert not (tmp_path / 't.db').exists()


def test_ctrl_c_and_trials_0_report_from_the_stored_study(tmp_path, monkeypatch, capsys):
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    args = ('--mode', '9D', '--params', 'acc_noise_density', '--study', 's')
    assert _tune(bags, tmp_path, *args, trials='0') == 2              # a new study
    assert "holds no study 's'" in capsys.readouterr().err
    assert not (tmp_path / 't.db').exists()

    def interrupt(self, trial):
        raise KeyboardInterrupt
    with monkeypatch.context() as m:
        m.setattr(Data, 'objective', interrupt)
        try:
            rc = _tune(bags, tmp_path, *args, trials='5')
        except KeyboardInterrupt:
            rc = 'KeyboardInterrupt'
    assert rc == 130
    err = capsys.readouterr().err
    assert 'tune: interrupted' in err and '--trials 0 reports from it' in err, err
    assert 'Traceback' not in err, err
    assert _tune(bags, tmp_path, *args, trials='0') == 2              # only the failed trial
    assert 'no complete trial' in capsys.readouterr().err
    assert _tune(bags, tmp_path, *args) == 0
    # the interrupted trial was the start's: it is tried again (a random one may be pruned)
    again = optuna.load_study(study_name='s', storage=f'sqlite:///{tmp_path / "t.db"}').trials
    assert [t.state.name for t in again if t.user_attrs.get('start')] == ['FAIL', 'COMPLETE']
    (tmp_path / 'o.yaml').unlink()
    assert _tune(bags, tmp_path, *args, trials='0') == 0              # report only
    best = optuna.load_study(study_name='s', storage=f'sqlite:///{tmp_path / "t.db"}').best_params
    assert load_params_file(tmp_path / 'o.yaml') == best


def _starts(tmp_path, study='s'):
    trials = optuna.load_study(study_name=study, storage=f'sqlite:///{tmp_path / "t.db"}').trials
    return trials, [t for t in trials if t.user_attrs.get('start')]


def test_a_start_failing_with_a_caught_error_is_tried_once(tmp_path, monkeypatch, capsys):
    # A BagError in the objective is caught by Optuna and fails the trial, the same on every
    # run: the failed start was enqueued again on each (review22b D4, left open).
    from orientation_estimator.tools.bagio import BagError
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    args = ('--mode', '9D', '--params', 'acc_noise_density', '--study', 's')
    orig = Data.mean_error

    def failing_start(self, bags, values, trial=None):
        if trial is not None and trial.user_attrs.get('start'):
            raise BagError('b0: unreadable')
        return orig(self, bags, values, trial)
    monkeypatch.setattr(Data, 'mean_error', failing_start)
    assert _tune(bags, tmp_path, *args) == 2              # its one trial failed: no report
    err = capsys.readouterr().err
    assert 'no complete trial' in err
    note = "the start (trial #0) failed: b0: unreadable; it is not tried again in study 's'"
    assert note in err, err
    for _ in range(2):
        _tune(bags, tmp_path, *args)      # (2 if its sampled trial was pruned: no report)
        err = capsys.readouterr().err
        assert note in err, err
    trials, starts = _starts(tmp_path)
    assert [(t.number, t.state.name) for t in starts] == [(0, 'FAIL')]
    assert len(trials) == 3 and 'FAIL' not in [t.state.name for t in trials[1:]]


@pytest.mark.parametrize('interrupted', [False, True])
def test_a_start_enqueued_by_two_processes_at_once_runs_once(tmp_path, monkeypatch, capsys,
                                                             interrupted):
    # Two processes that both find no start (a new study, or one whose start was interrupted)
    # both enqueue it, the other one here between this one's check and its enqueue (Optuna's
    # skip_if_exists has the same race): the second copy was run as another start; now it is
    # failed as a duplicate of the first.
    from optuna.storages import RDBStorage
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    args = ('--mode', '9D', '--params', 'acc_noise_density', '--study', 's')

    def interrupt(self, trial):
        raise KeyboardInterrupt
    if interrupted:
        with monkeypatch.context() as m:
            m.setattr(Data, 'objective', interrupt)
            try:
                assert _tune(bags, tmp_path, *args) == 130
            except KeyboardInterrupt:
                pass
    orig = RDBStorage._create_new_trial
    raced = []

    def racing(self, study_id, template_trial=None):
        if template_trial is not None and template_trial.user_attrs.get('start') and not raced:
            raced.append(orig(self, study_id, template_trial))     # the other process's
        return orig(self, study_id, template_trial)
    monkeypatch.setattr(RDBStorage, '_create_new_trial', racing)
    capsys.readouterr()
    assert _tune(bags, tmp_path, *args) == 0
    assert raced
    _, starts = _starts(tmp_path)
    want = [(0, 'FAIL', None)] if interrupted else []
    k = len(want)
    assert [(t.number, t.state.name, t.user_attrs.get('duplicate_of')) for t in starts] == [
        *want, (k, 'COMPLETE', None), (k + 1, 'FAIL', k)]
    # The summary counts the copy as what it is, not as a failed trial (it was '1 failed').
    summary = next(ln for ln in capsys.readouterr().out.splitlines() if 'best #' in ln)
    failed = ', 1 failed' if interrupted else ''
    assert summary.startswith(f'{k + 2} trials: 1 complete, 0 pruned{failed}, 1 duplicate '
                              'start; best #'), summary


def test_one_waiting_trial_is_claimed_by_one_process_on_sqlite(tmp_path):
    # Optuna claims a waiting trial (the start) by reading its state, then writing RUNNING; on
    # SQLite two connections that read at once both claimed it (14 of 20 rounds), and both ran
    # it (the later one stopped on "Trial#0 has already finished" in the two-process test).
    import threading
    from optuna.trial import TrialState
    from orientation_estimator.tools.tune import open_storage
    for r in range(10):
        url = f'sqlite:///{tmp_path / f"r{r}.db"}'
        optuna.create_study(storage=open_storage(url), study_name='s').enqueue_trial({})
        storages = [open_storage(url) for _ in range(2)]
        st0 = storages[0]
        trial_id = st0.get_all_trials(st0.get_study_id_from_name('s'))[0]._trial_id
        barrier, claimed = threading.Barrier(2), []

        def claim(st):
            barrier.wait()
            claimed.append(st.set_trial_state_values(trial_id, TrialState.RUNNING))
        threads = [threading.Thread(target=claim, args=(st,)) for st in storages]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(claimed) == [False, True], (r, claimed)


_KILLED_IN_THE_START = """
import os, signal, sys
from orientation_estimator.tools import tune
orig = tune.Data.mean_error
def mean_error(self, bags, values, trial=None):
    if trial is not None and trial.user_attrs.get('start'):
        os.kill(os.getpid(), signal.SIGKILL)
    return orig(self, bags, values, trial)
tune.Data.mean_error = mean_error
sys.exit(tune.main(sys.argv[1:]))
"""


def test_a_start_whose_worker_was_killed_is_queued_again_once(tmp_path, capsys):
    # A worker killed with -9 left its trial RUNNING for good; a running start counted as
    # tried, so the start was never run in that study (left23).
    bags = _bags(tmp_path / 'bags', n=2, duration=4.0)
    args = ['--mode', '9D', '--params', 'acc_noise_density', '--study', 's']

    def killed():
        p = subprocess.run([sys.executable, '-c', _KILLED_IN_THE_START, *map(str, bags),
                            '--trials', '1', '--storage', f'sqlite:///{tmp_path / "t.db"}',
                            '--no-progress', '--output', str(tmp_path / 'o.yaml'), *args],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert p.returncode == -9, p.stderr
        return p.stderr
    killed()
    trials, starts = _starts(tmp_path)
    assert [(t.number, t.state.name) for t in trials] == [(0, 'RUNNING')]
    worker = trials[0].user_attrs['worker']
    assert _tune(bags, tmp_path, *args) == 0
    err = capsys.readouterr().err
    assert (f'tune: note: trial #0 (the start) was left running by a dead worker ({worker}): '
            'failed, and queued again as trial #1 (once)') in err, err
    _, starts = _starts(tmp_path)
    assert [(t.number, t.state.name, t.user_attrs.get('retry_of')) for t in starts] == [
        (0, 'FAIL', None), (1, 'COMPLETE', 0)]
    # Killed in its retry too: failed, not queued a third time.
    tmp_path.joinpath('t.db').unlink()
    killed()
    err = killed()
    assert 'trial #0 (the start) was left running by a dead worker' in err, err
    _, starts = _starts(tmp_path)
    assert [(t.number, t.state.name) for t in starts] == [(0, 'FAIL'), (1, 'RUNNING')]
    rc = _tune(bags, tmp_path, *args)         # (2 if its sampled trial was pruned: no report)
    out, err = capsys.readouterr()
    assert 'trial #1 (the start), a retry of #0, was left running by a dead worker' in err, err
    assert 'failed, not queued again' in err
    trials, starts = _starts(tmp_path)
    assert [(t.number, t.state.name) for t in starts] == [(0, 'FAIL'), (1, 'FAIL')]
    assert len(trials) == 3
    done = {0: 'COMPLETE', 2: 'PRUNED'}[rc]
    assert trials[2].state.name == done and not trials[2].user_attrs.get('start')
    counts = {0: '1 complete, 0 pruned', 2: '0 complete, 1 pruned'}[rc]
    assert f'3 trials: {counts}, 2 left by a dead worker' in out + err, out + err
