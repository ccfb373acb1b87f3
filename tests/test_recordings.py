"""The fit on rig-like recordings of the reference vehicle (non-ideal forces, noise).

Recordings: :data:`gqcar.validation.RECORDINGS` -- the reference vehicle sampled
exactly under an actuator force (rise 5-30 ms, overshoot 0-10 %, sag 0-5 %),
force noise 0.3 % of the step on the recorded force column, displacement noise
0.01 mm rms (0.03-0.05 % of the peak), 100-500 Hz -- and the bundled ``data/fox-hydraulic`` read
through the CSV reader.  The expected values are the reference vehicle's own
modes and exact G_11 (:mod:`gqcar.validation`), never the fit's output.

Targets: the defaults recover the three body modes within 1 % and the full-order
G_11 of the Table 2/3 car within 3 % of max|G| over 0.1-25 Hz; the FL+RL path
within 3 %; on ideal-step data the default is no worse than the previous default
(x(0) = x'(0) = 0).  The order-6 *reduction* of G_11 misses 3 % over the whole
band by construction (it drops the 18.4 Hz frame torsion, see test_validation),
so order 6 is held to 3 % up to 15 Hz.

Fits are session-scoped and use the defaults throughout (``max_pairs`` included).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gqcar.identify import fit_step_tests
from gqcar.io.steptest_csv import read_step_tests
from gqcar.params import paper_baseline
from gqcar.reference import ActuatorForce, fox_like
from gqcar.steptests import StepTests
from gqcar.validation import RECORDINGS, body_mode_errors, g_ii_error

DATA = Path(__file__).resolve().parents[1] / "data"
BODY_TOL = 0.01
G_TOL = 0.03


@pytest.fixture(scope="session")
def ref():
    return fox_like()


@pytest.fixture(scope="session")
def car():
    return paper_baseline()


# the 200 Hz recording of RECORDINGS is the bundled data/fox-hydraulic setting, tested below
# through the CSV reader; the two others span the rates (100 and 500 Hz) and rise times
TESTED = (0, 2)


@pytest.fixture(scope="session", params=TESTED, ids=[RECORDINGS[i].name for i in TESTED])
def recording_fit(request, ref):
    rec = RECORDINGS[request.param]
    tests = rec.tests(ref)
    return rec, tests, fit_step_tests(tests)


@pytest.fixture(scope="session")
def hydraulic():
    return read_step_tests(DATA / "fox-hydraulic")


@pytest.fixture(scope="session")
def hydraulic_fit(hydraulic):
    return fit_step_tests(hydraulic)


# --------------------------------------------------------------------------- simulation


def test_actuator_force_is_what_was_asked_for():
    """Rise time (10-90 %), overshoot and sag of the analytic force, on a fine grid."""
    a = ActuatorForce(rise_time_s=0.02, overshoot=0.05, sag=0.0)
    t = np.linspace(0.0, 0.3, 300_001)
    u = a.unit_force(t, duration_s=2.0)
    t10, t90 = t[np.argmax(u >= 0.1)], t[np.argmax(u >= 0.9)]
    assert t90 - t10 == pytest.approx(0.02, abs=2e-6)  # grid step 1e-6 s
    assert u.max() == pytest.approx(1.05, abs=1e-6)
    sag = ActuatorForce(rise_time_s=0.005, sag=0.03).unit_force(np.array([1.0, 2.0]), 2.0)
    np.testing.assert_allclose(sag, [1 - 0.015, 1 - 0.03], atol=1e-12)  # critically damped: settled
    with pytest.raises(ValueError, match="overshoot needs a rise time"):
        ActuatorForce(overshoot=0.05)


def test_actuator_step_tests_are_exact(ref):
    """The augmented-state samples (one ``expm`` of vehicle + actuator states) against an
    independent closed form: the vehicle's modal coordinates driven by the analytic force.

    With ``A = V diag(lam) V^-1`` and the force written as exponentials,
    ``f / F0 = 1 - Re(kappa e^{mu t}) - sag t / T`` (``mu = w_a (-zeta + i sqrt(1 - zeta^2))``,
    ``kappa = 1 - i zeta / sqrt(1 - zeta^2)``), each modal coordinate is a sum of
    ``int_0^t e^{lam (t - s)} g(s) ds`` of a constant, a ramp and ``e^{mu s}``, known in
    closed form.  The eigenvector matrix of the reference vehicle is well conditioned
    (~1.6), so both sides are exact to rounding (~1e-13 of the peak); 1e-11 bounds that
    with margin while a wrong augmentation (rise, sag or coupling) errs by 1e-3 or more.
    """
    a = ActuatorForce(rise_time_s=0.01, overshoot=0.08, sag=0.04)
    tests = ref.step_tests(dt_s=0.005, duration_s=0.5, force_N=800.0, corners=("RL",), actuator=a)
    t = tests["RL"].time_s
    np.testing.assert_allclose(tests["RL"].force_N, 800.0 * a.unit_force(t, t[-1]), atol=1e-9)
    ss = ref.body_state_space()
    lam, V = np.linalg.eig(ss.A)
    beta = np.linalg.solve(V, ss.B[:, 2] * 800.0 + 0j)  # modal input of a force at RL
    zeta, w = a.damping_ratio, a.natural_frequency_rad_s
    wd = np.sqrt(1.0 - zeta**2)
    mu, kappa = w * (-zeta + 1j * wd), 1.0 - 1j * zeta / wd
    L, tt = lam[:, None], t[None, :]
    E = np.exp(L * tt)

    def conv_exp(m):  # int_0^t e^{lam (t - s)} e^{m s} ds
        return (np.exp(m * tt) - E) / (m - L)

    q = beta[:, None] * (
        (E - 1.0) / L  # constant
        - a.sag * (E - 1.0 - L * tt) / (L**2 * t[-1])  # ramp t / T
        - 0.5 * (kappa * conv_exp(mu) + np.conj(kappa) * conv_exp(np.conj(mu)))
    )
    y = (ss.C @ (V @ q)).real
    x = tests["RL"].displacement_m
    assert np.max(np.abs(x - y)) < 1e-11 * np.max(np.abs(y))


def test_ideal_actuator_gives_the_old_step_tests(ref):
    a = ref.step_tests(dt_s=0.02, duration_s=1.5)
    b = ref.step_tests(dt_s=0.02, duration_s=1.5, actuator=ActuatorForce())
    for c in ("FL", "RR"):
        np.testing.assert_array_equal(a[c].displacement_m, b[c].displacement_m)
        assert a[c].is_ideal_step and np.all(a[c].force_N == 1000.0)


def test_bundled_hydraulic_recording(hydraulic):
    """data/fox-hydraulic is the documented recording: 200 Hz, rise 20 ms, 5 %, sag 3 %."""
    for t in hydraulic:
        fs = t.force_stats
        assert t.dt_s == pytest.approx(0.005) and not t.is_ideal_step
        assert fs.rise_time_s == pytest.approx(0.020, abs=0.003)  # sampled at 5 ms, noisy
        assert fs.overshoot_pct == pytest.approx(5.0, abs=1.5)
        assert fs.drift_pct == pytest.approx(-3.0, abs=1.0)


def test_settled_force_line_removes_load_cell_noise(ref):
    """The default input's settled part is the line through the samples: against the
    exact (noise-free) force its error is the line's, ~ sigma sqrt(2 / n), not the
    load cell's sigma (the linear sag is exactly a line; the ringing is gone by then)."""
    import dataclasses

    from gqcar.steptests import fit_input_history, line_start

    rec = RECORDINGS[0]  # 100 Hz: the fewest settled samples of the three
    noisy = rec.tests(ref)["FL"]
    clean = dataclasses.replace(rec, force_noise=0.0, displacement_noise_m=0.0).tests(ref)["FL"]
    k = noisy.time_s - noisy.time_s[0] >= noisy.force_stats.settled_from_s - 1e-9
    sigma = rec.force_noise * rec.force_N
    n = int(np.sum(k))

    def rms(kind):
        return float(np.sqrt(np.mean((fit_input_history(noisy, kind) - clean.force_N)[k] ** 2)))

    assert rms("samples") == pytest.approx(sigma, rel=4 / np.sqrt(2 * n))  # 4 SE of a std
    assert rms("trend") < 2 * sigma * np.sqrt(2 / n)
    # a critically damped actuator has no ringing left there: the whiteness test accepts
    # the line from the reader's settled point on
    assert line_start(noisy) == int(np.argmax(k))
    fed = fit_input_history(noisy, "trend")
    np.testing.assert_array_equal(fed[~k][1:], noisy.force_N[~k][1:])
    assert noisy.rises_in_first_interval  # fed[0]: test_steptests
    assert fed[0] == pytest.approx(noisy.force_N[1] / 3, rel=1e-15)


