"""gqcar.build: chain + reduction + wheel hop + quarter car in one call; RESULT.json fields.

Uses the exact modal model of the synthetic body of ``test_receptance.py`` (no fit,
so these tests are fast); the fitted reference vehicle is in ``test_validation.py``.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gqcar.build import BuildResult, build, frequency_domain_g_ii, poly_text
from gqcar.chain import chain_frequency_response
from gqcar.corners import CORNERS
from gqcar.params import paper_baseline
from gqcar.quarter_car import QuarterCar, wheel_hop_eq27_hz

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car_b", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

# RESULT.json fields every build writes (docs/formats.md)
RESULT_FIELDS = (
    "dc_gain",
    "reduced",
    "wheel_hop_hz",
    "wheel_hop_eq27_hz",
    "full_order",
    "hankel_singular_values",
)


def exact_vehicle_modes(body: dict, car, Dc: np.ndarray | None = None):
    """Poles and FL..RR unsprung kinetic-energy shares of the synthetic full car (no chain).

    The body of ``test_receptance.py`` assembled directly with the new suspension,
    unsprung masses and tyres (``full_car_matrices``, as for ``test_chain.exact_chain``);
    ``Dc``: a static compliance behind massless attachment nodes, where the suspension
    is swapped.  The poles are
    the finite generalized eigenvalues of ``s^2 M + s C + K``; each pair's energy share
    ``m_u |v_u|^2 / sum m |v|^2`` names the corner whose hop it is.
    """
    import scipy.linalg as sla

    fc = syn.full_car_matrices(body, car, Dc)
    Mf, Kf, Cf, nq, Z = fc["Mf"], fc["Kf"], fc["Cf"], fc["nq"], np.zeros
    N = Mf.shape[0]
    lam, V = sla.eig(
        np.block([[Z((N, N)), np.eye(N)], [-Kf, -Cf]]),
        np.block([[np.eye(N), Z((N, N))], [Z((N, N)), Mf]]),
    )
    finite = np.isfinite(lam)  # the massless nodes give infinite eigenvalues
    lam, V = lam[finite], V[:N, finite]
    ke = np.abs(V) ** 2 * np.diag(Mf)[:, None]
    return lam, ke[nq:] / ke.sum(axis=0)


def exact_hops_hz(body: dict, car, Dc: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per corner, the hop frequencies (Hz) of the exact car: pairs with >= 40 % of
    their kinetic energy in that corner's unsprung mass (the in- and anti-phase pair)."""
    lam, share = exact_vehicle_modes(body, car, Dc)
    up = lam.imag > 0
    return {c: np.abs(lam[up][share[k, up] >= 0.4]) / (2 * np.pi) for k, c in enumerate(CORNERS)}


def tf_hop_hz(den: np.ndarray, eq27_hz: float) -> float:
    """The hop of G_red from the roots of its denominator (not its state space): the
    lightly damped pair nearest eq. (27) in 3-40 Hz."""
    p = np.roots(den)
    p = p[p.imag > 0]
    hz, zeta = np.abs(p) / (2 * np.pi), -p.real / np.abs(p)
    ok = (hz >= 3.0) & (hz <= 40.0) & (zeta < 0.5)
    return float(hz[ok][np.argmin(np.abs(np.log(hz[ok] / eq27_hz)))])


def _body_car():
    body, _ = syn.paper_body_model(seed=1)
    return body, paper_baseline()


@pytest.fixture(scope="module")
def setup():
    _, model = syn.paper_body_model(seed=1)
    car = paper_baseline()
    return model, car, build(model, car)


