"""Frequency-limited balanced reduction (Gawronski & Juang 1990) of G_ii over a band.

Plain balanced truncation (the paper's section 8, :mod:`gqcar.lti.reduction`)
weighs all frequencies alike: on a car whose frame torsion mode sits next to
the wheel hop it may spend the six states on the frame mode and lose the hop.
Balancing the *frequency-limited* gramians instead keeps what matters in the
band the user cares about (default 0.5-20 Hz).

Gramians over ``|nu| <= w`` (Gawronski & Juang 1990)::

    P(w) = 1/(2 pi) int_{-w}^{w} (j nu - A)^-1 B B^T (j nu - A)^-H d nu = S(w) P + P S(w)^H
    Q(w) = 1/(2 pi) int_{-w}^{w} (j nu - A)^-H C^T C (j nu - A)^-1 d nu = S(w)^H Q + Q S(w)
    S(w) = (j / 2 pi) log[(A + j w I)(A - j w I)^-1]

(principal logarithm; P, Q the ordinary gramians), and over a band
``w1 <= |nu| <= w2``: ``P = P(w2) - P(w1)``, likewise Q; both are positive
semidefinite.  Their square-root balancing (as :func:`gqcar.lti.reduction.
balancing_projection`) gives the frequency-limited Hankel singular values and
the projections.  ``method="truncate"`` truncates; ``method="matchdc"``
residualises the discarded states of the frequency-limited balanced
realisation (``A11 - A12 A22^-1 A21`` ...), so the DC gain is exact as with
the paper's 'MatchDC'.

Error: frequency-limited balanced truncation has no a priori error bound and
need not preserve stability (Gugercin & Antoulas 2004).  Each result carries
its *measured* errors -- the largest ``|G - G_r|`` over the band and over all
frequencies, on a dense logarithmic grid refined at the poles -- and whether it
is stable; :func:`recommend_order` takes the smallest stable order that keeps
the wheel-hop pair within 5 % and meets the band tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from gqcar.lti.reduction import _minimal_from_svd, _square_root_svd, minimal_realisation, psd_factor
from gqcar.lti.statespace import StateSpace

__all__ = [
    "DEFAULT_REDUCTION_BAND_HZ",
    "DEFAULT_BAND_HZ",
    "BandOrderError",
    "BandReduction",
    "OrderRecommendation",
    "band_errors",
    "band_gramians",
    "band_order_limit",
    "band_reduce",
    "recommend_order",
]

DEFAULT_BAND_HZ = (0.5, 20.0)
"""The band (Hz) of a frequency-limited reduction and of its error measures, by default."""
DEFAULT_REDUCTION_BAND_HZ: tuple[float, float] | None = DEFAULT_BAND_HZ
""":func:`gqcar.build.build`'s default ``band_hz`` (None: the paper's plain balanced
reduction); chosen on the sweep of ``benchmarks/bench_warnings.py`` (docs/warnings.md)."""
HOP_TOLERANCE = 0.05
"""A reduced pole pair within this relative distance of the full-order hop keeps the hop."""
BAND_TOLERANCE = 0.05
"""Default largest band error of :func:`recommend_order`, relative to the peak |G| in the band."""


class BandOrderError(ValueError):
    """The order keeps every state the band gramians see: nothing to reduce in the band
    (:func:`gqcar.lti.reduction.balred` then falls back to the plain reduction)."""


def _s_matrix(A: np.ndarray, w: float, eig=None) -> np.ndarray:
    """``S(w) = (j/2pi) log[(A + jwI)(A - jwI)^-1]``, real for real A (imaginary part dropped).

    The factors commute with A, so for a diagonalisable ``A = V diag(l) V^-1`` the
    principal logarithm is ``V diag(log((l + jw)/(l - jw))) V^-1`` (a scalar log per pole:
    exact, and ten times cheaper than :func:`scipy.linalg.logm`); when V is
    ill-conditioned (cond > 1e8: nearly defective A) ``logm`` is used instead.
    ``eig``: ``(lam, V, cond(V))`` of A already at hand (both band edges use the same).
    """
    n = A.shape[0]
    if w == 0.0:
        return np.zeros((n, n))
    lam, V, cond = _eig_with_cond(A) if eig is None else eig
    if cond < 1e8:
        d = np.log((lam + 1j * w) / (lam - 1j * w))
        L = np.linalg.solve(V.T, (V * d[None, :]).T).T  # V diag(d) V^-1
    else:
        eye = np.eye(n)
        X = np.linalg.solve(A - 1j * w * eye, A + 1j * w * eye)
        L = scipy.linalg.logm(X)
    return np.real(1j / (2 * math.pi) * L)


def _eig_with_cond(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    lam, V = np.linalg.eig(A)
    return lam, V, float(np.linalg.cond(V))


def band_gramians(
    sys: StateSpace, band_hz: tuple[float, float], *, checked: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Frequency-limited controllability and observability gramians over ``band_hz`` (both |f|).

    ``checked``: the caller has just found ``sys`` stable (no second eigenvalue solve).
    """
    if not checked and not sys.is_stable():
        raise ValueError("frequency-limited balancing needs a stable system")
    lo, hi = (2 * math.pi * float(f) for f in band_hz)
    if not 0.0 <= lo < hi:
        raise ValueError(f"band must satisfy 0 <= low < high, got {band_hz}")
    A, B, C = sys.A, sys.B, sys.C
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Q = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    eig = _eig_with_cond(A) if lo > 0.0 else None  # one eigen-decomposition for both edges
    S = _s_matrix(A, hi, eig) - _s_matrix(A, lo, eig)
    Pb = S @ P + P @ S.T
    Qb = S.T @ Q + Q @ S
    return 0.5 * (Pb + Pb.T), 0.5 * (Qb + Qb.T)


