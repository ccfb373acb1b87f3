"""H(s) from the modal model (eq. 6-11), its state-space realisation, half assembly (sec. 9).

Expected values come from an independent synthetic mechanical system: a
laterally symmetric, free-free flexible body (4 body points + hidden DOFs) on
the test suspension ``Do``; its exact step responses are put in the modal form
of eq. (1) by eigen-decomposition, which gives an exact ModalModel with
x(0) = 0 and x'(0) = 0.  ``test_chain.py`` loads the builders from this file.
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar.modal import ModalModel
from gqcar.params import paper_baseline
from gqcar.receptance import (
    assemble_from_half,
    complete_from_half,
    initial_values,
    receptance_frequency_response,
    receptance_state_space,
)

MIRROR6 = [1, 0, 3, 2, 5, 4]  # lateral mirror of the 6 DOFs (4 body points + 2 hidden)
S_AXIS = 1j * np.concatenate([[0.0], np.geomspace(0.05, 500.0, 60)])
S_OFF = np.array([-1.0 + 3.0j, 2.0 + 40.0j, -5.0 - 7.0j, 0.3 + 0.0j])


def synthetic_body(seed: int = 0) -> dict:
    """Laterally symmetric free-free body: M, K_body (3 rigid modes), C_body; E selects B1..B4."""
    rng = np.random.default_rng(seed)
    # body points FL FR RL RR and two hidden points (payload / battery), (x, y) in m
    xy = np.array([[1.2, 0.6], [1.2, -0.6], [-1.3, 0.6], [-1.3, -0.6], [0.3, 0.35], [0.3, -0.35]])
    n = xy.shape[0]
    P = np.eye(n)[MIRROR6]
    rigid = np.column_stack([np.ones(n), xy[:, 0], xy[:, 1]])  # heave, pitch, roll
    Q, _ = np.linalg.qr(rigid)
    proj = np.eye(n) - Q @ Q.T
    G = rng.normal(size=(n, n))
    K0 = G @ G.T + n * np.eye(n)
    K0 = K0 + P @ K0 @ P
    Kb = 2.0e5 * proj @ K0 @ proj / np.abs(K0).max()
    Kb = 0.5 * (Kb + Kb.T)
    m = np.array([60.0, 60.0, 60.0, 60.0, 150.0, 150.0])
    Mc = rng.normal(size=(n, n))
    Mc = 0.5 * (Mc + Mc.T)
    Mc = Mc + P @ Mc @ P
    M = np.diag(m) + 2.0 * Mc / np.abs(Mc).max()
    Cb = 0.1 * M + 1.5e-3 * Kb
    E = np.eye(n)[:, :4]
    return {"M": M, "Kb": Kb, "Cb": Cb, "E": E, "n": n}


def with_suspension(body: dict, k: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, C) of the body on spring-dashpots to ground at B1..B4 (eq. 14)."""
    E = body["E"]
    return body["Kb"] + E @ np.diag(k) @ E.T, body["Cb"] + E @ np.diag(c) @ E.T


