"""ModalModel: residue form, step basis of eq. (1)-(2), responses to force histories, MODEL.json.

Expected values come from independent formulas: eq. (1) evaluated term by term,
its Laplace transform (section 5, ``H = s X``) written out, and scipy's
``lsim`` of a state-space realisation for force histories.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from gqcar.corners import CORNERS
from gqcar.modal import FORMAT, FORMAT_V1, ModalModel
from gqcar.receptance import receptance_state_space

SIGMA = np.array([1.6, 3.1, 5.9])
OMEGA = np.array([12.4, 17.3, 16.7])  # not ordered: to_dict orders by omega


def step_coefficients(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 1e-5 * rng.normal(size=(4, 4, 2 * SIGMA.size + 1))


def eq1(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Eq. (1) term by term: (4, 4, n)."""
    out = coef[:, :, :1] * np.ones_like(t)
    for k, (sg, om) in enumerate(zip(SIGMA, OMEGA, strict=True)):
        e = np.exp(-sg * t)
        out = out + coef[:, :, 2 * k + 1, None] * e * np.sin(om * t)
        out = out + coef[:, :, 2 * k + 2, None] * e * np.cos(om * t)
    return out


def laplace_eq1(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    """H = s X(s) of eq. (1), [k, p, e]: R0 + sum s [a w + b (s + sig)] / ((s + sig)^2 + w^2)."""
    H = np.broadcast_to(coef[:, :, 0].T, (s.size, 4, 4)).astype(complex)
    for k, (sg, om) in enumerate(zip(SIGMA, OMEGA, strict=True)):
        den = (s + sg) ** 2 + om**2
        a, b = coef[:, :, 2 * k + 1].T, coef[:, :, 2 * k + 2].T
        sc = s[:, None, None]
        H = H + sc * (a[None] * om + b[None] * (sc + sg)) / den[:, None, None]
    return H


def test_step_basis_is_an_exact_reparametrisation():
    coef = step_coefficients()
    m = ModalModel.from_step_coefficients(SIGMA, OMEGA, coef)
    t = np.linspace(0.0, 2.0, 201)
    ref = eq1(coef, t)
    assert np.abs(m.step_response(t) - ref).max() < 1e-13 * np.abs(ref).max()
    s = np.array([0.0, 0.7j, 5j, 40j, -2.0 + 9j])
    ref_h = laplace_eq1(coef, s)
    assert np.abs(m.receptance(s) - ref_h).max() < 1e-13 * np.abs(ref_h).max()
    # x(0+) = D, the back-conversion is exact
    np.testing.assert_allclose(m.static_compliance_m_per_N, ref[:, :, 0], rtol=1e-14, atol=0)
    np.testing.assert_allclose(m.coefficients_m_per_N, coef, rtol=1e-12, atol=1e-20)
    # x'(0+) = sum 2 Re r = sum (a w - b sigma) from eq. (1)
    v0 = (coef[:, :, 1::2] * OMEGA - coef[:, :, 2::2] * SIGMA).sum(axis=2)
    np.testing.assert_allclose(m.initial_velocity_m_per_Ns, v0, rtol=1e-12, atol=1e-18)
    assert m.has_static_compliance and not m.zero_initial_displacement


def test_legacy_keywords_and_zero_initial_displacement():
    coef = step_coefficients()
    coef[:, :, 0] = -coef[:, :, 2::2].sum(axis=2)  # x(0) = 0 up to rounding
    m = ModalModel(
        sigma=SIGMA, omega=OMEGA, coefficients_m_per_N=coef, zero_initial_displacement=True
    )
    assert np.all(m.static_compliance_m_per_N == 0.0) and m.zero_initial_displacement
    m2 = ModalModel.from_step_coefficients(SIGMA, OMEGA, coef, zero_initial_displacement=True)
    np.testing.assert_array_equal(m.residues_m_per_N, m2.residues_m_per_N)
    with pytest.raises(ValueError, match="either coefficients_m_per_N or residues"):
        ModalModel(SIGMA, OMEGA, m.residues_m_per_N, coefficients_m_per_N=coef)
    with pytest.raises(ValueError, match=r"shape \(4, 4, 3\)"):
        ModalModel(SIGMA, OMEGA, np.zeros((4, 4, 2)))
    with pytest.raises(ValueError, match="must be real"):
        ModalModel(SIGMA, OMEGA, m.residues_m_per_N, np.zeros((4, 4), complex))
    with pytest.raises(AttributeError, match="immutable"):
        m.sigma = SIGMA  # type: ignore[misc]
    assert m.replace(info={"a": 1}).info == {"a": 1}


@pytest.mark.parametrize("static", [False, True])
def test_response_to_force_history_equals_lsim(static):
    """First-order hold of a measured force: exact, so equal to lsim (linear interpolation)."""
    coef = step_coefficients(1)
    m = ModalModel.from_step_coefficients(SIGMA, OMEGA, coef, zero_initial_displacement=not static)
    ss = receptance_state_space(m, outputs="displacement")
    t = np.linspace(0.0, 1.5, 1501)
    rng = np.random.default_rng(2)
    rise = np.clip(t / 0.02, 0.0, 1.0)
    force = 1000.0 * rise * (1.0 + 0.05 * np.exp(-t / 0.05) - 0.03 * t) + rng.normal(0, 3, t.size)
    for e in (0, 2):
        _, y, _ = scipy.signal.lsim((ss.A, ss.B[:, e : e + 1], ss.C, ss.D[:, e : e + 1]), force, t)
        got = m.response(t, force, CORNERS[e])
        assert got.shape == (4, t.size)
        assert np.abs(got - y.T).max() < 1e-9 * np.abs(y).max()
    # an ideal unit step from t[0] on is the step response
    np.testing.assert_allclose(
        m.response(t, np.ones_like(t), "FR"), m.step_response(t)[1], rtol=0, atol=1e-12 * 1e-5
    )


def test_response_non_uniform_times():
    m = ModalModel.from_step_coefficients(SIGMA, OMEGA, step_coefficients(3))
    t_fine = np.linspace(0.0, 1.0, 2001)
    idx = np.unique(
        np.r_[0, np.sort(np.random.default_rng(4).choice(2001, 300, replace=False)), 2000]
    )
    t = t_fine[idx]
    f = np.sin(7.0 * t) + t
    # the same piecewise-linear force on the fine uniform grid
    ref = m.response(t_fine, np.interp(t_fine, t, f), 1)[:, idx]
    got = m.response(t, f, 1)
    assert np.abs(got - ref).max() < 1e-10 * np.abs(ref).max()
    with pytest.raises(ValueError, match="non-decreasing"):
        m.response(t[::-1], f, 0)
    with pytest.raises(ValueError, match="samples"):
        m.response(t, f[:-1], 0)
    with pytest.raises(ValueError, match="excited must be one of"):
        m.response(t, f, 7)


def test_json_v2_round_trip_and_order():
    m = ModalModel.from_step_coefficients(SIGMA, OMEGA, step_coefficients(), info={"src": "x"})
    d = json.loads(json.dumps(m.to_dict()))
    assert d["format"] == FORMAT == "gqcar.ModalModel/2"
    assert d["omega"] == sorted(OMEGA.tolist())
    back = ModalModel.from_dict(d)
    order = np.argsort(OMEGA)
    np.testing.assert_array_equal(back.sigma, SIGMA[order])
    np.testing.assert_array_equal(back.residues_m_per_N, m.residues_m_per_N[:, :, order])
    np.testing.assert_array_equal(back.static_compliance_m_per_N, m.static_compliance_m_per_N)
    assert back.info == {"src": "x"}
    # residues per test and channel, D per test and point
    r = m.residues_m_per_N[2, 1, order[0]]
    assert d["residues_m_per_N"]["RL"]["FR"]["real"][0] == r.real
    assert d["residues_m_per_N"]["RL"]["FR"]["imag"][0] == r.imag
    assert d["static_compliance_m_per_N"]["RL"]["FR"] == m.static_compliance_m_per_N[2, 1]


def test_json_v1_is_read_exactly():
    coef = step_coefficients()
    v1 = {
        "format": FORMAT_V1,
        "sigma": SIGMA.tolist(),
        "omega": OMEGA.tolist(),
        "coefficients_m_per_N": {
            e: {p: coef[i, k].tolist() for k, p in enumerate(CORNERS)}
            for i, e in enumerate(CORNERS)
        },
        "zero_initial_displacement": False,
        "info": {},
    }
    m = ModalModel.from_dict(v1)
    s = np.array([0.3j, 12j])
    ref = laplace_eq1(coef, s)
    assert np.abs(m.receptance(s) - ref).max() < 1e-13 * np.abs(ref).max()
    v1["zero_initial_displacement"] = True
    assert not ModalModel.from_dict(v1).has_static_compliance


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.update(format="gqcar.ModalModel/9"), "format is 'gqcar.ModalModel/9'"),
        (lambda d: d.pop("sigma"), "missing key 'sigma'"),
        (lambda d: d.update(sigma=[1.0]), "equally long"),
        (lambda d: d["residues_m_per_N"]["FL"]["RR"].update(real=[1.0]), r"FL\.RR: real/imag"),
        (lambda d: d["static_compliance_m_per_N"]["RR"].update(FL="x"), r"RR\.FL: not a finite"),
        (lambda d: d["residues_m_per_N"]["FR"].pop("RL"), "missing key 'RL'"),
    ],
)
def test_json_errors_name_the_key(edit, match):
    d = json.loads(
        json.dumps(ModalModel.from_step_coefficients(SIGMA, OMEGA, step_coefficients()).to_dict())
    )
    edit(d)
    with pytest.raises(ValueError, match=match) as info:
        ModalModel.from_dict(d, source="m.json")
    assert str(info.value).startswith("m.json: ")