@dataclass(frozen=True, eq=False)
class BandReduction:
    """A frequency-limited balanced reduction (:func:`band_reduce`).

    Attributes:
        reduced: G_r.
        order, method, band_hz: the choices.
        hsv: frequency-limited Hankel singular values of the (minimal) full model.
        band_error: ``max |G - G_r|`` over the band (measured, dense grid).
        band_error_relative: ``band_error`` over ``max |G|`` in the band.
        error_inf: ``max |G - G_r|`` over 1e-3 to 1e3 x the band edges.
        stable: G_r is asymptotically stable.
        dc_gain_full, dc_gain_reduced: G(0), G_r(0).
        full_hsv: the (ordinary) Hankel singular values of ``sys``, from its minimal
            realisation (:func:`gqcar.lti.reduction.hankel_singular_values`).
    """

    reduced: StateSpace
    order: int
    method: str
    band_hz: tuple[float, float]
    hsv: np.ndarray
    band_error: float
    band_error_relative: float
    error_inf: float
    stable: bool
    dc_gain_full: float
    dc_gain_reduced: float
    full_hsv: np.ndarray | None = None


def _grid_hz(sys: StateSpace, lo: float, hi: float, n: int = 600) -> np.ndarray:
    """Log grid over [lo, hi] plus the natural frequencies of the poles inside it."""
    f = np.geomspace(lo, hi, n)
    p = sys.poles()
    fp = np.abs(p) / (2 * math.pi)
    fd = np.abs(p.imag) / (2 * math.pi)
    extra = np.concatenate([fp, fd])
    extra = extra[(extra >= lo) & (extra <= hi)]
    return np.unique(np.concatenate([f, extra]))


def band_errors(
    full: StateSpace, reduced: StateSpace, band_hz: tuple[float, float]
) -> tuple[float, float, float]:
    """``(max |G - G_r| in band, same relative to max |G| in band, max over a wide range)``."""
    lo, hi = band_hz
    lo_eff = max(lo, 1e-3 * hi)
    fb = np.unique(np.concatenate([_grid_hz(full, lo_eff, hi), _grid_hz(reduced, lo_eff, hi)]))
    fw = np.unique(
        np.concatenate(
            [_grid_hz(full, 1e-3 * lo_eff, 1e3 * hi), _grid_hz(reduced, 1e-3 * lo_eff, 1e3 * hi)]
        )
    )
    gb = full.frequency_response(2j * np.pi * fb)[:, 0, 0]
    rb = reduced.frequency_response(2j * np.pi * fb)[:, 0, 0]
    gw = full.frequency_response(2j * np.pi * fw)[:, 0, 0]
    rw = reduced.frequency_response(2j * np.pi * fw)[:, 0, 0]
    e = float(np.max(np.abs(gb - rb)))
    return e, e / float(np.max(np.abs(gb))), float(np.max(np.abs(gw - rw)))


