"""gqcar.uncertainty: covariance of the modal model and its propagation through the chain.

Independent expected values:

* the derivative of G: ``jax.jacfwd`` of the traceable chain against the closed-form
  differential, and central finite differences of :func:`gqcar.chain.chain_frequency_response`
  / :func:`gqcar.chain.ground_to_body` / :func:`gqcar.build.build` on perturbed models;
* the covariance: the standard errors of sigma and omega that :mod:`expfit` computes
  (variable projection, its own Jacobian) for the same fit;
* the whole: a 200-draw Monte Carlo of real refits (the LM fit of :mod:`expfit`) of
  noisy step tests of the reference vehicle, through the real chain, whose spread of
  |G_11| at the hop and of the hop frequency must match the predicted standard errors
  within 25 %.  The
  standard deviation of N = 200 draws has a relative standard error of
  1/sqrt(2N) = 5 %, so 25 % is five of those.
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar import uncertainty as U
from gqcar.build import build
from gqcar.chain import chain_frequency_response, ground_to_body
from gqcar.params import paper_baseline
from gqcar.plan import reference_model


def modal_model(theta: np.ndarray, n_pairs: int, like):
    """A :class:`gqcar.modal.ModalModel` with parameters ``theta`` (either constructor form)."""
    from gqcar.modal import ModalModel

    sigma, omega, r, D = (np.asarray(a) for a in U.unpack(np.asarray(theta), n_pairs))
    try:
        return ModalModel(
            sigma=sigma,
            omega=omega,
            residues_m_per_N=r,
            static_compliance_m_per_N=D,
        )
    except TypeError:  # step-basis form: R0 = D - sum Re w, sin = -Im w, cos = Re w, w = 2r/p
        w = 2.0 * r / (-sigma + 1j * omega)[None, None, :]
        coef = np.empty((4, 4, 2 * n_pairs + 1))
        coef[:, :, 0] = D - w.real.sum(axis=2)
        coef[:, :, 1::2] = -w.imag
        coef[:, :, 2::2] = w.real
        return ModalModel(
            sigma=sigma,
            omega=omega,
            coefficients_m_per_N=coef,
            zero_initial_displacement=bool(np.all(D == 0)),
            zero_initial_velocity=True,
        )


@pytest.fixture(scope="module")
def truth():
    """The reference vehicle's four modes below 30 Hz (exact residues), x'(0) = 0 imposed."""
    m = reference_model()
    r = m.residues_m_per_N.copy()
    # put the truth on the constraint surface sum_k Re r = 0 (the fitted model class)
    r.real[:, :, -1] -= r.real.sum(axis=2)
    theta = U.pack(m.sigma, m.omega, r, np.zeros((4, 4)))
    return theta, m.n_pairs, modal_model(theta, m.n_pairs, None)


@pytest.fixture(scope="module")
def car():
    return paper_baseline()


def _tests(rate=50.0, duration=1.5, force=1000.0, corners=("FL", "FR", "RL", "RR")):
    t = np.arange(int(round(duration * rate)) + 1) / rate
    return [(c, t, np.full(t.size, force)) for c in corners]


def test_layout_roundtrip_and_step_form(truth):
    theta, j, model = truth
    sig, om, r, D = U.modal_arrays(model)
    np.testing.assert_allclose(U.pack(sig, om, r, D), theta, rtol=1e-12, atol=1e-18)
    lay = U.ModelLayout(j)
    assert lay.size == theta.size
    assert theta[lay.re(1, 2, 3)] == pytest.approx(r[1, 2, 3].real)
    assert theta[lay.im(3, 0, 1)] == pytest.approx(r[3, 0, 1].imag)


def test_structure_ties_and_constraint():
    st = U.fit_structure(3, ("FL", "RL"), lateral_symmetry=True)
    assert len(st.groups) == 6  # symmetric 4x4 with mirror symmetry: 6 distinct responses
    st4 = U.fit_structure(3, ("FL", "FR", "RL", "RR"))
    assert len(st4.groups) == 10  # reciprocity alone: a symmetric 4x4
    T = st4.expansion()
    phi = np.random.default_rng(0).normal(size=st4.size)
    sig, om, r, D = (np.asarray(a) for a in U.unpack(T @ phi, 3))
    np.testing.assert_allclose(r, np.transpose(r, (1, 0, 2)), atol=0)  # reciprocity
    np.testing.assert_allclose(r.real.sum(axis=2), 0.0, atol=1e-12)  # x'(0) = 0
    assert np.all(D == 0)
    with pytest.raises(ValueError, match="no test records"):
        U.fit_structure(3, ("FL",), reciprocity=True)


def test_chain_differential_matches_autodiff_and_chain_module(truth, car):
    import jax
    import jax.numpy as jnp

    from expfit import numerics

    theta, j, model = truth
    s = 2j * np.pi * np.geomspace(0.3, 60, 25)
    L = np.random.default_rng(1).normal(size=(theta.size, 3)) * np.abs(theta)[:, None] * 1e-3
    G, dG = U.chain_tangents(theta, j, car, s, L)
    # the pointwise chain of gqcar.chain (an independent implementation of eq. 16-25)
    np.testing.assert_allclose(G, chain_frequency_response(model, car, s), rtol=1e-9)
    with numerics():
        J = np.asarray(jax.jacfwd(U.chain_jnp)(jnp.asarray(theta), j, U._car_arrays(car), s))
    np.testing.assert_allclose(dG, J @ L, rtol=1e-8, atol=1e-12 * np.max(np.abs(dG)))


def test_propagate_against_finite_differences(truth, car):
    """Rank-one covariance d d^T: the predicted std of f is |grad f . d|, to compare with
    central differences of the chain, of the state matrix of gqcar.chain and of build()."""
    theta, j, model = truth
    rng = np.random.default_rng(2)
    d = rng.normal(size=theta.size) * np.abs(theta) * 2e-3
    # keep the perturbation in the fitted model class: x'(0) = 0 and D = 0
    st = U.fit_structure(j, ("FL", "FR", "RL", "RR"))
    T = st.expansion()
    d = T @ np.linalg.lstsq(T, d, rcond=None)[0]
    f = np.array([1.0, 2.1, 5.0, 11.0, 12.4, 14.0])
    # the paper's plain balred (band_hz=None) on both sides; the default band-limited
    # reduction is differenced the same way (its own propagate/build pair below)
    unc = U.propagate(model, np.outer(d, d), car, "FL", f, order=6, band_hz=None)
    h = 1e-3
    mp, mm = modal_model(theta + h * d, j, None), modal_model(theta - h * d, j, None)
    s = 2j * np.pi * np.concatenate([[0.0], f])
    gp = chain_frequency_response(mp, car, s)[:, 0, 0]
    gm = chain_frequency_response(mm, car, s)[:, 0, 0]
    fd_abs = np.abs((np.abs(gp) - np.abs(gm)) / (2 * h))
    np.testing.assert_allclose(unc.G_abs_std, fd_abs[1:], rtol=1e-4)
    assert unc.dc_gain_std == pytest.approx(abs((gp[0] - gm[0]).real / (2 * h)), rel=1e-4)
    fd_phase = np.abs(np.angle(gp[1:] / gm[1:]) / (2 * h))
    np.testing.assert_allclose(unc.G_phase_std_rad, fd_phase, rtol=1e-4)

    # full-order hop pole: eigenvalues of gqcar.chain's own state space
    hop0 = unc.wheel_hop_full
    lam = [np.linalg.eigvals(ground_to_body(m, car).A) for m in (mp, mm)]
    p0 = hop0.frequency_hz * 2 * np.pi
    near = [x[np.argmin(np.abs(np.abs(x) - p0) + 1e3 * (x.imag <= 0))] for x in lam]
    fd_hop = abs(abs(near[0]) - abs(near[1])) / (2 * h) / (2 * np.pi)
    assert hop0.frequency_hz_std == pytest.approx(fd_hop, rel=1e-3)

    # reduced model: build() of the perturbed models (its own realisation and reduction)
    bp, bm = build(mp, car, band_hz=None), build(mm, car, band_hz=None)
    fd_red = abs(bp.wheel_hop_hz - bm.wheel_hop_hz) / (2 * h)
    # the module differences at 0.05 sd, this test at 1e-3: agreement to second order
    assert unc.wheel_hop.frequency_hz_std == pytest.approx(fd_red, rel=2e-2)
    assert unc.wheel_hop.frequency_hz == pytest.approx(
        build(model, car, band_hz=None).wheel_hop_hz, rel=1e-9
    )
    # the default, frequency-limited reduction: the same agreement
    band = U.propagate(model, np.outer(d, d), car, "FL", f, order=6)
    bp, bm = build(mp, car), build(mm, car)
    fd_band = abs(bp.wheel_hop_hz - bm.wheel_hop_hz) / (2 * h)
    assert band.wheel_hop.frequency_hz_std == pytest.approx(fd_band, rel=2e-2)


def test_fisher_matches_expfit_standard_errors(car):
    """The Gauss-Newton covariance of the full Jacobian (this module) against expfit's
    variable-projection standard errors of sigma and omega, on one fit of the reference."""
    from gqcar.identify import fit_step_tests
    from gqcar.reference import fox_like, with_noise

    veh = fox_like()
    tests = with_noise(veh.step_tests(corners=("FL", "RL")), displacement_noise_m=2e-5, seed=3)
    # x(0) = 0 (no residual compliance): a stable G on this car; free residues, the
    # structure fisher_covariance linearises (rank-one residues have fewer parameters)
    idf = fit_step_tests(tests, 4, static_term=False, residues="free")
    mc = U.model_covariance(idf, source="fisher")
    s_se, w_se = mc.sigma_omega_std()
    # identical in exact arithmetic (Golub & Pereyra 1973); the residual variance uses
    # the same dof; 2 % covers the rounding of two different Jacobians
    np.testing.assert_allclose(s_se, idf.fit.sigma_se, rtol=0.02)
    np.testing.assert_allclose(w_se, idf.fit.omega_se, rtol=0.02)
    if getattr(idf.fit, "covariance_full", None) is not None:
        # expfit's joint covariance mapped channel -> cell: the same matrix
        via_fit = U.covariance_from_fit(idf)
        np.testing.assert_allclose(via_fit.std(), mc.std(), rtol=0.02, atol=1e-30)
    back = U.ModelCovariance.from_dict(mc.to_dict(), idf.model)
    sd = np.where(mc.std() > 0, mc.std(), 1.0)
    # the factor reproduces the matrix to rounding, relative to the standard deviations
    assert np.max(np.abs(back.covariance - mc.covariance) / np.outer(sd, sd)) < 1e-9
    unc = U.propagate(idf.model, mc, car, "FL", np.geomspace(0.5, 40, 60), order=6)
    d = unc.to_dict()
    for key in ("freq_hz", "G_abs", "G_abs_std", "dc_gain_std", "wheel_hop_hz_std"):
        assert key in d
    assert np.all(np.asarray(d["G_abs_std"]) > 0) and d["wheel_hop_hz_std"] > 0


def _refit_draws(n_draws: int, noise_m: float, seed: int):
    """The real pipeline on the reference vehicle, refitted ``n_draws`` times.

    The four step tests of :func:`gqcar.reference.fox_like` (50 Hz, 1.5 s, its modes
    above 30 Hz included: the fit's model form is not the truth's) with white
    displacement noise (:func:`gqcar.reference.with_noise`), fitted at j = 4 by
    :func:`gqcar.identify.fit_step_tests` (draw 0, what a user has) and refitted by
    :func:`expfit.fit` with that fit's constraints and ties, started from the
    noise-free fit's poles (the LM solve of the real fit, without its order search).
    Returns ``(identified draw 0, car, models of the other draws)``."""
    import expfit
    from gqcar.identify import fit_step_tests
    from gqcar.modal import ModalModel
    from gqcar.reference import fox_like, with_noise

    veh = fox_like()
    car = paper_baseline()
    clean = veh.step_tests(dt_s=0.02, duration_s=1.5)
    start = fit_step_tests(clean, 4).fit
    user = fit_step_tests(with_noise(clean, displacement_noise_m=noise_m, seed=seed), 4)
    labels = [f"{e}->{p}" for e in U.CORNERS for p in U.CORNERS]
    assert list(user.channel_labels) == labels  # the channel order rebuilt below
    # the user fit's model: its ties, static term and residue model (rank one, with the
    # channels' points), refitted the way expfit.fit fits it
    c = user.fit.constraints
    keys = ("static_term", "zero_initial_velocity", "tie_groups", "residues", "points")
    opts = {k: c[k] for k in keys if k in c}
    t = next(iter(clean)).time_s
    models = []
    for d in range(n_draws):
        tests = with_noise(clean, displacement_noise_m=noise_m, seed=seed + 1 + d)
        Y = np.concatenate([np.asarray(g.receptance_m_per_N, float) for g in tests])
        fit = expfit.fit(
            t,
            Y,
            n_pairs=4,
            initial=(start.sigma, start.omega),
            residual_pairs=expfit.ResidualPairs.ADMIT,
            **opts,
        )
        models.append(
            ModalModel(
                sigma=np.asarray(fit.sigma),
                omega=np.asarray(fit.omega),
                residues_m_per_N=np.asarray(fit.residues).reshape(4, 4, -1),
                static_compliance_m_per_N=np.asarray(fit.static).reshape(4, 4),
            )
        )
    return user, car, models


@pytest.mark.timeout(1200)
def test_monte_carlo_200_real_refits():
    """Predicted standard errors against 200 real refits of noisy reference-vehicle tests.

    From one noisy fit (what a user has), :func:`gqcar.uncertainty.model_covariance`
    and :func:`gqcar.uncertainty.propagate` predict the standard error of |G_11| at the
    hop and of the full-order wheel-hop frequency; 200 other noise draws, each refitted
    by the real LM fit and taken through the real chain (:func:`gqcar.chain.ground_to_body`,
    what :func:`gqcar.build.build` reduces), give the spread.  The standard deviation of
    N = 200 draws has a relative standard error of 1/sqrt(2N) = 5 %; the prediction comes
    from one fit (its residual RMS estimates the noise to ~1/sqrt(n_obs), 1 %) and is a
    linearisation of a slightly non-linear fit: 25 % is five sampling errors, and 200
    draws are the fewest for which it is.  (G_red's hop, through the balanced reduction
    of every draw, is measured by ``benchmarks/bench_uncertainty.py``.)
    """
    noise = 5e-5  # 0.05 mm on a 1000 N step (about 0.1 % of the static deflection)
    user, car, models = _refit_draws(200, noise, seed=7)
    f_hop = 12.36
    cov = U.model_covariance(user)
    unc = U.propagate(user.model, cov, car, "FL", np.array([f_hop]), order=None)
    p_ref = 2 * np.pi * unc.wheel_hop_full.frequency_hz
    g_abs, hop = [], []
    for m in models:
        G = ground_to_body(m, car)
        g_abs.append(abs(G.frequency_response(np.array([2j * np.pi * f_hop]))[0, 0, 0]))
        lam = np.linalg.eigvals(G.A)
        lam = lam[lam.imag > 0]
        hop.append(abs(lam[np.argmin(np.abs(np.abs(lam) - p_ref))]) / (2 * np.pi))
    mc = {"abs_G11_at_hop": np.std(g_abs, ddof=1), "hop_full_hz": np.std(hop, ddof=1)}
    pred = {
        "abs_G11_at_hop": float(unc.G_abs_std[0]),
        "hop_full_hz": float(unc.wheel_hop_full.frequency_hz_std),
    }
    for k in mc:
        assert pred[k] == pytest.approx(mc[k], rel=0.25), (k, pred[k], mc[k])
    # the user's fit lies within the scatter of the others: one draw of the same law
    assert abs(np.mean(hop) - unc.wheel_hop_full.frequency_hz) < 4 * mc["hop_full_hz"]


def test_supported_range_and_warnings(truth, car):
    theta, j, model = truth
    st = U.fit_structure(j, ("FL", "FR", "RL", "RR"))
    f = np.geomspace(0.2, 60, 200)
    # 20 Hz sampling: Nyquist 10 Hz, below the 12.4 Hz hop and the 18.5 Hz torsion mode
    cov = U.fisher_covariance(model, st, _tests(rate=20.0), 1e-6)
    unc = U.propagate(model, cov, car, "FL", f, order=None)
    rng = U.supported_range(unc, model, 1 / 20.0, 1.5)
    assert rng.nyquist_hz == pytest.approx(10.0)
    assert rng.highest_mode_hz == pytest.approx(
        np.max(np.hypot(*theta[: 2 * j].reshape(2, j))) / (2 * np.pi)
    )
    assert rng.high_limit is U.SupportLimit.NYQUIST and rng.high_hz == pytest.approx(10.0)
    assert rng.low_hz == pytest.approx(1 / 1.5)
    warns = U.support_warnings(rng, unc.wheel_hop_full.frequency_hz, [2.1, 18.5])
    flags = [w.flag for w in warns]
    assert flags == [U.SupportFlag.HOP_ABOVE, U.SupportFlag.POLE_ABOVE]
    assert "12.4 Hz is outside 0.667-10 Hz" in warns[0].message
    # a noisy test: the band is wider than 10 % somewhere below Nyquist and highest mode
    noisy = U.fisher_covariance(model, st, _tests(rate=100.0), 2e-3)
    un = U.propagate(model, noisy, car, "FL", f, order=None)
    rn = U.supported_range(un, model, 0.01, 1.5)
    width = 2 * 1.959963984540054 * un.G_abs_std / un.G_abs  # the definition, recomputed
    assert rn.high_limit is U.SupportLimit.BAND_WIDTH
    k = int(np.searchsorted(f, rn.band_width_hz))
    assert width[k] > 0.10 and np.all(width[(f >= rn.low_hz) & (f < rn.band_width_hz)] <= 0.10)


def test_model_form_indicator(truth, car):
    theta, j, model = truth
    st = U.fit_structure(j, ("FL", "FR", "RL", "RR"))
    f = np.geomspace(0.5, 30, 120)
    cov = U.fisher_covariance(model, st, _tests(rate=100.0), 1e-5)
    unc = U.propagate(model, cov, car, "FL", f, order=None)
    same = U.compare_orders(model, unc, model, car)
    assert same.max_relative_difference < 1e-12 and same.flag is None
    shifted = theta.copy()
    shifted[:j] *= 1.3  # 30 % more damping on every body mode: a different model form
    other = U.compare_orders(model, unc, modal_model(shifted, j, None), car)
    assert other.flag is U.SupportFlag.MODEL_FORM and other.max_z > U.MODEL_FORM_Z
    assert other.max_relative_difference > 0.05


# ------------------------------------------- REDUCED_HOP_NONLINEAR: when it must fire
def test_reduced_hop_nonlinear_fires_where_the_reduction_switches(truth, car):
    """Scaling the residues of the 18.5 Hz frame torsion by 1 + c makes order 6 trade the
    wheel hop for the torsion: between c = 0.25 and 0.4 the G_red "hop" slides from 11.9
    to 18 Hz.  At the bottom of that slide (its minimum in c, found here by golden
    section) the tangent is zero, so the delta method gives a standard error of about
    zero while one standard deviation of c (0.04) moves the hop by tenths of a Hz: the
    flag must fire.  At c = 0 with a small standard deviation (0.002) the hop is linear
    and it must not."""
    theta, j, _ = truth
    lay = U.ModelLayout(j)
    k = int(np.argmax(theta[j : 2 * j]))  # the torsion: the fastest body mode
    d = np.zeros_like(theta)
    for e in range(4):
        for p in range(4):
            for idx in (lay.re(e, p, k), lay.im(e, p, k)):
                d[idx] = theta[idx]

    def hop(c):  # the paper's plain balred: the reduction that trades the hop away
        return build(modal_model(theta + c * d, j, None), car, band_hz=None).wheel_hop_hz

    assert hop(0.0) < 13.0 < 17.0 < hop(0.5)  # hop kept at c = 0, torsion kept at 0.5
    a, b = 0.15, 0.32
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(25):
        x1, x2 = b - g * (b - a), a + g * (b - a)
        a, b = (a, x2) if hop(x1) < hop(x2) else (x1, b)
    c0 = 0.5 * (a + b)
    sd = 0.04
    assert hop(c0 + sd) - hop(c0) > 0.1 and hop(c0 - sd) - hop(c0) > 0.05  # Hz: not flat
    model = modal_model(theta + c0 * d, j, None)
    unc = U.propagate(
        model, np.outer(sd * d, sd * d), car, "FL", np.array([12.0]), order=6, band_hz=None
    )
    assert U.UncertaintyFlag.REDUCED_HOP_NONLINEAR in unc.flags
    assert U.UncertaintyFlag.REDUCED_HOP_UNMATCHED not in unc.flags  # smooth at 0.05 sd
    assert unc.wheel_hop.frequency_hz_std < 0.05  # what the delta method claims
    sd = 0.002
    linear = U.propagate(
        modal_model(theta, j, None),
        np.outer(sd * d, sd * d),
        car,
        "FL",
        np.array([12.0]),
        band_hz=None,
    )
    assert U.UncertaintyFlag.REDUCED_HOP_NONLINEAR not in linear.flags
    # and its standard error is the central difference of build() itself (c = +-sd)
    fd = abs(hop(sd) - hop(-sd)) / 2
    assert linear.wheel_hop.frequency_hz_std == pytest.approx(fd, rel=0.02)


@pytest.mark.timeout(1200)
def test_reduced_hop_nonlinear_silent_on_a_noise_free_fit(car):
    """The bundled reference-vehicle tests (noise-free) fitted at j = 5: one standard
    deviation moves the G_red hop by a few round-offs of the balanced reduction, which the
    old per-axis criterion took for non-linearity.  The hop is linear here (its secants over
    +/- 1 sd agree with the tangents to the round-off): no REDUCED_HOP_NONLINEAR; the
    standard error is flagged as being at the reduction's resolution instead."""
    from pathlib import Path

    from gqcar.identify import fit_step_tests
    from gqcar.io.steptest_csv import read_step_tests

    data = Path(__file__).parents[1] / "data" / "fox"
    # the free-residue fit: the case the flag was made for (a near-exact fit)
    idf = fit_step_tests(read_step_tests(data), 5, constraints=True, residues="free")
    cov = U.model_covariance(idf)
    # the plain balred's round-off (its Cholesky-type gramian factors, gqcar.lti.reduction)
    f = np.geomspace(0.5, 40.0, 30)
    unc = U.propagate(idf.model, cov, car, "FL", f, order=6, band_hz=None)
    assert U.UncertaintyFlag.REDUCED_HOP_NONLINEAR not in unc.flags
    assert U.UncertaintyFlag.REDUCED_HOP_AT_RESOLUTION in unc.flags
    # the round-off it is measured against is real and far above machine precision
    sig, om, r, D = U.modal_arrays(idf.model)
    theta0 = U.pack(sig, om, r, D)
    p = 2 * np.pi * unc.wheel_hop.frequency_hz
    delta = U.reduction_resolution(theta0, cov.axes, 5, car, 0, 6, "matchdc", "keep", None, 1j * p)
    assert 1e-12 * p < delta < 1e-4 * p


