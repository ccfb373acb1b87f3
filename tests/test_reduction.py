"""Balanced reduction: gramians, Hankel singular values, truncation, singular perturbation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gqcar.lti.reduction import (
    balanced_truncation,
    balancing_projection,
    balred,
    drop_feedthrough,
    gramians,
    hankel_singular_values,
    minimal_realisation,
    psd_factor,
    singular_perturbation,
)
from gqcar.lti.statespace import StateSpace


def _rss(n: int, seed: int, p: int = 1, m: int = 1) -> StateSpace:
    """Random stable system with lightly damped modes spread over two decades (car-like)."""
    rng = np.random.default_rng(seed)
    J = np.zeros((n, n))
    k = 0
    while k < n:
        if k + 1 < n and rng.random() < 0.7:
            w, z = 10 ** rng.uniform(0.0, 2.0), rng.uniform(0.02, 0.5)
            J[k : k + 2, k : k + 2] = [[-z * w, w], [-w, -z * w]]
            k += 2
        else:
            J[k, k] = -(10 ** rng.uniform(-0.5, 2.0))
            k += 1
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return StateSpace(
        Q @ J @ Q.T, rng.normal(size=(n, m)), rng.normal(size=(p, n)), np.zeros((p, m))
    )


def _grid() -> np.ndarray:
    return 1j * np.concatenate([[0.0], np.logspace(-3, 4, 4000)])


def _kron_gramians(sys: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Lyapunov equations solved as plain linear systems (vec / Kronecker form)."""
    n = sys.n_states
    eye = np.eye(n)
    K = np.kron(eye, sys.A) + np.kron(sys.A, eye)
    Wc = np.linalg.solve(K, -(sys.B @ sys.B.T).reshape(-1, order="F")).reshape(n, n, order="F")
    K = np.kron(eye, sys.A.T) + np.kron(sys.A.T, eye)
    Wo = np.linalg.solve(K, -(sys.C.T @ sys.C).reshape(-1, order="F")).reshape(n, n, order="F")
    return Wc, Wo


# ------------------------------------------------------------------ gramians / HSV
@pytest.mark.parametrize("a", [0.5, 3.0, 40.0])
def test_hsv_first_order(a):
    assert hankel_singular_values(StateSpace([[-a]], [[1.0]], [[1.0]], [[0.0]]))[
        0
    ] == pytest.approx(1 / (2 * a), rel=1e-14)
    # b c / (s + a): sigma = |b c| / 2a
    sys = StateSpace([[-a]], [[2.0]], [[-3.0]], [[0.7]])
    assert hankel_singular_values(sys)[0] == pytest.approx(6 / (2 * a), rel=1e-14)


def test_hsv_diagonal_mimo():
    a = np.array([0.3, 7.0, 2.0, 50.0])
    sys = StateSpace(np.diag(-a), np.eye(4), np.eye(4), np.zeros((4, 4)))
    np.testing.assert_allclose(hankel_singular_values(sys), np.sort(1 / (2 * a))[::-1], rtol=1e-13)


def test_hsv_against_independent_gramians():
    sys = _rss(8, 11, p=2, m=2)
    Wc, Wo = _kron_gramians(sys)
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo))))[::-1]
    hsv = hankel_singular_values(sys)
    np.testing.assert_allclose(hsv, ref, rtol=1e-7)
    np.testing.assert_allclose(hsv[:4], ref[:4], rtol=1e-11)
    Wc2, Wo2 = gramians(sys)
    np.testing.assert_allclose(Wc2, Wc, atol=1e-12 * np.abs(Wc).max())
    np.testing.assert_allclose(Wo2, Wo, atol=1e-12 * np.abs(Wo).max())


def test_hsv_invariant_under_similarity():
    sys = _rss(10, 5)
    T = np.random.default_rng(0).normal(size=(10, 10)) + 5 * np.eye(10)
    Ti = np.linalg.inv(T)
    other = StateSpace(Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, sys.D)
    np.testing.assert_allclose(
        hankel_singular_values(other), hankel_singular_values(sys), rtol=1e-8, atol=1e-13
    )


def test_psd_factor_semidefinite():
    v = np.array([[1.0], [2.0], [-1.0]])
    W = v @ v.T  # rank one: Cholesky fails
    L = psd_factor(W)
    np.testing.assert_allclose(L @ L.T, W, atol=1e-14)