# --------------------------------------------------------------------------- the fit


@pytest.mark.validation
def test_defaults_recover_body_modes_and_g11(recording_fit, ref, car):
    rec, tests, ident = recording_fit
    e = np.abs(body_mode_errors(ident.fit.poles, ref))
    assert ident.constraints["input"] == "measured"
    assert set(ident.input_models.values()) == {"measured"}
    assert np.all(e < BODY_TOL), (rec.name, ident.fit.n_pairs, e)
    g = g_ii_error(ident.model, ref, car)
    unresolved = [t.excited for t in tests if not t.rise_resolved]
    assert ident.model.info["rise_unresolved"] == unresolved
    assert ident.model.info["rise_in_first_interval"] == unresolved  # all start at t = 0
    assert any("between two samples" in n for n in ident.notes) == bool(unresolved)
    assert g < G_TOL, (rec.name, g)


@pytest.mark.validation
def test_100hz_rise_inside_the_first_interval(ref, car):
    """The 100 Hz / 5 ms recording: the rise ends inside the first sample, so the samples
    (0 at t = 0, 99 % at T = 10 ms) do not say *when* in (0, T) the force rose.  The plain
    first-order hold assumes the linear ramp over the whole interval (the area of a step
    at T / 2 = 5 ms); the actuator's force has the area of a step at 2.9 ms (closed form
    below).  A delay d of the input rotates every residue by e^{-p d}, which the residues
    absorb (the poles stay right, the cost does not tell), so G_11 errs by about omega d
    near the body modes: 13.9 rad/s x 2.1 ms = 2.9 %, over the 3 % bound.  With the first
    sample set so that the hold's area over (0, T) is the true one
    (``u0 = 2 area / T - u1``) the fit is within 0.5 %; the default, which centres such a
    rise at T / 3 (3.3 ms, 0.4 ms late), within 13.85 x 0.4 ms + 0.5 % = 1.1 %.
    Noise-free force and displacement, j = 4 fixed."""
    import dataclasses

    from scipy.integrate import quad

    import gqcar.steptests as steptests

    rec = dataclasses.replace(RECORDINGS[0], force_noise=0.0, displacement_noise_m=0.0)
    dt = 1.0 / rec.rate_hz
    act = ActuatorForce(rec.rise_time_s, rec.overshoot, rec.sag)
    unit = lambda s: float(act.unit_force(np.array([s]), rec.duration_s)[0])  # noqa: E731
    area = quad(unit, 0.0, dt, epsabs=1e-14)[0]
    delay = dt - area / unit(dt)
    assert delay == pytest.approx(2.9e-3, abs=0.05e-3)
    clean = rec.tests(ref)
    assert all(t.rises_in_first_interval for t in clean)
    g_default = g_ii_error(fit_step_tests(clean, 4).model, ref, car)
    default = steptests.FIRST_INTERVAL_RISE_FRACTION
    try:
        steptests.FIRST_INTERVAL_RISE_FRACTION = 0.5  # the plain hold
        g_hold = g_ii_error(fit_step_tests(clean, 4).model, ref, car)
    finally:
        steptests.FIRST_INTERVAL_RISE_FRACTION = default
    moved = []
    for t in clean:
        f = np.array(t.force_N)
        f[0] = (2.0 * area / dt - unit(dt)) * rec.force_N
        moved.append(dataclasses.replace(t, force_N=f))
    steptests.FIRST_INTERVAL_RISE_FRACTION = 0.5  # keep the area-true sample as it is
    try:
        g_area = g_ii_error(fit_step_tests(StepTests(tuple(moved)), 4).model, ref, car)
    finally:
        steptests.FIRST_INTERVAL_RISE_FRACTION = default
    omega_heave = 13.85
    assert g_hold == pytest.approx(omega_heave * (dt / 2 - delay), rel=0.25)
    assert g_hold > G_TOL > 0.005 > g_area
    assert g_default < omega_heave * abs(dt * default - delay) + 0.005


