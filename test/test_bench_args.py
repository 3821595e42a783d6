"""The benches refuse an unknown model, peer or class name before running anything."""

import sys

import pytest

from conftest import load_bench


@pytest.mark.parametrize('bench, argv, message', [
    ('accuracy', ['--peers', 'vqf'], '--peers: unknown vqf'),
    ('accuracy', ['--models', 'orientaton'], '--models: unknown orientaton'),
    ('robustness', ['--classes', 'clean,nosuch'], '--classes: unknown nosuch'),
    ('robustness', ['--models', 'orientaton'], '--models: unknown orientaton'),
])
def test_unknown_name_is_refused(bench, argv, message, tmp_path, monkeypatch, capsys):
    module = load_bench(bench)
    extra = ['--broad', str(tmp_path)] if bench == 'accuracy' else []
    monkeypatch.setattr(sys, 'argv', [bench] + extra + argv)
    assert module.main() == 2
    err = capsys.readouterr().err
    assert message in err and 'known:' in err
