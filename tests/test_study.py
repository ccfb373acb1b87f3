"""Parametric studies (gqcar.study, gqcar study): batched variants equal one-at-a-time builds."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from gqcar.build import build
from gqcar.chain import ground_to_body
from gqcar.errors import InputError
from gqcar.params import paper_baseline
from gqcar.quarter_car import QuarterCar
from gqcar.study import CHUNK, SETTLING_BAND, parse_value, parse_vary, run_study, variant_cars

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)
_spec_qc = importlib.util.spec_from_file_location(
    "_quarter_car_cases", Path(__file__).with_name("test_quarter_car.py")
)
qc = importlib.util.module_from_spec(_spec_qc)
_spec_qc.loader.exec_module(qc)

KF = "suspension.stiffness_N_per_mm.front"
CF = "suspension.damping_Ns_per_mm.front"
CR = "suspension.damping_Ns_per_mm.rear"


@pytest.fixture(scope="module")
def model():
    return syn.paper_body_model(seed=1)[1]


def test_parse_vary_and_percentages():
    v = parse_vary(f"{KF}=+25%,+50%")
    assert v.key == KF and v.values == ("+25%", "+50%")
    assert v.resolve(paper_baseline()) == pytest.approx((29.5, 35.4))
    assert parse_value("75%", 45.0) == pytest.approx(33.75)
    assert parse_value("-10%", 20.0) == pytest.approx(18.0)
    assert parse_value("12.5", 1.0) == 12.5
    assert parse_value(3, 1.0) == 3.0
    for bad in ("abc", "1,2", "%", "nan", "inf"):
        with pytest.raises(InputError, match="key"):
            parse_value(bad, 1.0, "key")
    for bad in ("noequals", "=1,2", f"{KF}=", f"{KF}=1,,2"):
        with pytest.raises(InputError, match="--vary|empty value"):
            parse_vary(bad)


def test_signed_number_without_percent_is_refused():
    """Issue: --vary ...=+25 silently became 25 N/mm; now it asks for % or an absolute value."""
    for spec in ("+25", "-3", "+2.5e1"):
        with pytest.raises(
            InputError,
            match=rf"^{KF}: '{re.escape(spec)}' is ambiguous: write {re.escape(spec)}% for a "
            r"change relative to the baseline \(23\.6 N/mm\), or an unsigned absolute value",
        ):
            parse_value(spec, 23.6, KF)
    assert parse_value("25", 23.6, KF) == 25.0
    assert parse_value("+25%", 23.6, KF) == pytest.approx(29.5)
    assert parse_value("25 N/mm", 23.6, KF) == 25.0
    assert parse_value("0.9 N s/mm", 0.62, CF) == 0.9
    assert parse_value("0.9 Ns/mm", 0.62, CF) == 0.9
    with pytest.raises(
        InputError, match=rf"^{KF}: value '25 N/m' is in 'N/m', but this key is in N/mm"
    ):
        parse_value("25 N/m", 23.6, KF)
    with pytest.raises(InputError, match=r"this key is in kg"):
        parse_value("45 g", 45.0, "unsprung.mass_kg.front")


def test_implausible_variant_is_refused():
    # 23600 N/mm (N/m typed) against 34.9 N/mm at the rear: 676.2x apart
    with pytest.raises(
        InputError,
        match=r"^variant suspension\.stiffness_N_per_mm\.front=23600 .*"
        r"front = 23600 and rear = 34\.9 are 676\.2x apart",
    ):
        variant_cars(paper_baseline(), [(KF, ["23600"])])
    # both axles: the ratio is fine, eq. (27) is not
    with pytest.raises(InputError, match=r"wheel-hop estimate .* is 119 Hz"):
        variant_cars(
            paper_baseline(),
            [
                (KF, ["23600"]),
                ("test.stiffness_N_per_mm.front", ["25000"]),
                ("test.stiffness_N_per_mm.rear", ["30000"]),
                ("suspension.stiffness_N_per_mm.rear", ["34900"]),
            ],
        )


def test_bad_keys_and_values_name_the_key():
    car = paper_baseline()
    with pytest.raises(InputError, match="suspension.stifness"):
        variant_cars(car, [("suspension.stifness_N_per_mm.front", [1.0])])
    with pytest.raises(InputError, match=KF):
        variant_cars(car, [(KF, ["-200%"])])
    with pytest.raises(InputError, match=KF):
        variant_cars(car, [f"{KF}=1", f"{KF}=2"])


def test_cartesian_product_and_labels():
    cars, labels, values = variant_cars(paper_baseline(), [(KF, [20, 30]), (CF, ["+50%"])])
    assert labels[0] == "baseline" and len(cars) == 3
    np.testing.assert_allclose(values[KF], [23.6, 20, 30])
    np.testing.assert_allclose(values[CF], [0.62, 0.93, 0.93])


def test_batched_equals_one_at_a_time(model):
    car = paper_baseline()
    res = run_study(
        model, car, [(KF, ["+25%"]), ("unsprung.mass_kg.front", ["75%", "125%"])], reduce=True
    )
    s = 2j * np.pi * res.freq_hz
    for v, c in enumerate(res.cars):
        g = ground_to_body(model, c).subsystem(0, 0)
        H = g.frequency_response(s)[:, 0, 0]
        assert np.max(np.abs(res.response[v] - H)) <= 1e-9 * np.max(np.abs(H))
        y = g.step_response(res.t_s)[:, 0]
        assert np.max(np.abs(res.step[v] - y)) <= 1e-9 * np.max(np.abs(y))
        b = build(model, c)
        assert res.dc_gain[v] == pytest.approx(b.dc_gain, rel=1e-9)
        assert res.wheel_hop_reduced_hz[v] == pytest.approx(b.wheel_hop_hz, rel=1e-9)
        assert res.step[v, -1] == pytest.approx(b.dc_gain, rel=2e-2)
        # features of the one-at-a-time responses: overshoot over the DC gain; the body
        # resonance within one step of the log grid of the grid's largest |G|
        assert res.overshoot_pct[v] == pytest.approx(
            100.0 * (y.max() - b.dc_gain) / b.dc_gain, rel=1e-6
        )
        k = int(np.argmax(np.abs(H)))
        step = res.freq_hz[1] / res.freq_hz[0]
        assert np.nanmin(np.abs(np.log(res.resonance_hz[v] / res.freq_hz[k]))) <= np.log(step)
        # the refined peak exceeds the sampled one by at most the log-log curvature, ~1/zeta^2
        # ~ 100 for these modes, times (h/2)^2 / 2 = 4e-6: 4e-4
        assert np.nanmax(res.peak_magnitude[v]) == pytest.approx(np.abs(H[k]), rel=1e-3)
    assert "variants" in res.format_table()
    csv = res.to_csv().splitlines()
    assert len(csv) == len(res) + 1 and csv[0].startswith("variant,")


def _exact_step(q: QuarterCar):
    """Unit-step response of X_s/U as a function of t: partial fractions of H(s)/s (scipy)."""
    M, C, K, bk, bc = qc.mck(q)
    ms, mu = q.sprung_mass_kg, q.unsprung_mass_kg
    # X_s/U = (c_s s + k_s)(c_t s + k_t) / det(K + sC + s^2 M), det from the 2x2 matrices
    num = np.polymul([C[0, 1], K[0, 1]], [-bc[1], -bk[1]])
    den = np.polysub(
        np.polymul([ms, C[0, 0], K[0, 0]], [mu, C[1, 1], K[1, 1]]),
        np.polymul([C[0, 1], K[0, 1]], [C[0, 1], K[0, 1]]),
    )
    r, p, _ = scipy.signal.residue(num, np.polymul(den, [1.0, 0.0]))
    return r, p


def _step_at(r: np.ndarray, p: np.ndarray, t) -> np.ndarray:
    return np.real(np.exp(np.multiply.outer(np.atleast_1d(t), p)) @ r)


def test_features_equal_classic_quarter_car():
    """Resonances, peaks, overshoot, settling, DC gain and hop against a classic quarter car.

    Separate sprung masses on the rig make G_11 exactly the quarter car of corner FL
    (``test_quarter_car.decoupled_body_model``); the expected values are computed here from
    its equations of motion: |X_s/U| maximised by scipy, the step response from partial
    fractions, the hop from the quadratic eigenvalue problem.
    """
    car = paper_baseline()
    m_s = 137.0
    res = run_study(
        qc.decoupled_body_model(car, m_s),
        car,
        [(CF, ["100%", "200%"]), ("unsprung.mass_kg.front", ["75%", "125%"])],
    )
    assert len(res) == 5
    t = res.t_s
    dt = t[1] - t[0]
    lf = np.log(res.freq_hz)
    for v, c in enumerate(res.cars):
        q = QuarterCar.from_car(c, "FL", sprung_mass_kg=m_s)
        H = qc.exact_body_response(q, 2j * np.pi * res.freq_hz)
        np.testing.assert_allclose(res.response[v], H, rtol=1e-9)

        # resonances: the two local maxima of |X_s/U| (body bounce, wheel hop); none more
        def logmag(x, q=q):
            return -np.log(np.abs(qc.exact_body_response(q, [2j * np.pi * np.exp(x)])[0]))

        mag = np.abs(H)
        idx = np.flatnonzero((mag[1:-1] > mag[:-2]) & (mag[1:-1] >= mag[2:])) + 1
        assert idx.size == 2
        for k, i in enumerate(idx):
            opt = scipy.optimize.minimize_scalar(
                logmag, bounds=(lf[i - 1], lf[i + 1]), method="bounded", options={"xatol": 1e-12}
            )
            # a parabola through log|G| at 3 points of the log grid, step h = ln(1000)/1199
            # = 5.8e-3: its vertex is off by O(h^2) = 3.3e-5 times the peak's |y^(3) / y''|
            # (up to 2.4 for the broad hop peak at double damping: 7.8e-5 measured); the
            # peak value by O(h^2) of the curvature (1.8e-5 measured).  Half a grid step
            # (2.9e-3), what an unrefined argmax gives, fails both.
            assert res.resonance_hz[v, k] == pytest.approx(np.exp(opt.x), rel=2e-4)
            assert res.peak_magnitude[v, k] == pytest.approx(np.exp(-opt.fun), rel=5e-5)
        assert np.isnan(res.resonance_hz[v, 2]) and np.isnan(res.peak_magnitude[v, 2])
        # step response: the exact one on the same grid, overshoot from its samples
        r, p = _exact_step(q)
        y = _step_at(r, p, t)
        np.testing.assert_allclose(res.step[v], y, rtol=0, atol=1e-10)
        assert res.dc_gain[v] == pytest.approx(1.0, rel=1e-12)  # Appendix D: unity
        assert res.overshoot_pct[v] == pytest.approx(100.0 * (y.max() - 1.0), rel=1e-8)
        # the continuous maximum exceeds the sampled one by at most max|y''| dt^2 / 8,
        # |y''| <= sum |r_k| |p_k|^2
        opt = scipy.optimize.minimize_scalar(
            lambda x, r=r, p=p: -_step_at(r, p, x)[0],
            bounds=(t[np.argmax(y) - 1], t[np.argmax(y) + 1]),
            method="bounded",
            options={"xatol": 1e-10},
        )
        bound = np.sum(np.abs(r) * np.abs(p) ** 2) * dt**2 / 8
        assert -1e-12 <= -opt.fun - y.max() <= bound

        # settling: the last 2 % band crossing lies in the grid step before the reported time
        def err(x, r=r, p=p):
            return abs(_step_at(r, p, x)[0] - 1.0) - SETTLING_BAND

        ts = res.settling_time_s[v]
        assert err(ts - dt) > 0 >= max(err(x) for x in t[t >= ts])
        crossing = scipy.optimize.brentq(err, ts - dt, ts)
        assert ts - dt < crossing <= ts
        # wheel hop: full order and G_red (order 6 >= the 4 states observable from corner 1)
        hop_hz = abs(qc.exact_modes(q)[1]) / (2 * np.pi)
        assert res.wheel_hop_hz[v] == pytest.approx(hop_hz, rel=1e-9)
        assert res.wheel_hop_reduced_hz[v] == pytest.approx(hop_hz, rel=1e-8)
    # doubling the front damping at the same wheel mass lowers the overshoot and the body
    # peak; it raises the body's response at the hop (the stiffer damper couples the wheel)
    for lo, hi in ((1, 3), (2, 4)):
        assert res.overshoot_pct[hi] < res.overshoot_pct[lo]
        assert res.peak_magnitude[hi, 0] < res.peak_magnitude[lo, 0]
        assert res.peak_magnitude[hi, 1] > res.peak_magnitude[lo, 1]


def test_dc_gain_unchanged_by_damping(model):
    """Paper 10.1c: damping changes leave the steady state unchanged."""
    res = run_study(model, paper_baseline(), [(CF, ["+50%", "+100%"]), (CR, ["+50%", "+100%"])])
    np.testing.assert_allclose(res.dc_gain, res.dc_gain[0], rtol=1e-10)
    assert np.all(np.diff(res.peak_magnitude[[0, 2, 4], 0]) < 0)  # more front damping: lower peak


def test_progress_counts_variants(model):
    """Issue: the counter said 6/6 for 3 variants (kernel and reductions counted twice)."""
    for reduce, expected in ((True, [0, 1, 2, 3]), (False, [0, 3])):
        seen: list = []
        run_study(
            model,
            paper_baseline(),
            [(KF, ["+25%", "+50%"])],
            reduce=reduce,
            progress=lambda d, n, seen=seen: seen.append((d, n)),
        )
        assert seen == [(d, 3) for d in expected]


def test_thousand_variants(model):
    vals = np.linspace(15.0, 40.0, 999)
    seen = []
    # coarser grids than the defaults: the chunking does not depend on them
    res = run_study(
        model,
        paper_baseline(),
        [(KF, vals)],
        progress=lambda d, n: seen.append(d),
        freq_hz=np.geomspace(0.1, 100.0, 240),
        t_s=np.arange(301) * 0.01,
    )
    # progress after each chunk of CHUNK = 128 variants, the last one padded; the
    # boundary variants checked below assume that chunk size
    assert CHUNK == 128
    assert len(res) == 1000 and seen == [0, *range(128, 1000, 128), 1000]
    assert np.all(np.isfinite(res.dc_gain)) and np.all(np.isfinite(res.wheel_hop_hz))
    # above REDUCE_AUTO_MAX the reduced column is empty and the result says why
    assert np.all(np.isnan(res.wheel_hop_reduced_hz))
    assert res.reduced_note.startswith("not computed: 1000 variants > 256")
    assert "hop_r: not computed: 1000 variants > 256" in res.format_table()
    assert res.to_dict()["reduced_note"] == res.reduced_note
    # chunk boundaries (CHUNK = 128): each variant is its own car, one at a time
    for v in (1, 127, 128, 129, 255, 256, 999):
        g = ground_to_body(model, res.cars[v]).subsystem(0, 0)
        assert res.values[KF][v] == pytest.approx(vals[v - 1], rel=1e-15)
        assert res.dc_gain[v] == pytest.approx(build(model, res.cars[v]).dc_gain, rel=1e-9)
        y = g.step_response(res.t_s)[:, 0]
        assert np.max(np.abs(res.step[v] - y)) <= 1e-9 * np.max(np.abs(y))


def test_reduced_column_on_request_above_the_auto_limit(model, monkeypatch):
    import gqcar.study

    # the limit is read per call: 3 here, so that 4 variants are above it without paying
    # for 257 balanced reductions
    monkeypatch.setattr(gqcar.study, "REDUCE_AUTO_MAX", 3)
    vals = np.linspace(20.0, 30.0, 3)  # with the baseline 4 > REDUCE_AUTO_MAX variants
    auto = run_study(model, paper_baseline(), [(KF, vals)])
    assert auto.reduced_note.startswith("not computed: 4 variants > 3")
    assert np.all(np.isnan(auto.wheel_hop_reduced_hz))
    res = run_study(model, paper_baseline(), [(KF, vals)], reduce=True)
    assert res.reduced_note == "" and np.all(np.isfinite(res.wheel_hop_reduced_hz))
    for v in range(4):
        assert res.wheel_hop_reduced_hz[v] == pytest.approx(
            build(model, res.cars[v]).wheel_hop_hz, rel=1e-9
        )


def test_cli(tmp_path, model, capsys):
    from gqcar.cli import main

    mj = tmp_path / "model.json"

    mj.write_text(json.dumps(model.to_dict()))
    toml = str(Path(__file__).parents[1] / "src/gqcar/data/paper.toml")
    out = tmp_path / "out"
    assert main(["study", str(mj), toml, "--vary", f"{KF}=+25%,+50%", "-o", str(out)]) == 0
    assert (out / "study.csv").read_text().count("\n") == 4
    assert (out / "study.png").stat().st_size > 0
    doc = json.loads((out / "study.json").read_text())
    import jsonschema

    schema = Path(__file__).parents[1] / "docs" / "schemas" / "study.schema.json"
    jsonschema.validate(doc, json.loads(schema.read_text()))
    assert doc["n_variants"] == 3 and doc["reduced_note"] is None
    assert [r[KF] for r in doc["variants"]] == pytest.approx([23.6, 29.5, 35.4])
    err = capsys.readouterr().err
    assert "gqcar study: 3/3 variants (100%)" in err and "/6" not in err
    amb = tmp_path / "amb"
    assert main(["study", str(mj), toml, "--vary", f"{KF}=+25", "-o", str(amb)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is ambiguous: write +25% for a change" in err
    assert not amb.exists()
    bad = tmp_path / "bad"
    assert main(["study", str(mj), toml, "--vary", "suspension.nope.front=1", "-o", str(bad)]) == 2
    assert "suspension.nope.front" in capsys.readouterr().err
    assert not bad.exists()


@pytest.fixture(scope="module")
def reference_body():
    """The reference vehicle's exact body block (forces at B1..B4 -> displacements)."""
    from gqcar.chain import BodyMatrices
    from gqcar.reference import fox_like

    vehicle = fox_like()
    ss = vehicle.body_state_space()
    return vehicle, BodyMatrices(ss.A, ss.B, ss.C, None)


