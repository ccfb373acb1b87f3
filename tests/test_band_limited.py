"""gqcar.lti.band_limited: frequency-limited gramians and balanced reduction over a band.

Independent expected values: the gramian integral by adaptive quadrature; the
closed form of S(w) for a scalar system; an exactly known system (four modes,
a lightly damped 40 Hz one outside the 0.5-20 Hz band) on which plain balanced
truncation keeps the out-of-band resonance and the band-limited one the 12 Hz
"wheel hop".
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from gqcar.lti import band_limited as BL
from gqcar.lti.reduction import balred
from gqcar.lti.statespace import StateSpace


def modes(spec) -> StateSpace:
    """Sum of second-order modes ``g w^2 / (s^2 + 2 z w s + w^2)``: (f_hz, zeta, gain)."""
    A, B, C = [], [], []
    for f, z, g in spec:
        w = 2 * math.pi * f
        A.append(np.array([[0.0, 1.0], [-w * w, -2 * z * w]]))
        B.append(np.array([[0.0], [g * w * w]]))
        C.append(np.array([[1.0, 0.0]]))
    return StateSpace(scipy.linalg.block_diag(*A), np.vstack(B), np.hstack(C), np.zeros((1, 1)))


SYS = modes([(2.0, 0.2, 0.5), (12.0, 0.1, 0.3), (40.0, 0.005, 0.05), (3.5, 0.3, 0.2)])


def test_gramians_equal_quadrature():
    P, Q = BL.band_gramians(SYS, (0.5, 20.0))
    A, B, C = SYS.A, SYS.B, SYS.C
    n = A.shape[0]

    def ctrl(nu):
        X = np.linalg.solve(1j * nu * np.eye(n) - A, B)
        return np.real(X @ X.conj().T) / (2 * math.pi)

    def obs(nu):
        Y = np.linalg.solve((1j * nu * np.eye(n) - A).conj().T, C.T)
        return np.real(Y @ Y.conj().T) / (2 * math.pi)

    w1, w2 = 2 * math.pi * 0.5, 2 * math.pi * 20.0
    pts = [2 * math.pi * f for f in (2.0, 3.5, 12.0)]
    # the integrand at -nu is the conjugate: both half-bands give the same real part
    Pq = 2 * scipy.integrate.quad_vec(ctrl, w1, w2, epsabs=0, epsrel=1e-12, points=pts)[0]
    Qq = 2 * scipy.integrate.quad_vec(obs, w1, w2, epsabs=0, epsrel=1e-12, points=pts)[0]
    assert np.max(np.abs(P - Pq)) <= 1e-9 * np.max(np.abs(Pq))
    assert np.max(np.abs(Q - Qq)) <= 1e-9 * np.max(np.abs(Qq))
    assert np.min(np.linalg.eigvalsh(P)) > -1e-12 * np.max(np.abs(P))


def test_scalar_s_matrix_closed_form():
    """A = -a: P(w) = (b^2 / (pi a)) atan(w / a), so Re S(w) = atan(w / a) / pi."""
    a, w = 3.0, 7.0
    S = BL._s_matrix(np.array([[-a]]), w)
    assert S[0, 0] == pytest.approx(math.atan(w / a) / math.pi, rel=1e-13)


def test_band_reduction_keeps_the_in_band_mode_plain_does_not():
    band = (0.5, 20.0)
    fl = BL.band_reduce(SYS, 4, band, method="truncate")
    plain = balred(SYS, 4, method="truncate").reduced
    e_plain = BL.band_errors(SYS, plain, band)[1]
    # plain truncation keeps the 40 Hz resonance (largest Hankel values) and loses 12 Hz
    assert abs(BL._nearest_pair_hz(plain, 12.0) - 40.0) < 1.0
    assert abs(BL._nearest_pair_hz(fl.reduced, 12.0) / 12.0 - 1) < 0.01
    assert fl.stable
    assert fl.band_error_relative < 0.2 * e_plain
    # MatchDC: DC gain exact (the sum of the modal gains, 1.05)
    dc = BL.band_reduce(SYS, 6, band, method="matchdc")
    assert dc.dc_gain_full == pytest.approx(1.05, rel=1e-12)
    assert dc.dc_gain_reduced == pytest.approx(1.05, rel=1e-9)
    # full order reproduces G
    full = BL.band_reduce(SYS, 8, band, method="matchdc")
    assert full.band_error_relative < 1e-9


def test_recommended_order_keeps_the_hop():
    rec = BL.recommend_order(SYS, 12.0, (0.5, 20.0), max_order=8, band_tolerance=0.12)
    assert rec.order == 4  # three in-band modes need 6 states for 5 %; 12 % allows 4
    assert abs(rec.kept_hop_hz / 12.0 - 1) <= BL.HOP_TOLERANCE
    strict = BL.recommend_order(SYS, 12.0, (0.5, 20.0), max_order=8, band_tolerance=0.02)
    assert strict.order is not None and strict.order > 4
    assert strict.result.band_error_relative <= 0.02


def test_bad_input():
    with pytest.raises(ValueError, match="order must be in"):
        BL.band_reduce(SYS, 0)
    with pytest.raises(ValueError, match="band must satisfy"):
        BL.band_gramians(SYS, (5.0, 1.0))
    with pytest.raises(ValueError, match="method must be"):
        BL.band_reduce(SYS, 4, method="foo")


def test_balred_with_a_band_is_the_frequency_limited_reduction():
    """balred(band_hz=...) (the build's route) gives band_reduce's G_r, the ordinary Hankel
    values, no a priori bound, and the paper's MatchDC DC gain (1.05, the modal gains)."""
    from gqcar.lti.reduction import hankel_singular_values

    band = (0.5, 20.0)
    r = balred(SYS, 4, method="matchdc", band_hz=band)
    ref = BL.band_reduce(SYS, 4, band, method="matchdc")
    s = 2j * np.pi * np.geomspace(0.1, 100, 50)
    np.testing.assert_allclose(
        r.reduced.frequency_response(s), ref.reduced.frequency_response(s), rtol=1e-9
    )
    np.testing.assert_allclose(r.hsv, hankel_singular_values(SYS), rtol=1e-12)
    np.testing.assert_allclose(r.band_hsv, ref.hsv, rtol=1e-12)
    assert r.band_hz == band and math.isnan(r.error_bound)
    assert float(r.dc_gain_reduced[0, 0]) == pytest.approx(1.05, rel=1e-9)
    plain = balred(SYS, 4, method="matchdc")
    assert plain.band_hz is None and plain.band_hsv is None
    assert plain.error_bound == pytest.approx(2 * np.sum(plain.hsv[4:]), rel=1e-12)
    with pytest.raises(ValueError, match="needs a stable system"):
        balred(
            StateSpace(np.array([[1.0]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))),
            1,
            band_hz=band,
        )
