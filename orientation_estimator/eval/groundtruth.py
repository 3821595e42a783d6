r"""Score estimates against a ground-truth orientation of any rate, world and mounting.

The ground truth (``q_gt``, GT body → GT world, ``[w, x, y, z]``) is slerped onto the
estimates' stamps; samples farther than ``max_gap`` from a ground-truth sample on either side
(dropouts) get none. The two worlds and, optionally, the two bodies are related by constant
rotations fitted to the data:

:math:`q_{gt} \approx q_{align} \otimes q_{est} \otimes q_{mount}`

with ``q_align`` a full rotation in 9D (``'rotation'``) or a rotation about the vertical only
in 6D (``'heading'``, as BROAD's 6D evaluation), or none (``'none'``: BROAD's 9D metric, where
the motion-capture heading is aligned to magnetic north). The mounting comes first, from the
relative rotations (:func:`fit_mounting`), then the world as the quaternion mean (Markley et al.
2007) of the residual rotations. Errors are
BROAD's (:mod:`.metrics`) over a mask: the movement phases of the sidecar when there is one,
otherwise every sample after the filter has aligned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .metrics import error_angles, inclination_within_2sigma, quat_mul_batch, rmse_deg

Array = NDArray[np.float64]

ALIGNMENTS = ('auto', 'rotation', 'heading', 'none')
"""World alignment: ``auto`` = ``rotation`` in 9D, ``heading`` in 6D."""

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def effective_align(align: str, use_mag: bool, sidecar: bool) -> str:
    """Return the world alignment ``align`` stands for: ``auto`` resolved, others as they are.

    ``auto`` is ``heading`` in 6D; in 9D it is ``none`` for a recording with a BROAD sidecar
    (its ground truth is ENU already: BROAD's own 9D metric) and ``rotation`` otherwise.
    ``replay`` and ``tune`` both score through this, so they agree on one bag.
    """
    if align not in ALIGNMENTS:
        raise ValueError(f'align must be one of {ALIGNMENTS}, not {align!r}')
    if align != 'auto':
        return align
    if not use_mag:
        return 'heading'
    return 'none' if sidecar else 'rotation'


@dataclass
class GroundTruth:
    """A ground-truth orientation track: header stamps (ns, increasing) and ``q_wb`` (K, 4)."""

    stamps_ns: NDArray[np.int64]
    q: Array

    def __post_init__(self) -> None:
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)
        self.q = np.asarray(self.q, dtype=float).reshape(-1, 4)
        if len(self.stamps_ns) != len(self.q):
            raise ValueError('ground truth: as many stamps as quaternions needed')
        if len(self.stamps_ns) > 1 and np.any(np.diff(self.stamps_ns) <= 0):
            order = np.argsort(self.stamps_ns, kind='stable')
            s = self.stamps_ns[order]
            keep = np.append(True, np.diff(s) > 0)
            self.stamps_ns, self.q = s[keep], self.q[order][keep]

    def __len__(self) -> int:
        return len(self.stamps_ns)


def _normalise(q: Array) -> Array:
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def slerp_onto(gt: GroundTruth, stamps_ns: NDArray[np.int64],
               max_gap_ns: int | None = None) -> Array:
    """Return the ground truth at ``stamps_ns`` by slerp, (N, 4); NaN where there is none.

    A stamp gets a value when it lies between two ground-truth samples at most ``max_gap_ns``
    apart (default: 1.5 times their median spacing) or on one exactly; at a shared stamp the
    value is the ground truth's own, bit for bit.
    """
    st = np.asarray(stamps_ns, dtype=np.int64)
    out = np.full((len(st), 4), np.nan)
    g = gt.stamps_ns
    if len(g) == 0:
        return out
    qg = gt.q
    ok_q = np.all(np.isfinite(qg), axis=1) & (np.linalg.norm(qg, axis=1) > 0.5)
    g, q_raw = g[ok_q], qg[ok_q]
    qg = _normalise(q_raw)
    if len(g) == 0:
        return out
    if max_gap_ns is None:
        max_gap_ns = int(1.5 * np.median(np.diff(g))) if len(g) > 1 else 0
    k = np.searchsorted(g, st, side='left')
    exact = (k < len(g)) & (g[np.minimum(k, len(g) - 1)] == st)
    out[exact] = q_raw[k[exact]]
    inner = ~exact & (k > 0) & (k < len(g))
    i1 = k[inner]
    i0 = i1 - 1
    span = g[i1] - g[i0]
    near = span <= max_gap_ns
    idx = np.flatnonzero(inner)[near]
    i0, i1, span = i0[near], i1[near], span[near]
    if len(idx):
        a = (st[idx] - g[i0]) / span
        q0, q1 = qg[i0], qg[i1]
        d = np.sum(q0 * q1, axis=1)
        q1 = np.where(d[:, None] < 0, -q1, q1)
        d = np.abs(d)
        th = np.arccos(np.clip(d, -1.0, 1.0))
        s = np.sin(th)
        small = s < 1e-9
        w0 = np.where(small, 1.0 - a, np.sin((1.0 - a) * th) / np.where(small, 1.0, s))
        w1 = np.where(small, a, np.sin(a * th) / np.where(small, 1.0, s))
        out[idx] = _normalise(w0[:, None] * q0 + w1[:, None] * q1)
    return out


def quaternion_mean(q: Array) -> Array:
    """Return the rotation closest to rows of ``q`` (sign-blind; Markley et al. 2007), (4,)."""
    q = np.asarray(q, dtype=float)
    if len(q) == 0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    w, v = np.linalg.eigh(q.T @ q)
    m = v[:, -1]
    return m if m[0] >= 0 else -m


def _heading_only(e: Array) -> Array:
    """Return the rotation about z that best fits the rotations ``e`` (their mean heading)."""
    ang = 2.0 * np.arctan2(e[:, 3], e[:, 0])
    psi = float(np.arctan2(np.mean(np.sin(ang)), np.mean(np.cos(ang))))
    return np.array([np.cos(psi / 2), 0.0, 0.0, np.sin(psi / 2)])


@dataclass
class Alignment:
    """The fitted constant rotations: ``q_gt ≈ world ⊗ q_est ⊗ mounting``."""

    world: Array
    mounting: Array

    def apply(self, q_est: Array) -> Array:
        """Return ``world ⊗ q_est ⊗ mounting`` row-wise."""
        n = len(q_est)
        q = quat_mul_batch(np.tile(self.world, (n, 1)), np.asarray(q_est, dtype=float))
        return quat_mul_batch(q, np.tile(self.mounting, (n, 1)))

    @staticmethod
    def angle_deg(q: Array) -> float:
        """Return the rotation angle of ``q`` in degrees."""
        return float(np.degrees(2.0 * np.arccos(np.clip(abs(q[0]), 0.0, 1.0))))


def _left(p: Array) -> Array:
    """Return the (N, 4, 4) matrices with ``L(p) q = p ⊗ q``."""
    w, x, y, z = p.T
    return np.stack((np.stack((w, -x, -y, -z), -1), np.stack((x, w, -z, y), -1),
                     np.stack((y, z, w, -x), -1), np.stack((z, -y, x, w), -1)), 1)


def _right(p: Array) -> Array:
    """Return the (N, 4, 4) matrices with ``R(p) q = q ⊗ p``."""
    w, x, y, z = p.T
    return np.stack((np.stack((w, -x, -y, -z), -1), np.stack((x, w, z, -y), -1),
                     np.stack((y, -z, w, x), -1), np.stack((z, y, -x, w), -1)), 1)


def fit_mounting(q_est: Array, q_gt: Array) -> Array:
    r"""Return the mounting ``M`` of ``q_gt ≈ A ⊗ q_est ⊗ M`` (any constant ``A``), (4,).

    Relative rotations between samples a third of the data apart, :math:`a = q_i^* q_j` and
    :math:`b = q_{gt,i}^* q_{gt,j} = M^* a M`, give :math:`(L(a) - R(b)) M = 0`; ``M`` is the
    least-squares null vector (the hand-eye problem; the body must turn about two axes).
    """
    n = len(q_est)
    if n < 3:
        return np.array([1.0, 0.0, 0.0, 0.0])
    j = (np.arange(n) + max(1, n // 3)) % n
    a = quat_mul_batch(q_est * _CONJ, q_est[j])
    b = quat_mul_batch(q_gt * _CONJ, q_gt[j])
    b = b * np.where(a[:, :1] * b[:, :1] < 0, -1.0, 1.0)      # same sign: b_w = a_w
    rows = (_left(a) - _right(b)).reshape(-1, 4)
    m = np.linalg.svd(rows, full_matrices=False)[2][-1]
    return m if m[0] >= 0 else -m


def fit_alignment(q_est: Array, q_gt: Array, world: str = 'rotation',
                  mounting: bool = False) -> Alignment:
    """Fit ``world`` ('rotation', 'heading' or 'none') and optionally a mounting rotation.

    ``q_est`` and ``q_gt`` are (N, 4) rows of the samples to fit on (finite, same stamps).
    """
    if world not in ('rotation', 'heading', 'none'):
        raise ValueError(f'world alignment must be rotation, heading or none, not {world!r}')
    one = np.array([1.0, 0.0, 0.0, 0.0])
    al = Alignment(one.copy(), one.copy())
    n = len(q_est)
    if n == 0:
        return al
    if mounting:
        al.mounting = fit_mounting(q_est, q_gt)
    if world != 'none':
        qm = quat_mul_batch(q_est, np.tile(al.mounting, (n, 1)))
        e = quat_mul_batch(q_gt, qm * _CONJ)                # q_gt ⊗ (q_est ⊗ M)*
        al.world = quaternion_mean(e) if world == 'rotation' else _heading_only(e)
    return al


@dataclass
class Aligned:
    """The estimate in the ground truth's world and body, beside the ground truth.

    ``q_est`` (N, 4) is ``world ⊗ q_est ⊗ mounting``, ``q_gt`` (N, 4) the ground truth
    slerped onto the estimates' stamps (NaN where there is none), ``mask`` (N,) the samples
    scored (and fitted on).
    """

    q_est: Array
    q_gt: Array
    mask: NDArray[np.bool_]
    alignment: Alignment


def align_to(stamps_ns: NDArray[np.int64], q_est: Array, gt: GroundTruth, mask: Array,
             use_mag: bool, align: str = 'auto', mounting: bool = False) -> Aligned:
    """Return ``q_est`` aligned to ``gt`` as :func:`score` scores it (its fit over ``mask``)."""
    align = effective_align(align, use_mag, False)
    q_est = np.asarray(q_est, dtype=float)
    q_gt = slerp_onto(gt, stamps_ns)
    m = (np.asarray(mask, dtype=bool) & np.all(np.isfinite(q_gt), axis=1)
         & np.all(np.isfinite(q_est), axis=1))
    al = fit_alignment(q_est[m], q_gt[m], align, mounting)
    return Aligned(al.apply(q_est), q_gt, m, al)


def score(stamps_ns: NDArray[np.int64], q_est: Array, gt: GroundTruth, mask: Array,
          use_mag: bool, align: str = 'auto', mounting: bool = False,
          cov_xy: Array | None = None) -> dict[str, float]:
    """Return the RMSEs (deg) of ``q_est`` against ``gt`` over ``mask``, after alignment.

    ``align='auto'`` here means ``rotation`` in 9D (no sidecar known): callers that know of a
    BROAD sidecar resolve it first with :func:`effective_align`.

    ``mask`` (N,) marks the samples to score (movement phases, filter aligned); samples
    without ground truth are left out. Keys: ``total``, ``heading``, ``inclination``,
    ``samples_scored``, ``world_alignment_deg``, ``mounting_deg`` and, with ``cov_xy``
    (N, 2, 2), ``inclination_within_2sigma``.
    """
    a = align_to(stamps_ns, q_est, gt, mask, use_mag, align, mounting)
    q_al, q_gt, m, al = a.q_est, a.q_gt, a.mask, a.alignment
    total, heading, incl = error_angles(q_al, q_gt)
    out = {'total': rmse_deg(total, m), 'heading': rmse_deg(heading, m),
           'inclination': rmse_deg(incl, m), 'samples_scored': int(np.sum(m)),
           'world_alignment_deg': Alignment.angle_deg(al.world),
           'mounting_deg': Alignment.angle_deg(al.mounting)}
    if cov_xy is not None:
        out['inclination_within_2sigma'] = inclination_within_2sigma(q_al, q_gt, cov_xy, m)
    return out
