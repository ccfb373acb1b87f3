"""Rank-one residues: the modal model of a reciprocal system with collocated inputs.

A linear system ``x' = A x + B u``, ``y = C x`` with distinct poles has the
residue matrix ``(C v_k)(w_k^T B)`` at pole ``p_k``: rank one.  When every
input acts at a point whose response is also recorded (a force at B_i, the
displacement at B_i) and the system is reciprocal (H symmetric, eq. 11), the
residue matrix of mode k is symmetric too::

    R_k[o, i] = psi_k[o] psi_k[i],        psi_k in C^P  (P points)

(the complex modal participation, scaled).  :func:`expfit.fit` with free
residues gives every channel (o, i) its own coefficient row: 2 real numbers
per channel and pair instead of 2 per *point* and pair.  On 16 channels of
four points that is 32 against 8 per pair, and the 24 extra parameters per
pair fit noise: variable projection is the maximum-likelihood estimate only of
the model it is given.  A minimal state-space realisation (ERA, Ho-Kalman)
imposes rank one implicitly, which is why it beats free residues on noisy
records; this module imposes it explicitly, inside the least squares.

The refinement (:func:`refine_rank_one`) starts from a free-residue fit at the
same order: its poles, and per pair the best symmetric rank-one part of its
residue matrix (Takagi's factorisation; entries of channels not recorded are
completed by alternating projection).  Then Levenberg-Marquardt over
``(sigma, omega, psi)`` with the remaining *linear* terms eliminated by
variable projection: the static term ``d_c u(t)`` (tied like the free fit),
and the residual pairs (:func:`expfit.residual_pairs`), which keep free
residues and their poles (held at the free fit's): a pair at omega ~ 0 or pi/T
is the sampled trace of several modes above the band, not one mode, and its
residue matrix has no rank to impose.  A pair whose free residues are far from
rank one (a cluster of close modes fitted as one, :func:`rank_one_consistent`)
keeps free residues too.

The free model nests the rank-one one, so their costs test the rank-one
hypothesis: ``(RSS_1 - RSS_free) / s^2_free`` is chi-square with as many
degrees of freedom as parameters saved (a likelihood-ratio test under white
noise).  On a real or a noise-free record the residual is partly model error
(truncated modes, the force's errors), which the free model fits better with
its extra parameters, so the test alone would reject rank one where its poles
are still the better ones.  Rank one is therefore rejected only where its extra
residual is significant at :data:`REJECT_ALPHA` *and* material, above
:data:`REJECT_EXCESS_RMS` of the data's RMS (a non-reciprocal rig, repeated
poles, a nonlinearity).  Then, or when the refinement does not converge, the
free fit is returned with :attr:`~expfit.FitFlag.RANK_ONE_REJECTED`: a fit is
never made worse silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import chi2

from expfit._numerics import in_numerics
from expfit.diagnostics import (
    FULL_COVARIANCE_MAX,
    RANK_RTOL,
    flags_and_warnings,
    residual_pair_mask,
    residual_pairs,
)
from expfit.problem import Problem, build_problem
from expfit.projection import block_basis, from_physical, to_physical
from expfit.result import FitResult
from expfit.solver import LevenbergMarquardt, levenberg_marquardt_linearised
from expfit.status import FitFlag, SolverStatus
from expfit.stepbasis import step_coefficients

REJECT_ALPHA = 1e-3
"""Significance level of the likelihood-ratio test against the free residues."""

PAIR_MISFIT_MAX = 0.05
"""A pair is left free only where its residues' misfit to rank one is significant *and*
above this fraction of their norm: a second mode within the pair (a cluster of close
modes fitted as one) with at least 5 % of the first's residue; below, it is noise or
model error of a single mode."""

REJECT_EXCESS_RMS = 2e-3
"""Rank one is rejected only where its extra residual is also material: an RMS above this
fraction of the data's RMS.  On the test system of ``tests/test_expfit_rank_one.py`` a
5 % non-reciprocity is rejected; one of 1 % is not (its misfit is below this bound)."""

_COMPLETION_SWEEPS = 30


@dataclass(frozen=True)
class _Layout:
    """Static description of the rank-one model (hashable: part of the compiled key)."""

    outputs: tuple[int, ...]  # (m,) response point of each channel
    inputs: tuple[int, ...]  # (m,) input point of each channel
    n_points: int
    shaped: tuple[int, ...]  # pairs with rank-one residues (solver order)
    free: tuple[int, ...]  # pairs with free residues
    held: tuple[int, ...]  # free pairs whose sigma, omega stay fixed (residual pairs)
    static_term: bool

    @property
    def n_pairs(self) -> int:
        return len(self.shaped) + len(self.free)

    @property
    def moving(self) -> tuple[int, ...]:
        """Pairs whose sigma, omega are parameters, in pair order."""
        return tuple(k for k in range(self.n_pairs) if k not in self.held)

    @property
    def n_nonlinear(self) -> int:
        return 2 * len(self.moving) + 2 * self.n_points * len(self.shaped)

    @property
    def n_linear(self) -> int:
        """Linear coefficients per group: the free pairs' (Re, Im) and the static term."""
        return 2 * len(self.free) + int(self.static_term)


