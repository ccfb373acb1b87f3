"""The 2-DOF quarter car (Appendix D, Table 7) and the wheel-hop estimates (section 10.2)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import sympy as sp

from gqcar.lti.modes import modes_of, wheel_hop_mode
from gqcar.modal import ModalModel
from gqcar.params import paper_baseline
from gqcar.quarter_car import (
    QuarterCar,
    wheel_hop_eq26_damping,
    wheel_hop_eq27_hz,
    wheel_hop_from_poles,
)


@pytest.mark.parametrize(("mass", "expected"), [(33.75, 14.3), (45.0, 12.4), (56.25, 11.1)])
def test_table4_eq27(mass, expected):
    assert wheel_hop_eq27_hz(mass, 250e3, 23.6e3) == pytest.approx(expected, abs=0.05)


def test_paper_parameters_and_from_car():
    q = QuarterCar.paper()
    assert (q.sprung_mass_kg, q.unsprung_mass_kg) == (137.0, 45.0)
    assert q.suspension_stiffness_N_per_m == pytest.approx(23.6e3)
    assert q.tyre_stiffness_N_per_m == pytest.approx(250e3)
    assert q.suspension_damping_Ns_per_m == pytest.approx(620.0)
    assert q.tyre_damping_Ns_per_m == pytest.approx(50.0)
    assert QuarterCar.from_car(paper_baseline(), "FL") == q
    rl = QuarterCar.from_car(paper_baseline(), "RR", sprung_mass_kg=140.0)
    assert (rl.unsprung_mass_kg, rl.suspension_stiffness_N_per_m, rl.sprung_mass_kg) == (
        50.0,
        pytest.approx(34.9e3),
        140.0,
    )
    assert q.wheel_hop_eq27_hz() == pytest.approx(12.41, abs=0.005)
    with pytest.raises(ValueError, match="XX"):
        QuarterCar.from_car(paper_baseline(), "XX")


def _hand_tf():
    """X_s/U and X_u/U from the equations of motion, solved symbolically (Cramer)."""
    s, ms, mu, ks, kt, cs, ct = sp.symbols("s m_s m_u k_s k_t c_s c_t")
    Xs, Xu, U = sp.symbols("X_s X_u U")
    eqs = [
        sp.Eq(ms * s**2 * Xs, -ks * (Xs - Xu) - cs * s * (Xs - Xu)),
        sp.Eq(
            mu * s**2 * Xu, ks * (Xs - Xu) + cs * s * (Xs - Xu) - kt * (Xu - U) - ct * s * (Xu - U)
        ),
    ]
    sol = sp.solve(eqs, [Xs, Xu], dict=True)[0]
    q = QuarterCar.paper()
    vals = {
        ms: q.sprung_mass_kg,
        mu: q.unsprung_mass_kg,
        ks: q.suspension_stiffness_N_per_m,
        kt: q.tyre_stiffness_N_per_m,
        cs: q.suspension_damping_Ns_per_m,
        ct: q.tyre_damping_Ns_per_m,
    }
    out = []
    for X in (Xs, Xu):
        num, den = sp.fraction(sp.cancel(sp.simplify(sol[X] / U)))
        out.append(
            (
                np.array(sp.Poly(num.subs(vals), s).all_coeffs(), dtype=float),
                np.array(sp.Poly(den.subs(vals), s).all_coeffs(), dtype=float),
            )
        )
    return out


def test_frequency_response_equals_hand_transfer_function():
    sys = QuarterCar.paper().state_space()
    (ns, ds), (nu, du) = _hand_tf()
    s = 2j * np.pi * np.array([0.0, 0.3, 1.0, 2.0, 5.0, 12.4, 30.0, 100.0])
    G = sys.frequency_response(s)
    np.testing.assert_allclose(G[:, 0, 0], np.polyval(ns, s) / np.polyval(ds, s), rtol=1e-10)
    np.testing.assert_allclose(G[:, 1, 0], np.polyval(nu, s) / np.polyval(du, s), rtol=1e-10)
    # the class's own polynomial form agrees too
    num_s, num_u, den = QuarterCar.paper().transfer_functions()
    np.testing.assert_allclose(G[:, 0, 0], np.polyval(num_s, s) / np.polyval(den, s), rtol=1e-10)
    np.testing.assert_allclose(G[:, 1, 0], np.polyval(num_u, s) / np.polyval(den, s), rtol=1e-10)


def test_dc_gain_and_step():
    q = QuarterCar.paper()
    sys = q.state_space()
    np.testing.assert_allclose(sys.dcgain(), [[1.0], [1.0]], rtol=1e-12)
    np.testing.assert_array_equal(sys.D, 0.0)
    t = np.linspace(0.0, 6.0, 3001)
    y = sys.step_response(t)
    assert y[-1, 0] == pytest.approx(1.0, abs=1e-4)
    assert y[-1, 1] == pytest.approx(1.0, abs=1e-4)
    num_s, _, den = q.transfer_functions()
    _, ys = scipy.signal.step((num_s, den), T=t)
    np.testing.assert_allclose(y[:, 0], ys, rtol=0, atol=1e-9)


def mck(q: QuarterCar) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``M x'' + C x' + K x = b_k u + b_c u'``, ``x = [x_s, x_u]``: the equations of motion."""
    M = np.diag([q.sprung_mass_kg, q.unsprung_mass_kg])
    ks, kt = q.suspension_stiffness_N_per_m, q.tyre_stiffness_N_per_m
    cs, ct = q.suspension_damping_Ns_per_m, q.tyre_damping_Ns_per_m
    K = np.array([[ks, -ks], [-ks, ks + kt]])
    C = np.array([[cs, -cs], [-cs, cs + ct]])
    return M, C, K, np.array([0.0, kt]), np.array([0.0, ct])


