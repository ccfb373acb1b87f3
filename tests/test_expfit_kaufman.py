"""Kaufman's variable-projection Jacobian against the forward-mode Jacobian of the residual.

Two kinds of check, neither using the code's own output as the expectation:

* the linearisation itself (:func:`expfit.projection.linearise`) against an
  explicit construction: Kaufman's Jacobian ``-P (dPhi/d alpha) beta_c`` built
  from ``jax.jacfwd`` of the basis, the projector from ``numpy.linalg.lstsq``,
  and the gradient ``J^T r`` from ``jax.jacfwd`` of the projected residual
  (the Golub-Pereyra derivative), which Kaufman's must reproduce exactly;
* whole fits by the two routes (``LevenbergMarquardt(jacobian="kaufman")``,
  the default, and ``"full"``), which must reach the same stationary point.

Tolerances.  Linearisation: both sides are float64 evaluations of the same
quantity by different algebra (QR vs lstsq, two-pass projection vs
pseudo-inverse): 1e-10 relative to the largest entry, far above the 1e-14
differences seen and far below any algebraic slip (a missing chain-rule
factor, a transposed pair block: O(1)).  Fits: 1e-9 relative, the
acceptance figure for "same results"; both routes run with tolerances of
1e-13 (see ``TIGHT``), so that what is compared is the stationary point and
not where each route's stopping rule fires.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

import expfit
from expfit.basis import step_columns
from expfit.fixed_order import make_problem, start_vector
from expfit.projection import block_basis, coefficients, linearise, residual, to_physical
from expfit.validate import as_blocks, check_inputs, check_tie_groups

SIG = np.array([1.5, 3.0, 5.0])
OM = np.array([12.0, 25.0, 41.0])
"""Separated pairs: the stationary point is then fixed to ~1e-12 in float64.  (With the
close pair 16.7 / 17.3 rad/s of the paper's Table 1 the cost is so flat along their
difference that float64 fixes the optimum only to ~1e-8, on either route.)"""
T = 0.02


def _step_model(t, R, d, sigma=SIG, omega=OM):
    """Channels sum_k Re(c_k (e^{p_k t} - 1)/p_k) + d (closed form, numpy)."""
    p = -sigma + 1j * omega
    g = (np.exp(np.outer(t, p)) - 1.0) / p
    return (R @ g.T).real + d[:, None]


def _rows(rng, m, zero_velocity=False):
    c = rng.normal(size=(m, SIG.size)) + 1j * rng.normal(size=(m, SIG.size))
    c *= np.abs(-SIG + 1j * OM)  # O(1) responses
    if zero_velocity:
        c[:, -1] -= c.real.sum(axis=1)  # sum_k Re c_k = 0
    return c


def _noisy(Y, rng, level=1e-3):
    return Y + level * np.sqrt(np.mean(Y**2)) * rng.normal(size=Y.shape)


def _force(t):
    return 1.0 - np.exp(-t / 0.02) * (1.0 + 0.1 * np.sin(60.0 * t)) + 0.05 * np.sin(9.0 * t)


def _foh_data(t, u, c, d):
    """Exact first-order-hold response: the closed-form affine recursion per segment (numpy)."""
    p = -SIG + 1j * OM
    g = np.zeros((t.size, p.size), complex)
    for n in range(t.size - 1):
        h = t[n + 1] - t[n]
        z = p * h
        e = np.exp(z)
        phi1 = (e - 1) / z
        phi2 = (e - 1 - z) / z**2
        g[n + 1] = e * g[n] + h * (phi1 - phi2) * u[n] + h * phi2 * u[n + 1]
    return (c @ g.T).real + d[:, None] * u


def _case(name: str):
    """(t, Y, kwargs) of expfit.fit for each structure the projection distinguishes."""
    rng = np.random.default_rng(11 + CASES.index(name))
    t = np.arange(90) * T
    if name == "single":
        c = _rows(rng, 6)
        return t, _noisy(_step_model(t, c, rng.normal(size=6)), rng), {}
    if name == "noisy":
        c = _rows(rng, 8)
        return t, _noisy(_step_model(t, c, rng.normal(size=8)), rng, 1e-2), {}
    if name == "ties":
        c = _rows(rng, 6)
        c[2] = c[1]
        c[5] = c[4] = c[3]
        d = rng.normal(size=6)
        d[2], d[4], d[5] = d[1], d[3], d[3]
        Y = _noisy(_step_model(t, c, d), rng)
        return t, Y, dict(tie_groups=[(1, 2), (3, 4, 5)])
    if name == "grids":
        t2 = np.arange(70) * 0.027
        c = _rows(rng, 5)
        d = rng.normal(size=5)
        c[4], d[4] = c[0], d[0]  # channel 0 (block 0) and 4 (block 1) tied
        Y1 = _noisy(_step_model(t, c[:3], d[:3]), rng)
        Y2 = _noisy(_step_model(t2, c[3:], d[3:]), rng)
        return [t, t2], [Y1, Y2], dict(tie_groups=[(0, 4)])
    if name == "zero_velocity":
        c = _rows(rng, 5, zero_velocity=True)
        return (
            t,
            _noisy(_step_model(t, c, rng.normal(size=5)), rng),
            dict(zero_initial_velocity=True),
        )
    if name == "no_static":
        c = _rows(rng, 5)
        Y = _noisy(_step_model(t, c, np.zeros(5)), rng)
        return t, Y, dict(static_term=False)
    if name == "inputs":
        u = _force(t)
        c = _rows(rng, 4)
        return t, _noisy(_foh_data(t, u, c, rng.normal(size=4)), rng), dict(inputs=u)
    raise ValueError(name)


TIGHT = 1e-13
"""Solver tolerances of the route comparison: both routes run to the stationary point
itself, which is what they share, not to where each one's default stopping rule fires."""