@pytest.mark.parametrize("wheel", ["FL", "RL"])
def test_full_order_hop_is_the_reference_vehicles(reference_body, wheel):
    """With the exact body, G is the reference's full car: the same hop mode, to rounding.

    The reference picks by kinetic energy over its mass matrix; the study knows only the
    body's mass line.  The four hop modes lie within 1.1 % (12.36-12.50 Hz) and the two
    of one axle within 0.8 % (in phase / in antiphase), so a wrong pick is >= 0.09 % off;
    the eigenvalues of the two realisations agree to ~1e-12 (measured 4e-14).
    """
    from gqcar.hop import full_order_wheel_hop_mode
    from gqcar.io.car_toml import default_car_path, read_car

    vehicle, body = reference_body
    car = read_car(default_car_path())
    key = f"unsprung.mass_kg.{'front' if wheel[0] == 'F' else 'rear'}"
    res = run_study(
        body,
        car,
        [(key, ["75%", "125%"])],
        wheel=wheel,
        reduce=False,
        freq_hz=np.array([1.0, 10.0]),
        t_s=np.array([0.0, 1e-3]),
    )
    exact = [vehicle.wheel_hop_hz(c, wheel) for c in res.cars]
    np.testing.assert_allclose(res.wheel_hop_hz, exact, rtol=1e-9)
    mirror = {"FL": "FR", "RL": "RR"}[wheel]  # the numpy picker, at the mirrored corner
    assert full_order_wheel_hop_mode(body, res.cars[0], mirror).frequency_hz == pytest.approx(
        vehicle.wheel_hop_hz(res.cars[0], mirror), rel=1e-9
    )


