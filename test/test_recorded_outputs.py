"""The estimator's outputs are bit-identical to the record (``test/record_outputs.py``).

The sample and simulation cases always run; the BROAD cases skip, saying so, without the data.
"""

import json

import pytest

import record_outputs as ro

RECORD = json.loads(ro.RECORD.read_text())


def _cases():
    with_broad = ro.broad_available()
    out = []
    if not with_broad:
        out += [pytest.param(k, None, marks=pytest.mark.skip(
            reason=f'BROAD trials not found under {ro.BROAD} (set BROAD_DIR)'), id=k)
            for k in RECORD if k.startswith('batch/broad/')]
    marks = {True: [pytest.mark.broad], False: []}
    out += [pytest.param(k, fn, marks=marks[k.startswith('batch/broad/')], id=k)
            for k, fn in ro.all_cases(with_broad)]
    return out


def test_every_recorded_case_is_checked():
    keys = {k for k, _ in ro.all_cases(ro.broad_available())}
    assert keys <= set(RECORD)
    if ro.broad_available():
        assert keys == set(RECORD)


@pytest.mark.parametrize('key, compute', _cases())
def test_output_is_bit_identical(key, compute):
    assert compute() == RECORD[key]
