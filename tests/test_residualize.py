"""Residualisation of selected modes (gqcar.lti.residualize) against partial fractions."""

import numpy as np
import pytest

from gqcar.lti.residualize import residualize
from gqcar.lti.statespace import StateSpace


def _coupled(poles_residues, rng):
    """A SISO sum of first-order terms r/(s - p), hidden behind a random similarity."""
    p = np.array([pr[0] for pr in poles_residues], float)
    r = np.array([pr[1] for pr in poles_residues], float)
    T = rng.normal(size=(p.size, p.size)) + 3 * np.eye(p.size)
    A = T @ np.diag(p) @ np.linalg.inv(T)
    B = T @ np.ones((p.size, 1))
    C = (r[None, :]) @ np.linalg.inv(T)
    return StateSpace(A, B, C, np.array([[0.5]]))


def test_fast_unstable_pole_becomes_its_steady_state():
    rng = np.random.default_rng(3)
    terms = [(-1.0, 2.0), (-7.0, -1.0), (1.0e3, 4.0)]
    sys = _coupled(terms, rng)
    select = sys.poles().real > 100.0
    red = residualize(sys, select)
    assert red.n_states == 2
    np.testing.assert_allclose(np.sort(red.poles().real), [-7.0, -1.0], rtol=1e-10)
    s = 2j * np.pi * np.geomspace(0.01, 10, 25)
    expected = 2.0 / (s + 1.0) - 1.0 / (s + 7.0) + 0.5 + 4.0 / (0.0 - 1.0e3)
    np.testing.assert_allclose(red.frequency_response(s)[:, 0, 0], expected, rtol=1e-10)
    np.testing.assert_allclose(red.dcgain(), sys.dcgain(), rtol=1e-12)


def test_complex_pair_selection_and_conjugate_closure():
    rng = np.random.default_rng(5)
    A = np.array([[-1.0, 0, 0, 0], [0, -2.0, 0, 0], [0, 0, -50.0, 400.0], [0, 0, -400.0, -50.0]])
    T = rng.normal(size=(4, 4)) + 4 * np.eye(4)
    sys = StateSpace(
        T @ A @ np.linalg.inv(T),
        T @ rng.normal(size=(4, 2)),
        rng.normal(size=(3, 4)) @ np.linalg.inv(T),
        np.zeros((3, 2)),
    )
    poles = sys.poles()
    red = residualize(sys, np.abs(poles) > 100)
    assert red.n_states == 2
    np.testing.assert_allclose(red.dcgain(), sys.dcgain(), rtol=1e-10, atol=1e-14)
    only_one = np.zeros(4, bool)
    only_one[np.argmax(poles.imag)] = True
    with pytest.raises(ValueError, match="closed under conjugation"):
        residualize(sys, only_one)