def test_build_fields_consistent(setup):
    model, car, r = setup
    assert isinstance(r, BuildResult)
    assert r.full_order == r.G.n_states == r.G_ii.n_states
    assert r.G.n_inputs == r.G.n_outputs == 4
    assert r.order == r.reduced.n_states == 6
    assert np.all(np.diff(r.hsv) <= 0)
    # the full G_ii equals the pointwise frequency-domain chain (eq. 16-25)
    f = np.geomspace(0.1, 50, 40)
    fd = chain_frequency_response(model, car, 2j * np.pi * f)[:, 0, 0]
    np.testing.assert_allclose(r.frequency_response(f)["full"], fd, rtol=1e-9, atol=0)
    np.testing.assert_allclose(frequency_domain_g_ii(model, car, f), fd, rtol=1e-12)
    # tf coefficients reproduce the reduced model
    num, den = r.num, r.den
    s = 2j * np.pi * f
    np.testing.assert_allclose(
        np.polyval(num, s) / np.polyval(den, s), r.frequency_response(f)["reduced"], rtol=1e-8
    )
    assert den[0] == pytest.approx(1.0)
    assert num.size == den.size == 7


def test_matchdc_preserves_dc_gain(setup):
    _, _, r = setup
    assert r.dc_gain_reduced == pytest.approx(r.dc_gain, rel=1e-9)
    assert r.num[-1] / r.den[-1] == pytest.approx(r.dc_gain, rel=1e-9)
    assert r.D_red != 0.0  # singular perturbation of a strictly proper G: D_red != 0
    assert r.reduced.D[0, 0] == r.D_red  # proper="keep"


