"""Levenberg-Marquardt on a residual function, as pure JAX (jit- and vmap-able).

A solver is a value passed to :func:`expfit.fit` (``solver=LevenbergMarquardt(...)``),
in the style of optimistix: it carries its tolerances and nothing else.

Each iteration solves the damped least-squares step

    min_d || [J; sqrt(lam) D] d + [r; 0] ||

by a least-squares solve of the small augmented matrix ``[R; sqrt(lam) D]``,
``J = Q R`` factored once per accepted Jacobian (never the normal
equations; only R and Q^T r are kept, so any factor pair with R^T R = J^T J
and R^T Q^T r = J^T r serves, which is how the variable-projection route of
:func:`expfit.projection.linearise` avoids forming J at all), with
Marquardt's scaling D = running max of the column norms of J (More 1978),
the gain-ratio test and Nielsen's (1999) update of lam.
Tolerances are relative (the objective is built on scaled data, see
:mod:`expfit.problem`), so they mean the same for every unit system.

Stopping: ``SolverReport.status`` is the integer code of an
:class:`expfit.SolverStatus` member (FTOL, XTOL, GTOL, EXACT_FIT,
MAX_ITERATIONS, NONFINITE), converted to the enum on the host.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from expfit.status import SolverStatus as S

_RUNNING, _FTOL, _XTOL, _GTOL = int(S.RUNNING), int(S.FTOL), int(S.XTOL), int(S.GTOL)
_EXACT, _CAP, _NONFINITE = int(S.EXACT_FIT), int(S.MAX_ITERATIONS), int(S.NONFINITE)


JACOBIANS = ("kaufman", "full")
"""Linearisations of :class:`LevenbergMarquardt` (see its ``jacobian``)."""


@dataclass(frozen=True)
class LevenbergMarquardt:
    """Levenberg-Marquardt with Marquardt scaling and Nielsen's damping update.

    Args:
        ftol: stop when an accepted step reduces the cost by less than
            ``ftol * cost``.
        xtol: stop when ``||D d|| < xtol * (||D x|| + xtol)``.
        gtol: stop when ``max |J^T r| / (||J_i|| ||r||) < gtol``.
        max_iterations: iteration cap (each iteration evaluates the residual once).
        initial_damping: tau in lam_0 = tau * max(diag(J^T J)).
        jacobian: ``"kaufman"`` (default) linearises the projected residual with
            Kaufman's variable-projection Jacobian from the shared basis of each
            block (:func:`expfit.projection.linearise`; never forms the m n x 2j
            Jacobian); ``"full"`` differentiates the projected residual with
            ``jax.jacfwd`` through the QR (the reference route).  Both have the
            same gradient J^T r, hence the same stationary points.
    """

    ftol: float = 1e-10
    xtol: float = 1e-10
    gtol: float = 1e-10
    max_iterations: int = 100
    initial_damping: float = 1e-3
    jacobian: str = "kaufman"

    def __post_init__(self) -> None:
        if self.jacobian not in JACOBIANS:
            raise ValueError(
                f"LevenbergMarquardt(jacobian={self.jacobian!r}): use one of {JACOBIANS}"
            )


class LMState(NamedTuple):
    x: Array
    R: Array  # triangular factor of the Jacobian at x (J = Q R)
    qtr: Array  # Q^T r at x
    cost: Array
    lam: Array
    nu: Array
    scale: Array
    iteration: Array
    n_residual: Array
    n_jacobian: Array
    status: Array


class SolverReport(NamedTuple):
    """What the solver did: all fields are JAX scalars / arrays (a pytree)."""

    x: Array
    cost: Array
    initial_cost: Array
    iterations: Array
    n_residual: Array
    n_jacobian: Array
    status: Array


def levenberg_marquardt(
    fun: Callable[[Array], Array], x0: Array, solver: LevenbergMarquardt
) -> SolverReport:
    """Minimise ``0.5 ||fun(x)||^2`` from ``x0`` with the forward-mode Jacobian of ``fun``.

    The generic route (``jacobian="full"``): every accepted point costs a
    ``jax.jacfwd`` of ``fun`` and a QR of the whole (residuals x parameters)
    Jacobian.  Pure; jit/vmap it from outside.
    """
    jac = jax.jacfwd(fun)

    def trial(x: Array):
        r = fun(x)
        return 0.5 * jnp.dot(r, r), r

    def factor(x: Array, r: Array) -> tuple[Array, Array]:
        # Only R and Q^T r enter the step, the predicted reduction and the gradient
        # (J^T r = R^T Q^T r); the m n rows of J are not kept.
        Q, R = jnp.linalg.qr(jac(x))
        return R, Q.T @ r

    r0 = fun(x0)
    R0, qtr0 = factor(x0, r0)
    return _iterate(trial, factor, True, x0, 0.5 * jnp.dot(r0, r0), R0, qtr0, r0.size, solver)


def levenberg_marquardt_linearised(
    linearise: Callable[[Array], tuple[Array, Array, Array]],
    x0: Array,
    solver: LevenbergMarquardt,
    n_residuals: int,
) -> SolverReport:
    """Minimise ``0.5 ||r(x)||^2`` given ``linearise(x) = (cost, R, Q^T r)``.

    ``R`` (P, P) and ``Q^T r`` (P,) are any pair with ``R^T R = J^T J`` and
    ``R^T (Q^T r) = J^T r`` for the Jacobian J used at x (e.g. Kaufman's
    variable-projection Jacobian, :func:`expfit.projection.linearise`): the
    step, the predicted reduction, the scaling and the gradient test depend on
    nothing else.  Every trial point is linearised (the factors are small), so
    an accepted step needs no second evaluation.  ``n_residuals`` (static)
    sets the exact-fit floor.
    """

    def trial(x: Array):
        c, R, qtr = linearise(x)
        return c, (R, qtr)

    cost0, R0, qtr0 = linearise(x0)
    return _iterate(trial, None, False, x0, cost0, R0, qtr0, n_residuals, solver)


def _iterate(trial, factor, lazy: bool, x0, cost0, R0, qtr0, n_residuals, solver):
    """The LM loop shared by both routes.

    ``trial(x) -> (cost, aux)``; with ``lazy`` the factors of an accepted point
    come from ``factor(x, aux)`` (evaluated only on acceptance), otherwise
    ``aux`` is ``(R, Q^T r)`` itself.
    """
    col = jnp.linalg.norm(R0, axis=0)  # column norms of J = those of R
    scale0 = jnp.where(col > 0, col, 1.0)
    lam0 = solver.initial_damping * jnp.max(scale0**2)
    floor = 1e-30 * max(int(n_residuals), 1)  # data are scaled to unit RMS

    state = LMState(
        x=x0,
        R=R0,
        qtr=qtr0,
        cost=cost0,
        lam=lam0,
        nu=jnp.asarray(2.0, x0.dtype),
        scale=scale0,
        iteration=jnp.asarray(0),
        n_residual=jnp.asarray(1),
        n_jacobian=jnp.asarray(1),
        status=jnp.where(
            jnp.isfinite(cost0), jnp.where(cost0 <= floor, _EXACT, _RUNNING), _NONFINITE
        ),
    )
    n = x0.shape[0]

    def cond(s: LMState) -> Array:
        return s.status == _RUNNING

    def body(s: LMState) -> LMState:
        # Damped step min ||[J; sqrt(lam) D] d + [r; 0]||.  With J = Q R this is
        # min ||[R; sqrt(lam) D] d + [Q^T r; 0]|| (the part of r off the range of J does
        # not depend on d): a (2P x P) problem per trial instead of one on all m n rows.
        # The (2P x P) problem by one R-only QR of [A | b]: its last column holds the
        # rotated right-hand side, and A has full rank (lam > 0, D > 0).
        A = jnp.concatenate([s.R, jnp.diag(jnp.sqrt(s.lam) * s.scale)], axis=0)
        b = -jnp.concatenate([s.qtr, jnp.zeros(n, s.qtr.dtype)])
        Ra = jnp.linalg.qr(jnp.concatenate([A, b[:, None]], axis=1), mode="r")
        step = jax.scipy.linalg.solve_triangular(Ra[:n, :n], Ra[:n, n], lower=False)
        Rstep = s.R @ step
        predicted = -(jnp.dot(s.qtr, Rstep) + 0.5 * jnp.dot(Rstep, Rstep))
        x_new = s.x + step
        cost_new, aux = trial(x_new)
        finite = jnp.isfinite(cost_new) & jnp.all(jnp.isfinite(step))
        actual = s.cost - cost_new
        rho = jnp.where(predicted > 0, actual / predicted, -1.0)
        accept = finite & (rho > 1e-4)

        if lazy:
            R_new, qtr = jax.lax.cond(
                accept, lambda x: factor(x, aux), lambda _: (s.R, s.qtr), x_new
            )
        else:
            R_new = jnp.where(accept, aux[0], s.R)
            qtr = jnp.where(accept, aux[1], s.qtr)
        x = jnp.where(accept, x_new, s.x)
        cost = jnp.where(accept, cost_new, s.cost)
        lam = jnp.where(
            accept,
            s.lam * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3),
            s.lam * s.nu,
        )
        nu = jnp.where(accept, 2.0, 2.0 * s.nu)
        scale = jnp.maximum(s.scale, jnp.linalg.norm(R_new, axis=0))

        it = s.iteration + 1
        grad = R_new.T @ qtr
        gnorm = jnp.max(jnp.abs(grad) / (scale * jnp.sqrt(2.0 * cost) + 1e-300))
        small_step = jnp.linalg.norm(scale * step) <= solver.xtol * (
            jnp.linalg.norm(scale * s.x) + solver.xtol
        )
        status = jnp.select(
            [
                ~jnp.isfinite(s.cost),
                accept & (cost <= floor),
                accept & (actual <= solver.ftol * s.cost),
                small_step,
                accept & (gnorm <= solver.gtol),
                lam > 1e16 * jnp.max(scale**2),  # cannot make progress: treat as xtol
                it >= solver.max_iterations,
            ],
            [_NONFINITE, _EXACT, _FTOL, _XTOL, _GTOL, _XTOL, _CAP],
            default=_RUNNING,
        )
        return LMState(
            x=x,
            R=R_new,
            qtr=qtr,
            cost=cost,
            lam=lam,
            nu=nu,
            scale=scale,
            iteration=it,
            n_residual=s.n_residual + 1,
            n_jacobian=s.n_jacobian + accept.astype(int),
            status=status,
        )

    final = jax.lax.while_loop(cond, body, state)
    return SolverReport(
        x=final.x,
        cost=final.cost,
        initial_cost=cost0,
        iterations=final.iteration,
        n_residual=final.n_residual,
        n_jacobian=final.n_jacobian,
        status=final.status,
    )
