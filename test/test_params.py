"""The parameter schema, the shipped YAML and params-file loading."""

import math

import pytest

from orientation_estimator.core import EkfParams
from orientation_estimator.ros.params import (SCHEMA, ParameterError, defaults, ekf_params,
                                              load_params_file, parse_override, render_yaml,
                                              shipped_params_file)


def test_shipped_yaml_is_the_rendered_schema():
    assert shipped_params_file().read_text() == render_yaml(), (
        'config/orientation_estimator.yaml is stale: python -m orientation_estimator.ros.params '
        '> config/orientation_estimator.yaml')


def test_shipped_yaml_loads_to_the_defaults():
    assert load_params_file(shipped_params_file()) == {k: v for k, v in defaults().items()}


def test_schema_covers_every_filter_parameter():
    names = {p.name for p in SCHEMA}
    import dataclasses
    assert {f.name for f in dataclasses.fields(EkfParams)} <= names
    for p in SCHEMA:
        assert p.description, p.name
        if isinstance(p.default, float):
            assert p.low is not None and p.low <= p.default <= p.high, p.name
    assert math.isnan(ekf_params({}).mag_reference_dip)


@pytest.mark.parametrize('body,needle', [
    ('    no_such_key: 1.0\n', 'no_such_key'),
    ('    gyro_noise_density: fast\n', 'gyro_noise_density'),
    ('    use_mag: 1\n', 'use_mag'),
    ('    max_dt: 1000.0\n', 'max_dt'),
    ('    world_frame: nwu\n', 'world_frame'),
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
