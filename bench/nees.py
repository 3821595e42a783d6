"""Consistency: Monte Carlo NEES of every model against its 95 % chi-square band.

    .venv/bin/python bench/nees.py [--runs 50] [--seconds 30]
        [--model orientation orientation_rate rigid_body] [--plot nees.png] [-p NAME:=VALUE]

Each run simulates a new trajectory (rotations, translations and rests), new noise and new
biases drawn from the filters' priors, and runs the model with its noise parameters matching
the simulation (white noise only; for ``rigid_body`` also the process model, see
:func:`matched_params`). At every step once aligned it records the attitude NEES
``δθᵀ P⁻¹ δθ`` (3 dof; also its tilt (2) and heading (1) parts alone) and, for ``rigid_body``,
the NEES of the position (3 dof, from where navigation started) and of the velocity (3 dof,
while moving: at rest the zero-velocity pseudo-measurement makes it ~0 by construction).
``--config shipped`` runs the same trajectories with the shipped configuration instead (its
noise figures, low-pass, gates and online hard iron), and prints the share of tilt errors
inside the published 2σ ellipse; ``both`` (the default) runs both. The simulator integrates a
continuous-time truth (:mod:`orientation_estimator.tools.sim`), not the filter's ZOH step.
Averaged over R runs, R·NEES follows χ²(R·dof): the script prints the share of time steps whose
average lies inside the two-sided 95 % band, and plots the averages over time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orientation_estimator.core import EkfParams, MODELS, make_filter  # noqa: E402
from orientation_estimator.eval.metrics import error_quaternion  # noqa: E402
from orientation_estimator.ros.params import (ekf_params, load_params_file,  # noqa: E402
                                              shipped_params_file)
from orientation_estimator.tools.sim import SimConfig, simulate  # noqa: E402

GYRO_BIAS_STD = 0.01      # rad/s, the filters' default prior
ACC_BIAS_STD = 0.1        # m/s², rigid_body's default prior


def attitude_error(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Return δθ_w with q_true = Exp(δθ_w) ⊗ q_est, small-angle, (N, 3)."""
    e = error_quaternion(q_true, q_est)
    e *= np.sign(e[:, :1] + 1e-300)
    return 2.0 * e[:, 1:]


def matched_params(model: str, cfg: SimConfig, extra: dict | None = None) -> EkfParams:
    """Return the model's parameters matching the simulation (per-sample std → density).

    For ``rigid_body`` the process model is matched too: the simulated translations
    (:func:`~orientation_estimator.tools.sim.translation`: smooth segments of ~7 s, up to 1 m) have
    an RMS jerk of ~0.27 m/s³ over ~0.1–0.4 Hz, a white-jerk equivalent of ~0.35–0.5
    m/s³/√Hz, and no decay of the acceleration (the slides' triple integrator, τ = 0); the
    simulated rests are perfectly still, so the zero-velocity pseudo-measurement is tight.
    ``extra`` overrides any of it.
    """
    rate = cfg.rate
    v = dict(model=model, gyro_noise_density=cfg.gyro_noise / np.sqrt(rate),
             gyro_scale_noise=0.0, heading_scale_noise=0.0, gyro_bias_random_walk=1e-7,
             acc_noise_density=cfg.acc_noise / np.sqrt(rate), acc_lowpass_tau=0.0,
             mag_noise_density=cfg.mag_noise / np.sqrt(rate), mag_heading_gate=0.0,
             rest_bias_noise_density=cfg.gyro_noise / np.sqrt(rate),
             acc_bias_init_std=ACC_BIAS_STD, gyro_bias_init_std=GYRO_BIAS_STD)
    if model == 'rigid_body':
        v.update(jerk_noise_density=0.5, acc_time_constant=0.0, velocity_time_constant=0.0,
                 rest_velocity_std=0.002)
    v.update(extra or {})
    return EkfParams(**v)


