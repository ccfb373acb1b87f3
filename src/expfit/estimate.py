"""Initial estimates of shared decay rates and frequencies (paper, Appendix B).

The model fitted by :mod:`expfit` is, for channels ``c = 1..m``,

    x_c(t) = R_c0 + sum_k exp(-sigma_k t) (R_c,2k-1 sin w_k t + R_c,2k cos w_k t),

with ``sigma_k > 0`` and ``0 < w_k < pi/T`` shared by every channel.  The
nonlinear fit needs starting values for ``(sigma_k, w_k)``; this module gets
them from the data alone, by linear algebra, following Appendix B.

Paper construction (``method="paper"``, eq. 28-31)
--------------------------------------------------
Increments remove the constant ``R_0`` (eq. 28)::

    zbar_k = x_{k+1} - x_k                        (m,)

``j`` of them are stacked into one state vector (eq. 29)::

    z_k = [zbar_k; zbar_{k+1}; ...; zbar_{k+j-1}]   (m j,)

a transition matrix ``D`` with ``z_{k+1} = D z_k`` (eq. 30) is fitted by least
squares over all ``k``, and its eigenvalues ``lambda`` give (eq. 31)

    s = log(lambda) / T,   sigma = -Re s,   w = Im s.

Here ``D`` is obtained with ``lstsq`` (an orthogonal factorisation, not the
normal equations, which would square the condition number).  This variant is
kept so that Table 6 can be reproduced in spirit (``delays=j`` for a
``j``-time-step model).

Robust construction (``method="hankel"``, the default)
------------------------------------------------------
Because the poles are shared, every channel's increment sequence obeys the
*same* scalar linear recurrence of order ``2K`` (``K`` = number of damped
sinusoids present): its characteristic polynomial is
``prod_k (lambda - lambda_k)(lambda - conj(lambda_k))``.  Hence for each
channel the delay (Hankel) vectors ``h_c,k = [zbar_c,k, ..., zbar_c,k+d-1]``
satisfy ``h_c,k+1 = A h_c,k`` with one ``d x d`` shift operator ``A`` common
to all channels.  This is eq. 29-30 with the channel index moved from the
rows of the state to the columns of the snapshot matrix:

    X  = [H_1[:, :-1], H_2[:, :-1], ..., H_m[:, :-1]]     (d, C)
    X' = [H_1[:, 1:],  H_2[:, 1:],  ..., H_m[:, 1:] ]     (d, C)

(columns from every channel of every block that shares the step ``T``).
Compared with eq. 29 this multiplies the number of snapshots by ``m`` instead
of the state dimension, so the number of delays ``d`` can be taken much larger
than ``2K`` (which averages noise) and a truncated SVD separates signal from
noise (Hankel DMD; Arbabi & Mezic 2017, PyDMD's ``HankelDMD``):

    X = U S V^T,   A_r = U_r^T X' V_r S_r^-1,   lambda = eig(A_r),

followed by eq. 31.  The rank ``r`` is the Gavish-Donoho optimal hard
threshold for an unknown noise level (Gavish & Donoho 2014,
``tau = omega(beta) * median(S)``, the median taken after the ``2 n_pairs``
expected signal values so that it lies in the noise bulk), never below a
relative floor of ``1e-10`` so that noise-free data keep exactly their signal
subspace (nor below the round-off level of the factor described below, which
is higher only for long, clean, many-channel records).

Prewhitening (``whiten=True``, default): white measurement noise on ``x``
becomes MA(1) noise on the increments, with covariance ``tridiag(-1, 2, -1)``
along each delay vector.  Its singular values are then far from flat and the
Gavish-Donoho threshold keeps many noise directions.  Both ``X`` and ``X'``
are therefore multiplied on the left by ``L^-1`` (``L L^T = tridiag(-1, 2, -1)``).
This is a similarity transform of the shift operator, ``L^-1 X' = (L^-1 A L) L^-1 X``, so noise-free
eigenvalues are unchanged, while the noise becomes white and the SVD weights
modes by displacement rather than by increment (``L^-1`` is a discrete
integration).

Total least squares (``tls=True``, default): noise in ``X`` biases the
least-squares operator towards over-damping, most on long, oversampled, noisy
records.  Before the reduced operator is formed,
``X`` and ``X'`` are projected onto the leading ``r`` right singular vectors
of ``[X; X']`` (TLS-DMD, Hemati, Rowley, Deem & Cattafesta 2017); noise-free
data already lie in that subspace, so exact eigenvalues are unchanged.

The snapshot matrices are never formed.  Column ``k`` of ``X`` and of ``X'``
are the first and the last ``d`` entries of one window ``z[k : k + d + 1]``,
so everything above is computed from a ``(d + 1, d + 1)`` factor ``F`` with
``F^T F = W^T W``, ``W`` the stacked windows of every channel: SVDs of
``d x (d + 1)`` matrices, whatever the record length (the singular values
are those of ``X``, ``L^-1 X`` when whitened).  ``F`` comes from a QR of the
windows of the few leading components of the channels (rotated by their
singular vectors, which leaves ``W^T W`` unchanged) and from the Gram
matrix of the windows of the rest, built from FFT correlations without
forming it: ``O(m n log n + m d^2)`` plus the QR, instead of ``O(m n d^2)``
(see ``_snapshot_factor``; 256 channels x 10,000 samples take seconds, not
minutes).  The result equals that of a dense QR of the windows to round-off.

Default number of delays: ``d = max(4 n_pairs, min((n - 1) // 2, 400))`` where
``n`` is the length of the shortest block with that step: a square-ish
Hankel matrix per channel (best noise averaging), at least twice the
``2 n_pairs`` poles asked for (head-room for modes the caller did not ask for
and for the Gavish-Donoho median to sit in the noise), capped so that the
``O(d^3)`` SVDs stay cheap.  A
record sampled much faster than its modes needs a delay window ``d T`` of at
least half the slowest period; when the result shows otherwise a warning
suggests decimating (``Y[:, ::q]``, exact for
this model) or larger ``delays``.

Selection by displacement energy
--------------------------------
Only stable complex pairs are candidates (``|lambda| < 1``, one per
conjugate pair, angle strictly inside ``(0, pi)`` and at least
``nyquist_margin * pi`` away from ``pi``).  Increments weight a mode by about
``|lambda - 1|`` (large near Nyquist), so ranking by singular values or by
increment energy would let a small, fast mode crowd out the slow modes that
carry the displacement.  Candidates are therefore ranked by their
contribution to the *original* data: ``Y`` is fitted by linear least squares
on ``[1, e^{-sigma t} sin wt, e^{-sigma t} cos wt, ...]`` (all candidates, eq.
2-4) and candidate ``q`` scores
``sum_blocks T_b sum_c sum_t (R_c,sin q_sin + R_c,cos q_cos)^2`` (a time
integral, so blocks with a finer step do not dominate).  The ``n_pairs``
highest scores are returned, ordered by increasing ``w``.

Blocks with different steps are estimated per step and the candidate sets
merged (poles from different steps within ``merge_tol`` relative distance in
``s`` are averaged) before the selection.

Measured inputs: :func:`expfit.fit` with ``inputs=`` still starts from this
estimate on the responses as they are (the input is ignored): once the
input has settled, a response is a sum of damped sinusoids plus a constant,
which is what the estimate assumes; the fit then uses the input exactly.

Samples needed: every block needs ``n >= delays + 2 n_pairs + 1`` samples
(so each channel alone contributes ``2 n_pairs`` snapshots); with the default
delays this is ``n >= 6 n_pairs + 1`` at the very least.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.linalg.lapack
from numpy.typing import ArrayLike, NDArray

from expfit.stepbasis import step_basis
from expfit.validate import validate_block

__all__ = ["Candidates", "InitialEstimate", "estimate_checked", "initial_estimate"]

FloatArray = NDArray[np.float64]

#: Relative singular-value floor: below this the data are noise-free round-off.
RANK_FLOOR = 1e-10
#: Relative tolerance on the sampling step (grouping of blocks; uniformity is
#: checked by :func:`expfit.validate.validate_block` with the same value).
STEP_RTOL = 1e-6
#: Upper bound on the default number of delays (the factor costs O(m n d^2)
#: at most, for the channels that go through the QR, and the SVDs O(d^3)).
MAX_DEFAULT_DELAYS = 400
#: Eigenvalues with |lambda| below this decay by 1e6 per sample: not a mode
#: that a sampled record can identify (typically the null space of ``D``).
_MIN_MODULUS = 1e-6
#: Eigenvalues whose angle is below this are treated as real.
_MIN_ANGLE = 1e-10
#: Default ``nyquist_margin`` and ``merge_tol`` of :func:`initial_estimate`.
NYQUIST_MARGIN = 1e-3
MERGE_TOL = 0.05


@dataclass(frozen=True, eq=False)
class Candidates:
    """All stable complex pole pairs found, best first.

    Attributes:
        sigma: (p,) decay rates, ``sigma > 0``.
        omega: (p,) angular frequencies, ``0 < omega < pi/T``.
        energy_share: (p,) share of the displacement energy carried by each
            candidate in a joint least-squares fit of the data (sums to 1).
        selected: (p,) True for the candidates returned as the estimate.
    """

    sigma: FloatArray
    omega: FloatArray
    energy_share: FloatArray
    selected: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.sigma.shape[0])


@dataclass(frozen=True, eq=False)
class InitialEstimate:
    """Result of :func:`initial_estimate`.

    Attributes:
        sigma: (k,) decay rates ``sigma_k > 0`` of the chosen pairs, ordered by
            increasing ``omega`` (``k <= n_pairs``; fewer only with a warning).
        omega: (k,) angular frequencies ``0 < omega_k < pi/T``, increasing.
        candidates: every stable complex pair found, with its displacement
            energy share.
        rank: rank used, one entry per distinct sampling step.
        delays: number of delays (``d`` for ``"hankel"``, ``j`` for
            ``"paper"``), one entry per distinct sampling step.
        singular_values: singular values of the snapshot matrix (``X``, or
            ``L^-1 X`` when whitened, for ``"hankel"``; ``Z`` of eq. 29 for
            ``"paper"``), decreasing, one array per step.
        steps: the distinct sampling steps ``T``, in order of first appearance.
        method: ``"hankel"`` or ``"paper"``.
        warnings: human-readable notes (e.g. fewer pairs found than asked).
    """

    sigma: FloatArray
    omega: FloatArray
    candidates: Candidates
    rank: tuple[int, ...]
    delays: tuple[int, ...]
    singular_values: tuple[FloatArray, ...]
    steps: tuple[float, ...]
    method: str
    warnings: tuple[str, ...]

    @property
    def poles(self) -> NDArray[np.complex128]:
        """(k,) continuous-time poles ``s = -sigma + i omega`` (eq. 31)."""
        return -self.sigma + 1j * self.omega


@dataclass(frozen=True)
class _Block:
    t: FloatArray  # (n,)
    y: FloatArray  # (m, n)
    step: float
    label: str  # "" or "block 2: ", prefixes error messages


@dataclass(frozen=True)
class _GroupResult:
    sigma: FloatArray
    omega: FloatArray
    rank: int
    delays: int
    singular_values: FloatArray


# --------------------------------------------------------------------------- #
# LAPACK calls
# --------------------------------------------------------------------------- #
# The estimate of a rig test (16 channels x 76 samples) is a handful of SVDs of
# 40 x 40 matrices; scipy.linalg's wrappers (finiteness checks, a workspace
# query per call) cost about as much as the arithmetic there.  These call the
# same LAPACK routines with the same arguments and the same workspace as
# scipy.linalg.svd (gesdd), solve_banded (gbsv) and eigvals (geev), so the
# results are the same bits; the inputs are finite by construction (checked
# data, and factors of it).

(_DGESDD, _DGESDD_LWORK, _DGBSV, _DGEEV, _DGEEV_LWORK, _DGELSD, _DGELSD_LWORK) = (
    scipy.linalg.lapack.get_lapack_funcs(
        ("gesdd", "gesdd_lwork", "gbsv", "geev", "geev_lwork", "gelsd", "gelsd_lwork"),
        dtype=np.float64,
    )
)
_LWORK: dict[tuple, int] = {}


def _lwork(key: tuple, query, *args, **kwargs) -> int:
    """The workspace size scipy.linalg would ask LAPACK for, once per shape."""
    lwork = _LWORK.get(key)
    if lwork is None:
        work, info = query(*args, **kwargs)
        if info != 0:
            raise ValueError(f"LAPACK workspace query failed: {info}")
        lwork = _LWORK[key] = int(np.real(work))
    return lwork


def _svd(a: FloatArray, compute_uv: bool = True):
    """``scipy.linalg.svd(a, full_matrices=False, compute_uv=...)`` (gesdd), the same bits."""
    m, n = a.shape
    if a.size == 0:
        return scipy.linalg.svd(a, full_matrices=False, compute_uv=compute_uv)
    lwork = _lwork(
        ("gesdd", m, n, compute_uv),
        _DGESDD_LWORK,
        m,
        n,
        compute_uv=compute_uv,
        full_matrices=False,
    )
    u, s, vt, info = _DGESDD(a, compute_uv=compute_uv, lwork=lwork, full_matrices=False)
    if info > 0:
        raise np.linalg.LinAlgError("SVD did not converge")
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of gesdd (non-finite data?)")
    return (u, s, vt) if compute_uv else s


def _eigvals(a: FloatArray) -> NDArray[np.complex128]:
    """``scipy.linalg.eigvals(a)`` (geev without vectors), the same bits."""
    n = a.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.complex128)
    lwork = _lwork(("geev", n), _DGEEV_LWORK, n, compute_vl=0, compute_vr=0)
    wr, wi, _, _, info = _DGEEV(a, lwork=lwork, compute_vl=0, compute_vr=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"eigenvalue computation (geev) failed: {info}")
    return wr + _I * wi


_I = np.array(1j, dtype=np.complex64)  # as scipy.linalg.eig forms wr + i wi


def _lstsq(a: FloatArray, b: FloatArray) -> FloatArray:
    """``scipy.linalg.lstsq(a, b)[0]`` (gelsd, relative cutoff eps), the same bits."""
    m, n = a.shape
    if m < n or a.size == 0 or b.size == 0:
        return scipy.linalg.lstsq(a, b)[0]
    eps = float(np.finfo(np.float64).eps)
    key = ("gelsd", m, n, b.shape[1])
    lwork = _LWORK.get(key)
    if lwork is None:
        work, iwork, info = _DGELSD_LWORK(m, n, b.shape[1], eps)
        if info != 0:
            raise ValueError(f"LAPACK workspace query failed: {info}")
        lwork = _LWORK[key] = (int(np.real(work)), int(iwork))
    x, _, _, info = _DGELSD(a, b, lwork[0], lwork[1], eps, False, False)
    if info != 0:
        raise np.linalg.LinAlgError(f"least squares (gelsd) failed: {info}")
    return x[:n]


# --------------------------------------------------------------------------- #
# validation
# --------------------------------------------------------------------------- #


def _validate_block(t_in: ArrayLike, y_in: ArrayLike, label: str) -> _Block:
    t, y = validate_block(
        t_in,
        y_in,
        label,
        uniform=True,
        uniform_hint="resample first or pass the uniform pieces as separate blocks",
    )
    return _Block(t=t, y=y, step=float((t[-1] - t[0]) / (t.shape[0] - 1)), label=label)


def _parse_blocks(t: object, y: object) -> list[_Block]:
    if y is not None:
        return [_validate_block(t, y, "")]  # type: ignore[arg-type]
    if not isinstance(t, Sequence) or isinstance(t, str | bytes) or len(t) == 0:
        raise ValueError(
            "Y is missing: pass initial_estimate(t, Y, n_pairs) or a non-empty list of "
            "blocks initial_estimate([(t_1, Y_1), (t_2, Y_2), ...], n_pairs=...)"
        )
    blocks = []
    for b, item in enumerate(t):
        if not isinstance(item, Sequence) or len(item) != 2:
            raise ValueError(
                f"block {b} must be a pair (t_b, Y_b), got {type(item).__name__} "
                f"(for a single record pass initial_estimate(t, Y, n_pairs))"
            )
        blocks.append(_validate_block(item[0], item[1], f"block {b}: "))
    return blocks


def _group_by_step(blocks: list[_Block]) -> list[list[_Block]]:
    """Group blocks whose steps agree to STEP_RTOL (same shift operator)."""
    groups: list[list[_Block]] = []
    for blk in blocks:
        for g in groups:
            if abs(blk.step - g[0].step) <= STEP_RTOL * g[0].step:
                g.append(blk)
                break
        else:
            groups.append([blk])
    return groups


# --------------------------------------------------------------------------- #
# pure numerical kernels
# --------------------------------------------------------------------------- #


def gavish_donoho_rank(
    s: FloatArray,
    shape: tuple[int, int],
    n_signal: int = 0,
    floor: float = RANK_FLOOR,
) -> int:
    """Optimal hard-threshold rank for an unknown noise level (Gavish & Donoho 2014).

    Args:
        s: singular values in decreasing order.
        shape: shape of the matrix they came from (its aspect ratio matters).
        n_signal: number of leading values excluded from the median.  The
            median is meant to sit in the noise bulk; with few singular values
            (short records, few delays) the full median can be a signal value
            and the threshold would cut signal.  Excluding the ``2 n_pairs``
            expected signal values fixes that and barely moves the median when
            the bulk is large.  They are still subject to the threshold.
        floor: relative floor; values below ``floor * s[0]`` are never kept.

    Returns:
        Number of singular values above
        ``max(omega(beta) median(s[n_signal:]), floor s[0])``.
    """
    if s.size == 0 or s[0] <= 0:
        return 0
    beta = min(shape) / max(shape)
    # Cubic approximation of omega(beta) from the paper (error < 0.02).
    omega = 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43
    bulk = np.sort(s[min(n_signal, s.size - 1) :])
    # np.median(bulk) (the same value: the middle one, or the mean of the middle two)
    half = bulk.size // 2
    median = float(bulk[half]) if bulk.size % 2 else float((bulk[half - 1] + bulk[half]) / 2)
    tau = max(omega * median, floor * float(s[0]))
    return int(np.count_nonzero(s > tau))


def _stable_pairs(lam: NDArray[np.complex128], step: float, nyquist_margin: float) -> FloatArray:
    """Eq. 31 on the admissible eigenvalues; returns (p, 2) of (sigma, omega)."""
    ang = np.angle(lam)
    mod = np.abs(lam)
    keep = (
        (ang > _MIN_ANGLE)  # one per conjugate pair, real eigenvalues out
        & (ang < math.pi * (1.0 - nyquist_margin))  # at/near Nyquist: w not resolvable
        & (mod < 1.0)  # stable: sigma > 0
        & (mod > _MIN_MODULUS)
    )
    s = np.log(lam[keep]) / step
    return np.column_stack([-s.real, s.imag]).reshape(-1, 2)


def _whiten(m: FloatArray) -> FloatArray:
    """Apply ``L^-1`` with ``L L^T = tridiag(-1, 2, -1)`` to the rows of ``m``.

    White measurement noise ``e`` becomes MA(1) noise ``e_{k+1} - e_k`` in the
    increments, with covariance ``tridiag(-1, 2, -1)`` along a delay vector.
    Whitening makes the noise singular values flat, as the Gavish-Donoho
    threshold assumes.  It is a similarity transform of the shift operator
    (``L^-1 X' = (L^-1 A L) L^-1 X``), so the eigenvalues are unchanged.
    """
    d = m.shape[0]
    band = _WHITEN_BANDS.get(d)
    if band is None:
        # Cholesky of tridiag(-1, 2, -1) in closed form: L[i, i] = sqrt((i+2)/(i+1)).
        i = np.arange(d, dtype=np.float64)
        diag = np.sqrt((i + 2.0) / (i + 1.0))
        # gbsv's band storage of L as scipy.linalg.solve_banded((1, 0), ...) lays it out:
        # one row for the LU fill-in, the diagonal, the subdiagonal.
        band = np.zeros((3, d))
        band[1] = diag
        band[2, :-1] = -1.0 / diag[:-1]
        _WHITEN_BANDS[d] = band
    # = scipy.linalg.solve_banded((1, 0), band[1:], m), the same bits (module note above)
    _, _, x, info = _DGBSV(1, 0, band.copy(), m, overwrite_ab=True)
    if info != 0:
        raise ValueError(f"whitening solve (gbsv) failed: {info}")
    return x


_WHITEN_BANDS: dict[int, FloatArray] = {}


_FACTOR_CACHE: dict[tuple, tuple[FloatArray, int, float]] = {}
_FACTOR_CACHE_SIZE = 4
#: Rotated components whose channel singular value is below this fraction of
#: the largest are round-off or nearly so: their Hankel Gram is formed directly.
_GRAM_RTOL = 1e-7
#: Flops allowed for the exact QR of the windows of every component above
#: ``_GRAM_RTOL`` (a few seconds at most) ...
_QR_BUDGET_FLOPS = 2e9
#: ... and, when those are more (noisy data), for the leading ones only.
_QR_LEAD_FLOPS = 5e8
#: Window rows per incremental QR update.
_QR_CHUNK_ROWS = 8192


def _hankel_gram(z: FloatArray, w: int) -> FloatArray:
    """``sum_i H_i^T H_i`` of the length-``w`` sliding windows of the rows of ``z``, exactly.

    ``H_i`` has rows ``z_i[k : k + w]``, ``k = 0..L-1`` with ``L = n - w + 1``.
    Its Gram is Toeplitz up to a correction built one delay at a time:
    ``G[a, b] = sum_k z[k+a] z[k+b]``, so ``G[0, b]`` is a lagged correlation
    (one FFT per row instead of ``L w^2`` flops) and
    ``G[a+1, b+1] = G[a, b] + z[L+a] z[L+b] - z[a] z[b]`` (one rank-2 update
    per row, summed over rows and accumulated along the diagonals).  Cost
    ``O(p n log n + p w^2)`` for ``p`` rows instead of ``O(p n w^2)``.
    """
    p, n = z.shape
    n_win = n - w + 1
    if p == 0:
        return np.zeros((w, w))
    # Lags 0..w-1 of sum_i sum_{k<L} z_i[k] z_i[k+b]: no wrap-around once nfft >= n.
    nfft = scipy.fft.next_fast_len(n, real=True)
    head = scipy.fft.rfft(z[:, :n_win], nfft, axis=1)
    full = scipy.fft.rfft(z, nfft, axis=1)
    first = scipy.fft.irfft(np.einsum("ij,ij->j", head.conj(), full), nfft)[:w]
    tail, lead = z[:, n_win : n_win + w - 1], z[:, : w - 1]
    corr = np.zeros((w, w))
    corr[1:, 1:] = tail.T @ tail - lead.T @ lead
    # G[a, a+j] = first[j] + sum_{s<=a} corr[s, s+j]: cumulative sums along diagonals.
    a, j = np.triu_indices(w)
    j = j - a
    diag_major = np.zeros((w, w))  # diag_major[j, a] = corr[a, a+j]
    diag_major[j, a] = corr[a, a + j]
    upper = np.cumsum(diag_major, axis=1)[j, a] + first[j]
    gram = np.zeros((w, w))
    gram[a, a + j] = upper
    return np.triu(gram, 1).T + gram


def _snapshot_factor(incs: list[FloatArray], d: int) -> tuple[FloatArray, int, float]:
    """A factor ``F`` with ``F^T F = W^T W`` for the stacked delay windows ``W``, memoised.

    ``W`` stacks, for every channel ``z`` of every block, the windows
    ``w_k = z[k : k + d + 1]`` (k = 0..len-d-1): ``[X^T, X'^T] = W [S_1, S_2]``
    with ``S_1``, ``S_2`` selecting the first and the last ``d`` entries, so
    ``X = (F S_1)^T Q^T`` and ``X' = (F S_2)^T Q^T`` for an orthonormal ``Q``
    that is never needed (everything downstream depends on ``F^T F`` only).

    Exact and cheap, in three steps per block:

    1. the channels are rotated by the left singular vectors of the block's
       increments, ``Z = U S V^T -> U^T Z``: at every delay ``k`` this is an
       orthogonal map of the rows ``(c, k)`` of ``W``, so ``W^T W`` is
       unchanged, and the signal gathers in the leading rotated channels;
    2. the windows of the leading ones (all whose singular value exceeds
       ``_GRAM_RTOL`` of the largest, or as many as ``_QR_BUDGET_FLOPS``
       allows, at least ``n_signal + 4``) go through an incremental QR, as a
       dense factorisation of the whole ``W`` would;
    3. the rest -- noise, or round-off for noise-free data -- through the Gram
       of its windows (:func:`_hankel_gram`, no ``O(len d^2)`` product per
       channel), whose round-off, ``eps ||W_rest||^2``, is far below that of
       the QR of the whole: squaring only costs accuracy on singular values
       that are themselves small compared with ``||W_rest||``, and the bulk of
       a noise spectrum is not.

    The factors are stacked and reduced by one more QR.  Also returned: the
    snapshot count and the round-off floor of the singular values of ``W``
    that step 3 leaves, ``sqrt(4 eps trace(G_rest))`` (the computed Gram's
    spurious eigenvalues of noise-free data are ``eps trace`` in size): 0 up to
    round-off when every significant component went through the QR, and
    the level below which a singular value is not resolved when the budget
    sent significant ones through step 3 (long, clean, many-channel records).

    Order selection asks
    for the estimate of every order on the same data; the factor depends only
    on the data and ``d`` (and the leading-component count, which depends on
    the order only through its floor), so the last few are kept, keyed by a
    hash of the data: results are identical with or without the cache.
    """
    digest = hashlib.sha1()
    for z in incs:
        digest.update(str(z.shape).encode())
        digest.update(np.ascontiguousarray(z).tobytes())
    key = (d, digest.hexdigest())
    hit = _FACTOR_CACHE.get(key)
    if hit is not None:
        return hit
    w = d + 1
    parts: list[FloatArray] = []
    n_cols = 0
    gram_trace = 0.0
    for z in incs:
        n_win = z.shape[1] - d  # windows of length d + 1
        n_cols += z.shape[0] * n_win
        # Left singular vectors of z from its triangular factor (z^T = Q R, so
        # z = R^T Q^T): no (m, n) right factor is ever formed.
        tri = np.linalg.qr(z.T, mode="r")
        u, s, _ = _svd(tri.T)
        rot = u.T @ z  # (min(m, n-1), n-1) rows, the same W^T W
        n_big = int(np.count_nonzero(s > _GRAM_RTOL * s[0])) if s[0] > 0 else 0
        per = 2.0 * n_win * w * w  # flops of the QR of one component's windows
        n_lead = n_big if n_big * per <= _QR_BUDGET_FLOPS else int(_QR_LEAD_FLOPS // per)
        n_lead = min(n_big, max(n_lead, 1))
        r_fac = np.zeros((0, w))
        if n_win <= _QR_CHUNK_ROWS:
            # Whole components per update, as many as make a chunk: the same
            # matrices as the general loop below, without a view per component.
            per = -(-_QR_CHUNK_ROWS // n_win)
            for c in range(0, n_lead, per):
                win = np.lib.stride_tricks.sliding_window_view(rot[c : min(c + per, n_lead)], w, 1)
                r_fac = np.linalg.qr(np.vstack([r_fac, win.reshape(-1, w)]), mode="r")
        else:
            chunk: list[FloatArray] = []
            n_chunk = 0
            for row in rot[:n_lead]:
                win = np.lib.stride_tricks.sliding_window_view(row, w)
                for a in range(0, n_win, _QR_CHUNK_ROWS):
                    chunk.append(win[a : a + _QR_CHUNK_ROWS])
                    n_chunk += chunk[-1].shape[0]
                    if n_chunk >= _QR_CHUNK_ROWS:
                        r_fac = np.linalg.qr(np.vstack([r_fac, *chunk]), mode="r")
                        chunk, n_chunk = [], 0
            if chunk:
                r_fac = np.linalg.qr(np.vstack([r_fac, *chunk]), mode="r")
        parts.append(r_fac)
        if n_lead < rot.shape[0]:
            gram = _hankel_gram(rot[n_lead:], w)
            gram_trace += float(np.trace(gram))
            lam, vec = scipy.linalg.eigh(gram)
            parts.append(np.sqrt(np.clip(lam, 0.0, None))[:, None] * vec.T)
    # One triangular part (one block, no Gram): its QR is itself (every
    # reflector is the identity), so it is not recomputed.
    f_fac = (
        parts[0]
        if len(parts) == 1 and parts[0].shape[0] == w
        else np.linalg.qr(np.vstack(parts), mode="r")
    )
    f_fac.flags.writeable = False  # shared through the cache
    floor = math.sqrt(4.0 * np.finfo(np.float64).eps * gram_trace)
    _FACTOR_CACHE[key] = (f_fac, n_cols, floor)
    while len(_FACTOR_CACHE) > _FACTOR_CACHE_SIZE:
        _FACTOR_CACHE.pop(next(iter(_FACTOR_CACHE)))
    return f_fac, n_cols, floor


def _hankel_dmd(
    incs: list[FloatArray],
    d: int,
    rank: int | None,
    step: float,
    nyquist_margin: float,
    whiten: bool,
    tls: bool,
    n_signal: int,
) -> _GroupResult:
    """Hankel DMD on per-channel increment series sharing one shift operator.

    ``incs`` are (m_b, n_b - 1) increment arrays (eq. 28), one per block.
    The (d, C) snapshot matrices are never formed: see :func:`_snapshot_factor`.
    """
    f_fac, n_cols, floor = _snapshot_factor(incs, d)
    m1, m2 = f_fac[:, :d].T, f_fac[:, 1:].T  # X = M1 Q^T, X' = M2 Q^T
    if whiten:
        m1, m2 = _whiten(m1), _whiten(m2)
        # ||L^-1|| = 1 / sqrt(lambda_min(tridiag(-1, 2, -1))) bounds how far
        # whitening lifts the unresolved singular values.
        floor /= 2.0 * math.sin(math.pi / (2.0 * (d + 1)))
    # X = U S (Q W)^T with M1 = U S W^T, and X' V = M2 W.  With TLS only S is
    # used (for the rank): U and W come from the projected M1 below.
    if tls:
        s = _svd(m1, compute_uv=False)
    else:
        u, s, wt = _svd(m1)
    if rank is None:
        rel_floor = max(RANK_FLOOR, floor / s[0]) if s.size and s[0] > 0 else RANK_FLOOR
        r = gavish_donoho_rank(s, (d, n_cols), n_signal=n_signal, floor=rel_floor)
    else:
        r = min(rank, int(np.count_nonzero(s > 0)))
    if r == 0:
        return _GroupResult(np.zeros(0), np.zeros(0), 0, d, s)
    if tls:
        # Noise in X biases least-squares DMD towards over-damping.  Projecting
        # X and X' onto the leading r right singular vectors of [X; X'] makes
        # the fit total-least-squares (Hemati et al. 2017); noise-free data
        # already lie in that subspace, so exact eigenvalues are unchanged.
        _, _, vt_aug = _svd(np.vstack([m1, m2]))
        proj = vt_aug[:r].T @ vt_aug[:r]
        m1, m2 = m1 @ proj, m2 @ proj
        u, s_p, wt = _svd(m1)
    else:
        s_p = s
    a_r = (u[:, :r].T @ m2 @ wt[:r].T) / s_p[:r]  # U_r^T X' V_r S_r^-1
    lam = _eigvals(a_r)
    pairs = _stable_pairs(lam, step, nyquist_margin)
    return _GroupResult(pairs[:, 0], pairs[:, 1], r, d, s)


def _paper_dmd(incs: list[FloatArray], j: int, step: float, nyquist_margin: float) -> _GroupResult:
    """Literal eq. 29-31: state of all m channels over j delays, D by lstsq.

    ``incs`` are (m, n-1) increment arrays (eq. 28), one per block.
    """
    zs, zps = [], []
    for zb in incs:
        n_z = zb.shape[1]
        # eq. 29: z_k = [zbar_k; zbar_{k+1}; ...; zbar_{k+j-1}]
        state = np.vstack([zb[:, i : n_z - j + 1 + i] for i in range(j)])
        zs.append(state[:, :-1])
        zps.append(state[:, 1:])
    z, zp = np.hstack(zs), np.hstack(zps)
    # eq. 30 in the least-squares sense: Z^T D^T = Z'^T, by an orthogonal factorisation.
    dt_, _, rank, s = scipy.linalg.lstsq(z.T, zp.T)
    lam = scipy.linalg.eigvals(dt_.T)
    pairs = _stable_pairs(lam, step, nyquist_margin)
    return _GroupResult(pairs[:, 0], pairs[:, 1], int(rank), j, np.asarray(s, dtype=np.float64))


def _merge(groups: list[FloatArray], tol: float) -> FloatArray:
    """Merge (p_g, 2) candidate sets from different steps: close poles are averaged.

    Only poles from *different* steps are merged: within one step the DMD
    eigenvalues are distinct estimates and must stay apart.
    """
    if len(groups) == 1:  # one step: nothing to merge (the mean of one pole is itself)
        return np.array(groups[0], dtype=np.float64).reshape(-1, 2)
    merged: list[list[FloatArray]] = []  # members, each (sigma, omega)
    owners: list[set[int]] = []
    for g, cand in enumerate(groups):
        for sw in cand:
            s = complex(-sw[0], sw[1])
            best, best_dist = -1, math.inf
            for i, members in enumerate(merged):
                if g in owners[i]:
                    continue
                c = np.mean(members, axis=0)
                sc = complex(-c[0], c[1])
                dist = abs(s - sc) / max(abs(s), abs(sc))
                if dist < best_dist:
                    best, best_dist = i, dist
            if best >= 0 and best_dist <= tol:
                merged[best].append(sw)
                owners[best].add(g)
            else:
                merged.append([sw])
                owners.append({g})
    if not merged:
        return np.zeros((0, 2))
    return np.array([np.mean(m, axis=0) for m in merged])


def displacement_energy(
    blocks: Sequence[tuple[FloatArray, FloatArray]],
    sigma: FloatArray,
    omega: FloatArray,
) -> FloatArray:
    """Energy of each pair's contribution in a joint least-squares fit (eq. 2-5).

    Args:
        blocks: ``(t_b, Y_b)`` with ``t_b`` (n_b,) uniform and ``Y_b`` (m_b, n_b).
        sigma, omega: (p,) candidate poles.

    Returns:
        (p,) ``sum_b T_b sum_c sum_t (R_c,sin q_sin(t) + R_c,cos q_cos(t))^2``,
        where ``R`` solves ``Y_b = R Q_b`` (eq. 4) in the least-squares sense
        with ``Q_b`` the basis ``[1, e^{-sigma t} sin wt, e^{-sigma t} cos wt, ...]``.
    """
    p = sigma.shape[0]
    energy = np.zeros(p)
    for t, y in blocks:
        # Local time: same span per pair (it only rescales the pair), no underflow.
        tau = t - t[0]
        step = float(tau[-1] / (tau.shape[0] - 1))
        q = step_basis(tau, sigma, omega).T
        # Unit columns: lstsq's cutoff is relative, and fast modes have tiny columns.
        norms = np.linalg.norm(q, axis=0)
        norms[norms == 0] = 1.0
        qn = q / norms
        coef = _lstsq(qn, y.T)  # (1 + 2p, m)
        a, b = coef[1::2], coef[2::2]  # (p, m)
        cross = np.einsum("ti,ti->i", qn[:, 1::2], qn[:, 2::2])  # <sin_q, cos_q>
        energy += step * np.sum(a**2 + 2 * cross[:, None] * a * b + b**2, axis=1)
    return energy


# --------------------------------------------------------------------------- #
# public entry point
# --------------------------------------------------------------------------- #


def _check_int(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def initial_estimate(
    t: ArrayLike | Sequence[tuple[ArrayLike, ArrayLike]],
    Y: ArrayLike | None = None,  # noqa: N803 - the paper's name for the data matrix
    n_pairs: int | None = None,
    *,
    delays: int | None = None,
    rank: int | None = None,
    method: Literal["hankel", "paper"] = "hankel",
    nyquist_margin: float = NYQUIST_MARGIN,
    merge_tol: float = MERGE_TOL,
    whiten: bool = True,
    tls: bool = True,
) -> InitialEstimate:
    """Estimate shared ``sigma_k``, ``omega_k`` from data (Appendix B, eq. 28-31).

    Args:
        t: (n,) uniformly spaced sample times, or a non-empty list of blocks
            ``[(t_b, Y_b), ...]`` (then leave ``Y`` as None), each block on its
            own uniform grid; blocks may differ in step, length and number of
            channels but share the poles.
        Y: (m, n) data, one row per channel (a 1-D array is one channel).
        n_pairs: number of damped-sinusoid pairs wanted (>= 1).
        delays: ``"hankel"``: number of delays ``d`` per channel (>= 2 n_pairs;
            default ``max(4 n_pairs, min((n - 1) // 2, 400))``).  ``"paper"``:
            the ``j`` of eq. 29 (default ``n_pairs``, as in Table 6).
        rank: ``"hankel"`` only: SVD truncation rank (default: Gavish-Donoho
            threshold with relative floor 1e-10).  Needs ``rank >= 2 n_pairs``
            to return ``n_pairs`` pairs.
        method: ``"hankel"`` (robust, default) or ``"paper"`` (literal eq. 29-30).
        nyquist_margin: eigenvalues with angle ``>= pi (1 - nyquist_margin)``
            are discarded (their frequency is not resolved by the sampling).
        merge_tol: relative distance in ``s`` below which poles estimated from
            blocks with different steps are merged.
        whiten: ``"hankel"`` only: prewhiten the increment snapshots for white
            measurement noise before the SVD (see module docstring); the
            reported singular values are then those of ``L^-1 X``.
        tls: ``"hankel"`` only: total-least-squares DMD (de-biased for noise,
            see module docstring); False gives plain projected DMD.

    Returns:
        :class:`InitialEstimate` with ``sigma``, ``omega`` (increasing omega) of
        the ``n_pairs`` candidates carrying most displacement energy; fewer,
        with a note in ``warnings``, when fewer stable complex pairs exist.

    Raises:
        ValueError: for unusable input (non-finite values, non-increasing or
            non-uniform ``t``, inconsistent shapes, too few samples, constant
            channels, bad ``n_pairs``/``delays``/``rank``/``method``).
    """
    if n_pairs is None:
        raise ValueError("n_pairs is required")
    n_pairs = _check_int(n_pairs, "n_pairs", 1)
    if method not in ("hankel", "paper"):
        raise ValueError(f"method must be 'hankel' or 'paper', got {method!r}")
    if delays is not None:
        delays = _check_int(delays, "delays", 1)
    if rank is not None:
        if method == "paper":
            raise ValueError("rank= applies to method='hankel' only; 'paper' uses full lstsq")
        rank = _check_int(rank, "rank", 1)
    if not 0.0 <= nyquist_margin < 1.0:
        raise ValueError(f"nyquist_margin must be in [0, 1), got {nyquist_margin!r}")
    if not merge_tol >= 0.0:
        raise ValueError(f"merge_tol must be >= 0, got {merge_tol!r}")

    blocks = _parse_blocks(t, Y)
    return _estimate(blocks, n_pairs, delays, rank, method, nyquist_margin, merge_tol, whiten, tls)


def estimate_checked(
    blocks: Sequence[tuple[FloatArray, FloatArray]], n_pairs: int
) -> InitialEstimate:
    """:func:`initial_estimate` with its defaults, on blocks already checked by
    :func:`expfit.validate.validate_block` with ``uniform=True`` (as :func:`expfit.fit`
    does): the same result, without checking the data a second time."""
    n_pairs = _check_int(n_pairs, "n_pairs", 1)
    labelled = [
        _Block(
            t=t,
            y=y,
            step=float((t[-1] - t[0]) / (t.shape[0] - 1)),
            label=f"block {b}: " if len(blocks) > 1 else "",
        )
        for b, (t, y) in enumerate(blocks)
    ]
    return _estimate(labelled, n_pairs, None, None, "hankel", NYQUIST_MARGIN, MERGE_TOL, True, True)


def _estimate(
    blocks: list[_Block],
    n_pairs: int,
    delays: int | None,
    rank: int | None,
    method: str,
    nyquist_margin: float,
    merge_tol: float,
    whiten: bool,
    tls: bool,
) -> InitialEstimate:
    """:func:`initial_estimate` on validated blocks and arguments."""
    groups = _group_by_step(blocks)
    notes: list[str] = []

    results: list[_GroupResult] = []
    for g in groups:
        step = g[0].step
        shortest = min(g, key=lambda b: b.t.shape[0])
        n_min_have = shortest.t.shape[0]
        incs = [np.diff(b.y, axis=1) for b in g]  # eq. 28: removes R_0
        if method == "hankel":
            if delays is None:
                d = max(4 * n_pairs, min((n_min_have - 1) // 2, MAX_DEFAULT_DELAYS))
            else:
                d = delays
                if d < 2 * n_pairs:
                    raise ValueError(
                        f"delays={d} is too few for n_pairs={n_pairs}: method='hankel' needs "
                        f"delays >= 2 * n_pairs = {2 * n_pairs}"
                    )
        else:
            d = n_pairs if delays is None else delays
            m_set = {b.y.shape[0] for b in g}
            if len(m_set) > 1:
                raise ValueError(
                    f"method='paper' stacks all channels into one state (eq. 29): blocks with "
                    f"step T={step:g} must have the same number of channels, got {sorted(m_set)}"
                )
            m = m_set.pop()
            if m * d < 2 * n_pairs:
                raise ValueError(
                    f"method='paper' with {m} channels and delays={d} has a state of dimension "
                    f"{m * d} < 2 * n_pairs = {2 * n_pairs}; increase delays"
                )
        need = d + 2 * n_pairs + 1
        if n_min_have < need:
            raise ValueError(
                f"{shortest.label}need at least {need} samples for n_pairs={n_pairs} with "
                f"delays={d} (method={method!r}), got {n_min_have}"
            )
        if method == "hankel":
            if rank is not None and rank > d:
                raise ValueError(f"rank={rank} exceeds the number of delays d={d}")
            res = _hankel_dmd(incs, d, rank, step, nyquist_margin, whiten, tls, 2 * n_pairs)
        else:
            res = _paper_dmd(incs, d, step, nyquist_margin)
        results.append(res)

    if rank is not None and rank < 2 * n_pairs:
        notes.append(
            f"rank={rank} < 2 * n_pairs = {2 * n_pairs}: at most {rank // 2} pairs can be found"
        )

    cand = _merge([np.column_stack([r.sigma, r.omega]) for r in results], merge_tol)
    # The shared w must be below every block's Nyquist frequency, or it aliases there.
    nyq = math.pi / max(g[0].step for g in groups)
    alias = cand[:, 1] >= nyq * (1.0 - nyquist_margin)
    if np.any(alias):
        notes.append(
            f"dropped {int(alias.sum())} pole pair(s) with omega >= pi/T = {nyq:.6g} rad/s of "
            f"the coarsest step: they alias in that block"
        )
        cand = cand[~alias]

    if cand.shape[0]:
        energy = displacement_energy([(b.t, b.y) for b in blocks], cand[:, 0], cand[:, 1])
        total = float(energy.sum())
        share = energy / total if total > 0 else np.full(energy.shape, 1.0 / energy.size)
        order = np.argsort(-share, kind="stable")
        cand, share = cand[order], share[order]
    else:
        share = np.zeros(0)
    k = min(n_pairs, cand.shape[0])
    selected = np.zeros(cand.shape[0], dtype=bool)
    selected[:k] = True
    if k < n_pairs:
        ranks = ", ".join(str(r.rank) for r in results)
        notes.append(
            f"found only {k} stable complex pole pair(s) (0 < omega < pi/T), fewer than "
            f"n_pairs={n_pairs}; returning {k} (rank used: {ranks}). Pass a larger rank= or "
            f"delays=, or ask for fewer pairs"
        )
    chosen = cand[:k]
    by_omega = np.argsort(chosen[:, 1], kind="stable")
    chosen = chosen[by_omega]
    if method == "hankel" and k:
        # A delay window much shorter than the slowest period makes its delay
        # vectors nearly collinear: the mode sinks into the noise (oversampling).
        w_min = float(chosen[0, 1])
        for g, res in zip(groups, results, strict=True):
            window = res.delays * g[0].step
            if window < math.pi / w_min:
                notes.append(
                    f"step T={g[0].step:g}: the delay window d*T = {window:.3g} s is shorter "
                    f"than half the slowest period ({math.pi / w_min:.3g} s); the record is "
                    f"oversampled for these modes: decimate it (Y[:, ::q]) or pass larger "
                    f"delays="
                )

    def ro(a: np.ndarray) -> np.ndarray:
        a = np.array(a)
        a.setflags(write=False)  # frozen result: arrays too
        return a

    return InitialEstimate(
        sigma=ro(chosen[:, 0]),
        omega=ro(chosen[:, 1]),
        candidates=Candidates(
            sigma=ro(cand[:, 0]),
            omega=ro(cand[:, 1]),
            energy_share=ro(share),
            selected=ro(selected),
        ),
        rank=tuple(r.rank for r in results),
        delays=tuple(r.delays for r in results),
        singular_values=tuple(ro(r.singular_values) for r in results),
        steps=tuple(g[0].step for g in groups),
        method=method,
        warnings=tuple(notes),
    )
