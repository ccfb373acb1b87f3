"""Assertions that close the gaps found by ``benchmarks/mutation_check.py``.

Each test here kills mutants that survived the module's own test file (the
report of the mutation check lists them), or reaches an outcome no other test
reaches (the order search that finds no admissible order); expected values are
derived by hand in the docstrings, not taken from the code under test.  The
gaps of ``expfit/projection.py`` are closed in ``test_expfit_projection.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar.lti.reduction import balred, singular_perturbation
from gqcar.lti.statespace import StateSpace


def _two_state() -> StateSpace:
    """G(s) = 0.5 + 3 / (s + 1) + 2 / (s + 4): poles -1, -4, G(0) = 0.5 + 3 + 0.5 = 4."""
    A = np.diag([-1.0, -4.0])
    B = np.array([[1.0], [2.0]])
    C = np.array([[3.0, 1.0]])
    D = np.array([[0.5]])
    return StateSpace(A, B, C, D)


def test_singular_perturbation_to_order_zero_is_the_static_gain():
    """Order 0 keeps no state: the model is the constant G(0) = D - C A^-1 B = 4.

    Mutants of ``reduction.py`` line 235 (the shapes of the empty realisation)
    survived ``test_reduction.py``, which never reduces to order 0.
    """
    red = singular_perturbation(_two_state(), 0)
    assert red.n_states == 0
    assert red.A.shape == (0, 0) and red.B.shape == (0, 1) and red.C.shape == (1, 0)
    np.testing.assert_allclose(red.D, [[4.0]], rtol=1e-14)
    # a constant: the same value at every frequency
    s = 1j * np.array([0.0, 1.0, 100.0])
    np.testing.assert_allclose(red.frequency_response(s)[:, 0, 0], 4.0, rtol=1e-14)


def test_matchdc_to_order_one_keeps_the_dc_gain_of_a_two_state_system():
    """MatchDC to one state of G = 0.5 + 3/(s+1) + 2/(s+4): G_r(0) = G(0) = 4 exactly.

    Balanced singular perturbation of a stable system keeps a stable model and
    the steady state; at s -> infinity G_r tends to its own feedthrough, which
    for a one-state model is G_r(inf) = D_r.  The slow pole (-1) carries most of
    the energy (residue 3 against 2 on a pole 4 times faster), so the kept pole
    lies between -1 and -4.
    """
    res = balred(_two_state(), 1, method="matchdc")
    red = res.reduced
    assert red.n_states == 1
    np.testing.assert_allclose(red.dcgain(), [[4.0]], rtol=1e-12)
    pole = float(red.A[0, 0])
    assert -4.0 < pole < -1.0
    # hsv of the full system: descending, positive, two of them
    assert res.hsv.shape == (2,) and res.hsv[0] > res.hsv[1] > 0


@pytest.mark.parametrize("order", [0, 1])
def test_matchdc_low_orders_error_bound(order):
    """||G - G_r||_inf <= 2 sum_{i > r} hsv_i (Liu & Anderson 1989), on a dense grid."""
    sys = _two_state()
    res = balred(sys, order, method="matchdc")
    w = np.concatenate([[0.0], np.geomspace(1e-3, 1e3, 400)])
    err = np.abs(
        sys.frequency_response(1j * w)[:, 0, 0] - res.reduced.frequency_response(1j * w)[:, 0, 0]
    )
    assert err.max() <= res.error_bound * (1 + 1e-9)
    assert res.error_bound == pytest.approx(2 * res.hsv[order:].sum())


def test_gramians_refuse_an_unstable_system():
    """No stable Lyapunov solution exists for a pole at +1: refused by name (line 124)."""
    from gqcar.lti.reduction import gramians

    unstable = StateSpace(np.diag([1.0, -2.0]), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match=r"needs a stable system \(max Re\(pole\) = 1 >= 0\)"):
        gramians(unstable)


@pytest.mark.parametrize("d", [1.0, 1e-4])
def test_drop_feedthrough_refuses_an_uncontrollable_pole(d):
    """D (1 - s^n / a(s)) cannot be absorbed into C when a pole is uncontrollable (line 308).

    A = diag(-1, -2), B = (1, 0): only the pole at -1 is reachable.
    1 - s^2 / ((s + 1)(s + 2)) = (3 s + 2) / ((s + 1)(s + 2)) = -1 / (s + 1) + 4 / (s + 2):
    the residue 4 D at the unreachable pole -2 is not zero, so no C' exists.  The
    test is relative (scale-free): a small D (1e-4) is refused as well (line 306).
    """
    from gqcar.lti.reduction import drop_feedthrough

    sys = StateSpace(
        np.diag([-1.0, -2.0]), np.array([[1.0], [0.0]]), np.array([[1.0, 1.0]]), np.full((1, 1), d)
    )
    with pytest.raises(RuntimeError, match=r"\(A, B\) is not controllable enough to absorb D"):
        drop_feedthrough(sys, "paper")


def test_minimal_realisation_of_a_zero_transfer_is_static():
    """B = 0: every Hankel singular value is 0, G(s) = D: no state is kept (line 260)."""
    from gqcar.lti.reduction import minimal_realisation

    sys = StateSpace(np.diag([-1.0, -2.0]), np.zeros((2, 1)), np.ones((1, 2)), np.full((1, 1), 0.3))
    m = minimal_realisation(sys)
    assert m.n_states == 0
    assert m.A.shape == (0, 0) and m.B.shape == (0, 1) and m.C.shape == (1, 0)
    np.testing.assert_array_equal(m.D, [[0.3]])


# ------------------------------------------------------------------ gqcar.chain


def test_transfer_at_and_dc_gain_of_a_known_system():
    """``transfer_at`` and ``dc_gain`` (chain.py lines 374-385) on G = 0.5 + 3/(s+1) + 2/(s+4).

    G(0) = 4; G(j) = 0.5 + 3 / (1 + j) + 2 / (4 + j), by hand.
    """
    import jax.numpy as jnp

    from expfit._numerics import numerics
    from gqcar.chain import dc_gain, transfer_at

    sys = _two_state()
    with numerics():
        mats = tuple(jnp.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
        g0 = complex(transfer_at(mats, 0.0j)[0, 0])
        g1 = complex(transfer_at(mats, 1j)[0, 0])
        dc = float(dc_gain(mats)[0, 0])
    assert g0 == pytest.approx(4.0, rel=1e-14)
    assert g1 == pytest.approx(0.5 + 3 / (1 + 1j) + 2 / (4 + 1j), rel=1e-14)
    assert dc == pytest.approx(4.0, rel=1e-14)


def test_chain_frequency_response_refuses_an_unknown_stage():
    """The stage is checked before anything is computed (chain.py line 843)."""
    from gqcar.chain import chain_frequency_response

    with pytest.raises(ValueError, match=r"stage must be one of 'H', 'Hf', 'Hn', 'G', got 'G_red'"):
        chain_frequency_response(None, None, np.array([1j]), "G_red")


def test_the_former_five_tuple_body_is_accepted():
    """``(A, B, Cx, Cx A, Cx B)``, the documented former body form (chain.py line 170),
    gives the same Hf (eq. 16) as the body's BodyMatrices (no static compliance)."""
    import importlib.util
    from pathlib import Path

    from gqcar.chain import body_state_space, suspension_swap
    from gqcar.params import paper_baseline

    spec = importlib.util.spec_from_file_location(
        "_synthetic_car", Path(__file__).with_name("test_receptance.py")
    )
    syn = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(syn)
    model = syn.paper_body_model(seed=1)[1]
    body = body_state_space(model)
    assert body.D is None
    car = paper_baseline()
    five = (body.A, body.B, body.Cx, body.Cx @ body.A, body.Cx @ body.B)
    s = 2j * np.pi * np.array([0.5, 2.0, 12.0])
    want = suspension_swap(body, car.test, car.suspension).frequency_response(s)
    got = suspension_swap(five, car.test, car.suspension).frequency_response(s)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


