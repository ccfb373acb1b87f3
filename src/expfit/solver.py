"""Levenberg-Marquardt on a residual function, as pure JAX (jit- and vmap-able).

A solver is a value passed to :func:`expfit.fit` (``solver=LevenbergMarquardt(...)``),
in the style of optimistix: it carries its tolerances and nothing else.

Each iteration solves the damped least-squares step

    min_d || [J; sqrt(lam) D] d + [r; 0] ||

by a QR-based least-squares solve of the augmented matrix (never the normal
equations), with Marquardt's scaling D = running max of the column norms of
J (More 1978), the gain-ratio test and Nielsen's (1999) update of lam.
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
    """

    ftol: float = 1e-10
    xtol: float = 1e-10
    gtol: float = 1e-10
    max_iterations: int = 100
    initial_damping: float = 1e-3


class LMState(NamedTuple):
    x: Array
    r: Array
    J: Array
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
    """Minimise ``0.5 ||fun(x)||^2`` from ``x0``.  Pure; jit/vmap it from outside."""
    jac = jax.jacfwd(fun)
    r0 = fun(x0)
    J0 = jac(x0)
    cost0 = 0.5 * jnp.dot(r0, r0)
    col = jnp.linalg.norm(J0, axis=0)
    scale0 = jnp.where(col > 0, col, 1.0)
    lam0 = solver.initial_damping * jnp.max(scale0**2)
    floor = 1e-30 * jnp.maximum(r0.size, 1.0)  # data are scaled to unit RMS

    state = LMState(
        x=x0,
        r=r0,
        J=J0,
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
        # Damped step from the augmented least-squares problem (QR inside lstsq).
        A = jnp.concatenate([s.J, jnp.diag(jnp.sqrt(s.lam) * s.scale)], axis=0)
        b = -jnp.concatenate([s.r, jnp.zeros(n, s.r.dtype)])
        step = jnp.linalg.lstsq(A, b)[0]
        Jstep = s.J @ step
        predicted = -(jnp.dot(s.r, Jstep) + 0.5 * jnp.dot(Jstep, Jstep))
        x_new = s.x + step
        r_new = fun(x_new)
        cost_new = 0.5 * jnp.dot(r_new, r_new)
        finite = jnp.isfinite(cost_new) & jnp.all(jnp.isfinite(step))
        actual = s.cost - cost_new
        rho = jnp.where(predicted > 0, actual / predicted, -1.0)
        accept = finite & (rho > 1e-4)

        J_new = jax.lax.cond(accept, jac, lambda _: s.J, x_new)
        x = jnp.where(accept, x_new, s.x)
        r = jnp.where(accept, r_new, s.r)
        cost = jnp.where(accept, cost_new, s.cost)
        lam = jnp.where(
            accept,
            s.lam * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3),
            s.lam * s.nu,
        )
        nu = jnp.where(accept, 2.0, 2.0 * s.nu)
        scale = jnp.maximum(s.scale, jnp.linalg.norm(J_new, axis=0))

        it = s.iteration + 1
        grad = J_new.T @ r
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
            r=r,
            J=J_new,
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
