"""The parameter schema, the shipped YAML and params-file loading."""

import math

import pytest

from orientation_estimator.core import EkfParams
from orientation_estimator.ros.params import (BY_NAME, MODELS, SCHEMA, ParameterError, check_value,
                                              defaults, ekf_params, load_params_file,
                                              load_params_files, parse_override, render_yaml,
                                              shipped_params_file, validate)


def test_shipped_yaml_is_the_rendered_schema():
    assert shipped_params_file().read_text() == render_yaml(), (
        'config/orientation_estimator.yaml is stale: python -m orientation_estimator.ros.params '
        '> config/orientation_estimator.yaml')


def test_shipped_yaml_loads_to_the_defaults():
    assert load_params_file(shipped_params_file()) == {k: v for k, v in defaults().items()}


def test_reasons_name_tunables_and_are_rendered():
    from orientation_estimator.ros.schema import WHY
    by_name = {p.name: p for p in SCHEMA}
    lines = render_yaml().splitlines()
    for name, why in WHY.items():
        assert name in by_name and not by_name[name].read_only, name
        end = next(i for i, x in enumerate(lines) if x.startswith(f'    {name}: '))
        block = []
        for line in reversed(lines[:end]):
            if not line.startswith('    #   '):
                break
            block.insert(0, line[8:])
        text = ' '.join(block)
        assert 'why: ' + ' '.join(why.split()) in text, name


def test_schema_covers_every_filter_parameter():
    names = {p.name for p in SCHEMA}
    import dataclasses
    assert {f.name for f in dataclasses.fields(EkfParams)} <= names
    for p in SCHEMA:
        assert p.description, p.name
        if isinstance(p.default, float):
            assert p.low is not None and (p.low <= p.default <= p.high
                                          or p.default == p.learn), p.name
    assert math.isnan(ekf_params({}).mag_reference_dip)


@pytest.mark.parametrize('body,needle', [
    ('    no_such_key: 1.0\n', 'no_such_key'),
    ('    gyro_noise_density: fast\n', 'gyro_noise_density'),
    ('    use_mag: 1\n', 'use_mag'),
    ('    max_dt: 1000.0\n', 'max_dt'),
    ('    world_frame: nue\n', 'world_frame'),
])
def test_bad_params_files_name_the_key(tmp_path, body, needle):
    f = tmp_path / 'p.yaml'
    f.write_text('orientation_estimator:\n  ros__parameters:\n' + body)
    with pytest.raises(ParameterError, match=needle):
        load_params_file(f)


def test_sections_and_overrides(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    use_mag: false\n'
                 '/orientation_estimator:\n  ros__parameters:\n    max_dt: 2.0\n'
                 'other_node:\n  ros__parameters:\n    foo: 1\n')
    v = load_params_file(f)
    assert v == {'use_mag': False, 'max_dt': 2.0}
    assert parse_override('max_dt:=1') == ('max_dt', 1.0)
    assert parse_override('use_mag:=false') == ('use_mag', False)
    with pytest.raises(ParameterError):
        parse_override('max_dt=1')
    with pytest.raises(ParameterError, match='no section'):
        g = tmp_path / 'q.yaml'
        g.write_text('other:\n  ros__parameters:\n    a: 1\n')
        load_params_file(g)


MADGWICK_YAML = """imu_filter:
  ros__parameters:
    stateless: false
    use_mag: true
    publish_tf: true
    reverse_tf: false
    fixed_frame: "odom"
    constant_dt: 0.0
    publish_debug_topics: false
    world_frame: "nwu"
    gain: 0.1
    zeta: 0.0
    mag_bias_x: 1.0e-6
    mag_bias_y: 0
    mag_bias_z: -2.0e-6
    orientation_stddev: 0.0
    declination: 0.1
    yaw_offset: 0.0
"""
"""imu_tools' imu_filter_madgwick/config/imu_filter.yaml (world_frame, mag_bias changed, and
the declination / yaw_offset its node also declares)."""


