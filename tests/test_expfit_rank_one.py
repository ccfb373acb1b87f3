"""Rank-one residues (expfit.rank_one) against an exactly known reciprocal system.

The reference is a 3-DOF mass-spring-damper with non-proportional damping,
solved directly: its step responses from the state-space eigendecomposition,
its residue matrices ``(C v_k)(w_k^T B)`` (rank one and symmetric by
reciprocity, not by construction of the fit).
"""

from __future__ import annotations

import numpy as np
import pytest

import expfit
from expfit import FitFlag, ResidueModel

N_POINTS = 3
DT = 0.01
N_SAMPLES = 300


def _system(asymmetry: float = 0.0):
    """Poles (upper half plane) and residue matrices (k, out, in) of M x'' + C x' + K x = f."""
    M = np.diag([1.0, 1.4, 0.8])
    K = np.array([[900.0, -300.0, 0.0], [-300.0, 1100.0, -400.0], [0.0, -400.0, 700.0]])
    Cd = np.array([[6.0, -2.0, 0.0], [-2.0, 3.0, -0.5], [0.0, -0.5, 4.0]])
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ Cd]])
    B = np.vstack([np.zeros((3, 3)), Minv])
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    B = B @ (np.eye(3) + asymmetry * np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]]))
    lam, V = np.linalg.eig(A)
    W = np.linalg.solve(V, B)  # rows w_k^T B
    up = lam.imag > 0
    order = np.argsort(lam[up].imag)
    poles = lam[up][order]
    R = np.einsum("ok,ki->koi", C @ V[:, up][:, order], W[up][order])
    return poles, R


def _step_responses(poles, R, noise=0.0, seed=0):
    """Channels c = 3 i + o (response o to a unit step at i) on one grid, exact."""
    t = DT * np.arange(N_SAMPLES)
    g = (np.exp(np.outer(t, poles)) - 1.0) / poles  # (n, k)
    Y = np.empty((N_POINTS * N_POINTS, t.size))
    points = []
    for i in range(N_POINTS):
        for o in range(N_POINTS):
            Y[N_POINTS * i + o] = 2.0 * np.real(g @ R[:, o, i])
            points.append((o, i))
    if noise:
        Y = Y + noise * np.max(np.abs(Y)) * np.random.default_rng(seed).standard_normal(Y.shape)
    return t, Y, points


def _fit(t, Y, points, residues="rank_one", **kw):
    return expfit.fit(t, Y, n_pairs=3, residues=residues, points=points, **kw)


def test_noise_free_recovers_poles_and_rank_one_residues():
    poles, R = _system()
    t, Y, points = _step_responses(poles, R)
    fit = _fit(t, Y, points)
    assert fit.constraints["residues"] == "rank_one"
    assert FitFlag.RANK_ONE_REJECTED not in fit.flags
    np.testing.assert_allclose(fit.poles, poles, rtol=1e-8)
    for c, (o, i) in enumerate(points):
        np.testing.assert_allclose(fit.residues[c], R[:, o, i], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.static, 0.0, atol=1e-9 * np.max(np.abs(Y)))


def test_noisy_rank_one_beats_free_residues_over_seeds():
    """Fewer parameters for the same poles (the constrained maximum-likelihood estimate):
    on this 9-channel system the rms pole error of rank one is 1.44x smaller than that of
    free residues over these 12 seeds (per seed 0.94-2.0x); asserted at 1.25x."""
    poles, R = _system()
    err = {"rank_one": [], "free": []}
    for seed in range(12):
        t, Y, points = _step_responses(poles, R, noise=2e-3, seed=seed)
        for kind in err:
            fit = _fit(t, Y, points, residues=kind)
            err[kind].append(np.abs(fit.poles / poles - 1.0))
    rms = {k: np.sqrt(np.mean(np.square(v))) for k, v in err.items()}
    assert rms["rank_one"] < rms["free"] / 1.25, rms