def exact_modes(q: QuarterCar) -> tuple[complex, complex]:
    """(body, hop) poles (upper half plane) from the quadratic eigenvalue problem of :func:`mck`.

    The hop is the mode whose eigenvector moves the wheel more than the body; independent of
    the class's state space and polynomials.
    """
    M, C, K, _, _ = mck(q)
    Z, eye = np.zeros((2, 2)), np.eye(2)
    lam, V = scipy.linalg.eig(np.block([[Z, eye], [-K, -C]]), np.block([[eye, Z], [Z, M]]))
    upper = np.flatnonzero(lam.imag > 0)
    assert upper.size == 2, "both modes of the test cars are underdamped"
    ratio = np.abs(V[1, upper]) / np.abs(V[0, upper])  # |x_u| / |x_s|
    body, hop = upper[np.argsort(ratio)]
    return complex(lam[body]), complex(lam[hop])


def exact_body_response(q: QuarterCar, s: np.ndarray) -> np.ndarray:
    """X_s / U at the points ``s`` by a linear solve of :func:`mck` per point."""
    M, C, K, bk, bc = mck(q)
    return np.array([np.linalg.solve(K + sk * C + sk**2 * M, bk + sk * bc)[0] for sk in s])


def test_modes_and_wheel_hop_of_quarter_car():
    q = QuarterCar.paper()
    body, hop_pole = exact_modes(q)
    modes = modes_of(q.state_space())
    assert len(modes) == 2 and modes[0].frequency_hz < modes[1].frequency_hz
    # both modes equal the eigenvalues of the second-order system (round-off of eig)
    assert modes[0].frequency_hz == pytest.approx(abs(body) / (2 * np.pi), rel=1e-10)
    assert modes[0].damping_ratio == pytest.approx(-body.real / abs(body), rel=1e-10)
    hop = wheel_hop_mode(q.state_space())
    assert hop.pole == pytest.approx(hop_pole, rel=1e-10)
    assert hop.frequency_hz == pytest.approx(abs(hop_pole) / (2 * np.pi), rel=1e-10)
    assert hop.damping_ratio == pytest.approx(-hop_pole.real / abs(hop_pole), rel=1e-10)
    assert wheel_hop_from_poles(q.state_space()) == pytest.approx(hop.frequency_hz, rel=1e-12)
    # "slightly lower" than eq. (27), section 10.2: 12.37 against 12.41 Hz
    assert q.wheel_hop_eq27_hz() - 0.1 < hop.frequency_hz < q.wheel_hop_eq27_hz()
    # eq. (26) holds the body still, an approximation: the exact damping ratio is 0.1006,
    # eq. (26) gives 0.0955 (5 %); 10 % bounds the sprung mass's influence at this mass ratio
    zeta26 = wheel_hop_eq26_damping(45.0, 250e3, 23.6e3, 50.0, 620.0)
    assert zeta26 == pytest.approx(670.0 / (2 * np.sqrt(273.6e3 * 45.0)), rel=1e-12)
    assert hop.damping_ratio == pytest.approx(zeta26, rel=0.1)


