"""Variable projection (Golub & Pereyra 1973): the objective in (sigma, omega) only.

For fixed nonlinear parameters the coefficients R of eq. (4)-(5) are the
least-squares solution of ``X = R Q``; the residual left after projecting the
data onto the span of the (constrained) basis is a function of sigma and omega
alone.  It is computed from a thin QR factorisation of the basis (never the
normal equations, whose condition number is the square of the basis'), as
``r = y - Q1 (Q1^T y)``, and JAX differentiates straight through the QR.

Parametrisation: ``sigma = sigma_max * sigmoid(u)`` and
``omega = omega_max * sigmoid(v)`` with ``omega_max = pi / T``, so that every
real ``(u, v)`` satisfies 0 < sigma < sigma_max and 0 < omega < pi / T (eq.
1-5 require both: a frequency above Nyquist is aliased and not identifiable,
and a decay faster than the sampling resolves is not a mode; see
:mod:`expfit.problem`).  For sigma << sigma_max this is ``sigma_max * e^u``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from expfit.basis import design_matrix
from expfit.problem import Problem


def _logit(r):
    return jnp.log(r) - jnp.log1p(-r)


def to_physical(params: Array, omega_max: float, sigma_max: float) -> tuple[Array, Array]:
    """Unconstrained ``[u_1..u_j, v_1..v_j]`` -> (sigma, omega) (units of the bounds)."""
    u, v = jnp.split(params, 2)
    return sigma_max * jax.nn.sigmoid(u), omega_max * jax.nn.sigmoid(v)


def from_physical(sigma: Array, omega: Array, omega_max: float, sigma_max: float) -> Array:
    """Inverse of :func:`to_physical`; requires 0 < sigma < sigma_max, 0 < omega < omega_max."""
    return jnp.concatenate([_logit(sigma / sigma_max), _logit(omega / omega_max)])


def block_basis(problem: Problem, sigma_s: Array, omega_s: Array) -> Array:
    """Unconstrained basis per block, (B, n, p), zero at padded samples (scaled units)."""
    st = problem.structure

    def one(tau, u):
        return design_matrix(
            tau, u, sigma_s, omega_s, ideal_step=st.ideal_step, static_term=st.static_term
        )

    Phi = jax.vmap(one)(problem.data["tau"], problem.data["u"])
    return Phi * problem.data["mask"][:, :, None]


def reduced_basis(problem: Problem, sigma_s: Array, omega_s: Array) -> tuple[Array, Array]:
    """Constrained basis per block, shape (B, n, p'), and the null-space basis N (p, p').

    ``sigma_s``/``omega_s`` are in scaled time units (divided by omega_max).
    """
    N = problem.data["N"]
    return block_basis(problem, sigma_s, omega_s) @ N, N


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
    sigma, omega = to_physical(params, 1.0, problem.sigma_max)
    r, _, _ = _solve(problem, sigma, omega)
    return r.reshape(-1)


def cost(params: Array, problem: Problem) -> Array:
    """Half the sum of squared projected residuals (scaled units)."""
    r = residual(params, problem)
    return 0.5 * jnp.dot(r, r)


def coefficients(params: Array, problem: Problem) -> Array:
    """Linear coefficients [a_1, b_1, ..., a_j, b_j, (d)] per channel (m, p), physical units.

    ``c_k = a_k - i b_k`` multiplies g_k (module :mod:`expfit.basis`).
    """
    sigma, omega = to_physical(params, 1.0, problem.sigma_max)
    _, theta, N = _solve(problem, sigma, omega)
    beta = theta @ N.T  # (U, p) scaled
    return beta[problem.data["group"]] * problem.coefficient_scale


def at_solution(x: Array, problem: Problem) -> dict:
    """Everything the diagnostics need at the solver's solution (one traced computation).

    Returns physical ``sigma``, ``omega`` (solver order), ``beta`` (m, p) physical
    linear coefficients, ``fitted`` (m, n) in data units, ``theta`` (U, p')
    scaled free coefficients, ``basis`` (B, n, p') = y_scale * Phi N (the
    Jacobian of the data-unit model w.r.t. theta) and ``A`` (m, n, 2j) = the
    Jacobian of the data-unit model w.r.t. physical ``[sigma, omega]`` at fixed
    theta (the nonlinear columns of the full Jacobian).
    """
    st = problem.structure
    om = problem.omega_max
    sigma_s, omega_s = to_physical(x, 1.0, problem.sigma_max)
    _, theta, N = _solve(problem, sigma_s, omega_s)
    sw = jnp.concatenate([sigma_s, omega_s]) * om

    def basis_physical(p):
        s, w = jnp.split(p, 2)
        return reduced_basis(problem, s / om, w / om)[0] * problem.y_scale

    Bb = basis_physical(sw)
    dB = jax.jacfwd(basis_physical)(sw)  # (B, n, p', 2j)
    group = problem.data["group"]
    fitted, A = [], []
    start = 0
    for b, size in enumerate(st.block_sizes):
        th = theta[group[start : start + size]]  # (m_b, p')
        fitted.append(th @ Bb[b].T)
        A.append(jnp.einsum("npk,mp->mnk", dB[b], th))
        start += size
    beta = (theta @ N.T)[group] * problem.coefficient_scale
    return dict(
        sigma=sw[: st.n_pairs],
        omega=sw[st.n_pairs :],
        beta=beta,
        fitted=jnp.concatenate(fitted, axis=0),
        theta=theta,
        basis=Bb,
        A=jnp.concatenate(A, axis=0),
    )
