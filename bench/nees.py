"""Consistency: Monte Carlo NEES of the attitude error, against its 95 % chi-square band.

    .venv/bin/python bench/nees.py [--runs 50] [--seconds 30] [--model orientation|rigid_body]
        [--plot nees.png]

Each run simulates a new trajectory, new noise and new biases drawn from the filter's priors,
with the filter's own noise model matching the simulation, and records the attitude NEES
``δθᵀ P⁻¹ δθ`` (3 dof) at every step once aligned. Averaged over R runs, R·NEES follows
χ²(3R): the script prints the share of time steps whose average lies inside the two-sided
95 % band, and plots it over time.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.core.ekf import EkfParams, run_batch  # noqa: E402
from orientation_estimator.core.rigid_body import RigidBodyEKF, RigidBodyParams  # noqa: E402
from orientation_estimator.metrics import error_quaternion  # noqa: E402
from orientation_estimator.sim import SimConfig, simulate  # noqa: E402


def attitude_error(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Return δθ_w with q_true = Exp(δθ_w) ⊗ q_est, small-angle, (N, 3)."""
    e = error_quaternion(q_true, q_est)
    e *= np.sign(e[:, :1] + 1e-300)
    return 2.0 * e[:, 1:]


def run_orientation(cfg: SimConfig) -> np.ndarray:
    rec = simulate(cfg)
    rate = cfg.rate
    # The filter's noise model matching the simulation (white noise only, no unmodelled terms).
    p = EkfParams(gyro_noise_density=cfg.gyro_noise / np.sqrt(rate), gyro_scale_noise=0.0,
                  gyro_bias_random_walk=1e-7, acc_noise_density=cfg.acc_noise / np.sqrt(rate),
                  acc_lowpass_tau=0.0, mag_noise_density=cfg.mag_noise / np.sqrt(rate),
                  mag_heading_gate=0.0, rest_bias_noise_density=cfg.gyro_noise / np.sqrt(rate))
    r = run_batch(p, rec.t, rec.gyr, rec.acc, rec.t, rec.mag)
    d = attitude_error(r.q, rec.q_true)
    nees = np.einsum('ni,nij,nj->n', d, np.linalg.inv(r.cov), d)
    nees[r.status != 2] = np.nan
    return nees


def run_rigid_body(cfg: SimConfig) -> np.ndarray:
    rec = simulate(cfg)
    rate = cfg.rate
    f = RigidBodyEKF(RigidBodyParams(gyro_noise_density=cfg.gyro_noise / np.sqrt(rate),
                                     acc_noise_density=cfg.acc_noise / np.sqrt(rate),
                                     mag_noise_density=cfg.mag_noise / np.sqrt(rate)))
    out = np.full(len(rec.t), np.nan)
    for k in range(len(rec.t)):
        f.update_imu(rec.t[k], rec.gyr[k], rec.acc[k])
        f.update_mag(rec.t[k], rec.mag[k])
        if f.status == 2:
            d = attitude_error(f.q[None], rec.q_true[k][None])[0]
            out[k] = d @ np.linalg.solve(f.P[9:12, 9:12], d)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=50)
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--model', choices=('orientation', 'rigid_body'), default='orientation')
    ap.add_argument('--plot', help='PNG of the run-averaged NEES and its band')
    a = ap.parse_args()
    fn = run_orientation if a.model == 'orientation' else run_rigid_body
    runs = []
    rng = np.random.default_rng(7)
    for k in range(a.runs):
        # Biases drawn from the filters' priors (gyro 0.01 rad/s, accelerometer 0.1 m/s² per
        # axis), so that the initial errors are what the initial covariance claims.
        cfg = SimConfig(duration=a.seconds, seed=1000 + k,
                        gyro_bias=tuple(rng.normal(scale=0.01, size=3)),
                        acc_bias=tuple(rng.normal(scale=0.1, size=3))
                        if a.model == 'rigid_body' else (0.0, 0.0, 0.0),
                        translation=1.0 if a.model == 'rigid_body' else 0.0)
        runs.append(fn(cfg))
    nees = np.vstack(runs)
    ok = np.all(np.isfinite(nees), axis=0)          # steps where every run is aligned
    mean = np.full(nees.shape[1], np.nan)
    mean[ok] = nees[:, ok].mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * a.runs) / a.runs
    inside = float(np.mean((mean[ok] >= lo) & (mean[ok] <= hi)))
    print(f'{a.model}: {a.runs} runs of {a.seconds:.0f} s; mean attitude NEES '
          f'{np.mean(mean[ok]):.2f} (3 expected); inside the 95 % band [{lo:.2f}, {hi:.2f}] '
          f'at {100 * inside:.1f} % '
          'of the time steps')
    if a.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        t = np.arange(nees.shape[1]) / 200.0
        plt.figure(figsize=(10, 4))
        plt.plot(t, mean, lw=0.6, label='run-averaged NEES')
        plt.axhline(lo, color='k', ls='--', lw=0.8)
        plt.axhline(hi, color='k', ls='--', lw=0.8, label='95 % band')
        plt.xlabel('time (s)')
        plt.ylabel('NEES (3 dof)')
        plt.legend()
        plt.tight_layout()
        plt.savefig(a.plot, dpi=90)
    print(json.dumps({'model': a.model, 'runs': a.runs, 'mean_nees': float(np.mean(mean[ok])),
                      'band': [float(lo), float(hi)], 'inside_share': inside}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
