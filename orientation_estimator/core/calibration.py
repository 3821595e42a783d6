r"""Sensor calibration (slide "Sensor model": stand-still detection and ellipse fitting).

* :func:`fit_ellipsoid`: samples of a field of constant norm (magnetometer, or accelerometer at
  rest) lie on an ellipsoid :math:`\|A (y - b)\| = r`; ``b`` is the offset (hard iron, bias) and
  the symmetric ``A`` the soft-iron / scale-and-misalignment correction. An algebraic quadric fit
  starts ``scipy.optimize.least_squares`` on the geometric residual.
* :func:`direction_coverage`: how much of the sphere of directions the samples cover.
* :func:`rest_segments` and :func:`gyro_bias_at_rest`: stand-still detection and bias read-off.
* :func:`allan_deviation` and :func:`noise_from_allan`: noise density and bias instability.
* :class:`HardIronEstimator`: a slow online sphere fit (recursive least squares with forgetting)
  of the magnetometer offset.
* :class:`BodyIronTest`: windowed sphere fits of the magnetometer, an offset applied only when a
  body-fixed field change is evidenced (the filter's online hard iron).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

Array = NDArray[np.float64]


@dataclass
class EllipsoidFit:
    """``corrected = A @ (y - b)`` has norm ``radius``; residuals are ``|corrected| - radius``."""

    offset: Array          # (3,) b, the sensor's unit
    matrix: Array          # (3, 3) A, symmetric positive definite
    radius: float          # the field norm after correction
    rms_before: float      # RMS of |y - mean norm| before, the sensor's unit
    rms_after: float       # RMS of the residual after
    coverage: float        # share of direction bins with samples, 0..1


def _quadric_fit(y: Array) -> tuple[Array, Array]:
    """Return the centre and shape matrix of the algebraic least-squares quadric."""
    x, yy, z = y.T
    D = np.column_stack((x * x, yy * yy, z * z, 2 * x * yy, 2 * x * z, 2 * yy * z,
                         2 * x, 2 * yy, 2 * z))
    v = np.linalg.lstsq(D, np.ones(len(y)), rcond=None)[0]
    M = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
    c = -np.linalg.solve(M, v[6:9])
    return c, M


def _sym(p: Array) -> Array:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def fit_ellipsoid(y: ArrayLike, radius: float | None = None) -> EllipsoidFit:
    """Fit ``|A (y - b)| = radius`` to samples ``y`` (N, 3); ``radius`` None keeps the scale.

    With ``radius`` None, ``A`` is scaled so that its determinant is 1 (shape only) and the
    fitted radius is returned; with a radius (e.g. g for an accelerometer), ``A`` also corrects
    the scale.
    """
    y_in = np.asarray(y, dtype=float)
    if y_in.ndim != 2 or y_in.shape[1] != 3 or len(y_in) < 12:
        raise ValueError('need at least 12 samples of shape (N, 3)')
    scale = float(np.median(np.linalg.norm(y_in, axis=1)))   # work in units of the norm
    y = y_in / scale
    radius = radius / scale if radius is not None else None
    c0, M0 = _quadric_fit(y)
    w, V = np.linalg.eigh(M0)
    if np.any(w <= 0):                                   # poor coverage: start from a sphere
        c0 = y.mean(axis=0)
        A0 = np.eye(3)
    else:
        A0 = V @ np.diag(np.sqrt(w)) @ V.T
    A0 = A0 / np.cbrt(np.linalg.det(A0))
    r0 = float(np.mean(np.linalg.norm((y - c0) @ A0.T, axis=1)))

    def residual(p: Array) -> Array:
        A = _sym(p[3:9])
        r = radius if radius is not None else p[9]
        return np.linalg.norm((y - p[:3]) @ A.T, axis=1) - r

    p0 = np.concatenate((c0, [A0[0, 0], A0[1, 1], A0[2, 2], A0[0, 1], A0[0, 2], A0[1, 2]]))
    if radius is None:
        p0 = np.concatenate((p0, [r0]))
    else:
        p0[3:9] *= radius / r0
    sol = least_squares(residual, p0, method='lm', xtol=1e-12, ftol=1e-12)
    b, A = sol.x[:3], _sym(sol.x[3:9])
    r = float(radius if radius is not None else sol.x[9])
    if radius is None:                                   # fix the scale: det(A) = 1
        s = np.cbrt(np.linalg.det(A))
        A, r = A / s, r / s
    n0 = np.linalg.norm(y, axis=1)
    res = np.linalg.norm((y - b) @ A.T, axis=1) - r
    return EllipsoidFit(offset=b * scale, matrix=A, radius=r * scale,
                        rms_before=float(np.sqrt(np.mean((n0 - n0.mean()) ** 2))) * scale,
                        rms_after=float(np.sqrt(np.mean(res ** 2))) * scale,
                        coverage=direction_coverage(y - b))


def direction_coverage(v: ArrayLike, bins: int = 6) -> float:
    """Return the share of 2·bins² equal-area bins on the sphere that hold a direction of ``v``.

    Bins are ``bins`` bands of equal ``z`` times ``2 bins`` sectors of azimuth.
    """
    v = np.asarray(v, dtype=float)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    iz = np.clip(((u[:, 2] + 1) / 2 * bins).astype(int), 0, bins - 1)
    ia = np.clip(((np.arctan2(u[:, 1], u[:, 0]) + math.pi) / (2 * math.pi) * 2 * bins)
                 .astype(int), 0, 2 * bins - 1)
    return len(set(zip(iz.tolist(), ia.tolist()))) / (2 * bins * bins)


def rest_segments(t: ArrayLike, gyr: ArrayLike, acc: ArrayLike, gyro_threshold: float = 0.035,
                  acc_threshold: float = 0.5, min_duration: float = 1.5,
                  window: float = 0.5) -> Array:
    """Return a boolean mask of samples in stand-still segments (slide "Stand-still detection").

    At rest when, over a sliding ``window`` (s), every gyro sample is within ``gyro_threshold``
    (rad/s) of the window mean with the mean below it too, and the accelerometer stays within
    ``acc_threshold`` (m/s²) of its mean, for at least ``min_duration`` s.
    """
    t, gyr, acc = (np.asarray(x, dtype=float) for x in (t, gyr, acc))
    dt = float(np.median(np.diff(t)))
    n = max(int(round(window / dt)), 1)
    kern = np.ones(n) / n

    def movmean(x: Array) -> Array:
        return np.stack([np.convolve(x[:, k], kern, mode='same') for k in range(3)], axis=1)

    gm, am = movmean(gyr), movmean(acc)
    still = ((np.linalg.norm(gyr - gm, axis=1) < gyro_threshold)
             & (np.linalg.norm(gm, axis=1) < gyro_threshold)
             & (np.linalg.norm(acc - am, axis=1) < acc_threshold))
    # Keep runs of at least min_duration.
    out = np.zeros_like(still)
    m = int(round(min_duration / dt))
    for a, b in true_runs(still):
        if b - a >= m:
            out[a:b] = True
    return out


def true_runs(mask: ArrayLike) -> list[tuple[int, int]]:
    """Return the ``(start, stop)`` index pairs of the runs of True in a boolean mask."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def gyro_bias_at_rest(gyr: ArrayLike, rest: ArrayLike) -> tuple[Array, Array]:
    """Return the mean gyro rate over the rest samples and its standard error (rad/s)."""
    g = np.asarray(gyr, dtype=float)[np.asarray(rest, dtype=bool)]
    if len(g) < 2:
        raise ValueError('no stand-still samples to read the gyroscope bias from')
    return g.mean(axis=0), g.std(axis=0, ddof=1) / math.sqrt(len(g))


