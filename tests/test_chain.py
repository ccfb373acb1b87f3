"""The chain H -> Hf -> Hn -> G (eq. 12-25): state space vs the paper's formulas vs exact physics.

The central check: G from the fitted (here: exact) modal model of the body on
the *test* suspension equals the G of the synthetic full system assembled
directly with the *new* suspension, unsprung masses and tyres.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from expfit._numerics import numerics
from gqcar.chain import (
    BodyMatrices,
    body_state_space,
    chain_frequency_response,
    chain_matrices,
    dc_gain,
    ground_to_body,
    ground_to_body_hn,
    suspension_swap,
    transfer_at,
)
from gqcar.params import Axles, Suspension, Unsprung, paper_baseline
from gqcar.receptance import receptance_frequency_response

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

S = 1j * np.concatenate([[0.0], np.geomspace(0.1, 600.0, 80)])


def exact_chain(body: dict, car, s: np.ndarray, stage: str) -> np.ndarray:
    """Hf, Hn or G of the synthetic full system, assembled and solved directly."""
    M, Cb, E, n = body["M"], body["Cb"], body["E"], body["n"]
    kn = car.suspension.stiffness_N_per_m.per_corner()
    cn = car.suspension.damping_Ns_per_m.per_corner()
    K, C = syn.with_suspension(body, kn, cn)
    out = []
    if stage in ("Hf", "Hn"):
        for sk in s:
            Z = K + sk * C + sk**2 * M
            rhs = E if stage == "Hf" else E @ np.diag(kn + sk * cn)
            out.append(E.T @ np.linalg.solve(Z, rhs))
        return np.stack(out)
    mu = car.unsprung.mass_kg.per_corner()
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    Mf = np.block([[M, np.zeros((n, 4))], [np.zeros((4, n)), np.diag(mu)]])
    Kf = np.block([[K, -E @ np.diag(kn)], [-np.diag(kn) @ E.T, np.diag(kn + kt)]])
    Cf = np.block(
        [[Cb + E @ np.diag(cn) @ E.T, -E @ np.diag(cn)], [-np.diag(cn) @ E.T, np.diag(cn + ct)]]
    )
    for sk in s:
        rhs = np.vstack([np.zeros((n, 4)), np.diag(kt + sk * ct)])
        q = np.linalg.solve(Kf + sk * Cf + sk**2 * Mf, rhs)
        out.append(q[:4])
    return np.stack(out)


@pytest.fixture(scope="module")
def setup():
    body, model = syn.paper_body_model(seed=1)
    return body, model, paper_baseline()


@pytest.mark.parametrize("stage", ["Hf", "Hn", "G"])
def test_frequency_chain_equals_exact_physics(setup, stage):
    body, model, car = setup
    ref = exact_chain(body, car, S, stage)
    got = chain_frequency_response(model, car, S, stage=stage)
    assert syn.relative_error(got, ref) < 1e-8


def test_state_space_G_equals_exact_physics(setup):
    body, model, car = setup
    G = ground_to_body(model, car)
    assert G.n_inputs == 4 and G.n_outputs == 4
    assert G.n_states == 8 * model.n_pairs + 8
    assert np.all(G.D == 0.0)
    assert syn.relative_error(G.frequency_response(S), exact_chain(body, car, S, "G")) < 1e-8
    np.testing.assert_allclose(
        G.dcgain(), exact_chain(body, car, [0.0], "G")[0].real, rtol=1e-8, atol=1e-10
    )
    assert np.all(np.real(G.poles()) < 0)
    # lifting all four wheels by 1 m lifts the (free-free) body by 1 m
    np.testing.assert_allclose(G.dcgain().sum(axis=1), np.ones(4), rtol=1e-10)


@pytest.mark.parametrize("rank_rtol", [None, 1e-10])
@pytest.mark.parametrize("variant", ["exact", "reldeg1"])
def test_state_space_chain_equals_frequency_chain(setup, variant, rank_rtol):
    _, model, car = setup
    if variant == "reldeg1":
        model = syn.relative_degree_one(model)
    body = body_state_space(model, rank_rtol=rank_rtol)
    if variant == "reldeg1":
        assert np.abs(body.Dv).max() > 0  # the damper loop is algebraic here
    s = np.concatenate([S, syn.S_OFF])
    for stage, ss in [
        ("Hf", suspension_swap(body, car.test, car.suspension)),
        ("Hn", ground_to_body_hn(body, car.test, car.suspension)),
        ("G", ground_to_body(body, car)),
    ]:
        ref = chain_frequency_response(model, car, s, stage=stage)
        assert syn.relative_error(ss.frequency_response(s), ref) < 1e-9, stage
    assert np.array_equal(
        ground_to_body(model, car, unsprung=False).A,
        ground_to_body_hn(model, car.test, car.suspension).A,
    )


def test_same_suspension_gives_H(setup):
    _, model, car = setup
    same = car.replace(suspension=car.test)
    H = receptance_frequency_response(model, S)
    assert syn.relative_error(chain_frequency_response(model, same, S, "Hf"), H) < 1e-12
    Hf = suspension_swap(model, car.test, car.test)
    assert syn.relative_error(Hf.frequency_response(S), H) < 1e-9


def test_rigid_tyre_gives_Hn(setup):
    """Eq. (25) check: zero tyre compliance -> A = 0, B = -I and G = Hn."""
    _, model, car = setup

    def rigid(kt):
        return car.replace(
            unsprung=Unsprung(
                car.unsprung.mass_kg, Axles(kt, kt), car.unsprung.tyre_damping_Ns_per_m
            )
        )

    Hn = chain_frequency_response(model, car, S, "Hn")
    assert syn.relative_error(chain_frequency_response(model, rigid(1e15), S, "G"), Hn) < 1e-7
    G = ground_to_body(model, rigid(1e13))
    assert syn.relative_error(G.frequency_response(S[:60]), Hn[:60]) < 1e-6


def test_unconstrained_model_refused_by_state_space(setup):
    _, model, car = setup
    mu = syn.unconstrained(model)
    for call in (
        lambda: ground_to_body(mu, car),
        lambda: suspension_swap(mu, car.test, car.suspension),
        lambda: body_state_space(mu),
    ):
        with pytest.raises(ValueError, match="frequency-domain chain"):
            call()
    G = chain_frequency_response(mu, car, S, "G")
    assert np.all(np.isfinite(G))
    # the perturbation shows up (it is not silently dropped)
    assert syn.relative_error(G, chain_frequency_response(model, car, S, "G")) > 1e-3


def test_body_inputs(setup):
    """A ModalModel, BodyMatrices or 8-output StateSpace are accepted; anything else is not."""
    _, model, car = setup
    b = body_state_space(model)
    assert isinstance(b, BodyMatrices)
    ref = ground_to_body(model, car).frequency_response(S[:5])
    assert np.array_equal(ground_to_body(b, car).frequency_response(S[:5]), ref)
    with pytest.raises(TypeError):
        ground_to_body(object(), car)  # type: ignore[arg-type]


# ------------------------------------------------------------------- gradients


def _per_corner(front, rear):
    return jnp.stack([front, front, rear, rear])


def _params(car):
    return {
        "k_old": car.test.stiffness_N_per_m,
        "c_old": car.test.damping_Ns_per_m,
        "k_new": car.suspension.stiffness_N_per_m,
        "c_new": car.suspension.damping_Ns_per_m,
        "m_u": car.unsprung.mass_kg,
        "k_t": car.unsprung.tyre_stiffness_N_per_m,
        "c_t": car.unsprung.tyre_damping_Ns_per_m,
    }


@pytest.mark.parametrize("name", ["k_new", "c_new", "m_u"])
def test_gradients_match_finite_differences(setup, name):
    _, model, car = setup
    body = tuple(body_state_space(model))
    params = _params(car)
    base = {k: (v.front, v.rear) for k, v in params.items()}
    w = 2 * np.pi * 2.0

    def mats(front):
        args = {k: _per_corner(jnp.asarray(f), jnp.asarray(r)) for k, (f, r) in base.items()}
        args[name] = _per_corner(front, jnp.asarray(base[name][1]))
        return chain_matrices(body, **args)

    def dc11(front):
        return dc_gain(mats(front))[0, 0]

    def mag11(front):
        return jnp.abs(transfer_at(mats(front), 1j * w)[0, 0])

    x0 = float(base[name][0])
    h = 1e-4 * x0
    with numerics():
        for fun in (dc11, mag11):
            f = jax.jit(fun)
            g = float(jax.jit(jax.grad(fun))(jnp.asarray(x0)))
            fd = (float(f(jnp.asarray(x0 + h))) - float(f(jnp.asarray(x0 - h)))) / (2 * h)
            if fun is dc11 and name in ("c_new", "m_u"):
                # dampers and masses carry no static load: the DC gain ignores them
                assert abs(g) < 1e-12 * abs(float(f(jnp.asarray(x0)))) / x0
            else:
                assert abs(g - fd) <= 1e-6 * abs(fd)
                assert abs(fd) > 1e-6 * abs(float(f(jnp.asarray(x0)))) / x0

    # the jnp assembly agrees with the numpy-facing wrapper
    ss = ground_to_body(model, car)
    with numerics():
        A = np.asarray(mats(jnp.asarray(x0))[0])
    np.testing.assert_allclose(A, ss.A, rtol=1e-13, atol=1e-9)


def test_gradient_stiffness_nonzero(setup):
    """The DC gain of G_11 does depend on the front stiffness (a warping body)."""
    _, model, car = setup
    stiffer = car.replace(
        suspension=Suspension(
            car.suspension.stiffness_N_per_m.scaled(1.5, 1.0), car.suspension.damping_Ns_per_m
        )
    )
    a = ground_to_body(model, car).dcgain()[0, 0]
    b = ground_to_body(model, stiffer).dcgain()[0, 0]
    assert abs(a - b) > 1e-6