CASES = ["single", "noisy", "ties", "grids", "zero_velocity", "no_static", "inputs"]


def _problem(t, Y, kw):
    blocks = as_blocks(t, Y, uniform=False)
    inputs = check_inputs(blocks, kw.get("inputs"))
    return make_problem(
        blocks,
        3,
        inputs=inputs,
        static_term=kw.get("static_term", True),
        zero_initial_velocity=kw.get("zero_initial_velocity", False),
        tie_groups=check_tie_groups(blocks, kw.get("tie_groups", ())),
    )


def _explicit_kaufman(x, problem):
    """Kaufman's Jacobian -P dPhi beta, explicitly: jacfwd of the basis, lstsq projector."""
    st = problem.structure
    d = {k: np.asarray(v) for k, v in problem.data.items()}
    N = d["N"]

    def basis(x):
        s, w = to_physical(x, 1.0, problem.sigma_max)
        return block_basis(problem, s, w) @ jnp.asarray(N)

    Phi = np.asarray(basis(x))  # (B, n, p')
    dPhi = np.asarray(jax.jacfwd(basis)(x))  # (B, n, p', 2j)
    beta_scaled = np.asarray(coefficients(x, problem)) / np.asarray(problem.coefficient_scale)
    theta = beta_scaled @ N  # (m, p') orthonormal N: theta = N^T beta
    n = Phi.shape[1]
    J = np.zeros((st.n_channels, n, 2 * st.n_pairs))
    for u in range(st.n_groups):  # stack the group's members (one grid: a single block)
        members = d["members"][u][d["member_mask"][u] > 0]
        A = np.concatenate([Phi[d["block"][c]] for c in members])
        dA = np.concatenate(
            [np.einsum("npk,p->nk", dPhi[d["block"][c]], theta[c]) for c in members]
        )
        proj = dA - A @ np.linalg.lstsq(A, dA, rcond=None)[0]
        for i, c in enumerate(members):
            J[c] = -proj[i * n : (i + 1) * n]
    return J.reshape(-1, 2 * st.n_pairs)