def test_proper_drop_is_the_paper_edit(setup):
    model, car, r = setup
    d = build(model, car, proper="drop")
    assert d.reduced.D[0, 0] == 0.0 and d.num[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(d.num[1:], r.num[1:], rtol=1e-6)
    np.testing.assert_allclose(d.den, r.den, rtol=1e-9)
    assert d.dc_gain_reduced == pytest.approx(r.dc_gain, rel=1e-9)
    assert d.to_result_json()["reduced"]["proper"] == "drop"


def test_truncate_and_wheel(setup):
    model, car, _ = setup
    t = build(model, car, method="truncate", wheel="RL", order=4)
    assert t.wheel == "RL" and t.order == 4 and t.reduced.D[0, 0] == 0.0
    assert t.wheel_hop_eq27_hz == pytest.approx(wheel_hop_eq27_hz(50.0, 275e3, 34.9e3))
    assert t.quarter_car.unsprung_mass_kg == 50.0


def test_result_json(setup, tmp_path):
    _, _, r = setup
    doc = r.to_result_json()
    for k in RESULT_FIELDS:
        assert k in doc, k
    doc = json.loads(json.dumps(doc))  # JSON-serialisable
    assert doc["dc_gain"] == r.dc_gain
    assert doc["reduced"]["num"] == list(r.num) and doc["reduced"]["den"] == list(r.den)
    assert doc["wheel_hop_hz"] == r.wheel_hop_hz
    assert doc["wheel_hop_eq27_hz"] == r.wheel_hop_eq27_hz
    assert doc["full_order"] == r.full_order
    assert doc["hankel_singular_values"] == list(r.hsv)
    # the hop of G_red, recomputed from its transfer function (roots of den); np.roots
    # of a degree-6 polynomial with well separated roots is accurate to ~1e-12
    assert doc["wheel_hop_hz"] == pytest.approx(tf_hop_hz(r.den, r.wheel_hop_eq27_hz), rel=1e-9)
    # the full-order hop is a hop of the exact car (eigenvalues of its direct assembly,
    # 1e-9: the chain matches the exact physics to 1e-8 in |G|, poles far better)
    hops = exact_hops_hz(*_body_car())
    every = np.concatenate(list(hops.values()))
    check = doc["reduction_check"]
    assert np.min(np.abs(every / check["full_hop_hz"] - 1)) < 1e-9
    # order 6 keeps no hop: its lightly damped pair nearest eq. (27) is > 8 % (the
    # REDUCED_HOP_SHIFTED limit, docs/warnings.md) below every exact hop, so both flags
    # must be raised
    assert np.max(doc["wheel_hop_hz"] / every) < 1 - 0.08
    assert {"REDUCED_HOP_SHIFTED", "NO_HOP_PAIR"} <= set(doc["flags"])
    assert check["hop_shift"] == pytest.approx(
        abs(doc["wheel_hop_hz"] / check["full_hop_hz"] - 1), rel=1e-9
    )


@pytest.mark.parametrize("static", [False, True])
def test_high_order_hop_is_the_exact_hop(setup, static):
    """At order 14 (a near-exact reduction of this 6-pair body) G_red's hop is the FL hop
    of the exact car: one pair stands for the front in- and anti-phase hops, so it must
    lie within their spread of them, a limit set by the physics, not by the code."""
    model, car, _ = setup
    body, _ = _body_car()
    Dc = syn.static_compliance() if static else None
    m = syn.unconstrained(model) if static else model
    r = build(m, car, order=14)
    front = exact_hops_hz(body, car, Dc)["FL"]
    assert front.size == 2
    spread = front.max() / front.min() - 1
    assert np.min(np.abs(np.log(r.wheel_hop_hz / front))) <= spread
    assert "REDUCED_HOP_SHIFTED" not in {f.name for f in r.flags}


def test_summary_and_appendix_c_form(setup):
    _, _, r = setup
    text = r.summary()
    for piece in ("full order", "DC gain", "Hz", "zeta", "eq. (27)", "G_red(s) = ("):
        assert piece in text
    # Appendix C's printed form of the paper's G_red
    num = [8.3e-3, 1.1, 2.1e2, 2.6e4, 1.1e6, 8.9e6, 1.9e8]
    assert poly_text(num) == "8.3e-3s^6 + 1.1s^5 + 2.1e2s^4 + 2.6e4s^3 + 1.1e6s^2 + 8.9e6s + 1.9e8"
    assert poly_text([1.0, 29.0, 6.2e3]) == "s^2 + 29s + 6.2e3"


def test_table4_eq27():
    # Table 4, eq. (27): K_t = 250 N/mm, K_f^n = 23.6 N/mm
    for m, hz in ((33.75, 14.3), (45.0, 12.4), (56.25, 11.1)):
        assert wheel_hop_eq27_hz(m, 250e3, 23.6e3) == pytest.approx(hz, abs=0.05)
    car = paper_baseline()
    assert QuarterCar.from_car(car).wheel_hop_eq27_hz() == pytest.approx(12.4, abs=0.05)


def test_static_compliance_model_builds(setup):
    """A model with a residual compliance (relative degree zero) goes through build (Maxwell)."""
    model, car, r0 = setup
    md = syn.unconstrained(model)
    r = build(md, car)
    assert r.full_order == r0.full_order + 4  # one Maxwell state per corner (all dC != 0)
    f = np.geomspace(0.1, 50, 40)
    fd = frequency_domain_g_ii(md, car, f)
    np.testing.assert_allclose(r.frequency_response(f)["full"], fd, rtol=1e-9, atol=0)
    assert r.dc_gain_reduced == pytest.approx(r.dc_gain, rel=1e-9)
    # the poles of G are those of the exact car with the compliance behind massless
    # nodes (its fast real Maxwell poles included); the reduction discards the latter
    lam, _ = exact_vehicle_modes(*_body_car(), Dc=md.static_compliance_m_per_N)
    p = r.G.poles()
    assert max(np.min(np.abs(p - x)) / abs(x) for x in lam) < 1e-8
    assert r.real_poles.size == 0 or np.max(np.abs(r.real_poles)) < 1e-3 * np.min(
        np.abs(lam[lam.imag == 0])
    )
    assert r.wheel_hop_hz == pytest.approx(tf_hop_hz(r.den, r.wheel_hop_eq27_hz), rel=1e-9)
    assert r.to_result_json()["model"]["static_compliance"] is True


def test_softer_damper_maxwell_artefact_is_residualised(setup, monkeypatch):
    """New damping below the test damping with a static compliance: the Maxwell pole
    moves to +1/(|dC| D), far above every mode; build replaces it by its steady state.

    Expected values from the pointwise frequency-domain chain (no state space): exact
    at DC, and in band within |s|/|pole| of the artefact's share.
    """
    import gqcar.build as gb
    from gqcar.params import Axles, Suspension

    model, car, _ = setup
    md = syn.unconstrained(model)
    soft = car.replace(
        suspension=Suspension(car.suspension.stiffness_N_per_m, Axles(300.0, 760.0))
    )  # front 0.30 < 0.50 N s/mm of the test
    r = build(md, soft)
    assert len(r.residualized) >= 1 and all(p > 0 for p in r.residualized)
    assert np.all(r.G.poles().real < 0)
    slowest_artefact = min(r.residualized)
    f = np.geomspace(0.1, 25, 40)
    fd = frequency_domain_g_ii(md, soft, f)
    err = np.max(np.abs(r.frequency_response(f)["full"] - fd)) / np.max(np.abs(fd))
    assert err <= 10 * (2 * np.pi * 25) / slowest_artefact
    assert r.dc_gain == pytest.approx(frequency_domain_g_ii(md, soft, [0.0])[0].real, rel=1e-9)
    assert r.to_result_json()["residualized_poles_rad_s"] == list(r.residualized)
    # an unstable pole that is not far above the modes is not an artefact: refused
    import gqcar.lti.residualize as lr

    monkeypatch.setattr(lr, "ARTEFACT_POLE_FACTOR", 1e30)
    with pytest.raises(gb.UnstableChainError, match="Maxwell poles") as info:
        build(md, soft)
    assert np.all(info.value.poles.real > 0)
    # the same car without a static compliance has no such pole
    assert build(model, soft).residualized == ()


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"wheel": "XX"}, "wheel must be one of FL, FR, RL, RR, got 'XX'"),
        ({"proper": "maybe"}, "proper must be 'keep' or 'drop', got 'maybe'"),
        ({"method": "foo"}, "method must be 'matchdc' or 'truncate', got 'foo'"),
        ({"order": 0}, "order must be an integer >= 1, got 0"),
    ],
)
def test_bad_arguments(setup, kw, match):
    model, car, _ = setup
    with pytest.raises(ValueError, match=re.escape(match)):
        build(model, car, **kw)