def shipped_params(model: str, extra: dict | None = None) -> EkfParams:
    """Return the shipped configuration of ``model`` (low-pass, gates, online iron and all)."""
    return ekf_params({**load_params_file(shipped_params_file()), 'model': model,
                       **(extra or {})})


def run(model: str, cfg: SimConfig, extra: dict | None = None,
        config: str = 'matched') -> tuple[np.ndarray, ...]:
    """Return the NEES series of one simulated run, and the filter's cost.

    Attitude, position+velocity (NaN unless rigid_body), µs per sample, tilt, heading.
    ``config``: ``matched`` (:func:`matched_params`) or ``shipped`` (:func:`shipped_params`).
    """
    rec = simulate(cfg)
    f = make_filter(matched_params(model, cfg, extra) if config == 'matched'
                    else shipped_params(model, extra))
    n = len(rec.t)
    att = np.full(n, np.nan)
    pos = np.full(n, np.nan)
    vel = np.full(n, np.nan)
    t0 = time.perf_counter()
    gyr, acc, mag, tl = rec.gyr.tolist(), rec.acc.tolist(), rec.mag.tolist(), rec.t.tolist()
    qs = np.empty((n, 4))
    covs = np.empty((n, 3, 3))
    status = np.empty(n)
    nav_idx = [9, 10, 11, 12, 13, 14]      # rigid_body's error state: δp, δv
    navs = []
    for k in range(n):
        f.update_imu(tl[k], gyr[k], acc[k])
        s = f.state
        qs[k] = s.q
        covs[k] = f.attitude_cov_rows()
        status[k] = f.status
        if model == 'rigid_body':
            navs.append((s.x[0:6], s.P[np.ix_(nav_idx, nav_idx)]))
        f.update_mag(tl[k], mag[k])
    cost = (time.perf_counter() - t0) / n * 1e6
    d = attitude_error(qs, rec.q_true)
    att = np.einsum('ni,nij,nj->n', d, np.linalg.inv(covs), d)
    att[status != 2] = np.nan
    tilt = np.einsum('ni,nij,nj->n', d[:, :2], np.linalg.inv(covs[:, :2, :2]), d[:, :2])
    tilt[status != 2] = np.nan
    head = d[:, 2] ** 2 / covs[:, 2, 2]
    head[status != 2] = np.nan
    if model == 'rigid_body':
        x = np.array([a for a, _ in navs])
        P = np.array([b for _, b in navs])
        origin = int(np.searchsorted(rec.t, f.estimate().origin_t))   # navigation's start
        e = np.hstack((x[:, :3] - (rec.p_true - rec.p_true[origin]), x[:, 3:6] - rec.v_true))
        for sl, out in ((slice(0, 3), pos), (slice(3, 6), vel)):
            out[:] = np.einsum('ni,nij,nj->n', e[:, sl], np.linalg.inv(P[:, sl, sl]), e[:, sl])
            out[status != 2] = np.nan
        # At rest the zero-velocity pseudo-measurement (rest_velocity_std) allows for a
        # residual motion the simulated rests do not have: there the velocity NEES is ~0 by
        # construction, so it is scored while moving.
        vel[rec.at_rest] = np.nan
    return att, (pos, vel), cost, tilt, head


