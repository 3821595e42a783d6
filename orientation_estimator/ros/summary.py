"""The pipeline's summary: the numbers its diagnostics and ``replay`` report."""

from __future__ import annotations

from typing import Any

from ..core import Reject, format_calibration

GYRO_ONLY = ('non_finite_acc', 'zero_acc')
"""Counts of IMU messages used without their accelerometer (gyro-only), not dropped."""

COUNT_PREFIX = {**dict.fromkeys(GYRO_ONLY + ('no_linear_acceleration',), 'gyro_only_'),
                'acc_units': 'used_', 'frame_id_empty': 'used_', 'frame_id_slash': 'used_',
                'published_late': '',
                'resets': 'event_', 'gap': 'event_'}
"""The summary's name prefix of counts of used messages and of events (the others, input
messages dropped: ``dropped_``). ``event_resets`` and ``event_gap`` were ``dropped_resets``
and ``dropped_gap`` before review ux23 L2: neither is a dropped message."""


def summarise(pl: Any) -> dict[str, Any]:
    """Return the numbers the diagnostics report of a :class:`.pipeline.Pipeline`.

    Counts, state, biases, NIS; a count is named by :data:`COUNT_PREFIX` (else ``dropped_``).
    """
    h = pl.ekf.health()
    b = h.gyro_bias
    out: dict[str, Any] = {
        'status': h.status.name.lower(),
        'imu_in': pl.imu_in, 'imu_out': pl.imu_out,
        'mag_in': pl.mag_in, 'mag_used': pl.mag_used,
        'at_rest': h.at_rest,
        'gyro_bias_x': b[0], 'gyro_bias_y': b[1], 'gyro_bias_z': b[2],
        # (rigid_body computes the accelerometer NIS only when acc_gate_chi2 gates it: NaN
        # without; a sum of exactly 0, noiseless input, is a mean of 0)
        'acc_nis_mean': (h.acc_nis_sum / h.acc_updates if h.acc_updates and (
            pl.model != 'rigid_body' or pl.values['acc_gate_chi2'] > 0) else float('nan')),
        'mag_nis_mean': h.mag_nis_sum / h.mag_updates if h.mag_updates else float('nan'),
        'mag_reference_norm': h.mag_reference_norm,
        'mag_reference_dip': h.mag_reference_dip,
        # in use; the online estimate (NaN until usable) and its standard error
        'mag_delay': h.mag_delay, 'mag_delay_estimate': h.mag_delay_estimate,
        'mag_delay_std': h.mag_delay_std,
        # rad the IMU turned while the magnetometer reading stayed bit-identical
        'mag_frozen_turn': h.mag_frozen_turn, 'mag_frozen': h.mag_frozen,
        # rest candidates ended because the field turned (a slow turn, not a rest)
        'rest_mag_ends': h.rest_mag_ends,
        # rest candidates whose mean rate was too far from the bias estimate (a slow turn)
        'rest_bias_refusals': h.rest_bias_refusals,
        # the online corrections: the sphere's offset (T, body), whether an ellipsoid (soft
        # iron) correction is applied, and all in use as parameters ('' without them)
        'mag_online_offset_x': h.mag_online_offset[0],
        'mag_online_offset_y': h.mag_online_offset[1],
        'mag_online_offset_z': h.mag_online_offset[2],
        'mag_online_ellipsoid': h.mag_online_ellipsoid,
        'mag_online_calibration': format_calibration(pl.ekf.mag_calibration()),
    }
    out['model'] = pl.model
    if h.navigating is not None:
        # navigating: aligned once, so the position integrates (held at 0 until then)
        ab = h.acc_bias
        out.update({'navigating': h.navigating,
                    'acc_bias_x': ab[0], 'acc_bias_y': ab[1], 'acc_bias_z': ab[2],
                    'speed': h.speed, 'position_std': h.position_std})
    for r in Reject:
        out['filter_' + r.name.lower()] = h.counters[r]
    for k, n in sorted(pl.counts.items()):
        out[COUNT_PREFIX.get(k, 'dropped_') + k] = n
    return out