def test_figures(setup, tmp_path):
    from gqcar.plots.response import plot_orders, plot_variants

    _, _, r = setup
    f = np.geomspace(0.1, 100, 50)
    t = np.linspace(0, 2, 50)
    fr, st = r.frequency_response(f), r.step_response(t)
    p = plot_variants(
        f,
        {"a": fr["full"], "b": fr["reduced"]},
        t,
        {"a": st["full"]},
        tmp_path / "v.png",
        "variants",
    )
    assert p.exists() and p.stat().st_size > 1000
    (tmp_path / "sub").mkdir()  # the plot functions no longer create directories
    p = plot_orders(r, tmp_path / "sub" / "orders.png", orders=(2, 4), f_hz=f)
    assert p.exists()
    assert sorted(x.name for x in tmp_path.rglob("*")) == ["orders.png", "sub", "v.png"]


def _modal_siso(f_hz, zeta, peaks):
    """A SISO sum of lightly damped modes (real 2x2 blocks), each with the given own peak.

    ``r/(s - p) + conj``, ``r = c * sigma`` real: at ``w = |p|`` the pair's own
    magnitude is ``|c sigma / (j w - p) + conj|``, which sets ``c`` (independent of
    :class:`gqcar.build.ModalSISO`)."""
    from gqcar.lti.statespace import StateSpace

    blocks, B, C = [], [], []
    for f, z, peak in zip(f_hz, zeta, peaks, strict=True):
        w = 2 * np.pi * f
        p = complex(-z * w, w * np.sqrt(1 - z**2))
        unit = abs(1 / (1j * w - p) + 1 / (1j * w - p.conjugate()))
        r = peak / unit
        blocks.append(np.array([[p.real, p.imag], [-p.imag, p.real]]))
        B += [1.0, 0.0]
        C += [2 * r, 0.0]  # (2 Re r s - 2 Re(r conj p)) / |s - p|^2 for real r
    import scipy.linalg

    A = scipy.linalg.block_diag(*blocks)
    return StateSpace(A, np.array(B)[:, None], np.array(C)[None, :], np.zeros((1, 1)))


