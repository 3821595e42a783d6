r"""The magnetometer's online iron corrections, applied only where the data evidence them.

* :class:`BodyIronTest`: windowed sphere fits, an offset applied only when a body-fixed field
  change is evidenced (a magnet attached to the sensor: the filter's online hard iron).
* :func:`apply_calibration` (an offset and a matrix, on the hot path) and :func:`up_body`.
* :class:`BodyEllipsoidTest`: ellipsoid fits of the last minute of the field, a soft- and
  hard-iron correction applied only when a body-fixed ellipsoid is evidenced (an uncalibrated
  magnetometer: the filter's online soft iron).

:func:`.calibration.fit_ellipsoid` is the offline fit (``calibrate``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def apply_calibration(cal: tuple[tuple[float, ...], tuple[float, ...]], x: float, y: float,
                      z: float) -> tuple[float, float, float]:
    """Return ``M @ (v - offset)`` for ``cal = (offset, M row-major)``."""
    (o0, o1, o2), m = cal
    x, y, z = x - o0, y - o1, z - o2
    return (m[0] * x + m[1] * y + m[2] * z, m[3] * x + m[4] * y + m[5] * z,
            m[6] * x + m[7] * y + m[8] * z)


def up_body(q: tuple[float, ...] | list[float]) -> tuple[float, float, float]:
    """Return the world vertical in the body frame, the last row of ``R_wb(q)``."""
    q0, q1, q2, q3 = q
    return (2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


class BodyEllipsoidTest:
    r"""Online soft and hard iron, applied only where a body-fixed ellipsoid is evidenced.

    Iron fixed to the sensor that a field magnetises (a steel housing, a motor's stator) scales
    and skews the field as well as offsetting it: the samples lie on an ellipsoid
    :math:`\|A (m - b)\| = r`, not on a sphere (the slides' ellipse fitting; ``calibrate`` does it
    offline with :func:`fit_ellipsoid`). :class:`BodyIronTest`'s spheres do not explain such a
    field, and fitted on the part of it a window covers they find offsets that differ from
    window to window (on the uncalibrated class of ``bench/robustness.py``, 18 µT apart), each
    of which re-learns the reference and turns the heading.

    The samples of the last :data:`SPAN` seconds (10 per second) are fitted every
    :data:`WINDOW` seconds by an algebraic quadric (linear least squares, pulled towards the
    sphere by :data:`REG`); the fit is applied when every test holds:

    * an ellipsoid, near a sphere: positive definite, axes within :data:`AXIS_RATIO_MAX` of each
      other (soft iron changes the field by tens of per cent at most);
    * it explains the samples: geometric RMS residual below :data:`RESIDUAL_MAX`;
    * the attitude agrees: corrected, the field's vertical component ``u·A(m - b)`` (``u`` the
      body-frame up from the filter's tilt) is constant within :data:`VERTICAL_MAX` RMS. A
      field changed in the world fits some quadric too, but not this;
    * it explains them better than the sphere (:class:`BodyIronTest`'s hypothesis, fitted to
      the same samples): the sum of the squared residual and vertical RMS is at most
      :data:`BETTER` of the sphere's, and the sphere's above :data:`SPHERE_MIN`. The residual
      alone does not tell them apart: over a partial view of a ±5 % soft iron, the sphere's
      residual was 0.4-0.9 µT against the ellipsoid's 0.3 µT, while its offset was 3.7 µT off
      and the heading 5-10° (the vertical: 0.6-1.1 µT against 0.3 µT);
    * it predicts: the candidate of the previous fit explains the samples that came after it,
      with the same residual and vertical bounds (a fit to a partial view of the ellipsoid does
      not extrapolate).

    ``A`` is scaled to ``det A = 1`` (the shape; the norm stays the sensor's). :attr:`relearn`
    is then the heading variance (rad²) the new correction can cause, for the front end to
    re-learn the reference and widen the heading. Field in µT internally.
    """

    SPAN = 60.0              # s, the samples fitted
    MIN_SPAN = 15.0          # s, the least span of samples to fit
    RESIDUAL_MAX = 1.5       # µT, geometric RMS residual of the ellipsoid (as the sphere's)
    SPHERE_MIN = 0.5         # µT, the sphere's residual and vertical (root sum of squares)
    BETTER = 0.5             # ... and the ellipsoid's at most this share of it (squares)
    VERTICAL_MAX = 2.0       # µT, RMS of the corrected field's vertical component about its mean
    AXIS_RATIO_MAX = 1.5     # largest ratio of the ellipsoid's axes
    AGREE_MAX = 2.0          # µT, a change of the corrected reference field that is none
    WINDOW = 5.0             # s, between fits
    # Per sample, the pull of the quadric's shape towards the sphere. On the uncalibrated class
    # (3 seeds × 60 s) 1e-3 gives usable fits from 5 s of motion instead of 25 s (9D 20.4° ->
    # 18.8°); 1e-2 pulls so hard that the sphere's residual stays (21.8°), 1e-1 applies none.
    REG = 1e-3

    def __init__(self) -> None:
        self.n_max = int(self.SPAN * 10) + 1
        self.buf = np.zeros((self.n_max, 7))     # t, m (µT), up (body)
        self.n = 0                               # samples held (ring: newest at n % n_max)
        self.t_next = -math.inf
        self.t_fit = math.nan
        self.candidate: tuple[Array, Array] | None = None   # (b, A) of the previous fit
        self.t_candidate = -math.inf
        self.cal: tuple[Array, Array] | None = None         # (b µT, A) applied
        self.cal_rows: tuple[tuple[float, ...], tuple[float, ...]] | None = None   # T, hot path
        self.relearn = 0.0
        self.ref_sum = [0.0, 0.0, 0.0, 0.0]
        self.accepted = self.rejected = self.dropped = 0

    def note_reference(self, m: tuple[float, float, float]) -> None:
        """Add a sample (T, body, before any online correction) of the reference learning."""
        self.relearn = 0.0
        s = self.ref_sum
        s[0] += m[0] * 1e6
        s[1] += m[1] * 1e6
        s[2] += m[2] * 1e6
        s[3] += 1.0

    def update(self, t: float, m: tuple[float, float, float],
               up_b: tuple[float, float, float]) -> bool:
        """Feed one sample (T, body, before any online correction) at ``t``.

        ``up_b`` is the world vertical in the body frame at the current estimate. Returns
        whether the correction (:attr:`cal`) changed.
        """
        if t < self.t_next:
            return False
        self.t_next = t + 0.1
        k = self.n % self.n_max
        self.buf[k] = (t, m[0] * 1e6, m[1] * 1e6, m[2] * 1e6, up_b[0], up_b[1], up_b[2])
        self.n += 1
        if math.isnan(self.t_fit):
            self.t_fit = t + self.WINDOW
        if t < self.t_fit:
            return False
        self.t_fit = t + self.WINDOW
        c = self.ref_sum
        return self._decide(t, np.array(c[:3]) / c[3] if c[3] else None)

    def _samples(self, t0: float = -math.inf) -> Array:
        b = self.buf[:min(self.n, self.n_max)]
        return b[b[:, 0] >= t0]

    @staticmethod
    def _fit(m: Array) -> tuple[Array, Array] | None:
        """Return ``(b, A)`` (``det A = 1``) of the algebraic quadric of ``m``, or None.

        Centred on the sphere fit, and pulled towards that sphere by ``REG`` (per sample) in
        its shape terms: what a partial view of the ellipsoid leaves undetermined stays
        spherical instead of being fitted to noise.
        """
        scale = float(np.median(np.linalg.norm(m, axis=1)))
        y = m / scale
        try:
            th = np.linalg.lstsq(np.column_stack((2 * y, np.ones(len(y)))),
                                 np.einsum('ij,ij->i', y, y), rcond=None)[0]
            cs = th[:3]
            r2 = th[3] + cs @ cs
            if not r2 > 0:
                return None
            u = y - cs
            x, yy, z = u.T
            D = np.column_stack((x * x, yy * yy, z * z, 2 * x * yy, 2 * x * z, 2 * yy * z,
                                 2 * x, 2 * yy, 2 * z))
            lam = BodyEllipsoidTest.REG * len(y)
            W = np.diag([lam] * 6 + [0.0] * 3)
            v0 = np.array([1 / r2] * 3 + [0.0] * 6)
            v = np.linalg.solve(D.T @ D + W, D.T @ np.ones(len(y)) + W @ v0)
            M = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
            c = cs - np.linalg.solve(M, v[6:9])
            w, V = np.linalg.eigh(M)
        except np.linalg.LinAlgError:
            return None
        if not np.all(w > 0) or not np.all(np.isfinite(c)):
            return None
        a = np.sqrt(w)
        if a.max() / a.min() > BodyEllipsoidTest.AXIS_RATIO_MAX:
            return None
        A = V @ np.diag(a / np.cbrt(a.prod())) @ V.T
        return c * scale, A

    def _explains(self, cal: tuple[Array, Array], s: Array) -> tuple[float, float]:
        """Return the RMS residual of the norm and of the vertical, ``s`` corrected by ``cal``."""
        b, A = cal
        c = (s[:, 1:4] - b) @ A.T
        n = np.linalg.norm(c, axis=1)
        v = np.einsum('ij,ij->i', c, s[:, 4:7])
        return float(np.std(n)), float(np.std(v))

    def _decide(self, t: float, m_ref: Array | None) -> bool:
        """Fit the samples; apply the fit if every test holds (returns whether it did)."""
        s = self._samples(t - self.SPAN)
        if len(s) < 20 or t - float(s[:, 0].min()) < self.MIN_SPAN:
            return False
        if self.cal is not None:
            # The distortion gone (the iron removed): the raw field explains the samples of
            # the last MIN_SPAN better than the correction (over one WINDOW, a raw patch of
            # the ellipsoid did, once on each seed of the uncalibrated class). Not if neither
            # does (a field disturbed in the world for a while): the correction stays.
            new = s[s[:, 0] > t - self.MIN_SPAN]
            if len(new) >= 20:
                cr, cv = self._explains(self.cal, new)
                rr, rv = self._explains((np.zeros(3), np.eye(3)), new)
                if rr ** 2 + rv ** 2 < self.BETTER * (cr ** 2 + cv ** 2):
                    self.dropped += 1
                    self._apply(None, m_ref)
                    return True
        fit = self._fit(s[:, 1:4])
        cand, t_cand = self.candidate, self.t_candidate
        self.candidate, self.t_candidate = fit, t
        if fit is None:
            self.rejected += 1
            return False
        res, vert = self._explains(fit, s)
        # The sphere's (linear least squares, |m - b|² = r²), to compare.
        mm = s[:, 1:4]
        th = np.linalg.lstsq(np.column_stack((2 * mm, np.ones(len(mm)))),
                             np.einsum('ij,ij->i', mm, mm), rcond=None)[0]
        res_s, vert_s = self._explains((th[:3], np.eye(3)), s)
        sphere = res_s ** 2 + vert_s ** 2
        ok = (res <= self.RESIDUAL_MAX and vert <= self.VERTICAL_MAX
              and sphere > max(self.SPHERE_MIN ** 2, (res ** 2 + vert ** 2) / self.BETTER))
        if ok and cand is not None:
            new = s[s[:, 0] > t_cand]
            if len(new) >= 20:
                res_n, vert_n = self._explains(cand, new)
                ok = res_n <= self.RESIDUAL_MAX and vert_n <= self.VERTICAL_MAX
            else:
                ok = False
        else:
            ok = False
        if not ok:
            self.rejected += 1
            return False
        self.accepted += 1
        self._apply(fit, m_ref)
        return True

    def _apply(self, fit: tuple[Array, Array] | None, m_ref: Array | None) -> None:
        """Apply ``fit`` (None: none); re-learn the reference unless it corrects ``m_ref`` alike.

        ``m_ref`` (µT) is the raw field the reference was learnt on; :attr:`relearn` is set to
        the heading variance the change can have caused there: the change of that field's
        direction (both scaled to one norm), ×3 for the horizontal part of a field dipping ~70°.
        """
        ident = (np.zeros(3), np.eye(3))
        old_cal, new_cal = self.cal or ident, fit or ident
        self.cal = fit
        self.cal_rows = None if fit is None else (tuple(fit[0] * 1e-6), tuple(fit[1].ravel()))
        if m_ref is None:
            self.relearn = 0.25
            return
        old = (m_ref - old_cal[0]) @ old_cal[1].T
        new = (m_ref - new_cal[0]) @ new_cal[1].T
        if float(np.linalg.norm(new - old)) < self.AGREE_MAX:
            return                               # the same correction, refined: no re-learning
        no, nn = float(np.linalg.norm(old)), float(np.linalg.norm(new))
        d = float(np.linalg.norm(new / nn - old / no)) if no > 0 and nn > 0 else 1.0
        self.relearn = max(min(9.0 * d * d, 1.0), 1e-4)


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