def test_unstable_rejected():
    with pytest.raises(ValueError, match="stable"):
        hankel_singular_values(StateSpace([[0.1]], [[1.0]], [[1.0]], [[0.0]]))


# -------------------------------------------------------------- balanced truncation
def test_truncation_error_bound_and_balanced_gramians():
    sys = _rss(12, 1)
    s = _grid()
    G = sys.frequency_response(s)[:, 0, 0]
    hsv = hankel_singular_values(sys)
    for r in range(1, 12):
        for red in (balanced_truncation(sys, r), singular_perturbation(sys, r)):
            err = np.max(np.abs(G - red.frequency_response(s)[:, 0, 0]))
            assert err <= 2 * hsv[r:].sum() * (1 + 1e-9)
            # the reduced model is balanced with gramians diag(hsv[:r])
            Wc, Wo = gramians(red)
            np.testing.assert_allclose(Wc, np.diag(hsv[:r]), atol=1e-9 * hsv[0])
            np.testing.assert_allclose(Wo, np.diag(hsv[:r]), atol=1e-9 * hsv[0])
            # err at least the first discarded HSV (lower bound for any order-r model)
            assert err >= hsv[r] * (1 - 1e-6)


def test_full_order_reproduces_g():
    sys = _rss(12, 2, p=2, m=3)
    s = _grid()
    G = sys.frequency_response(s)
    for method in ("truncate", "matchdc"):
        Gr = balred(sys, 12, method=method).reduced.frequency_response(s)
        assert np.max(np.abs(G - Gr)) <= 1e-9 * np.max(np.abs(G))


def test_projection_is_biorthogonal():
    sys = _rss(9, 4)
    P = balancing_projection(sys, 5)
    np.testing.assert_allclose(P.left @ P.right, np.eye(5), atol=1e-10)


# -------------------------------------------------------------- singular perturbation
def test_matchdc_dc_gain_and_truncate_feedthrough():
    sys = _rss(14, 3, p=2, m=2)
    sys = StateSpace(sys.A, sys.B, sys.C, np.array([[0.1, -0.2], [0.0, 0.3]]))
    dc = sys.dcgain()
    for r in (1, 2, 4, 6, 9):
        res = balred(sys, r, method="matchdc")
        np.testing.assert_allclose(res.reduced.dcgain(), dc, rtol=0, atol=1e-9 * np.abs(dc).max())
        np.testing.assert_allclose(res.dc_gain_reduced, res.dc_gain_full, atol=1e-9)
        tr = balred(sys, r, method="truncate")
        np.testing.assert_array_equal(tr.reduced.D, sys.D)
        np.testing.assert_array_equal(tr.D_red, sys.D)
        assert res.error_bound == pytest.approx(2 * res.hsv[r:].sum())
        assert res.full_order == 14 and res.reduced.n_states == r


def test_spa_equals_textbook_residualisation():
    """Reciprocal-truncation SPA == partitioned residualisation of the balanced realisation."""
    sys = _rss(10, 7)
    bal = balanced_truncation(sys, 10)  # full balanced realisation
    for r in (2, 5, 8):
        A, B, C = bal.A, bal.B, bal.C
        A11, A12, A21, A22 = A[:r, :r], A[:r, r:], A[r:, :r], A[r:, r:]
        X = np.linalg.solve(A22, np.hstack([A21, B[r:]]))
        ref = StateSpace(
            A11 - A12 @ X[:, :r],
            B[:r] - A12 @ X[:, r:],
            C[:, :r] - C[:, r:] @ X[:, :r],
            -C[:, r:] @ X[:, r:],
        )
        spa = singular_perturbation(sys, r)
        s = _grid()
        np.testing.assert_allclose(
            spa.frequency_response(s), ref.frequency_response(s), rtol=0, atol=1e-10
        )
        np.testing.assert_allclose(spa.D, ref.D, atol=1e-12)