def check_points(points: Sequence[Sequence[int]], n_channels: int) -> tuple[tuple[int, int], ...]:
    """Validated ``(response point, input point)`` per channel; every point used."""
    pts = [tuple(int(v) for v in p) for p in points]
    if len(pts) != n_channels:
        raise ValueError(
            f"points gives {len(pts)} (response, input) pairs for {n_channels} channels: "
            "give one per channel, in channel order"
        )
    for c, p in enumerate(pts):
        if len(p) != 2 or min(p) < 0:
            raise ValueError(
                f"points[{c}] = {points[c]!r}: need (response point, input point), "
                "two non-negative integers"
            )
    n_points = 1 + max(max(p) for p in pts)
    used = {v for p in pts for v in p}
    missing = sorted(set(range(n_points)) - used)
    if missing:
        raise ValueError(
            f"points never names point(s) {missing}: number the points 0..P-1 without gaps"
        )
    return tuple(pts)  # type: ignore[return-value]


def _layout(
    points, n_pairs: int, free_mask: np.ndarray, held_mask: np.ndarray, static_term: bool
) -> _Layout:
    free = tuple(int(k) for k in np.flatnonzero(free_mask | held_mask))
    shaped = tuple(k for k in range(n_pairs) if k not in free)
    return _Layout(
        outputs=tuple(p[0] for p in points),
        inputs=tuple(p[1] for p in points),
        n_points=1 + max(max(p) for p in points),
        shaped=shaped,
        free=free,
        held=tuple(int(k) for k in np.flatnonzero(held_mask)),
        static_term=bool(static_term),
    )


def _split(x: jax.Array, held_uv: jax.Array, lay: _Layout, sigma_max):
    """x, held (u, v) -> (sigma_s, omega_s) of all pairs (solver order), psi (P, k1) complex."""
    j, nm = lay.n_pairs, len(lay.moving)
    moving, held = np.asarray(lay.moving, int), np.asarray(lay.held, int)
    nh = held.size
    u = jnp.zeros(j).at[moving].set(x[:nm]).at[held].set(held_uv[:nh])
    v = jnp.zeros(j).at[moving].set(x[nm : 2 * nm]).at[held].set(held_uv[nh:])
    sigma_s, omega_s = to_physical(jnp.concatenate([u, v]), 1.0, sigma_max)
    k1 = len(lay.shaped)
    n = lay.n_points * k1
    psi = (x[2 * nm : 2 * nm + n] + 1j * x[2 * nm + n :]).reshape(lay.n_points, k1)
    return sigma_s, omega_s, psi


def _linear_columns(Phi: jax.Array, lay: _Layout) -> jax.Array | None:
    """The free pairs' (Re g, Im g) and the static column per block, (B, n, q)."""
    cols = [c for k in lay.free for c in (2 * k, 2 * k + 1)]
    if lay.static_term:
        cols.append(Phi.shape[2] - 1)
    return Phi[:, :, np.asarray(cols, dtype=int)] if cols else None