@pytest.mark.parametrize("name", CASES)
def test_linearise_is_kaufman_with_the_exact_gradient(name):
    t, Y, kw = _case(name)
    with expfit.numerics():
        problem = _problem(t, Y, kw)
        om = problem.omega_max
        x = jnp.asarray(
            start_vector(SIG * 1.03, OM * 0.98, om, float(problem.sigma_max) * om)
        )  # away from the optimum: r is not small, the Golub-Pereyra term is not zero
        c, R, qtr = (np.asarray(a) for a in jax.jit(linearise)(x, problem))
        r = np.asarray(residual(x, problem))
        J_full = np.asarray(jax.jacfwd(residual)(x, problem))
        J = _explicit_kaufman(x, problem)
    assert c == pytest.approx(0.5 * r @ r, rel=1e-12)
    JtJ = J.T @ J
    assert np.max(np.abs(R.T @ R - JtJ)) < 1e-10 * np.max(np.abs(JtJ))
    g_full = J_full.T @ r  # the exact gradient of the cost
    assert np.max(np.abs(R.T @ qtr - g_full)) < 1e-10 * np.max(np.abs(g_full))
    assert np.max(np.abs(J.T @ r - g_full)) < 1e-10 * np.max(np.abs(g_full))
    # and Kaufman's J is a different matrix (the dropped term is not zero here)
    assert np.max(np.abs(J_full.T @ J_full - JtJ)) > 1e-6 * np.max(np.abs(JtJ))


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("name", CASES)
def test_kaufman_and_full_routes_reach_the_same_fit(name):
    t, Y, kw = _case(name)
    fits = {
        jac: expfit.fit(
            t,
            Y,
            3,
            initial=(SIG * 1.03, OM * 0.98),
            solver=expfit.LevenbergMarquardt(ftol=TIGHT, xtol=TIGHT, gtol=TIGHT, jacobian=jac),
            **kw,
        )
        for jac in ("kaufman", "full")
    }
    k, f = fits["kaufman"], fits["full"]
    assert k.converged and f.converged
    # iteration counts are reported for both routes; Kaufman's Gauss-Newton model is no
    # worse on these small-residual problems (counts: a few, both)
    its_k, its_f = k.solver["iterations"], f.solver["iterations"]
    assert 1 <= its_k <= 2 * its_f + 2, (its_k, its_f)
    assert np.max(np.abs(k.sigma - f.sigma) / f.sigma) < 1e-9
    assert np.max(np.abs(k.omega - f.omega) / f.omega) < 1e-9
    assert _rel(k.residues, f.residues) < 1e-9
    assert _rel(k.static, f.static) < 1e-9 if np.any(f.static) else True
    scale = np.sqrt(np.outer(np.diag(f.covariance), np.diag(f.covariance)))
    assert np.max(np.abs(k.covariance - f.covariance) / scale) < 1e-9
    if f.covariance_full is not None:
        Cf = f.covariance_full
        d = np.clip(np.diag(Cf), 1e-300, None)
        assert np.max(np.abs(k.covariance_full - Cf) / np.sqrt(np.outer(d, d))) < 1e-9
    assert k.cost == pytest.approx(f.cost, rel=1e-12)


def _mp_step(t, s, w):
    mpmath.mp.dps = 40
    p = mpmath.mpc(-s, w)
    g = mpmath.expm1(p * t) / p
    dg = -(t * mpmath.exp(p * t) / p - mpmath.expm1(p * t) / p**2)  # d/d sigma = -dg/dp
    return complex(g), complex(dg)


@pytest.mark.parametrize(
    "sigma, omega", [(0.3, 0.9), (2.0, 0.05), (1e-6, 1e-5), (0.05, 3.0), (6.0, 0.2)]
)
def test_step_columns_and_derivative_against_mpmath(sigma, omega):
    tau = np.concatenate([[0.0, 1e-9, 0.01, 0.09, 0.11], np.linspace(0.2, 12.0, 40)])
    with expfit.numerics():
        s = jnp.asarray([sigma])
        val, der = jax.jvp(
            lambda s: step_columns(jnp.asarray(tau), s, jnp.asarray([omega])),
            (s,),
            (jnp.ones(1),),
        )
    ref = np.array([_mp_step(x, sigma, omega) for x in tau])
    got_g = np.asarray(val)[:, 0] + 1j * np.asarray(val)[:, 1]
    got_d = np.asarray(der)[:, 0] + 1j * np.asarray(der)[:, 1]
    # relative to the column's largest value: the basis is used in absolute terms
    # (a least-squares fit); a few float64 roundings (4e-16 seen, 1e-14 allowed)
    assert np.max(np.abs(got_g - ref[:, 0])) <= 1e-14 * np.max(np.abs(ref[:, 0]))
    assert np.max(np.abs(got_d - ref[:, 1])) <= 1e-14 * np.max(np.abs(ref[:, 1]))


def test_unknown_jacobian_is_refused():
    with pytest.raises(ValueError, match="jacobian='exact'.*kaufman"):
        expfit.LevenbergMarquardt(jacobian="exact")
