"""Run a filter over whole arrays of samples (:func:`run_batch`), as the node would."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .filter import Filter
from .models import make_filter
from .params import EkfParams

Array = NDArray[np.float64]


@dataclass
class BatchResult:
    """Per-IMU-sample outputs of :func:`run_batch` (N samples)."""

    q: Array            # (N, 4) q_wb, [w, x, y, z]
    cov: Array          # (N, 3, 3) attitude-error covariance, rad², world axes
    bias: Array         # (N, 3) gyroscope bias, rad/s
    omega: Array        # (N, 3) bias-corrected rate, rad/s
    status: Array       # (N,) Status values
    at_rest: Array      # (N,) bool
    acc_rejected: Array  # (N,) bool
    mag_rejected: Array  # (N,) bool, for the latest magnetometer sample
    used: Array         # (N,) bool, whether the IMU sample was accepted
    counters: list[int]


def run_batch(params: EkfParams, t_imu: ArrayLike, gyr: ArrayLike, acc: ArrayLike,
              t_mag: ArrayLike | None = None, mag: ArrayLike | None = None,
              ekf: Filter | None = None) -> BatchResult:
    """Run the filter over arrays: times in s (increasing), ``gyr`` rad/s, ``acc`` m/s², ``mag`` T.

    A magnetometer sample is fused right after the last IMU sample whose stamp is not later
    than its own (so an IMU sample comes before a magnetometer sample with the same stamp): the
    same sequence of :meth:`.Filter.update_imu` / :meth:`.Filter.update_mag` calls as the node
    and ``replay`` make, whatever order the messages arrive in. ``ekf`` (a filter to go on
    with) defaults to a new :func:`.make_filter` of ``params``.
    """
    f = ekf if ekf is not None else make_filter(params)
    t_imu = np.asarray(t_imu, dtype=float)
    gyr_l = np.asarray(gyr, dtype=float).tolist()
    acc_l = np.asarray(acc, dtype=float).tolist()
    n = len(t_imu)
    if t_mag is None or mag is None or not params.use_mag:
        t_m, mag_l = np.zeros(0), []
    else:
        t_m = np.asarray(t_mag, dtype=float)
        mag_l = np.asarray(mag, dtype=float).tolist()
    # After IMU sample i, fuse the magnetometer samples older than IMU sample i + 1.
    mag_end = np.searchsorted(t_m, np.append(t_imu[1:], np.inf), side='left').tolist()
    q = np.empty((n, 4))
    cov = np.empty((n, 3, 3))
    bias = np.empty((n, 3))
    omega = np.empty((n, 3))
    status = np.empty(n, dtype=np.int8)
    flags = np.empty((n, 4), dtype=bool)
    tl = t_imu.tolist()
    tm = t_m.tolist()
    j = 0
    fs = f.front.state
    cov_rows = f.attitude_cov_rows
    for i in range(n):
        used = f.update_imu(tl[i], gyr_l[i], acc_l[i])
        # The outputs of sample i are those published for it: before later magnetometer data.
        s, fs = f.state, f.front.state
        q[i] = s.q
        cov[i] = cov_rows()
        bias[i] = s.b
        omega[i] = s.omega
        status[i] = fs.status
        flags[i] = (fs.at_rest, fs.acc_rejected, fs.mag_rejected, used)
        end = mag_end[i]
        while j < end:
            f.update_mag(tm[j], mag_l[j])
            j += 1
    return BatchResult(q=q, cov=cov, bias=bias, omega=omega, status=status, at_rest=flags[:, 0],
                       acc_rejected=flags[:, 1], mag_rejected=flags[:, 2], used=flags[:, 3],
                       counters=list(fs.counters))
