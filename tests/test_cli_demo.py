"""``gqcar demo`` and ``gqcar tables`` through the CLI entry point, and the README's example.

The demo is the main job: it fits ``data/fox`` (the reference vehicle's simulated
step tests), builds G_11 and its order-6 reduction and writes MODEL.json and
RESULT.json.  Its numbers are checked here against the reference vehicle's exact
G_11 (``gqcar.reference.fox_like``), computed in the test, with tolerances of
twice the figures documented in README.md ("Accuracy against the reference
vehicle", "Body modes identified from the step tests").  The demo runs once per
session (tens of seconds).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gqcar.cli import main
from gqcar.io.car_toml import default_car_path, read_car
from gqcar.reference import fox_like

ROOT = Path(__file__).parents[1]
README = ROOT / "README.md"

# README "Body modes identified from the step tests": relative error of sigma / omega in %
# per body mode; "0.00 %" is read as < 0.005 %.
# README: the default fit of data/fox (rank-one residues) within 0.000018 % (sigma) and
# 0.0000063 % (omega)
DOC_MODES_AUTO = dict.fromkeys(("roll", "heave", "pitch"), (1.8e-5, 6.3e-6))
DOC_MODES_J3_FREE = {"roll": (0.09, 0.07), "heave": (0.65, 0.01), "pitch": (0.04, 0.01)}


def _run(argv: list[str]) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    rc, text = _run(["demo", "-o", str(out)])
    return rc, text, out


@pytest.fixture(scope="session")
def reference():
    car = read_car(default_car_path())
    return fox_like(), car


def _body_modes(vehicle) -> dict[str, tuple[float, float]]:
    return {
        m.kind: (m.sigma_per_s, m.omega_rad_s)
        for m in vehicle.modes(max_frequency_hz=5.0)
        if m.kind in ("roll", "heave", "pitch")
    }


def _check_body_modes(sigma, omega, vehicle, documented_pct) -> None:
    """Each reference body mode has a fitted pair within twice the documented error."""
    sigma, omega = np.asarray(sigma), np.asarray(omega)
    for kind, (s_ref, w_ref) in _body_modes(vehicle).items():
        k = int(np.argmin(np.abs(omega - w_ref)))
        tol_s, tol_w = (2e-2 * x for x in documented_pct[kind])
        assert sigma[k] == pytest.approx(s_ref, rel=tol_s), kind
        assert omega[k] == pytest.approx(w_ref, rel=tol_w), kind


def test_demo_exit_status_and_files(demo):
    rc, text, out = demo
    assert rc == 0, text[-2000:]
    names = {p.name for p in out.iterdir()}
    figures = {
        "figure05_fit.png",
        "figure05_orders.png",
        "figure10_orders.png",
        "figure11_reduction.png",
        "figure12_front_stiffness.png",
        "figure13_front_damping.png",
        "figure14_rear_damping.png",
        "figure15_unsprung_mass.png",
        "figure17_quarter_car.png",
    }
    assert figures | {"MODEL.json", "RESULT.json"} <= names
    for name in figures:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert f"wrote {out / 'MODEL.json'}, {out / 'RESULT.json'}" in text


def test_demo_model_json(demo, reference):
    """MODEL.json: the recommended fit (automatic order, constrained) finds the body modes."""
    _, _, out = demo
    vehicle, _ = reference
    doc = json.loads((out / "MODEL.json").read_text())
    assert doc["format"] == "gqcar.ModalModel/2"
    sigma, omega = np.array(doc["sigma"]), np.array(doc["omega"])
    # README: auto picks j = 8 on data/fox: body modes, frame torsion, the 50-55 Hz frame
    # modes aliased below pi/T, and a residual pair at omega ~ 0 (info.residual_pairs)
    assert doc["n_pairs"] == 8 == sigma.size == omega.size
    assert doc["info"]["residual_pairs"] == [0] and omega[0] < 1e-3 * np.pi / 0.02
    assert np.all(np.diff(omega) >= 0) and np.all(sigma > 0)
    _check_body_modes(sigma, omega, vehicle, DOC_MODES_AUTO)
    # the bundled tests are 1 kN steps
    assert doc["force_N"] == pytest.approx(dict.fromkeys(("FL", "FR", "RL", "RR"), 1000.0))


def test_demo_result_json_against_reference_vehicle(demo, reference):
    """RESULT.json against the exact G_11 of the reference vehicle (README accuracy table)."""
    _, _, out = demo
    vehicle, car = reference

    def strict(token):  # NaN and Infinity are not JSON: a strict parser rejects them
        raise AssertionError(f"RESULT.json holds {token}")

    res = json.loads((out / "RESULT.json").read_text(), parse_constant=strict)
    assert res["wheel"] == "FL"
    # built like `gqcar build` of the MODEL.json: with the fit's covariance.  Noise-free
    # data fit to round-off, so the standard errors are tiny against the values
    u = res["uncertainty"]
    assert u is not None and 0.0 < u["dc_gain_std"] < 1e-6 * res["dc_gain"]
    assert len(u["G_abs_std"]) == len(u["freq_hz"]) == len(u["G_abs"])
    dc_exact = float(np.real(vehicle.ground_to_body(np.array([0.0]), car)[0, 0, 0]))
    hop_exact = vehicle.wheel_hop_hz(car, "FL")
    # DC gain documented as 0.000 % (full order and MatchDC reduction): < 5e-6, twice 1e-5
    assert res["dc_gain"] == pytest.approx(dc_exact, rel=1e-5)
    red = res["reduced"]
    assert red["order"] == 6 and len(red["den"]) == 7
    num, den = np.array(red["num"]), np.array(red["den"])
    assert num[-1] / den[-1] == pytest.approx(dc_exact, rel=1e-5)
    # G_red against the exact G_11 over 0.1-25 Hz: documented 3.12 %, twice 6.24 %
    f = np.geomspace(0.1, 25.0, 400)
    s = 2j * np.pi * f
    exact = vehicle.ground_to_body(s, car)[:, 0, 0]
    g_red = np.polyval(num, s) / np.polyval(den, s)
    err = np.max(np.abs(g_red - exact)) / np.max(np.abs(exact))
    assert 0.01 < err <= 0.0624  # order 6 drops the frame torsion pair: not exact either
    # wheel hop: G_red's pole documented 1.22 %, twice 2.44 %
    assert res["wheel_hop_hz"] == pytest.approx(hop_exact, rel=0.0244)
    poles = np.roots(den)
    assert np.min(np.abs(np.abs(poles) / (2 * np.pi) - res["wheel_hop_hz"])) < 1e-6 * hop_exact
    # eq. (27) for the Table 2/3 car: sqrt((250 + 23.6) N/mm / 45 kg) / 2 pi = 12.41 Hz
    assert res["wheel_hop_eq27_hz"] == pytest.approx(np.sqrt(273.6e3 / 45.0) / (2 * np.pi))
    # README: "full-order G from the fit (48 states)" for j = 5: 2 j = 10 modal states per
    # excited corner (40) and the 8 states of the 4 wheels; a fit with a residual
    # compliance adds one Maxwell state per corner
    j = res["model"]["n_pairs"]
    maxwell = 4 if res["model"]["static_compliance"] else 0
    assert res["full_order"] == 8 * j + 8 + maxwell
    hsv = np.array(res["hankel_singular_values"])
    assert np.all(np.diff(hsv) <= 0) and hsv[-1] >= 0
    # the validation block: the demo's own numbers agree with the errors computed here
    val = res["validation"]
    assert val["reference_dc_gain"] == pytest.approx(dc_exact, rel=1e-12)
    assert val["reference_wheel_hop_hz"] == pytest.approx(hop_exact, rel=1e-12)
    # max over a finer grid than ours: at least our value, not much above it
    assert err * (1 - 1e-3) <= val["reduced"]["max_rel_error"] <= err * 1.05
    assert val["reduced"]["max_rel_error"] <= 0.0624
    assert val["full_order_chain"]["max_rel_error"] <= 2 * 0.0018  # documented 0.18 %
    assert val["reduced_order_8"]["max_rel_error"] <= 2 * 0.0020  # documented 0.20 %
    assert val["quarter_car"]["dc_gain_rel_error"] == pytest.approx(0.406, abs=0.005)
    # the paper's j = 3 without constraints, frequency-domain chain: documented 3.59 %
    j3 = res["paper_j3_unconstrained"]
    assert j3["n_pairs"] == 3
    assert j3["frequency_domain_full_order"]["max_rel_error"] <= 2 * 0.0359


def test_demo_prints_the_studies(demo):
    """Section 10.1c: damping leaves the steady state unchanged; Table 4 is printed."""
    _, text, _ = demo
    m = re.search(r"damping changes it by at most (\S+) % \(paper 10\.1c", text)
    assert m is not None and float(m.group(1)) < 1e-6
    assert "Table 4: unsprung mass" in text


@pytest.fixture(scope="session")
def tables():
    return _run(["tables"])


def test_tables_j3_rows_are_the_body_modes(tables):
    """Table 1 at j = 3 without constraints: the body modes within twice the README's errors."""
    rc, text = tables
    assert rc == 0
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("3 "))
    rows = [lines[start + k].split("|")[0].split() for k in range(3)]
    sigma = [float(r[-2]) for r in rows]
    omega = [float(r[-1]) for r in rows]
    # printed with 3 decimals: a rounding of 5e-4 is below every tolerance used
    _check_body_modes(sigma, omega, fox_like(), DOC_MODES_J3_FREE)
    # j = 1 and 2 rows exist above it: 1 + 2 rows
    t1 = lines[start - 3 : start]
    assert t1[0].lstrip().startswith("1 ") and t1[1].lstrip().startswith("2 ")
    assert "Table 6" in text