def _project(R: jax.Array, L: jax.Array | None, problem: Problem):
    """Each group's rows of R (m, n, ...) off its linear columns; the coefficients (U, q, ...).

    A group stacks its members' rows (ties share the coefficients), as in
    :func:`expfit.projection._solve` for several grids.
    """
    d = problem.data
    if L is None:
        return R, None
    mm = d["member_mask"]
    A = L[d["block"][d["members"]]] * mm[:, :, None, None]  # (U, G, n, q)
    extra = R.shape[2:]
    rhs = R[d["members"]] * mm.reshape(*mm.shape, *([1] * (1 + len(extra))))  # (U, G, n, ...)
    U, G, n, q = A.shape
    Q1, Rt = jnp.linalg.qr(A.reshape(U, G * n, q))
    rhs = rhs.reshape(U, G * n, -1)
    proj = jnp.einsum("ukq,ukc->uqc", Q1, rhs)
    theta = jax.vmap(lambda Rm, c: jax.scipy.linalg.solve_triangular(Rm, c, lower=False))(Rt, proj)
    res = rhs - jnp.einsum("ukq,uqc->ukc", Q1, proj)
    res = res.reshape(U, G, n, *extra)[d["group"], d["slot"]]
    return res, theta.reshape(U, q, *extra)


def _linearise(x: jax.Array, held_uv: jax.Array, problem: Problem, lay: _Layout):
    """(cost, R, Q^T r) of the projected residual with Kaufman's Jacobian, and more.

    Model of channel c (block b, points o, i): ``f_c = Re(sum_k C_ck g_bk) + L_b theta``
    with ``C_ck = psi_k[o] psi_k[i]`` for shaped pairs and the projected linear terms
    (free pairs, static) ``L_b theta_group(c)``.  Kaufman's Jacobian is
    ``J = -P_L df/dx`` at the optimal theta (the part through dL/dx dropped; J^T r
    stays exact, so the stationary points are those of the projected cost), and
    df/dx is analytic: ``dg/dsigma`` from one forward tangent of the basis
    (:func:`expfit.projection.block_basis`), ``dg/domega = -i dg/dsigma``
    (``g`` analytic in its pole), and ``dC/dpsi_k[q] = [q = o] psi_k[i] + [q = i] psi_k[o]``.
    Returns the factors and ``(r (m, n), theta, D (m, n, P), L)`` at x.
    """
    d = problem.data
    j = lay.n_pairs
    sigma_s, omega_s, psi = _split(x, held_uv, lay, problem.sigma_max)
    Phi, dPhi = jax.jvp(
        lambda s: block_basis(problem, s, omega_s), (sigma_s,), (jnp.ones_like(sigma_s),)
    )
    g = Phi[:, :, 0 : 2 * j : 2] + 1j * Phi[:, :, 1 : 2 * j : 2]  # (B, n, j)
    gs = dPhi[:, :, 0 : 2 * j : 2] + 1j * dPhi[:, :, 1 : 2 * j : 2]  # dg/dsigma
    gb, gsb = g[d["block"]], gs[d["block"]]  # (m, n, j)
    shaped, free = np.asarray(lay.shaped, int), np.asarray(lay.free, int)
    out, inp = np.asarray(lay.outputs), np.asarray(lay.inputs)
    # psi_lo psi_hi in one order for (o, i) and (i, o): reciprocal channels bit-identical
    lo, hi = np.minimum(out, inp), np.maximum(out, inp)
    coef1 = psi[lo] * psi[hi]  # (m, k1)
    mask = d["mask"][d["block"]]  # (m, n)
    model1 = jnp.real(jnp.einsum("mk,mnk->mn", coef1, gb[:, :, shaped]))
    L = _linear_columns(Phi, lay)
    r, theta = _project(((d["y"] - model1) * mask)[:, :, None], L, problem)
    r = r[:, :, 0]
    m = len(lay.outputs)
    C = jnp.zeros((m, j), complex).at[:, shaped].set(coef1)
    if lay.free:
        th = theta[:, :, 0][d["group"]]  # (m, q)
        C = C.at[:, free].set(th[:, 0 : 2 * free.size : 2] - 1j * th[:, 1 : 2 * free.size : 2])
    # df/d[sigma, omega] (m, n, j) each, through the sigmoid's chain rule
    chain_s = sigma_s * (1.0 - sigma_s / problem.sigma_max)
    chain_w = omega_s * (1.0 - omega_s)
    mv = np.asarray(lay.moving, int)  # held pairs' sigma, omega are not parameters
    Cg = C[:, None, mv] * gsb[:, :, mv]
    d_sigma = jnp.real(Cg) * chain_s[mv]
    d_omega = jnp.imag(Cg) * chain_w[mv]  # Re(C (-i) dg/dsigma) = Im(C dg/dsigma)
    # df/d psi_k[q]: (m, n, P, k1) complex a_cqk g_ck
    P = lay.n_points
    eye = jnp.eye(P)
    a = eye[out][:, :, None] * psi[inp][:, None, :] + eye[inp][:, :, None] * psi[out][:, None, :]
    ag = a[:, None, :, :] * gb[:, :, None, shaped]  # (m, n, P, k1)
    D = (
        jnp.concatenate(
            [
                d_sigma,
                d_omega,
                jnp.real(ag).reshape(m, -1, P * shaped.size),
                -jnp.imag(ag).reshape(m, -1, P * shaped.size),
            ],
            axis=2,
        )
        * mask[:, :, None]
    )
    J = -_project(D, L, problem)[0]  # (m, n, P_nl)
    nx = x.shape[0]
    Ra = jnp.linalg.qr(jnp.concatenate([J.reshape(-1, nx), r.reshape(-1, 1)], axis=1), mode="r")
    cost = 0.5 * jnp.sum(r * r)
    return (cost, Ra[:nx, :nx], Ra[:nx, nx]), (r, theta, D, L)


