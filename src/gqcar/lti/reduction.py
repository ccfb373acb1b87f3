"""Balanced model-order reduction (the paper's section 8 and Appendix C).

The paper reduces the 36th-order G_11(s) of eq. (25) with Matlab's ``balred``
and the 'MatchDC' option (footnote 11), then drops the s^6 numerator term by
hand (Appendix C).  This module does the same with numpy/scipy only:

* :func:`gramians`, :func:`gramian_factors`, :func:`hankel_singular_values`
  -- controllability / observability gramians from the Lyapunov equations
  ``A Wc + Wc A^T + B B^T = 0`` and ``A^T Wo + Wo A + C^T C = 0``
  (Bartels-Stewart, :func:`scipy.linalg.solve_continuous_lyapunov`) and the
  Hankel singular values ``sigma_i = sqrt(lambda_i(Wc Wo))`` (Moore 1981),
  computed as the singular values of ``Lo^T Lc``.
* :func:`balanced_truncation` -- Moore's balanced truncation by the
  square-root method (Laub, Heath, Paige & Ward 1987; Tombs & Postlethwaite
  1987): with ``Wc = Lc Lc^T``, ``Wo = Lo Lo^T`` and the SVD
  ``Lo^T Lc = U S V^T``, the projections are
  ``Tr = Lc V_r S_r^{-1/2}`` and ``Tl = S_r^{-1/2} U_r^T Lo^T`` (``Tl Tr = I``),
  and ``(Tl A Tr, Tl B, C Tr, D)`` is balanced.  Only ``S_r`` (the kept,
  largest singular values) is inverted: no ill-conditioned matrix is
  inverted, and uncontrollable / unobservable parts of a non-minimal
  realisation are discarded automatically.
* :func:`singular_perturbation` -- singular perturbation approximation of the
  balanced realisation (Fernando & Nicholson 1982; Liu & Anderson 1989),
  Matlab's ``balred(..., 'MatchDC')``.  It is computed as the balanced
  truncation of the *reciprocal* system ``G(1/s)`` mapped back
  (Liu & Anderson 1989, sec. 3): the reciprocal system
  ``(A^-1, A^-1 B, -C A^-1, D - C A^-1 B)`` has the same gramians, hence
  the same projections ``Tl, Tr``; truncating it and taking the reciprocal
  again equals residualising the discarded balanced states.  This form never
  forms the full balanced realisation (whose discarded states with tiny
  sigma_i are numerically meaningless) and matches the DC gain *exactly*:
  ``G_r(0) = D - C A^-1 B`` by construction.
* :func:`balred` -- the paper's step in one call, with an explicit choice
  of what to do with the feedthrough of the reduced model
  (``proper="keep" | "drop" | "zero_d"``, see :func:`drop_feedthrough`).

Both reductions satisfy ``||G - G_r||_inf <= 2 sum_{i>r} sigma_i``
(Glover 1984; Liu & Anderson 1989).

Accuracy of the gramian route: the gramians are computed to ~eps relative to
their norm and their (possibly semidefinite) Cholesky-type factors to about
``sqrt(eps ||W||)`` in the directions of tiny eigenvalues; Hankel singular
values far below ``~1e-8 sigma_1`` are therefore rounding noise (use
:func:`minimal_realisation` / ``tol`` to cut them).  A Hammarling solver for
the factors directly (SLICOT sb03od) would do better but is not in scipy.
All computations run on a diagonal power-of-2 rebalancing of A (exact,
transfer-function preserving), which helps the badly scaled realisations of
the chain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from gqcar.lti.statespace import StateSpace

Method = Literal["matchdc", "truncate"]
Proper = Literal["keep", "drop", "zero_d"]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------- helpers
def _require_stable(sys: StateSpace) -> None:
    if sys.n_states and not sys.is_stable():
        worst = float(np.max(sys.poles().real))
        raise ValueError(
            f"balanced reduction needs a stable system (max Re(pole) = {worst:.3g} >= 0); "
            "separate the unstable part first"
        )


def _scaled(sys: StateSpace) -> tuple[StateSpace, np.ndarray]:
    """Diagonal power-of-2 similarity ``S^-1 A S`` (LAPACK gebal, no permutation).

    Returns the rescaled system and the diagonal ``sc`` of ``S`` (x = S x_scaled).
    """
    if sys.n_states == 0:
        return sys, np.ones(0)
    _, (sc, _) = scipy.linalg.matrix_balance(sys.A, permute=False, separate=True)
    A = (sys.A * sc[None, :]) / sc[:, None]
    return StateSpace(A, sys.B / sc[:, None], sys.C * sc[None, :], sys.D), sc


def psd_factor(W: np.ndarray) -> np.ndarray:
    """A square factor L with ``W ~= L L^T`` of a symmetric positive semidefinite W.

    Cholesky (lower) when W is numerically positive definite; otherwise the
    eigen-factor ``V diag(sqrt(max(lambda, 0)))`` of :func:`scipy.linalg.eigh`,
    clipping the tiny negative eigenvalues that rounding gives a semidefinite
    gramian.  Either factor serves the square-root method: only ``L L^T``
    matters.
    """
    W = 0.5 * (W + W.T)
    n = W.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    try:
        L = scipy.linalg.cholesky(W, lower=True)
        # Cholesky "succeeds" on some indefinite-by-rounding matrices with a
        # garbage tail; accept it only when its diagonal is well above rounding.
        if np.all(np.isfinite(L)) and np.min(np.abs(np.diag(L))) ** 2 > 1e3 * n * _EPS * np.max(
            np.abs(np.diag(W))
        ):
            return L
    except np.linalg.LinAlgError:
        pass
    lam, V = scipy.linalg.eigh(W)
    return V * np.sqrt(np.clip(lam, 0.0, None))[None, :]


# -------------------------------------------------------------------- gramians
def gramians(sys: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Controllability and observability gramians ``(Wc, Wo)`` of a stable system.

    ``A Wc + Wc A^T + B B^T = 0`` and ``A^T Wo + Wo A + C^T C = 0``, solved by
    Bartels-Stewart (:func:`scipy.linalg.solve_continuous_lyapunov`), returned
    symmetrised, in the coordinates of ``sys``.  Shapes (n, n).
    """
    _require_stable(sys)
    return _gramians(sys)


