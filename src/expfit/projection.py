"""Variable projection (Golub & Pereyra 1973): the objective in (sigma, omega) only.

For fixed nonlinear parameters the coefficients R of eq. (4)-(5) are the
least-squares solution of ``X = R Q``; the residual left after projecting the
data onto the span of the (constrained) basis is a function of sigma and omega
alone.  It is computed from a thin QR factorisation of the basis (never the
normal equations, whose condition number is the square of the basis'), as
``r = y - Q1 (Q1^T y)``, and JAX differentiates straight through the QR.

Parametrisation: ``sigma = omega_max * exp(u)`` and
``omega = omega_max * sigmoid(v)`` with ``omega_max = pi / T``, so that every
real ``(u, v)`` satisfies sigma > 0 and 0 < omega < pi / T (eq. 1-5 require
both: a frequency above Nyquist is aliased and not identifiable).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from expfit.basis import constraint_matrix, design_matrix, n_basis, null_space_basis
from expfit.problem import Problem


def to_physical(params: Array, omega_max: float) -> tuple[Array, Array]:
    """Unconstrained parameter vector ``[u_1..u_j, v_1..v_j]`` -> (sigma, omega) in 1/s, rad/s."""
    u, v = jnp.split(params, 2)
    return omega_max * jnp.exp(u), omega_max * jax.nn.sigmoid(v)


def from_physical(sigma: Array, omega: Array, omega_max: float) -> Array:
    """Inverse of :func:`to_physical`; requires sigma > 0 and 0 < omega < omega_max."""
    ratio = omega / omega_max
    return jnp.concatenate([jnp.log(sigma / omega_max), jnp.log(ratio) - jnp.log1p(-ratio)])


def reduced_basis(problem: Problem, sigma_s: Array, omega_s: Array) -> tuple[Array, Array]:
    """Constrained basis per block, shape (B, n, p'), and the null-space basis N (p, p').

    ``sigma_s``/``omega_s`` are in scaled time units (divided by omega_max).
    """
    st = problem.structure
    C = constraint_matrix(sigma_s, omega_s, st.zero_displacement, st.zero_velocity)
    N = null_space_basis(C, n_basis(st.n_pairs))
    Phi = jax.vmap(design_matrix, in_axes=(0, None, None))(problem.data["tau"], sigma_s, omega_s)
    Phi = Phi * problem.data["mask"][:, :, None]
    return Phi @ N, N


def _solve(problem: Problem, sigma_s: Array, omega_s: Array) -> tuple[Array, Array, Array]:
    """(residual (m, n), theta (U, p'), N) on scaled data."""
    d = problem.data
    Qr, N = reduced_basis(problem, sigma_s, omega_s)
    if problem.structure.single_grid:
        A = Qr[0]  # (n, p')
        Q1, Rt = jnp.linalg.qr(A)
        rhs = d["group_mean"].T  # (n, U)
        proj_coeff = Q1.T @ rhs  # (p', U)
        theta = jax.scipy.linalg.solve_triangular(Rt, proj_coeff, lower=False).T
        fitted = (Q1 @ proj_coeff).T  # (U, n)
        residual = (d["y"] - fitted[d["group"]]) * d["mask"][0]
        return residual, theta, N
    # Several grids: each group stacks its members' rows (B may differ per member).
    mm = d["member_mask"]  # (U, G)
    A = Qr[d["block"][d["members"]]] * mm[:, :, None, None]  # (U, G, n, p')
    rhs = d["y"][d["members"]] * mm[:, :, None]  # (U, G, n)
    U, G, n, p = A.shape
    Q1, Rt = jnp.linalg.qr(A.reshape(U, G * n, p))
    proj_coeff = jnp.einsum("ukp,uk->up", Q1, rhs.reshape(U, G * n))
    theta = jax.vmap(lambda R, c: jax.scipy.linalg.solve_triangular(R, c, lower=False))(
        Rt, proj_coeff
    )
    fitted = jnp.einsum("ukp,up->uk", Q1, proj_coeff).reshape(U, G, n)
    residual = rhs - fitted  # zero at padded samples and dummy members
    residual = residual[d["group"], d["slot"]]  # back to channel order (m, n)
    return residual, theta, N


def residual(params: Array, problem: Problem) -> Array:
    """Projected residual, flattened (m * n,), scaled units. Padded samples contribute 0."""
    sigma, omega = to_physical(params, 1.0)
    r, _, _ = _solve(problem, sigma, omega)
    return r.reshape(-1)


def cost(params: Array, problem: Problem) -> Array:
    """Half the sum of squared projected residuals (scaled units)."""
    r = residual(params, problem)
    return 0.5 * jnp.dot(r, r)


def physical_residual(sigma: Array, omega: Array, problem: Problem) -> Array:
    """Projected residual in the data's units as a function of physical sigma and omega.

    Its Jacobian gives the Gauss-Newton covariance of (sigma, omega): for the
    exact variable-projection Jacobian, J^T J equals the Schur complement of
    the full (nonlinear + linear) normal matrix, i.e. the marginal information
    on the nonlinear parameters.
    """
    r, _, _ = _solve(problem, sigma / problem.omega_max, omega / problem.omega_max)
    return r.reshape(-1) * problem.y_scale


def coefficients(params: Array, problem: Problem) -> Array:
    """Coefficient rows R (m, 2j+1) in the data's units for physical time."""
    sigma, omega = to_physical(params, 1.0)
    _, theta, N = _solve(problem, sigma, omega)
    R_groups = theta @ N.T  # (U, p) in the scaled-time basis
    # The basis functions are the same in scaled and physical time (exp(-s' tau) = exp(-s t)).
    return R_groups[problem.data["group"]] * problem.y_scale