def test_cli_shades_the_baselines_band_from_the_fit(tmp_path, fox_j3_free, monkeypatch):
    """With the fit's covariance in MODEL.json the overlay shades the unvaried car's 95 %
    band of |G_ii| (full order, as the overlay's curves): it brackets the baseline curve,
    its half-width is 1.96 standard errors, and it is absent without a covariance."""
    from gqcar.cli import main
    from gqcar.plots import response as plots

    drawn = {}

    def capture(freq_hz, responses, t, steps, path, title, band=None):
        drawn.update(freq=np.asarray(freq_hz), responses=responses, band=band)
        Path(path).write_bytes(b"png")
        return Path(path)

    monkeypatch.setattr(plots, "plot_variants", capture)
    doc = fox_j3_free.to_model_json()
    assert doc["covariance"] is not None
    mj = tmp_path / "model.json"
    mj.write_text(json.dumps(doc))
    toml = str(Path(__file__).parents[1] / "src/gqcar/data/paper.toml")
    argv = ["study", str(mj), toml, "--vary", f"{KF}=+0%,+50%"]
    assert main([*argv, "-o", str(tmp_path / "a")]) == 0
    label, f, lo, hi = drawn["band"]
    assert "95 %" in label
    np.testing.assert_array_equal(f, drawn["freq"])
    baseline = np.abs(next(iter(drawn["responses"].values())))  # the +0 % variant
    assert np.all(lo <= baseline) and np.all(baseline <= hi)
    half = 0.5 * (hi - lo)
    assert np.all(half > 0)
    # centred on the baseline: the study's batched modal kernel and the uncertainty's
    # state-space chain are two routes to the same G (they agree to ~1e-8)
    np.testing.assert_allclose(0.5 * (hi + lo)[lo > 0], baseline[lo > 0], rtol=1e-7)
    del doc["covariance"]
    mj.write_text(json.dumps(doc))
    assert main([*argv, "-o", str(tmp_path / "b")]) == 0
    assert drawn["band"] is None
