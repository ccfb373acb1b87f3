"""n_pairs='auto': the true order on noise-free and noisy data, with its table."""

from __future__ import annotations

import numpy as np
from test_expfit_synth import OMEGA, SIGMA, synth

import expfit
from expfit.result import FitResult


def test_auto_noise_free_picks_true_order():
    t, Y = synth(seed=21)
    f = expfit.fit(t, Y, "auto")
    assert f.n_pairs == 3
    np.testing.assert_allclose(f.sigma, SIGMA, rtol=1e-6)
    table = f.order_selection
    assert [row["n_pairs"] for row in table][:3] == [1, 2, 3]
    assert [row["chosen"] for row in table].count(True) == 1 and table[2]["chosen"]
    text = f.report()
    assert "order selection" in text and "<- chosen" in text


def test_auto_noisy_picks_true_order(tmp_path):
    t, Y = synth(seed=22)
    Y = Y + 0.003 * np.sqrt(np.mean(Y**2)) * np.random.default_rng(5).normal(size=Y.shape)
    f = expfit.fit(t, Y, "auto", max_pairs=5)
    assert f.n_pairs == 3, f.report()
    assert np.all(np.abs(f.omega - OMEGA) < 4 * f.omega_se)
    bic = {row["n_pairs"]: row["bic"] for row in f.order_selection}
    assert bic[3] < bic[2] < bic[1]
    f.save(tmp_path / "auto.json")
    assert FitResult.load(tmp_path / "auto.json").order_selection[2]["chosen"]