def full_car_matrices(body: dict, car, Dc: np.ndarray | None = None) -> dict:
    """The synthetic full car: the body on the new suspension, unsprung masses, tyres.

    ``Dc``: a static compliance [point, excited] in series between the body points and
    massless attachment nodes y, where forces act, displacements are measured and the
    suspension is swapped (the test suspension stays on the body).  Returns the
    nodal system ``(Mq, Kq, Cq)`` seen at the nodes ``Ey`` (``nq`` coordinates), the
    full system ``(Mf, Kf, Cf)`` with the four unsprung coordinates last, and the new
    suspension and tyre per corner (``kn, cn, kt, ct``), SI units.
    """
    M, E, n = body["M"], body["E"], body["n"]
    kn = car.suspension.stiffness_N_per_m.per_corner()
    cn = car.suspension.damping_Ns_per_m.per_corner()
    mu = car.unsprung.mass_kg.per_corner()
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    Z = np.zeros
    if Dc is None:
        K, C = with_suspension(body, kn, cn)
        Mq, Kq, Cq, Ey, nq = M, K, C, E, n  # the nodes are the body points
    else:
        ko = car.test.stiffness_N_per_m.per_corner()
        co = car.test.damping_Ns_per_m.per_corner()
        K, C = with_suspension(body, ko, co)
        KD = np.linalg.solve(Dc, np.eye(4))  # stiffness of the series compliance
        Mq = np.block([[M, Z((n, 4))], [Z((4, n)), Z((4, 4))]])
        Kq = np.block([[K + E @ KD @ E.T, -E @ KD], [-KD @ E.T, KD + np.diag(kn - ko)]])
        Cq = np.block([[C, Z((n, 4))], [Z((4, n)), np.diag(cn - co)]])
        Ey, nq = np.vstack([Z((n, 4)), np.eye(4)]), n + 4
    # Kq, Cq already carry the new suspension at the nodes (its y-y entries)
    Mf = np.block([[Mq, Z((nq, 4))], [Z((4, nq)), np.diag(mu)]])
    Kf = np.block([[Kq, -Ey @ np.diag(kn)], [-np.diag(kn) @ Ey.T, np.diag(kn + kt)]])
    Cf = np.block([[Cq, -Ey @ np.diag(cn)], [-np.diag(cn) @ Ey.T, np.diag(cn + ct)]])
    return dict(Mq=Mq, Kq=Kq, Cq=Cq, Ey=Ey, nq=nq, Mf=Mf, Kf=Kf, Cf=Cf, kn=kn, cn=cn, kt=kt, ct=ct)


def exact_modal_model(M: np.ndarray, C: np.ndarray, K: np.ndarray, E: np.ndarray) -> ModalModel:
    """Exact residue form of ``M q'' + C q' + K q = E f`` at E^T q (no static term).

    ``E^T (s^2 M + s C + K)^-1 E = Cp (sI - A)^-1 B`` with the first-order form
    ``(A, B, Cp)``; its eigen-decomposition ``A = V diag(lambda) V^-1`` gives the
    residue matrices ``(Cp v_i)(w_i B)`` at each eigenvalue.
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, 4)), Minv @ E])
    Cp = np.hstack([E.T, np.zeros((4, n))])
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    upper = lam.imag > 0
    assert np.count_nonzero(upper) == n, "synthetic system must be underdamped"
    idx = np.flatnonzero(upper)
    idx = idx[np.argsort(lam[idx].imag)]
    res = np.stack([np.outer(Cp @ V[:, i], W[i] @ B).T for i in idx], axis=-1)  # [e, p, k]
    return ModalModel(-lam[idx].real, lam[idx].imag, res)


def exact_receptance(M, C, K, E, s) -> np.ndarray:
    """E^T (K + s C + s^2 M)^-1 E (eq. 9-11, the Schur complement over hidden DOFs)."""
    return np.stack([E.T @ np.linalg.solve(K + sk * C + sk**2 * M, E) for sk in s])


def paper_body_model(seed: int = 0) -> tuple[dict, ModalModel]:
    car = paper_baseline()
    body = synthetic_body(seed)
    K, C = with_suspension(
        body, car.test.stiffness_N_per_m.per_corner(), car.test.damping_Ns_per_m.per_corner()
    )
    return body, exact_modal_model(body["M"], C, K, body["E"])


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """max over points of ||a - b|| / ||b|| (max-abs norms per point)."""
    a = np.asarray(a)
    b = np.asarray(b)
    num = np.abs(a - b).reshape(a.shape[0], -1).max(axis=1)
    den = np.abs(b).reshape(b.shape[0], -1).max(axis=1)
    return float((num / den).max())


def relative_degree_one(model: ModalModel) -> ModalModel:
    """D = 0 kept, x'(0) = sum 2 Re r != 0: perturb the real parts of the first residues."""
    res = model.residues_m_per_N.copy()
    delta = np.array(
        [[2.0, 0.5, -0.3, 0.1], [0.5, 2.0, 0.1, -0.3], [-0.3, 0.1, 1.5, 0.4], [0.1, -0.3, 0.4, 1.5]]
    )
    res[:, :, 0] += 0.05 * np.abs(res[:, :, 0]).max() * delta
    return model.replace(residues_m_per_N=res)