def allan_deviation(x: ArrayLike, rate: float, taus: ArrayLike | None = None
                    ) -> tuple[Array, Array]:
    r"""Return ``(tau, adev)``: the overlapping Allan deviation of a rate ``x``, (N,) or (N, k).

    :math:`\sigma^2(\tau) = \frac{1}{2(N - 2m)\tau^2}\sum_i (\theta_{i+2m} - 2\theta_{i+m} +
    \theta_i)^2` with :math:`\theta` the integral of ``x`` and ``m = τ·rate`` (IEEE Std 952).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = len(x)
    dt = 1.0 / rate
    if taus is None:
        ms = np.unique(np.logspace(0, math.log10(max(n // 9, 2)), 60).astype(int))
    else:
        ms = np.unique(np.maximum((np.asarray(taus) * rate).astype(int), 1))
    theta = np.vstack((np.zeros((1, x.shape[1])), np.cumsum(x, axis=0) * dt))
    out = []
    for m in ms:
        d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
        out.append(np.sqrt(np.mean(d ** 2, axis=0) / (2 * (m * dt) ** 2)))
    return ms * dt, np.array(out)


def noise_from_allan(tau: Array, adev: Array) -> tuple[float, float]:
    """Return ``(noise density, bias instability)`` from one Allan curve.

    The density is the white-noise line (slope -1/2) fitted at short τ and read at τ = 1 s
    (units/√Hz); the bias instability is the curve's minimum over 0.664 (units).
    """
    tau, adev = np.asarray(tau), np.asarray(adev)
    short = tau <= max(tau[0] * 10, tau[min(5, len(tau) - 1)])
    density = float(np.exp(np.mean(np.log(adev[short]) + 0.5 * np.log(tau[short]))))
    return density, float(np.min(adev) / 0.664)


class HardIronEstimator:
    """Slow online estimate of the magnetometer offset: a sphere fit by recursive least squares.

    ``|m - b|² = r²`` is linear in ``(b, c = r² - |b|²)``: ``2 m·b + c = |m|²``. Samples are
    used only when their direction differs from the last one used by ``min_angle`` (rad), so a
    still sensor does not dominate; ``forgetting`` (per used sample) lets the offset follow slow
    changes. The estimate is reported once the directions seen span the sphere well enough.
    """

    def __init__(self, forgetting: float = 0.999, min_angle: float = 0.05,
                 min_samples: int = 200) -> None:
        self.lam, self.min_angle, self.min_samples = forgetting, min_angle, min_samples
        self.theta = np.zeros(4)
        self.P = np.eye(4) * 1e3
        self.last: Array | None = None
        self.n = 0

    def update(self, m: ArrayLike) -> None:
        """Feed one sample (T); cheap when it is skipped."""
        m = np.asarray(m, dtype=float) * 1e6             # µT keeps the problem well scaled
        if self.last is not None:
            c = m @ self.last / (np.linalg.norm(m) * np.linalg.norm(self.last) + 1e-30)
            if c > math.cos(self.min_angle):
                return
        self.last = m
        phi = np.array([2 * m[0], 2 * m[1], 2 * m[2], 1.0])
        y = m @ m
        Pp = self.P @ phi
        k = Pp / (self.lam + phi @ Pp)
        self.theta += k * (y - phi @ self.theta)
        self.P = (self.P - np.outer(k, Pp)) / self.lam
        self.n += 1

    @property
    def ready(self) -> bool:
        """Whether enough distinct directions were seen."""
        return self.n >= self.min_samples

    def offset(self) -> Array:
        """Return the offset estimate (T)."""
        return self.theta[:3] * 1e-6


class _Fit(NamedTuple):
    """One window's sphere fit and what :class:`BodyIronTest`'s tests found (µT)."""

    b: Array            # the offset
    r2: float           # the sphere's radius, squared
    vertical: float     # the field's vertical component, from the attitude regression
    ok: bool            # well determined, a sphere, the Earth field's radius, vertical agrees
    matters: bool       # large enough, and the raw norms scatter
    own: bool           # explains the reference sample better than the offset applied then
    clear: bool         # ... by more than 3 residuals


class BodyIronTest:
    r"""Online hard-iron offset, applied only where the body-fixed hypothesis is evidenced.

    A magnet or steel part fixed to the sensor adds an offset ``b`` (body frame): the measured
    field then lies on a sphere :math:`\|m - b\| = r` whose radius is the Earth field's, while a
    field disturbed in the world (a magnet near the path) does not. Every ``window`` seconds
    the samples of the window (at most 20 per second) are fitted by linear least squares
    (``2 m·b + c = |m|²``, sufficient statistics only); the fit's offset is applied from then on
    if every test holds:

    * well determined: the standard error of each offset axis is below :data:`SE_MAX` (the
      directions span the sphere; at rest the fit is degenerate and is ignored);
    * a sphere explains the window: geometric residual below :data:`RESIDUAL_MAX` (clean BROAD
      windows: 0.6-1 µT, the sensor's own distortion) and a radius within ``norm_tolerance`` of
      the reference norm (the Earth field did not change, only the offset);
    * the attitude agrees: the field's vertical component ``u·m`` (``u`` the body-frame up
      from the filter's tilt) is, if the offset is body-fixed, ``u·b`` plus a constant; that
      second, norm-free least-squares estimate of ``b`` must match the sphere's within
      :data:`AGREE_MAX` (a field changed in the world, e.g. while moving near a magnet, fits
      some sphere but not this);
    * the offset matters: ``|b| > min_offset`` and the raw norms scatter about the reference
      by more than 3 residuals (else the window sets the offset back to zero: magnet removed);
    * it persists: two successive windows agree on it within :data:`AGREE_MAX`, or the
      field the reference was learnt on lies on the same sphere (below).

    If ``b`` also explains the field the reference was learnt on (``m_ref``, raw) better than
    the offset applied then (``b_ref``, zero unless re-learnt), by more than 3 residuals
    (``| |m_ref - b_ref| - r | - | |m_ref - b| - r | > 3 residual``), the offset was already
    there then (a magnet attached from the start): the reference norm and dip were learnt from
    a disturbed field and the heading was aligned to it. That sample, taken seconds to minutes
    before the window, is the second observation of the same offset, so it is applied at once
    (tested each second inside the window while no reference was re-learnt), and
    :attr:`relearn` asks the front end to re-learn the reference from corrected samples and to
    widen the heading's variance by :attr:`relearn` (rad²), the heading change the offset can
    have caused, so that the corrected field is followed at once. If it explains it better
    but not by 3 residuals, the two are not told apart (on BROAD: the phone trial), and the
    offset of the reference stays (for `calibrate` if it is the device's own).

    The windows whose fits agree with the applied offset are pooled (:meth:`_apply`).

    Field in µT internally (well scaled); :attr:`offset` in T. ``accepted`` and ``rejected``
    count the windows.
    """

    SE_MAX = 1.0          # µT, standard error of each offset axis
    RESIDUAL_MAX = 1.5    # µT, geometric RMS residual of the sphere
    RAW_MIN = 2.0         # µT, least RMS of the raw norm about the reference to call it offset
    AGREE_MAX = 2.0       # µT, largest difference of the sphere's and the vertical's offsets

    def __init__(self, window: float = 10.0, min_offset: float = 3e-6,
                 norm_tolerance: float = 0.08) -> None:
        self.offset = (0.0, 0.0, 0.0)
        self.accepted = self.rejected = 0
        self.candidate: Array | None = None
        self.ref_sum = [0.0, 0.0, 0.0, 0.0]
        self.relearn = 0.0
        self.ref_offset = np.zeros(3)           # µT, the offset applied to the reference sample
        self.pool: list[Array] | None = None    # sums of the windows behind the offset
        self.retune(window, min_offset, norm_tolerance)

    def retune(self, window: float, min_offset: float, norm_tolerance: float) -> None:
        """Take new settings, keeping what was learnt; the current window starts again."""
        self.window, self.min_offset, self.tol = window, min_offset * 1e6, norm_tolerance
        self._clear(math.nan)

    def _clear(self, t0: float) -> None:
        self.t0, self.t_next = t0, -math.inf
        self.S = np.zeros((4, 4))
        self.Sy = np.zeros(4)
        self.Syy = 0.0
        self.Sraw = 0.0
        self.U = np.zeros((4, 4))
        self.Uy = np.zeros(4)
        self.n = 0

    def note_reference(self, m: tuple[float, float, float]) -> None:
        """Add a sample (T, body, before the online offset) of the reference learning."""
        self.relearn = 0.0
        s = self.ref_sum
        s[0] += m[0] * 1e6
        s[1] += m[1] * 1e6
        s[2] += m[2] * 1e6
        s[3] += 1.0

    def update(self, t: float, m: tuple[float, float, float], ref_norm: float,
               up_b: tuple[float, float, float]) -> None:
        """Feed one sample (T, body, before the online offset) at ``t``.

        ``ref_norm`` (T) is the reference norm (0 while unknown), ``up_b`` the world vertical in
        the body frame (unit) at the current estimate.
        """
        if not ref_norm > 0 or self.ref_sum[3] == 0:
            return
        if math.isnan(self.t0):
            self._clear(t)
        if t >= self.t0 + self.window:
            self._decide(ref_norm * 1e6)
            self._clear(t)
        if t < self.t_next:
            return
        self.t_next = t + 0.05
        x, y, z = m[0] * 1e6, m[1] * 1e6, m[2] * 1e6
        phi = np.array((2 * x, 2 * y, 2 * z, 1.0))
        yy = x * x + y * y + z * z
        self.S += np.outer(phi, phi)
        self.Sy += phi * yy
        self.Syy += yy * yy
        self.Sraw += (math.sqrt(yy) - ref_norm * 1e6) ** 2
        psi = np.array((up_b[0], up_b[1], up_b[2], 1.0))
        self.U += np.outer(psi, psi)
        self.Uy += psi * (up_b[0] * x + up_b[1] * y + up_b[2] * z)
        self.n += 1
        if self.n % 20 == 0 and not any(self.ref_offset):
            self._early(ref_norm * 1e6)

    def _fit(self, ref: float) -> _Fit | None:
        """Fit the window; None if degenerate, else its offset and what the tests found."""
        try:
            Si = np.linalg.inv(self.S)
        except np.linalg.LinAlgError:
            return None
        th = Si @ self.Sy
        b = th[:3]
        r2 = th[3] + b @ b
        ss = self.Syy - 2 * th @ self.Sy + th @ self.S @ th
        if not r2 > 0 or not ss >= 0:
            return None
        r = math.sqrt(r2)
        s2 = ss / (self.n - 4)
        se = math.sqrt(s2 * max(Si[0, 0], Si[1, 1], Si[2, 2]))
        residual = math.sqrt(s2) / (2 * r)
        try:
            th_up = np.linalg.solve(self.U, self.Uy)     # (u·b, the field's vertical)
        except np.linalg.LinAlgError:
            th_up = np.full(4, np.inf)
        c = self.ref_sum
        m_ref = np.array(c[:3]) / c[3]
        # Was the offset there when the reference was learnt (``own``)? The reference sample
        # (raw) lies on the sphere once corrected by ``b`` rather than by the offset that was
        # applied then; ``clear`` if by more than 3 residuals (else the two are not told apart).
        d_own = abs(float(np.linalg.norm(m_ref - b)) - r)
        d_then = abs(float(np.linalg.norm(m_ref - self.ref_offset)) - r)
        own = d_own < d_then
        clear = d_then - d_own > 3 * residual
        # The sphere's radius is the Earth field's: the reference norm, or if the offset was
        # there when the reference was learnt, the norm of the corrected reference sample.
        r_ref = float(np.linalg.norm(m_ref - b)) if own else ref
        ok = (se <= self.SE_MAX and residual <= self.RESIDUAL_MAX
              and abs(r / r_ref - 1) <= self.tol
              and float(np.linalg.norm(th_up[:3] - b)) < self.AGREE_MAX)
        matters = (float(np.linalg.norm(b)) > self.min_offset
                   and math.sqrt(self.Sraw / self.n) > max(self.RAW_MIN, 3 * residual))
        return _Fit(b, r2, float(th_up[3]), ok, matters, own, clear)

    def _relearn_if_clear(self, fit: _Fit) -> bool:
        """Apply a clear offset of the reference; ask for the reference again if it changed."""
        if not (fit.ok and fit.matters and fit.clear):
            return False
        b = fit.b
        self._apply(b)
        change = float(np.linalg.norm(b - self.ref_offset))
        if change >= self.AGREE_MAX:
            self.ref_offset = b
            horizontal = math.sqrt(max(fit.r2 - fit.vertical ** 2, 1e-12))
            self.relearn = math.atan2(change, horizontal) ** 2
        return True

    def _early(self, ref: float) -> None:
        """Test the window so far (each second) for an offset present at the reference.

        Such an offset needs no second window: the reference sample is its second observation.
        """
        fit = self._fit(ref)
        if (fit is not None and float(np.linalg.norm(fit.b - self.ref_offset)) >= self.AGREE_MAX
                and self._relearn_if_clear(fit)):
            self.accepted += 1
            self.candidate = None
            self._clear(self.t_next)

    def _decide(self, ref: float) -> None:
        if self.n < 20:
            return
        fit = self._fit(ref)
        if fit is None or not fit.ok:
            self.rejected += 1
            return
        self.accepted += 1
        b, own = fit.b, fit.own
        if fit.matters:
            if self._relearn_if_clear(fit):
                pass    # present when the reference was learnt: applied, reference re-learnt
            elif own:
                # Not told apart from the field the reference was learnt on: the offset the
                # reference was learnt with stays (for `calibrate` if it is the device's own),
                # refined by this window if it was found online.
                near = float(np.linalg.norm(b - self.ref_offset)) < self.AGREE_MAX
                if any(self.ref_offset) and near:
                    self._apply(b)
                else:
                    self._apply(self.ref_offset, fitted=False)
            elif (self.candidate is not None
                    and np.linalg.norm(b - self.candidate) < self.AGREE_MAX):
                # Persistent: applied once two successive windows agree on it.
                self._apply(b)
            self.candidate = None if own else b
        elif any(self.ref_offset) and np.linalg.norm(b - self.ref_offset) < self.AGREE_MAX:
            self._apply(b)    # the reference's own offset, confirmed (raw norms may not show it)
            self.candidate = None
        else:
            self._apply(np.zeros(3))
            self.candidate = None

    def _apply(self, b: Array, fitted: bool = True) -> None:
        """Apply the offset ``b`` (µT) that this window's fit found (``fitted``) or another.

        A body-fixed offset is constant: the windows whose fits agree with the applied offset
        are pooled (their sums added) and the pooled fit applied, which averages out the
        bias a single window's partial rotation coverage leaves (soft iron: up to 2 µT).
        """
        if not fitted or not np.any(b):
            self.pool = None
        elif (self.pool is not None
              and np.linalg.norm(b - np.array(self.offset) * 1e6) < self.AGREE_MAX):
            self.pool[0] += self.S
            self.pool[1] += self.Sy
            try:
                b = np.linalg.solve(self.pool[0], self.pool[1])[:3]
            except np.linalg.LinAlgError:
                self.pool = None
        else:
            self.pool = [self.S.copy(), self.Sy.copy()]
        self.offset = (float(b[0]) * 1e-6, float(b[1]) * 1e-6, float(b[2]) * 1e-6)