def _reported(z: jax.Array, held_uv: jax.Array, problem: Problem, lay: _Layout) -> jax.Array:
    """Physical ``[sigma, omega, per channel (Re r_ck, Im r_ck)_k, (d_c)]`` of (x, theta).

    ``z = [x, theta.ravel()]``; pairs in solver order.  The map whose Jacobian
    carries the covariance of ``z`` to the reported parameters.
    """
    d = problem.data
    j = lay.n_pairs
    nx = lay.n_nonlinear
    x, theta = z[:nx], z[nx:].reshape(-1, lay.n_linear) if lay.n_linear else None
    sigma_s, omega_s, psi = _split(x, held_uv, lay, problem.sigma_max)
    om = problem.omega_max
    modal = problem.y_scale * om / problem.u_scale
    m = len(lay.outputs)
    c = jnp.zeros((m, j), complex)
    lo = np.minimum(lay.outputs, lay.inputs)
    hi = np.maximum(lay.outputs, lay.inputs)
    c = c.at[:, np.asarray(lay.shaped, int)].set(psi[lo] * psi[hi])
    if lay.free:
        th = theta[d["group"]]
        a, b = th[:, 0 : 2 * len(lay.free) : 2], th[:, 1 : 2 * len(lay.free) : 2]
        c = c.at[:, np.asarray(lay.free, int)].set(a - 1j * b)
    r = 0.5 * c * modal  # r = c / 2 (expfit.basis), physical
    rows = [jnp.stack([r.real, r.imag], axis=-1).reshape(m, 2 * j)]
    if lay.static_term:
        rows.append(theta[d["group"]][:, -1:] * (problem.y_scale / problem.u_scale))
    return jnp.concatenate([sigma_s * om, omega_s * om, jnp.concatenate(rows, axis=1).ravel()])


@partial(jax.jit, static_argnames=("lay", "solver"))
def _solve(
    x0: jax.Array,
    held_uv: jax.Array,
    problem: Problem,
    lay: _Layout,
    solver: LevenbergMarquardt,
):
    """The solve and everything the result needs at its solution (one compiled call).

    Returns the report, the fitted curves (data units), the Jacobian of the
    unprojected model with respect to ``z = [x, theta]`` as its triangular factor (scaled,
    (P, P)), the
    Jacobian M of the reported parameters with respect to z, and their values.
    """
    d = problem.data
    n_res = int(np.prod(d["y"].shape))
    report = levenberg_marquardt_linearised(
        lambda x: _linearise(x, held_uv, problem, lay)[0], x0, solver, n_res
    )
    _, (r, theta, D, L) = _linearise(report.x, held_uv, problem, lay)
    m, n = d["y"].shape
    cols = [D.reshape(m * n, -1)]
    z = report.x
    if L is not None:
        U, q = theta.shape[0], theta.shape[1]
        Lc = L[d["block"]] * d["mask"][d["block"]][:, :, None]  # (m, n, q)
        onehot = jax.nn.one_hot(d["group"], U)  # (m, U)
        cols.append(jnp.einsum("mnq,mu->mnuq", Lc, onehot).reshape(m * n, U * q))
        z = jnp.concatenate([report.x, theta[:, :, 0].ravel()])
    # the triangular factor only: its SVD is that of J (P x P instead of m n x P)
    RJ = jnp.linalg.qr(jnp.concatenate(cols, axis=1), mode="r")
    M = jax.jacfwd(_reported)(z, held_uv, problem, lay)
    fitted = (d["y"] - r) * problem.y_scale
    return report, fitted, RJ, M, _reported(z, held_uv, problem, lay)


