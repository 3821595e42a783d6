r"""Motion and sensor models of the seed slides, with their Jacobians (see :mod:`..conventions`).

* the double-integrated quaternion ``(q, ω)`` (slide "Double integrated quaternion");
* the 22-state rigid body ``(p, v, a, q, ω, b_acc, b_gyro)`` (slide "Rigid body kinematics"),
  index slices in :mod:`..conventions`;
* accelerometer, magnetometer and gyroscope models (slide "Sensor model for kinematic model").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import conventions as cv
from ..rotation import omega_matrix, quat_to_matrix, quat_zoh_step, skew, xi_matrix

Array = NDArray[np.float64]


# --- double-integrated quaternion -------------------------------------------------------------

def double_integrated_quaternion_dynamics(x: ArrayLike, w: ArrayLike | None = None) -> Array:
    r"""Return :math:`\dot x` of ``x = [q, ω]`` (7).

    :math:`\dot q = \tfrac12 S(\omega) q,\ \dot\omega = w` (slide "Double integrated quaternion").
    """
    x = np.asarray(x, dtype=float)
    q, omega = x[:4], x[4:]
    wdot = np.zeros(3) if w is None else np.asarray(w, dtype=float)
    return np.concatenate((0.5 * omega_matrix(omega) @ q, wdot))


def double_integrated_quaternion_discrete(x: ArrayLike, T: float) -> tuple[Array, Array]:
    r"""Return ``(F, G)`` of the slides' discretised double-integrated quaternion at ``x``.

    :math:`F = \begin{bmatrix} I_4 + \tfrac T2 S(\omega) & \tfrac T2 \bar S(q)\\
    0 & I_3\end{bmatrix}`,
    :math:`G = \begin{bmatrix}\tfrac{T^2}4 \bar S(q)\\ T I_3\end{bmatrix}` (see :mod:`.conventions`
    for ``G``). ``F`` is the Jacobian of the one-step map (chain rule), used for covariances; the
    state itself is advanced with :func:`double_integrated_quaternion_step`, because
    ``F @ x`` would count the rotation twice.
    """
    x = np.asarray(x, dtype=float)
    q, omega = x[:4], x[4:]
    F = np.eye(7)
    F[:4, :4] += 0.5 * T * omega_matrix(omega)
    F[:4, 4:] = 0.5 * T * xi_matrix(q)
    G = np.vstack((0.25 * T * T * xi_matrix(q), T * np.eye(3)))
    return F, G


def double_integrated_quaternion_step(x: ArrayLike, T: float) -> Array:
    """Advance ``x = [q, ω]`` over ``T`` with ω held (closed-form ZOH for ``q``)."""
    x = np.asarray(x, dtype=float)
    return np.concatenate((quat_zoh_step(x[:4], x[4:], T), x[4:]))


# --- 22-state rigid body ----------------------------------------------------------------------

def rigid_body_dynamics(x: ArrayLike) -> Array:
    r"""Return :math:`\dot x` of the noise-free 22-state model (22,).

    :math:`\dot p = v,\ \dot v = a,\ \dot a = 0,\ \dot q = \tfrac12 S(\omega) q,\ \dot\omega = 0,\
    \dot b = 0`. ``p, v, a`` in the world frame, ``ω`` the body rate.
    """
    x = np.asarray(x, dtype=float)
    xd = np.zeros(cv.RIGID_BODY_STATES)
    xd[cv.P] = x[cv.V]
    xd[cv.V] = x[cv.A]
    xd[cv.Q] = 0.5 * omega_matrix(x[cv.W]) @ x[cv.Q]
    return xd


def rigid_body_jacobian(x: ArrayLike) -> Array:
    """Return the continuous-time Jacobian ``∂ẋ/∂x`` (22, 22) of :func:`rigid_body_dynamics`."""
    x = np.asarray(x, dtype=float)
    J = np.zeros((cv.RIGID_BODY_STATES, cv.RIGID_BODY_STATES))
    J[cv.P, cv.V] = np.eye(3)
    J[cv.V, cv.A] = np.eye(3)
    J[cv.Q, cv.Q] = 0.5 * omega_matrix(x[cv.W])
    J[cv.Q, cv.W] = 0.5 * xi_matrix(x[cv.Q])
    return J


def rigid_body_noise_input() -> Array:
    r"""Return the slides' noise-input matrix (22, 12) for ``[v_a, v_ω, v_acc, v_gyro]``."""
    G = np.zeros((cv.RIGID_BODY_STATES, 12))
    G[cv.A, 0:3] = np.eye(3)
    G[cv.W, 3:6] = np.eye(3)
    G[cv.B_ACC, 6:9] = np.eye(3)
    G[cv.B_GYRO, 9:12] = np.eye(3)
    return G


