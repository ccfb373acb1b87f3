"""``gqcar ride``: ride.json fields, figures, the printed table, and bad input (exit 2)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from gqcar.cli import main
from gqcar.io.car_toml import default_car_path

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

GEOMETRY = "\n[geometry]\nwheelbase_m = 2.2\ntrack_m = 0.9\n"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ride")
    _, model = syn.paper_body_model(seed=1)
    (d / "model.json").write_text(json.dumps(model.to_dict()))
    text = default_car_path().read_text()
    (d / "car.toml").write_text(text + GEOMETRY)
    (d / "nogeo.toml").write_text(text)
    return d


def test_ride_json_and_figures(files, capsys):
    out = files / "out"
    rc = main(
        [
            "ride",
            str(files / "model.json"),
            str(files / "car.toml"),
            "--road",
            "C",
            "--speed",
            "10,20,30",
            "--coherence",
            "isotropic",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    doc = json.loads((out / "ride.json").read_text())
    assert doc["speeds_mps"] == [10.0, 20.0, 30.0]
    for part in (doc, doc["quarter_car"]):
        for c in ("FL", "FR", "RL", "RR"):
            for key in ("a_w_rms_mps2", "tyre_load_rms_N", "travel_rms_m"):
                vals = np.asarray(part[c][key])
                assert vals.shape == (3,) and np.all(vals > 0), (c, key)
            # rougher at higher speed (w = 2: the temporal PSD level grows with v)
            assert np.all(np.diff(part[c]["a_w_rms_mps2"]) > 0)
    # the bundled car is laterally symmetric: FL = FR, RL = RR
    for key in ("a_w_rms_mps2", "tyre_load_rms_N", "travel_rms_m"):
        np.testing.assert_allclose(doc["FL"][key], doc["FR"][key], rtol=1e-9)
        np.testing.assert_allclose(doc["RL"][key], doc["RR"][key], rtol=1e-9)
    assert doc["road"]["coherence"] == "isotropic"
    assert doc["road"]["iso8608_class"] == "C"
    for name in ("ride_psd.png", "ride_rms.png", "ride_compare.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = capsys.readouterr().out
    assert "quarter" in table and "a_w m/s^2" in table


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--road", "C", "--speed", "10"], "nogeo.toml: geometry: missing table"),
        (["--road", "Z", "--speed", "10"], r"--road: must be an ISO 8608 class"),
        (["--road", "C", "--speed", "10,-5"], r"--speed: '-5' is not a positive speed"),
        (["--road", "C", "--speed", "10", "--coherence", "x"], "--coherence: must be one of"),
    ],
)
def test_bad_input_exit_2(files, capsys, args, match):
    out = files / "bad"
    car = "nogeo.toml" if "missing table" in match else "car.toml"
    rc = main(["ride", str(files / "model.json"), str(files / car), *args, "-o", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert match.replace("\\", "") in err or __import__("re").search(match, err), err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_geometry_must_be_positive(files, capsys):
    bad = files / "neg.toml"
    bad.write_text(default_car_path().read_text() + GEOMETRY.replace("0.9", "-0.9"))
    rc = main(
        [
            "ride",
            str(files / "model.json"),
            str(bad),
            "--road",
            "C",
            "--speed",
            "10",
            "-o",
            str(files / "neg"),
        ]
    )
    assert rc == 2
    assert "neg.toml: geometry.track_m: must be > 0, got -0.9" in capsys.readouterr().err


def test_measured_profile(files, capsys):
    x = np.arange(0.0, 80.0, 0.05)
    rng = np.random.default_rng(3)
    left, right = (
        np.convolve(rng.standard_normal(x.size), np.ones(20) / 20, "same") * 8 for _ in "lr"
    )
    road = files / "road.csv"
    np.savetxt(
        road,
        np.column_stack([x, left, right]),
        delimiter=",",
        comments="",
        header="distance_m,left_mm,right_mm",
        fmt="%.5f",
    )
    out = files / "prof"
    rc = main(
        [
            "ride",
            str(files / "model.json"),
            str(files / "car.toml"),
            "--profile",
            str(road),
            "--speed",
            "10,20",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    doc = json.loads((out / "ride.json").read_text())
    assert doc["speeds_mps"] == [10.0, 20.0]
    for part in (doc, doc["quarter_car"]):
        for c in ("FL", "FR", "RL", "RR"):
            for key in ("a_w_rms_mps2", "tyre_load_rms_N", "travel_rms_m"):
                assert len(part[c][key]) == 2 and min(part[c][key]) > 0
    assert (out / "ride_time.png").exists()
    assert "profile road.csv" in capsys.readouterr().out


def test_road_or_profile_not_both(files, capsys):
    rc = main(
        [
            "ride",
            str(files / "model.json"),
            str(files / "car.toml"),
            "--speed",
            "10",
            "-o",
            str(files / "none"),
        ]
    )
    assert rc == 2
    assert "give either --road A..H (ISO 8608) or --profile ROAD.csv" in capsys.readouterr().err
