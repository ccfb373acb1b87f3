"""expfit.fit: recovery of known poles, unit invariance, standard errors vs Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from test_expfit_synth import OMEGA, SIGMA, synth

import expfit

START = (SIGMA * np.array([1.3, 0.8, 1.25]), OMEGA * np.array([0.96, 1.03, 0.98]))


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) / np.asarray(b) - 1.0)))


def test_noise_free_recovery_from_appendix_b():
    t, Y = synth()
    f = expfit.fit(t, Y, n_pairs=3)
    assert _rel(f.sigma, SIGMA) < 1e-6 and _rel(f.omega, OMEGA) < 1e-6
    assert f.converged and not f.warnings
    assert np.all(np.diff(f.omega) > 0)


@pytest.mark.parametrize("scale", [1.0, 1e-5, 1e1])
def test_unit_scale_invariance_from_a_perturbed_start(scale):
    # m/N (1e-5) and mm (1e1) data give the same relative answer and similar work.
    t, Y = synth(scale=scale)
    f = expfit.fit(t, Y, 3, initial=START)
    assert _rel(f.sigma, SIGMA) < 1e-6 and _rel(f.omega, OMEGA) < 1e-6
    assert f.converged
    ref = expfit.fit(t, Y / scale, 3, initial=START)
    assert f.solver["iterations"] >= 3  # it does not stop at its first step
    assert abs(f.solver["iterations"] - ref.solver["iterations"]) <= 1
    np.testing.assert_allclose(f.coefficients / scale, ref.coefficients, rtol=1e-6, atol=1e-9)


def test_noisy_within_three_standard_errors_and_se_matches_monte_carlo():
    t, Y = synth(seed=5)
    noise = 0.01 * np.sqrt(np.mean(Y**2))
    rng = np.random.default_rng(20240601)
    draws = []
    se = []
    for _ in range(200):
        # same shapes every draw: the solver compiles once
        f = expfit.fit(t, Y + noise * rng.normal(size=Y.shape), 3, initial=(SIGMA, OMEGA))
        assert f.converged
        draws.append(np.concatenate([f.sigma, f.omega]))
        se.append(np.concatenate([f.sigma_se, f.omega_se]))
    draws, se = np.array(draws), np.array(se)
    truth = np.concatenate([SIGMA, OMEGA])
    # every draw's estimate is within 3 of its own standard errors for most draws
    z = np.abs(draws - truth) / se
    assert np.mean(z < 3.0) > 0.98
    assert np.all(np.abs(draws[0] - truth) < 3 * se[0])
    spread = draws.std(axis=0, ddof=1)
    np.testing.assert_allclose(se.mean(axis=0), spread, rtol=0.25)
    # the noise estimate is the true noise level
    assert abs(f.noise_std / noise - 1) < 0.1


def test_noisy_fit_from_appendix_b_estimate():
    t, Y = synth(seed=6)
    Y = Y + 0.01 * np.sqrt(np.mean(Y**2)) * np.random.default_rng(7).normal(size=Y.shape)
    f = expfit.fit(t, Y, 3)
    assert f.converged
    assert np.all(np.abs(f.sigma - SIGMA) < 3 * f.sigma_se)
    assert np.all(np.abs(f.omega - OMEGA) < 3 * f.omega_se)
    assert f.solver["n_residual"] <= 20


def test_derived_standard_errors_by_delta_method():
    t, Y = synth(seed=6)
    Y = Y + 0.01 * np.random.default_rng(1).normal(size=Y.shape)
    f = expfit.fit(t, Y, 3)
    j = f.n_pairs
    for k in range(j):
        C = f.covariance[np.ix_([k, j + k], [k, j + k])]
        wn = np.hypot(f.sigma[k], f.omega[k])
        g_zeta = np.array([f.omega[k] ** 2, -f.sigma[k] * f.omega[k]]) / wn**3
        g_hz = np.array([f.sigma[k], f.omega[k]]) / (2 * np.pi * wn)
        assert f.damping_ratio_se[k] == pytest.approx(np.sqrt(g_zeta @ C @ g_zeta), rel=1e-12)
        assert f.frequency_hz_se[k] == pytest.approx(np.sqrt(g_hz @ C @ g_hz), rel=1e-12)