def test_check_reduction_measures_g_red_against_the_full_order_g():
    """The reduction's warnings rest on measured errors (independent dense-grid check)."""
    from gqcar.build import check_reduction
    from gqcar.lti.reduction import balred

    full = _modal_siso([2.0, 12.0, 18.0], [0.05, 0.05, 0.05], [1.0, 1.0, 1.0])
    exact = balred(full, 6, band_hz=None)  # the minimal order: G_red = G
    c6 = check_reduction(full, exact.reduced, 12.4)
    assert c6.error_relative < 1e-8 and c6.hop_shift < 1e-9 and c6.mode_shift < 1e-9
    assert c6.full_hop_hz == pytest.approx(12.0, rel=1e-12) and c6.acceptable
    red = balred(full, 4, band_hz=None)  # one of three equally strong modes must go
    c4 = check_reduction(full, red.reduced, 12.4)
    # second method: a direct solve on 20000 log-spaced points (resolves a zeta = 0.05
    # peak to ~1e-5), relative to max |G|
    w = 2 * np.pi * np.geomspace(0.1, 100, 20000)

    def resp(sys):
        n = sys.A.shape[0]
        x = np.linalg.solve(
            1j * w[:, None, None] * np.eye(n) - sys.A, np.broadcast_to(sys.B, (w.size, n, 1))
        )
        return (sys.C @ x)[:, 0, 0] + sys.D[0, 0]

    g, r = resp(full), resp(red.reduced)
    want = np.max(np.abs(g - r)) / np.max(np.abs(g))
    assert want > 0.5  # a whole mode is missing: its own peak is max |G|'s size
    # the check's grid (400 points plus each pole's natural and damped frequency) finds a
    # zeta = 0.05 peak to about zeta^2 = 0.25 % (the peak lies between them): 1 %
    assert c4.error_relative == pytest.approx(want, rel=1e-2)
    assert not c4.acceptable


def test_check_reduction_counts_dominant_pairs_only():
    """A pair of G_red whose own peak is below DOMINANCE of max |G| claims no mode."""
    from gqcar.build import DOMINANCE, check_reduction
    from gqcar.lti.statespace import StateSpace

    full = _modal_siso([2.0, 12.0], [0.05, 0.05], [1.0, 1.0])

    def with_ghost(peak):
        ghost = _modal_siso([5.0], [0.05], [peak])
        A = np.block([[full.A, np.zeros((4, 2))], [np.zeros((2, 4)), ghost.A]])
        return StateSpace(A, np.vstack([full.B, ghost.B]), np.hstack([full.C, ghost.C]), full.D)

    gmax_about = 1.0  # each mode's own peak is 1; max |G| is within a few % of it
    weak = check_reduction(full, with_ghost(0.2 * DOMINANCE * gmax_about), 12.4)
    assert weak.mode_shift < 1e-12 and weak.mode_hz == pytest.approx(2.0)  # the 2 Hz pair only
    strong = check_reduction(full, with_ghost(0.5), 12.4)
    # nearest dominant mode of G in log frequency: 12 Hz (log 12/5 = 0.88 < log 5/2 = 0.92)
    assert strong.mode_full_hz == pytest.approx(12.0, rel=1e-9)
    assert strong.mode_hz == pytest.approx(5.0, rel=1e-9)
    assert strong.mode_shift == pytest.approx(abs(5.0 / 12.0 - 1.0), rel=1e-9)


def test_paper_unconstrained_j3_fit_builds():
    """The paper's own setting (j = 3, no constraints: x(0) = D != 0) goes through build.

    Its G has the paper's 36 states (section 8: "the elements of G(s) are of 36th
    order"): 8 j = 24 body states, 8 unsprung states and 4 Maxwell states (every
    damping changes between Table 2's rows), the fast real poles of Appendix C.
    """
    from gqcar.chain import maxwell_poles
    from gqcar.identify import fit_step_tests
    from gqcar.io.car_toml import default_car_path, read_car
    from gqcar.io.steptest_csv import read_step_tests

    root = Path(__file__).resolve().parents[1]
    ident = fit_step_tests(read_step_tests(root / "data" / "fox"), 3, constraints=False)
    model = ident.model
    assert model.has_static_compliance
    car = read_car(default_car_path())
    r = build(model, car)
    assert r.full_order == 36
    fast = maxwell_poles(model, car)
    assert fast.size == 4 and np.all(fast < -1e4)  # the ~1e4 rad/s and faster real poles
    f = np.geomspace(0.1, 100, 60)
    fd = frequency_domain_g_ii(model, car, f)
    np.testing.assert_allclose(r.frequency_response(f)["full"], fd, rtol=1e-9, atol=0)
    assert r.dc_gain_reduced == pytest.approx(r.dc_gain, rel=1e-9)
    assert r.wheel_hop_hz == pytest.approx(r.wheel_hop_eq27_hz, rel=0.05)