@pytest.mark.validation
@pytest.mark.parametrize("rise_ms", [3, 7])
@pytest.mark.parametrize("overshoot", [0.0, 0.10])
def test_100hz_actuators_rising_inside_the_first_interval(ref, car, rise_ms, overshoot):
    """Rises of 3-7 ms with 0-10 % overshoot at 100 Hz all end their 10-90 % rise inside
    the first interval; the defaults still recover the body modes within 1 % and G_11
    within 3 % (the plain hold misses G_11 by 5.0 % at 3 ms; data/README.md)."""
    import dataclasses

    rec = dataclasses.replace(RECORDINGS[0], rise_time_s=1e-3 * rise_ms, overshoot=overshoot)
    tests = rec.tests(ref)
    assert all(t.rises_in_first_interval for t in tests)
    ident = fit_step_tests(tests)
    assert np.all(np.abs(body_mode_errors(ident.fit.poles, ref)) < BODY_TOL)
    assert g_ii_error(ident.model, ref, car) < G_TOL


@pytest.mark.validation
def test_bundled_hydraulic_fit_and_model_json(hydraulic_fit, ref, car):
    e = np.abs(body_mode_errors(hydraulic_fit.fit.poles, ref))
    assert np.all(e < BODY_TOL), e
    assert g_ii_error(hydraulic_fit.model, ref, car) < G_TOL
    d = hydraulic_fit.to_model_json()
    assert d["input_model"]["option"] == "measured"
    assert d["input_model"]["per_test"] == {c: "measured" for c in ("FL", "FR", "RL", "RR")}
    f = d["tests"]["RL"]["force"]
    assert f["rise_time_s"] == pytest.approx(0.02, abs=0.003)
    assert f["overshoot_pct"] == pytest.approx(5.0, abs=1.5)
    assert f["drift_pct"] == pytest.approx(-3.0, abs=1.0)
    text = hydraulic_fit.report()
    assert "measured force history" in text and "rise 10-90 %" in text


