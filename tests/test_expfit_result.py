"""FitResult: evaluation, report, exact JSON round trip, warnings."""

from __future__ import annotations

import numpy as np
from test_expfit_synth import OMEGA, SIGMA, grid, model, synth

import expfit
from expfit.result import FitResult


def _assert_same(a: FitResult, b: FitResult):
    for name in (
        "sigma",
        "omega",
        "coefficients",
        "covariance",
        "nrmse",
        "r2",
        "initial_sigma",
        "initial_omega",
        "residues",
        "static",
        "covariance_full",
    ):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    for xs, ys in ((a.times, b.times), (a.data, b.data)):
        pairs = zip(xs, ys, strict=True)
        assert all(x.tobytes() == y.tobytes() and x.shape == y.shape for x, y in pairs)
    for name in (
        "cost",
        "noise_std",
        "n_observations",
        "n_parameters",
        "solver",
        "constraints",
        "warnings",
        "info",
        "flags",
    ):
        assert getattr(a, name) == getattr(b, name), name


def test_json_round_trip_is_exact(tmp_path):
    t, Y = synth(seed=11)
    Y = Y + 1e-3 * np.random.default_rng(0).normal(size=Y.shape)
    f = expfit.fit(t, Y, 3, tie_groups=[(0, 3)], zero_initial_displacement=True)
    path = tmp_path / "fit.json"
    f.save(path)
    g = FitResult.load(path)
    _assert_same(f, g)
    assert g.report() == f.report()
    _assert_same(f, FitResult.from_json(f.to_json()))
    assert "pickle" not in path.read_text()[:100]


def test_evaluate_matches_noise_free_data_anywhere():
    t, Y = synth(seed=12)
    f = expfit.fit(t, Y, 3)
    np.testing.assert_allclose(f.evaluate(t), Y, rtol=0, atol=1e-9 * np.max(np.abs(Y)))
    t_fine = np.linspace(0, 1.5, 301)
    R = np.random.default_rng(12).normal(size=(16, 7))  # the generator's coefficients
    np.testing.assert_allclose(
        f.evaluate(t_fine), model(t_fine, R, SIGMA, OMEGA), rtol=0, atol=1e-8 * np.max(np.abs(Y))
    )
    assert f.residuals[0].shape == Y.shape and np.all(f.r2 > 1 - 1e-12)


def test_report_lists_pairs_and_solver():
    t, Y = synth(seed=12)
    text = expfit.fit(t, Y, 3).report()
    assert "3 pair(s), 16 channel(s)" in text and "levenberg-marquardt" in text
    assert "12.3650" in text


def test_warning_parameter_at_nyquist_bound():
    t = grid()
    wmax = np.pi / 0.02
    sigma, omega = np.array([1.559, 3.0]), np.array([12.365, 0.99 * wmax])
    R = np.random.default_rng(3).normal(size=(16, 5))
    f = expfit.fit(t, model(t, R, sigma, omega), 2, initial=(sigma * 1.05, omega * 0.995))
    assert any("Nyquist" in w for w in f.warnings), f.warnings


def test_warning_over_parametrised_fit():
    t, Y = synth(seed=13)
    sigma = np.concatenate([SIGMA, [SIGMA[0] * 1.0001]])
    omega = np.concatenate([OMEGA, [OMEGA[0] * 1.0001]])
    f = expfit.fit(t, Y, 4, initial=(sigma, omega))
    assert any("rank-deficient" in w or "coincide" in w for w in f.warnings), f.warnings


def test_warning_poor_fit():
    t, Y = synth(seed=13)
    f = expfit.fit(t, Y, 1)
    assert any("poor fit" in w for w in f.warnings), f.warnings


def test_json_round_trip_with_measured_inputs_and_flags():
    t, Y = synth(seed=11)
    u = 1.0 - np.exp(-t / 0.03)
    f = expfit.fit(t, Y[:4], 1, inputs=u)  # one pair for three modes: a poor fit
    assert expfit.FitFlag.POOR_FIT in f.flags and f.admissible  # poor fit is not disqualifying
    g = FitResult.from_json(f.to_json())
    _assert_same(f, g)
    assert g.inputs[0].tobytes() == u.tobytes()
    np.testing.assert_allclose(g.fitted[0], f.fitted[0], rtol=0, atol=1e-12 * np.max(np.abs(Y)))
    assert g.status is expfit.SolverStatus[f.solver["status"]]


def test_format_1_files_are_read():
    t, Y = synth(seed=12)
    f = expfit.fit(t, Y, 3)
    d = f.to_dict()
    old = {
        k: d[k] for k in d if k not in ("residues", "static", "inputs", "covariance_full", "flags")
    }
    old["format"] = "expfit.FitResult/1"
    old["solver"] = dict(d["solver"], status=int(f.status))  # format 1 wrote the integer code
    g = FitResult.from_dict(old)
    assert g.status is f.status and g.converged
    np.testing.assert_allclose(g.residues, f.residues, rtol=1e-12)
    np.testing.assert_allclose(g.static, f.static, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g.evaluate(t), Y, rtol=0, atol=1e-9 * np.max(np.abs(Y)))
