"""Ride metrics in parametric studies (gqcar.study with a road, gqcar study --road).

The study's ride columns come from batched, chunked kernel calls over every
variant; each must equal an independent single-car :func:`gqcar.ride.ride`
run of that variant's car (its own compile, its own grids and spectra).  The
same kernel in both, so the agreement is to rounding: 1e-12 relative.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.io.car_toml import default_car_path
from gqcar.params import CarParameters, Geometry, paper_baseline
from gqcar.ride.metrics import RoadSpec, ride
from gqcar.ride.road import Coherence
from gqcar.ride.study import plot_comfort_vs_road_holding, ride_variants
from gqcar.study import run_study

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

CF = "suspension.damping_Ns_per_mm.front"
KR = "suspension.stiffness_N_per_mm.rear"
GEOMETRY = "\n[geometry]\nwheelbase_m = 2.2\ntrack_m = 0.9\n"
SPEEDS = (15.0, 30.0)
POINTS = 401  # the comparison is like for like: any grid will do, a small one is quick
ROAD = RoadSpec("C", Coherence.ISOTROPIC)
RTOL = 1e-12


def _car() -> CarParameters:
    b = paper_baseline()
    return CarParameters(b.test, b.suspension, b.unsprung, geometry=Geometry(2.2, 0.9))


@pytest.fixture(scope="module")
def model():
    return syn.paper_body_model(seed=1)[1]


@pytest.fixture(scope="module")
def study(model):
    return run_study(
        model,
        _car(),
        [(CF, ["50%", "200%"]), (KR, ["+20%"])],
        reduce=False,
        road=ROAD,
        speeds_mps=SPEEDS,
        ride_points=POINTS,
    )


def _close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.all(np.abs(a - b) <= RTOL * np.abs(b)), (a, b)


def test_columns_equal_single_ride_runs(model, study):
    cols = study.ride_columns()
    rows = study.rows()
    assert len(study) == 3
    for v, car in enumerate(study.cars):
        one = ride(model, car, SPEEDS, ROAD, n_points=POINTS)
        for i, c in enumerate(CORNERS):
            _close(cols[f"static_tyre_load_N.{c}"][v], one.static_tyre_load_N[0, i])
            for k, sp in enumerate(SPEEDS):
                tag = f"v{sp:g}"
                for model_name, prefix in (("generalized", ""), ("quarter_car", "quarter_car.")):
                    g = one.rms[model_name]
                    rel = one.relative_tyre_load(model_name)[0, k, i]
                    want = {
                        "a_w_rms_mps2": g["a_w_rms_mps2"][0, k, i],
                        "tyre_load_rms_N": g["tyre_load_rms_N"][0, k, i],
                        "tyre_load_rel": rel,
                        "travel_rms_m": g["travel_rms_m"][0, k, i],
                    }
                    for metric, value in want.items():
                        name = f"{prefix}{metric}.{c}.{tag}"
                        _close(cols[name][v], value)
                        assert rows[v][name] == cols[name][v]
        for k, sp in enumerate(SPEEDS):
            _close(
                cols[f"a_w_max_mps2.v{sp:g}"][v],
                one.rms["generalized"]["a_w_rms_mps2"][0, k].max(),
            )
            _close(
                cols[f"quarter_car.tyre_load_rel_max.v{sp:g}"][v],
                one.relative_tyre_load("quarter_car")[0, k].max(),
            )
    # the columns differ between variants (the damping reaches the ride kernel)
    a = cols["a_w_rms_mps2.FL.v15"]
    assert np.ptp(a) > 0.05 * a[0]
    assert study.columns()[-len(cols) :] == list(cols)


def test_chunked_equals_one_call(model, study):
    """Chunks of 2 (the last padded) give the one-call numbers: no variant mixed up."""
    chunked = ride_variants(model, study.cars, SPEEDS, ROAD, n_points=POINTS, chunk=2)
    for tag in ("generalized", "quarter_car"):
        for m, arr in study.ride.rms[tag].items():
            _close(chunked.rms[tag][m], arr)
    _close(chunked.static_tyre_load_N, study.ride.static_tyre_load_N)


def test_table_and_json(study):
    table = study.format_table()
    assert "a_w@15" in table and "Fz@30" in table and "ISO 8608 class C" in table
    doc = study.to_dict()
    r = doc["ride"]
    assert r["speeds_mps"] == list(SPEEDS) and r["n_points"] == POINTS
    assert r["road"]["iso8608_class"] == "C" and r["road"]["coherence"] == "isotropic"
    assert r["road"]["gd_n0_m3"] == pytest.approx(256e-6, rel=1e-15)  # ISO 8608 class C
    assert set(r["quarter_car_sprung_mass_kg"]) == set(CORNERS)
    assert "a_w_rms_mps2.RR.v30" in doc["columns"]
    assert "quarter_car.travel_rms_m.FL.v15" in doc["variants"][2]
    header = study.to_csv().splitlines()[0].split(",")
    assert header == study.columns()


def test_no_road_no_ride_columns(model):
    res = run_study(model, paper_baseline(), [(CF, ["+50%"])], reduce=False)
    assert res.ride is None and res.to_dict()["ride"] is None
    assert not any("a_w" in c for c in res.columns())


def test_road_needs_geometry(model):
    with pytest.raises(InputError, match=r"^geometry: the car has no \[geometry\] table"):
        run_study(model, paper_baseline(), [(CF, ["+50%"])], road=ROAD)


def test_progress_counts_ride_chunks(model, monkeypatch):
    import gqcar.ride.study as rs

    monkeypatch.setattr(rs, "RIDE_CHUNK", 2)
    seen: list = []  # chunks of 2: two chunks for 3 variants; reductions not counted
    run_study(
        model,
        _car(),
        [(CF, ["50%", "200%"])],
        reduce=True,
        road=ROAD,
        speeds_mps=SPEEDS,
        ride_points=POINTS,
        progress=lambda d, n: seen.append((d, n)),
    )
    assert seen == [(0, 3), (2, 3), (3, 3)]


def test_plot_labels_a_subset(study):
    fig = plot_comfort_vs_road_holding(study.ride, ["base", "soft", "hard"], max_labels=2)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.texts] == ["base", "hard"] * len(SPEEDS)
    assert "2 of 3 labelled" in ax.get_title()
    # one point per variant and speed, plus the baseline's star per speed
    offsets = [c.get_offsets().shape[0] for c in ax.collections]
    assert sorted(offsets) == [1, 1, 3, 3]


@pytest.fixture(scope="module")
def files(tmp_path_factory, model):
    d = tmp_path_factory.mktemp("study_ride")
    (d / "model.json").write_text(json.dumps(model.to_dict()))
    (d / "geo.toml").write_text(default_car_path().read_text() + GEOMETRY)
    return d


def test_cli_road(files, capsys):
    import jsonschema

    from gqcar.cli import main

    out = files / "out"
    argv = ["study", str(files / "model.json"), str(files / "geo.toml"), "--vary", f"{CF}=50%"]
    argv += ["--road", "c", "--speed", "15,30", "--coherence", "isotropic"]
    argv += ["--points", str(POINTS), "-o", str(out)]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert "a_w@15" in stdout and "study_ride.png" in stdout
    assert (out / "study_ride.png").read_bytes()[:4] == b"\x89PNG"
    doc = json.loads((out / "study.json").read_text())
    schema = Path(__file__).parents[1] / "docs" / "schemas" / "study.schema.json"
    jsonschema.validate(doc, json.loads(schema.read_text()))
    assert doc["ride"]["road"]["iso8608_class"] == "C"
    # the CLI's numbers are the single-car ride of the varied car (TOML -> same SI values)
    from gqcar.io.car_toml import apply_override, read_car
    from gqcar.io.model_json import read_model

    car = apply_override(read_car(files / "geo.toml"), CF, 0.31)
    one = ride(read_model(files / "model.json"), car, SPEEDS, ROAD, n_points=POINTS)
    got = doc["variants"][1]
    for i, c in enumerate(CORNERS):
        _close(got[f"a_w_rms_mps2.{c}.v30"], one.rms["generalized"]["a_w_rms_mps2"][0, 1, i])
        _close(got[f"tyre_load_rel.{c}.v15"], one.relative_tyre_load()[0, 0, i])


@pytest.mark.parametrize(
    ("toml", "extra", "match"),
    [
        (
            "paper",
            ["--road", "C"],
            r"paper\.toml: geometry: missing table \[geometry\] .* `gqcar study --road`",
        ),
        ("geo", ["--speed", "20"], r"--speed: only with --road CLASS"),
        ("geo", ["--coherence", "coherent"], r"--coherence: only with --road CLASS"),
        ("geo", ["--road", "Q"], r"--road: must be an ISO 8608 class A\.\.H, got 'Q'"),
        ("geo", ["--road", "C", "--speed", "0"], r"--speed: '0' is not a positive speed"),
    ],
)
def test_cli_bad_road_options(files, capsys, toml, extra, match):
    from gqcar.cli import main

    car = default_car_path() if toml == "paper" else files / "geo.toml"
    out = files / f"bad_{toml}_{extra[0].strip('-')}"
    argv = ["study", str(files / "model.json"), str(car), "--vary", f"{CF}=50%", *extra]
    assert main([*argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(match, err), err
    assert not out.exists()


def test_ride_terms_equal_ride_and_differentiate(model):
    """The tuning functions give the numbers of ride() for the same car, and jax.grad
    agrees with a central difference (truncation ~ h^2 f''' / 6, h = 1e-3 c: ~1e-7)."""
    import jax
    import jax.numpy as jnp

    from expfit._numerics import numerics
    from gqcar.io.car_toml import apply_override
    from gqcar.ride.study import ride_terms

    car = apply_override(_car(), CF, 0.9)
    comfort, holding = ride_terms(model, _car(), SPEEDS, ROAD, n_points=POINTS)
    one = ride(model, car, SPEEDS, ROAD, n_points=POINTS)
    c = jnp.asarray(car.suspension.damping_Ns_per_m.per_corner())
    with numerics():
        jc = jax.jit(comfort)
        a = float(jc(c))
        r = np.asarray(jax.jit(holding)(c))
        g = np.asarray(jax.jit(jax.grad(comfort))(c))
        h = 1e-3 * float(c[0])
        e = jnp.zeros(4).at[0].set(h)
        fd = (float(jc(c + e)) - float(jc(c - e))) / (2 * h)
    want = np.sqrt(np.mean(one.rms["generalized"]["a_w_rms_mps2"][0] ** 2))
    assert a == pytest.approx(want, rel=1e-12)
    _close(r, one.relative_tyre_load()[0])
    assert g[0] == pytest.approx(fd, rel=1e-5) and g[0] != 0.0