def test_standard_errors_match_monte_carlo_spread():
    """Linearised SEs of sigma, omega against the spread over 40 noise seeds (rtol 0.4:
    the SD of 40 draws is known to ~11 %, so 0.4 is about 3.5 of its sigmas)."""
    poles, R = _system()
    draws, ses = [], []
    for seed in range(40):
        t, Y, points = _step_responses(poles, R, noise=2e-3, seed=100 + seed)
        fit = _fit(t, Y, points)
        assert fit.constraints["residues"] == "rank_one"
        draws.append(np.concatenate([fit.sigma, fit.omega]))
        ses.append(np.concatenate([fit.sigma_se, fit.omega_se]))
    spread = np.std(np.array(draws), axis=0, ddof=1)
    np.testing.assert_allclose(np.median(ses, axis=0) / spread, 1.0, rtol=0.4)


def test_covariance_full_maps_psi_to_symmetric_residues():
    """Reciprocal channels (o, i) and (i, o) share one residue: their variances agree and
    they are fully correlated (the same parameters), which free residues never are."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=3)
    fit = _fit(t, Y, points)
    cov = fit.covariance_full
    j, q = fit.n_pairs, 2 * fit.n_pairs + 1
    a, b = points.index((0, 1)), points.index((1, 0))
    ia, ib = 2 * j + a * q, 2 * j + b * q  # Re r_{c,1}
    np.testing.assert_allclose(fit.residues[a], fit.residues[b], rtol=1e-12)
    assert cov[ia, ia] > 0
    np.testing.assert_allclose(cov[ia, ib] / np.sqrt(cov[ia, ia] * cov[ib, ib]), 1.0, rtol=1e-8)


def test_non_reciprocal_data_are_rejected_and_the_free_fit_kept():
    """A 5 % non-reciprocity (H_01 != H_10) cannot be psi psi^T: the refinement is
    rejected by the likelihood ratio and the materiality bound, the free fit returned."""
    poles, R = _system(asymmetry=0.05)
    t, Y, points = _step_responses(poles, R, noise=1e-3, seed=1)
    fit = _fit(t, Y, points)
    free = _fit(t, Y, points, residues="free")
    assert FitFlag.RANK_ONE_REJECTED in fit.flags
    assert not FitFlag.RANK_ONE_REJECTED.disqualifying
    assert fit.info["rank_one_rejected"]["excess_rms"] > expfit.rank_one.REJECT_EXCESS_RMS
    np.testing.assert_array_equal(fit.sigma, free.sigma)
    assert any("free residues kept" in w for w in fit.warnings)


def test_partial_inputs_complete_the_mode_shapes():
    """Inputs at points 0 and 1 only (6 channels): psi is still determined; the unseen
    entry R[2, 2] = psi_2^2 follows and matches the system's."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R)
    keep = [c for c, (_, i) in enumerate(points) if i < 2]
    fit = expfit.fit(t, Y[keep], n_pairs=3, residues="rank_one", points=[points[c] for c in keep])
    np.testing.assert_allclose(fit.poles, poles, rtol=1e-8)
    psi_sq = fit.residues[keep.index(points.index((2, 0)))] ** 2 / fit.residues[0]
    np.testing.assert_allclose(psi_sq, R[:, 2, 2], rtol=1e-6)


def test_measured_input_path_is_exact():
    """A ramped force (first-order hold exact for a piecewise-linear input), one block
    per input: the rank-one fit recovers the poles of the noise-free responses."""
    poles, R = _system()
    t = DT * np.arange(N_SAMPLES)
    u = np.clip(t / 0.05, 0.0, 1.0)  # a 50 ms ramp, linear between samples
    # exact FOH response of 1/(s - p) to u: integrate the ramp analytically
    t_r = 0.05

    def ramp_response(p):
        def h(tt):  # response to the ramp t/t_r starting at 0
            tt = np.maximum(tt, 0.0)
            return ((np.exp(p * tt) - 1.0) / p - tt) / (p * t_r)

        return h(t) - h(t - t_r)

    g = np.stack([ramp_response(p) for p in poles], axis=1)
    blocks, points = [], []
    for i in range(N_POINTS):
        blocks.append(np.stack([2.0 * np.real(g @ R[:, o, i]) for o in range(N_POINTS)]))
        points += [(o, i) for o in range(N_POINTS)]
    start = (-poles.real * 1.02, poles.imag * 0.99)  # the rank-one stage is under test here
    fit = expfit.fit(
        [t] * N_POINTS,
        blocks,
        n_pairs=3,
        inputs=[u] * N_POINTS,
        residues="rank_one",
        points=points,
        initial=start,
    )
    assert fit.constraints["residues"] == "rank_one"
    np.testing.assert_allclose(fit.poles, poles, rtol=1e-8)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(residues="rank_one"), "needs points"),
        (dict(residues="rank_one", points=[(0, 0)] * 4), "4 \\(response, input\\) pairs for 9"),
        (dict(residues="rank-1", points=None), "residues must be one of"),
        (
            dict(residues="rank_one", zero_initial_velocity=True, points=[(0, 0)] * 9),
            "zero_initial_velocity=True is not supported",
        ),
        (dict(residues="rank_one", points=[(0, 2)] * 9), "never names point\\(s\\) \\[1\\]"),
    ],
)
def test_bad_options_are_refused(kwargs, match):
    poles, R = _system()
    t, Y, _ = _step_responses(poles, R)
    with pytest.raises(ValueError, match=match):
        expfit.fit(t, Y, n_pairs=3, **kwargs)


