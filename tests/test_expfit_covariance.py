"""Joint covariance of all parameters against Monte Carlo, with a static term, a tie, a constraint.

Tolerance: the standard deviation of N = 400 draws has a relative standard
error of 1/sqrt(2 (N - 1)) = 3.5 %; 12 % is 3.4 of those, so that none of the
~20 distinct parameters is expected outside it by chance (p < 1e-3 each),
while a wrong covariance (a missing Schur term, a wrong tie or scale) is off
by far more (the marginal linear variance without the pole uncertainty is
30-70 % too small here).  The median deviation must be below 5 %.
"""

from __future__ import annotations

import numpy as np
import pytest

import expfit

T = 0.01
N_DRAWS = 400
SIG = np.array([2.0, 6.0])
OM = np.array([14.0, 33.0])


def _truth(m: int = 4, seed: int = 3):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(m, 2)) + 1j * rng.normal(size=(m, 2))
    r[:, 1] -= r[:, :].real.sum(axis=1)  # sum_k Re r_ck = 0 (zero initial velocity)
    r[2] = r[1]  # channels 1 and 2 are tied
    d = rng.normal(size=m) * 0.05
    d[2] = d[1]
    return r, d


def _model(t, r, d):
    p = -SIG + 1j * OM
    g = (np.exp(np.outer(t, p)) - 1) / p  # unit-step response of 1/(s - p)
    return (2 * r @ g.T).real + d[:, None]


@pytest.fixture(scope="module")
def draws():
    t = np.arange(120) * T
    r, d = _truth()
    Y0 = _model(t, r, d)
    noise = 0.01 * np.sqrt(np.mean(Y0**2))
    rng = np.random.default_rng(2024)
    est, se, fits = [], [], []
    for _ in range(N_DRAWS):
        f = expfit.fit(
            t,
            Y0 + noise * rng.normal(size=Y0.shape),
            2,
            static_term=True,
            zero_initial_velocity=True,
            tie_groups=[(1, 2)],
            initial=(SIG, OM),
        )
        assert f.converged and f.covariance_full is not None
        vec = [f.sigma, f.omega]
        for c in range(4):
            vec += [
                np.ravel(np.stack([f.residues[c].real, f.residues[c].imag], 1)),
                f.static[c : c + 1],
            ]
        est.append(np.concatenate(vec))
        se.append(np.sqrt(np.clip(np.diag(f.covariance_full), 0, None)))
        fits.append(f)
    return np.array(est), np.array(se), fits


def test_full_covariance_layout(draws):
    est, se, fits = draws
    f = fits[0]
    labels = f.parameter_labels
    assert len(labels) == f.covariance_full.shape[0] == 4 + 4 * 5
    assert labels[:4] == ("sigma[0]", "sigma[1]", "omega[0]", "omega[1]")
    assert labels[4:9] == ("re_r[0,0]", "im_r[0,0]", "re_r[0,1]", "im_r[0,1]", "d[0]")
    C = f.covariance_full
    np.testing.assert_allclose(C, C.T, rtol=0, atol=1e-14 * np.max(np.abs(C)))
    np.testing.assert_allclose(C[:4, :4], f.covariance, rtol=1e-12)
    # tied channels 1 and 2 are the same parameters: perfectly correlated
    b1, b2 = 4 + 5, 4 + 10
    np.testing.assert_allclose(C[b1 : b1 + 5, b1 : b1 + 5], C[b2 : b2 + 5, b1 : b1 + 5], rtol=1e-12)
    # the constraint sum_k Re r_ck = 0 has zero variance
    for c in range(4):
        a = np.zeros(C.shape[0])
        a[4 + 5 * c + 0] = a[4 + 5 * c + 2] = 1.0
        assert a @ C @ a <= 1e-20 * np.max(np.diag(C))
    # and every draw satisfies it exactly
    assert np.max(np.abs(est[:, 4:24].reshape(-1, 4, 5)[:, :, [0, 2]].sum(axis=2))) < 1e-10


def test_standard_errors_match_monte_carlo(draws):
    est, se, _ = draws
    spread = est.std(axis=0, ddof=1)
    predicted = np.sqrt(np.mean(se**2, axis=0))
    free = spread > 0
    dev = np.abs(predicted[free] / spread[free] - 1)
    assert np.max(dev) < 0.12, dev
    assert np.median(dev) < 0.05, dev


def _gauss_newton_covariance(t, Y, f):
    """s^2 (J^T J)^+ from the Jacobian of the explicit model in *all* parameters.

    An independent derivation of ``covariance_full``: J is formed by forward
    differentiation of y_c(t) = sum_k 2 Re(r_ck g_k(t)) + d_c w.r.t.
    [sigma, omega, (Re r_c, Im r_c per pair, d_c) per channel], with no
    projection and no block elimination; its pseudo-inverse comes from an SVD.
    """
    import jax
    import jax.numpy as jnp

    m, j = f.residues.shape
    q = 2 * j + 1

    def model(params):
        s, w = params[:j], params[j : 2 * j]
        lin = params[2 * j :].reshape(m, q)
        r = lin[:, 0 : 2 * j : 2] + 1j * lin[:, 1 : 2 * j : 2]
        p = -s + 1j * w
        g = (jnp.exp(jnp.outer(t, p)) - 1) / p
        return ((2 * r @ g.T).real + lin[:, -1:]).ravel()

    lin = np.concatenate(
        [np.stack([f.residues.real, f.residues.imag], 2).reshape(m, 2 * j), f.static[:, None]], 1
    )
    x = np.concatenate([f.sigma, f.omega, lin.ravel()])
    with expfit.numerics():
        J = np.asarray(jax.jacfwd(model)(jnp.asarray(x)))
        res = Y.ravel() - np.asarray(model(jnp.asarray(x)))
    s2 = res @ res / (Y.size - x.size)
    col = np.linalg.norm(J, axis=0)
    _, S, Vt = np.linalg.svd(J / col, full_matrices=False)
    return s2 * (Vt.T / S**2) @ Vt / np.outer(col, col)


@pytest.mark.parametrize("path", ["fit", "refit"])
def test_full_covariance_is_gauss_newton_of_the_explicit_model(path):
    # fit computes the covariance in its compiled call, refit with the numpy
    # block elimination: both must equal the explicit Gauss-Newton covariance.
    # Tolerance, relative to sqrt(C_ii C_jj): both sides differ by rounding only
    # (2e-14 seen); an algebraic slip (a missing Schur term, a wrong scale or
    # order) changes entries by O(1), so 1e-10 separates the two by far.
    t = np.arange(120) * T
    r, d = _truth()
    Y0 = _model(t, r, d)
    rng = np.random.default_rng(7)
    Y = Y0 + 0.01 * np.sqrt(np.mean(Y0**2)) * rng.normal(size=Y0.shape)
    f = expfit.fit(t, Y, 2, static_term=True, initial=(SIG, OM))
    if path == "refit":
        f = expfit.refit(f, t, Y)
    C = f.covariance_full
    ref = _gauss_newton_covariance(t, Y, f)
    scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
    assert np.max(np.abs(C - ref) / scale) < 1e-10
