"""Variable projection (Golub & Pereyra 1973): the objective in (sigma, omega) only.

For fixed nonlinear parameters the coefficients R of eq. (4)-(5) are the
least-squares solution of ``X = R Q``; the residual left after projecting the
data onto the span of the (constrained) basis is a function of sigma and omega
alone.  It is computed from a thin QR factorisation of the basis (never the
normal equations, whose condition number is the square of the basis'), as
``r = y - Q1 (Q1^T y)``.  The solver linearises it with Kaufman's (1975)
Jacobian from the shared basis of each block (:func:`linearise`: one small
QR per block and iteration, never the m n x 2j Jacobian); the reference route
lets JAX differentiate :func:`residual` straight through the QR.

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


def _solve(
    problem: Problem, sigma_s: Array, omega_s: Array, Phi: Array | None = None
) -> tuple[Array, Array, Array]:
    """(residual (m, n), theta (U, p'), N) on scaled data (``Phi``: the block basis, if known)."""
    d = problem.data
    if Phi is None:
        Qr, N = reduced_basis(problem, sigma_s, omega_s)
    else:
        N = d["N"]
        Qr = Phi @ N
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


# ---------------------------------------------------------------------------
# Kaufman's variable-projection Jacobian from the shared basis of each block


def _basis_and_pair_derivative(
    problem: Problem, sigma_s: Array, omega_s: Array
) -> tuple[Array, Array]:
    """(Phi (B, n, p), V (B, n, 2j)): the basis and the d/d sigma_k of its pair columns.

    Column pair (2k, 2k+1) = (Re g_k, Im g_k) depends on sigma_k only, so one
    forward-mode tangent (all ones) gives every d/d sigma_k.  g_k is analytic
    in its pole p_k = -sigma_k + i omega_k, so d/d sigma = -g' and
    d/d omega = i g': the omega derivatives are the same two columns,
    (Re, Im)(i g') = (-Im g', Re g') (Cauchy-Riemann), and need no second
    tangent.  The static column does not depend on the poles; the mask is
    inside the basis, so V is zero at padded samples too.
    """
    Phi, dPhi = jax.jvp(
        lambda s: block_basis(problem, s, omega_s), (sigma_s,), (jnp.ones_like(sigma_s),)
    )
    return Phi, dPhi[:, :, : 2 * problem.structure.n_pairs]


def pair_matrix(beta: Array, n_pairs: int) -> Array:
    """B(beta) (..., 2j, 2j) with d(Phi beta)/d[sigma, omega] = V B(beta).

    Rows follow V's columns (2k, 2k+1), columns the parameters [sigma_1..j,
    omega_1..j]: d/d sigma_k = a_k V_2k + b_k V_2k+1 and d/d omega_k =
    -b_k V_2k + a_k V_2k+1 (see :func:`_basis_and_pair_derivative`).
    """
    a, b = beta[..., 0 : 2 * n_pairs : 2], beta[..., 1 : 2 * n_pairs : 2]
    eye = jnp.eye(n_pairs, dtype=beta.dtype)
    sig = jnp.stack([a, b], axis=-1)[..., :, :, None] * eye[:, None, :]  # (..., j, 2, j)
    om = jnp.stack([-b, a], axis=-1)[..., :, :, None] * eye[:, None, :]
    return jnp.concatenate([sig, om], axis=-1).reshape(*beta.shape[:-1], 2 * n_pairs, 2 * n_pairs)


def _project_off(Q1: Array, V: Array) -> Array:
    """(I - Q1 Q1^T) V, twice (classical Gram-Schmidt loses orthogonality once)."""
    V = V - Q1 @ (jnp.swapaxes(Q1, -1, -2) @ V)
    return V - Q1 @ (jnp.swapaxes(Q1, -1, -2) @ V)


def linearise(params: Array, problem: Problem) -> tuple[Array, Array, Array]:
    """(cost, R, Q^T r) of the projected residual with Kaufman's Jacobian (scaled units).

    For a block with basis Phi, projector P = I - Q1 Q1^T onto the complement
    of span(Phi N) and coefficients beta_c = N theta_c, Kaufman (1975) drops
    the term of the Golub-Pereyra derivative that lies in span(Phi N):
    ``J_c = -P (dPhi/d alpha) beta_c = -(P V) B(beta_c) D``, D the chain rule
    of the sigmoid parametrisation.  With ``P V = Q_w R_w`` (thin QR, n x 2j)
    the whole Jacobian is ``J = blockdiag(Q_w) K``, ``K`` stacking
    ``-R_w B(beta_c) D`` over channels ((m 2j) x 2j), so ``K = Q_K R`` gives
    J's triangular factor and ``Q_J^T r = Q_K^T [Q_w^T r_c]_c``: the m n x 2j
    Jacobian is never formed.  J^T r is exact (the dropped term is orthogonal
    to every group's residual sum), so the stationary points are those of the
    full route.  Ties: a group's channels share beta; several grids: each
    group stacks its members' rows and gets its own P and Q_w.
    """
    st = problem.structure
    d = problem.data
    j = st.n_pairs
    sigma_s, omega_s = to_physical(params, 1.0, problem.sigma_max)
    chain = jnp.concatenate(
        [sigma_s * (1.0 - sigma_s / problem.sigma_max), omega_s * (1 - omega_s)]
    )
    Phi, V = _basis_and_pair_derivative(problem, sigma_s, omega_s)
    N = d["N"]
    Qr = Phi @ N
    if st.single_grid:
        Q1, Rt = jnp.linalg.qr(Qr[0])
        proj_coeff = Q1.T @ d["group_mean"].T  # (p', U)
        theta = jax.scipy.linalg.solve_triangular(Rt, proj_coeff, lower=False).T
        fitted = (Q1 @ proj_coeff).T
        r = (d["y"] - fitted[d["group"]]) * d["mask"][0]  # (m, n)
        Qw, Rw = jnp.linalg.qr(_project_off(Q1, V[0]))  # (n, 2j), (2j, 2j)
        t = r @ Qw  # (m, 2j)
        K = -(Rw @ pair_matrix(theta @ N.T, j) * chain)[d["group"]]  # (m, 2j, 2j)
    else:
        mm = d["member_mask"]
        rows = d["block"][d["members"]]
        A = Qr[rows] * mm[:, :, None, None]  # (U, G, n, p')
        rhs = d["y"][d["members"]] * mm[:, :, None]
        U, G, n, p = A.shape
        Q1, Rt = jnp.linalg.qr(A.reshape(U, G * n, p))
        proj_coeff = jnp.einsum("ukp,uk->up", Q1, rhs.reshape(U, G * n))
        theta = jax.vmap(lambda R, c: jax.scipy.linalg.solve_triangular(R, c, lower=False))(
            Rt, proj_coeff
        )
        r = rhs.reshape(U, G * n) - jnp.einsum("ukp,up->uk", Q1, proj_coeff)
        Vs = (V[rows] * mm[:, :, None, None]).reshape(U, G * n, 2 * j)
        Qw, Rw = jnp.linalg.qr(_project_off(Q1, Vs))  # (U, G n, 2j), (U, 2j, 2j)
        t = jnp.einsum("ukq,uk->uq", Qw, r)
        K = -(Rw @ pair_matrix(theta @ N.T, j) * chain)
    # R-only QR of [K | t]: its last column is Q_K^T t, so Q_K is never formed.
    Ra = jnp.linalg.qr(jnp.concatenate([K.reshape(-1, 2 * j), t.reshape(-1, 1)], axis=1), mode="r")
    return 0.5 * jnp.sum(r * r), Ra[: 2 * j, : 2 * j], Ra[: 2 * j, 2 * j]


def at_solution_factored(x: Array, problem: Problem) -> dict:
    """:func:`at_solution` without the (m, n, 2j) array ``A``.

    Instead of ``A`` it returns ``dbasis`` (B, n, 2j) and ``pair`` (U, 2j, 2j)
    with ``A_c = dbasis[block(c)] @ pair[group(c)]`` (see :func:`pair_matrix`;
    physical [sigma, omega], data units), which is all the joint covariance
    needs (:func:`expfit.diagnostics.joint_covariance_factored_traced`).
    """
    st = problem.structure
    om = problem.omega_max
    sigma_s, omega_s = to_physical(x, 1.0, problem.sigma_max)
    Phi, V = _basis_and_pair_derivative(problem, sigma_s, omega_s)
    _, theta, N = _solve(problem, sigma_s, omega_s, Phi)
    Bb = (Phi @ N) * problem.y_scale
    group = problem.data["group"]
    fitted = []
    start = 0
    for b, size in enumerate(st.block_sizes):
        fitted.append(theta[group[start : start + size]] @ Bb[b].T)
        start += size
    beta_s = theta @ N.T
    sw = jnp.concatenate([sigma_s, omega_s]) * om
    return dict(
        sigma=sw[: st.n_pairs],
        omega=sw[st.n_pairs :],
        beta=beta_s[group] * problem.coefficient_scale,
        fitted=jnp.concatenate(fitted, axis=0),
        theta=theta,
        basis=Bb,
        # d/d(physical sigma) = (1/omega_max) d/d(scaled sigma), times y_scale for data units
        dbasis=V * (problem.y_scale / om),
        pair=pair_matrix(beta_s, st.n_pairs),
    )