def test_conditioned_axes_give_the_schur_complement():
    """Holding parameters fixed leaves the conditional (Schur-complement) covariance."""
    rng = np.random.default_rng(3)
    L = rng.normal(size=(4, 6)) * np.array([1e3, 1.0, 1e-6, 1e-9])[:, None]  # badly scaled
    S = L @ L.T
    held, rest = [0], [1, 2, 3]
    want = S[np.ix_(rest, rest)] - np.outer(S[rest, 0], S[0, rest]) / S[0, 0]
    Lc = U.conditioned_axes(L, np.array(held))
    got = Lc @ Lc.T
    assert np.allclose(got[0], 0.0, atol=1e-12 * np.sqrt(S[0, 0]))
    scale = np.sqrt(np.outer(np.diag(want), np.diag(want)))
    np.testing.assert_allclose(got[np.ix_(rest, rest)] / scale, want / scale, atol=1e-9)


def test_half_set_rank_one_fit_has_its_covariance_and_result_its_errors(car):
    """FL and RL tests only, rank-one residues (the default): a mirrored cell of the 4x4
    model comes from the channel it mirrors, not from the cell's own recorded channel,
    so the map from the fit's covariance must find that channel.  It used to raise,
    MODEL.json got no covariance and RESULT.json no standard errors.  The mapped
    covariance gives each body pole the fit's own standard errors, and the build's
    uncertainty is available."""
    from pathlib import Path

    from gqcar.build import build
    from gqcar.identify import fit_step_tests
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.steptests import StepTests

    data = Path(__file__).resolve().parents[1] / "data" / "fox-hydraulic"
    every = read_step_tests(data)
    half = StepTests(tuple(t for t in every if t.excited in ("FL", "RL")))
    ident = fit_step_tests(half)
    assert ident.constraints["residues"] == "rank_one"
    cov = U.model_covariance(ident)
    s_sd, w_sd = cov.sigma_omega_std()
    np.testing.assert_allclose(s_sd, ident.fit.sigma_se, rtol=1e-6)
    np.testing.assert_allclose(w_sd, ident.fit.omega_se, rtol=1e-6)
    res = build(ident.model, car, covariance=cov).to_result_json()["uncertainty"]
    assert res["available"] and res["dc_gain_std"] > 0 and res["wheel_hop_hz_std"] > 0


def test_result_without_covariance_keeps_the_uncertainty_fields(truth, car):
    """No covariance: RESULT.json still has the contract's fields, |G_ii| on the grid
    (the full-order G_ii's own frequency response) and null standard errors."""
    from gqcar.build import build

    _, _, model = truth
    built = build(model, car)
    u = built.to_result_json()["uncertainty"]
    assert u["available"] is False and u["dc_gain_std"] is None
    assert u["G_abs_std"] == [None] * len(u["freq_hz"])
    f = np.asarray(u["freq_hz"])
    g = built.G_ii.frequency_response(2j * np.pi * f)[:, 0, 0]
    np.testing.assert_allclose(u["G_abs"], np.abs(g), rtol=1e-12)
    assert {"freq_hz", "G_abs", "G_abs_std", "dc_gain_std", "wheel_hop_hz_std"} <= set(u)
