"""Vehicle outputs from the ground inputs (gqcar.ride.response, eq. 12-25 pointwise).

Expected values: (1) gqcar.chain.chain_frequency_response (the chain's own
formulas, for G); (2) the reference vehicle's full car (frame + 4 unsprung
masses) assembled and solved directly in this file for every output; (3) a
body made of four independent masses on the test springs, whose generalized
outputs must equal the classic quarter car's closed forms; (4) DC limits.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla

from expfit._numerics import numerics
from gqcar.chain import chain_frequency_response
from gqcar.params import paper_baseline
from gqcar.quarter_car import QuarterCar
from gqcar.reference import fox_like
from gqcar.ride.response import (
    CornerParameters,
    outputs_from_receptance,
    quarter_car_outputs,
    vehicle_outputs,
)

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

S = 2j * np.pi * np.geomspace(0.05, 200.0, 120)


def _np(outputs):
    return {k: np.asarray(v) for k, v in outputs._asdict().items()}


def test_body_displacement_equals_chain_G():
    _, model = syn.paper_body_model(seed=1)
    car = paper_baseline()
    with numerics():
        got = _np(vehicle_outputs(model, car.corner_arrays(), S))
    ref = chain_frequency_response(model, car, S, stage="G")
    assert syn.relative_error(got["body_displacement"], ref) < 1e-10


def _full_car_outputs(ref, car, s):
    """Every output of the reference full car, solved directly (no chain formulas)."""
    n = ref.n_dofs
    kn = car.suspension.stiffness_N_per_m.per_corner()
    cn = car.suspension.damping_Ns_per_m.per_corner()
    mu = car.unsprung.mass_kg.per_corner()
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
    L = np.zeros((n + 4, 4))  # suspension stretch = w_B - z_u
    L[list(ref.b_dofs), range(4)] = 1.0
    L[n + np.arange(4), range(4)] = -1.0
    M = sla.block_diag(ref.M, np.diag(mu))
    K = sla.block_diag(ref.K, np.diag(kt)) + (L * kn) @ L.T
    C = sla.block_diag(ref.C, np.diag(ct)) + (L * cn) @ L.T
    out = {k: [] for k in ("x", "xu")}
    for sk in s:
        rhs = np.zeros((n + 4, 4), dtype=complex)
        rhs[n + np.arange(4), range(4)] = kt + sk * ct  # ground displacement under each tyre
        q = np.linalg.solve(K + sk * C + sk**2 * M, rhs)
        out["x"].append(q[list(ref.b_dofs)])
        out["xu"].append(q[n:])
    x, xu = np.stack(out["x"]), np.stack(out["xu"])
    eye = np.eye(4)
    dt = (kt + s[:, None] * ct)[:, :, None]
    return {
        "body_displacement": x,
        "body_acceleration": s[:, None, None] ** 2 * x,
        "unsprung_displacement": xu,
        "tyre_deflection": eye - xu,
        "tyre_load": dt * (eye - xu),
        "suspension_travel": x - xu,
    }


def test_every_output_equals_reference_full_car():
    ref = fox_like()
    car = paper_baseline()
    H = ref.receptance(S)  # exact body on the test suspension
    with numerics():
        got = _np(outputs_from_receptance(H, car.corner_arrays(), S))
    exact = _full_car_outputs(ref, car, S)
    # the reference's accuracy floor is ~2e-11 relative (cond(K + Ks) ~ 3e6)
    for name, val in exact.items():
        assert syn.relative_error(got[name], val) < 1e-9, name


def _decoupled_receptance(m_s, k, c, s):
    """Four independent masses on the test springs: H = diag(1 / (m s^2 + c s + k))."""
    return np.stack([np.diag(1.0 / (m_s * sk**2 + c * sk + k)) for sk in s])


def test_decoupled_body_is_four_quarter_cars():
    car = paper_baseline()
    p = car.corner_arrays()
    m_s = np.array([130.0, 131.0, 145.0, 146.0])
    H = _decoupled_receptance(m_s, p.k_old, p.c_old, S)
    with numerics():
        gen = _np(outputs_from_receptance(H, p, S))
        qc = _np(quarter_car_outputs(m_s, p, S))
    # tyre deflection, tyre load and travel are differences of nearly equal terms at low
    # frequency (|1 - x_u| ~ 7e-5 at 0.05 Hz): 4 of the 16 digits go to the cancellation
    tol = {"tyre_deflection": 1e-10, "tyre_load": 1e-10, "suspension_travel": 1e-10}
    for name in gen:
        diag = np.diagonal(gen[name], axis1=-2, axis2=-1)
        off = gen[name] - np.einsum("kp,pq->kpq", diag, np.eye(4))
        assert syn.relative_error(diag, qc[name]) < tol.get(name, 1e-12), name
        assert np.abs(off).max() <= 1e-12 * np.abs(diag).max(), name
    # and the quarter car's closed form equals gqcar.quarter_car's state space (FL)
    q = QuarterCar.from_car(car, "FL", sprung_mass_kg=m_s[0])
    xs = q.state_space().frequency_response(S)[:, 0, 0]
    # the state-space solve (sI - A)^-1 at 200 Hz, where |X_s/U| ~ 4e-6, leaves ~1e-11
    assert syn.relative_error(qc["body_displacement"][:, 0], xs) < 1e-10


def test_dc_limits():
    """At s = 0: the body and wheels follow a uniform lift; travel and tyre load vanish."""
    ref = fox_like()
    car = paper_baseline()
    s0 = np.array([0.0j])
    with numerics():
        o = _np(outputs_from_receptance(ref.receptance(s0), car.corner_arrays(), s0))
    ones = np.ones(4)
    np.testing.assert_allclose(o["body_displacement"][0].real @ ones, ones, rtol=1e-9)
    np.testing.assert_allclose(o["unsprung_displacement"][0].real @ ones, ones, rtol=1e-9)
    assert np.abs(o["suspension_travel"][0] @ ones).max() < 1e-9
    assert np.abs(o["tyre_load"][0] @ ones).max() < 1e-9 * 250e3
    assert np.abs(o["body_acceleration"][0]).max() == 0.0


def test_differentiable_in_the_suspension():
    """d|a_FL(j w)|^2 / d c_new(FL) by jax.grad against a central difference."""
    ref = fox_like()
    car = paper_baseline()
    s = np.array([2j * np.pi * 2.0, 2j * np.pi * 11.0])
    H = ref.receptance(s)
    p0 = car.corner_arrays()

    def f(c_fl):
        c = jnp.asarray(p0.c_new).at[0].set(c_fl)
        p = CornerParameters(*p0[:3], c, *p0[4:])
        a = outputs_from_receptance(H, p, s).body_acceleration[:, 0, 0]
        return jnp.sum(jnp.abs(a) ** 2)

    with numerics():
        c = float(p0.c_new[0])
        g = float(jax.grad(f)(c))
        h = 1e-3 * c
        fd = (float(f(c + h)) - float(f(c - h))) / (2 * h)
    # central difference error ~ h^2 f''' / 6: below 1e-6 relative for h = 1e-3 c
    assert g == pytest.approx(fd, rel=1e-6)
