"""expfit.projection / basis: variable projection, its derivatives, the null-space basis."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_expfit_synth import OMEGA, SIGMA, grid, synth

import expfit
from expfit.basis import constraint_matrix, design_matrix, null_space_basis
from expfit.problem import build_problem
from expfit.projection import (
    at_solution,
    at_solution_factored,
    coefficients,
    cost,
    from_physical,
    residual,
    to_physical,
)
from expfit.stepbasis import step_coefficients


def _problem(static_term=True, **kw):
    t, Y = synth(seed=3)
    Y = Y + 0.05 * np.random.default_rng(0).normal(size=Y.shape)
    return build_problem([(t, Y)], 3, static_term=static_term, **kw)


def _x(problem, factor=1.07):
    sigma, omega = jnp.asarray(SIGMA * factor), jnp.asarray(OMEGA / factor)
    return from_physical(sigma, omega, problem.omega_max, problem.sigma_max * problem.omega_max)


def _central_difference(f, x, h=1e-6):
    f = jax.jit(f)
    x = np.asarray(x)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        up, down = np.asarray(f(jnp.asarray(x + e))), np.asarray(f(jnp.asarray(x - e)))
        cols.append((up - down) / (2 * h))
    return np.stack(cols, axis=-1)


def test_parametrisation_round_trip_and_bounds():
    with expfit.numerics():
        x = jnp.array([-30.0, 0.0, 30.0, -20.0, 0.0, 20.0])
        s, w = to_physical(x, 10.0, 40.0)
        assert np.all((np.asarray(s) > 0) & (np.asarray(s) < 40.0))
        assert np.all((np.asarray(w) > 0) & (np.asarray(w) < 10.0))
        s, w = jnp.asarray(SIGMA), jnp.asarray(OMEGA)
        back = to_physical(from_physical(s, w, 50.0, 150.0), 50.0, 150.0)
        np.testing.assert_allclose(np.asarray(back[0]), SIGMA, rtol=1e-14)
        np.testing.assert_allclose(np.asarray(back[1]), OMEGA, rtol=1e-14)


def test_projection_equals_independent_least_squares():
    with expfit.numerics():
        p = _problem()
        x = _x(p)
        r = np.asarray(residual(x, p)).reshape(16, -1) * p.y_scale
        beta = np.asarray(coefficients(x, p))
        s, w = (np.asarray(a) for a in to_physical(x, p.omega_max, p.sigma_max * p.omega_max))
        # [a, b, ..., d] -> residues -> the step coefficients of eq. (2)
        res = 0.5 * (beta[:, 0:6:2] - 1j * beta[:, 1:6:2])
        R = step_coefficients(-s + 1j * w, res, beta[:, -1])
    t, Y = synth(seed=3)
    Y = Y + 0.05 * np.random.default_rng(0).normal(size=Y.shape)
    Q = np.column_stack(
        [np.ones_like(t)]
        + [
            f(wk * t) * np.exp(-sk * t)
            for sk, wk in zip(s, w, strict=True)
            for f in (np.sin, np.cos)
        ]
    )
    R_ref = np.linalg.lstsq(Q, Y.T, rcond=None)[0].T
    np.testing.assert_allclose(R, R_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(r, Y - R_ref @ Q.T, rtol=1e-9, atol=1e-11)


def test_grad_and_jacfwd_match_central_differences():
    with expfit.numerics():
        for kw in (
            {},
            {"static_term": False, "zero_velocity": True},
            {"tie_groups": [(1, 4), (2, 8, 9)]},
        ):
            p = _problem(**kw)
            x = _x(p)
            g = np.asarray(jax.jit(jax.grad(cost))(x, p))
            g_fd = _central_difference(lambda v, p=p: cost(v, p), x)
            np.testing.assert_allclose(g, g_fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(g)))
            J = np.asarray(jax.jit(jax.jacfwd(residual))(x, p))
            J_fd = _central_difference(lambda v, p=p: residual(v, p), x)
            np.testing.assert_allclose(J, J_fd, rtol=1e-5, atol=1e-7 * np.max(np.abs(J)))


def test_grad_multi_grid_problem():
    with expfit.numerics():
        t1, Y1 = synth(seed=1, m=4)
        t2, Y2 = synth(seed=2, m=3, n=50)
        p = build_problem([(t1, Y1), (t2, Y2)], 3, tie_groups=[(0, 5)], zero_velocity=True)
        x = _x(p, 1.1)
        g = np.asarray(jax.jit(jax.grad(cost))(x, p))
        g_fd = _central_difference(lambda v: cost(v, p), x)
        np.testing.assert_allclose(g, g_fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(g)))


def test_null_space_basis_is_orthonormal_and_annihilated():
    C = constraint_matrix(3, True, True)
    np.testing.assert_array_equal(C, [[1, 0, 1, 0, 1, 0, 0]])  # sum_k Re(c_k) = 0
    N = null_space_basis(C, 7)
    assert N.shape == (7, 6)
    np.testing.assert_allclose(N.T @ N, np.eye(6), atol=1e-14)
    np.testing.assert_allclose(C @ N, 0.0, atol=1e-15)
    with expfit.numerics():
        s, w = jnp.asarray(SIGMA), jnp.asarray(OMEGA)
        tau = jnp.asarray(grid())
        q = np.asarray(design_matrix(tau, tau, s, w, ideal_step=True, static_term=True))
    assert q.shape == (76, 7)
    np.testing.assert_allclose(q[0], [0, 0, 0, 0, 0, 0, 1])  # g_k(0) = 0, u(0) = 1
    # Re/Im of (e^{pt} - 1)/p, written out
    p = -SIGMA + 1j * OMEGA
    g = (np.exp(np.outer(grid(), p)) - 1) / p
    np.testing.assert_allclose(q[:, 0:6:2], g.real, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(q[:, 1:6:2], g.imag, rtol=1e-13, atol=1e-15)


# ----------------------------------------------------------------------------------------
# Padding, ties, constraints and scales against least squares written out in numpy
#
# ``benchmarks/mutation_check.py`` found that nothing above pinned the projection of
# several grids of different lengths (the padding mask, the dummy members of the group
# stacks), the 1/2 of the cost, or the outputs of ``at_solution*``: the multi-grid test
# compares the gradient with finite differences of the *same* function, so a wrong (or
# NaN) objective passes.  The reference below builds every block's basis on its own,
# unpadded grid in physical units, imposes sum_k a_k = 0 by substitution
# (a_j = -sum_{k<j} a_k, not by the SVD null space of expfit.basis) and solves each
# group's stacked least-squares problem with ``numpy.linalg.lstsq``.
#
# Tolerance: both sides are float64 solutions of the same least-squares problem by
# different algebra (QR of the scaled basis vs SVD of the physical one) on well separated
# poles; 1e-9 relative to the largest entry is far above the <= 1.1e-14 differences seen and
# far below the O(1) change of any slip (a padded sample counted, a dummy member stacked,
# a coefficient row or a scale factor wrong).

SEP_SIGMA = np.array([1.5, 3.0, 5.0])
SEP_OMEGA = np.array([12.0, 25.0, 41.0])


def _step_basis(t, sigma, omega, u=None, static_term=True):
    """Physical columns [Re g_1, Im g_1, ..., (u)]: g_k = (e^{p_k t} - 1)/p_k for a step, or
    the exact first-order-hold response (variation of constants per segment) for ``u``."""
    p = -sigma + 1j * omega
    if u is None:
        g = (np.exp(np.outer(t, p)) - 1.0) / p
        uu = np.ones_like(t)
    else:
        g = np.zeros((t.size, p.size), complex)
        for n in range(t.size - 1):
            z = p * (t[n + 1] - t[n])
            e = np.exp(z)
            phi1, phi2 = (e - 1) / z, (e - 1 - z) / z**2
            h = t[n + 1] - t[n]
            g[n + 1] = e * g[n] + h * (phi1 - phi2) * u[n] + h * phi2 * u[n + 1]
        uu = u
    cols = np.stack([g.real, g.imag], axis=-1).reshape(t.size, -1)
    return np.column_stack([cols, uu]) if static_term else cols


def _substitution(n_pairs, static_term, zero_velocity):
    """T (p, p') with beta = T theta and sum_k a_k = 0 for every theta (a_j eliminated)."""
    p = 2 * n_pairs + int(static_term)
    T = np.eye(p)
    if not zero_velocity:
        return T
    last = 2 * (n_pairs - 1)
    T[last, 0:last:2] = -1.0
    return np.delete(T, last, axis=1)


def _reference(blocks, inputs, sigma, omega, ties, static_term, zero_velocity):
    """(beta (m, p), fitted [per channel, unpadded]) of the stacked least squares per group."""
    bases, rows = [], []
    for b, (t, Y) in enumerate(blocks):
        Phi = _step_basis(t, sigma, omega, None if inputs is None else inputs[b], static_term)
        bases += [Phi] * Y.shape[0]
        rows += list(Y)
    m = len(rows)
    tied = {c for g in ties for c in g}
    groups = [list(g) for g in ties] + [[c] for c in range(m) if c not in tied]
    T = _substitution(sigma.size, static_term, zero_velocity)
    beta = np.zeros((m, T.shape[0]))
    for g in groups:
        A = np.concatenate([bases[c] @ T for c in g])
        y = np.concatenate([rows[c] for c in g])
        beta[g] = T @ np.linalg.lstsq(A, y, rcond=None)[0]
    return beta, [bases[c] @ beta[c] for c in range(m)], rows, bases


def _model_derivative(t, sigma, omega, beta):
    """d/d[sigma_1..j, omega_1..j] of sum_k Re(c_k g_k(t)), c_k = a_k - i b_k, beta fixed.

    g = (e^{pt} - 1)/p: dg/dp = t e^{pt}/p - (e^{pt} - 1)/p^2; dp/dsigma = -1, dp/domega = i.
    """
    p = -sigma + 1j * omega
    e = np.exp(np.outer(t, p))
    dg = t[:, None] * e / p - (e - 1.0) / p**2
    c = beta[0 : 2 * sigma.size : 2] - 1j * beta[1 : 2 * sigma.size : 2]
    return np.concatenate([(-c * dg).real, (1j * c * dg).real], axis=1)


def _case_blocks(name):
    """(blocks, inputs, ties, static_term, zero_velocity) of one projection structure."""
    rng = np.random.default_rng(5)

    def data(t, m, u=None):
        Phi = _step_basis(t, SEP_SIGMA, SEP_OMEGA, u)
        Y = rng.normal(size=(m, Phi.shape[1])) @ Phi.T * 0.1
        return Y + 0.02 * rng.normal(size=Y.shape)  # not in the span: the residual is not zero

    t1, t2 = np.arange(76) * 0.02, np.arange(50) * 0.027
    if name == "single_ties":
        return [(t1, data(t1, 6))], None, [(1, 2), (3, 4, 5)], True, True
    if name == "grids":
        blocks = [(t1, data(t1, 4)), (t2, data(t2, 3))]
        return blocks, None, [(0, 5), (1, 2)], True, True
    if name == "grids_no_static":
        blocks = [(t1, data(t1, 3)), (t2, data(t2, 3))]
        return blocks, None, [(2, 3)], False, True
    if name == "grids_inputs":
        u1 = 1.0 - np.exp(-t1 / 0.03) + 0.05 * np.sin(9.0 * t1)
        u2 = 0.8 * (1.0 - np.exp(-t2 / 0.02))
        blocks = [(t1, data(t1, 3, u1)), (t2, data(t2, 2, u2))]
        return blocks, [u1, u2], [(0, 4)], True, False
    raise ValueError(name)


PROJECTION_CASES = ["single_ties", "grids", "grids_no_static", "grids_inputs"]


def _rel_err(got, want):
    got, want = np.asarray(got), np.asarray(want)
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


@pytest.mark.parametrize("name", PROJECTION_CASES)
def test_projection_of_padded_blocks_and_ties_equals_stacked_lstsq(name):
    """residual, cost, coefficients and at_solution* against the numpy reference.

    Padded samples (block 2 is shorter) must hold exactly zero residual and fit, and the
    cost is 1/2 sum of squares of the scaled residual over real samples only.
    """
    blocks, inputs, ties, static_term, zero_velocity = _case_blocks(name)
    with expfit.numerics():
        p = build_problem(
            blocks,
            3,
            tie_groups=ties,
            static_term=static_term,
            zero_velocity=zero_velocity,
            inputs=inputs,
        )
        sigma, omega = SEP_SIGMA * 1.04, SEP_OMEGA * 0.98  # off the data's poles
        x = from_physical(
            jnp.asarray(sigma), jnp.asarray(omega), p.omega_max, p.sigma_max * p.omega_max
        )
        r = np.asarray(jax.jit(residual)(x, p)).reshape(p.structure.n_channels, -1)
        c = float(jax.jit(cost)(x, p))
        beta = np.asarray(jax.jit(coefficients)(x, p))
        sol = {k: np.asarray(v) for k, v in jax.jit(at_solution)(x, p).items()}
        fac = {k: np.asarray(v) for k, v in jax.jit(at_solution_factored)(x, p).items()}
    beta_ref, fitted_ref, rows, _ = _reference(
        blocks, inputs, sigma, omega, ties, static_term, zero_velocity
    )
    if zero_velocity:
        np.testing.assert_allclose(beta_ref[:, 0:6:2].sum(axis=1), 0.0, atol=1e-12)
    n_max = max(t.size for t, _ in blocks)
    res_ref = np.zeros((len(rows), n_max))
    fit_ref = np.zeros((len(rows), n_max))
    for ch, (y, f) in enumerate(zip(rows, fitted_ref, strict=True)):
        res_ref[ch, : y.size] = y - f
        fit_ref[ch, : y.size] = f
    assert _rel_err(beta, beta_ref) < 1e-9
    assert _rel_err(r * p.y_scale, res_ref) < 1e-9
    assert np.all(r[res_ref == 0.0] == 0.0)  # padded samples: exactly nothing
    assert c == pytest.approx(0.5 * np.sum(res_ref**2) / p.y_scale**2, rel=1e-9)
    for out in (sol, fac):
        np.testing.assert_allclose(out["sigma"], sigma, rtol=1e-13)
        np.testing.assert_allclose(out["omega"], omega, rtol=1e-13)
        assert _rel_err(out["beta"], beta_ref) < 1e-9
        assert _rel_err(out["fitted"], fit_ref) < 1e-9
        assert np.all(out["fitted"][fit_ref == 0.0] == 0.0)
    if inputs is not None:
        return
    # the Jacobian of the data-unit model w.r.t. physical [sigma, omega] at fixed beta
    A_ref = np.zeros((len(rows), n_max, 6))
    ch = 0
    for t, Y in blocks:
        for _ in range(Y.shape[0]):
            A_ref[ch, : t.size] = _model_derivative(t, sigma, omega, beta_ref[ch])
            ch += 1
    assert _rel_err(sol["A"], A_ref) < 1e-9
    block, group = np.asarray(p.data["block"]), np.asarray(p.data["group"])
    A_fac = np.einsum("cnq,cqk->cnk", fac["dbasis"][block], fac["pair"][group])
    assert _rel_err(A_fac, A_ref) < 1e-9


def test_second_projection_pass_keeps_orthogonality():
    """_project_off projects twice: once leaves eps ||V|| of span(Q1) in a small result.

    V = Q1 c + 1e-10 w (w orthogonal to Q1): one pass of classical Gram-Schmidt returns
    1e-10 w plus rounding of size eps ||V|| ~ 1e-16 inside span(Q1), i.e. 1e-6 relative;
    the second pass removes it to ~eps relative.  1e-12 separates the two by 10^4 both ways.
    """
    from expfit.projection import _project_off

    rng = np.random.default_rng(2)
    Q1 = np.linalg.qr(rng.normal(size=(60, 5)))[0]
    w = rng.normal(size=(60, 3))
    w -= Q1 @ (Q1.T @ w)
    w -= Q1 @ (Q1.T @ w)
    V = Q1 @ rng.normal(size=(5, 3)) + 1e-10 * w
    with expfit.numerics():
        out = np.asarray(_project_off(jnp.asarray(Q1), jnp.asarray(V)))
    np.testing.assert_allclose(out, 1e-10 * w, rtol=0, atol=1e-6 * 1e-10 * np.abs(w).max())
    assert np.linalg.norm(Q1.T @ out) < 1e-12 * np.linalg.norm(out)
