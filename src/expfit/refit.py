"""Refitting from a previous fit: gradient steps (optax) on one dataset, or a batch at once.

After a design change or a repeat test the poles move a little; starting
from the previous fit, a few gradient steps of an optax optimizer on the
*same* variable-projection objective (:func:`expfit.projection.cost`) find
the new optimum without a new initial estimate.  L-BFGS with a zoom line
search (``optax.lbfgs``) is the default: it reaches the Levenberg-Marquardt
optimum to round-off in a few dozen steps.  Any optax optimizer can be passed
(``optax.adam(1e-2)``, ...); those without a line search need more steps.

:func:`refit_batch` refits many datasets of identical structure (same grid,
channels, ties, constraints) in one jitted call.  By default it runs
:func:`expfit.fit`'s own Levenberg-Marquardt solver (variable projection,
Kaufman's Jacobian; :func:`expfit.solver.levenberg_marquardt_linearised` is
pure, so it is ``jax.vmap``-ed over the datasets), each dataset scaled by its
own RMS exactly as :func:`expfit.fit` scales it: dataset ``d`` ends where
``expfit.fit(t, Ys[d], j, initial=(previous.sigma, previous.omega))`` ends,
up to round-off.  LM needs about six iterations here where L-BFGS needs
dozens of line-search steps, and under ``vmap`` every lane runs until the
slowest stops, so this is an order of magnitude faster
(``benchmarks/bench_expfit.py`` measures it).  Batches wider than
:data:`LM_LANES` go through ``jax.lax.map`` in vmapped groups of that size
(memory stays bounded).

With ``settings=GradientRefit(...)`` it runs the optax route instead:
``jax.lax.map`` over the datasets, ``jax.vmap``-ed over groups of
:data:`BATCH_LANES` (under vmap every lane runs until the slowest lane's line
search ends, so narrow groups waste less).  Wide vmaps of these loops hung
XLA's CPU runtime before :mod:`expfit._numerics` pinned it to one worker
thread (``PJRT_NPROC=1``, which removes that deadlock); 100 datasets in one
vmap of the LM loop run without it now.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from expfit._numerics import in_numerics
from expfit.fixed_order import finish, make_problem, run_solver
from expfit.problem import Problem
from expfit.projection import cost, from_physical, to_physical
from expfit.rank_one import refine_rank_one
from expfit.result import FitResult
from expfit.solver import LevenbergMarquardt, SolverReport
from expfit.status import CONVERGED_CODES, ResidueModel, SolverStatus
from expfit.validate import as_blocks, check_inputs, validate_block

_FTOL, _GTOL, _CAP = (
    int(SolverStatus.FTOL),
    int(SolverStatus.GTOL),
    int(SolverStatus.MAX_ITERATIONS),
)


@dataclass(frozen=True)
class GradientRefit:
    """Settings of a gradient refit.

    Args:
        optimizer: an optax ``GradientTransformation``; ``None`` means ``optax.lbfgs()``.
        max_steps: step cap.
        gtol: stop when the gradient norm falls below ``gtol`` (the cost is
            on data scaled to unit RMS and the parameters are O(1), so this is
            unit-free); reachable on (nearly) noise-free data.
        ftol: stop when a step lowers the cost by less than ``ftol`` times the
            cost.  On noisy data the cost difference of a step near the
            optimum drowns in round-off long before the gradient reaches
            ``gtol``; this relative rule is what stops such fits.  At
            ``ftol = 1e-13`` the parameters are within ~sqrt(ftol * cost /
            curvature) ~ 1e-8 (relative) of the optimum.
    """

    optimizer: optax.GradientTransformation | None = None
    max_steps: int = 500
    gtol: float = 1e-11
    ftol: float = 1e-13


class _Carry(NamedTuple):
    x: jax.Array
    state: optax.OptState
    step: jax.Array
    done: jax.Array
    status: jax.Array  # SolverStatus codes: FTOL, GTOL, MAX_ITERATIONS (0 while running)


def _run(x0: jax.Array, problem: Problem, settings: GradientRefit):
    """Optax steps on the projected cost until gtol, ftol or the step cap.

    Written to be ``jax.vmap``-ed: under ``vmap`` a while loop runs until its
    slowest lane stops, and every lane executes every iteration.  A lane that
    has stopped therefore feeds a *zero* gradient to the optimizer: its
    search direction is zero, a line search along it is satisfied at the
    first trial, and the lane costs one evaluation per iteration instead of
    a full (failing, round-off limited) zoom line search.  Its state is not
    updated (masked), so the result is that of the lane run alone.
    """
    opt = settings.optimizer if settings.optimizer is not None else optax.lbfgs()
    value_fn = partial(cost, problem=problem)
    value_and_grad = optax.value_and_grad_from_state(value_fn)

    def cond(c: _Carry) -> jax.Array:
        return ~c.done

    def body(c: _Carry) -> _Carry:
        value, grad = value_and_grad(c.x, state=c.state)
        small_grad = optax.tree.norm(grad) <= settings.gtol
        frozen = c.done | small_grad
        grad = jax.tree.map(lambda g: jnp.where(frozen, jnp.zeros_like(g), g), grad)
        updates, state = opt.update(grad, c.state, c.x, value=value, grad=grad, value_fn=value_fn)
        x = optax.apply_updates(c.x, updates)
        new_value = optax.tree.get(state, "value", default=None)
        if new_value is None:
            # No line search (adam, sgd, ...): the cost may rise on the way,
            # so only gtol and the step cap stop it.
            stalled, keep = jnp.asarray(False), frozen
        else:
            stalled = value - new_value <= settings.ftol * jnp.abs(value)
            keep = frozen | (new_value > value)  # a failed line search: keep x
        step = c.step + jnp.where(frozen, 0, 1)
        x = jnp.where(keep, c.x, x)
        state = jax.tree.map(lambda a, b: jnp.where(keep, a, b), c.state, state)
        capped = step >= settings.max_steps
        status = jnp.select([small_grad, stalled, capped], [_GTOL, _FTOL, _CAP], default=0)
        status = jnp.where(c.done, c.status, status)
        return _Carry(x, state, step, c.done | (status > 0), status)

    init = _Carry(x0, opt.init(x0), jnp.asarray(0), jnp.asarray(False), jnp.asarray(0))
    final = jax.lax.while_loop(cond, body, init)
    return final.x, final.step, final.status, value_fn(x0), value_fn(final.x)


@partial(jax.jit, static_argnames=("settings",))
def _refit_one(x0, problem, settings):
    return _run(x0, problem, settings)


@partial(jax.jit, static_argnames=("settings",))
def _refit_many(x0, problem, y, group_mean, settings):
    def one(x0_i, y_i, gm_i):
        data = dict(problem.data, y=y_i)
        if gm_i is not None:
            data["group_mean"] = gm_i
        return _run(x0_i, problem.replace_data(data), settings)

    return jax.lax.map(lambda a: one(*a), (x0, y, group_mean), batch_size=BATCH_LANES)


BATCH_LANES = 8
"""optax route: datasets advanced together (vmapped) inside the sequential lax.map."""

LM_LANES = 32
"""LM route: datasets advanced together (vmapped) inside the sequential lax.map.