def rigid_body_discrete(x: ArrayLike, T: float, q_jerk: float, q_omega_dot: float,
                        q_b_acc: float, q_b_gyro: float) -> tuple[Array, Array, Array]:
    r"""Return ``(x_next, F, Qd)`` of the 22-state model over ``T`` seconds.

    ``p, v, a`` are advanced by the exact ZOH of the triple integrator, ``q`` by the closed-form
    quaternion ZOH step with ``ω`` held; ``F`` is the Jacobian of that map with the first-order
    ``∂q/∂ω = T/2 S̄(q)`` of the slides. ``Qd`` is the closed form of the Van Loan integral for
    the noise spectral densities (per axis): ``q_jerk`` (m²/s⁵), ``q_omega_dot`` (rad²/s³),
    ``q_b_acc`` (m²/s⁵), ``q_b_gyro`` (rad²/s³).
    """
    x = np.asarray(x, dtype=float)
    I3 = np.eye(3)
    xn = x.copy()
    xn[cv.P] = x[cv.P] + T * x[cv.V] + 0.5 * T * T * x[cv.A]
    xn[cv.V] = x[cv.V] + T * x[cv.A]
    xn[cv.Q] = quat_zoh_step(x[cv.Q], x[cv.W], T)
    F = np.eye(cv.RIGID_BODY_STATES)
    F[cv.P, cv.V] = T * I3
    F[cv.P, cv.A] = 0.5 * T * T * I3
    F[cv.V, cv.A] = T * I3
    half = 0.5 * T * np.linalg.norm(x[cv.W])
    sinc = np.sinc(half / np.pi)
    F[cv.Q, cv.Q] = np.cos(half) * np.eye(4) + 0.5 * T * sinc * omega_matrix(x[cv.W])
    F[cv.Q, cv.W] = 0.5 * T * xi_matrix(x[cv.Q])
    Qd = np.zeros_like(F)
    T2, T3, T4, T5 = T ** 2, T ** 3, T ** 4, T ** 5
    lin = np.array([[T5 / 20, T4 / 8, T3 / 6], [T4 / 8, T3 / 3, T2 / 2], [T3 / 6, T2 / 2, T]])
    idx = (cv.P, cv.V, cv.A)
    for i, si in enumerate(idx):
        for j, sj in enumerate(idx):
            Qd[si, sj] = q_jerk * lin[i, j] * I3
    Xi = xi_matrix(x[cv.Q])
    Qd[cv.Q, cv.Q] = q_omega_dot * T3 / 12 * Xi @ Xi.T
    Qd[cv.Q, cv.W] = q_omega_dot * T2 / 4 * Xi
    Qd[cv.W, cv.Q] = Qd[cv.Q, cv.W].T
    Qd[cv.W, cv.W] = q_omega_dot * T * I3
    Qd[cv.B_ACC, cv.B_ACC] = q_b_acc * T * I3
    Qd[cv.B_GYRO, cv.B_GYRO] = q_b_gyro * T * I3
    return xn, F, Qd


# --- sensor models ----------------------------------------------------------------------------

def rotate_transpose_jacobian(q: ArrayLike, v: ArrayLike) -> Array:
    r"""Return :math:`\partial (Q(q)^T v) / \partial q`, shape (3, 4), for a world vector ``v``.

    With :math:`q = (w, r)`: :math:`\partial/\partial w = 2(w v - r\times v)`,
    :math:`\partial/\partial r = 2(r^T v I + r v^T - v r^T + w [v]_\times)`.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w, r = q[0], q[1:]
    J = np.empty((3, 4))
    J[:, 0] = 2.0 * (w * v - np.cross(r, v))
    J[:, 1:] = 2.0 * (np.dot(r, v) * np.eye(3) + np.outer(r, v) - np.outer(v, r) + w * skew(v))
    return J


def accelerometer_model(q_wb: ArrayLike, a_w: ArrayLike, b_acc: ArrayLike,
                        g_w: ArrayLike) -> Array:
    r"""Return the predicted specific force (m/s², body) :math:`R_{wb}^T (a_w - g_w) + b_{acc}`.

    ``g_w`` is the gravity vector, ``[0, 0, -g]`` in ENU, so a sensor at rest reads ``+g`` up.
    """
    R = quat_to_matrix(q_wb)
    return R.T @ (np.asarray(a_w, dtype=float) - np.asarray(g_w, dtype=float)) + np.asarray(
        b_acc, dtype=float)


def magnetometer_model(q_wb: ArrayLike, m_w: ArrayLike, b_mag: ArrayLike) -> Array:
    r"""Return the predicted field (T, body) :math:`R_{wb}^T m_w + b_{mag}`."""
    return quat_to_matrix(q_wb).T @ np.asarray(m_w, dtype=float) + np.asarray(b_mag, dtype=float)


def gyroscope_model(omega_b: ArrayLike, b_gyro: ArrayLike) -> Array:
    r"""Return the predicted rate (rad/s) :math:`\omega_b + b_{gyro}`."""
    return np.asarray(omega_b, dtype=float) + np.asarray(b_gyro, dtype=float)


def rigid_body_measurement(x: ArrayLike, g_w: ArrayLike, m_w: ArrayLike) -> tuple[Array, Array]:
    r"""Return ``(y, H)``: stacked ``[acc, gyro, mag]`` predictions (9,) and the Jacobian (9, 22).

    The magnetometer has no bias state in the 22-state model (its offset is calibrated
    beforehand); ``m_w`` is the world field in tesla.
    """
    x = np.asarray(x, dtype=float)
    q = x[cv.Q]
    g_w = np.asarray(g_w, dtype=float)
    y = np.concatenate((
        accelerometer_model(q, x[cv.A], x[cv.B_ACC], g_w),
        gyroscope_model(x[cv.W], x[cv.B_GYRO]),
        magnetometer_model(q, m_w, np.zeros(3)),
    ))
    R = quat_to_matrix(q)
    H = np.zeros((9, cv.RIGID_BODY_STATES))
    H[0:3, cv.A] = R.T
    H[0:3, cv.Q] = rotate_transpose_jacobian(q, x[cv.A] - g_w)
    H[0:3, cv.B_ACC] = np.eye(3)
    H[3:6, cv.W] = np.eye(3)
    H[3:6, cv.B_GYRO] = np.eye(3)
    H[6:9, cv.Q] = rotate_transpose_jacobian(q, m_w)
    return y, H
