r"""Discretisation of LTI models ``ẋ = A x + B u`` (slide "Summary of model discretization").

All three use one matrix exponential of an augmented matrix (``scipy.linalg.expm``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

Array = NDArray[np.float64]


def _as_2d(A: ArrayLike, B: ArrayLike) -> tuple[Array, Array]:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B[:, None]
    if A.shape[0] != A.shape[1] or B.shape[0] != A.shape[0]:
        raise ValueError(f'A must be n×n and B n×m, got {A.shape} and {B.shape}')
    return A, B


def c2d_zoh(A: ArrayLike, B: ArrayLike, T: float) -> tuple[Array, Array]:
    r"""Return ``(F, G)`` of the zero-order-hold discretisation over ``T`` seconds.

    :math:`F = e^{AT},\; G = \int_0^T e^{A\tau} d\tau\, B`, from
    :math:`\exp\begin{bmatrix}A & B\\ 0 & 0\end{bmatrix} T`.
    """
    A, B = _as_2d(A, B)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def c2d_foh(A: ArrayLike, B: ArrayLike, T: float) -> tuple[Array, Array, Array]:
    r"""Return ``(F, G0, G1)`` of the first-order-hold discretisation (input linear in time).

    :math:`x_{k+1} = F x_k + G_0 u_k + G_1 u_{k+1}`, with
    :math:`\Gamma_1 = \int_0^T e^{A\tau}d\tau B`,
    :math:`\Gamma_2 = \int_0^T e^{A\tau}(T-\tau)/T\, d\tau B`, ``G0 = Γ1 - Γ2``, ``G1 = Γ2``
    (Franklin, Powell and Workman, *Digital Control*, §6.3).
    """
    A, B = _as_2d(A, B)
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * T
    M[:n, n:n + m] = B * T
    M[n:n + m, n + m:] = np.eye(m)
    E = expm(M)
    F, gamma1, gamma2 = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    return F, gamma1 - gamma2, gamma2


def van_loan(A: ArrayLike, G: ArrayLike, Qc: ArrayLike, T: float) -> tuple[Array, Array]:
    r"""Return ``(F, Qd)``: the discrete transition and process-noise covariance.

    For ``ẋ = A x + G w`` with white ``w`` of spectral density ``Qc``:
    :math:`Q_d = \int_0^T e^{A\tau} G Q_c G^T e^{A^T\tau} d\tau` (Van Loan 1978), from
    :math:`\exp\begin{bmatrix}-A & GQ_cG^T\\ 0 & A^T\end{bmatrix}T`.
    """
    A, G = _as_2d(A, G)
    Qc = np.atleast_2d(np.asarray(Qc, dtype=float))
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = G @ Qc @ G.T
    M[n:, n:] = A.T
    E = expm(M * T)
    F = E[n:, n:].T
    Qd = F @ E[:n, n:]
    return F, 0.5 * (Qd + Qd.T)
