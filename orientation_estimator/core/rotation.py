r"""The one quaternion module: Hamilton, scalar-first ``[w, x, y, z]`` (see :mod:`.conventions`).

Three forms of the same algebra: the reference functions on numpy arrays of shape (4,) and (3,)
(``quat_*``), the scalar forms on Python floats that the filters' hot paths call (:func:`inject`,
:func:`zoh_step`, :func:`rotation_rows`, :func:`up_body`, :func:`mul`), and row-wise forms on
(N, 4) arrays (``*_batch``). Where a hot path writes a formula out inline instead,
``test_rotation.py`` holds that copy against this module.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

_SMALL_ANGLE = 1e-8


def quat_mul(p: ArrayLike, q: ArrayLike) -> Array:
    r"""Return the Hamilton product ``p ⊗ q``, shape (4,).

    :math:`p \otimes q = (p_0 q_0 - p_v \cdot q_v,\; p_0 q_v + q_0 p_v + p_v \times q_v)`.
    """
    p0, p1, p2, p3 = np.asarray(p, dtype=float)
    q0, q1, q2, q3 = np.asarray(q, dtype=float)
    return np.array([
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    ])


def quat_conj(q: ArrayLike) -> Array:
    """Return the conjugate ``[w, -x, -y, -z]``; for a unit quaternion, its inverse."""
    q = np.asarray(q, dtype=float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: ArrayLike) -> Array:
    """Project ``q`` onto the unit sphere (the slides' "projection" norm handling).

    Raises ``ValueError`` for a zero or non-finite quaternion.
    """
    q = np.asarray(q, dtype=float)
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f'cannot normalise quaternion {q!r}')
    return q / n


def quat_canonical(q: ArrayLike) -> Array:
    """Return ``q`` or ``-q`` (the same rotation) with a non-negative scalar part."""
    q = np.asarray(q, dtype=float)
    return -q if q[0] < 0 else q.copy()


def quat_exp(v: ArrayLike) -> Array:
    r"""Return the exponential of the pure quaternion ``[0, v]``, shape (4,).

    :math:`\exp([0, v]) = [\cos\|v\|, \sin(\|v\|)\, v / \|v\|]`; note the rotation by the
    rotation vector ``r`` is ``quat_exp(r / 2)``.
    """
    v = np.asarray(v, dtype=float)
    a = float(np.linalg.norm(v))
    # sin(a)/a to 1e-17 relative for a < 1e-8 (Taylor: 1 - a²/6).
    s = 1.0 - a * a / 6.0 if a < _SMALL_ANGLE else math.sin(a) / a
    return np.concatenate(([math.cos(a)], s * v))


def quat_log(q: ArrayLike) -> Array:
    r"""Return ``v`` with ``quat_exp(v) == q`` for a unit quaternion, shape (3,).

    :math:`\log q = \operatorname{atan2}(\|q_v\|, q_0)\, q_v / \|q_v\|`; the result has
    norm at most π (``q`` and ``-q`` give different logs).
    """
    q = np.asarray(q, dtype=float)
    nv = float(np.linalg.norm(q[1:]))
    a = math.atan2(nv, q[0])
    if nv < _SMALL_ANGLE:
        return q[1:] / q[0]
    return a * q[1:] / nv


def quat_from_rotvec(r: ArrayLike) -> Array:
    """Return the unit quaternion of the rotation vector ``r`` (axis × angle, rad)."""
    return quat_exp(0.5 * np.asarray(r, dtype=float))


def quat_to_rotvec(q: ArrayLike) -> Array:
    """Return the rotation vector (rad) of ``q``, angle in [0, π] (sign of ``q`` ignored)."""
    return 2.0 * quat_log(quat_canonical(q))


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> Array:
    r"""Return :math:`q = [\cos(\alpha/2), \sin(\alpha/2)\,\hat v]` (slide "Unit quaternions").

    ``axis`` need not be normalised; it must be non-zero. ``angle`` in rad.
    """
    axis = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(axis))
    if n < 1e-12:
        raise ValueError('rotation axis must be non-zero')
    return np.concatenate(([math.cos(0.5 * angle)], math.sin(0.5 * angle) * axis / n))


def quat_to_axis_angle(q: ArrayLike) -> tuple[Array, float]:
    """Return ``(unit axis, angle in [0, π])`` of ``q``; the axis is x for the identity."""
    r = quat_to_rotvec(q)
    angle = float(np.linalg.norm(r))
    if angle < _SMALL_ANGLE:
        return np.array([1.0, 0.0, 0.0]), angle
    return r / angle, angle


def quat_to_matrix(q: ArrayLike) -> Array:
    r"""Return the slides' ``Q(q)``, which is ``R_wb`` for ``q = q_wb``; shape (3, 3).

    Slide "Quaternion orientation in 3D", first (homogeneous) form, e.g.
    :math:`Q_{11} = q_0^2 + q_1^2 - q_2^2 - q_3^2`; equal to the second form for unit ``q`` and to
    ``v ↦ q ⊗ v ⊗ q*`` for any ``q``, which is what the Jacobians in :mod:`.kinematics.motion`
    differentiate.
    """
    q0, q1, q2, q3 = np.asarray(q, dtype=float)
    return np.array([
        [q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q0 * q2 + q1 * q3)],
        [2 * (q0 * q3 + q1 * q2), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)],
        [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3],
    ])


def quat_from_matrix(R: ArrayLike) -> Array:
    """Return the unit quaternion (w ≥ 0) of a rotation matrix, shape (4,) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = (tr, R[0, 0], R[1, 1], R[2, 2])
    i = int(np.argmax(cands))
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif i == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif i == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    return quat_canonical(quat_normalize(q))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    r"""Rotate ``v`` (3,) by ``q``: :math:`q \otimes [0, v] \otimes q^*`, i.e. ``R_wb @ v_b``."""
    qv = quat_mul(quat_mul(q, np.concatenate(([0.0], np.asarray(v, dtype=float)))), quat_conj(q))
    return qv[1:]


def skew(v: ArrayLike) -> Array:
    """Return the cross-product matrix of ``v``, shape (3, 3); ``a × b`` is its product with b."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def omega_matrix(omega: ArrayLike) -> Array:
    r"""Return the slides' ``S(ω)`` (4, 4), with :math:`S(\omega) q = q \otimes [0, \omega]`.

    Slide "Quaternion rotation in 3D"; ``omega`` in rad/s, body frame.
    """
    wx, wy, wz = np.asarray(omega, dtype=float)
    return np.array([
        [0.0, -wx, -wy, -wz],
        [wx, 0.0, wz, -wy],
        [wy, -wz, 0.0, wx],
        [wz, wy, -wx, 0.0],
    ])


def xi_matrix(q: ArrayLike) -> Array:
    r"""Return the slides' ``S̄(q)`` (4, 3), with :math:`\bar S(q)\,\omega = S(\omega)\, q`.

    Slide "Quaternion rotation in 3D".
    """
    q0, q1, q2, q3 = np.asarray(q, dtype=float)
    return np.array([
        [-q1, -q2, -q3],
        [q0, -q3, q2],
        [q3, q0, -q1],
        [-q2, q1, q0],
    ])


def quat_derivative(q: ArrayLike, omega: ArrayLike) -> Array:
    r"""Return :math:`\dot q = \tfrac12 S(\omega) q` (1/s), ``omega`` the body rate in rad/s."""
    return 0.5 * omega_matrix(omega) @ np.asarray(q, dtype=float)


def quat_zoh_step(q: ArrayLike, omega: ArrayLike, dt: float) -> Array:
    r"""Advance ``q`` by the closed-form ZOH step for a constant body rate ``omega`` over ``dt``.

    :math:`q(t+T) = (\cos(\tfrac T2\|\omega\|) I_4 + \tfrac T2 \operatorname{sinc}(\tfrac T2
    \|\omega\|) S(\omega))\, q(t)` (slide "Sampled form of quaternion dynamics"),
    equal to ``q ⊗ quat_from_rotvec(omega * dt)``. Exact; no normalisation needed.
    """
    omega = np.asarray(omega, dtype=float)
    half = 0.5 * dt * float(np.linalg.norm(omega))
    sinc = 1.0 - half * half / 6.0 if half < _SMALL_ANGLE else math.sin(half) / half
    return (math.cos(half) * np.eye(4) + 0.5 * dt * sinc * omega_matrix(omega)) @ np.asarray(
        q, dtype=float)


def quat_euler_step(q: ArrayLike, omega: ArrayLike, dt: float) -> Array:
    r"""Advance ``q`` by the first-order step :math:`(I_4 + \tfrac T2 S(\omega)) q`.

    Euler forward, slide "Sampled form of quaternion dynamics". The norm grows by
    :math:`\sqrt{1 + (T\|\omega\|/2)^2}`; project or use a virtual measurement afterwards.
    """
    return (np.eye(4) + 0.5 * dt * omega_matrix(omega)) @ np.asarray(q, dtype=float)


def quat_angle_between(p: ArrayLike, q: ArrayLike) -> float:
    """Return the rotation angle (rad, in [0, π]) of ``p ⊗ q*``, independent of the signs."""
    d = abs(float(np.dot(np.asarray(p, dtype=float), np.asarray(q, dtype=float))))
    return 2.0 * math.acos(min(1.0, d))


# --- scalar forms (Python floats, for the hot paths) ------------------------------------------

def mul(p: Sequence[float], q: Sequence[float]) -> tuple[float, float, float, float]:
    """Return the Hamilton product ``p ⊗ q`` of two 4-sequences of floats."""
    p0, p1, p2, p3 = p
    q0, q1, q2, q3 = q
    return (p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3, p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1, p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0)


def inject(q0: float, q1: float, q2: float, q3: float,
           dx: float, dy: float, dz: float) -> tuple[float, float, float, float]:
    """Return ``Exp(δθ) ⊗ q`` (world-frame correction), first-order exponential, normalised."""
    hx, hy, hz = 0.5 * dx, 0.5 * dy, 0.5 * dz
    r0 = q0 - hx * q1 - hy * q2 - hz * q3
    r1 = q1 + hx * q0 + hy * q3 - hz * q2
    r2 = q2 - hx * q3 + hy * q0 + hz * q1
    r3 = q3 + hx * q2 - hy * q1 + hz * q0
    n = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    return r0 * n, r1 * n, r2 * n, r3 * n


def zoh_step(q: Sequence[float], wx: float, wy: float, wz: float,
             dt: float) -> tuple[float, float, float, float]:
    r"""Return the closed-form ZOH step :math:`q \otimes \mathrm{Exp}(\omega\,dt)` (normalised).

    Slide "Sampled form of quaternion dynamics"; ``ω`` (rad/s, body) held over ``dt`` (s). The
    default model's hot path inlines the same step (held against this by the tests).
    """
    q0, q1, q2, q3 = q
    nw = math.sqrt(wx * wx + wy * wy + wz * wz)
    half = 0.5 * dt * nw
    if half > 1e-8:
        c = math.cos(half)
        k = math.sin(half) / nw
    else:
        c = 1.0 - 0.5 * half * half
        k = 0.5 * dt
    rx, ry, rz = k * wx, k * wy, k * wz
    r0 = q0 * c - q1 * rx - q2 * ry - q3 * rz
    r1 = q0 * rx + q1 * c + q2 * rz - q3 * ry
    r2 = q0 * ry - q1 * rz + q2 * c + q3 * rx
    r3 = q0 * rz + q1 * ry - q2 * rx + q3 * c
    n = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    return r0 * n, r1 * n, r2 * n, r3 * n


def rotation_rows(q0: float, q1: float, q2: float, q3: float) -> tuple[float, ...]:
    """Return ``R_wb`` of a unit quaternion, row-major (9 floats)."""
    return (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3),
            2 * (q1 * q3 + q0 * q2), 2 * (q1 * q2 + q0 * q3),
            q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1),
            2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


def up_body(q: Sequence[float]) -> tuple[float, float, float]:
    """Return the world vertical in the body frame, the last row of ``R_wb(q)``.

    Elementwise, so ``q`` may also be four arrays (one sample per element).
    """
    q0, q1, q2, q3 = q
    return (2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


def from_up(ax: float, ay: float, az: float) -> list[float]:
    """Return the shortest rotation (unit ``q_wb``) taking the body vector ``a`` onto world +z."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    ux, uy, uz = ax / n, ay / n, az / n
    # q = [1 + uz, uy, -ux, 0], normalised; a turn about x when a points down.
    if uz > -0.999999:
        q = [1.0 + uz, uy, -ux, 0.0]
    else:
        q = [0.0, 1.0, 0.0, 0.0]
    qn = math.sqrt(sum(x * x for x in q))
    return [x / qn for x in q]


# --- row-wise forms on (N, 4) arrays ----------------------------------------------------------

def quat_mul_batch(p: Array, q: Array) -> Array:
    """Return the row-wise Hamilton product of two (N, 4) arrays."""
    p0, p1, p2, p3 = p.T
    q0, q1, q2, q3 = q.T
    return np.stack((p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
                     p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
                     p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
                     p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0), axis=1)


def quat_conj_batch(q: Array) -> Array:
    """Return the row-wise conjugates of an (N, 4) array."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_from_rotvec_batch(v: Array) -> Array:
    """Return the unit quaternions of rotation vectors ``v`` (..., 3) (``quat_from_rotvec``)."""
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    small = a < 1e-12
    s = np.where(small, 0.5, np.sin(0.5 * a) / np.where(small, 1.0, a))
    return np.concatenate([np.cos(0.5 * a), v * s], axis=-1)


def quat_to_rotvec_batch(q: Array) -> Array:
    """Return the rotation vectors of unit quaternions ``q`` (N, 4), angle in [0, π]."""
    q = q * np.where(q[:, :1] < 0.0, -1.0, 1.0)
    nv = np.linalg.norm(q[:, 1:], axis=1, keepdims=True)
    small = nv < 1e-12
    ang = 2.0 * np.arctan2(nv, q[:, :1])
    return np.where(small, 2.0 * q[:, 1:], q[:, 1:] * ang / np.where(small, 1.0, nv))
