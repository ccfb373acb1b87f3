"""Ride metrics: frequency integration against closed forms, grid convergence, statics.

* The classic quarter car under white road *velocity* (one-sided PSD ``S_v``)
  has finite variances of the sprung-mass acceleration and the suspension
  travel, and, without a tyre dashpot, of the tyre load.  They are computed
  here independently from the Lyapunov equation ``A P + P A^T + B q B^T = 0``
  of the state space in relative coordinates (travel, tyre deflection,
  velocities), ``q = S_v / 2`` (two-sided white-noise intensity), and compared
  with the trapezoidal integration in ``ln f`` (:func:`gqcar.ride.metrics.log_grid`)
  of ``|T(j w)|^2 S_v / w^2`` built from :func:`quarter_car_outputs`.
* The RMS on the ISO band converges in the grid.
* The static loads of a rigid body with a known mass and centre of mass.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from expfit._numerics import numerics
from gqcar.params import Geometry, paper_baseline
from gqcar.ride.metrics import RoadSpec, log_grid, ride
from gqcar.ride.response import CornerParameters, quarter_car_outputs
from gqcar.ride.road import Coherence
from gqcar.ride.statics import GRAVITY_MPS2, mass_properties, rigid_jacobian

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

MS, MU, KS, KT, CS = 137.0, 45.0, 23.6e3, 250e3, 620.0
S_V = 1e-3  # one-sided PSD of the road velocity, (m/s)^2/Hz


def lyapunov_variances(ct: float) -> dict[str, float]:
    """Stationary variances from the Lyapunov equation (relative coordinates).

    z = [x_s - x_u, x_u - u, v_s, v_u], input w = u' (white):
        z1' = z3 - z4,  z2' = z4 - w,
        MS z3' = -KS z1 - CS (z3 - z4),
        MU z4' =  KS z1 + CS (z3 - z4) - KT z2 - ct (z4 - w).
    """
    A = np.array(
        [
            [0.0, 0.0, 1.0, -1.0],
            [0.0, 0.0, 0.0, 1.0],
            [-KS / MS, 0.0, -CS / MS, CS / MS],
            [KS / MU, -KT / MU, CS / MU, -(CS + ct) / MU],
        ]
    )
    B = np.array([[0.0], [-1.0], [0.0], [ct / MU]])
    P = sla.solve_continuous_lyapunov(A, -(S_V / 2.0) * (B @ B.T))
    acc = A[2]  # sprung acceleration = row 3 of A (no direct input)
    out = {"acc": acc @ P @ acc, "travel": P[0, 0]}
    if ct == 0.0:
        tyre = np.array([0.0, -KT, 0.0, 0.0])  # tyre force on the wheel = KT (u - x_u)
        out["tyre"] = tyre @ P @ tyre
    return out


def integrated_variances(ct: float) -> dict[str, float]:
    # the accelerance with a tyre dashpot tends to a constant: its PSD under white velocity
    # falls as f^-2, so the grid must reach 1e9 Hz for a 1e-9 tail; the low end 1e-5 Hz
    # leaves (1e-5)^3 of the integrand's f^3 rise; h = 0.005 in ln f
    n, w = log_grid((1e-5, 1e9), 6000)
    s = 2j * np.pi * n
    p = CornerParameters(*(np.full(4, x) for x in (KS, CS, KS, CS, MU, KT, ct)))
    with numerics():
        o = quarter_car_outputs(np.full(4, MS), p, s)
        T = {k: np.asarray(v)[:, 0] for k, v in o._asdict().items()}
    su = S_V / (2 * np.pi * n) ** 2  # displacement PSD of the white velocity

    def var(t):
        return float(np.sum(w * n * np.abs(t) ** 2 * su))

    out = {"acc": var(T["body_acceleration"]), "travel": var(T["suspension_travel"])}
    if ct == 0.0:
        out["tyre"] = var(T["tyre_load"])
    return out


@pytest.mark.parametrize("ct", [0.0, 50.0])
def test_quarter_car_white_velocity_variances(ct):
    exact = lyapunov_variances(ct)
    got = integrated_variances(ct)
    assert set(got) == set(exact)
    for k in exact:
        assert got[k] == pytest.approx(exact[k], rel=1e-6), k


def test_lyapunov_matches_classical_closed_forms():
    """The classical results for white road velocity of intensity q (no tyre dashpot):
    var(travel) = q (m_s + m_u) / (2 c_s),
    var(a_s) = q (k_s^2 (m_s + m_u) + c_s^2 k_t) / (2 c_s m_s^2)."""
    q = S_V / 2.0
    v = lyapunov_variances(0.0)
    assert v["travel"] == pytest.approx(q * (MS + MU) / (2 * CS), rel=1e-10)
    acc = q * (KS**2 * (MS + MU) + CS**2 * KT) / (2 * CS * MS**2)
    assert v["acc"] == pytest.approx(acc, rel=1e-10)


def _car():
    from gqcar.params import CarParameters

    base = paper_baseline()
    return CarParameters(base.test, base.suspension, base.unsprung, geometry=Geometry(2.2, 0.9))


@pytest.fixture(scope="module")
def model():
    return syn.paper_body_model(seed=1)[1]


def test_rms_converged_in_the_grid(model):
    car = _car()
    road = RoadSpec("C", Coherence.ISOTROPIC)
    a = ride(model, car, [10.0, 30.0], road, n_points=2001)
    b = ride(model, car, [10.0, 30.0], road, n_points=4001)
    for tag in ("generalized", "quarter_car"):
        for key, val in a.rms[tag].items():
            rel = np.abs(val / b.rms[tag][key] - 1.0).max()
            assert rel < 1e-6, (tag, key, rel)


def test_static_loads_of_a_rigid_body():
    """A rigid body with known mass and centre of mass on four springs (exact modal model).

    Expected loads from the equilibrium (3 equations) and the rigid body's
    compatibility (no warp: d_FL - d_FR - d_RL + d_RR = 0 with d = F / k),
    solved as one 4x4 system here -- not the code's J^T K J formulation.
    """
    geo = Geometry(2.4, 1.2)
    J = rigid_jacobian(geo)  # rows [1, y, -x]
    m, xc, yc, ixx, iyy = 520.0, 0.15, -0.03, 120.0, 430.0
    v = np.array([1.0, yc, -xc])
    M = m * np.outer(v, v) + np.diag([0.0, ixx, iyy])
    car = paper_baseline()
    k = car.test.stiffness_N_per_m.per_corner()
    c = car.test.damping_Ns_per_m.per_corner()
    model = syn.exact_modal_model(M, J.T @ (c[:, None] * J), J.T @ (k[:, None] * J), J.T)
    props = mass_properties(model, geo)
    assert props.mass_kg == pytest.approx(m, rel=1e-7)
    assert props.x_cg_m == pytest.approx(xc, abs=1e-7)
    assert props.y_cg_m == pytest.approx(yc, abs=1e-7)

    from gqcar.ride.statics import static_sprung_loads

    with numerics():
        F = np.asarray(static_sprung_loads(props.matrix[0], J, k))
    xy = np.array([[1.2, 0.6], [1.2, -0.6], [-1.2, 0.6], [-1.2, -0.6]])
    A = np.vstack([np.ones(4), xy[:, 1], xy[:, 0], np.array([1, -1, -1, 1]) / k])
    b = np.array([m * GRAVITY_MPS2, m * GRAVITY_MPS2 * yc, m * GRAVITY_MPS2 * xc, 0.0])
    np.testing.assert_allclose(F, np.linalg.solve(A, b), rtol=1e-7)


def test_variants_in_one_call_equal_single_runs(model):
    from gqcar.io.car_toml import apply_override
    from gqcar.ride.metrics import ride_batch

    base = _car()
    soft = apply_override(base, "suspension.damping_Ns_per_mm.front", 0.4)
    stiff = apply_override(base, "suspension.stiffness_N_per_mm.rear", 40.0)
    road = RoadSpec("D", Coherence.INDEPENDENT)
    batch = ride_batch(model, [base, soft, stiff], [12.0, 25.0], road, n_points=801)
    for k, car in enumerate([base, soft, stiff]):
        one = ride(model, car, [12.0, 25.0], road, n_points=801)
        for tag in ("generalized", "quarter_car"):
            for key, val in one.rms[tag].items():
                np.testing.assert_allclose(batch.rms[tag][key][k], val[0], rtol=1e-12)
    # less front damping: the front body-mode acceleration changes, the rear far less
    assert not np.allclose(
        batch.rms["generalized"]["a_w_rms_mps2"][1, :, 0],
        batch.rms["generalized"]["a_w_rms_mps2"][0, :, 0],
        rtol=1e-3,
    )


def test_ride_function_gradient(model):
    """d a_w(FL, 20 m/s) / d c_new(front) by jax.grad against a central difference."""
    import jax
    import jax.numpy as jnp

    from gqcar.ride.metrics import ride_function

    car = _car()
    f = ride_function(model, car.geometry, [20.0], RoadSpec("C"), n_points=801)
    p0 = car.corner_arrays()

    def objective(c_front):
        c = jnp.asarray(p0.c_new).at[:2].set(c_front)
        rms, _ = f(CornerParameters(*p0[:3], c, *p0[4:]))
        return rms["generalized"]["a_w"][0, 0]

    with numerics():
        c = float(p0.c_new[0])
        g = float(jax.grad(objective)(c))
        h = 1e-3 * c
        fd = (float(objective(c + h)) - float(objective(c - h))) / (2 * h)
    # central difference truncation ~ h^2 f''' / 6: ~1e-7 relative here
    assert g == pytest.approx(fd, rel=1e-5)
    assert g != 0.0


def test_study_columns_and_plot(model, tmp_path):
    from gqcar.io.car_toml import apply_override
    from gqcar.ride.metrics import ride_batch
    from gqcar.ride.study import plot_comfort_vs_road_holding, ride_columns

    base = _car()
    cars = [apply_override(base, "suspension.damping_Ns_per_mm.front", c) for c in (0.4, 0.8)]
    res = ride_batch(model, [base, *cars], [15.0, 30.0], RoadSpec("C"), n_points=401)
    cols = ride_columns(res)
    assert cols["a_w_rms_mps2.RL.v30"].shape == (3,)
    np.testing.assert_array_equal(
        cols["a_w_rms_mps2.FR.v15"], res.rms["generalized"]["a_w_rms_mps2"][:, 0, 1]
    )
    worst = np.maximum.reduce([cols[f"tyre_load_rel.{c}.v30"] for c in ("FL", "FR", "RL", "RR")])
    np.testing.assert_array_equal(cols["tyre_load_rel_max.v30"], worst)
    out = plot_comfort_vs_road_holding(res, ["base", "0.4", "0.8"], tmp_path / "c.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_ride_objective_gradient_optimum_matches_grid(model):
    """Front/rear damper tuning on the ride objective: L-BFGS-B with jax gradients lands in
    the grid's best cell (grid step 200 N s/m), and not at the start."""
    import jax
    import jax.numpy as jnp
    import scipy.optimize as so

    from gqcar.ride.study import ride_objective

    car = _car()
    J, dJ = ride_objective(model, car, [15.0, 30.0], RoadSpec("C"), tyre_load_rel_max=0.9)

    def full(x):
        return jnp.stack([x[0], x[0], x[1], x[1]])

    cs = np.arange(200.0, 3001.0, 200.0)
    with numerics():
        grid = np.asarray(
            jax.vmap(jax.vmap(lambda a, b: J(full(jnp.stack([a, b])))))(
                *np.meshgrid(cs, cs, indexing="ij")
            )
        )
        res = so.minimize(
            lambda x: float(J(full(x))),
            np.array([620.0, 760.0]),
            jac=lambda x: np.asarray(dJ(full(x))).reshape(2, 2).sum(axis=1),
            method="L-BFGS-B",
            bounds=[(200.0, 3000.0)] * 2,
        )
    i, j = np.unravel_index(np.argmin(grid), grid.shape)
    assert res.success
    assert abs(res.x[0] - cs[i]) <= 200.0 and abs(res.x[1] - cs[j]) <= 200.0, (res.x, cs[i], cs[j])
    assert res.fun <= grid.min() + 1e-9
    assert np.abs(res.x - [620.0, 760.0]).max() > 200.0