# ------------------------------------------------------------------ expfit: outcomes of 'auto'


def test_auto_order_with_no_admissible_order_says_so():
    """A one-sample spike in noise has no mode: every order is refused, order 1 is returned.

    The data hold no oscillation (a unit spike at t = 0, then noise of 1e-3), so no stable
    pair with 0 < omega < pi/T exists for the Appendix B estimate, and any pair that fits
    the spike decays within a sample (DECAY_UNRESOLVED): the search stops, the order-1 fit
    is returned, marked inadmissible, and the first warning says why.
    """
    import expfit

    t = np.arange(100) * 0.01
    Y = 1e-3 * np.random.default_rng(0).normal(size=(3, 100))
    Y[:, 0] += 1.0
    f = expfit.fit(t, Y, "auto", max_pairs=3)
    assert f.n_pairs == 1 and not f.admissible
    assert f.warnings[0] == "no order was admissible; the order-1 fit is returned"
    assert not any(r["admissible"] for r in f.order_selection)
    assert [r["chosen"] for r in f.order_selection].count(True) == 1
    assert f.order_selection[0]["chosen"] and f.order_selection[0]["verdict"].startswith("rejected")
    assert "admissible orders []" in f.info["order_selection"]


# ------------------------------------------------------------ benchmarks/mutation_check.py