# ------------------------------------------------- warnings as data (BuildFlag)
def test_warnings_are_made_from_flags_and_numbers():
    """The flags decide; the texts are made from their templates and the numbers."""
    import types

    from gqcar.build import (
        HOP_SHIFT_LIMIT,
        MODE_SHIFT_LIMIT,
        REDUCTION_ERROR_LIMIT,
        BuildFlag,
        BuildResult,
        OrderAdvice,
        ReductionCheck,
    )

    def check(err, mode, hop, stable=True):
        return ReductionCheck(
            error_relative=err,
            error_at_hz=18.0,
            band_error_relative=err,
            mode_shift=mode,
            mode_hz=5.0 if mode else None,
            mode_full_hz=2.0 if mode else None,
            hop_hz=12.0 * (1 + hop),
            full_hop_hz=12.0,
            hop_shift=hop,
            stable=stable,
        )

    fake = BuildResult.__new__(BuildResult)
    ok = check(0.5 * REDUCTION_ERROR_LIMIT, 0.0, 0.5 * HOP_SHIFT_LIMIT)
    object.__setattr__(fake, "reduction", types.SimpleNamespace(order=6))
    object.__setattr__(fake, "input_diagnostics", ())
    object.__setattr__(fake, "check", check(0.12, 0.3, 0.2, stable=False))
    object.__setattr__(fake, "order_advice", OrderAdvice(8, ((8, ok, 0.031),), None))
    object.__setattr__(fake, "wheel_hop_mode", types.SimpleNamespace(frequency_hz=18.9))
    object.__setattr__(fake, "wheel_hop_eq27_hz", 14.3)
    assert [w.flag for w in fake.diagnostics] == [
        BuildFlag.REDUCED_UNSTABLE,
        BuildFlag.REDUCTION_ERROR,
        BuildFlag.REDUCED_MODE_SHIFTED,
        BuildFlag.REDUCED_HOP_SHIFTED,
        BuildFlag.NO_HOP_PAIR,
    ]
    _, err_w, mode_w, hop_w, eq27_w = fake.diagnostics
    assert err_w.values["percent"] == pytest.approx(12.0)
    assert err_w.values["limit_percent"] == pytest.approx(100 * REDUCTION_ERROR_LIMIT)
    assert mode_w.values["full_hz"] == 2.0 and mode_w.values["frequency_hz"] == 5.0
    assert mode_w.values["limit_percent"] == pytest.approx(100 * MODE_SHIFT_LIMIT)
    assert hop_w.values["percent"] == pytest.approx(20.0)
    # each reduction flag names the recommended order with its measured error and bound
    assert "order 8 keeps the hop" in err_w.message and "(--order 8)" in err_w.message
    assert "bound 3.1%" in err_w.message
    assert eq27_w.values == {"eq27_hz": 14.3, "hop_hz": 18.9}
    assert fake.warnings == tuple(w.message for w in fake.diagnostics)
    assert eq27_w.message == BuildFlag.NO_HOP_PAIR.template.format(eq27_hz=14.3, hop_hz=18.9)
    assert eq27_w.to_dict()["flag"] == "NO_HOP_PAIR"
    # below every limit: no reduction flag
    object.__setattr__(fake, "check", ok)
    object.__setattr__(fake, "wheel_hop_mode", types.SimpleNamespace(frequency_hz=12.2))
    assert fake.diagnostics == ()