@pytest.mark.validation
def test_order6_reduction_below_the_frame_mode(hydraulic_fit, ref, car):
    from gqcar.build import build

    built = build(hydraulic_fit.model, car, order=6, wheel="FL")
    f = np.geomspace(0.1, 15.0, 600)
    s = 2j * np.pi * f
    exact = ref.ground_to_body(s, car)[:, 0, 0]
    red = built.reduced.frequency_response(s)[:, 0, 0]
    assert np.max(np.abs(red - exact)) / np.max(np.abs(exact)) <= G_TOL


@pytest.mark.validation
def test_half_path_within_three_percent(hydraulic, ref, car):
    half = StepTests((hydraulic["FL"], hydraulic["RL"]))
    ident = fit_step_tests(half)
    e = np.abs(body_mode_errors(ident.fit.poles, ref))
    assert np.all(e < G_TOL), e
    assert g_ii_error(ident.model, ref, car) < G_TOL


@pytest.mark.validation
def test_step_input_on_hydraulic_data_is_biased(hydraulic, hydraulic_fit, ref):
    """The reason for the measured input: the ideal-step model on the same data is off
    (measured: 1.5 % against 0.027 % for the worst body mode, both with rank-one
    residues; 5.6-21 % against 0.7-1.4 % with free residues); asserted at 1 % and 20x."""
    step = fit_step_tests(hydraulic, hydraulic_fit.fit.n_pairs, input="step")
    assert step.constraints["input"] == "step"
    e_step = np.abs(body_mode_errors(step.fit.poles, ref)).max()
    e_meas = np.abs(body_mode_errors(hydraulic_fit.fit.poles, ref)).max()
    assert e_step > 20 * e_meas and e_step > 0.01, (e_step, e_meas)


@pytest.mark.validation
def test_ideal_step_same_or_better_than_before(ref, car):
    tests = ref.step_tests(dt_s=0.02, duration_s=1.5)
    new = fit_step_tests(tests)
    old = fit_step_tests(tests, zero_initial_displacement=True, zero_initial_velocity=True)
    assert set(new.input_models.values()) == {"step"}  # an ideal step is fitted as one
    e_new = np.abs(body_mode_errors(new.fit.poles, ref))
    e_old = np.abs(body_mode_errors(old.fit.poles, ref))
    assert np.all(e_new < BODY_TOL)
    assert e_new.max() <= e_old.max() * 1.05
    assert g_ii_error(new.model, ref, car) <= max(1.05 * g_ii_error(old.model, ref, car), 0.01)