def _gramians(sys: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """:func:`gramians` of a system already known to be stable (no second eigenvalue check)."""
    A, B, C = sys.A, sys.B, sys.C
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    return 0.5 * (Wc + Wc.T), 0.5 * (Wo + Wo.T)


def gramian_factors(sys: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Square factors ``(Lc, Lo)``, ``Wc = Lc Lc^T`` and ``Wo = Lo Lo^T`` (:func:`psd_factor`)."""
    Wc, Wo = gramians(sys)
    return psd_factor(Wc), psd_factor(Wo)


def _square_root_svd(sys: StateSpace):
    """Scaling, gramian factors of the rescaled system, and the SVD of ``Lo^T Lc``."""
    _require_stable(sys)
    scaled, sc = _scaled(sys)
    # the scaling is a similarity: the poles just checked are the scaled system's too
    Wc, Wo = _gramians(scaled)
    Lc, Lo = psd_factor(Wc), psd_factor(Wo)
    U, s, Vt = scipy.linalg.svd(Lo.T @ Lc, lapack_driver="gesvd")
    return sc, Lc, Lo, U, s, Vt.T


def hankel_singular_values(sys: StateSpace) -> np.ndarray:
    """Hankel singular values ``sqrt(eig(Wc Wo))`` in descending order, shape (n,).

    Computed as the singular values of ``Lo^T Lc`` (Laub et al. 1987), which is
    better conditioned than the eigenvalues of the product.  Independent of
    D and of the state coordinates.  Values below ~1e-8 of the largest are
    rounding noise (module docstring).
    """
    if sys.n_states == 0:
        return np.zeros(0)
    return _square_root_svd(sys)[4]


# ------------------------------------------------------------------ projections
@dataclass(frozen=True, eq=False)
class BalancingProjection:
    """Square-root balancing projections of order r, in the coordinates of the input system.

    ``left`` (r, n) and ``right`` (n, r) with ``left @ right = I_r``; the balanced
    truncation is ``(left A right, left B, C right, D)``, whose gramians both
    equal ``diag(hsv[:r])``.
    """

    left: np.ndarray
    right: np.ndarray
    hsv: np.ndarray


def balancing_projection(sys: StateSpace, order: int, rtol: float = 1e-14) -> BalancingProjection:
    """Projections ``Tl = S_r^-1/2 U_r^T Lo^T``, ``Tr = Lc V_r S_r^-1/2`` (Laub et al. 1987).

    ``order`` must not exceed the number of Hankel singular values above
    ``rtol * sigma_1`` (beyond that the realisation has no such states:
    reduce ``order`` or call :func:`minimal_realisation` first).
    """
    n = sys.n_states
    if not 0 <= order <= n:
        raise ValueError(f"order must be in [0, {n}], got {order}")
    return _projection(_square_root_svd(sys), order, rtol)


def _projection(svd, order: int, rtol: float) -> BalancingProjection:
    """:func:`balancing_projection` from the factors and SVD of :func:`_square_root_svd`
    (computed once when the order is chosen from the same Hankel singular values)."""
    sc, Lc, Lo, U, s, V = svd
    if order and s[order - 1] <= rtol * s[0]:
        n_sig = int(np.sum(s > rtol * s[0]))
        raise ValueError(
            f"order {order} exceeds the numerically minimal order {n_sig} "
            f"(Hankel singular values {s[order - 1]:.3g} <= {rtol:g} * {s[0]:.3g})"
        )
    w = 1.0 / np.sqrt(s[:order])
    Tl = (U[:, :order] * w[None, :]).T @ Lo.T
    Tr = (Lc @ V[:, :order]) * w[None, :]
    # back to the caller's coordinates: x = S x_scaled
    return BalancingProjection(left=Tl / sc[None, :], right=Tr * sc[:, None], hsv=s)


def balanced_truncation(
    sys: StateSpace, order: int, projection: BalancingProjection | None = None
) -> StateSpace:
    """Moore's balanced truncation (Moore 1981) by the square-root method.

    Returns the balanced realisation of order ``order``; D is kept
    (``G_r(inf) = G(inf)``).  Error bound ``||G - G_r||_inf <= 2 sum_{i>r} sigma_i``.
    ``projection``: a :func:`balancing_projection` of ``sys`` to ``order`` already at hand.
    """
    P = projection if projection is not None else balancing_projection(sys, order)
    Tl, Tr = P.left, P.right
    return StateSpace(Tl @ sys.A @ Tr, Tl @ sys.B, sys.C @ Tr, sys.D)


def singular_perturbation(
    sys: StateSpace, order: int, projection: BalancingProjection | None = None
) -> StateSpace:
    """Singular perturbation approximation of the balanced realisation (Liu & Anderson 1989).

    Equivalent to residualising the discarded balanced states
    (``A_r = A11 - A12 A22^-1 A21``, ``B_r = B1 - A12 A22^-1 B2``,
    ``C_r = C1 - C2 A22^-1 A21``, ``D_r = D - C2 A22^-1 B2``), computed as
    the reciprocal of the balanced truncation of the reciprocal system
    (module docstring).  ``G_r(0) = G(0)`` exactly; a strictly proper G
    gives a generally nonzero ``D_r``.  The result is balanced with gramians
    ``diag(hsv[:r])``.  Needs A nonsingular (true for a stable system).
    ``projection``: a :func:`balancing_projection` of ``sys`` to ``order`` already at hand.
    """
    P = projection if projection is not None else balancing_projection(sys, order)
    Tl, Tr = P.left, P.right
    lu = scipy.linalg.lu_factor(sys.A)
    AiB = scipy.linalg.lu_solve(lu, sys.B)  # A^-1 B
    CAi = scipy.linalg.lu_solve(lu, sys.C.T, trans=1).T  # C A^-1
    AiTr = scipy.linalg.lu_solve(lu, Tr)  # A^-1 Tr
    dc = sys.D - sys.C @ AiB
    if order == 0:
        return StateSpace(
            np.zeros((0, 0)), np.zeros((0, sys.n_inputs)), np.zeros((sys.n_outputs, 0)), dc
        )
    # truncated reciprocal system (F, g, h, dc) ...
    F = Tl @ AiTr
    g = Tl @ AiB
    h = -CAi @ Tr
    # ... and its reciprocal
    luF = scipy.linalg.lu_factor(F)
    Ar = scipy.linalg.lu_solve(luF, np.eye(order))
    Br = scipy.linalg.lu_solve(luF, g)
    Cr = -scipy.linalg.lu_solve(luF, h.T, trans=1).T
    Dr = dc - h @ Br
    return StateSpace(Ar, Br, Cr, Dr)


def minimal_realisation(sys: StateSpace, tol: float = 1e-12) -> StateSpace:
    """Balanced minimal realisation: truncation to the states with ``sigma_i > tol sigma_1``.

    Removes (numerically) uncontrollable and unobservable parts.  The
    error is at most ``2 sum`` of the discarded sigma_i, i.e. ``<= 2 n tol sigma_1``.
    Not needed before :func:`balred`, which discards such states anyway.
    """
    return _minimal_from_svd(sys, _square_root_svd(sys) if sys.n_states else None, tol)


def _minimal_from_svd(sys: StateSpace, svd, tol: float) -> StateSpace:
    """:func:`minimal_realisation` from ``_square_root_svd(sys)`` (None: no states)."""
    hsv = np.zeros(0) if svd is None else svd[4]
    if hsv.size == 0 or hsv[0] == 0.0:
        return StateSpace(
            np.zeros((0, 0)), np.zeros((0, sys.n_inputs)), np.zeros((sys.n_outputs, 0)), sys.D
        )
    # one gramian solve: the projection reuses the factors the order was read from
    order = int(np.sum(hsv > tol * hsv[0]))
    return balanced_truncation(sys, order, _projection(svd, order, 1e-14))


# ------------------------------------------------------------------ feedthrough
def drop_feedthrough(sys: StateSpace, how: Literal["paper", "zero_d"] = "paper") -> StateSpace:
    """A strictly proper version of a (reduced) model, the two readings made explicit.

    ``how="paper"`` (Appendix C): drop the s^n term of the numerator of
    ``G = (b_n s^n + ... + b_0) / (s^n + a_{n-1} s^{n-1} + ... + a_0)``,
    i.e. ``G'(s) = G(s) - D s^n / a(s)`` with ``b_n = D``.  The **DC gain is
    unchanged** (``b_0 / a_0``), the high-frequency asymptote becomes 0, and
    the other numerator coefficients are untouched.  Realised with the same
    (A, B) and a corrected C (SISO only; needs (A, B) controllable, true for
    a minimal reduced model): C' solves ``(C' - C) (sI - A)^-1 B = D (1 - s^n/a(s))``,
    a consistent linear system solved by least squares on frequency samples
    around the poles, plus s = 0, and checked.

    ``how="zero_d"``: set D = 0.  The DC gain **changes by -D**
    (``G'(0) = G(0) - D``); for the paper's G_red, 0.76 -> 0.752.
    """
    if how == "zero_d":
        return StateSpace(sys.A, sys.B, sys.C, np.zeros_like(sys.D))
    if how != "paper":
        raise ValueError(f"how must be 'paper' or 'zero_d', got {how!r}")
    if not sys.is_siso:
        raise ValueError("drop_feedthrough(how='paper') is defined for SISO systems")
    d = float(sys.D[0, 0])
    n = sys.n_states
    if d == 0.0 or n == 0:
        return StateSpace(sys.A, sys.B, sys.C, np.zeros_like(sys.D))
    p = sys.poles()
    mags = np.abs(p)
    lo = max(float(np.min(mags)), 1e-6 * float(np.max(mags)), 1e-300) / 10.0
    hi = 10.0 * float(np.max(mags))
    s = np.concatenate([[0.0], 1j * np.geomspace(lo, hi, 6 * n + 6)])
    # (sI - A)^-1 B at every sample, shape (k, n)
    X = np.linalg.solve(
        s[:, None, None] * np.eye(n) - sys.A, np.broadcast_to(sys.B, (s.size, n, 1))
    )[:, :, 0]
    ratio = np.prod(s[:, None] / (s[:, None] - p[None, :]), axis=1)  # s^n / a(s)
    target = d * (1.0 - ratio)
    M = np.concatenate([X.real, X.imag])
    r = np.concatenate([target.real, target.imag])
    dC, *_ = np.linalg.lstsq(M, r, rcond=None)
    resid = np.linalg.norm(M @ dC - r) / max(np.linalg.norm(r), 1e-300)
    if resid > 1e-6:
        raise RuntimeError(
            f"drop_feedthrough: (A, B) is not controllable enough to absorb D into C "
            f"(relative residual {resid:.2e}); reduce to a minimal realisation first"
        )
    return StateSpace(sys.A, sys.B, sys.C + dC[None, :], np.zeros_like(sys.D))


# ----------------------------------------------------------------------- balred
@dataclass(frozen=True, eq=False)
class BalredResult:
    """Outcome of :func:`balred`.

    Attributes:
        reduced: the reduced model (after the ``proper`` handling).
        hsv: Hankel singular values of the full model, descending, shape (n,).
        D_red: feedthrough the reduction itself produced (before ``proper``),
            shape (p, m); nonzero for ``matchdc`` even when the full D is 0.
        order, full_order: reduced and full state dimensions.
        method, proper: the choices made.
        error_bound: ``2 sum_{i>order} hsv_i``, a bound on ``||G - G_r||_inf``
            for the model before ``proper`` handling; NaN for a frequency-limited
            reduction (``band_hz``), which has no a priori bound.
        dc_gain_full, dc_gain_reduced: (p, m) steady-state gains.
        band_hz: the band of a frequency-limited reduction (None: plain balanced).
        band_hsv: its frequency-limited Hankel singular values (None: plain).
    """

    reduced: StateSpace
    hsv: np.ndarray
    D_red: np.ndarray
    order: int
    full_order: int
    method: str
    proper: str
    error_bound: float
    dc_gain_full: np.ndarray
    dc_gain_reduced: np.ndarray
    band_hz: tuple[float, float] | None = None
    band_hsv: np.ndarray | None = None

    def tf(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of the SISO reduced model, descending powers, den monic."""
        return self.reduced.to_tf()


def balred(
    sys: StateSpace,
    order: int,
    method: Method = "matchdc",
    proper: Proper = "keep",
    band_hz: tuple[float, float] | None = None,
) -> BalredResult:
    """Balanced reduction to ``order`` states, Matlab ``balred`` style (paper section 8).

    Args:
        sys: a stable continuous-time system (SISO G_11 in the paper; MIMO works
            for ``proper`` in {"keep", "zero_d"}).
        order: number of states kept; at most the numerically minimal order
            (Hankel singular values above 1e-14 sigma_1).
        method: ``"matchdc"`` -- singular perturbation approximation
            (:func:`singular_perturbation`, Matlab 'MatchDC', the paper's
            footnote 11): the DC gain equals the full model's exactly.
            ``"truncate"`` -- balanced truncation (:func:`balanced_truncation`):
            ``D_red = D`` and the high-frequency gain is matched instead.
        proper: ``"keep"`` the reduced model's feedthrough D_red (Matlab's
            output); ``"drop"`` it as the paper did in Appendix C (remove the
            s^n numerator term: DC gain unchanged, see :func:`drop_feedthrough`);
            ``"zero_d"`` set D = 0 (DC gain shifts by -D_red).
        band_hz: balance the frequency-limited gramians over this band (Hz) instead
            (:func:`gqcar.lti.band_limited.band_reduce`, SISO): the states go to what
            matters in the band; ``method`` residualises or truncates as above.  No a
            priori error bound (``error_bound`` is NaN): measure the error.  An order
            that keeps every state the band gramians see falls back to the plain
            reduction (``band_hz`` None in the result).
    """
    if method not in ("matchdc", "truncate"):
        raise ValueError(f"method must be 'matchdc' or 'truncate', got {method!r}")
    band_hsv = None
    if band_hz is not None:
        from gqcar.lti.band_limited import BandOrderError, band_reduce  # builds on this module

        try:
            b = band_reduce(sys, order, band_hz, method, measure=False)
        except BandOrderError:  # the order keeps all the band sees: the plain one is exact
            band_hz = None
        else:
            hsv = b.full_hsv  # hankel_singular_values(sys), from the minimal realisation
            red, band_hsv, bound = b.reduced, b.hsv, float("nan")
            band_hz = b.band_hz
    if band_hz is None:
        P = balancing_projection(sys, order)  # once: it also carries the Hankel singular values
        if method == "matchdc":
            red = singular_perturbation(sys, order, P)
        else:
            red = balanced_truncation(sys, order, P)
        hsv = P.hsv
        bound = float(2.0 * np.sum(hsv[order:]))
    D_red = red.D.copy()
    if proper == "keep":
        final = red
    elif proper == "drop":
        final = drop_feedthrough(red, "paper")
    elif proper == "zero_d":
        final = drop_feedthrough(red, "zero_d")
    else:
        raise ValueError(f"proper must be 'keep', 'drop' or 'zero_d', got {proper!r}")
    return BalredResult(
        reduced=final,
        hsv=hsv,
        D_red=D_red,
        order=order,
        full_order=sys.n_states,
        method=method,
        proper=proper,
        error_bound=bound,
        dc_gain_full=sys.dcgain(),
        dc_gain_reduced=final.dcgain() if final.n_states else final.D.copy(),
        band_hz=band_hz,
        band_hsv=band_hsv,
    )
