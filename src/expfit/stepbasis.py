"""The step basis of eq. (1)-(2) in numpy, and its map to and from residues.

The one numpy home of the basis: evaluation of step-response coefficients
(:meth:`expfit.FitResult.evaluate`), the initial estimate's energy ranking
(:mod:`expfit.estimate`), conversion of format-1 results.  numpy only (no JAX).
"""

from __future__ import annotations

import numpy as np


def step_basis(t: np.ndarray, sigma: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The step basis q(t) of eq. (2): rows [1, e^{-s_k t} sin w_k t, e^{-s_k t} cos w_k t, ...].

    Shape (2j+1, n).
    """
    t = np.asarray(t, dtype=float)
    decay = np.exp(-np.outer(sigma, t))
    phase = np.outer(omega, t)
    q = np.empty((2 * np.size(sigma) + 1, t.size))
    q[0] = 1.0
    q[1::2] = decay * np.sin(phase)
    q[2::2] = decay * np.cos(phase)
    return q


def step_coefficients(poles: np.ndarray, residues: np.ndarray, static: np.ndarray) -> np.ndarray:
    """Coefficients R (m, 2j+1) of the unit-step response on :func:`step_basis`.

    The step response of H(s) = sum_k [r_k/(s-p_k) + conj(r_k)/(s - conj p_k)] + d
    is d + sum_k Re(c_k (e^{p_k t} - 1)/p_k) with c_k = 2 r_k, so with w = c/p:
    R_0 = d - sum_k Re(w_k), R_sin,k = -Im(w_k), R_cos,k = Re(w_k).
    """
    w = 2.0 * np.asarray(residues) / np.asarray(poles)[None, :]
    R = np.empty((w.shape[0], 2 * w.shape[1] + 1))
    R[:, 0] = np.asarray(static) - w.real.sum(axis=1)
    R[:, 1::2] = -w.imag
    R[:, 2::2] = w.real
    return R


def residues_from_step_coefficients(
    poles: np.ndarray, coefficients: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`step_coefficients`: (residues (m, j), static (m,))."""
    R = np.asarray(coefficients, dtype=float)
    w = R[:, 2::2] - 1j * R[:, 1::2]
    return 0.5 * w * np.asarray(poles)[None, :], R[:, 0] + R[:, 2::2].sum(axis=1)