def band_share(nees: np.ndarray, dof: int) -> tuple[float, float, tuple[float, float], np.ndarray]:
    """Return the mean, the share inside the band, the band and the run-averaged NEES."""
    runs = nees.shape[0]
    ok = np.all(np.isfinite(nees), axis=0)          # steps where every run is aligned
    mean = np.full(nees.shape[1], np.nan)
    mean[ok] = nees[:, ok].mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], dof * runs) / runs
    inside = float(np.mean((mean[ok] >= lo) & (mean[ok] <= hi)))
    return float(np.mean(mean[ok])), inside, (float(lo), float(hi)), mean


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=50)
    ap.add_argument('--seconds', type=float, default=30.0)
    ap.add_argument('--model', nargs='+', choices=MODELS, default=list(MODELS))
    ap.add_argument('--plot', help='PNG of the run-averaged NEES and the bands')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help='override a parameter (numbers only), e.g. -p jerk_noise_density:=1')
    ap.add_argument('--config', choices=('matched', 'shipped', 'both'), default='both',
                    help='matched: noise parameters of the simulation, no low-pass or gates; '
                         'shipped: config/orientation_estimator.yaml as it ships')
    a = ap.parse_args()
    extra = {k: float(v) for k, v in (x.split(':=', 1) for x in a.param)}
    results, curves = [], []
    configs = ('matched', 'shipped') if a.config == 'both' else (a.config,)
    for config, model in [(c, m) for c in configs for m in a.model]:
        att, navs, costs, tilts, heads = [], [], [], [], []
        rng = np.random.default_rng(7)
        for k in range(a.runs):
            # Biases drawn from the filters' priors, so that the initial errors are what the
            # initial covariance claims. The body translates (≤ 1 m per motion segment) only
            # for rigid_body: the other models take the accelerometer for gravity alone.
            nav = model == 'rigid_body'
            cfg = SimConfig(duration=a.seconds, seed=1000 + k, translation=1.0 if nav else 0.0,
                            gyro_bias=tuple(rng.normal(scale=GYRO_BIAS_STD, size=3)),
                            acc_bias=tuple(rng.normal(scale=ACC_BIAS_STD, size=3))
                            if nav else (0.0, 0.0, 0.0))
            x, y, c, ti, he = run(model, cfg, extra, config)
            att.append(x)
            navs.append(y)
            costs.append(c)
            tilts.append(ti)
            heads.append(he)
        rows = [('attitude', 3, np.vstack(att)), ('  of it tilt', 2, np.vstack(tilts)),
                ('  of it heading', 1, np.vstack(heads))]
        if model == 'rigid_body':
            rows += [('position', 3, np.vstack([p for p, _ in navs])),
                     ('velocity (moving)', 3, np.vstack([v for _, v in navs]))]
        for what, dof, arr in rows:
            mean, inside, (lo, hi), curve = band_share(arr, dof)
            print(f'{config:8s} {model:16s} {what:18s} {a.runs} runs × {a.seconds:.0f} s: mean '
                  f'NEES {mean:.2f} ({dof} expected), inside the 95 % band [{lo:.2f}, {hi:.2f}]'
                  f' at {100 * inside:.1f} % of the steps')
            results.append({'config': config, 'model': model, 'states': what, 'dof': dof,
                            'runs': a.runs, 'mean_nees': mean, 'band': [lo, hi],
                            'inside_share': inside, 'us_per_sample': float(np.median(costs))})
            curves.append((f'{config} {model} {what}', curve / dof, lo / dof, hi / dof))
        tilt = np.vstack(tilts)
        cover = float(np.mean(tilt[np.isfinite(tilt)] <= 6.18))
        print(f'{config:8s} {model:16s} tilt errors inside the published 2σ ellipse: '
              f'{100 * cover:.1f} % (95.4 % if consistent)')
        results.append({'config': config, 'model': model, 'states': 'tilt 2σ coverage',
                        'share': cover})
    if a.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(len(curves), 1, figsize=(10, 2.2 * len(curves)), sharex=True,
                                 squeeze=False)
        for ax, (name, c, lo, hi) in zip(axes[:, 0], curves):
            t = np.arange(len(c)) / SimConfig().rate
            ax.plot(t, c, lw=0.6)
            ax.axhline(lo, color='k', ls='--', lw=0.8)
            ax.axhline(hi, color='k', ls='--', lw=0.8)
            ax.set_ylabel('NEES / dof')
            ax.set_title(name, fontsize=9)
        axes[-1, 0].set_xlabel('time (s)')
        fig.tight_layout()
        fig.savefig(a.plot, dpi=90)
    print(json.dumps(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
