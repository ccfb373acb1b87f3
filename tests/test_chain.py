"""The chain H -> Hf -> Hn -> G (eq. 12-25): state space vs the paper's formulas vs exact physics.

The central check: G from the fitted (here: exact) modal model of the body on
the *test* suspension equals the G of the synthetic full system assembled
directly with the *new* suspension, unsprung masses and tyres.  With a static
compliance D the synthetic system gets a massless attachment node behind a
multi-port spring of compliance D at each body point (so that its receptance is
exactly modal + D), and the suspension swap acts at those nodes, as eq. (12-18)
prescribe; it is solved by nodal analysis at each s and integrated in time.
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
    OUTPUT_GROUPS,
    BodyMatrices,
    ImproperChainError,
    VehicleStateSpace,
    body_state_space,
    chain_frequency_response,
    chain_matrices,
    dc_gain,
    ground_to_body,
    ground_to_body_hn,
    maxwell_poles,
    suspension_swap,
    transfer_at,
    vehicle_outputs,
    vehicle_state_space,
)
from gqcar.params import Axles, Suspension, Unsprung, paper_baseline
from gqcar.receptance import receptance_frequency_response

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

S = 1j * np.concatenate([[0.0], np.geomspace(0.1, 600.0, 80)])


def exact_chain(body: dict, car, s: np.ndarray, stage: str, Dc: np.ndarray | None = None):
    """Hf, Hn, G (or "Xu", the unsprung displacements) of the synthetic full system, nodal analysis.

    ``Dc``: a static compliance [point, excited] in series between the body points
    and massless attachment nodes y, where forces act, displacements are
    measured and the suspension is swapped (the test suspension stays on the body).
    """
    fc = syn.full_car_matrices(body, car, Dc)
    Mq, Kq, Cq, Ey, nq = (fc[k] for k in ("Mq", "Kq", "Cq", "Ey", "nq"))
    kn, cn, kt, ct, Z = fc["kn"], fc["cn"], fc["kt"], fc["ct"], np.zeros
    if stage in ("Hf", "Hn"):
        return np.stack(
            [
                Ey.T
                @ np.linalg.solve(
                    Kq + sk * Cq + sk**2 * Mq, Ey if stage == "Hf" else Ey @ np.diag(kn + sk * cn)
                )
                for sk in s
            ]
        )
    Mf, Kf, Cf = fc["Mf"], fc["Kf"], fc["Cf"]
    out = []
    for sk in s:
        rhs = np.vstack([Z((nq, 4)), np.diag(kt + sk * ct)])
        q = np.linalg.solve(Kf + sk * Cf + sk**2 * Mf, rhs)
        out.append(q[nq:] if stage == "Xu" else Ey.T @ q[:nq])
    return np.stack(out)


def _car_with_damping(car, front: float, rear: float):
    return car.replace(
        suspension=Suspension(car.suspension.stiffness_N_per_m, Axles(float(front), float(rear)))
    )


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
@pytest.mark.parametrize("variant", ["exact", "reldeg1", "static", "static_reldeg1"])
def test_state_space_chain_equals_frequency_chain(setup, variant, rank_rtol):
    _, model, car = setup
    if "reldeg1" in variant:
        model = syn.relative_degree_one(model)
    if "static" in variant:
        model = syn.unconstrained(model)
    body = body_state_space(model, rank_rtol=rank_rtol)
    if variant == "reldeg1":
        assert np.abs(body.Cx @ body.B).max() > 0  # the damper loop is algebraic here
    assert (body.D is not None) == ("static" in variant)
    s = np.concatenate([S, syn.S_OFF])
    n_body = body.A.shape[0]
    n_maxwell = 4 if "static" in variant else 0  # every corner's damping changes
    for stage, ss in [
        ("Hf", suspension_swap(body, car.test, car.suspension)),
        ("Hn", ground_to_body_hn(body, car.test, car.suspension)),
        ("G", ground_to_body(body, car)),
    ]:
        ref = chain_frequency_response(model, car, s, stage=stage)
        got = ss.frequency_response(s)
        # Hn with D has a feedthrough Cn/dC (up to 76 here) against |Hn| ~ 1e-3 at
        # some frequencies: compare relative to max(|Hn(s)|, |Hn(inf)|) there
        scale = np.maximum(np.abs(ref).reshape(s.size, -1).max(1), np.abs(ss.D).max())
        err = np.abs(got - ref).reshape(s.size, -1).max(1) / scale
        assert err.max() < 1e-9, (stage, err.max())
        assert ss.n_states == n_body + n_maxwell + (8 if stage == "G" else 0), stage
    assert np.array_equal(
        ground_to_body(model, car, unsprung=False).A,
        ground_to_body_hn(model, car.test, car.suspension).A,
    )


@pytest.mark.parametrize("dampers", ["new", "same", "mixed"])
def test_static_compliance_chain_equals_exact_physics(setup, dampers):
    """Maxwell elements: the chain with D equals nodal analysis of body + compliance + wheels."""
    body, model, car = setup
    Dc = syn.static_compliance()
    md = syn.unconstrained(model)
    np.testing.assert_array_equal(md.static_compliance_m_per_N.T, Dc)
    co = car.test.damping_Ns_per_m
    if dampers == "same":
        car = _car_with_damping(car, co.front, co.rear)  # dC = 0: no Maxwell state
    elif dampers == "mixed":
        car = _car_with_damping(car, co.front, 1.5 * co.rear)
    n_active = {"new": 4, "same": 0, "mixed": 2}[dampers]
    s = np.concatenate([S, syn.S_OFF])
    G = ground_to_body(md, car)
    assert G.n_states == 8 * md.n_pairs + n_active + 8
    assert maxwell_poles(md, car).size == n_active
    ref = exact_chain(body, car, s, "G", Dc)
    assert syn.relative_error(G.frequency_response(s), ref) < 1e-9
    assert syn.relative_error(chain_frequency_response(md, car, s, "G"), ref) < 1e-9
    Hf = suspension_swap(md, car.test, car.suspension)
    assert syn.relative_error(Hf.frequency_response(s), exact_chain(body, car, s, "Hf", Dc)) < 1e-9
    assert np.all(np.real(G.poles()) < 0)
    if dampers == "new":
        # a proper Hn with a feedthrough Cn/dC (the Maxwell element at high frequency)
        Hn = ground_to_body_hn(md, car.test, car.suspension)
        hn_ref = exact_chain(body, car, s, "Hn", Dc)
        scale = np.maximum(np.abs(hn_ref).reshape(s.size, -1).max(1), np.abs(Hn.D).max())
        assert (
            np.abs(Hn.frequency_response(s) - hn_ref).reshape(s.size, -1).max(1) / scale
        ).max() < 1e-9
        # the fast real poles of G are near the Maxwell poles -(1 + dK D)/(dC D) (rigid body)
        fast = np.sort(G.poles().real[np.abs(G.poles()) > 5e3])
        np.testing.assert_allclose(fast, maxwell_poles(md, car), rtol=0.05)
    else:
        # a displacement through an unchanged damper into a compliance: Hn ~ D Cn s
        with pytest.raises(ImproperChainError, match="Hn is improper"):
            ground_to_body_hn(md, car.test, car.suspension)
        # ... while G is proper, with a feedthrough from the compliance
        assert np.abs(G.D).max() > 0


def test_static_compliance_time_domain(setup):
    """The step-like response of G_11 with D against an implicit integration of the nodal model."""
    import scipy.integrate
    import scipy.signal

    body, model, car = setup
    Dc = syn.static_compliance()
    md = syn.unconstrained(model)
    M, E, n = body["M"], body["E"], body["n"]
    ko, co = car.test.stiffness_N_per_m.per_corner(), car.test.damping_Ns_per_m.per_corner()
    kn, cn = (
        car.suspension.stiffness_N_per_m.per_corner(),
        car.suspension.damping_Ns_per_m.per_corner(),
    )
    mu = car.unsprung.mass_kg.per_corner()
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    K, C = syn.with_suspension(body, ko, co)
    KD = np.linalg.solve(Dc, np.eye(4))
    tau = 0.02

    def u(t):  # smooth rise to 1 m under FL
        return 1.0 - np.exp(-((t / tau) ** 2))

    def du(t):
        return 2.0 * t / tau**2 * np.exp(-((t / tau) ** 2))

    e0 = np.eye(4)[0]

    def rhs(t, w):
        q, dq, y, xu, dxu = np.split(w, np.cumsum([n, n, 4, 4]))
        ddq = np.linalg.solve(M, -(K + E @ KD @ E.T) @ q - C @ dq + E @ KD @ y)
        # the massless node: (Cn - Co) y' = K_D (q_B - y) - (Kn - Ko) y + Kn x_u + Cn x_u'
        dy = (KD @ (E.T @ q - y) - (kn - ko) * y + kn * xu + cn * dxu) / (cn - co)
        ddxu = (
            kn * (y - xu) + cn * (dy - dxu) + kt * (e0 * u(t) - xu) + ct * (e0 * du(t) - dxu)
        ) / mu
        return np.concatenate([dq, ddq, dy, dxu, ddxu])

    t = np.linspace(0.0, 0.6, 601)
    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, t[-1]), np.zeros(2 * n + 12), method="Radau", t_eval=t, rtol=1e-10, atol=1e-13
    )
    assert sol.success
    y_exact = sol.y[2 * n : 2 * n + 4]  # the nodes are the measured body points
    G = ground_to_body(md, car)
    tf = np.linspace(0.0, 0.6, 60001)  # lsim's first-order hold on a fine grid: O(h^2)
    _, yf, _ = scipy.signal.lsim((G.A, G.B[:, :1], G.C, G.D[:, :1]), u(tf), tf)
    y_ss = yf[::100].T
    assert np.abs(y_ss - y_exact).max() < 1e-6 * np.abs(y_exact).max()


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


def test_body_inputs(setup):
    """A ModalModel, BodyMatrices or 8-output StateSpace are accepted; anything else is not."""
    _, model, car = setup
    b = body_state_space(model)
    assert isinstance(b, BodyMatrices)
    ref = ground_to_body(model, car).frequency_response(S[:5])
    assert np.array_equal(ground_to_body(b, car).frequency_response(S[:5]), ref)
    with pytest.raises(TypeError, match="expected a ModalModel, BodyMatrices or StateSpace"):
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


@pytest.mark.parametrize("static", [False, True])
@pytest.mark.parametrize("name", ["k_new", "c_new", "m_u", "k_t"])
def test_gradients_match_finite_differences(setup, name, static):
    _, model, car = setup
    if static:
        model = syn.unconstrained(model)
    body = tuple(body_state_space(model))
    assert (body[3] is not None) == static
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
                # central differences with h = 1e-4 x: truncation ~1e-8 relative
                assert abs(g - fd) <= 1e-6 * abs(fd), (fun.__name__, g, fd)
                assert abs(fd) > 1e-6 * abs(float(f(jnp.asarray(x0)))) / x0

    # the jnp assembly agrees with the numpy-facing wrapper
    ss = ground_to_body(model, car)
    with numerics():
        A = np.asarray(mats(jnp.asarray(x0))[0])
    np.testing.assert_allclose(A, ss.A, rtol=1e-13, atol=1e-9 * np.abs(ss.A).max())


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


# ------------------------------------------------------------ vehicle outputs


@pytest.mark.parametrize("variant", ["exact", "static", "static_mixed"])
def test_vehicle_outputs_equal_exact_physics(setup, variant):
    body, model, car = setup
    Dc = None
    if variant != "exact":
        Dc = syn.static_compliance()
        model = syn.unconstrained(model)
    if variant == "static_mixed":
        co, cn = car.test.damping_Ns_per_m, car.suspension.damping_Ns_per_m
        car = _car_with_damping(car, co.front, cn.rear)
    s = S[1:]
    X = exact_chain(body, car, s, "G", Dc)
    Xu = exact_chain(body, car, s, "Xu", Dc)
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    eye = np.eye(4)[None]
    expect = {
        "body_displacement": X,
        "body_velocity": s[:, None, None] * X,
        "body_acceleration": s[:, None, None] ** 2 * X,
        "unsprung_displacement": Xu,
        "tyre_deflection": Xu - eye,
        "tyre_load": (kt[None, :] + ct[None, :] * s[:, None])[:, :, None] * (eye - Xu),
        "suspension_travel": X - Xu,
    }
    for src in (model, body_state_space(model)):
        out = vehicle_outputs(src, car, s)
        for name, ref in expect.items():
            assert syn.relative_error(getattr(out, name), ref) < 1e-9, name
    if Dc is not None:
        return
    # static check (D = 0: the free-free body on springs): lifting the ground by 1 m
    # lifts the wheels by 1 m, no static tyre load.  (With D the removed test springs
    # act at the nodes, not at the body points: the swap is not a pure lift.)
    zero = vehicle_outputs(model, car, [0.0])
    np.testing.assert_allclose(zero.unsprung_displacement[0].real.sum(axis=1), 1.0, rtol=1e-10)
    assert np.abs(zero.tyre_load[0].sum(axis=1)).max() < 1e-9 * kt.max()


@pytest.mark.parametrize("variant", ["exact", "reldeg1", "static", "static_mixed"])
def test_vehicle_state_space_equals_frequency_outputs(setup, variant):
    _, model, car = setup
    if variant == "reldeg1":
        model = syn.relative_degree_one(model)
    if variant.startswith("static"):
        model = syn.unconstrained(model)
    if variant == "static_mixed":
        co, cn = car.test.damping_Ns_per_m, car.suspension.damping_Ns_per_m
        car = _car_with_damping(car, co.front, cn.rear)
    vs = vehicle_state_space(model, car)
    assert isinstance(vs, VehicleStateSpace)
    G = ground_to_body(model, car)
    assert vs.n_states == G.n_states
    f = np.geomspace(0.4, 100.0, 120)  # the ISO 2631 W_k band
    s = 2j * np.pi * f
    ref = vehicle_outputs(model, car, s)
    got = vs.frequency_response(s)
    left = {"body_acceleration"} if variant == "static_mixed" else set()
    assert set(vs.groups) == set(OUTPUT_GROUPS) - left
    for name in vs.groups:
        r = getattr(ref, name)
        if name == "body_acceleration":
            # its feedthrough (~1e9 (m/s^2)/m with D) cancels against the dynamic part:
            # accurate relative to the band maximum, not pointwise at 0.4 Hz
            assert np.abs(got[name] - r).max() < 1e-8 * np.abs(r).max(), name
        else:
            assert syn.relative_error(got[name], r) < 1e-9, name
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    np.testing.assert_array_equal(vs.D1[vs.groups["tyre_load"]], np.diag(ct))
    with pytest.raises(ImproperChainError, match="input-derivative"):
        vs.group("tyre_load")
    disp = vs.group("body_displacement")
    assert syn.relative_error(disp.frequency_response(s), G.frequency_response(s)) < 1e-9
    if variant == "static_mixed":
        assert "body_acceleration" in vs.left_out
        with pytest.raises(KeyError, match="improper"):
            vs.group("body_acceleration")


@pytest.mark.parametrize("seed", range(4))
def test_random_models_state_space_equals_frequency_chain(seed):
    """Random residues (not reciprocal), D or none, random cars (seed 3: dC = 0 at the front)."""
    from gqcar.modal import ModalModel

    rng = np.random.default_rng(100 + seed)
    j = 3
    sigma = rng.uniform(1.0, 8.0, j)
    omega = rng.uniform(8.0, 60.0, j)
    res = 1e-6 * (rng.normal(size=(4, 4, j)) + 1j * rng.normal(size=(4, 4, j)))
    # without D these residues give relative degree one (sum Re r != 0)
    D = syn.static_compliance(seed) if seed % 2 else None
    model = ModalModel(sigma, omega, res, D)
    car = paper_baseline()
    ko, co = car.test.stiffness_N_per_m, car.test.damping_Ns_per_m
    front = co.front if seed == 3 else co.front * rng.uniform(1.1, 2.0)
    car = car.replace(
        suspension=Suspension(
            Axles(ko.front * rng.uniform(0.8, 1.2), ko.rear * rng.uniform(0.8, 1.2)),
            Axles(front, co.rear * rng.uniform(1.1, 2.0)),
        )
    )
    s = np.concatenate([S, syn.S_OFF])
    for stage, ss in [
        ("Hf", suspension_swap(model, car.test, car.suspension)),
        ("G", ground_to_body(model, car)),
    ]:
        ref = chain_frequency_response(model, car, s, stage=stage)
        assert syn.relative_error(ss.frequency_response(s), ref) < 1e-9, stage
    vs = vehicle_state_space(model, car)
    out = vehicle_outputs(model, car, s[1:])
    got = vs.frequency_response(s[1:])
    for name in ("body_displacement", "unsprung_displacement", "tyre_load", "suspension_travel"):
        assert syn.relative_error(got[name], getattr(out, name)) < 1e-9, name
