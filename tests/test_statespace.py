"""StateSpace: exact step responses, transfer functions, sub-systems, Bode data."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from gqcar.lti.statespace import StateSpace


def _random_stable(n: int, seed: int, d: float = 0.0) -> StateSpace:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - (np.sqrt(n) + 2.0) * np.eye(n)
    assert np.all(np.linalg.eigvals(A).real < 0)
    return StateSpace(A, rng.normal(size=(n, 1)), rng.normal(size=(1, n)), [[d]])


def test_step_first_order_analytic():
    a = 3.7
    sys = StateSpace([[-a]], [[1.0]], [[a]], [[0.0]])  # a / (s + a)
    t = np.linspace(0.0, 4.0, 2001)
    y = sys.step_response(t)
    assert y.shape == (t.size, 1)
    np.testing.assert_allclose(y[:, 0], 1.0 - np.exp(-a * t), rtol=0, atol=1e-10)


@pytest.mark.parametrize("zeta", [0.05, 0.4, 0.9])
def test_step_second_order_analytic(zeta):
    wn = 2 * np.pi * 1.8
    sys = StateSpace(
        [[0.0, 1.0], [-(wn**2), -2 * zeta * wn]], [[0.0], [wn**2]], [[1.0, 0.0]], [[0.0]]
    )
    t = np.linspace(0.0, 5.0, 5001)
    wd = wn * np.sqrt(1 - zeta**2)
    exact = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    np.testing.assert_allclose(sys.step_response(t)[:, 0], exact, rtol=0, atol=1e-10)


def test_step_feedthrough_offset_and_nonuniform_times():
    sys = _random_stable(5, 0, d=0.3)
    t = np.linspace(0.0, 20.0, 401)
    y = sys.step_response(t)
    assert y[0, 0] == pytest.approx(0.3, abs=1e-15)  # y(0) = D
    assert y[-1, 0] == pytest.approx(sys.dcgain()[0, 0], abs=1e-6)
    # a non-uniform subset and a late start give the same samples
    idx = np.unique(np.r_[0, np.sort(np.random.default_rng(1).choice(401, 60, replace=False)), 400])
    np.testing.assert_allclose(sys.step_response(t[idx]), y[idx], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sys.step_response(t[100:]), y[100:], rtol=0, atol=1e-12)


def test_step_matches_scipy_lsim():
    sys = _random_stable(6, 2)
    t = np.linspace(0.0, 3.0, 601)
    _, ys = scipy.signal.step((sys.A, sys.B, sys.C, sys.D), T=t)
    np.testing.assert_allclose(sys.step_response(t)[:, 0], ys, rtol=0, atol=1e-10)


def test_step_mimo_input_selection():
    sys = StateSpace(np.diag([-1.0, -2.0]), np.eye(2), np.eye(2), np.zeros((2, 2)))
    t = np.linspace(0, 1, 11)
    y = sys.step_response(t, input=1)
    np.testing.assert_allclose(y[:, 0], 0.0, atol=0)
    np.testing.assert_allclose(y[:, 1], (1 - np.exp(-2 * t)) / 2, atol=1e-12)


@pytest.mark.parametrize("d", [0.0, 0.3])
def test_to_tf_against_ss2tf(d):
    sys = _random_stable(5, 3, d=d)
    num, den = sys.to_tf()
    num_ref, den_ref = scipy.signal.ss2tf(sys.A, sys.B, sys.C, sys.D)
    np.testing.assert_allclose(den, den_ref, rtol=1e-11)
    np.testing.assert_allclose(num, num_ref[0], rtol=1e-9, atol=1e-11 * np.max(np.abs(num_ref)))
    assert num.size == den.size == 6


def test_to_tf_known_zero_and_round_trip():
    num, den = [2.0, 4.0], np.polymul([1.0, 1.0], [1.0, 3.0])  # 2 (s+2) / ((s+1)(s+3))
    sys = StateSpace.from_tf(num, den)
    np.testing.assert_allclose(np.sort(sys.zeros().real), [-2.0], rtol=1e-12)
    n2, d2 = sys.to_tf()
    np.testing.assert_allclose(n2, [0.0, 2.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(d2, [1.0, 4.0, 3.0], rtol=1e-12)
    s = 1j * np.array([0.1, 1.0, 7.0])
    np.testing.assert_allclose(
        sys.frequency_response(s)[:, 0, 0], np.polyval(num, s) / np.polyval(den, s), rtol=1e-13
    )


def test_subsystem_and_bode():
    A = np.diag([-1.0, -2.0, -5.0])
    sys = StateSpace(A, np.ones((3, 2)), np.eye(3)[:2], np.zeros((2, 2)))
    sub = sys.subsystem(1, 0)  # 1 / (s + 2)
    assert sub.is_siso and sub.n_states == 3
    f = np.logspace(-2, 2, 50)
    mag, ph = sub.bode(f)
    w = 2 * np.pi * f
    np.testing.assert_allclose(mag, 1 / np.abs(1j * w + 2), rtol=1e-13)
    np.testing.assert_allclose(ph, -np.degrees(np.arctan(w / 2)), atol=1e-10)
    with pytest.raises(IndexError, match=r"subsystem\(2, 0\) of a system with 2 outputs"):
        sys.subsystem(2, 0)
    # phase is unwrapped past -180 deg: 1/(s+1)^3 -> -3 atan(w)
    cube = StateSpace.from_tf([1.0], [1.0, 3.0, 3.0, 1.0])
    _, ph3 = cube.bode(f)
    np.testing.assert_allclose(ph3, -3 * np.degrees(np.arctan(w)), atol=1e-8)
    assert ph3[-1] < -180
    magm, phm = sys.bode(f)
    assert magm.shape == phm.shape == (f.size, 2, 2)
