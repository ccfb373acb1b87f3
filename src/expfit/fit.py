"""The one-line fit: ``expfit.fit(t, Y, n_pairs=3)``.

Pipeline: validate -> Appendix B initial estimate (eq. 28-31) -> variable
projection objective (eq. 4-5 with R eliminated) -> Levenberg-Marquardt ->
coefficients, Gauss-Newton covariance, diagnostics -> :class:`FitResult`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from expfit._numerics import in_numerics
from expfit.problem import Problem, build_problem
from expfit.projection import coefficients, physical_residual, residual
from expfit.result import FitResult
from expfit.solver import CONVERGED, STATUS_MESSAGES, LevenbergMarquardt, levenberg_marquardt
from expfit.validate import as_blocks, check_blocks, check_order, check_tie_groups

POOR_FIT_NRMSE = 0.05
"""A channel whose RMS residual exceeds this fraction of its range is flagged."""
RANK_RTOL = 1e-10
"""Relative singular value of the column-scaled Jacobian below which it is rank-deficient."""


@partial(jax.jit, static_argnames=("solver",))
def _solve(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    return levenberg_marquardt(lambda x: residual(x, problem), x0, solver)


@jax.jit
def _at_solution(x: jax.Array, problem: Problem):
    """Everything :func:`finish` needs from JAX, in one call (one dispatch, one transfer).

    Returns physical sigma, omega (solver order), coefficients R (m, 2j+1), the
    physical residual and its Jacobian w.r.t. ``[sigma, omega]``.
    """
    from expfit.projection import to_physical

    sigma, omega = to_physical(x, problem.omega_max)
    r = physical_residual(sigma, omega, problem)
    J = jax.jacfwd(lambda p: physical_residual(*jnp.split(p, 2), problem))(
        jnp.concatenate([sigma, omega])
    )
    return sigma, omega, coefficients(x, problem), r, J


@in_numerics
def fit(
    t,
    Y,
    n_pairs: int | str = 3,
    *,
    zero_initial_displacement: bool = False,
    zero_initial_velocity: bool = False,
    tie_groups: Sequence[Sequence[int]] = (),
    initial: tuple[Sequence[float], Sequence[float]] | None = None,
    solver: LevenbergMarquardt = LevenbergMarquardt(),
    max_pairs: int = 8,
) -> FitResult:
    """Fit one set of decay rates and frequencies shared by all channels (eq. 1-5).

    Args:
        t: (n,) sample times in s, or a list of per-block time grids.
        Y: (m, n) data, one row per channel, or a list of (m_b, n_b) blocks
            matching ``t`` (channels are numbered consecutively over blocks).
        n_pairs: number j of damped-oscillation pairs, or ``"auto"`` to choose
            it by BIC over admissible orders 1..``max_pairs`` (see
            :func:`expfit.order.select_order`).
        zero_initial_displacement: impose x_c(0) = 0 on every channel.
        zero_initial_velocity: impose x_c'(0) = 0 on every channel.
        tie_groups: sets of channels that share one coefficient row.
        initial: ``(sigma, omega)`` to start from instead of the Appendix B
            estimate (then the sampling need not be uniform).
        solver: the nonlinear least-squares solver and its tolerances.
        max_pairs: largest order tried by ``n_pairs="auto"``.

    Returns:
        :class:`FitResult` with ``.sigma`` and ``.omega`` ordered by omega.
    """
    if not (
        n_pairs == "auto"
        if isinstance(n_pairs, str)
        else isinstance(n_pairs, int | np.integer)
        and not isinstance(n_pairs, bool)
        and n_pairs >= 1
    ):
        raise ValueError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
    if initial is not None and n_pairs == "auto":
        raise ValueError(
            "initial=(sigma, omega) fixes the order: it cannot be combined with n_pairs='auto'"
        )
    blocks = as_blocks(t, Y)
    check_blocks(blocks, uniform=initial is None)
    tie_groups = check_tie_groups(blocks, tie_groups)
    options = dict(
        zero_initial_displacement=zero_initial_displacement,
        zero_initial_velocity=zero_initial_velocity,
        tie_groups=tie_groups,
        solver=solver,
    )
    if isinstance(n_pairs, str):
        if n_pairs != "auto":
            raise ValueError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
        from expfit.order import select_order

        return select_order(blocks, max_pairs=max_pairs, **options)
    return fit_blocks(blocks, int(n_pairs), initial=initial, **options)


def fit_blocks(
    blocks: list[tuple[np.ndarray, np.ndarray]],
    n_pairs: int,
    *,
    zero_initial_displacement: bool,
    zero_initial_velocity: bool,
    tie_groups: tuple[tuple[int, ...], ...],
    solver: LevenbergMarquardt,
    initial: tuple | None = None,
    estimate=None,
) -> FitResult:
    """:func:`fit` for a fixed order on validated blocks (inside the numerics context).

    ``estimate``: a precomputed :class:`~expfit.estimate.InitialEstimate` for
    ``n_pairs`` (order selection computes it anyway), used when ``initial`` is None.
    """
    problem = build_problem(
        blocks,
        n_pairs,
        tie_groups=tie_groups,
        zero_displacement=zero_initial_displacement,
        zero_velocity=zero_initial_velocity,
    )
    st = problem.structure
    check_order(blocks, n_pairs, st.n_free_per_row, st.n_groups)
    # transfer the data arrays once, not at every jitted call (scales stay Python floats)
    problem = Problem(
        jax.device_put(problem.data), problem.structure, problem.omega_max, problem.y_scale
    )

    notes: list[str] = []
    info: dict = {}
    if initial is None:
        from expfit.estimate import initial_estimate

        est = (
            estimate
            if estimate is not None
            else initial_estimate(
                blocks if len(blocks) > 1 else blocks[0][0],
                None if len(blocks) > 1 else blocks[0][1],
                n_pairs,
            )
        )
        sigma0, omega0 = np.asarray(est.sigma, float), np.asarray(est.omega, float)
        notes += [f"initial estimate: {w}" for w in est.warnings]
        info["estimate_pairs_found"] = int(sigma0.size)
        sigma0, omega0, filled = _complete_start(sigma0, omega0, n_pairs, problem.omega_max)
        if filled:
            notes.append(
                f"the Appendix B estimate found {n_pairs - filled} of {n_pairs} pairs; "
                f"{filled} start(s) were spread over the band: consider fewer pairs"
            )
    else:
        sigma0, omega0 = (np.asarray(a, float).ravel() for a in initial)
        if sigma0.size != n_pairs or omega0.size != n_pairs:
            raise ValueError(
                f"initial sigma and omega must have n_pairs={n_pairs} entries, "
                f"got {sigma0.size} and {omega0.size}"
            )
        if np.any(sigma0 <= 0) or np.any(omega0 <= 0) or np.any(omega0 >= problem.omega_max):
            raise ValueError(
                f"initial values need sigma > 0 and 0 < omega < pi/T = {problem.omega_max:.6g}"
            )
    # from_physical in numpy: the start is data, not a traced quantity
    om_max = float(problem.omega_max)
    ratio = omega0 / om_max
    x0 = jnp.asarray(np.concatenate([np.log(sigma0 / om_max), np.log(ratio) - np.log1p(-ratio)]))
    report = _solve(x0, problem, solver)
    result = finish(problem, report, sigma0, omega0, blocks, notes, method="levenberg-marquardt")
    return dataclasses.replace(result, info={**result.info, **info})


def _complete_start(sigma0, omega0, n_pairs, omega_max):
    """Pad a short initial estimate with pairs spread geometrically over the band."""
    missing = n_pairs - sigma0.size
    if missing <= 0:
        return sigma0[:n_pairs], omega0[:n_pairs], 0
    grid = omega_max * np.geomspace(0.02, 0.8, missing + 2)[1:-1]
    return (
        np.concatenate([sigma0, 0.1 * grid]),
        np.concatenate([omega0, grid]),
        missing,
    )


def finish(problem, report, sigma0, omega0, blocks, notes, *, method: str) -> FitResult:
    """Coefficients, statistics and warnings at the solver's solution."""
    st = problem.structure
    j = st.n_pairs
    report = jax.device_get(report)
    sigma, omega, R, r, J = (np.asarray(a) for a in jax.device_get(_at_solution(report.x, problem)))
    order = np.argsort(omega)
    sigma, omega = sigma[order], omega[order]
    cols = np.concatenate([[0], np.ravel(np.stack([1 + 2 * order, 2 + 2 * order], axis=1))])
    R = R[:, cols]
    J = J[:, np.concatenate([order, j + order])]
    rss = float(r @ r)
    n_obs = problem.n_samples
    n_params = 2 * j + st.n_free_per_row * st.n_groups
    dof = max(n_obs - n_params, 1)
    s2 = rss / dof

    # Covariance from the SVD of the column-scaled Jacobian (no normal equations).
    colnorm = np.linalg.norm(J, axis=0)
    colnorm = np.where(colnorm > 0, colnorm, 1.0)
    U, S, Vt = np.linalg.svd(J / colnorm, full_matrices=False)
    warnings = list(notes)
    rank_def = S.size == 0 or S[-1] <= RANK_RTOL * S[0]
    Sinv = np.where(S > RANK_RTOL * S[0], 1.0 / S, 0.0) if S.size else S
    V = Vt.T / colnorm[:, None]
    cov = s2 * (V * Sinv**2) @ V.T

    # Per-channel statistics on each block's real samples.
    nrmse, r2 = [], []
    start = 0
    fitted_blocks = []
    from expfit.result import basis_numpy

    for tb, Yb in blocks:
        F = R[start : start + Yb.shape[0]] @ basis_numpy(tb, sigma, omega)
        fitted_blocks.append(F)
        E = Yb - F
        rms = np.sqrt(np.mean(E**2, axis=1))
        nrmse.append(rms / np.ptp(Yb, axis=1))
        sst = np.sum((Yb - Yb.mean(axis=1, keepdims=True)) ** 2, axis=1)
        r2.append(1.0 - np.sum(E**2, axis=1) / sst)
        start += Yb.shape[0]
    nrmse = np.concatenate(nrmse)
    r2 = np.concatenate(r2)

    status = int(report.status)
    if status not in CONVERGED:
        warnings.append(f"solver did not converge ({STATUS_MESSAGES.get(status, status)})")
    if rank_def:
        warnings.append(
            f"rank-deficient Jacobian (relative singular value {S[-1] / S[0]:.2g}): some "
            f"sigma/omega are not identifiable from these data; use fewer pairs"
        )
    ratio = omega / problem.omega_max
    for k in range(j):
        if ratio[k] > 0.98:
            warnings.append(
                f"pair {k + 1}: omega = {omega[k]:.4g} rad/s is at the Nyquist bound "
                f"pi/T = {problem.omega_max:.4g} (aliased or spurious mode)"
            )
        if ratio[k] < 1e-3:
            warnings.append(f"pair {k + 1}: omega = {omega[k]:.4g} rad/s is at the lower bound 0")
        if sigma[k] < 1e-6 * problem.omega_max:
            warnings.append(f"pair {k + 1}: sigma = {sigma[k]:.3g} 1/s is at the lower bound 0")
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    for k in range(j):
        if se[k] > 0.5 * sigma[k] or se[j + k] > 0.5 * omega[k]:
            warnings.append(
                f"pair {k + 1} is poorly determined (standard error above half its value)"
            )
    poles = -sigma + 1j * omega
    for a in range(j):
        for b in range(a + 1, j):
            if abs(poles[a] - poles[b]) < 1e-3 * abs(poles[a]):
                warnings.append(f"pairs {a + 1} and {b + 1} coincide: use fewer pairs")
    worst = int(np.argmax(nrmse))
    if nrmse[worst] > POOR_FIT_NRMSE:
        warnings.append(
            f"poor fit: channel {worst} has NRMSE {nrmse[worst]:.3g} "
            f"(> {POOR_FIT_NRMSE}); {int(np.sum(nrmse > POOR_FIT_NRMSE))} channel(s) above"
        )

    solver_info = dict(
        method=method,
        iterations=int(report.iterations),
        n_residual=int(report.n_residual),
        n_jacobian=int(report.n_jacobian),
        status=status,
        message=STATUS_MESSAGES.get(status, str(status)),
        initial_cost=float(report.initial_cost) * problem.y_scale**2,
        rank_deficient=bool(rank_def),
    )
    constraints = dict(
        zero_initial_displacement=st.zero_displacement,
        zero_initial_velocity=st.zero_velocity,
        tie_groups=[list(map(int, g)) for g in _tie_groups(problem) if len(g) > 1],
    )
    return FitResult(
        sigma=sigma,
        omega=omega,
        coefficients=R,
        covariance=cov,
        times=tuple(np.asarray(tb, float) for tb, _ in blocks),
        data=tuple(np.asarray(Yb, float) for _, Yb in blocks),
        nrmse=nrmse,
        r2=r2,
        cost=0.5 * rss,
        noise_std=float(np.sqrt(s2)),
        n_observations=int(n_obs),
        n_parameters=int(n_params),
        solver=solver_info,
        constraints=constraints,
        initial_sigma=np.asarray(sigma0, float),
        initial_omega=np.asarray(omega0, float),
        warnings=tuple(warnings),
    )


def _tie_groups(problem: Problem) -> list[list[int]]:
    d = problem.data
    members = np.asarray(d["members"])
    mask = np.asarray(d["member_mask"]) > 0
    return [list(members[u][mask[u]]) for u in range(members.shape[0])]