def _readme_example() -> tuple[str, str]:
    """The code block of README section "Python" and the block printed after it."""
    text = README.read_text()
    section = text[text.index("### Python") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    printed = re.search(r"prints\n\n```\n(.*?)```", section, re.S).group(1)
    return code, printed


def test_readme_python_example():
    """The README example prints sigma and omega to the digits shown there."""
    code, printed = _readme_example()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README.md", "exec"), {})
    got = buf.getvalue().splitlines()

    def arrays(line: str) -> tuple[np.ndarray, np.ndarray]:
        a, b = re.findall(r"\[([^\]]*)\]", line)
        return np.array(a.split(), float), np.array(b.split(), float)

    want_s, want_w = arrays(printed.splitlines()[0])
    got_s, got_w = arrays(got[0])
    # numpy prints 8 decimals: one unit in the last place (round-off between BLAS builds)
    np.testing.assert_allclose(got_s, want_s, rtol=0, atol=1e-8)
    np.testing.assert_allclose(got_w, want_w, rtol=0, atol=1e-8)
    # the fit recovers the generating poles (in omega order) within 4 of its printed
    # standard errors (rows "k  sigma +- se  omega +- se ...")
    true_s, true_w = np.array([1.5, 5.9, 3.0]), np.array([12.4, 16.7, 17.3])
    num = r"([-+0-9.e]+)"
    rows = [re.match(rf"\s+(\d)\s+{num} ± {num}\s+{num} ± {num}", line) for line in got]
    rows = [r for r in rows if r is not None]
    assert [int(r.group(1)) for r in rows] == [1, 2, 3]
    se_s = np.array([float(r.group(3)) for r in rows])
    se_w = np.array([float(r.group(5)) for r in rows])
    assert np.all(np.abs(got_s - true_s) <= 4 * se_s)
    assert np.all(np.abs(got_w - true_w) <= 4 * se_w)
    # every line the README shows is still printed (a changed report is a stale README)
    missing = [line for line in printed.splitlines() if line not in got]
    assert missing == []


def test_demo_table4_full_order_hop(demo, reference):
    """Table 4's full-order column, every row: README documents the full-order hop to 0.01 %.

    The full-order hop is the mode with the largest kinetic-energy share in the
    wheel's unsprung mass (``gqcar.hop``), the reference's own definition; the
    four hop modes lie within 12.36-12.50 Hz, so a wrong pick is >= 0.09 % off
    (0.8 % between the two modes of the front axle at 75 %).
    """
    from gqcar.io.car_toml import apply_override

    _, text, _ = demo
    vehicle, car = reference
    rows = {
        int(m.group(1)): line.split()
        for line in text.splitlines()
        if (m := re.match(r"\s+\d+\.\d\d\s+(75|100|125)%\s", line))
    }
    assert sorted(rows) == [75, 100, 125]
    for pct, cols in rows.items():
        full_g, ref = float(cols[4]), float(cols[5])
        c = apply_override(car, "unsprung.mass_kg.front", 45.0 * pct / 100.0)
        assert ref == pytest.approx(vehicle.wheel_hop_hz(c, "FL"), abs=0.005), pct
        # twice 0.01 %, plus the two printed roundings (2 decimals, 0.005 each)
        assert full_g == pytest.approx(ref, abs=2e-4 * ref + 0.01), pct