def test_a_madgwick_params_file_drops_in(tmp_path):
    f = tmp_path / 'imu_filter.yaml'
    f.write_text(MADGWICK_YAML)
    warnings = []
    v = load_params_file(f, '/imu_filter', warn=warnings.append)
    assert v['world_frame'] == 'nwu' and v['declination'] == 0.1 and v['publish_tf'] is True
    assert v['mag_hard_iron'] == [1e-6, 0.0, -2e-6] and v['fixed_frame'] == 'odom'
    # gain and zeta have no counterpart: said once each; neutral values pass silently
    assert len(warnings) == 2 and "'gain'" in warnings[0] and "'zeta'" in warnings[1]
    g = tmp_path / 'both.yaml'
    g.write_text(MADGWICK_YAML + '    mag_hard_iron: [0.0, 0.0, 0.0]\n')
    with pytest.raises(ParameterError, match='not both'):
        load_params_file(g, '/imu_filter')


def test_rcl_section_rules(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    max_dt: 1\n    other_nodes_key: 3\n'
                 '/robot/orientation_estimator:\n  ros__parameters:\n    gravity: 9.8\n'
                 '/**/orientation_estimator:\n  ros__parameters:\n    use_mag: false\n'
                 'robot:\n  orientation_estimator:\n    ros__parameters:\n'
                 '      init_tilt_std: 0.1\n'
                 '/other/orientation_estimator:\n  ros__parameters:\n    typo_key: 1\n')
    warnings = []
    v = load_params_file(f, '/robot/orientation_estimator', warn=warnings.append)
    assert v == {'max_dt': 1.0, 'gravity': 9.8, 'use_mag': False, 'init_tilt_std': 0.1}
    assert isinstance(v['max_dt'], float)
    assert len(warnings) == 1 and 'other_nodes_key' in warnings[0]
    assert load_params_file(f, '/orientation_estimator', warn=warnings.append) == {
        'max_dt': 1.0, 'use_mag': False}
    with pytest.raises(ParameterError, match="unknown parameter.*'typo_key'"):
        load_params_file(f, '/other/orientation_estimator')


def test_layered_files_later_wins(tmp_path):
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    a.write_text('/**:\n  ros__parameters:\n    model: rigid_body\n    max_dt: 2.0\n')
    b.write_text('/**:\n  ros__parameters:\n    max_dt: 0.25\n')
    assert load_params_files([a, b]) == {'model': 'rigid_body', 'max_dt': 0.25}


def test_a_wildcard_key_in_two_files_warns_once(tmp_path):
    """As the node, which sees rcl's one merged value: one warning per key, not per file."""
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    a.write_text('/**:\n  ros__parameters:\n    other_nodes_key: 1\n    max_dt: 2.0\n'
                 '    constant_dt: 0.01\n')
    b.write_text('/**:\n  ros__parameters:\n    other_nodes_key: 2\n    max_dt: 0.25\n'
                 '    constant_dt: 0.02\n')
    warnings = []
    assert load_params_files([a, b], warn=warnings.append) == {'max_dt': 0.25}
    assert len(warnings) == 2, warnings
    assert sum('other_nodes_key' in w for w in warnings) == 1
    assert sum('constant_dt' in w and '0.02' in w for w in warnings) == 1


def test_mag_reference_dip_is_exactly_minus_100_or_a_dip():
    """Review ux21 L1: below -10 meant "learn", so -50 was taken silently and -2 refused."""
    assert math.isnan(ekf_params(validate({'mag_reference_dip': -100.0})).mag_reference_dip)
    assert ekf_params(validate({'mag_reference_dip': -1.2})).mag_reference_dip == -1.2
    for bad in (-50.0, -10.5, -2.0, 2.0):
        with pytest.raises(ParameterError, match=r'.mag_reference_dip. = .* outside '
                           r'\[-1\.57.*, 1\.57.*\] \(or exactly -100: learn it\)'):
            validate({'mag_reference_dip': bad})
    text = render_yaml()
    assert '#   default -100.0, range [-1.5708, 1.5708] or exactly -100 (learn it)' in text
    assert 'in [-π/2, π/2]; exactly -100 = learn' in BY_NAME['mag_reference_dip'].description


