"""Gradient refits (optax L-BFGS) agree with Levenberg-Marquardt, one dataset or a batch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_expfit_synth import OMEGA, SIGMA, synth

import expfit


@pytest.fixture(scope="module")
def noisy():
    t, Y = synth(seed=8)
    noise = 0.01 * np.sqrt(np.mean(Y**2))
    rng = np.random.default_rng(99)
    Ys = Y + noise * rng.normal(size=(101, *Y.shape))
    return t, Ys


def _rel(a, b):
    return float(np.max(np.abs(a / b - 1.0)))


def test_refit_from_perturbed_start_reaches_lm_optimum(noisy):
    t, Ys = noisy
    lm = expfit.fit(t, Ys[0], 3)
    start = dataclasses.replace(
        lm,
        sigma=lm.sigma * np.array([1.2, 0.85, 1.1]),
        omega=lm.omega * np.array([1.02, 0.98, 1.01]),
    )
    r = expfit.refit(start, t, Ys[0])
    assert r.converged, r.solver
    assert _rel(r.sigma, lm.sigma) < 1e-6 and _rel(r.omega, lm.omega) < 1e-6
    assert r.cost == pytest.approx(lm.cost, rel=1e-10)
    assert r.solver["method"].startswith("optax")


def test_refit_noise_free_recovers_truth():
    t, Y = synth(seed=8)
    lm = expfit.fit(t, Y, 3)
    start = dataclasses.replace(lm, sigma=lm.sigma * 1.1, omega=lm.omega * 0.99)
    r = expfit.refit(start, t, Y)
    assert _rel(r.sigma, SIGMA) < 1e-6 and _rel(r.omega, OMEGA) < 1e-6


def test_refit_batch_lm_equals_single_fits(noisy):
    """Default (LM) batch: each dataset is expfit.fit from the previous poles, to round-off."""
    t, Ys = noisy
    previous = expfit.fit(t, Ys[100], 3)
    batch = expfit.refit_batch(previous, t, Ys[:100])
    assert batch.sigma.shape == (100, 3) and batch.converged.all()
    for d in (0, 37, 99):
        lm = expfit.fit(t, Ys[d], 3, initial=(previous.sigma, previous.omega))
        # Same solver, same scaling, same start: only vmap's reassociation
        # differs (measured 2e-15); 1e-9 is the "unchanged" bar.
        np.testing.assert_allclose(batch.sigma[d], lm.sigma, rtol=1e-9)
        np.testing.assert_allclose(batch.omega[d], lm.omega, rtol=1e-9)
        assert batch.cost[d] == pytest.approx(lm.cost, rel=1e-9)
        assert batch.steps[d] == lm.solver["iterations"]


def test_refit_batch_optax_matches_individual_refits(noisy):
    t, Ys = noisy
    previous = expfit.fit(t, Ys[100], 3)
    batch = expfit.refit_batch(previous, t, Ys[:10], settings=expfit.GradientRefit())
    assert batch.converged.all()
    for d in (0, 9):
        one = expfit.refit(previous, t, Ys[d])
        np.testing.assert_allclose(batch.sigma[d], one.sigma, rtol=1e-6)
        np.testing.assert_allclose(batch.omega[d], one.omega, rtol=1e-6)
        lm = expfit.fit(t, Ys[d], 3, initial=(previous.sigma, previous.omega))
        # L-BFGS stops on ftol = 1e-13 of the cost: parameters within ~1e-8 of LM's.
        np.testing.assert_allclose(batch.sigma[d], lm.sigma, rtol=1e-6)
        assert batch.cost[d] == pytest.approx(lm.cost, rel=1e-9)


def test_refit_batch_bad_input(noisy):
    t, Ys = noisy
    previous = expfit.fit(t, Ys[0], 3)
    with pytest.raises(ValueError, match="datasets, channels, samples"):
        expfit.refit_batch(previous, t, Ys[0])
    bad = Ys[:3].copy()
    bad[2, 1, 4] = np.nan
    with pytest.raises(ValueError, match=r"Ys\[2, 1, 4\]"):
        expfit.refit_batch(previous, t, bad)
    with pytest.raises(ValueError, match="channels"):
        expfit.refit_batch(previous, t, Ys[:3, :5])
    with pytest.raises(ValueError, match="channels"):
        expfit.refit(previous, t, Ys[0, :5])
    zero = Ys[:3].copy()
    zero[1] = 0.0
    with pytest.raises(ValueError, match=r"Ys\[1\] is all zero"):
        expfit.refit_batch(previous, t, zero)
    with pytest.raises(TypeError, match="LevenbergMarquardt or a GradientRefit"):
        expfit.refit_batch(previous, t, Ys[:3], settings="lm")
