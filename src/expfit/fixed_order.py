"""The fit at a fixed order: problem -> start -> Levenberg-Marquardt -> :class:`FitResult`.

Pipeline: Appendix B initial estimate (eq. 28-31, on the responses) ->
variable projection objective (eq. 4-5 with the linear coefficients
eliminated) -> Levenberg-Marquardt -> coefficients, joint covariance and
flags (:mod:`expfit.diagnostics`) -> :class:`FitResult`.

The layering is a line: ``fixed_order`` (this module) <- ``order`` (the search
over j) <- ``api`` (:func:`expfit.fit`); nothing here imports upward.
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from expfit._numerics import numerics
from expfit.diagnostics import (
    FULL_COVARIANCE_MAX,
    flags_and_warnings,
    joint_covariance,
    joint_covariance_factored_traced,
    joint_covariance_traced,
)
from expfit.estimate import estimate_checked
from expfit.problem import Problem, build_problem
from expfit.projection import at_solution, at_solution_factored, linearise, residual
from expfit.result import FitResult
from expfit.solver import LevenbergMarquardt, levenberg_marquardt, levenberg_marquardt_linearised
from expfit.status import SolverStatus
from expfit.stepbasis import step_coefficients
from expfit.validate import check_order

START_SIGMA_FRACTION = 0.5
"""A start beyond the decay bound is moved to this fraction of it."""


def run_solver(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    """Levenberg-Marquardt on the projected residual, by ``solver.jacobian`` (traced)."""
    if solver.jacobian == "full":
        return levenberg_marquardt(lambda x: residual(x, problem), x0, solver)
    st = problem.structure
    n_res = st.n_channels * int(problem.data["tau"].shape[1])
    return levenberg_marquardt_linearised(lambda x: linearise(x, problem), x0, solver, n_res)


@partial(jax.jit, static_argnames=("solver",))
def solve(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    """The jitted Levenberg-Marquardt run on the projected residual (a :class:`SolverReport`)."""
    return run_solver(x0, problem, solver)


_at_solution = jax.jit(at_solution)


def _solve_and_evaluate(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    report = run_solver(x0, problem, solver)
    return report, evaluate(report.x, problem, factored=solver.jacobian != "full")


def evaluate(x: jax.Array, problem: Problem, factored: bool = True) -> dict:
    """:func:`expfit.projection.at_solution` plus the joint covariance, traced.

    ``factored``: from the per-block factors
    (:func:`expfit.projection.at_solution_factored`,
    :func:`expfit.diagnostics.joint_covariance_factored_traced`), without the
    (m, n, 2j) Jacobian ``A``; otherwise from ``A`` (the reference route).

    Replaces ``A`` and ``basis`` by ``cov_nn``, ``cov_full`` (when formed, see
    :data:`FULL_COVARIANCE_MAX`) and ``rank_deficient``, computed by
    :func:`expfit.diagnostics.joint_covariance_traced` with s^2 = RSS / dof on
    the real samples, as :func:`finish` does with the numpy version.
    """
    st = problem.structure
    d = problem.data
    out = (at_solution_factored if factored else at_solution)(x, problem)
    j = st.n_pairs
    mask_c = jnp.asarray(d["mask"])[jnp.asarray(d["block"])]
    E = (jnp.asarray(d["y"]) * problem.y_scale - out["fitted"]) * mask_c
    n_params = 2 * j + st.n_free_per_row * st.n_groups
    dof = jnp.maximum(jnp.sum(mask_c) - n_params, 1.0)
    s2 = jnp.sum(E**2) / dof
    half = np.ones(st.n_basis)
    half[0 : 2 * j : 2], half[1 : 2 * j : 2] = 0.5, -0.5
    L = (jnp.asarray(half) * problem.coefficient_scale)[:, None] * jnp.asarray(d["N"])
    m, q = st.n_channels, st.n_basis
    # The two routes differ only in how the Jacobian of the nonlinear parameters enters.
    jacobian = (out["dbasis"], out["pair"]) if factored else (out["A"],)
    route = joint_covariance_factored_traced if factored else joint_covariance_traced
    cov_nn, cov_full, deficient = route(
        *jacobian,
        out["basis"],
        st.block_sizes,
        jnp.asarray(d["group"]),
        jnp.asarray(d["slot"]),
        st.n_groups,
        st.group_size,
        s2,
        L,
        full=2 * j + m * q <= FULL_COVARIANCE_MAX,
    )
    # A, the basis and its derivatives served the covariance only: not sent back.
    out = {k: v for k, v in out.items() if k not in ("A", "basis", "dbasis", "pair")}
    out.update(cov_nn=cov_nn, rank_deficient=deficient)
    if cov_full is not None:
        out["cov_full"] = cov_full
    return out


def _layout_key(x0, problem: Problem, solver: LevenbergMarquardt) -> tuple:
    return (problem.structure, np.shape(problem.data["tau"]), np.shape(x0), solver)


_LAYOUTS: dict = {}
"""Output layout of :func:`_solve_and_evaluate_packed` per problem shape (recorded at trace)."""


@partial(jax.jit, static_argnames=("solver",))
def _solve_and_evaluate_packed(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    leaves, treedef = jax.tree.flatten(_solve_and_evaluate(x0, problem, solver))
    # The layout is recorded while tracing (a host-side effect that runs exactly when
    # the shapes are new, also when the compiled code then comes from the persistent
    # cache): a separate jax.eval_shape would trace the whole solver a second time.
    specs, start = [], 0
    for v in leaves:  # (slice, shape, dtype or None when already float64)
        size = int(np.prod(v.shape, dtype=int))
        cast = None if v.dtype == np.float64 else v.dtype
        specs.append((slice(start, start + size), v.shape, cast))
        start += size
    _LAYOUTS[_layout_key(x0, problem, solver)] = (treedef, specs)
    return jnp.concatenate([jnp.ravel(v).astype(jnp.float64) for v in leaves])


_AHEAD: dict = {}
"""Programs compiled ahead (:func:`compile_ahead`) per layout key: a Future, then its result."""
_AHEAD_LOCK = threading.Lock()
_EXECUTOR: concurrent.futures.ThreadPoolExecutor | None = None


def _compile(x0: np.ndarray, problem: Problem, solver: LevenbergMarquardt):
    with numerics():  # JAX's x64 and device settings are per thread
        return _solve_and_evaluate_packed.lower(x0, problem, solver=solver).compile()


def _spare_core() -> bool:
    """Whether a core is idle: the 1-minute load average is below ``cpu_count - 1``.

    Compiling ahead only pays where the second compile gets a core of its own;
    on a machine that other processes keep busy the two threads only share
    what they leave, and the search measured slower, not faster.
    """
    try:
        return os.getloadavg()[0] < (os.cpu_count() or 1) - 1
    except (AttributeError, OSError):  # no load average on this platform
        return (os.cpu_count() or 1) > 1


def compile_ahead(blocks, n_pairs: int, *, solver: LevenbergMarquardt, **options) -> None:
    """Start compiling the program of order ``n_pairs`` in a background thread.

    The order search (:mod:`expfit.order`) calls it for order j + 1 before it
    fits order j: XLA compiles outside the GIL, so the next order's program
    (or its load from the persistent cache) is made on the second core while
    this one compiles and runs; compilation, not arithmetic, is most of an
    automatic order's time.  :func:`solve_and_evaluate` then runs the
    ahead-of-time executable (the same program, so the same answer).  An
    order that the record cannot support (``ValueError``) is not compiled, and
    nothing is compiled ahead when no core is idle (:func:`_spare_core`).
    """
    global _EXECUTOR
    if not _spare_core():
        return
    try:
        problem = make_problem(blocks, n_pairs, **options)
    except ValueError:
        return
    x0 = np.zeros(2 * n_pairs)
    key = _layout_key(x0, problem, solver)
    with _AHEAD_LOCK:
        if key in _AHEAD:
            return
        if _EXECUTOR is None:
            _EXECUTOR = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="expfit")
        _AHEAD[key] = _EXECUTOR.submit(_compile, x0, problem, solver)


def discard_ahead() -> None:
    """Cancel the :func:`compile_ahead` requests that have not started (kept: the finished)."""
    with _AHEAD_LOCK:
        for key, entry in list(_AHEAD.items()):
            if isinstance(entry, concurrent.futures.Future) and entry.cancel():
                del _AHEAD[key]


def _ahead_of_time(key: tuple):
    """The executable :func:`compile_ahead` made for ``key`` (waiting for it), or None."""
    with _AHEAD_LOCK:
        entry = _AHEAD.get(key)
    if entry is None:
        return None
    if isinstance(entry, concurrent.futures.Future):
        try:
            entry = entry.result()
        except Exception:  # noqa: BLE001 -- the jit path below compiles it again and reports
            entry = None
        with _AHEAD_LOCK:
            if entry is None:
                _AHEAD.pop(key, None)
            else:
                _AHEAD[key] = entry
    return entry


def solve_and_evaluate(x0: jax.Array, problem: Problem, solver: LevenbergMarquardt):
    """(:class:`SolverReport`, :func:`expfit.projection.at_solution`) as numpy, one compiled call.

    The outputs travel to the host packed in one float64 vector (integer
    counters and codes are exact in it): one dispatch and one transfer per fit,
    where a transfer per array costs more than the arithmetic at these sizes.
    """
    key = _layout_key(x0, problem, solver)
    compiled = _ahead_of_time(key) if _AHEAD else None
    flat = np.asarray(
        compiled(x0, problem)
        if compiled is not None
        else _solve_and_evaluate_packed(x0, problem, solver)
    )
    treedef, specs = _LAYOUTS[key]
    leaves = [
        flat[sl].reshape(shape) if cast is None else flat[sl].reshape(shape).astype(cast)
        for sl, shape, cast in specs
    ]
    return jax.tree.unflatten(treedef, leaves)


def make_problem(
    blocks, n_pairs: int, *, inputs, static_term: bool, zero_initial_velocity: bool, tie_groups
) -> Problem:
    problem = build_problem(
        blocks,
        n_pairs,
        tie_groups=tie_groups,
        zero_velocity=zero_initial_velocity,
        static_term=static_term,
        inputs=inputs,
    )
    st = problem.structure
    check_order(blocks, n_pairs, st.n_free_per_row, st.n_groups)
    # The data stay numpy: a fit makes one compiled call (solve_and_evaluate), whose
    # dispatch converts them faster than a separate jax.device_put of the dict.
    return problem


def fit_blocks(
    blocks: list[tuple[np.ndarray, np.ndarray]],
    n_pairs: int,
    *,
    inputs: list[np.ndarray] | None,
    static_term: bool,
    zero_initial_velocity: bool,
    tie_groups: tuple[tuple[int, ...], ...],
    solver: LevenbergMarquardt,
    initial: tuple | None = None,
    estimate=None,
) -> FitResult:
    """:func:`expfit.fit` for a fixed order on validated blocks (inside the numerics context).

    ``estimate``: a precomputed :class:`~expfit.estimate.InitialEstimate` for
    ``n_pairs`` (order selection computes it anyway), used when ``initial`` is None.
    """
    problem = make_problem(
        blocks,
        n_pairs,
        inputs=inputs,
        static_term=static_term,
        zero_initial_velocity=zero_initial_velocity,
        tie_groups=tie_groups,
    )
    om_max = float(problem.omega_max)
    sig_max = float(problem.sigma_max) * om_max
    notes: list[str] = []
    info: dict = {}
    filled = 0
    if initial is None:
        # the blocks passed validate_block(uniform=True) in expfit.fit: not checked again
        est = estimate if estimate is not None else estimate_checked(blocks, n_pairs)
        sigma0, omega0 = np.asarray(est.sigma, float), np.asarray(est.omega, float)
        notes += [f"initial estimate: {w}" for w in est.warnings]
        info["estimate_pairs_found"] = int(sigma0.size)
        sigma0, omega0, filled = complete_start(sigma0, omega0, n_pairs, om_max)
        sigma0 = np.minimum(sigma0, START_SIGMA_FRACTION * sig_max)
    else:
        sigma0, omega0 = (np.asarray(a, float).ravel() for a in initial)
        if sigma0.size != n_pairs or omega0.size != n_pairs:
            raise ValueError(
                f"initial sigma and omega must have n_pairs={n_pairs} entries, "
                f"got {sigma0.size} and {omega0.size}"
            )
        if np.any(sigma0 <= 0) or np.any(omega0 <= 0) or np.any(omega0 >= om_max):
            raise ValueError(f"initial values need sigma > 0 and 0 < omega < pi/T = {om_max:.6g}")
        if np.any(sigma0 >= sig_max):
            raise ValueError(
                f"initial sigma must be below the decay bound pi/T_min = {sig_max:.6g} 1/s "
                f"(a faster decay is not resolved by the sampling)"
            )
    x0 = start_vector(sigma0, omega0, om_max, sig_max)  # numpy: converted by the dispatch
    report, evaluated = solve_and_evaluate(x0, problem, solver)
    return finish(
        problem,
        report,
        sigma0,
        omega0,
        blocks,
        inputs,
        tuple(notes),
        method="levenberg-marquardt",
        start_padded=filled,
        info=info,
        evaluated=evaluated,
    )


def start_vector(sigma0, omega0, omega_max: float, sigma_max: float) -> np.ndarray:
    """:func:`expfit.projection.from_physical` in numpy (the start is data, not traced)."""

    def logit(r):
        return np.log(r) - np.log1p(-r)

    return np.concatenate([logit(sigma0 / sigma_max), logit(omega0 / omega_max)])


def complete_start(sigma0, omega0, n_pairs, omega_max):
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


def finish(
    problem: Problem,
    report,
    sigma0,
    omega0,
    blocks,
    inputs,
    notes: tuple[str, ...],
    *,
    method: str,
    start_padded: int = 0,
    info: dict | None = None,
    evaluated: dict | None = None,
) -> FitResult:
    """Coefficients, statistics, covariance and flags at the solver's solution.

    ``evaluated``: :func:`expfit.projection.at_solution` at ``report.x`` when the
    caller computed it in the same compiled call as the solve.
    """
    st = problem.structure
    j = st.n_pairs
    if evaluated is None:
        report, out = jax.device_get((report, _at_solution(report.x, problem)))
        out = {k: np.asarray(v) for k, v in out.items()}
    else:  # from solve_and_evaluate: numpy already
        out = evaluated
    order = np.argsort(out["omega"], kind="stable")
    # Usually the solver keeps the start's order by omega: then nothing is permuted.
    in_order = order.tolist() == list(range(j))
    sigma, omega = out["sigma"][order], out["omega"][order]
    beta = out["beta"]  # (m, p): [a_1, b_1, ..., (d)] solver order
    c = beta[:, 0 : 2 * j : 2] - 1j * beta[:, 1 : 2 * j : 2]
    if not in_order:
        c = c[:, order]
    residues = 0.5 * c
    static = beta[:, -1].copy() if st.static_term else np.zeros(beta.shape[0])
    poles = -sigma + 1j * omega

    # Residuals and per-channel statistics on each block's real samples.
    fitted_all = out["fitted"]
    fitted, nrmse, r2, rss = [], [], [], 0.0
    start = 0
    for tb, Yb in blocks:
        F = fitted_all[start : start + Yb.shape[0], : tb.size]
        fitted.append(F)
        E2 = (Yb - F) ** 2
        rss += float(E2.sum())
        ss = E2.sum(axis=1)
        nrmse.append(np.sqrt(ss / tb.size) / (Yb.max(axis=1) - Yb.min(axis=1)))  # range
        sst = ((Yb - Yb.mean(axis=1, keepdims=True)) ** 2).sum(axis=1)
        r2.append(1.0 - ss / sst)
        start += Yb.shape[0]
    nrmse, r2 = (v[0] if len(v) == 1 else np.concatenate(v) for v in (nrmse, r2))
    n_obs = problem.n_samples
    n_params = 2 * j + st.n_free_per_row * st.n_groups
    dof = max(n_obs - n_params, 1)
    s2 = rss / dof

    m = beta.shape[0]
    q = st.n_basis
    if "cov_nn" in out:  # computed in the compiled call (fit_blocks)
        cov_nn, cov_full = out["cov_nn"], out.get("cov_full")
        rank_def = bool(out["rank_deficient"])
    else:
        # Reported linear parameters per channel: [Re r_1, Im r_1, ..., (d)] = L theta.
        half = np.ones(q)
        half[0 : 2 * j : 2], half[1 : 2 * j : 2] = 0.5, -0.5
        L = (half * _coefficient_scale(problem))[:, None] * np.asarray(problem.data["N"])
        cov_nn, cov_full, rank_def = joint_covariance(
            out["A"],
            out["basis"],
            st.block_sizes,
            np.asarray(problem.data["group"]),
            st.n_groups,
            s2,
            L,
            full=2 * j + m * q <= FULL_COVARIANCE_MAX,
        )
    # Order pairs by omega everywhere.
    if in_order:  # own copies (the compiled call's outputs are views of one buffer)
        cov_nn = np.array(cov_nn)
        cov_full = None if cov_full is None else np.array(cov_full)
    else:
        perm_nl = np.concatenate([order, j + order])
        cov_nn = cov_nn.take(perm_nl, 0).take(perm_nl, 1)  # = [np.ix_(perm, perm)], faster
        if cov_full is not None:
            pair_cols = np.stack([2 * order, 2 * order + 1], 1).ravel()
            lin = np.concatenate([pair_cols, np.arange(2 * j, q)])
            rows = (2 * j + np.arange(m)[:, None] * q + lin[None, :]).ravel()
            perm = np.concatenate([perm_nl, rows])
            cov_full = cov_full.take(perm, 0).take(perm, 1)

    status = SolverStatus.parse(int(report.status))
    sigma_max = float(problem.sigma_max) * float(problem.omega_max)
    flags, warnings = flags_and_warnings(
        status=status,
        sigma=sigma,
        omega=omega,
        cov_nn=cov_nn,
        nrmse=nrmse,
        omega_max=float(problem.omega_max),
        sigma_max=sigma_max,
        rank_deficient=rank_def,
        start_padded=start_padded,
        notes=notes,
    )
    solver_info = dict(
        method=method,
        iterations=int(report.iterations),
        n_residual=int(report.n_residual),
        n_jacobian=int(report.n_jacobian),
        status=status.name,
        message=status.message,
        initial_cost=float(report.initial_cost) * problem.y_scale**2,
        rank_deficient=bool(rank_def),
    )
    constraints = dict(
        # g_k(0) = 0: without a static term x(0) = 0 holds by construction
        zero_initial_displacement=not st.static_term,
        zero_initial_velocity=st.zero_velocity,
        static_term=st.static_term,
        tie_groups=_tie_groups(problem),
    )
    extra = dict(info or {})
    extra["sigma_max"] = sigma_max
    if cov_full is None:
        extra["covariance_full"] = (
            f"not formed: {2 * j + m * q} parameters > FULL_COVARIANCE_MAX = {FULL_COVARIANCE_MAX}"
        )
    return FitResult(
        sigma=sigma,
        omega=omega,
        coefficients=step_coefficients(poles, residues, static),
        covariance=cov_nn,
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
        warnings=warnings,
        info=extra,
        residues=residues,
        static=static,
        inputs=None if inputs is None else tuple(np.asarray(u, float) for u in inputs),
        covariance_full=cov_full,
        flags=flags,
        fitted_curves=tuple(fitted),
    )


def _coefficient_scale(problem: Problem) -> np.ndarray:
    """:attr:`Problem.coefficient_scale` in numpy (host values; no device round trip)."""
    st = problem.structure
    y, w, u = (float(v) for v in (problem.y_scale, problem.omega_max, problem.u_scale))
    return np.concatenate([np.full(2 * st.n_pairs, y * w / u), np.full(int(st.static_term), y / u)])


def _tie_groups(problem: Problem) -> list[list[int]]:
    """The channels of each coefficient group with more than one member (the ties)."""
    if problem.structure.group_size == 1:  # no ties
        return []
    d = problem.data
    members = np.asarray(d["members"])
    mask = np.asarray(d["member_mask"]) > 0
    tied = np.count_nonzero(mask, axis=1) > 1
    return [row[keep].tolist() for row, keep in zip(members[tied], mask[tied], strict=True)]
