"""Second-order systems ``M q'' + C q' + K q = E0 u + E1 u'``: exact realisation and solves.

Car-free numerics behind :class:`gqcar.reference.ReferenceVehicle`:

* :func:`dynamic_solve` solves ``(K + s C + s^2 M) X = RHS`` directly at each
  complex ``s`` (batched LAPACK solves, no inverse): the exact frequency
  responses.
* :func:`second_order_state_space` turns the system into a strictly proper
  realisation.  It works in the undamped modal coordinates ``q = Phi eta`` of
  the *supported* structure (``K`` positive definite), with states
  ``(Omega eta, eta' - Phi^T E1 u)``.  This absorbs the dashpot term in the
  input velocity (a tyre or suspension dashpot on a moving ground), so that
  ``C (sI - A)^-1 B`` is the exact transfer matrix and ``D = 0``.  The states
  are *modal*, not physical DOFs; ``||A|| ~ omega_max`` rather than
  ``omega_max^2`` and the eigenvectors of ``A`` are well conditioned, which keeps
  ``expm`` and modal sums accurate.
* :func:`modal_realisation` takes the modes from the inverse problem
  ``eigh(M, K)``, which keeps the slow modes accurate to full relative
  precision (``eigh(K, M)`` would give them only to
  ``~eps (omega_max / omega_min)^2``).

The accuracy floor is set by ``cond(K)`` (soft suspension, stiff frame); the
figures measured on the reference vehicle are in ``docs/reference-vehicle.md``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from gqcar.lti.statespace import StateSpace

__all__ = [
    "as_s",
    "batched_solve",
    "dynamic_solve",
    "modal_realisation",
    "second_order_state_space",
]


def modal_realisation(
    M: np.ndarray, C: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A = [[0, Omega], [-Omega, -Phi^T C Phi]]``, with ``Phi`` and ``Omega`` (see below)."""
    # Solve the inverse problem M psi = mu K psi (mu = 1/omega^2). Its largest
    # eigenvalues (the slow, important modes) come out with full relative accuracy.
    # eigh(K, M) would give them only to ~eps * (omega_max/omega_min)^2.
    try:
        mu, Psi = sla.eigh(M, K)
    except np.linalg.LinAlgError:
        raise ValueError("stiffness matrix is not positive definite (free structure?)") from None
    mu, Psi = mu[::-1], Psi[:, ::-1]
    Om = 1.0 / np.sqrt(mu)
    Phi = Psi * Om  # mass-normalised: Phi^T M Phi = I
    D = Phi.T @ C @ Phi
    D = 0.5 * (D + D.T)
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.diag(Om)], [-np.diag(Om), -D]])
    return A, Phi, Om


def second_order_state_space(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    E0: np.ndarray,
    E1: np.ndarray | None,
    out: np.ndarray,
) -> StateSpace:
    """Strictly proper, well-scaled realisation of ``M q'' + C q' + K q = E0 u + E1 u'``,
    ``y = out q``.

    ``K`` must be positive definite (a supported structure). The undamped modes give
    ``q = Phi eta`` with ``Phi^T M Phi = I`` and ``Phi^T K Phi = Omega^2``, so that
    ``eta'' + D eta' + Omega^2 eta = Phi^T E0 u + Phi^T E1 u'`` with ``D = Phi^T C Phi``.
    The states are ``z1 = Omega eta`` and ``z2 = eta' - Phi^T E1 u``:

        z1' = Omega z2 + Omega Phi^T E1 u
        z2' = -Omega z1 - D z2 + (Phi^T E0 - D Phi^T E1) u
        y   = out Phi Omega^-1 z1

    This is exact, and D = 0. ``A`` has norm ~ max(omega) rather than max(omega)^2,
    and its eigenvectors are well conditioned, which keeps ``expm`` and modal sums accurate.
    """
    A, Phi, Om = modal_realisation(M, C, K)
    n = M.shape[0]
    D = -A[n:, n:]
    F0 = Phi.T @ E0
    F1 = np.zeros_like(F0) if E1 is None else Phi.T @ E1
    B = np.vstack([Om[:, None] * F1, F0 - D @ F1])
    Cout = np.hstack([(out @ Phi) / Om, np.zeros((out.shape[0], n))])
    return StateSpace(A, B, Cout, np.zeros((out.shape[0], E0.shape[1])))


def batched_solve(Z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    return np.linalg.solve(Z, np.broadcast_to(rhs, (Z.shape[0], *rhs.shape)))


def dynamic_solve(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, s: np.ndarray, rhs: np.ndarray, chunk: int = 256
) -> np.ndarray:
    """``(K + s C + s^2 M)^-1 rhs`` for every ``s``: (len(s), n, m) complex."""
    out = np.empty((s.size, M.shape[0], rhs.shape[1]), dtype=complex)
    for i0 in range(0, s.size, chunk):
        sc = s[i0 : i0 + chunk, None, None]
        out[i0 : i0 + chunk] = batched_solve(K + sc * C + sc**2 * M, rhs)
    return out


def as_s(s) -> np.ndarray:
    return np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