def test_model_description_stands_alone():
    """Review ux21 L3: ``ros2 param describe`` showed "(see the header above)"."""
    d = BY_NAME['model'].description
    assert 'above' not in d and all(m in d for m in MODELS), d


def test_warnings_name_only_the_files_that_hold_the_key(tmp_path):
    """Review ux21 L4: with two files, a key of one was reported as in both."""
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    a.write_text('/**:\n  ros__parameters:\n    some_other_node_key: 1\n    max_dt: 2.0\n')
    b.write_text('/**:\n  ros__parameters:\n    max_dt: 0.25\n    gain: 0.1\n')
    warnings = []
    assert load_params_files([a, b], warn=warnings.append) == {'max_dt': 0.25}
    assert sorted(warnings) == sorted([
        f"{a}: unknown parameter 'some_other_node_key' in a wildcard section ignored",
        f"{b}: imu_filter_madgwick parameter 'gain' = 0.1 is accepted and ignored: the EKF "
        'weighs the accelerometer by acc_noise_density instead']), warnings
    c = tmp_path / 'c.yaml'
    c.write_text('orientation_estimator:\n  ros__parameters:\n    max_dt: 3.0\n')
    b.write_text('orientation_estimator:\n  ros__parameters:\n    gyro_noise_densty: 0.1\n')
    with pytest.raises(ParameterError) as exc:
        load_params_files([c, b, a])
    assert str(exc.value).startswith(f"{b}: unknown parameter(s) ['gyro_noise_densty']")


def test_a_misspelt_key_is_answered_with_the_key_it_is_close_to(tmp_path):
    """Review ux21 L5: a typo in the shipped ``/**`` form only warned, without a hint."""
    a = tmp_path / 'a.yaml'
    a.write_text('/**:\n  ros__parameters:\n    gyro_noise_densty: 0.1\n    camera_fps: 30\n')
    warnings = []
    assert load_params_files([a], warn=warnings.append) == {}
    assert sorted(warnings) == [
        f"{a}: unknown parameter 'camera_fps' in a wildcard section ignored",
        f"{a}: unknown parameter 'gyro_noise_densty' in a wildcard section ignored; did you "
        "mean 'gyro_noise_density'?"], warnings
    a.write_text('orientation_estimator:\n  ros__parameters:\n    acc_lowpas_tau: 0.1\n')
    with pytest.raises(ParameterError) as exc:
        load_params_files([a])
    assert str(exc.value) == (f"{a}: unknown parameter(s) ['acc_lowpas_tau']; acc_lowpas_tau: "
                              "did you mean 'acc_lowpass_tau'?"), exc.value


def test_params_files_are_read_as_rcl_reads_them(tmp_path, capsys):
    """Review ux22 M1: the node and replay read one file differently.

    ``1e-3`` (YAML 1.2 float, rcl's reading) was a string to PyYAML, so replay refused what
    the node ran; a list mixing integers and decimals was run by replay and refused by rcl
    with a traceback.
    """
    a = tmp_path / 'a.yaml'
    a.write_text('/**:\n  ros__parameters:\n    gyro_noise_density: 1e-3\n'
                 '    acc_noise_density: 2E-1\n')
    assert load_params_files([a]) == {'gyro_noise_density': 0.001, 'acc_noise_density': 0.2}
    assert parse_override('gyro_noise_density:=1e-3') == ('gyro_noise_density', 0.001)
    b = tmp_path / 'b.yaml'
    b.write_text('/**:\n  ros__parameters:\n    mag_hard_iron: [1.0e-6, 0, 0]\n')
    with pytest.raises(ParameterError) as exc:
        load_params_files([b])
    assert str(exc.value) == (f"{b}: parameter 'mag_hard_iron': a list mixes types ([1e-06, "
                              '0, 0]); rcl (the node) refuses that: write [1.0e-06, 0.0, 0.0]')
    # the node says the same before rcl parses the file (rcl: a traceback)
    from conftest import import_rclpy
    import_rclpy()
    from orientation_estimator.ros.node import main
    assert main(['orientation_estimator_node', '--ros-args', '--params-file', str(b)]) == 1
    assert 'a list mixes types' in capsys.readouterr().err