def static_compliance(seed: int = 0, scale: float = 1e-7) -> np.ndarray:
    """A random symmetric positive definite 4x4 compliance (m/N), laterally symmetric."""
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(4, 4))
    D = G @ G.T / 4.0 + np.eye(4)
    P = np.eye(4)[[1, 0, 3, 2]]
    D = 0.5 * (D + P @ D @ P)
    return scale * D / np.abs(D).max()


def unconstrained(model: ModalModel) -> ModalModel:
    """x(0) = D != 0 (as a fit with a residual compliance): add a static compliance."""
    return model.replace(static_compliance_m_per_N=static_compliance())


@pytest.fixture(scope="module")
def setup():
    body, model = paper_body_model()
    car = paper_baseline()
    K, C = with_suspension(
        body, car.test.stiffness_N_per_m.per_corner(), car.test.damping_Ns_per_m.per_corner()
    )
    return body, model, K, C


def test_exact_model_starts_at_rest(setup):
    body, model, K, _ = setup
    x0, v0 = initial_values(model)
    assert not model.has_static_compliance and np.all(x0 == 0.0)
    scale = np.abs(model.residues_m_per_N).max()
    assert np.abs(v0).max() < 1e-12 * scale  # a mechanical receptance: relative degree two
    assert model.zero_initial_velocity
    # the step response settles on the static compliance E^T K^-1 E
    x_inf = model.step_response(np.array([60.0]))[..., 0]
    static = body["E"].T @ np.linalg.solve(K, body["E"])
    np.testing.assert_allclose(x_inf, static.T, rtol=1e-10, atol=0)


def test_frequency_response_equals_exact_receptance(setup):
    body, model, K, C = setup
    s = np.concatenate([S_AXIS, S_OFF])
    H = receptance_frequency_response(model, s)
    Hx = exact_receptance(body["M"], C, K, body["E"], s)
    assert H.shape == (s.size, 4, 4)
    assert relative_error(H, Hx) < 1e-9
    # reciprocity of the synthetic car (eq. 11)
    assert relative_error(H, np.swapaxes(H, 1, 2)) < 1e-9


def test_transpose_convention():
    """H[p, e] is the response at p to a force at e: the model's arrays are [e, p]."""
    res = np.zeros((4, 4, 1), complex)
    res[0, 2, 0] = 1.0  # response at RL to a force at FL
    D = np.zeros((4, 4))
    D[0, 1] = 3.0  # static response at FR to a force at FL
    model = ModalModel(np.array([1.0]), np.array([5.0]), res, D)
    p = -1.0 + 5.0j
    H = receptance_frequency_response(model, np.array([1j]))[0]
    assert H[2, 0] == pytest.approx(1 / (1j - p) + 1 / (1j - np.conj(p)), rel=1e-14)
    assert H[0, 2] == 0.0 and H[1, 0] == 3.0 and H[0, 1] == 0.0


@pytest.mark.parametrize("rank_rtol", [None, 1e-10])
def test_state_space_equals_formula_relative_degree_two(setup, rank_rtol):
    _, model, _, _ = setup
    ss = receptance_state_space(model, rank_rtol=rank_rtol)
    assert ss.n_inputs == 4 and ss.n_outputs == 8
    assert ss.n_states == (8 * model.n_pairs if rank_rtol is None else 2 * model.n_pairs)
    assert np.all(ss.D[:4] == 0.0)
    assert np.abs(ss.D[4:]).max() < 1e-12 * np.abs(ss.C[4:]).max()
    s = np.concatenate([S_AXIS, S_OFF])
    H = receptance_frequency_response(model, s)
    R = ss.frequency_response(s)
    assert relative_error(R[:, :4], H) < 1e-9
    assert relative_error(R[1:, 4:], s[1:, None, None] * H[1:]) < 1e-9
    assert np.all(np.real(ss.poles()) < 0)


