r"""The magnetometer's online iron corrections, applied only where the data evidence them.

* :class:`BodyIronTest`: windowed sphere fits, an offset applied only when a body-fixed field
  change is evidenced (a magnet attached to the sensor: the filter's online hard iron).
* :func:`apply_calibration`: an offset and a matrix, on the hot path;
  :func:`compose_calibration`: several of them as one; :class:`CalibrationNotices`: when to
  tell the user of them.
* :class:`.soft_iron.BodyEllipsoidTest`: ellipsoid fits of the last minute of the field, a
  soft- and hard-iron correction applied only when a body-fixed ellipsoid is evidenced (an
  uncalibrated magnetometer: the filter's online soft iron).

:func:`.calibration.fit_ellipsoid` is the offline fit (``calibrate``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .params import EkfParams
from .soft_iron import BodyEllipsoidTest

Array = NDArray[np.float64]


def apply_calibration(cal: tuple[tuple[float, ...], tuple[float, ...]], x: float, y: float,
                      z: float) -> tuple[float, float, float]:
    """Return ``M @ (v - offset)`` for ``cal = (offset, M row-major)``."""
    (o0, o1, o2), m = cal
    x, y, z = x - o0, y - o1, z - o2
    return (m[0] * x + m[1] * y + m[2] * z, m[3] * x + m[4] * y + m[5] * z,
            m[6] * x + m[7] * y + m[8] * z)


def compose_calibration(cals) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """Return the one ``(offset, M row-major)`` that applies the calibrations ``cals`` in turn.

    Each is ``(b, M)`` as in :func:`apply_calibration`; ``M₂ (M₁ (m - b₁) - b₂)`` is
    ``M₂ M₁ (m - b₁ - M₁⁻¹ b₂)``.
    """
    b, M = np.zeros(3), np.eye(3)
    for bi, Mi in cals:
        b = b + np.linalg.solve(M, np.asarray(bi, dtype=float))
        M = np.reshape(np.asarray(Mi, dtype=float), (3, 3)) @ M
    return (float(b[0]), float(b[1]), float(b[2])), tuple(float(x) for x in M.ravel())


def format_calibration(cal: tuple[tuple[float, ...], tuple[float, ...]] | None) -> str:
    """Return ``cal`` (``(offset T, M row-major)``) as the parameters, a YAML mapping; '' for None.

    Every number has a point: rcl's parser refuses a list mixing 1 and 1.0, PyYAML reads 4e-06
    as text.
    """
    if cal is None:
        return ''
    return (f"{{mag_hard_iron: [{', '.join(f'{x:.4e}' for x in cal[0])}], "
            f"mag_soft_iron: [{', '.join(f'{x:.5f}' for x in cal[1])}]}}")


class CalibrationNotices:
    """When to tell the user of the online corrections: applied, changed in kind or dropped.

    Told once the new state has held for :data:`HOLD` s of data time (a sphere offset applied
    for 10 s in a disturbed field, and dropped, is no calibration to advise); refinements are
    not told (successive ellipsoid fits differ by 1-9 µT): the diagnostics follow them.
    """

    HOLD = 30.0

    def __init__(self) -> None:
        self.told: tuple[bool, bool] = (False, False)    # (applied, ellipsoid) last told
        self.seen = self.told                            # the state now, held since `since`
        self.since = 0.0                                 # s
        self.pending = False                             # seen is not told: check again

    def check(self, t: float, state: tuple[bool, bool], calibration) -> str | None:
        """Return the message to tell at ``t`` (s), or None.

        ``state`` is (an online correction applies, the ellipsoid applies); ``calibration()``
        returns the calibration in use, asked for only when told (it is composed with numpy:
        not for every sample of a hold).
        """
        if state != self.seen:                       # the hold starts at every change
            self.seen, self.since = state, t
        self.pending = state != self.told
        if not self.pending or t - self.since < self.HOLD:
            return None
        self.told, self.pending = state, False
        cal = calibration() if state[0] else None
        if cal is None:
            return 'the online magnetometer correction is no longer applied'
        return (f'the magnetometer looks uncalibrated: corrected online for {self.HOLD:.0f} s; '
                f'to correct it from the start, set {format_calibration(cal)} (these replace '
                'mag_hard_iron and mag_soft_iron, which they include; the diagnostics value '
                'mag_online_calibration follows the refinements)')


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

    def fresh(self) -> BodyIronTest:
        """Return a new test with these settings and reference samples, nothing else kept."""
        new = BodyIronTest(self.window, self.min_offset * 1e-6, self.tol)
        new.ref_sum = list(self.ref_sum)
        return new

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
        # A window that spans no rotation (at rest, or noise along one direction) leaves S all
        # but singular: its inverse is then rounding, with diagonal entries that may be
        # negative or the fit not finite. No offset is told from such a window.
        dmax = max(Si[0, 0], Si[1, 1], Si[2, 2])
        if not (r2 > 0 and ss >= 0 and dmax > 0 and math.isfinite(dmax)
                and min(Si[0, 0], Si[1, 1], Si[2, 2], Si[3, 3]) > 0):
            return None
        r = math.sqrt(r2)
        s2 = ss / (self.n - 4)
        se = math.sqrt(s2 * dmax)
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


def online_iron_tests(p: EkfParams, hard: BodyIronTest | None, ell: BodyEllipsoidTest | None,
                      ref_ok: bool) -> tuple[BodyIronTest | None, BodyEllipsoidTest | None, bool]:
    """Return the online iron tests for parameters ``p`` and whether to re-learn the reference.

    ``hard`` and ``ell`` are the tests so far (None: none), ``ref_ok`` whether the reference is
    learnt. A test switched on needs the reference samples, which only their learning gives; a
    correction no longer applied leaves a reference learnt with it; retuned, the sphere test
    keeps what it learnt.
    """
    relearn = False
    if not p.mag_soft_iron_online:
        # The sphere test's sums and reference samples are in the dropped correction's frame.
        relearn = ell is not None and ell.cal is not None
        if relearn and hard is not None:
            hard = BodyIronTest(p.mag_iron_window, p.mag_iron_min_offset, p.mag_norm_tolerance)
        ell = None
    elif ell is None:
        ell = BodyEllipsoidTest()
        relearn = ref_ok
    if not p.mag_hard_iron_online:
        relearn = relearn or (hard is not None and (any(hard.offset)
                                                    or bool(hard.ref_offset.any())))
        hard = None
    elif hard is None:
        hard = BodyIronTest(p.mag_iron_window, p.mag_iron_min_offset, p.mag_norm_tolerance)
        relearn = relearn or ref_ok
    elif (hard.window, hard.min_offset, hard.tol) != (
            p.mag_iron_window, p.mag_iron_min_offset * 1e6, p.mag_norm_tolerance):
        # Retuned: keep what was learnt (offset, reference sample, pooled windows) and start
        # the current window again with the new settings.
        hard.retune(p.mag_iron_window, p.mag_iron_min_offset, p.mag_norm_tolerance)
    return hard, ell, relearn