@pytest.mark.parametrize('name', ['gyro_matrix', 'acc_matrix', 'mag_soft_iron'])
def test_a_singular_correction_matrix_is_refused(name):
    """Review ux22 L8: a singular mag_soft_iron was taken and zeroed a direction silently."""
    with pytest.raises(ValueError, match=f"'{name}' is singular"):
        EkfParams.from_dict({name: (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)})
    EkfParams.from_dict({name: (1.01, 0.0, 0.0, 0.0, 0.99, 0.0, 0.0, 0.0, 1.0)})


def test_an_empty_list_is_refused_naming_the_key(tmp_path, capsys):
    """Review ux22 L7: ``mag_hard_iron: []`` stopped the node with rclpy's traceback."""
    a = tmp_path / 'a.yaml'
    a.write_text('/**:\n  ros__parameters:\n    mag_hard_iron: []\n    other_key: []\n')
    with pytest.raises(ParameterError, match="'mag_hard_iron': an empty list has no type"):
        load_params_files([a])
    from conftest import import_rclpy
    import_rclpy()
    from orientation_estimator.ros.node import main
    assert main(['orientation_estimator_node', '--ros-args', '--params-file', str(a)]) == 1
    assert "'mag_hard_iron': an empty list" in capsys.readouterr().err


@pytest.mark.parametrize('name, value', [
    ('mag_hard_iron', [2e-3, 0.0, 0.0]), ('gyro_bias_init', [0.0, -1.5, 0.0]),
    ('acc_offset', [0.0, 0.0, 25.0])])
def test_a_list_entry_out_of_its_range_is_refused(name, value):
    # audit24: the per-entry range check of list parameters could be removed unseen (the
    # joint checks catch only some: a 1.5 rad/s initial bias passed)
    spec = BY_NAME[name]
    with pytest.raises(ParameterError, match=f'outside \\[{spec.low}, {spec.high}\\]'):
        check_value(name, value)
    assert check_value(name, [0.0] * 3) == [0.0] * 3


# Changed values that act on the inputs below (the others: 1.7 times the default, or the other
# bool); a default of 0 or a list has no 1.7 times that differs.
READ_BY_CHANGED = {
    'rest_bias_gate': 0.0, 'acc_norm_tolerance': 0.05, 'rest_bias_noise_density': 0.01,
    'acc_lowpass_tau': 1.3,
    'acc_gate_chi2': 1e-4, 'mag_heading_gate': 0.0, 'mag_gate_timeout': 0.5,
    'mag_disturbance_hold': 2.0, 'mag_reference_norm': 4.0e-5, 'mag_reference_dip': -0.9,
    'rest_acc_threshold': 0.01, 'rest_filter_tau': 2.0, 'aligned_heading_std': 0.01,
    'max_dt': 0.01, 'mag_iron_window': 3.0, 'mag_iron_min_offset': 1.5e-5, 'mag_delay': 0.05,
    'gyro_bias_init': [0.01, 0.0, 0.0], 'gyro_matrix': [1.01, 0, 0, 0, 1, 0, 0, 0, 1],
    'acc_offset': [0.1, 0.0, 0.0], 'acc_matrix': [1.01, 0, 0, 0, 1, 0, 0, 0, 1],
    'mag_hard_iron': [1e-6, 0.0, 0.0], 'mag_soft_iron': [1.05, 0, 0, 0, 1, 0, 0, 0, 1]}