@pytest.mark.parametrize("mass_kg", [33.75, 45.0, 56.25])
def test_wheel_hop_exact_against_unsprung_mass(mass_kg):
    """Table 4's masses: the hop pole of the class equals the exact eigenvalue."""
    q = QuarterCar.paper()
    q = QuarterCar(
        q.sprung_mass_kg,
        mass_kg,
        q.suspension_stiffness_N_per_m,
        q.tyre_stiffness_N_per_m,
        q.suspension_damping_Ns_per_m,
        q.tyre_damping_Ns_per_m,
    )
    _, hop_pole = exact_modes(q)
    assert wheel_hop_from_poles(q.state_space()) == pytest.approx(
        abs(hop_pole) / (2 * np.pi), rel=1e-10
    )


def test_wheel_hop_of_paper_g_red():
    """Appendix C's G_red: Table 4 reports 11.8 Hz for the baseline."""
    den = [1, 2.9e1, 6.2e3, 7.6e4, 2.8e6, 1.3e7, 2.5e8]
    f = wheel_hop_from_poles(np.roots(den))
    assert f == pytest.approx(11.8, abs=0.05)
    assert [round(m.frequency_hz, 1) for m in modes_of(np.roots(den))] == [1.9, 2.9, 11.8]


def test_wheel_hop_none_in_band():
    with pytest.raises(ValueError, match="no pole pair"):
        wheel_hop_from_poles(np.array([-1 + 10j, -1 - 10j, -3.0]))


def decoupled_body_model(car, sprung_mass_kg: float = 137.0) -> ModalModel:
    """Four separate masses on the test suspension: the rig's receptance in closed form.

    Corner e is ``1 / (m s^2 + c_e s + k_e)`` with the test suspension ``(k_e, c_e)``; its
    poles are ``-sigma +- i omega`` with ``sigma = c/2m``, ``omega = sqrt(k/m - sigma^2)`` and
    the residue at ``-sigma + i omega`` is ``1 / (2 i m omega)``.  Through the chain (the
    test suspension swapped for the new one, wheel and tyre added) corner i's G_ii is then
    exactly the classic quarter car of that corner with sprung mass ``m``: the analytic
    case for the study's and the wheel-hop table's numbers.
    """
    k = car.test.stiffness_N_per_m.per_corner()
    c = car.test.damping_Ns_per_m.per_corner()
    m = float(sprung_mass_kg)
    sigma = c / (2.0 * m)
    omega = np.sqrt(k / m - sigma**2)
    res = np.zeros((4, 4, 4), complex)
    res[np.arange(4), np.arange(4), np.arange(4)] = 1.0 / (2j * m * omega)
    return ModalModel(sigma, omega, res)


def test_decoupled_body_model_is_the_rig_receptance():
    car = paper_baseline()
    model = decoupled_body_model(car)
    s = 2j * np.pi * np.array([0.0, 0.7, 3.0, 20.0])
    H = model.receptance(s)
    k = car.test.stiffness_N_per_m.per_corner()
    c = car.test.damping_Ns_per_m.per_corner()
    for e in range(4):
        np.testing.assert_allclose(H[:, e, e], 1.0 / (137.0 * s**2 + c[e] * s + k[e]), rtol=1e-12)
    off = H.copy()
    off[:, np.arange(4), np.arange(4)] = 0.0
    assert np.max(np.abs(off)) == 0.0