def _rank_one_start(C: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """psi with psi psi^T the best symmetric rank-one fit of the observed entries of C.

    Missing entries are completed by alternating projection (fill, factor,
    refill); the factor is Takagi's: for ``C = U S V^H`` symmetric,
    ``psi = sqrt(s_1) e^{i theta} u_1`` with the phase from ``u_1^H C conj(u_1)``.
    """
    M = np.where(observed, C, 0.0)
    psi = np.zeros(C.shape[0], complex)
    for _ in range(_COMPLETION_SWEEPS if not observed.all() else 1):
        U, S, _ = np.linalg.svd(0.5 * (M + M.T))
        u = U[:, 0]
        phase = np.conj(u) @ M @ np.conj(u)
        psi = np.sqrt(S[0]) * np.exp(0.5j * np.angle(phase)) * u
        M = np.where(observed, C, np.outer(psi, psi))
    return psi


def _start(fit: FitResult, problem: Problem, lay: _Layout) -> tuple[np.ndarray, np.ndarray]:
    """x0 = [u, v of the moving pairs, Re psi, Im psi] and the held pairs' [u, v] (scaled).

    Poles from the free fit, psi from the rank-one part of its residues.
    """
    om = float(problem.omega_max)
    sig_max = float(problem.sigma_max)
    modal = float(problem.y_scale) * om / float(problem.u_scale)
    uv = np.asarray(from_physical(fit.sigma / om, fit.omega / om, 1.0, sig_max))
    c = 2.0 * np.asarray(fit.residues, complex) / modal  # (m, j), scaled coefficients
    P = lay.n_points
    psi = np.zeros((P, len(lay.shaped)), complex)
    for col, k in enumerate(lay.shaped):
        S = np.zeros((P, P), complex)
        count = np.zeros((P, P))
        for ch, (o, i) in enumerate(zip(lay.outputs, lay.inputs, strict=True)):
            S[o, i] += c[ch, k]
            count[o, i] += 1
            if o != i:
                S[i, o] += c[ch, k]
                count[i, o] += 1
        observed = count > 0
        psi[:, col] = _rank_one_start(np.where(observed, S / np.maximum(count, 1), 0.0), observed)
    u, v = uv[: fit.n_pairs], uv[fit.n_pairs :]
    mv, hd = list(lay.moving), list(lay.held)
    x0 = np.concatenate([u[mv], v[mv], psi.real.ravel(), psi.imag.ravel()])
    return x0, np.concatenate([u[hd], v[hd]])


def rank_one_consistent(
    fit: FitResult, points: Sequence[Sequence[int]], alpha: float = REJECT_ALPHA
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pair: are its free residues a symmetric rank-one matrix within their errors?

    A pair of a free fit can stand for several modes (a cluster of close modes
    fitted as one, as the four wheel hops of a car are at a low order); its
    residue matrix then has rank above one, and forcing rank one moves it.  The
    test: the best rank-one fit ``psi psi^T`` of the pair's distinct entries
    ``(o, i)``, ``o <= i`` (tied channels are one entry), and
    ``chi^2 = sum |M_oi - psi_o psi_i|^2 / se^2`` (real and imaginary parts, the
    standard errors of the free fit) against its chi-square quantile with
    ``2 (entries - P)`` degrees of freedom.  With model error in the residual (a
    real record) the test alone flags single modes too, so a pair counts as
    inconsistent only where also the relative misfit ``||M - psi psi^T|| / ||M||``
    exceeds :data:`PAIR_MISFIT_MAX`.

    Returns:
        (consistent (j,) bool, chi2 (j,), misfit (j,)); every pair consistent when the
        free fit has no joint covariance or too few entries to test.
    """
    pts = check_points(points, fit.n_channels)
    j = fit.n_pairs
    cov = fit.covariance_full
    P = 1 + max(max(p) for p in pts)
    entries: dict[tuple[int, int], int] = {}
    for c, (o, i) in enumerate(pts):
        entries.setdefault((min(o, i), max(o, i)), c)
    dof = 2 * (len(entries) - P)
    if cov is None or dof <= 0:
        return np.ones(j, bool), np.zeros(j), np.zeros(j)
    q = 2 * j + int(bool(fit.constraints.get("static_term")))
    var = np.diag(cov)
    stats, misfit = np.zeros(j), np.zeros(j)
    for k in range(j):
        S = np.zeros((P, P), complex)
        seen = np.zeros((P, P), bool)
        for (o, i), c in entries.items():
            S[o, i] = S[i, o] = fit.residues[c, k]
            seen[o, i] = seen[i, o] = True
        psi = _rank_one_start(S, seen)
        size = 0.0
        for (o, i), c in entries.items():
            e = S[o, i] - psi[o] * psi[i]
            base = 2 * j + c * q + 2 * k
            v_re, v_im = var[base], var[base + 1]
            if v_re <= 0 or v_im <= 0:
                return np.ones(j, bool), np.zeros(j), np.zeros(j)
            stats[k] += e.real**2 / v_re + e.imag**2 / v_im
            misfit[k] += abs(e) ** 2
            size += abs(S[o, i]) ** 2
        misfit[k] = np.sqrt(misfit[k] / size) if size > 0 else 0.0
    consistent = (stats <= chi2.ppf(1.0 - alpha, dof)) | (misfit <= PAIR_MISFIT_MAX)
    return consistent, stats, misfit


@in_numerics
def refine_rank_one(
    fit: FitResult,
    points: Sequence[Sequence[int]],
    *,
    free_pairs: np.ndarray | None = None,
    solver: LevenbergMarquardt = LevenbergMarquardt(max_iterations=200),
) -> FitResult:
    """Refit ``fit`` with symmetric rank-one residues per pair (see module docstring).

    Args:
        fit: a free-residue :class:`FitResult` (its order, data, inputs, static
            term and ties are kept; ``zero_initial_velocity`` is not supported).
        points: ``(response point, input point)`` of every channel, points
            numbered 0..P-1: channel c's residue of pair k is
            ``psi_k[o_c] psi_k[i_c]``.
        free_pairs: (j,) mask (pairs ordered by omega) of pairs that keep free
            residues; default: the pairs whose free residues are not rank one within
            their errors (:func:`rank_one_consistent`).  The residual pairs
            (:func:`expfit.residual_pairs`) always keep free residues, and their
            sigma, omega stay at the free fit's values (held: poorly determined
            nuisance terms of the modes above the band, they have zero variance here).
        solver: the Levenberg-Marquardt settings (full Jacobian route).

    Returns:
        The rank-one :class:`FitResult` (``constraints["residues"] ==
        "rank_one"``, the free fit's poles and costs in ``info["free_residues"]``),
        or ``fit`` itself with :attr:`FitFlag.RANK_ONE_REJECTED` where the data
        reject rank one or the refinement does not converge.
    """
    if fit.constraints.get("zero_initial_velocity"):
        raise ValueError(
            "rank-one residues with zero_initial_velocity=True are not supported: "
            "sum_k Re(psi_k psi_k^T) = 0 is not a linear constraint; drop one of them"
        )
    pts = check_points(points, fit.n_channels)
    j = fit.n_pairs
    held_mask = residual_pairs(fit)
    if free_pairs is None:
        free_mask = held_mask | ~rank_one_consistent(fit, pts)[0]
    else:
        free_mask = np.asarray(free_pairs, bool)
        if free_mask.shape != (j,):
            raise ValueError(
                f"free_pairs must be a mask of the {j} pairs, got shape {free_mask.shape}"
            )
        free_mask = free_mask | held_mask
    if free_mask.all():
        return _rejected(
            fit, "no pair has rank-one residues within its errors (or all are residual pairs)"
        )
    static = bool(fit.constraints["static_term"])
    blocks = list(zip(fit.times, fit.data, strict=True))
    problem = build_problem(
        blocks,
        j,
        tie_groups=fit.constraints.get("tie_groups", ()),
        static_term=static,
        inputs=fit.inputs,
    )
    lay = _layout(pts, j, free_mask, held_mask, static)
    x0, held_uv = _start(fit, problem, lay)
    report, fitted_all, RJ, M, z_rep = jax.device_get(_solve(x0, held_uv, problem, lay, solver))
    status = SolverStatus.parse(int(report.status))

    fitted, nrmse, r2, rss, start = [], [], [], 0.0, 0
    for tb, Yb in blocks:
        F = np.asarray(fitted_all)[start : start + Yb.shape[0], : tb.size]
        fitted.append(F)
        E2 = (Yb - F) ** 2
        ss = np.sum(E2, axis=1)
        rss += float(np.sum(E2))
        nrmse.append(np.sqrt(ss / tb.size) / np.ptp(Yb, axis=1))
        r2.append(1.0 - ss / np.sum((Yb - Yb.mean(axis=1, keepdims=True)) ** 2, axis=1))
        start += Yb.shape[0]
    n_obs = fit.n_observations
    n_params = lay.n_nonlinear + lay.n_linear * problem.structure.n_groups
    s2 = rss / max(n_obs - n_params, 1)

    # Likelihood-ratio test against the free residues (nested models, white noise).
    saved = fit.n_parameters - n_params
    s2_free = fit.noise_std**2
    statistic = (rss - 2.0 * fit.cost) / s2_free if s2_free > 0 else np.inf
    p_value = float(chi2.sf(statistic, saved)) if saved > 0 else 1.0
    y_rms = np.sqrt(sum(float(np.sum(Yb**2)) for _, Yb in blocks) / n_obs)
    excess = np.sqrt(max(rss - 2.0 * fit.cost, 0.0) / n_obs) / y_rms
    test = dict(
        # None where the free fit is exact (no noise variance to scale by): JSON has no inf
        statistic=float(statistic) if np.isfinite(statistic) else None,
        degrees_of_freedom=int(saved),
        p_value=p_value,
        alpha=REJECT_ALPHA,
        excess_rms=float(excess),
        excess_rms_max=REJECT_EXCESS_RMS,
    )
    if not status.converged:
        return _rejected(fit, f"the rank-one refinement did not converge ({status.message})", test)
    if p_value < REJECT_ALPHA and excess > REJECT_EXCESS_RMS:
        return _rejected(
            fit,
            f"the data reject rank-one residues (likelihood ratio {statistic:.4g} on "
            f"{saved} degrees of freedom, p = {p_value:.2g} < {REJECT_ALPHA:g}; extra "
            f"residual {100 * excess:.2g} % of the data RMS > {100 * REJECT_EXCESS_RMS:g} %)",
            test,
        )

    # Joint covariance of z = [x, theta] by the SVD of the scaled Jacobian, then to
    # the reported physical parameters through the Jacobian M of the map.
    # Columns scaled to unit norm first (as expfit.diagnostics does): sigma, omega and psi
    # columns differ in size by orders of magnitude without being dependent.
    RJ = np.asarray(RJ)
    colnorm = np.linalg.norm(RJ, axis=0)
    colnorm = np.where(colnorm > 0, colnorm, 1.0)
    _, S, Vt = np.linalg.svd(RJ / colnorm)
    keep = S > RANK_RTOL * S[0]
    rank_def = not bool(keep.all())
    W = Vt[keep].T / S[keep]
    cov_z = (W @ W.T) / np.outer(colnorm, colnorm) * (s2 / float(problem.y_scale) ** 2)
    M = np.asarray(M)
    cov_rep = M @ cov_z @ M.T

    # Reported parameters in solver order -> pairs ordered by omega.
    z_rep = np.asarray(z_rep)
    sig_sw, om_sw = z_rep[:j], z_rep[j : 2 * j]
    order = np.argsort(om_sw, kind="stable")
    m = fit.n_channels
    q = 2 * j + int(static)
    per = z_rep[2 * j :].reshape(m, q)
    lin = np.concatenate([np.stack([2 * order, 2 * order + 1], 1).ravel(), np.arange(2 * j, q)])
    per = per[:, lin]
    perm_nl = np.concatenate([order, j + order])
    perm = np.concatenate([perm_nl, (2 * j + np.arange(m)[:, None] * q + lin[None, :]).ravel()])
    cov_rep = cov_rep.take(perm, 0).take(perm, 1)
    sigma, omega = sig_sw[order], om_sw[order]
    residues = per[:, 0 : 2 * j : 2] + 1j * per[:, 1 : 2 * j : 2]
    d_static = per[:, -1].copy() if static else np.zeros(m)
    cov_nn = cov_rep[: 2 * j, : 2 * j]
    sigma_max = float(fit.info.get("sigma_max", problem.sigma_max * problem.omega_max))

    flags, warnings = flags_and_warnings(
        status=status,
        sigma=sigma,
        omega=omega,
        cov_nn=cov_nn,
        nrmse=np.concatenate(nrmse),
        omega_max=float(problem.omega_max),
        sigma_max=sigma_max,
        rank_deficient=rank_def,
    )
    new = {f for f in flags if f.disqualifying} - set(fit.flags)
    # a shaped pair pushed to a bound: it was not one mode (or not this one)
    pushed = residual_pair_mask(sigma, omega, float(problem.omega_max), sigma_max)
    if new or (pushed & ~free_mask[order]).any():
        what = ", ".join(sorted(f.name for f in new)) or "a shaped pair became a residual pair"
        return _rejected(fit, f"the rank-one fit is not admissible ({what})", test)
    info = dict(fit.info)
    info["free_residues"] = dict(
        sigma=np.asarray(fit.sigma, float).tolist(),
        omega=np.asarray(fit.omega, float).tolist(),
        cost=float(fit.cost),
        n_parameters=int(fit.n_parameters),
        likelihood_ratio=test,
    )
    constraints = dict(fit.constraints, residues="rank_one", points=[list(p) for p in pts])
    constraints["free_residue_pairs"] = [int(k) for k in np.flatnonzero(free_mask)]
    poles = -sigma + 1j * omega
    return FitResult(
        sigma=sigma,
        omega=omega,
        coefficients=step_coefficients(poles, residues, d_static),
        covariance=cov_nn,
        times=fit.times,
        data=fit.data,
        nrmse=np.concatenate(nrmse),
        r2=np.concatenate(r2),
        cost=0.5 * rss,
        noise_std=float(np.sqrt(s2)),
        n_observations=n_obs,
        n_parameters=int(n_params),
        solver=dict(
            method="levenberg-marquardt, rank-one residues",
            iterations=int(report.iterations),
            n_residual=int(report.n_residual),
            n_jacobian=int(report.n_jacobian),
            status=status.name,
            message=status.message,
            initial_cost=float(report.initial_cost) * float(problem.y_scale) ** 2,
            rank_deficient=rank_def,
        ),
        constraints=constraints,
        initial_sigma=fit.initial_sigma,
        initial_omega=fit.initial_omega,
        order_selection=fit.order_selection,
        warnings=warnings,
        info=info,
        residues=residues,
        static=d_static,
        inputs=fit.inputs,
        covariance_full=cov_rep if cov_rep.shape[0] <= FULL_COVARIANCE_MAX else None,
        flags=flags,
        fitted_curves=tuple(fitted),
    )


def _rejected(fit: FitResult, why: str, test: dict | None = None) -> FitResult:
    """``fit`` (free residues) with :attr:`FitFlag.RANK_ONE_REJECTED` and the reason."""
    info = dict(fit.info)
    info["rank_one_rejected"] = dict(reason=why, **(test or {}))
    return FitResult(
        **{
            **{f: getattr(fit, f) for f in fit.__dataclass_fields__},
            "flags": fit.flags | {FitFlag.RANK_ONE_REJECTED},
            "warnings": (*fit.warnings, f"free residues kept: {why}"),
            "info": info,
        }
    )