# Keys that act only under a condition, and the other values that make it hold.
READ_BY_WHEN = {
    'mag_gate_timeout': {'mag_heading_gate': 0.01},        # a gate that stays shut
    'mag_heading_gate': {'mag_norm_tolerance': 1.0, 'mag_dip_tolerance': 1.0},  # spikes reach it
    'mag_reference_dip': {'mag_reference_norm': 4.0e-5},   # a reference needs both
    # the sphere (soft-iron) test takes the field's offset first when it runs
    'mag_hard_iron_online': {'mag_soft_iron_online': False},
    'mag_iron_min_offset': {'mag_soft_iron_online': False},
    'mag_delay_online': {'mag_soft_iron_online': False},
    # each rest check hides a turn from the other
    'rest_mag_check': {'rest_bias_gate': 0.0}, 'rest_bias_gate': {'rest_mag_check': False},
}
READ_BY_INPUT = {'mag_hard_iron_online': 'hard', 'mag_iron_min_offset': 'hard',
                 'mag_delay_online': 'hard', 'mag_soft_iron_online': 'soft',
                 'rest_mag_check': 'turn', 'rest_bias_gate': 'turn'}
"""Keys that act only after an online estimate settles: run on a longer input (the others on
the 10 s one with magnetometer spikes)."""


def test_read_by_is_what_each_model_reads():
    """Every tunable changes a model's outputs exactly when READ_BY says that model reads it.

    The table behind the node's "the running model does not read ..." note. The inputs hold a
    rest, motion with translation, magnetometer spikes (or a soft iron), a hard iron and a
    magnetometer delay, so that the rest, gate and online-calibration settings act. It was
    checked for the restricted keys only: a key missing from READ_BY that some model ignores
    went untested.
    """
    from dataclasses import fields

    import numpy as np
    from orientation_estimator.core import run_batch
    from orientation_estimator.ros.schema import READ_BY
    from orientation_estimator.tools.sim import SimConfig, simulate
    cfg = dict(rate=50.0, seed=2, translation=0.5, hard_iron=(6e-6, -4e-6, 3e-6),
               mag_delay=0.02)
    soft = (1.1, 0.02, 0.0, 0.02, 0.95, 0.0, 0.0, 0.0, 1.0)
    recs = {'short': simulate(SimConfig(duration=10.0, mag_spike_rate=0.5, **cfg)),
            'hard': simulate(SimConfig(duration=40.0, **cfg)),
            'soft': simulate(SimConfig(duration=40.0, soft_iron=soft, **cfg)),
            # the later rests turn at 1°/s: the rest checks act (core/magrest.py, restbias.py)
            # (after a first rest long enough for the field check to learn its noise)
            'turn': simulate(SimConfig(duration=30.0, first_rest=6.0, rest_turn_rate=0.0175,
                                       **{**cfg, 'rate': 200.0}))}
    bases: dict = {}

    def run(model, which, **kw):
        rec = recs[which]
        r = run_batch(ekf_params(validate({**defaults(), 'model': model, **kw})),
                      rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
        return [np.asarray(getattr(r, f.name)) for f in fields(r)]

    def base(model, which, when):
        key = (model, which, tuple(sorted(when.items())))
        if key not in bases:
            bases[key] = run(model, which, **when)
        return bases[key]
    wrong = []
    tunables = [p.name for p in SCHEMA if not p.read_only]
    assert set(READ_BY) < set(tunables) and set(READ_BY_CHANGED) <= set(tunables)
    for name in tunables:
        d = defaults()[name]
        value = (READ_BY_CHANGED[name] if name in READ_BY_CHANGED
                 else (not d) if isinstance(d, bool) else 1.7 * d)
        assert value != d, name
        when, rec = READ_BY_WHEN.get(name, {}), READ_BY_INPUT.get(name, 'short')
        for model in MODELS:
            out = run(model, rec, **when, **{name: value})
            differs = not all(np.array_equal(a, b, equal_nan=True)
                              for a, b in zip(out, base(model, rec, when)))
            if differs != (model in READ_BY.get(name, MODELS)):
                wrong.append((name, model, 'reads it' if differs else 'does not read it'))
    assert not wrong, wrong