def _stable_minimal(sys: StateSpace, tol: float) -> tuple[StateSpace, np.ndarray, bool]:
    """:func:`minimal_realisation` of a stable ``sys``; should round-off leave a truncated
    pole on the wrong side (the states of tiny Hankel values of a stiff chain are
    ill-determined), the tolerance is raised tenfold, up to 1e-7 (error at most
    ``2 n tol sigma_1``).

    Returns ``(m, hsv, stable)``: also the Hankel singular values of ``sys`` (the
    gramians are solved once for every tolerance tried) and whether ``m`` is stable.
    """
    svd = _square_root_svd(sys) if sys.n_states else None
    m = _minimal_from_svd(sys, svd, tol)
    stable = m.is_stable()
    while not stable and tol < 1e-7:
        tol *= 10.0
        m = _minimal_from_svd(sys, svd, tol)
        stable = m.is_stable()
    return m, (np.zeros(0) if svd is None else svd[4]), stable


def band_order_limit(
    sys: StateSpace, band_hz: tuple[float, float] = DEFAULT_BAND_HZ, minimal_tol: float = 1e-10
) -> int:
    """The largest ``order`` :func:`band_reduce` accepts for ``sys``: the states of its minimal
    realisation with a nonzero frequency-limited Hankel singular value."""
    m, _, stable = _stable_minimal(sys, minimal_tol)
    if m.n_states == 0:
        return 0
    if not stable:
        raise ValueError("frequency-limited balancing needs a stable system")
    Pb, Qb = band_gramians(m, band_hz, checked=True)
    s = scipy.linalg.svdvals(psd_factor(Qb).T @ psd_factor(Pb))
    return int(np.sum(s > 1e-13 * s[0])) if s.size and s[0] > 0 else 0