def test_mutation_check_sites_follow_its_documented_operators(tmp_path, capsys, monkeypatch):
    """On ``return x * 2.0 + 1`` the operators listed in its docstring give exactly five sites.

    return -> None; Add -> Sub; Mult -> Div; 2.0 -> 4.0 (floats doubled); 1 -> 2 (ints + 1).
    The docstring and ``x`` (a name) are not mutated; ``--list`` runs nothing.
    """
    import ast
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "mutation_check.py"
    spec = importlib.util.spec_from_file_location("_mutation_check", path)
    mc = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "_mutation_check", mc)  # its dataclass looks itself up
    spec.loader.exec_module(mc)

    source = '"""Doc."""\n\n\ndef f(x):\n    """Doc."""\n    return x * 2.0 + 1\n'
    (tmp_path / "m.py").write_text(source)
    assert mc.main(["m.py", "none.py", "--tree", str(tmp_path), "--list"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "m.py: 5 mutation sites, running 5"
    tree = ast.parse((tmp_path / "m.py").read_text())
    bodies = sorted(ast.unparse(mc._apply(tree, i)).splitlines()[-1].strip() for i in range(5))
    assert bodies == sorted(
        ["return None", "return x * 2.0 - 1", "return x / 2.0 + 1", "return x * 4.0 + 1",
         "return x * 2.0 + 2"]
    )  # fmt: skip


def _three_scales() -> tuple[StateSpace, np.ndarray]:
    """Three decoupled first-order modes of very different gains, and their Hankel
    singular values computed independently: ``sqrt(eig(Wc Wo))`` from scipy's Lyapunov
    solver (not the square-root method of the module)."""
    import scipy.linalg

    A = np.diag([-1.0, -10.0, -100.0])
    B = np.array([[1.0], [1e-2], [1e-4]])
    C = 1e3 * B.T  # sigma_1 far from 1: a threshold must scale with it
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    hsv = np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo))))[::-1]
    return StateSpace(A, B, C, np.zeros((1, 1))), hsv


def test_hankel_singular_values_of_three_scales_and_of_no_state():
    """The square-root method agrees with the Lyapunov route to rounding of each value
    (about eps sigma_1 each); a system without states has
    none (reduction.py line 162 returned one zero when mutated)."""
    from gqcar.lti.reduction import hankel_singular_values

    sys, hsv = _three_scales()
    # both routes round at about eps sigma_1 (1e-13 absolute here)
    np.testing.assert_allclose(hankel_singular_values(sys), hsv, rtol=1e-9, atol=1e-12)
    static = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.eye(1))
    assert hankel_singular_values(static).shape == (0,)


def test_minimal_realisation_keeps_the_states_above_tol_times_the_largest():
    """``minimal_realisation(sys, tol)`` keeps sigma_i > tol sigma_1.  With sigma ~ (500,
    3e-3, 3e-8) and tol between sigma_3 / sigma_1 and sigma_3 / sigma_2, two states stay;
    a threshold relative to sigma_2 (reduction.py line 281 mutated) would keep three.
    Balanced truncation to the kept states errs by at most 2 sigma_3 (the bound)."""
    from gqcar.lti.reduction import balancing_projection, minimal_realisation

    sys, hsv = _three_scales()
    r2, r3 = hsv[1] / hsv[0], hsv[2] / hsv[0]
    tol = np.sqrt(r3 * (hsv[2] / hsv[1]))
    assert r3 < tol < min(r2, hsv[2] / hsv[1])
    red = minimal_realisation(sys, tol)
    assert red.n_states == 2
    s = 1j * np.geomspace(1e-2, 1e4, 50)
    err = np.abs(red.frequency_response(s) - sys.frequency_response(s)).max()
    assert err <= 2 * hsv[2] * (1 + 1e-3)  # the bound, to the rounding of sigma_3
    # asking for all three at a relative tolerance above sigma_3 / sigma_1 says how many
    # are numerically significant: two (reduction.py line 199)
    with pytest.raises(ValueError, match=r"numerically minimal order 2 "):
        balancing_projection(sys, 3, rtol=tol)