def test_residue_model_parses_values():
    assert ResidueModel.parse("rank_one") is ResidueModel.RANK_ONE
    assert ResidueModel.parse(ResidueModel.FREE) is ResidueModel.FREE


def test_same_optimum_as_an_independent_scipy_least_squares():
    """A second implementation of the same model: scipy's Levenberg-Marquardt over
    (sigma, omega, psi) on y_c = d_c + sum_k Re(psi_o psi_i e^{p_k t}) (the step model
    with a free constant, equivalent to expfit's static term for an ideal step), the
    constants eliminated by their means.  Both must find the same maximum-likelihood poles
    on noisy data (to the solvers' tolerances), not merely both be close to the truth."""
    from scipy.optimize import least_squares

    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=11)
    fit = _fit(t, Y, points)
    assert fit.constraints["residues"] == "rank_one"
    scale = np.max(np.abs(Y))
    Yc = (Y - Y.mean(axis=1, keepdims=True)) / scale
    o_idx = np.array([p[0] for p in points])
    i_idx = np.array([p[1] for p in points])
    j = 3

    def res(x):
        p = -np.exp(x[:j]) + 1j * x[j : 2 * j]
        psi = (x[2 * j : 5 * j] + 1j * x[5 * j :]).reshape(j, N_POINTS)
        E = np.exp(np.outer(p, t))  # (k, n)
        model = np.real(np.einsum("kc,kn->cn", psi[:, o_idx] * psi[:, i_idx], E))
        return (Yc - (model - model.mean(axis=1, keepdims=True))).ravel()

    # start: the exact poles and the exact mode shapes' Takagi factors (psi psi^T = w R,
    # w = 2 / p for the step response's e^{pt} coefficient)
    psi0 = []
    for k in range(j):
        C = 2.0 * R[k] / poles[k] / scale
        U, S, _ = np.linalg.svd(C)
        u = U[:, 0]
        psi0.append(np.sqrt(S[0]) * np.exp(0.5j * np.angle(np.conj(u) @ C @ np.conj(u))) * u)
    psi0 = np.array(psi0)
    x0 = np.r_[np.log(-poles.real), poles.imag, psi0.real.ravel(), psi0.imag.ravel()]
    sol = least_squares(res, x0, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    p_scipy = -np.exp(sol.x[:j]) + 1j * sol.x[j : 2 * j]
    p_scipy = p_scipy[np.argsort(p_scipy.imag)]
    np.testing.assert_allclose(fit.poles, p_scipy, rtol=1e-7)
    assert np.max(np.abs(fit.poles / poles - 1)) > 1e-5  # noisy: not the truth itself


def test_refit_keeps_the_rank_one_model():
    """expfit.refit of a rank-one fit on new data refines to rank one again: the same
    result as fitting the new data from scratch (same model, same optimum)."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=21)
    first = _fit(t, Y, points)
    t, Y2, _ = _step_responses(poles, R, noise=2e-3, seed=22)
    again = expfit.refit(first, t, Y2)
    direct = _fit(t, Y2, points)
    assert again.constraints["residues"] == "rank_one"
    np.testing.assert_allclose(again.poles, direct.poles, rtol=1e-7)


def test_a_pair_kept_free_keeps_the_exact_residues():
    """free_pairs: one pair with free residues (the residual-pair path of the model) next
    to two rank-one pairs; noise-free, every residue is still the system's own."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R)
    free = _fit(t, Y, points, residues="free")
    fit = expfit.refine_rank_one(free, points, free_pairs=np.array([False, True, False]))
    assert fit.constraints["residues"] == "rank_one"
    assert fit.constraints["free_residue_pairs"] == [1]
    np.testing.assert_allclose(fit.poles, poles, rtol=1e-8)
    for c, (o, i) in enumerate(points):
        np.testing.assert_allclose(fit.residues[c], R[:, o, i], rtol=1e-6, atol=1e-9)


def test_consistency_chi_square_is_a_chi_square_on_rank_one_data():
    """rank_one_consistent on noisy data of a rank-one system: each pair's statistic is a
    draw of chi-square with 2 (entries - P) = 6 degrees of freedom (6 distinct entries of a
    symmetric 3 x 3, 3 points), so inside its 1e-4 .. 1 - 1e-4 quantiles; its misfit is at
    the noise level (0.04-2 % here), below the cluster bound."""
    from scipy.stats import chi2

    from expfit.rank_one import PAIR_MISFIT_MAX, rank_one_consistent

    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=5)
    free = _fit(t, Y, points, residues="free")
    ok, stats, misfit = rank_one_consistent(free, points)
    assert ok.all()
    assert np.all(stats > chi2.ppf(1e-4, 6)) and np.all(stats < chi2.ppf(1 - 1e-4, 6)), stats
    assert np.all(misfit < PAIR_MISFIT_MAX), misfit


