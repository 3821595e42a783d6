r"""The magnetometer's online soft iron: :class:`BodyEllipsoidTest`.

Beside :class:`.iron.BodyIronTest` (the sphere, for a magnet attached to the sensor), an
ellipsoid for iron that the field magnetises; applied only where the data evidence it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .rotation import up_body

Array = NDArray[np.float64]


def quadric_design(u: Array) -> Array:
    """Return the rows ``x², y², z², 2xy, 2xz, 2yz, 2x, 2y, 2z`` of the algebraic quadric of ``u``.

    ``v`` solving ``D v ≈ 1`` is the quadric ``uᵀ M u + 2 v[6:9]·u = 1``, ``M`` = ``sym3(v)``.
    """
    x, y, z = u.T
    return np.column_stack((x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z,
                            2 * x, 2 * y, 2 * z))


def sym3(p: Array) -> Array:
    """Return the symmetric 3×3 matrix of ``p = (m00, m11, m22, m01, m02, m12, ...)``."""
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def _sphere_lsq(m: Array) -> Array:
    """Return ``(b, r² - |b|²)`` of the linear sphere fit ``2 m·b + c = |m|²`` of ``m``."""
    return np.linalg.lstsq(np.column_stack((2 * m, np.ones(len(m)))),
                           np.einsum('ij,ij->i', m, m), rcond=None)[0]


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
      field changed in the world fits some quadric too, but not this (the tilt, though, is
      the filter's, which a distortion fused before the correction can have pulled);
    * it explains them better than the sphere (:class:`BodyIronTest`'s hypothesis, fitted to
      the same samples): the sum of the squared residual and vertical RMS is at most
      :data:`BETTER` of the sphere's, and the sphere's above :data:`SPHERE_MIN`. The residual
      alone does not tell them apart: over a partial view of a ±5 % soft iron, the sphere's
      residual was 0.4-0.9 µT against the ellipsoid's 0.3 µT, while its offset was 3.7 µT off
      and the heading 5-10° (the vertical: 0.6-1.1 µT against 0.3 µT);
    * it predicts: the candidate of the previous fit explains the samples that came after it,
      with the same residual and vertical bounds (a fit to a partial view of the ellipsoid does
      not extrapolate).

    Each fit is refitted once without the samples it leaves beyond 3 robust standard
    deviations (a spike, a passing magnet). The correction is dropped when the raw field, or
    the raw field less a sphere's offset (a magnet left behind), explains the last
    :data:`MIN_SPAN` by :data:`BETTER` better than it; a field disturbed in the world makes
    both worse alike, so the correction stays there.

    ``A`` is scaled to ``det A = 1`` (the shape; the norm stays the sensor's). :attr:`relearn`
    is then the heading variance (rad²) the new correction can cause, for the front end to
    re-learn the reference and widen the heading (also with a reference given by parameters:
    its norm and dip stay, the sphere test's reference samples are learnt then). Field in µT
    internally.
    """

    SPAN = 60.0              # s, the samples fitted
    MIN_SPAN = 15.0          # s, the least span of samples to fit
    RESIDUAL_MAX = 1.5       # µT, geometric RMS residual of the ellipsoid (as the sphere's)
    SPHERE_MIN = 0.5         # µT, the sphere's residual and vertical (root sum of squares)
    BETTER = 0.25            # ... and the ellipsoid's at most this share of it (squares)
    VERTICAL_MAX = 2.0       # µT, RMS of the corrected field's vertical component about its mean
    AXIS_RATIO_MAX = 1.5     # largest ratio of the ellipsoid's axes
    AGREE_MAX = 2.0          # µT, a change of the corrected reference field that is none
    WINDOW = 5.0             # s, between fits
    # Per sample, the pull of the quadric's shape towards the sphere: without it the first
    # usable fits come after ~25 s of motion, with it from ~10 s. On the uncalibrated class of
    # bench/robustness.py (3 seeds × 60 s, 9D): 0 gives 20.84°, 1e-3 19.33°, 1e-2 21.04°.
    # BETTER 0.5 instead of 0.25 gave 19.22° there, but applied a correction in 2 of 32 runs
    # (180 s) of the world-disturbed classes, and in 3 of 24 (90 s) in review19's sweep, one
    # of them turning the heading by 20° for good. WINDOW 2.5 s and MIN_SPAN 10 s (with
    # BETTER 0.5): 16.46°, but corrections applied in 6 of those 24.
    REG = 1e-3

    def __init__(self) -> None:
        self.n_max = int(self.SPAN * 10) + 1
        self.buf = np.zeros((self.n_max, 8))     # t, m (µT), q_wb
        self.n = 0                               # samples held (ring: newest at n % n_max)
        self.t_next = -math.inf
        self.t_fit = math.nan
        self.candidate: tuple[Array, Array] | None = None   # (b, A) of the previous fit
        self.t_candidate = -math.inf
        self.cal: tuple[Array, Array] | None = None         # (b µT, A) applied
        self.cal_rows: tuple[tuple[float, ...], tuple[float, ...]] | None = None   # T, hot path
        self.relearn = 0.0
        self.ref_sum = [0.0, 0.0, 0.0, 0.0]
        self.cal_ref: tuple[Array, Array] | None = None     # cal when the reference was learnt
        self.accepted = self.rejected = self.dropped = 0

    def note_reference(self, m: tuple[float, float, float]) -> None:
        """Add a sample (T, body, before any online correction) of the reference learning."""
        self.relearn = 0.0
        self.cal_ref = self.cal
        s = self.ref_sum
        s[0] += m[0] * 1e6
        s[1] += m[1] * 1e6
        s[2] += m[2] * 1e6
        s[3] += 1.0

    def update(self, t: float, m: tuple[float, float, float], q: tuple[float, ...] | list[float]
               ) -> bool:
        """Feed one sample (T, body, before any online correction) at ``t``.

        ``q`` is the filter's attitude ``q_wb`` then. Returns whether the correction
        (:attr:`cal`) changed.
        """
        if t < self.t_next:
            return False
        self.t_next = t + 0.1
        k = self.n % self.n_max
        self.buf[k] = (t, m[0] * 1e6, m[1] * 1e6, m[2] * 1e6, q[0], q[1], q[2], q[3])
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
            th = _sphere_lsq(y)
            cs = th[:3]
            r2 = th[3] + cs @ cs
            if not r2 > 0:
                return None
            D = quadric_design(y - cs)
            lam = BodyEllipsoidTest.REG * len(y)
            W = np.diag([lam] * 6 + [0.0] * 3)
            v0 = np.array([1 / r2] * 3 + [0.0] * 6)
            v = np.linalg.solve(D.T @ D + W, D.T @ np.ones(len(y)) + W @ v0)
            M = sym3(v)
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
        """Return the RMS about the mean of the corrected field's norm and vertical part (µT).

        ``s`` are buffer rows corrected by ``cal``; each sample's vertical is taken with the
        filter's tilt then.
        """
        b, A = cal
        c = (s[:, 1:4] - b) @ A.T
        ux, uy, uz = up_body(s[:, 4:8].T)
        return (float(np.std(np.linalg.norm(c, axis=1))),
                float(np.std(ux * c[:, 0] + uy * c[:, 1] + uz * c[:, 2])))

    def supports(self, offset: tuple[float, float, float]) -> bool:
        """Whether an offset (T) on the corrected field explains the last 10 s clearly better.

        :class:`BodyIronTest` goes on fitting spheres to the corrected field (a magnet added
        later); over a partial view its 10 s fits can find an offset the field does not have
        (3.1 µT once on a tumbling minute, the heading then 6.8° off). Its offset is taken
        only if, added to the correction, it leaves at most :data:`BETTER` of the squared
        residual and vertical RMS of the correction alone.
        """
        if self.cal is None or self.n == 0:
            return True
        s = self._samples(float(self.buf[(self.n - 1) % self.n_max, 0]) - 10.0)
        if len(s) < 20:
            return True
        b, A = self.cal
        alt = (b + np.linalg.solve(A, np.array(offset) * 1e6), A)
        r0, v0 = self._explains(self.cal, s)
        r1, v1 = self._explains(alt, s)
        return r1 ** 2 + v1 ** 2 <= self.BETTER * (r0 ** 2 + v0 ** 2)

    @staticmethod
    def _sphere(m: Array) -> tuple[Array, Array]:
        """Return the sphere fit of ``m`` (µT) as a correction ``(centre, I)``."""
        return _sphere_lsq(m)[:3], np.eye(3)

    def _decide(self, t: float, m_ref: Array | None) -> bool:
        """Fit the samples; apply the fit if every test holds (returns whether it did)."""
        s = self._samples(t - self.SPAN)
        if len(s) < 20 or t - float(s[:, 0].min()) < self.MIN_SPAN:
            return False
        if self.cal is not None:
            # The distortion gone (the soft iron, or all iron, removed): the raw field, or the
            # raw field less a sphere's offset (BodyIronTest's hypothesis), explains the samples
            # of the last MIN_SPAN clearly better than the correction (over one WINDOW, a raw
            # patch of the ellipsoid did, once on each seed of the uncalibrated class). Not
            # bounded by RESIDUAL_MAX and VERTICAL_MAX as well: a correct correction in a field
            # disturbed in the world was never dropped without them (48 runs), and with them an
            # iron removed in a field disturbed by 3-5 µT kept its wrong correction for good.
            new = s[s[:, 0] > t - self.MIN_SPAN]
            if len(new) >= 20:
                b0, A0 = self.cal
                cr, cv = self._explains(self.cal, new)
                cur = cr ** 2 + cv ** 2
                # The correction with its offset refitted (a magnet added to the soft iron:
                # the sphere test's case on the corrected field, not a reason to drop; review19b
                # saw the heading 100-120° off for 10 s when it was one).
                oc = self._sphere((new[:, 1:4] - b0) @ A0.T)[0]
                kr, kv = self._explains((b0 + np.linalg.solve(A0, oc), A0), new)
                for alt, base in (((np.zeros(3), np.eye(3)), cur),
                                  (self._sphere(new[:, 1:4]), min(cur, kr ** 2 + kv ** 2))):
                    ar, av = self._explains(alt, new)
                    if ar ** 2 + av ** 2 < self.BETTER * base:
                        self.dropped += 1
                        self._apply(None, m_ref)
                        return True
        fit = self._fit(s[:, 1:4])
        if fit is not None:
            # Refitted without the samples the fit leaves far off (a transient spike): beyond
            # 3 robust standard deviations of its residual and 5 µT. With 1 µT, trimming a
            # field disturbed in the world made it look like an ellipsoid (1 of 72 runs,
            # review19b); spikes are tens of µT.
            n = np.linalg.norm((s[:, 1:4] - fit[0]) @ fit[1].T, axis=1)
            e = np.abs(n - np.median(n))
            keep = e <= max(3.0 * 1.4826 * float(np.median(e)), 5.0)
            if 20 <= keep.sum() < len(s):
                s = s[keep]
                fit = self._fit(s[:, 1:4])
        cand, t_cand = self.candidate, self.t_candidate
        self.candidate, self.t_candidate = fit, t
        if fit is None:
            self.rejected += 1
            return False
        res, vert = self._explains(fit, s)
        res_s, vert_s = self._explains(self._sphere(s[:, 1:4]), s)      # to compare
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

        ``m_ref`` (µT) is the raw field the reference was learnt on, under the correction
        :attr:`cal_ref`. A fit that corrects it within :data:`AGREE_MAX` of that is the same
        correction refined (compared with :attr:`cal_ref`, so that refinements do not add up
        unseen); any other change, and a drop, re-learns the reference, with :attr:`relearn`
        the heading variance the change can have caused there: the change of that field's
        direction (both scaled to one norm), ×3 for the horizontal part of a field dipping ~70°.
        """
        ident = (np.zeros(3), np.eye(3))
        old_cal, new_cal = self.cal_ref or ident, fit or ident
        self.cal = fit
        self.cal_rows = None if fit is None else (tuple(fit[0] * 1e-6), tuple(fit[1].ravel()))
        if m_ref is None:
            self.relearn = 0.25
            return
        old = (m_ref - old_cal[0]) @ old_cal[1].T
        new = (m_ref - new_cal[0]) @ new_cal[1].T
        if fit is not None and float(np.linalg.norm(new - old)) < self.AGREE_MAX:
            return                               # the same correction, refined: no re-learning
        no, nn = float(np.linalg.norm(old)), float(np.linalg.norm(new))
        d = float(np.linalg.norm(new / nn - old / no)) if no > 0 and nn > 0 else 1.0
        self.relearn = max(min(9.0 * d * d, 1.0), 1e-4)