def test_result_json_flags_beside_warnings(setup):
    _, _, r = setup
    doc = json.loads(json.dumps(r.to_result_json()))
    assert doc["flags"] == [w.flag.name for w in r.diagnostics]
    assert doc["warnings"] == list(r.warnings)
    assert [d["message"] for d in doc["diagnostics"]] == doc["warnings"]
    assert doc["supported_range"] is None  # no covariance, no sampling: nothing to support


def test_wheel_hop_table_marks_by_flag_not_by_text():
    """format_wheel_hop_table reads the flag: a note that merely mentions the hop is no mark."""
    from gqcar.build import BuildFlag
    from gqcar.wheelhop import WheelHopRow, format_wheel_hop_table

    def row(notes, flags):
        nan = float("nan")
        return WheelHopRow(
            1.0, 45.0, 12.4, 12.2, 12.3, 12.36, nan, nan, paper_baseline(), notes, flags
        )

    marked = format_wheel_hop_table([row(("reworded",), frozenset({BuildFlag.NO_HOP_PAIR}))])
    plain = format_wheel_hop_table([row(("no wheel-hop pair (a text only)",), frozenset())])
    assert marked.splitlines()[2].endswith("*") and len(marked.splitlines()) == 4
    assert not plain.splitlines()[2].endswith("*") and len(plain.splitlines()) == 3


# ------------------------------------- where the data say nothing; model form
def _small_covariance(model, scale=1e-3, seed=5):
    """A rank-3 covariance of the fitted class (x'(0) = 0, reciprocity): fast to propagate."""
    from gqcar import uncertainty as U

    sig, om, r, D = U.modal_arrays(model)
    theta = U.pack(sig, om, r, D)
    T = U.fit_structure(model.n_pairs, ("FL", "FR", "RL", "RR")).expansion()
    L = np.random.default_rng(seed).normal(size=(theta.size, 3)) * np.abs(theta)[:, None] * scale
    L = T @ np.linalg.lstsq(T, L, rcond=None)[0]
    return U.ModelCovariance(theta, L @ L.T, L, model.n_pairs, float("nan"), 0, 0)


@pytest.fixture(scope="module")
def supported(setup):
    from gqcar.build import Sampling

    model, car, _ = setup
    cov = _small_covariance(model)
    grid = np.geomspace(0.2, 60.0, 120)
    r = build(model, car, covariance=cov, sampling=Sampling(0.02, 1.5), uncertainty_grid_hz=grid)
    return model, car, cov, grid, r


def test_supported_range_flags_the_hop_above_the_highest_mode(supported):
    """The synthetic body's modes end at 7.5 Hz: the hop of G_red (~12 Hz) is unsupported."""
    from gqcar.build import BuildFlag
    from gqcar.uncertainty import SupportLimit

    model, _, _, _, r = supported
    highest = float(np.max(np.hypot(model.sigma, model.omega))) / (2 * np.pi)
    rng = r.supported
    assert rng.nyquist_hz == pytest.approx(25.0, rel=1e-12)  # 1 / (2 * 0.02 s)
    assert rng.low_hz == pytest.approx(1 / 1.5, rel=1e-12)
    assert rng.high_hz == pytest.approx(highest, rel=1e-12)
    assert rng.high_limit is SupportLimit.HIGHEST_MODE
    assert BuildFlag.HOP_ABOVE_SUPPORTED_RANGE in r.flags
    (hop,) = [w for w in r.diagnostics if w.flag is BuildFlag.HOP_ABOVE_SUPPORTED_RANGE]
    assert hop.values["frequency_hz"] == r.wheel_hop_hz
    assert hop.values["high_hz"] == pytest.approx(highest, rel=1e-12)
    above = sorted(
        m.frequency_hz for m in r.modes if m.frequency_hz > highest and m is not r.wheel_hop_mode
    )
    flagged = sorted(
        w.values["frequency_hz"]
        for w in r.diagnostics
        if w.flag is BuildFlag.POLE_ABOVE_SUPPORTED_RANGE
    )
    assert flagged == pytest.approx(above)
    text = r.summary()
    assert "supported range: the recording supports 0.667-" in text
    assert "WARNING: the wheel hop of G_red" in text
    doc = json.loads(json.dumps(r.to_result_json()))
    assert doc["supported_range"]["high_limit"] == "HIGHEST_MODE"
    assert "HOP_ABOVE_SUPPORTED_RANGE" in doc["flags"]
    assert doc["model_form"]["status"] == "NOT_AVAILABLE"
    assert "--compare" in doc["model_form"]["message"]
    # the report's standard-error lines (issue 13 item 2)
    assert re.search(r"wheel hop \(G_red\) \d+\.\d+ \+/- \S+ Hz", text)


