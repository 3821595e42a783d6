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
    cases = set(RECORD) - {ro.PLATFORM_KEY}
    assert keys <= cases
    if ro.broad_available():
        assert keys == cases


@pytest.mark.parametrize('key, compute', _cases())
def test_output_is_bit_identical(key, compute):
    """Bit for bit on the record's platform; elsewhere (other BLAS kernels) to 1e-9."""
    now = compute()
    if RECORD.get(ro.PLATFORM_KEY) == ro.platform():
        assert now == RECORD[key]
    else:
        assert ro.same_within_rounding(now, RECORD[key]), (now, RECORD[key])


def test_rounding_comparison_still_catches_a_change():
    entry = {'sha256': 'a', 'q_last': [0.5, 0.25], 'counters': [3, 0], 'summary': {'x': '0.1'}}
    close = {'sha256': 'b', 'q_last': [0.5 + 1e-15, 0.25], 'counters': [3, 0],
             'summary': {'x': '0.10000000000000003'}}
    assert ro.same_within_rounding(close, entry)
    for key, value in (('q_last', [0.5 + 1e-6, 0.25]), ('counters', [3, 1]),
                       ('summary', {'x': '0.2'})):
        assert not ro.same_within_rounding({**close, key: value}, entry)


def test_off_the_record_platform_the_pipeline_entries_still_check_the_published_values():
    # review24 M3: without decoded values the comparison to 1e-9 checked only counts and the
    # summary there; ENU and NED publish the same summary but other orientations
    for model in ro.MODELS:
        enu, ned = (RECORD[f'pipeline/sample/{model}/{f}'] for f in ('enu', 'ned'))
        assert enu['summary'] == ned['summary'] and len(enu['checkpoints']) >= 8
        assert not ro.same_within_rounding(ned, enu)
