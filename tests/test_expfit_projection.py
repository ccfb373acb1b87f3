"""expfit.projection / basis: variable projection, its derivatives, the null-space basis."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from test_expfit_synth import OMEGA, SIGMA, grid, synth

import expfit
from expfit.basis import constraint_matrix, design_matrix, null_space_basis
from expfit.problem import build_problem
from expfit.projection import coefficients, cost, from_physical, residual, to_physical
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