Narrow groups stop at their own slowest lane (6 iterations median, 10 worst on
16 x 76, j = 3) instead of every dataset running until the slowest of the
batch stops, and their working arrays stay in cache; too narrow a group pays
the loop's fixed cost per few datasets.  ``benchmarks/bench_expfit.py``'s refit
part compares this width with the former 256 (numbers in
``benchmarks/results_expfit.json``)."""


@partial(jax.jit, static_argnames=("solver", "lanes"))
def _lm_many(x0, problem, y, group_mean, y_scale, solver, lanes):
    """LM (expfit.fit's solver) on every dataset; each lane its own data and scale."""

    def one(args):
        x0_i, y_i, gm_i, ys_i = args
        data = dict(problem.data, y=y_i)
        if gm_i is not None:
            data["group_mean"] = gm_i
        p = Problem(
            data, problem.structure, problem.omega_max, ys_i, problem.u_scale, problem.sigma_max
        )
        rep = run_solver(x0_i, p, solver)
        return rep.x, rep.iterations, rep.status, rep.cost

    return jax.lax.map(one, (x0, y, group_mean, y_scale), batch_size=lanes)


def _problem_like(previous: FitResult, blocks, inputs) -> Problem:
    c = previous.constraints
    return make_problem(
        blocks,
        previous.n_pairs,
        inputs=inputs,
        static_term=c.get("static_term", not c.get("zero_initial_displacement", False)),
        zero_initial_velocity=c["zero_initial_velocity"],
        tie_groups=tuple(tuple(g) for g in c.get("tie_groups", ())),
    )


@in_numerics
def refit(
    previous: FitResult,
    t,
    Y,
    *,
    inputs=None,
    settings: GradientRefit = GradientRefit(),
) -> FitResult:
    """Refit ``previous``'s model (order, static term, constraints, ties) to new data ``(t, Y)``.

    ``inputs`` as for :func:`expfit.fit` (None: the ideal step).  Starts from
    ``previous.sigma, previous.omega`` and takes optax steps on the projected
    objective; returns a full :class:`FitResult` (statistics, covariance and
    flags as for :func:`expfit.fit`; ``solver["method"]`` names the
    optimizer, ``iterations`` counts its steps).  A rank-one ``previous``
    (``constraints["residues"] == "rank_one"``) is refined to rank-one residues
    again (:func:`expfit.refine_rank_one`, with its points) after the steps.
    """
    blocks = as_blocks(t, Y, uniform=False)
    inputs = check_inputs(blocks, inputs)
    problem = _problem_like(previous, blocks, inputs)
    if problem.structure.n_channels != previous.n_channels:
        raise ValueError(
            f"new data have {problem.structure.n_channels} channels, the previous fit "
            f"{previous.n_channels}"
        )
    x0 = _start(previous, problem)
    x, steps, status, c0, c1 = _refit_one(x0, problem, settings)
    report = SolverReport(
        x=x,
        cost=c1,
        initial_cost=c0,
        iterations=steps,
        n_residual=steps,
        n_jacobian=steps,
        status=status,
    )
    name = type(settings.optimizer).__name__ if settings.optimizer is not None else "lbfgs"
    free = finish(
        problem,
        report,
        previous.sigma,
        previous.omega,
        blocks,
        inputs,
        (),
        method=f"optax ({name})",
    )
    if previous.constraints.get("residues") == ResidueModel.RANK_ONE.value:
        return refine_rank_one(free, previous.constraints["points"])
    return free


def _start(previous: FitResult, problem: Problem) -> jax.Array:
    omega = np.minimum(previous.omega, 0.999 * problem.omega_max)
    sigma_max = problem.sigma_max * problem.omega_max
    sigma = np.minimum(previous.sigma, 0.999 * sigma_max)
    return from_physical(jnp.asarray(sigma), jnp.asarray(omega), problem.omega_max, sigma_max)


@dataclass(frozen=True)
class BatchRefit:
    """Refit of D datasets: (D, j) parameters ordered by omega, (D,) cost (data units)."""

    sigma: np.ndarray
    omega: np.ndarray
    cost: np.ndarray
    steps: np.ndarray
    converged: np.ndarray


@in_numerics
def refit_batch(
    previous: FitResult,
    t,
    Ys,
    *,
    inputs=None,
    settings: LevenbergMarquardt | GradientRefit = LevenbergMarquardt(),
) -> BatchRefit:
    """Refit ``previous``'s model to each dataset ``Ys[d]`` (D, m, n) on one grid ``t``.

    ``inputs``: None (ideal step) or one (n,) input shared by every dataset.
    Every dataset starts from ``previous.sigma, previous.omega`` and runs its
    own solver in one jitted, vmapped call (steps are counted per dataset):

    * ``settings`` a :class:`~expfit.solver.LevenbergMarquardt` (default, the
      solver of :func:`expfit.fit`): each dataset is scaled by its own RMS,
      as :func:`expfit.fit` does, so dataset ``d`` gives what
      ``expfit.fit(t, Ys[d], previous.n_pairs, initial=(previous.sigma,
      previous.omega))`` gives (same constraints as ``previous``), up to
      round-off;
    * ``settings`` a :class:`GradientRefit`: optax steps on the projected
      cost, as :func:`refit` takes them, on data scaled by ``Ys[0]``'s RMS.

    Free residues always: the rank-one refinement of a rank-one ``previous``
    (:mod:`expfit.rank_one`) is per fit (:func:`refit`, :func:`expfit.fit`), so the
    batch gives the free-residue poles of every dataset.
    """
    Ys = np.asarray(Ys, dtype=float)
    if Ys.ndim != 3:
        raise ValueError(f"Ys must have shape (datasets, channels, samples), got {Ys.shape}")
    t = np.asarray(t, dtype=float)
    t, _ = validate_block(t, Ys[0], uniform=False)
    bad = np.argwhere(~np.isfinite(Ys))
    if bad.size:
        raise ValueError(f"Ys[{', '.join(map(str, bad[0]))}] is not finite")
    if Ys.shape[1] != previous.n_channels:
        raise ValueError(
            f"Ys has {Ys.shape[1]} channels per dataset, the previous fit {previous.n_channels}"
        )
    inputs = check_inputs([(t, Ys[0])], inputs)
    problem = _problem_like(previous, [(t, Ys[0])], inputs)
    n_sets = Ys.shape[0]
    x0 = jnp.broadcast_to(_start(previous, problem), (n_sets, 2 * previous.n_pairs))
    if isinstance(settings, LevenbergMarquardt):
        # expfit.fit's scaling, dataset by dataset (one grid, no padding): the RMS.
        y_scale = np.sqrt(np.mean(Ys**2, axis=(1, 2)))
        zero = np.flatnonzero(~(y_scale > 0))
        if zero.size:
            raise ValueError(f"Ys[{zero[0]}] is all zero: nothing to fit")
        y, gm = _scaled(problem, Ys / y_scale[:, None, None])
        x, steps, status, c1 = _lm_many(
            x0, problem, y, gm, jnp.asarray(y_scale), settings, min(n_sets, LM_LANES)
        )
        cost = np.asarray(c1) * y_scale**2
    elif isinstance(settings, GradientRefit):
        y, gm = _scaled(problem, Ys / problem.y_scale)
        x, steps, status, _, c1 = _refit_many(x0, problem, y, gm, settings)
        cost = np.asarray(c1) * problem.y_scale**2
    else:
        raise TypeError(
            f"settings must be a LevenbergMarquardt or a GradientRefit, got "
            f"{type(settings).__name__}"
        )
    sigma, omega = jax.vmap(
        lambda v: to_physical(v, problem.omega_max, problem.sigma_max * problem.omega_max)
    )(x)
    sigma, omega = np.asarray(sigma), np.asarray(omega)
    order = np.argsort(omega, axis=1)
    return BatchRefit(
        sigma=np.take_along_axis(sigma, order, 1),
        omega=np.take_along_axis(omega, order, 1),
        cost=cost,
        steps=np.asarray(steps),
        converged=np.isin(np.asarray(status), CONVERGED_CODES),
    )


def _scaled(problem: Problem, y_scaled: np.ndarray) -> tuple[jax.Array, jax.Array | None]:
    """(D, m, n) scaled data and (D, U, n) group means, as ``Problem.with_data`` makes them."""
    if not problem.structure.single_grid:  # refit_batch is on one grid: never here
        raise ValueError("refit_batch needs one time grid")
    group = np.asarray(problem.data["group"])
    n_groups = problem.structure.n_groups
    onehot = np.zeros((n_groups, group.size))
    onehot[group, np.arange(group.size)] = 1.0
    onehot /= onehot.sum(axis=1, keepdims=True)
    return jnp.asarray(y_scaled), jnp.asarray(np.einsum("gc,dcn->dgn", onehot, y_scaled))