def test_model_form_comparison_against_the_chain(supported):
    """Order j against a second model: the largest |G_ii| difference recomputed with the
    pointwise chain of gqcar.chain (an independent implementation of eq. 16-25)."""
    from gqcar import uncertainty as U
    from gqcar.build import BuildFlag, ModelFormStatus

    model, car, cov, grid, _ = supported
    sig, om, r, D = U.modal_arrays(model)
    # an extra, well-damped pair at 40 Hz, residues 5 % of the largest, purely imaginary
    # (so sum_k Re r_k = 0 stays: x'(0) = 0) and symmetric (reciprocity): order j + 1
    from gqcar.modal import ModalModel

    extra = 1j * 0.05 * np.abs(r).max() * (np.eye(4) + 0.2)
    w40 = 2 * np.pi * 40.0
    other = ModalModel(
        sigma=np.append(sig, 0.2 * w40),
        omega=np.append(om, w40 * np.sqrt(1 - 0.04)),
        residues_m_per_N=np.concatenate([r, extra[:, :, None]], axis=2),
        static_compliance_m_per_N=D,
    )
    res = build(
        model, car, covariance=cov, sampling=None, compare_with=other, uncertainty_grid_hz=grid
    )
    assert res.model_form_status is ModelFormStatus.COMPARED
    cmp = res.model_form
    assert cmp.n_pairs == (model.n_pairs, model.n_pairs + 1)
    s = 2j * np.pi * grid
    g0 = np.abs(chain_frequency_response(model, car, s)[:, 0, 0])
    g1 = np.abs(chain_frequency_response(other, car, s)[:, 0, 0])
    rel = np.abs(g0 - g1) / g1
    assert cmp.max_relative_difference == pytest.approx(rel.max(), rel=1e-8)
    assert cmp.at_hz == grid[np.argmax(rel)]
    z = np.abs(g0 - g1) / res.uncertainty.G_abs_std
    assert cmp.max_z == pytest.approx(z.max(), rel=1e-8)
    assert (BuildFlag.MODEL_FORM in res.flags) == (z.max() > U.MODEL_FORM_Z)
    assert z.max() > U.MODEL_FORM_Z  # 5 % of a residue is many 1e-3 standard errors
    assert "model form: order" in res.summary()
    doc = json.loads(json.dumps(res.to_result_json()))
    assert doc["model_form"]["comparison"]["n_pairs"] == [model.n_pairs, model.n_pairs + 1]
    assert "MODEL_FORM" in doc["flags"]


def test_model_form_status_without_a_comparison(setup):
    from gqcar.build import ModelFormStatus

    model, car, _ = setup
    j = model.n_pairs
    rows = [{"n_pairs": j + 1, "admissible": False, "verdict": "rejected: rank-deficient"}]
    r = build(model, car, order_selection=rows)
    assert r.model_form_status is ModelFormStatus.NO_UNCERTAINTY  # no covariance
    cov = _small_covariance(model)
    grid = np.geomspace(0.5, 30.0, 20)
    r = build(model, car, covariance=cov, order_selection=rows, uncertainty_grid_hz=grid)
    assert r.model_form_status is ModelFormStatus.NOT_ADMISSIBLE
    assert r.model_form_values["verdict"] == "rejected: rank-deficient"
    assert f"rejected order {j + 1} (rejected: rank-deficient)" in r.summary()
    assert r.supported is None and "supported range: not determined" in r.summary()
