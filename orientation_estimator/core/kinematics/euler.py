r"""Euler angles by the slides' xyz rule, ``Q = Qx(φ) Qy(θ) Qz(ψ)`` (see :mod:`..conventions`).

Angles ``(φ, θ, ψ)`` = (roll, pitch, yaw) in rad. ``Q`` is the earth-to-body matrix, so
``R_wb = Q^T = Rz(ψ) Ry(θ) Rx(φ)``. Pitch lies in [-π/2, π/2]; at θ = ±π/2 (gimbal lock) roll and
yaw are not separable and the rate kinematics are singular.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..rotation import quat_from_matrix, quat_to_matrix

Array = NDArray[np.float64]

SINGULARITY_TOLERANCE = 1e-6
"""Default ``|cos θ|`` below which :func:`euler_rates` refuses (rad-equivalent margin)."""


class EulerSingularityError(ValueError):
    """Raised when the Euler-rate kinematics are evaluated too close to θ = ±π/2."""


def euler_to_matrix(euler: ArrayLike) -> Array:
    r"""Return the slides' earth-to-body :math:`Q = Q^x_\phi Q^y_\theta Q^z_\psi`, shape (3, 3).

    Slide "Euler orientation in 3D". ``R_wb`` is its transpose.
    """
    phi, theta, psi = np.asarray(euler, dtype=float)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
        [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
    ])


def euler_from_matrix(Q: ArrayLike) -> Array:
    r"""Return ``(φ, θ, ψ)`` of the earth-to-body ``Q`` (inverse of :func:`euler_to_matrix`).

    :math:`\theta = -\arcsin Q_{13}`, :math:`\phi = \operatorname{atan2}(Q_{23}, Q_{33})`,
    :math:`\psi = \operatorname{atan2}(Q_{12}, Q_{11})`. At the singularity (``|Q_13| = 1``) roll
    is set to 0 and the whole rotation about the vertical is put into yaw.
    """
    Q = np.asarray(Q, dtype=float)
    s = max(-1.0, min(1.0, -Q[0, 2]))
    theta = math.asin(s)
    if abs(s) > 1.0 - 1e-12:
        # Gimbal lock: Q[1,0] = sf*st*cp - cf*sp, Q[1,1] = sf*st*sp + cf*cp with φ = 0.
        return np.array([0.0, theta, math.atan2(-Q[1, 0], Q[1, 1])])
    return np.array([math.atan2(Q[1, 2], Q[2, 2]), theta, math.atan2(Q[0, 1], Q[0, 0])])


def euler_to_quat(euler: ArrayLike) -> Array:
    """Return ``q_wb`` (w ≥ 0) of the Euler angles ``(φ, θ, ψ)``."""
    return quat_from_matrix(euler_to_matrix(euler).T)


def euler_from_quat(q_wb: ArrayLike) -> Array:
    """Return ``(φ, θ, ψ)`` of ``q_wb``."""
    return euler_from_matrix(quat_to_matrix(q_wb).T)


def is_near_singular(euler: ArrayLike, tol: float = SINGULARITY_TOLERANCE) -> bool:
    """Return whether ``|cos θ| < tol``, where the Euler-rate kinematics blow up."""
    return abs(math.cos(float(np.asarray(euler, dtype=float)[1]))) < tol


def euler_rate_matrix(euler: ArrayLike, tol: float = SINGULARITY_TOLERANCE) -> Array:
    r"""Return the matrix mapping body rates ``ω_b`` to ``(φ̇, θ̇, ψ̇)``, shape (3, 3).

    Slide "Euler rotation in 3D":
    :math:`\begin{bmatrix}1 & s_\phi t_\theta & c_\phi t_\theta\\ 0 & c_\phi & -s_\phi\\
    0 & s_\phi/c_\theta & c_\phi/c_\theta\end{bmatrix}`.
    Raises :class:`EulerSingularityError` when ``|cos θ| < tol`` (θ = ±π/2: the entries grow as
    1/cos θ and integration diverges); use quaternions there.
    """
    phi, theta, _ = np.asarray(euler, dtype=float)
    ct = math.cos(theta)
    if abs(ct) < tol:
        raise EulerSingularityError(
            f'Euler-rate kinematics are singular at pitch {theta:.6f} rad (|cos θ| = {abs(ct):.2e}'
            f' < {tol:.1e}); integrate a quaternion instead')
    cf, sf, tt = math.cos(phi), math.sin(phi), math.tan(theta)
    return np.array([
        [1.0, sf * tt, cf * tt],
        [0.0, cf, -sf],
        [0.0, sf / ct, cf / ct],
    ])


def euler_rates(euler: ArrayLike, omega_b: ArrayLike,
                tol: float = SINGULARITY_TOLERANCE) -> Array:
    """Return ``(φ̇, θ̇, ψ̇)`` (rad/s) for the body rate ``omega_b`` (rad/s).

    See :func:`euler_rate_matrix`.
    """
    return euler_rate_matrix(euler, tol) @ np.asarray(omega_b, dtype=float)


def body_rates_from_euler_rates(euler: ArrayLike, euler_dot: ArrayLike) -> Array:
    r"""Return ``ω_b`` from Euler rates (defined at the singularity too).

    Slide "Euler rotation in 3D":
    :math:`\omega = (\dot\phi, 0, 0)^T + Q^x_\phi (0, \dot\theta, 0)^T
    + Q^x_\phi Q^y_\theta (0, 0, \dot\psi)^T`.
    """
    phi, theta, _ = np.asarray(euler, dtype=float)
    fd, td, pd = np.asarray(euler_dot, dtype=float)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    qx = np.array([[1.0, 0.0, 0.0], [0.0, cf, sf], [0.0, -sf, cf]])
    qy = np.array([[ct, 0.0, -st], [0.0, 1.0, 0.0], [st, 0.0, ct]])
    return np.array([fd, 0.0, 0.0]) + qx @ np.array([0.0, td, 0.0]) + qx @ qy @ np.array(
        [0.0, 0.0, pd])
