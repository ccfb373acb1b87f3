"""Aliased pairs (a pole at the Nyquist bound) enter the chain as their static share.

Expected values: H(0) of the unfolded model summed by hand (``-2 Re(R/p)`` per pair,
the residue form at s = 0), central finite differences of the fold for its Jacobian,
and the reference vehicle's exact G_11 for the fit of an ideal-step record at 200 Hz,
whose automatic order admits such a pair.
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar.aliased import aliased_pair_indices, fold_aliased_pairs, fold_theta, static_share
from gqcar.modal import ModalModel
from gqcar.receptance import receptance_frequency_response, receptance_state_space
from gqcar.uncertainty import pack


def _model(aliased=(2,)) -> ModalModel:
    """Three pairs (a body-like mode, a residual pair at omega ~ 0, an aliased pair at
    pi/T for T = 5 ms with a large residue), random symmetric residues."""
    rng = np.random.default_rng(3)
    sigma = np.array([2.0, 96.0, 430.0])
    omega = np.array([13.0, 0.002, np.pi / 0.005])
    r = rng.normal(size=(4, 4, 3)) + 1j * rng.normal(size=(4, 4, 3))
    r = 0.5 * (r + np.transpose(r, (1, 0, 2)))
    r *= np.array([1e-4, 2e-3, 1e-1])
    D = rng.normal(size=(4, 4)) * 1e-9
    D = 0.5 * (D + D.T)
    info = {"residual_pairs": [1, 2], "aliased_pairs": list(aliased)}
    return ModalModel(sigma, omega, r, D, info)


def test_fold_keeps_h0_and_removes_only_the_aliased_pair():
    m = _model()
    f = fold_aliased_pairs(m)
    p = -m.sigma + 1j * m.omega
    h0 = m.static_compliance_m_per_N + np.sum(
        -2.0 * np.real(m.residues_m_per_N / p[None, None, :]), axis=2
    )
    h0_f = f.static_compliance_m_per_N + np.sum(
        -2.0 * np.real(f.residues_m_per_N / (-f.sigma + 1j * f.omega)[None, None, :]), axis=2
    )
    np.testing.assert_allclose(h0_f, h0, rtol=1e-12, atol=1e-20)
    np.testing.assert_array_equal(f.sigma, m.sigma[:2])
    np.testing.assert_array_equal(f.residues_m_per_N, m.residues_m_per_N[:, :, :2])
    np.testing.assert_allclose(f.static_compliance_m_per_N, f.static_compliance_m_per_N.T)
    assert f.info["residual_pairs"] == [1] and f.info["aliased_pairs"] == []
    assert f.info["folded_pairs"] == [{"sigma": 430.0, "omega": np.pi / 0.005}]
    assert fold_aliased_pairs(f) is f and fold_aliased_pairs(_model(())) is not None
    assert aliased_pair_indices(ModalModel(m.sigma, m.omega)).size == 0  # no info: none


def test_the_chain_gateways_see_the_folded_model():
    m = _model()
    f = fold_aliased_pairs(m)
    s = 2j * np.pi * np.array([0.0, 1.0, 12.0, 25.0])
    np.testing.assert_array_equal(receptance_frequency_response(m, s), f.receptance(s))
    ss = receptance_state_space(m, outputs="displacement")
    np.testing.assert_allclose(ss.frequency_response(s), f.receptance(s), rtol=1e-9)
    # the unfolded pair is large where the chain works: folding it is not a small change
    assert np.max(np.abs(m.receptance(s) - f.receptance(s))) > 0.1 * np.abs(f.receptance(s)).max()


def test_fold_theta_is_the_fold_and_its_jacobian():
    m = _model()
    theta = pack(m.sigma, m.omega, m.residues_m_per_N, m.static_compliance_m_per_N)
    out, J = fold_theta(theta, 3, [2])
    f = fold_aliased_pairs(m)
    np.testing.assert_allclose(
        out, pack(f.sigma, f.omega, f.residues_m_per_N, f.static_compliance_m_per_N), rtol=1e-15
    )
    num = np.empty_like(J)
    for c in range(theta.size):
        h = 1e-6 * max(abs(theta[c]), 1e-4)  # linear in r and D: any step is exact
        up, dn = theta.copy(), theta.copy()
        up[c] += h
        dn[c] -= h
        num[:, c] = (fold_theta(up, 3, [2])[0] - fold_theta(dn, 3, [2])[0]) / (2 * h)
    scale = np.abs(J).max(axis=1, keepdims=True) + 1e-300
    np.testing.assert_allclose(J / scale, num / scale, atol=1e-7)
    share = static_share(m.sigma[2:], m.omega[2:], m.residues_m_per_N[:, :, 2:])
    np.testing.assert_allclose(out[-16:].reshape(4, 4), m.static_compliance_m_per_N + share)


@pytest.mark.validation
def test_ideal_step_at_200_hz_with_an_aliased_pair_builds_the_exact_g11(tmp_path):
    """The reference vehicle's ideal-step record at 200 Hz, noise-free: the automatic order
    takes j = 8 with a pair at pi/T whose residues are 1e3 times the body modes'; unfolded
    it took G_11 137 % off and made G unstable.  Folded: G_11 within 0.1 %, and the build
    (state space, reduction, uncertainty) goes through."""
    from gqcar.build import build
    from gqcar.cli import main
    from gqcar.identify import fit_step_tests
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.params import paper_baseline
    from gqcar.reference import fox_like
    from gqcar.validation import g_ii_error

    assert main(["simulate", "--dt", "0.005", "-o", str(tmp_path)]) == 0
    ident = fit_step_tests(read_step_tests(sorted(tmp_path.glob("*.csv"))))
    assert ident.model.info["aliased_pairs"], "the case needs an aliased pair"
    ref, car = fox_like(), paper_baseline()
    assert g_ii_error(ident.model, ref, car) < 1e-3
    res = build(ident.model, car)
    assert abs(res.wheel_hop_hz - 12.1) < 0.3
