"""Parametric studies (gqcar.study, gqcar study): batched variants equal one-at-a-time builds."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gqcar.build import build
from gqcar.chain import ground_to_body
from gqcar.errors import InputError
from gqcar.params import paper_baseline
from gqcar.study import parse_value, parse_vary, run_study, variant_cars

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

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
    assert np.all(np.isfinite(res.resonance_hz[:, 0]))
    assert np.all(res.overshoot_pct >= 0) and np.all(res.settling_time_s > 0)
    assert "variants" in res.format_table()
    csv = res.to_csv().splitlines()
    assert len(csv) == len(res) + 1 and csv[0].startswith("variant,")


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
    res = run_study(model, paper_baseline(), [(KF, vals)], progress=lambda d, n: seen.append(d))
    assert len(res) == 1000 and seen[0] == 0 and seen[-1] == 1000 and len(seen) > 2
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


def test_reduced_column_on_request_above_the_auto_limit(model):
    vals = np.linspace(20.0, 30.0, 256)  # with the baseline 257 > REDUCE_AUTO_MAX variants
    res = run_study(model, paper_baseline(), [(KF, vals)], reduce=True)
    assert res.reduced_note == "" and np.all(np.isfinite(res.wheel_hop_reduced_hz))
    for v in (0, 150, 256):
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