def test_strictly_proper_full_model_and_proper_options():
    sys = _rss(12, 9)
    assert np.all(sys.D == 0)
    keep = balred(sys, 6, "matchdc", proper="keep")
    d = keep.D_red[0, 0]
    assert abs(d) > 1e-6  # SPA of a strictly proper model has a feedthrough
    dc = sys.dcgain()[0, 0]
    # "drop": the paper's Appendix C edit -- num[0] removed, DC gain unchanged
    drop = balred(sys, 6, "matchdc", proper="drop")
    assert drop.reduced.D[0, 0] == 0.0 and drop.D_red[0, 0] == d
    assert drop.reduced.dcgain()[0, 0] == pytest.approx(dc, abs=1e-9)
    nk, dk = keep.tf()
    nd, dd = drop.tf()
    np.testing.assert_allclose(dd, dk, rtol=1e-10)
    assert nk[0] == pytest.approx(d, rel=1e-9) and abs(nd[0]) < 1e-12 * np.abs(nk).max()
    np.testing.assert_allclose(nd[1:], nk[1:], rtol=1e-7, atol=1e-10 * np.abs(nk).max())
    # "zero_d": D := 0, the DC gain shifts by -D_red
    zero = balred(sys, 6, "matchdc", proper="zero_d")
    assert zero.reduced.dcgain()[0, 0] == pytest.approx(dc - d, abs=1e-9)
    # the function form, and its MIMO restriction
    np.testing.assert_allclose(drop_feedthrough(keep.reduced).C, drop.reduced.C)
    with pytest.raises(ValueError, match="defined for SISO systems"):
        drop_feedthrough(StateSpace(-np.eye(2), np.eye(2), np.eye(2), np.eye(2)))


def test_paper_appendix_c_drop_keeps_dc_gain():
    """The paper's G_red (Appendix C): dropping 8.3e-3 s^6 keeps 1.9e8 / 2.5e8."""
    num = [8.3e-3, 1.1, 2.1e2, 2.6e4, 1.1e6, 8.9e6, 1.9e8]
    den = [1, 2.9e1, 6.2e3, 7.6e4, 2.8e6, 1.3e7, 2.5e8]
    g = StateSpace.from_tf(num, den)
    dropped = drop_feedthrough(g)
    assert dropped.dcgain()[0, 0] == pytest.approx(1.9e8 / 2.5e8, rel=1e-10)
    n2, d2 = dropped.to_tf()
    np.testing.assert_allclose(n2, [0.0, *num[1:]], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(d2, den, rtol=1e-10)


# ---------------------------------------------------------------- non-minimal input
def test_nonminimal_badly_scaled_realisation():
    """Chain-like input: duplicated states and state scalings over 10 decades."""
    base = _rss(10, 21)
    A = scipy.linalg.block_diag(base.A, base.A)
    B = np.vstack([base.B, base.B])
    C = np.hstack([base.C, 0.5 * base.C])  # G = 1.5 G_base, McMillan degree 10
    S = 10.0 ** np.random.default_rng(0).uniform(-5, 5, 20)
    full = StateSpace(A * S[None, :] / S[:, None], B / S[:, None], C * S[None, :], [[0.0]])
    hsv = hankel_singular_values(full)
    np.testing.assert_allclose(hsv[:10], 1.5 * hankel_singular_values(base), rtol=1e-6)
    assert np.all(hsv[10:] < 1e-12 * hsv[0])
    assert minimal_realisation(full).n_states == 10
    res = balred(full, 6)
    assert res.reduced.dcgain()[0, 0] == pytest.approx(full.dcgain()[0, 0], abs=1e-9)
    s = _grid()
    G = full.frequency_response(s)[:, 0, 0]
    ten = balred(full, 10, "truncate").reduced
    assert np.max(np.abs(G - ten.frequency_response(s)[:, 0, 0])) < 1e-9 * np.abs(G).max()
    with pytest.raises(ValueError, match="minimal order"):
        balred(full, 14)


# --------------------------------------------------------- python-control cross-check
def test_against_python_control_slycot():
    import control  # test dependency (pyproject [test]); slycot supplies its gramians

    assert control.slycot_check(), "python-control is installed without slycot"
    sys = _rss(12, 13)
    csys = control.ss(sys.A, sys.B, sys.C, sys.D)
    hsv_ref = control.hsvd(csys)
    # gramian-based HSVs are accurate to ~1e-10 of sigma_1 in absolute terms (slycot
    # factors the gramians directly, Hammarling): compare with that absolute floor
    np.testing.assert_allclose(
        hankel_singular_values(sys), hsv_ref, rtol=1e-8, atol=1e-10 * hsv_ref[0]
    )
    s = _grid()
    for method in ("matchdc", "truncate"):
        ref = control.balred(csys, 5, method=method)
        mine = balred(sys, 5, method=method).reduced
        Gref = np.array([ref(x) for x in s[::40]]).ravel()
        np.testing.assert_allclose(mine.frequency_response(s[::40])[:, 0, 0], Gref, atol=1e-8)