def test_statistics_and_solver_report_in_data_units():
    """The result's statistics are those of its own residual: r2 and NRMSE recomputed here
    from the fitted curves, the cost in data units, the start (the free fit's poles) at
    most a few iterations from the optimum and never below the final cost."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=8)
    fit = _fit(t, Y, points)
    assert fit.constraints["residues"] == "rank_one"
    F = fit.fitted_curves[0]
    E = Y - F
    r2 = 1.0 - np.sum(E**2, axis=1) / np.sum((Y - Y.mean(axis=1, keepdims=True)) ** 2, axis=1)
    np.testing.assert_allclose(fit.r2, r2, rtol=1e-12)
    np.testing.assert_allclose(fit.nrmse, np.sqrt(np.mean(E**2, axis=1)) / np.ptp(Y, axis=1))
    assert fit.cost == pytest.approx(0.5 * np.sum(E**2), rel=1e-12)
    assert fit.cost <= fit.solver["initial_cost"] < 10 * fit.cost
    assert fit.solver["iterations"] <= 12
    dof = Y.size - fit.n_parameters
    assert fit.noise_std == pytest.approx(np.sqrt(np.sum(E**2) / dof), rel=1e-12)


def test_a_noisy_single_mode_is_consistent_by_chi_square():
    """At 5 % noise a weak pair's residues miss rank one by more than the cluster bound
    (its misfit is noise), but the chi-square statistic, scaled by their standard errors,
    says it is noise: the pair is still shaped."""
    from expfit.rank_one import PAIR_MISFIT_MAX, rank_one_consistent

    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=5e-2, seed=2)
    free = _fit(t, Y, points, residues="free")
    ok, stats, misfit = rank_one_consistent(free, points)
    noisy = misfit > PAIR_MISFIT_MAX
    assert noisy.any(), misfit
    assert ok[noisy].all(), (stats, misfit)


def test_json_round_trip_keeps_the_rank_one_model(tmp_path):
    """FitResult.save / load: the residue model, its points and the residues survive."""
    poles, R = _system()
    t, Y, points = _step_responses(poles, R, noise=2e-3, seed=3)
    fit = _fit(t, Y, points)
    fit.save(tmp_path / "fit.json")
    back = expfit.FitResult.load(tmp_path / "fit.json")
    assert back.constraints["residues"] == "rank_one"
    assert [tuple(p) for p in back.constraints["points"]] == points
    np.testing.assert_array_equal(back.residues, fit.residues)
    np.testing.assert_array_equal(back.poles, fit.poles)
