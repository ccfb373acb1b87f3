"""n_pairs='auto': the true order on noise-free and noisy data, with its table."""

from __future__ import annotations

import numpy as np
import pytest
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


def _aliased_record():
    """Two modes in the band and one whose 317.26 rad/s aliases to 0.99 pi/T at T = 0.01 s:
    exact samples of eq. (1), so the true poles are known."""
    t = 0.01 * np.arange(200)
    rng = np.random.default_rng(0)
    modes = [(2.0, 13.0), (3.5, 17.0), (10.0, 317.26)]
    Y = np.array(
        [
            rng.normal()
            + sum(
                np.exp(-s * t) * (a * np.sin(w * t) + b * np.cos(w * t))
                for (s, w), (a, b) in zip(modes, rng.normal(size=(3, 2)), strict=True)
            )
            for _ in range(3)
        ]
    )
    return t, Y


def test_auto_admits_an_aliased_pair():
    """With residual pairs admitted, the order that keeps the aliased pair fits to
    round-off (the exact poles, 2 pi/T - 317.26 for the alias); the default rule
    rejects it as a pair at the Nyquist bound and stops at a biased lower order."""
    t, Y = _aliased_record()
    fit = expfit.fit(t, Y, "auto", max_pairs=3, residual_pairs="admit")
    assert fit.n_pairs == 3
    np.testing.assert_allclose(fit.sigma, [2.0, 3.5, 10.0], rtol=1e-8)
    np.testing.assert_allclose(fit.omega, [13.0, 17.0, 2 * np.pi / 0.01 - 317.26], rtol=1e-8)
    np.testing.assert_array_equal(expfit.residual_pairs(fit), [False, False, True])
    assert fit.order_selection[-1]["residual_pairs"] == 1
    assert fit.order_selection[-1]["admissible"]

    plain = expfit.fit(t, Y, "auto", max_pairs=3)
    assert plain.n_pairs < 3
    row = plain.order_selection[2]
    assert not row["admissible"] and "omega_at_nyquist" in row["flags"]


def test_residual_pair_mask_bounds():
    """The mask is the flags' bounds: omega/(pi/T) < 1e-3 or > 0.98, sigma > 0.5 sigma_max."""
    from expfit.diagnostics import residual_pair_mask

    w = np.pi / 0.01
    mask = residual_pair_mask(
        np.array([1.0, 1.0, 1.0, 0.51 * 300.0, 0.49 * 300.0]),
        np.array([0.5e-3 * w, 0.99 * w, 0.5 * w, 0.5 * w, 0.5 * w]),
        w,
        300.0,
    )
    np.testing.assert_array_equal(mask, [True, True, False, True, False])


def test_residual_pairs_option_is_checked():
    t, Y = _aliased_record()
    with pytest.raises(ValueError, match="residual_pairs must be one of 'reject', 'admit'"):
        expfit.fit(t, Y, "auto", residual_pairs="allow")
    assert expfit.ResidualPairs.parse("admit") is expfit.ResidualPairs.ADMIT


def test_compiled_ahead_gives_the_same_answer(monkeypatch):
    """The search compiles order j + 1 in a background thread while it fits order j; that
    executable is the same XLA program as the jit path's, so the answers are identical
    (checked bit for bit against the search with compile-ahead switched off)."""
    import expfit.fixed_order as fixed_order
    import expfit.order as order

    monkeypatch.setattr(fixed_order, "_spare_core", lambda: True)  # whatever the load
    t, Y = synth(seed=21)
    Y = Y + 1e-3 * np.sqrt(np.mean(Y**2)) * np.random.default_rng(9).normal(size=Y.shape)
    ahead = expfit.fit(t, Y, "auto", max_pairs=4)
    assert fixed_order._AHEAD, "the search compiled nothing ahead"
    monkeypatch.setattr(order, "compile_ahead", lambda *a, **k: None)
    monkeypatch.setattr(fixed_order, "_AHEAD", {})
    plain = expfit.fit(t, Y, "auto", max_pairs=4)
    assert ahead.n_pairs == plain.n_pairs
    np.testing.assert_array_equal(ahead.sigma, plain.sigma)
    np.testing.assert_array_equal(ahead.omega, plain.omega)
    np.testing.assert_array_equal(ahead.covariance, plain.covariance)
    assert [r["bic"] for r in ahead.order_selection] == [r["bic"] for r in plain.order_selection]
