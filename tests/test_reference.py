"""Hand-derivable physics checks of the flexible-frame reference vehicle (gqcar.reference)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from gqcar.corners import CORNERS
from gqcar.params import Axles, CarParameters, Suspension, Unsprung, paper_baseline
from gqcar.reference import FOX_DESIGN, ReferenceVehicle, format_modes, fox_like

G_ACC = 9.81


@pytest.fixture(scope="module")
def fox() -> ReferenceVehicle:
    return fox_like()


@pytest.fixture(scope="module")
def car() -> CarParameters:
    return paper_baseline()


def _corner_kc(susp: Suspension) -> tuple[np.ndarray, np.ndarray]:
    return susp.stiffness_N_per_m.per_corner(), susp.damping_Ns_per_m.per_corner()


def _hand_mass_properties():
    """Mass, first and second moments of the design, from its parts (no FE matrices).

    The rails are line masses along x at y = +-b; the cross members are line masses
    along y at each station. Each section also has a polar mass ``mu r_s^2`` about
    its own axis. The bodies are point masses with r_g. Returns (m, Sx, Sy, Ixx, Iyy, Ixy),
    with moments about the origin: Ixx = int y^2 dm (+ polar), Iyy = int x^2 dm (+ polar).
    """
    d = FOX_DESIGN
    b, xs, rs = d.half_track_m, np.array(d.stations_x_m), d.section_radius_of_gyration_m
    mur, muc = d.rail_mass_per_m, d.cross_mass_per_m
    x0, x1 = xs.min(), xs.max()
    Lr = x1 - x0
    m = 2 * mur * Lr + len(xs) * muc * 2 * b
    Sx = 2 * mur * (x1**2 - x0**2) / 2 + muc * 2 * b * xs.sum()
    Sy = 0.0
    Ixx = 2 * mur * Lr * (b**2 + rs**2) + len(xs) * muc * 2 * b**3 / 3
    Iyy = 2 * mur * (x1**3 - x0**3) / 3 + muc * 2 * b * np.sum(xs**2 + rs**2)
    Ixy = 0.0
    for body in d.bodies:
        m += body.mass_kg
        Sx += body.mass_kg * body.x_m
        Sy += body.mass_kg * body.y_m
        Ixx += body.mass_kg * (body.y_m**2 + body.radius_of_gyration_m**2)
        Iyy += body.mass_kg * (body.x_m**2 + body.radius_of_gyration_m**2)
        Ixy += body.mass_kg * body.x_m * body.y_m
    return m, Sx, Sy, Ixx, Iyy, Ixy


def _rigid_three_dof(susp: Suspension, xy: np.ndarray):
    """Hand-built rigid car: heave z at the CG, roll phi, pitch theta (nose down).

    Corner i moves ``z + phi (y_i - y_g) - theta (x_i - x_g)``. Returns (M3, C3, K3, A), with
    A (4, 3) the corner-kinematics matrix.
    """
    m, Sx, Sy, Ixx, Iyy, Ixy = _hand_mass_properties()
    xg, yg = Sx / m, Sy / m
    Ix = Ixx - m * yg**2
    Iy = Iyy - m * xg**2
    Ixy_g = Ixy - m * xg * yg
    M3 = np.array([[m, 0, 0], [0, Ix, -Ixy_g], [0, -Ixy_g, Iy]])
    A = np.column_stack([np.ones(4), xy[:, 1] - yg, -(xy[:, 0] - xg)])
    k, c = _corner_kc(susp)
    return M3, A.T @ np.diag(c) @ A, A.T @ np.diag(k) @ A, A


# --------------------------------------------------------------------------- mass, statics


def test_total_mass_matches_parts_and_rigid_body_mass_matrix(fox):
    m, Sx, Sy, Ixx, Iyy, Ixy = _hand_mass_properties()
    assert m == pytest.approx(548.0, rel=1e-12)
    assert fox.total_mass_kg == pytest.approx(m, rel=1e-12)
    R = fox.rigid_modes()
    Mr = R.T @ fox.M @ R  # (heave, roll, pitch) about the origin
    hand = np.array([[m, Sy, -Sx], [Sy, Ixx, -Ixy], [-Sx, -Ixy, Iyy]])
    np.testing.assert_allclose(Mr, hand, rtol=1e-12, atol=1e-9 * m)
    # the free frame stores no energy and dissipates none in rigid motion
    assert np.abs(fox.K @ R).max() < 1e-10 * np.abs(fox.K).max()
    assert np.abs(fox.C @ R).max() < 1e-10 * np.abs(fox.C).max()
    # almost equal front / rear: the centre of mass is at mid-wheelbase, on the centre line
    assert abs(Sx / m) < 0.02 * FOX_DESIGN.wheelbase_m and abs(Sy) < 1e-12


def test_gravity_is_carried_by_the_springs_with_statically_determinate_axle_loads(fox):
    k, _ = _corner_kc(fox.test_suspension)
    Kt, _ = fox._with_suspension(None)
    f = fox.M @ fox.rigid_modes()[:, 0] * G_ACC  # gravity (down is -z), consistent loads
    q = np.linalg.solve(Kt, -f)
    w_b = q[list(fox.b_dofs)]
    spring = -k * w_b  # upward spring forces
    xy = fox.b_xy_m
    m = fox.total_mass_kg
    _, Sx, Sy, *_ = _hand_mass_properties()
    assert spring.sum() == pytest.approx(m * G_ACC, rel=1e-10)
    assert spring @ xy[:, 0] == pytest.approx(Sx * G_ACC, abs=1e-8 * m * G_ACC)
    assert spring @ xy[:, 1] == pytest.approx(Sy * G_ACC, abs=1e-8 * m * G_ACC)
    # Lateral symmetry (left = right) and CG at mid-wheelbase make each axle carry
    # m g / 2, however flexible the frame: deflection m g / 4 / k at every corner.
    xg = Sx / m
    L = FOX_DESIGN.wheelbase_m
    front = m * G_ACC * (0.5 + xg / L) / 2
    rear = m * G_ACC * (0.5 - xg / L) / 2
    np.testing.assert_allclose(-w_b, np.array([front, front, rear, rear]) / k, rtol=1e-9)


def test_static_compliance_is_H0_and_satisfies_equilibrium(fox):
    k, _ = _corner_kc(fox.test_suspension)
    H0 = fox.static_compliance()
    np.testing.assert_allclose(fox.receptance(0.0)[0].real, H0, rtol=1e-12, atol=1e-15)
    assert np.abs(fox.receptance(0.0)[0].imag).max() == 0.0
    Kt, _ = fox._with_suspension(None)
    np.testing.assert_allclose(H0, fox.P.T @ sla.solve(Kt, fox.P, assume_a="pos"), rtol=1e-10)
    # a unit force at B_j: the spring reactions k_i H0_ij balance it in force and moment
    xy = fox.b_xy_m
    reactions = k[:, None] * H0
    np.testing.assert_allclose(reactions.sum(axis=0), 1.0, rtol=1e-10)
    np.testing.assert_allclose(xy[:, 0] @ reactions, xy[:, 0], atol=1e-10)
    np.testing.assert_allclose(xy[:, 1] @ reactions, xy[:, 1], atol=1e-10)
    # point of application largest, diagonal corner negative (the car rocks on a diagonal)
    for j, jd in ((0, 3), (1, 2), (2, 1), (3, 0)):
        assert H0[j, j] == H0[:, j].max() and H0[jd, j] < 0


# --------------------------------------------------------------------------- reciprocity


def test_receptance_is_symmetric_and_matches_state_space(fox):
    s = np.array([0.0, 3.0j, 12.0 + 40.0j, -1.0 + 110.0j, 5.0 + 700.0j])
    H = fox.receptance(s)
    assert H.shape == (5, 4, 4)
    for Hk in H:
        np.testing.assert_allclose(Hk, Hk.T, rtol=1e-10, atol=1e-12 * np.abs(Hk).max())
    Hs = fox.body_state_space().frequency_response(s)
    err = np.abs(H - Hs).max(axis=(1, 2)) / np.abs(H).max(axis=(1, 2))
    assert err.max() < 1e-9


# --------------------------------------------------------------------------- rigid limit


def test_rigid_frame_limit_matches_hand_built_three_dof(fox):
    stiff = fox.with_frame_stiffness_scale(1e4)
    assert stiff.frame_stiffness_scale == 1e4
    M3, C3, K3, A = _rigid_three_dof(fox.test_suspension, fox.b_xy_m)
    H0_rigid = A @ np.linalg.solve(K3, A.T)
    H0 = stiff.static_compliance()
    assert np.abs(H0 - H0_rigid).max() < 1e-3 * np.abs(H0_rigid).max()
    # the flexible frame adds warp compliance: its H(0) is not smaller than the rigid one
    warp = np.array([1.0, -1.0, -1.0, 1.0])
    assert warp @ fox.static_compliance() @ warp > warp @ H0_rigid @ warp

    n3 = 3
    A3 = np.block(
        [[np.zeros((n3, n3)), np.eye(n3)], [-np.linalg.solve(M3, K3), -np.linalg.solve(M3, C3)]]
    )
    lam3 = np.linalg.eigvals(A3)
    lam3 = np.sort_complex(lam3[lam3.imag > 0])
    lam = np.sort_complex(np.array([md.eigenvalue for md in stiff.modes()[:3]]))
    np.testing.assert_allclose(lam, lam3, rtol=1e-3)
    # the real (flexible) car: same three body modes, to within the frame effect (a few %)
    lam_flex = np.sort_complex(np.array([md.eigenvalue for md in fox.modes()[:3]]))
    np.testing.assert_allclose(lam_flex, lam3, rtol=0.05)


# --------------------------------------------------------------------------- ground input


def test_ground_to_suspension_base_static_indeterminacy(fox, car):
    Hn0 = fox.ground_to_body(0.0, car, unsprung=False)[0]
    assert np.abs(Hn0.imag).max() == 0.0
    Hn0 = Hn0.real
    diag = {0: 3, 1: 2, 2: 1, 3: 0}
    for j in range(4):
        assert 0.5 < Hn0[j, j] < 1.0  # the other three springs hold the body back
        assert Hn0[diag[j], j] < 0.0  # the body rocks about the other diagonal
    # a rigid-body motion of the ground (plane h + phi y - theta x) moves the car rigidly
    xy = fox.b_xy_m
    for plane in (np.ones(4), xy[:, 1], -xy[:, 0]):
        np.testing.assert_allclose(Hn0 @ plane, plane, rtol=1e-10, atol=1e-12)
    # rigid car (4 springs, 3 DOF): x = A (A^T K A)^-1 A^T K u, u the corner rise
    stiff = fox.with_frame_stiffness_scale(1e4)
    _, _, K3, A = _rigid_three_dof(car.suspension, xy)
    k, _ = _corner_kc(car.suspension)
    Hn0_rigid = A @ np.linalg.solve(K3, A.T @ np.diag(k))
    Hn0_stiff = stiff.ground_to_body(0.0, car, unsprung=False)[0].real
    np.testing.assert_allclose(Hn0_stiff, Hn0_rigid, atol=1e-3)
    # the frame's warp flexibility lets the excited corner rise more than the rigid car
    assert Hn0[0, 0] > Hn0_rigid[0, 0]


def test_unsprung_mass_is_irrelevant_at_dc_tyre_is_a_series_spring(fox, car):
    G0 = fox.ground_to_body(0.0, car, unsprung=True)[0].real
    ks, _ = _corner_kc(car.suspension)
    kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
    series = Axles(*(ks * kt / (ks + kt))[[0, 2]])
    dn_series = Suspension(series, car.suspension.damping_Ns_per_m)
    Hn0_series = fox.ground_to_body(0.0, car.replace(suspension=dn_series), unsprung=False)[0].real
    np.testing.assert_allclose(G0, Hn0_series, rtol=1e-9, atol=1e-12)
    heavier = car.replace(
        unsprung=Unsprung(
            car.unsprung.mass_kg.scaled(3.0, 3.0),
            car.unsprung.tyre_stiffness_N_per_m,
            car.unsprung.tyre_damping_Ns_per_m,
        )
    )
    np.testing.assert_allclose(fox.ground_to_body(0.0, heavier)[0].real, G0, rtol=1e-9, atol=1e-12)
    # G(0) rows sum to one (the car follows a uniform rise), and differ from Hn(0) only
    # because the tyres change the stiffness ratios of the four corners
    np.testing.assert_allclose(G0.sum(axis=1), 1.0, rtol=1e-10)
    Hn0 = fox.ground_to_body(0.0, car, unsprung=False)[0].real
    assert np.abs(G0 - Hn0).max() < 0.02
    # with equal tyre/suspension stiffness ratios front and rear and a rigid frame,
    # the series springs are all scaled by one factor and G(0) = Hn(0) exactly
    ratio = Axles(10.0 * ks[0], 10.0 * ks[2])
    same = car.replace(
        unsprung=Unsprung(car.unsprung.mass_kg, ratio, car.unsprung.tyre_damping_Ns_per_m)
    )
    stiff = fox.with_frame_stiffness_scale(1e4)
    np.testing.assert_allclose(
        stiff.ground_to_body(0.0, same)[0].real,
        stiff.ground_to_body(0.0, same, unsprung=False)[0].real,
        atol=1e-5,
    )


def test_ground_to_body_equals_state_space(fox, car):
    s = 1j * np.linspace(0.0, 2 * np.pi * 100.0, 61) + np.r_[0.0, np.full(60, 0.5)]
    for unsprung in (True, False):
        G = fox.ground_to_body(s, car, unsprung=unsprung)
        ss = fox.ground_to_body_state_space(car, unsprung=unsprung)
        assert np.all(ss.D == 0.0)
        assert ss.n_states == 2 * (fox.n_dofs + (4 if unsprung else 0))
        Gs = ss.frequency_response(s)
        err = np.abs(G - Gs).max(axis=(1, 2)) / np.abs(G).max(axis=(1, 2))
        assert err.max() < 1e-9, (unsprung, err.max())
        np.testing.assert_allclose(ss.dcgain(), G[0].real, rtol=1e-9, atol=1e-12)
    # quarter-car limit: tyre + suspension + unsprung mass at corner FL behave as expected:
    # at high frequency the body barely follows the road, G -> 0
    G_hi = fox.ground_to_body(2j * np.pi * 200.0, car)[0]
    assert np.abs(G_hi).max() < 0.01


# --------------------------------------------------------------------------- step tests


def _partial_fraction_step(veh: ReferenceVehicle, t: np.ndarray) -> np.ndarray:
    """Unit-step responses (len(t), 4, 4) from the residues of H(s)/s.

    The symmetric linearisation (K, C, M) gives eigenpairs ``lambda_j, phi_j``. The
    residues of ``(K + sC + s^2 M)^-1`` are ``phi phi^T / (phi^T (2 lambda M + C) phi)``.
    Then ``y(t) = H(0) + sum_j R_j e^{lambda_j t} / lambda_j``. Here H(0) comes from a
    direct static solve, and ``H(0) = -sum_j R_j / lambda_j`` is checked.
    """
    Kt, Ct = veh._with_suspension(None)
    M = veh.M
    n = M.shape[0]
    Z = np.zeros((n, n))
    As = np.block([[Kt, Z], [Z, -M]])
    Bs = np.block([[Ct, M], [M, Z]])
    nu, U = sla.eig(-Bs, As)  # nu = 1 / lambda: the slow modes are the large, accurate ones
    lam = 1.0 / nu
    phi = U[:n]
    # polish each pair with two Newton / Rayleigh-quotient steps on Z(lam) phi = 0,
    # with Z(s) = K + s C + s^2 M (symmetric: transpose, not conjugate)
    for j in range(2 * n):
        lj, pj = lam[j], phi[:, j] / np.linalg.norm(phi[:, j])
        for _ in range(2):
            Z, dZ = Kt + lj * Ct + lj**2 * M, Ct + 2 * lj * M
            lj = lj - (pj @ Z @ pj) / (pj @ dZ @ pj)
            pj = np.linalg.solve(Kt + lj * Ct + lj**2 * M, dZ @ pj)
            pj /= np.linalg.norm(pj)
        lam[j], phi[:, j] = lj, pj
    a = np.sum(phi * (2 * M @ phi * lam + Ct @ phi), axis=0)  # phi^T (2 lambda M + C) phi
    pb = phi[list(veh.b_dofs)]  # (4, 2n)
    R = np.einsum("ij,kj->jik", pb, pb) / a[:, None, None]  # (2n, 4, 4)
    H0 = -np.einsum("jik,j->ik", R, 1.0 / lam)
    np.testing.assert_allclose(H0.real, veh.static_compliance(), rtol=1e-8)
    g = np.exp(np.outer(t, lam)) / lam  # (nt, 2n)
    return veh.static_compliance() + np.einsum("tj,jik->tik", g, R).real


def test_step_tests_are_exact_samples(fox):
    tests = fox.step_tests()
    assert tests.excited == CORNERS and len(tests) == 4
    t = tests["FL"].time_s
    assert t.size == 76 and t[-1] == pytest.approx(1.5) and tests["FL"].dt_s == pytest.approx(0.02)
    Y = np.stack([tests[c].receptance_m_per_N for c in CORNERS], axis=2)  # (point, nt, excited)
    Y = np.moveaxis(Y, 1, 0)  # (nt, point, excited)
    assert np.all(Y[0] == 0.0)
    ref = _partial_fraction_step(fox, t)
    scale = np.abs(ref).max()
    idx = [1, 2, 5, 13, 40, 75]
    err = np.abs(Y[idx] - ref[idx]).max() / scale
    assert err < 1e-10, err
    # reciprocity in the time domain: response at j to a step at i equals i to j
    np.testing.assert_allclose(Y, np.swapaxes(Y, 1, 2), atol=1e-10 * scale)
    assert np.all(tests["FL"].force_N == 1000.0) and tests["FL"].step_force_N == 1000.0
    np.testing.assert_allclose(tests["FL"].displacement_m, 1000.0 * Y[:, :, 0].T, rtol=1e-15)


def test_step_final_value_is_static_compliance_times_force(fox):
    tests = fox.step_tests(dt_s=0.05, duration_s=25.0, force_N=500.0, corners=("FL", "RL"))
    assert tests.is_half
    H0 = fox.static_compliance()
    for j, c in ((0, "FL"), (2, "RL")):
        np.testing.assert_allclose(
            tests[c].displacement_m[:, -1], 500.0 * H0[:, j], rtol=1e-9, atol=1e-13
        )


# --------------------------------------------------------------------------- modes


# body modes on the test suspension, docs/reference-vehicle.md: kind -> (f_n Hz, zeta)
DOC_BODY_MODES = {"roll": (2.120, 0.1511), "heave": (2.230, 0.1495), "pitch": (2.765, 0.2052)}


def test_fox_like_modes(fox):
    modes = fox.modes()
    print("\nfox_like() modes, baseline suspension (Table 2 original):")
    print(format_modes(modes, max_frequency_hz=100.0))
    freqs = [m.frequency_hz for m in modes]
    assert freqs == sorted(freqs) and len(modes) == fox.n_dofs  # all modes oscillatory
    body = modes[:3]
    assert [m.kind for m in body] == list(DOC_BODY_MODES)
    # the eigenvalues of the body's state space (a second route to the same poles)
    poles = np.linalg.eigvals(fox.body_state_space().A)
    for m in body:
        f_doc, zeta_doc = DOC_BODY_MODES[m.kind]
        # docs/reference-vehicle.md prints f_n to 3 and zeta to 4 decimals: the tolerance
        # is twice the half unit of the last printed digit
        assert m.frequency_hz == pytest.approx(f_doc, abs=1e-3), m.kind
        assert m.damping_ratio == pytest.approx(zeta_doc, abs=1e-4), m.kind
        pole = complex(-m.sigma_per_s, m.omega_rad_s)
        assert np.min(np.abs(poles - pole)) <= 1e-9 * abs(pole), m.kind
        assert m.frame_energy_fraction < 0.05
        assert m.omega_rad_s == pytest.approx(
            m.frequency_hz * 2 * np.pi * np.sqrt(1 - m.damping_ratio**2), rel=1e-9
        )
    frame = [m for m in modes if m.kind.startswith("frame")]
    low = [m for m in frame if m.frequency_hz < 25.0]
    assert low and all(15.0 < m.frequency_hz for m in low)
    assert all(0.01 < m.damping_ratio < 0.15 for m in low)
    assert modes[3] in frame  # nothing but frame modes above the body modes
    assert any(m.frequency_hz > 40.0 for m in frame)


def test_wheel_hop_frequency_is_close_to_quarter_car_estimate(fox, car):
    print("\nfox_like() full car, new suspension (Table 2) + Table 3 wheels:")
    print(format_modes(fox.full_car_modes(car), max_frequency_hz=30.0))
    for corner, axle in (("FL", "front"), ("FR", "front"), ("RL", "rear"), ("RR", "rear")):
        f = fox.wheel_hop_hz(car, corner)
        kt = getattr(car.unsprung.tyre_stiffness_N_per_m, axle)
        ks = getattr(car.suspension.stiffness_N_per_m, axle)
        mu = getattr(car.unsprung.mass_kg, axle)
        eq27 = np.sqrt((kt + ks) / mu) / (2 * np.pi)
        # slightly below eq. (27): damping and the small sprung-mass motion
        assert 0.95 * eq27 < f < 1.01 * eq27, (corner, f, eq27)
    hop = [m for m in fox.full_car_modes(car) if m.kind == "wheel hop"]
    assert len(hop) == 4


# --------------------------------------------------------------------------- rig forces


def test_soft_frame_puts_torsion_at_the_wheel_hop(fox):
    from gqcar.reference import soft_frame_like

    soft = soft_frame_like(12.0)
    torsion = next(m for m in soft.modes() if m.kind == "frame torsion")
    assert torsion.frequency_hz == pytest.approx(12.0, rel=1e-4)
    # one stiffness factor: the body modes barely move, the frame keeps its damping ratios
    body, body0 = soft.modes()[:3], fox.modes()[:3]
    for a, b in zip(body, body0, strict=True):
        assert a.kind == b.kind and a.frequency_hz == pytest.approx(b.frequency_hz, rel=0.02)
    assert 0.3 < soft.frame_stiffness_scale < 0.6  # (12 / 18.5)^2 = 0.42 for a bare frame


def test_with_noise_is_measurement_noise_only(fox):
    from gqcar.reference import ActuatorForce, with_noise

    clean = fox.step_tests(dt_s=0.01, duration_s=1.0, actuator=ActuatorForce(0.01, 0.05, 0.02))
    noisy = with_noise(clean, displacement_noise_m=1e-5, force_noise_N=3.0, seed=4)
    for c in CORNERS:
        df = noisy[c].force_N - clean[c].force_N
        dx = noisy[c].displacement_m - clean[c].displacement_m
        # sample std of 101 (404) normal draws: within 25 % of the given value
        assert np.std(df) == pytest.approx(3.0, rel=0.25)
        assert np.std(dx) == pytest.approx(1e-5, rel=0.15)
    again = with_noise(clean, displacement_noise_m=1e-5, force_noise_N=3.0, seed=4)
    np.testing.assert_array_equal(again["RR"].force_N, noisy["RR"].force_N)