def test_state_space_relative_degree_one(setup):
    _, model, _, _ = setup
    m1 = relative_degree_one(model)
    x0, v0 = initial_values(m1)
    ss = receptance_state_space(m1)
    assert np.all(ss.D[:4] == 0.0) and not m1.zero_initial_velocity
    np.testing.assert_allclose(ss.D[4:], v0, rtol=1e-12, atol=1e-12 * np.abs(v0).max())
    assert np.abs(v0).max() > 0
    s = np.concatenate([S_AXIS[1:], S_OFF])
    H = receptance_frequency_response(m1, s)
    R = ss.frequency_response(s)
    assert relative_error(R[:, :4], H) < 1e-9
    assert relative_error(R[:, 4:], s[:, None, None] * H) < 1e-9


def test_static_compliance_model(setup):
    _, model, _, _ = setup
    mu = unconstrained(model)
    with pytest.raises(ValueError, match="velocity output s H"):
        receptance_state_space(mu)
    ss = receptance_state_space(mu, outputs="displacement")
    x0, _ = initial_values(mu)
    np.testing.assert_array_equal(ss.D, x0)
    np.testing.assert_array_equal(x0, static_compliance().T)
    s = np.concatenate([S_AXIS, S_OFF])
    ref = receptance_frequency_response(model, s) + static_compliance().T[None]
    assert relative_error(ss.frequency_response(s), ref) < 1e-9


def test_zero_omega_pair_is_a_real_pole():
    """A pair with omega = 0, x(t) = 1 - e^{-2t}: H = 2/(s + 2) (no division by omega)."""
    coef = np.zeros((4, 4, 3))
    coef[:, :, 0] = np.eye(4)
    coef[:, :, 2] = -np.eye(4)  # x(t) = 1 - e^{-2t}
    model = ModalModel.from_step_coefficients(np.array([2.0]), np.array([0.0]), coef)
    s = np.array([0.5j, 3.0 + 1.0j])
    H = receptance_frequency_response(model, s)
    np.testing.assert_allclose(H[:, 0, 0], 2.0 / (s + 2.0), rtol=1e-14)
    ss = receptance_state_space(model, outputs="displacement")
    np.testing.assert_allclose(ss.frequency_response(s), H, rtol=1e-13, atol=1e-15)


def test_half_assembly_equals_four_tests():
    body, model = paper_body_model(seed=3)
    model = unconstrained(model)  # with a (laterally symmetric) static compliance
    res = model.residues_m_per_N
    D = model.static_compliance_m_per_N
    half = assemble_from_half(
        model.sigma, model.omega, res[0], res[2], static_fl=D[0], static_rl=D[2]
    )
    assert half.residues_m_per_N.shape == res.shape
    assert np.abs(half.residues_m_per_N - res).max() < 1e-12 * np.abs(res).max()
    assert np.abs(half.static_compliance_m_per_N - D).max() < 1e-12 * np.abs(D).max()
    # the step-basis (MODEL/1) route gives the same model
    coef = model.coefficients_m_per_N
    old = assemble_from_half(model.sigma, model.omega, coef[0], coef[2])
    s = S_AXIS[1:]
    ref = receptance_frequency_response(model, s)
    assert relative_error(receptance_frequency_response(half, s), ref) < 1e-12
    assert relative_error(receptance_frequency_response(old, s), ref) < 1e-12
    # rows other than FL and RL are ignored
    junk = res.copy()
    junk[1] = junk[3] = np.nan
    again = complete_from_half(model.replace(residues_m_per_N=junk))
    np.testing.assert_array_equal(again.residues_m_per_N, half.residues_m_per_N)
    with pytest.raises(ValueError, match="residues of shape"):
        assemble_from_half(model.sigma, model.omega, res[0][:, :2], res[2])


def test_half_assembly_pattern():
    """The exact index pattern of the paper's section 9 Matlab code."""
    fl = np.arange(4.0) + 10.0  # H1(1..4) = 10, 11, 12, 13
    rl = np.arange(4.0) + 20.0  # H3(1..4) = 20 .. 23 (only H3(3), H3(4) used)
    m = assemble_from_half(
        np.zeros(0), np.zeros(0), np.zeros((4, 0)), np.zeros((4, 0)), static_fl=fl, static_rl=rl
    )
    H = m.static_compliance_m_per_N.T  # [point, excited]
    expected = np.array([[10, 11, 12, 13], [11, 10, 13, 12], [12, 13, 22, 23], [13, 12, 23, 22]])
    np.testing.assert_array_equal(H, expected)