def band_reduce(
    sys: StateSpace,
    order: int,
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ,
    method: str = "matchdc",
    minimal_tol: float = 1e-10,
    measure: bool = True,
) -> BandReduction:
    """Frequency-limited balanced reduction of a stable SISO system to ``order`` states.

    Args:
        sys: stable SISO system (G_ii).
        order: states kept.
        band_hz: the band (Hz), default 0.5-20 Hz.
        method: ``"matchdc"`` (residualise: DC gain exact) or ``"truncate"``.
        minimal_tol: the realisation is first made minimal by ordinary balanced
            truncation of the states with Hankel singular values below
            ``minimal_tol`` of the largest (error at most ``2 n minimal_tol sigma_1``),
            so that the full frequency-limited balancing transformation exists.
        measure: measure the errors on dense grids (``band_error`` ...); False leaves
            them NaN (the callers that check the result themselves, e.g. the build).
    """
    if method not in ("matchdc", "truncate"):
        raise ValueError(f"method must be 'matchdc' or 'truncate', got {method!r}")
    if not sys.is_siso:
        raise ValueError("band_reduce is defined for SISO systems (G_ii)")
    m, full_hsv, stable = _stable_minimal(sys, minimal_tol)
    n = m.n_states
    if order < 1:
        raise ValueError(f"order must be in [1, {n}] (the minimal order), got {order}")
    if order > n:
        raise BandOrderError(f"order must be in [1, {n}] (the minimal order), got {order}")
    if not stable:
        raise ValueError("frequency-limited balancing needs a stable system")
    Pb, Qb = band_gramians(m, band_hz, checked=True)
    Lc, Lo = psd_factor(Pb), psd_factor(Qb)
    U, s, Vt = scipy.linalg.svd(Lo.T @ Lc, lapack_driver="gesvd")
    k = int(np.sum(s > 1e-13 * s[0]))  # states the band gramians see at all
    if order > k:
        raise BandOrderError(
            f"order {order} exceeds the {k} states with a nonzero frequency-limited "
            "Hankel singular value"
        )
    w = 1.0 / np.sqrt(s[:k])
    Tl = (U[:, :k] * w[None, :]).T @ Lo.T
    Tr = (Lc @ Vt.T[:, :k]) * w[None, :]
    A, B, C, D = Tl @ m.A @ Tr, Tl @ m.B, m.C @ Tr, m.D
    if method == "truncate" or order == k:
        red = StateSpace(A[:order, :order], B[:order], C[:, :order], D)
    else:
        r = order
        A22 = A[r:, r:]
        X = np.linalg.solve(A22, np.hstack([A[r:, :r], B[r:]]))
        A21s, B2s = X[:, :r], X[:, r:]
        red = StateSpace(
            A[:r, :r] - A[:r, r:] @ A21s,
            B[:r] - A[:r, r:] @ B2s,
            C[:, :r] - C[:, r:] @ A21s,
            D - C[:, r:] @ B2s,
        )
    be, rel, einf = band_errors(sys, red, band_hz) if measure else (math.nan,) * 3
    return BandReduction(
        reduced=red,
        order=int(order),
        method=method,
        band_hz=(float(band_hz[0]), float(band_hz[1])),
        hsv=s,
        band_error=be,
        band_error_relative=rel,
        error_inf=einf,
        stable=bool(red.is_stable()),
        dc_gain_full=float(sys.dcgain()[0, 0]),
        dc_gain_reduced=float(red.dcgain()[0, 0]),
        full_hsv=full_hsv,
    )


@dataclass(frozen=True, eq=False)
class OrderRecommendation:
    """The smallest order that keeps the wheel hop (:func:`recommend_order`).

    Attributes:
        order: the recommended order (None: none up to ``max_order`` qualifies).
        result: its :class:`BandReduction` (None with ``order``).
        hop_hz: the full-order hop; ``kept_hop_hz`` the reduced model's nearest pair.
        rows: per order tried ``(order, stable, band_error_relative, nearest hop Hz)``.
    """

    order: int | None
    result: BandReduction | None
    hop_hz: float
    kept_hop_hz: float | None
    rows: tuple[tuple[int, bool, float, float], ...]


def _nearest_pair_hz(sys: StateSpace, f_hz: float) -> float:
    p = sys.poles()
    p = p[p.imag > 1e-9 * np.maximum(np.abs(p), 1e-300)]
    if p.size == 0:
        return float("nan")
    fn = np.abs(p) / (2 * math.pi)
    return float(fn[np.argmin(np.abs(np.log(fn / f_hz)))])


def recommend_order(
    sys: StateSpace,
    hop_hz: float,
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ,
    method: str = "matchdc",
    max_order: int = 14,
    band_tolerance: float = BAND_TOLERANCE,
) -> OrderRecommendation:
    """The smallest order whose frequency-limited reduction is stable, keeps a pole pair
    within :data:`HOP_TOLERANCE` of the full-order wheel hop ``hop_hz``, and is within
    ``band_tolerance`` (relative band error) of G over ``band_hz``."""
    rows = []
    n_max = min(max_order, minimal_realisation(sys).n_states)
    for r in range(2, n_max + 1):
        try:
            res = band_reduce(sys, r, band_hz, method)
        except (ValueError, np.linalg.LinAlgError):
            continue
        near = _nearest_pair_hz(res.reduced, hop_hz)
        rows.append((r, res.stable, res.band_error_relative, near))
        keeps = math.isfinite(near) and abs(near / hop_hz - 1.0) <= HOP_TOLERANCE
        if res.stable and keeps and res.band_error_relative <= band_tolerance:
            return OrderRecommendation(r, res, float(hop_hz), near, tuple(rows))
    return OrderRecommendation(None, None, float(hop_hz), None, tuple(rows))
