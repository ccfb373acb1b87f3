"""Residualisation of selected modes: a quasi-static stand-in for dynamics outside the band.

Given ``x' = A x + B u``, ``y = C x + D u`` and a selection of eigenvalues of A
(closed under conjugation), the state is split by an ordered real Schur form
``A = Z T Z^T`` with the kept eigenvalues first, and decoupled by the Sylvester
equation ``T11 X - X T22 = T12``::

    [eta1]   [I  X] [xi1]             eta1' = T11 eta1 + (B1 + X B2) u
    [xi2 ] = [0  I] [xi2],            xi2'  = T22 xi2  + B2 u
                                      y     = C1 eta1 + (C2 - C1 X) xi2 + D u

The selected block is then replaced by its steady state ``xi2 = -T22^-1 B2 u``
(singular perturbation), which adds ``-(C2 - C1 X) T22^-1 B2`` to the
feedthrough.  The result has the kept eigenvalues exactly and the same DC gain;
for selected eigenvalues ``|lambda| >> |s|`` the frequency response changes by
``O(|s| / |lambda|)`` relative to the selected part's contribution.

Why the chain needs it: a static (residual) compliance ``D`` in series with a
damper *change* ``dC`` is a Maxwell element with the real pole
``-1 / (dC D)`` (:mod:`gqcar.chain`).  For a softer new damper (``dC < 0``), or a
fitted compliance that is not positive definite, that pole lies at
``+1/(|dC| D)``, orders of magnitude above every identified mode: it is an
artefact of representing the modes above the band by a constant, not a
property of the car (the real modes there have mass and are damped by the
remaining damper).  Residualising it keeps the in-band response and removes
the artefact.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from gqcar.lti.statespace import StateSpace

__all__ = ["ARTEFACT_POLE_FACTOR", "residualize", "residualize_maxwell_artefacts"]


def residualize(sys: StateSpace, select: np.ndarray) -> StateSpace:
    """``sys`` with the eigenvalues flagged by ``select`` replaced by their steady state.

    Args:
        sys: a real state space.
        select: (n,) booleans over :meth:`StateSpace.poles` (in that order); the
            selected eigenvalues must be closed under conjugation and nonzero.

    Raises:
        ValueError: the selection contains an eigenvalue at the origin (no steady
            state) or is not closed under conjugation.
    """
    poles = sys.poles()
    chosen = poles[np.asarray(select, bool)]
    if chosen.size == 0:
        return sys
    if np.any(np.abs(chosen) == 0.0):
        raise ValueError("cannot residualise an eigenvalue at the origin (no steady state)")
    scale = max(float(np.max(np.abs(poles))), 1.0)

    def is_chosen(re: float, im: float) -> bool:
        return bool(np.min(np.abs(chosen - complex(re, im))) <= 1e-9 * scale)

    # schur's sort puts the eigenvalues for which it returns True first: the kept ones
    T, Z, n_keep = scipy.linalg.schur(
        sys.A, output="real", sort=lambda re, im: not is_chosen(re, im)
    )
    if sys.n_states - n_keep != chosen.size:
        raise ValueError(
            f"the selection ({chosen.size} eigenvalues) is not closed under conjugation "
            f"(the Schur split moved {sys.n_states - n_keep})"
        )
    k = n_keep
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    B = Z.T @ sys.B
    C = sys.C @ Z
    B1, B2 = B[:k], B[k:]
    C1, C2 = C[:, :k], C[:, k:]
    X = scipy.linalg.solve_sylvester(T11, -T22, T12)
    C_fast = C2 - C1 @ X
    D = sys.D - C_fast @ np.linalg.solve(T22, B2)
    return StateSpace(T11, B1 + X @ B2, C1, D)


def residualize_maxwell_artefacts(
    G: StateSpace, fastest_mode_rad_s: float
) -> tuple[StateSpace, tuple[float, ...]]:
    """``G`` without its unstable Maxwell-artefact poles, and those poles (rad/s).

    An unstable pole beyond :data:`ARTEFACT_POLE_FACTOR` times the fastest
    identified mode is replaced by its steady state (module docstring); other
    poles are left as they are.
    """
    p_all = G.poles()
    artefact = (p_all.real > 0.0) & (np.abs(p_all) > ARTEFACT_POLE_FACTOR * fastest_mode_rad_s)
    if not np.any(artefact):
        return G, ()
    poles = tuple(float(p.real) for p in np.sort_complex(p_all[artefact]))
    return residualize(G, artefact), poles


ARTEFACT_POLE_FACTOR = 100.0
"""An unstable real pole of G beyond this multiple of the fastest identified mode
(|p_k| of the fit) is a Maxwell artefact of the static compliance and is residualised."""
