"""Step-test containers and the step-force analysis (gqcar.steptests).

Forces are generated here from closed forms whose rise time, overshoot and
sag are known independently of the code under test: a second-order actuator
loop r(t) = 1 - e^{-zeta wn t} (cos wd t + zeta / sqrt(1 - zeta^2) sin wd t),
whose overshoot is exp(-pi zeta / sqrt(1 - zeta^2)) and whose 10-90 % rise
time is found by root finding on r itself, times a linear sag (1 - sag t / T).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from gqcar.errors import InputNote
from gqcar.steptests import (
    ForceProblem,
    StepTest,
    StepTests,
    analyse_force,
    fit_input_history,
    force_noise_N,
    line_start,
)

F = 1000.0
T = 1.5


def second_order(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta**2)
    r = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    return np.where(t >= 0, r, 0.0)


def actuator(rise_s, overshoot):
    """(zeta, wn) of the loop with this 10-90 % rise time and overshoot (fraction)."""
    L = math.log(overshoot)
    zeta = -L / math.sqrt(math.pi**2 + L * L)
    tp = math.pi / math.sqrt(1 - zeta**2)  # first peak at wn = 1; both crossings precede it
    r = lambda x, level: second_order(np.array([x]), zeta, 1.0)[0] - level  # noqa: E731
    rise_1 = brentq(r, 1e-12, tp, args=(0.9,), xtol=1e-14) - brentq(
        r, 1e-12, tp, args=(0.1,), xtol=1e-14
    )
    return zeta, rise_1 / rise_s


def hydraulic(fs, rise_s=0.02, overshoot=0.05, sag=0.03, noise=0.003, seed=0, delay_s=0.0):
    dt = 1 / fs
    t = dt * np.arange(int(round(T / dt)) + 1)
    zeta, wn = actuator(rise_s, overshoot)
    rng = np.random.default_rng(seed)
    f = F * second_order(t - delay_s, zeta, wn) * (1 - sag * t / T)
    return t, f + rng.normal(0.0, noise * F, t.size)


def grid(fs=1000.0):
    return np.arange(int(round(T * fs)) + 1) / fs


# --------------------------------------------------------------------------- accepted forces


@pytest.mark.parametrize("fs", [200.0, 500.0, 1000.0])
@pytest.mark.parametrize("rise_s", [0.01, 0.02, 0.03])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hydraulic_force_stats_match_the_generator(fs, rise_s, seed):
    t, f = hydraulic(fs, rise_s=rise_s, seed=seed)
    stats, problem = analyse_force(t, f)
    assert problem is None
    dt = 1 / fs
    # Rise: within one sample (the crossings are interpolated linearly between samples).
    assert abs(stats.rise_time_s - rise_s) <= dt
    # Drift: -3 % exactly in the generator; the least-squares slope of n samples with
    # noise 0.3 % has a standard error 0.3 % sqrt(12 / n) <= 0.06 % (n >= 300): 0.3 is 5 of them.
    assert stats.drift_pct == pytest.approx(-3.0, abs=0.3)
    # Nominal step: the median of the settled part, i.e. about the sag line at mid-record.
    assert stats.step_N == pytest.approx(F * (1 - 0.03 * 0.5), rel=0.005)
    assert not stats.is_ideal
    if fs >= 500:  # the overshoot lobe spans >= 10 samples; at 200 Hz only 2-4
        assert stats.overshoot_pct == pytest.approx(5.0, abs=0.5)


def test_noise_estimate_matches_the_generator():
    # MAD of second differences: relative standard error ~1/sqrt(0.37 * 2 n) = 2 % at
    # n = 1500 (Gaussian efficiency of the MAD 37 %): 10 % is five of them.
    t, f = hydraulic(1000.0, noise=0.003, seed=4)
    stats, _ = analyse_force(t, f)
    assert stats.noise_N == pytest.approx(3.0, rel=0.1)
    assert force_noise_N(f) == pytest.approx(3.0, rel=0.1)
    # A known, larger noise floor (the reader's pre-trigger noise) takes precedence.
    assert analyse_force(t, f, noise_N=5.0)[0].noise_N == 5.0


def test_ideal_step_is_ideal_with_zero_stats():
    t = grid()
    stats, problem = analyse_force(t, np.full(t.size, F))
    assert problem is None
    assert stats.is_ideal and stats.step_N == F
    got = (stats.rise_time_s, stats.overshoot_pct, stats.drift_pct, stats.delay_s)
    assert got == pytest.approx((0, 0, 0, 0), abs=1e-9)  # least-squares round-off only


def test_noisy_constant_force_is_an_ideal_step():
    t = grid()
    f = F + np.random.default_rng(3).normal(0, 0.01 * F, t.size)  # 1 % noise
    stats, _ = analyse_force(t, f)
    assert stats.is_ideal and stats.rise_time_s == 0.0
    assert stats.step_N == pytest.approx(F, abs=4 * 0.01 * F / math.sqrt(t.size))  # ~4 se


def test_downward_step():
    t, f = hydraulic(500.0, seed=5)
    stats, problem = analyse_force(t, -f)
    assert problem is None
    assert stats.step_N < 0 and stats.drift_pct == pytest.approx(-3.0, abs=0.3)
    assert stats.overshoot_pct == pytest.approx(5.0, abs=0.5)


@pytest.mark.parametrize(
    "make",
    [
        lambda t: F * (1 - np.exp(-t / 0.04)),  # pneumatic first-order rise, 88 ms
        lambda t: F * second_order(t, *actuator(0.03, 0.10)),  # 10 % overshoot
        lambda t: F * (1 - 0.2 * t / T),  # a strong linear sag
        lambda t: np.where(t >= 0.005, F, 0.0),  # 5 ms dead time (modelled by the input)
        lambda t: F * (1 + 0.02 * np.sin(2 * np.pi * 3 * t)),  # slow 2 % ripple
    ],
    ids=["first-order", "overshoot-10", "sag-20", "dead-time", "ripple"],
)
def test_genuine_step_forces_are_accepted(make):
    t = grid()
    stats, problem = analyse_force(t, make(t))
    assert problem is None, problem.describe()
    assert not stats.is_ideal


def test_first_order_rise_time():
    # 1 - e^{-t/tau}: 10-90 % in tau ln 9 exactly.
    t = grid()
    stats, _ = analyse_force(t, F * (1 - np.exp(-t / 0.04)))
    assert stats.rise_time_s == pytest.approx(0.04 * math.log(9), abs=1e-3)


def test_dead_time_is_reported_as_delay():
    t, f = hydraulic(1000.0, rise_s=0.02, seed=6, delay_s=0.005)
    stats, _ = analyse_force(t, f)
    zeta, wn = actuator(0.02, 0.05)
    t10 = brentq(lambda x: second_order(np.array([x]), zeta, wn)[0] - 0.1, 1e-9, 0.02)
    assert stats.delay_s == pytest.approx(0.005 + t10, abs=1e-3)


# --------------------------------------------------------------------------- rejected forces


def _problem(f, t=None, noise=None):
    t = grid() if t is None else t
    stats, problem = analyse_force(t, f, noise)
    assert stats is None
    return problem


def test_zero_force():
    assert _problem(np.zeros(grid().size)).problem is ForceProblem.ZERO


def test_force_that_never_rises():
    f = np.random.default_rng(0).normal(0, 1.0, grid().size)
    p = _problem(f)
    assert p.problem is ForceProblem.NEVER_RISES
    assert "never rises above its noise" in p.describe()


def test_small_step_below_ten_times_the_noise_never_rises():
    t = grid()
    f = 5.0 * (t >= 0.1) + np.random.default_rng(1).normal(0, 1.0, t.size)
    assert _problem(f).problem is ForceProblem.NEVER_RISES


@pytest.mark.parametrize("after", [-0.3 * F, -0.06 * F])
def test_force_changing_sign(after):
    t = grid()
    p = _problem(np.where(t < 1.0, F, after))
    assert p.problem is ForceProblem.SIGN_CHANGE
    assert p.index == 1000 and p.step_N == F
    assert p.describe().startswith("the force changes sign after the step: ")


def test_small_negative_noise_is_not_a_sign_change():
    # 4 % below zero for a moment is within SIGN_FRACTION (5 %): a drop-out, not a sign change.
    t = grid()
    p = _problem(np.where(t < 1.0, F, -0.04 * F))
    assert p.problem is ForceProblem.DROPS_OUT


@pytest.mark.parametrize("t_drop", [0.3, 0.6, 1.3])
def test_force_dropping_out(t_drop):
    t = grid()
    p = _problem(np.where(t < t_drop, F, 0.02 * F))
    assert p.problem is ForceProblem.DROPS_OUT
    assert p.index == int(round(t_drop * 1000))
    assert "falls to 20 N at sample" in p.describe()


def test_force_dropping_out_of_a_real_rise():
    t, f = hydraulic(500.0, seed=7)
    f[500:] = 0.1 * F
    assert _problem(f, t).problem is ForceProblem.DROPS_OUT


@pytest.mark.parametrize(
    ("t_second", "ratio"),
    [(1.0, 1.5), (0.75, 2.0), (0.75, 3.0), (0.75, 1.3), (0.75, 0.5), (0.4, 1.5)],
)
def test_second_step(t_second, ratio):
    t = grid()
    p = _problem(np.where(t < t_second, F, ratio * F))
    assert p.problem is ForceProblem.SECOND_STEP
    assert p.value_N == pytest.approx(F, rel=0.01)
    assert p.other_N == pytest.approx(ratio * F, rel=0.01)
    assert abs(p.other_index - 1000 * t_second) <= 15


def test_second_step_of_a_real_actuator():
    t, f = hydraulic(1000.0, seed=8)
    t2, f2 = hydraulic(1000.0, seed=9)
    f = f + 0.4 * np.concatenate([np.zeros(900), f2[:-900]])  # a second rise at 0.9 s
    p = _problem(f, t)
    assert p.problem is ForceProblem.SECOND_STEP
    assert abs(p.other_index - 910) <= 20


@pytest.mark.parametrize(
    "make", [lambda t: F * t / T, lambda t: F * (1 - np.exp(-t / 1.0))], ids=["ramp", "slow"]
)
def test_force_that_does_not_settle(make):
    t = grid()
    assert _problem(make(t)).problem is ForceProblem.NOT_SETTLED


# --------------------------------------------------------------------------- containers


def _test(force=250.0, corner="FL", n=200, dt=1e-3):
    t = dt * np.arange(n)
    y = 1e-3 * np.vstack([np.arange(1, 5)[:, None] * (1 - np.exp(-t / 0.02))])
    return StepTest(corner, t, y, force, "x")


def test_scalar_force_is_an_ideal_step():
    st = _test(250.0)
    assert st.force_N.shape == (200,) and np.all(st.force_N == 250.0)
    assert st.is_ideal_step and st.step_force_N == 250.0
    np.testing.assert_allclose(st.receptance_m_per_N, st.displacement_m / 250.0, rtol=1e-15)
    assert st.dt_s == pytest.approx(1e-3)


def test_force_history_and_receptance_use_the_nominal_step():
    t, f = hydraulic(1000.0, seed=10)
    y = np.ones((4, t.size)) * 1e-3
    st = StepTest("RL", t, y, f)
    assert not st.is_ideal_step
    assert st.step_force_N == st.force_stats.step_N == pytest.approx(985.0, rel=0.005)
    np.testing.assert_allclose(st.receptance_m_per_N, 1e-3 / st.step_force_N)
    np.testing.assert_array_equal(st.force_N, f)


def test_arrays_are_read_only_copies():
    t = 1e-3 * np.arange(50)
    y = np.zeros((4, 50))
    f = np.full(50, 10.0)
    st = StepTest("FL", t, y, f)
    f[0] = 0.0
    assert st.force_N[0] == 10.0
    with pytest.raises(ValueError, match="read-only"):
        st.force_N[0] = 1.0


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        (dict(corner="XX"), "excited must be one of FL, FR, RL, RR"),
        (dict(force=np.ones(7)), r"force_N must have shape \(200,\)"),
        (dict(force=0.0), "test FL: the force is zero"),
        (dict(force=np.r_[np.full(100, 5.0), np.zeros(100)]), "x: test FL: the force drops out"),
    ],
)
def test_invalid_step_test(kw, match):
    with pytest.raises(ValueError, match=match):
        _test(**kw)


def test_non_finite_values():
    t = 1e-3 * np.arange(20)
    with pytest.raises(ValueError, match="displacement_m of test FL is not finite"):
        StepTest("FL", t, np.full((4, 20), np.nan), 1.0)


def test_step_tests_sorted_with_notes():
    note = InputNote(ForceProblem.ZERO, "a.csv", "something", row=3)
    tests = StepTests((_test(corner="RL"), _test(corner="FL")), notes=[note])
    assert tests.excited == ("FL", "RL") and tests.is_half and tests.all_ideal
    assert tests.notes == (note,) and str(note) == "a.csv: row 3: something"
    assert StepTests((_test(),)).notes == ()
    with pytest.raises(ValueError, match="a test is given twice"):
        StepTests((_test(), _test()))


def test_force_stats_to_dict():
    d = _test().force_stats.to_dict()
    assert d == pytest.approx(
        {
            "step_N": 250.0,
            "rise_time_s": 0.0,
            "overshoot_pct": 0.0,
            "drift_pct": 0.0,
            "noise_N": 0.0,
            "delay_s": 0.0,
            "settled_from_s": 0.0,
            "ideal_step": True,
        },
        abs=1e-9,
    )


# --------------------------------------------------------------------------- the settled line
#
# Where the settled force's straight line replaces the samples (line_start): a window of
# W samples passes the whiteness test when sum (r / sigma)^2 <= q, the chi-square
# quantile at LINE_ALPHA / m (m windows).  A bias b constant over a window raises the
# expected sum by W b^2 / sigma^2, so a bias that passes is at most about
# sigma sqrt((q - W) / W) = 1.5-1.7 sigma (W = 10-15, m = 40-80, LINE_ALPHA = 1e-3) as an
# rms over the window; the peak of a ringing is up to sqrt(2) times its rms: 2.5 sigma
# bounds what the line may leave out.
LEFT_OUT = 2.5


def _line_test(t, f, noise_N):
    return StepTest("FL", t, np.zeros((4, t.size)), f, force_noise_N=noise_N)


def test_line_waits_for_the_actuator_ringing():
    """10 % overshoot (zeta = 0.59), 30 ms rise at 500 Hz, 0.3 % load-cell noise: the
    ringing F e^{-zeta wn t} / sqrt(1 - zeta^2) (closed form, an upper bound of the
    deviation from the settled level) is still over 3 sigma at the reader's settled
    point; the line starts only once it is below what a window can tell from noise."""
    rise, over, sigma = 0.03, 0.10, 3e-3 * F
    zeta, wn = actuator(rise, over)

    def envelope(t):
        return F * np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2)

    for seed in range(10):
        t, f = hydraulic(500.0, rise, over, sag=0.0, seed=seed)
        test = _line_test(t, f, sigma)
        k = line_start(test)
        assert envelope(test.force_stats.settled_from_s) > 3 * sigma
        assert envelope(t[k]) < LEFT_OUT * sigma, (seed, t[k])
        assert k < t.size // 2  # and the line is used: most of the record is settled
        u = fit_input_history(test)
        np.testing.assert_array_equal(u[:k], f[:k])
        true = F * second_order(t, zeta, wn)
        assert np.max(np.abs(u - true)[k:]) < LEFT_OUT * sigma


def test_line_start_false_alarms_are_rare():
    """White noise about an exact line (a critically damped-like rise, rung down by
    1e-5 of the step at the settled point, and a linear sag): the line starts at the
    reader's settled point except with probability at most LINE_ALPHA per test (less:
    the reader's sigma is the larger of the one given and its own estimate).  200
    tests: Poisson(0.2) at most, P(more than 3) = 6e-5."""
    late = 0
    for seed in range(200):
        t, f = hydraulic(200.0, 0.01, 1e-4, sag=0.03, seed=seed)
        test = _line_test(t, f, 3e-3 * F)
        k0 = int(np.searchsorted(t, test.force_stats.settled_from_s - 1e-9))
        late += line_start(test) != k0
    assert late <= 3


def test_curved_sag_is_fed_as_its_samples():
    """A quadratic sag of 10 % over the record is no line: its residual about the chord
    (up to 1.25 % of the step, 4 sigma) fails the windows at the record's end, so the
    samples are fed throughout (a line there would be a coloured input error)."""
    t, f = hydraulic(200.0, 0.02, 0.05, sag=0.0, seed=4)
    f = f * (1.0 - 0.10 * (t / T) ** 2)
    test = _line_test(t, f, 3e-3 * F)
    assert line_start(test) == t.size
    np.testing.assert_array_equal(fit_input_history(test), f)
    assert line_start(_line_test(t, f / (1.0 - 0.10 * (t / T) ** 2), 3e-3 * F)) < t.size // 2


def test_noise_free_force_is_fed_as_its_samples():
    """No noise to average: the samples are exact, the line would only add its misfit."""
    t, f = hydraulic(200.0, 0.02, 0.05, noise=0.0)
    zeta, wn = actuator(0.02, 0.05)
    exact = F * second_order(t, zeta, wn) * (1 - 0.03 * t / T)
    test = StepTest("FL", t, np.zeros((4, t.size)), exact)
    if test.force_stats.noise_N == 0.0:
        assert line_start(test) == t.size
    np.testing.assert_allclose(fit_input_history(test), exact, rtol=0, atol=1e-9 * F)


def test_rise_inside_one_sample_is_not_resolved():
    """5 ms rise (critically damped-like) at 100 Hz: 0 at t = 0, 99 % at 10 ms, no sample
    inside the rise; at 1 kHz the same force has samples at 10-90 %."""
    for fs, resolved in ((100.0, False), (1000.0, True)):
        t, f = hydraulic(fs, 0.005, 1e-4, sag=0.0, noise=0.0)
        assert StepTest("FL", t, np.zeros((4, t.size)), f).rise_resolved is resolved
    t = grid(100.0)
    assert StepTest("FL", t, np.zeros((4, t.size)), F).rise_resolved  # an ideal step


def test_rise_inside_the_first_interval_is_centred_at_a_third():
    """A rise that ends inside (0, dt): the step-instant sample fed to the fit gives the
    hold over (0, dt) the area of a step of u1 at dt / 3, ``dt (u0 + u1) / 2 = u1 (dt -
    dt / 3)`` (trapezoid rule, exact for the hold), every other sample unchanged; the
    first-order lag of the same 10-90 % rise (centroid tau = rise / ln 9 = 2.3 ms) and
    the critically damped one (2.9 ms) both lie within dt / 3 = 3.3 ms +- 1.1 ms.  A rise
    spanning samples, a delayed rise and an ideal step keep their samples."""
    t, f = hydraulic(100.0, 0.005, 1e-4, sag=0.0, noise=0.0)
    test = StepTest("FL", t, np.zeros((4, t.size)), f)
    assert test.rises_in_first_interval and not test.rise_resolved
    u = fit_input_history(test, "samples")
    dt = t[1]
    assert np.trapezoid(u[:2], t[:2]) == pytest.approx(f[1] * (dt - dt / 3), rel=1e-12)
    np.testing.assert_array_equal(u[1:], f[1:])
    np.testing.assert_array_equal(fit_input_history(test)[0], u[0])  # either mode
    lag_centroid = 0.005 / math.log(9.0)
    zeta, wn = actuator(0.005, 1e-4)
    for c in (lag_centroid, 2 * zeta / wn):  # mean delays of the two actuators
        assert abs(c - dt / 3) < 1.1e-3
    for rate, kw in ((1000.0, {}), (100.0, {"delay_s": 0.02})):
        t, f = hydraulic(rate, 0.005, 1e-4, sag=0.0, noise=0.0, **kw)
        other = StepTest("FL", t, np.zeros((4, t.size)), f)
        assert not other.rises_in_first_interval
        np.testing.assert_array_equal(fit_input_history(other, "samples"), f)
    ideal = StepTest("FL", grid(100.0), np.zeros((4, grid(100.0).size)), F)
    assert ideal.rise_resolved and not ideal.rises_in_first_interval
