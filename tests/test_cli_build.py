"""``gqcar build`` (CONTRACT sections 3-4): exit codes, RESULT.json, nothing left on failure."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from gqcar.build import build
from gqcar.cli import main
from gqcar.io.car_toml import default_car_path, read_car

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car_c", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)


@pytest.fixture(scope="module")
def model():
    return syn.paper_body_model(seed=1)[1]


@pytest.fixture()
def model_json(model, tmp_path):
    p = tmp_path / "MODEL.json"
    p.write_text(json.dumps(model.to_dict()))
    return p


def _one_line_error(capsys, name):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert name in err
    return err


def test_build_ok_matches_buildresult(model, model_json, tmp_path, capsys):
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(default_car_path()), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "G_red(s) =" in text and "wheel hop" in text
    doc = json.loads(out.read_text())
    ref = build(model, read_car(default_car_path())).to_result_json()
    for k in ("dc_gain", "wheel_hop_hz", "wheel_hop_eq27_hz", "full_order"):
        assert doc[k] == pytest.approx(ref[k], rel=1e-12)
    assert doc["reduced"]["num"] == pytest.approx(ref["reduced"]["num"], rel=1e-10)
    assert doc["reduced"]["den"] == pytest.approx(ref["reduced"]["den"], rel=1e-10)
    assert doc["hankel_singular_values"] == pytest.approx(ref["hankel_singular_values"])
    assert doc["reduced"]["order"] == 6 and doc["wheel"] == "FL"


def test_toml_reduction_defaults_and_flag_override(model_json, tmp_path):
    toml = tmp_path / "car.toml"
    toml.write_text(default_car_path().read_text() + '\n[reduction]\norder = 4\nwheel = "RL"\n')
    out = tmp_path / "r.json"
    assert main(["build", str(model_json), str(toml), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["reduced"]["order"] == 4 and doc["wheel"] == "RL"
    assert (
        main(
            [
                "build",
                str(model_json),
                str(toml),
                "--order",
                "5",
                "--wheel",
                "FR",
                "--proper",
                "drop",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    doc = json.loads(out.read_text())
    assert doc["reduced"]["order"] == 5 and doc["wheel"] == "FR"
    assert doc["reduced"]["num"][0] == 0.0


def _bad_model(tmp_path, text):
    p = tmp_path / "bad.json"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "content",
    ["{not json", "[1, 2]", '{"format": "gqcar.ModalModel/1", "sigma": [1.0]}'],
)
def test_bad_model_json_exit_2(tmp_path, capsys, content):
    bad = _bad_model(tmp_path, content)
    out = tmp_path / "RESULT.json"
    assert main(["build", str(bad), str(default_car_path()), "-o", str(out)]) == 2
    _one_line_error(capsys, str(bad))
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_unconstrained_model_exit_2_names_remedy(model, tmp_path, capsys):
    p = tmp_path / "m.json"
    p.write_text(json.dumps(syn.unconstrained(model).to_dict()))
    out = tmp_path / "RESULT.json"
    assert main(["build", str(p), str(default_car_path()), "-o", str(out)]) == 2
    err = _one_line_error(capsys, str(p))
    assert "constraints" in err
    assert not out.exists()


def test_bad_toml_exit_2(model_json, tmp_path, capsys):
    toml = tmp_path / "car.toml"
    toml.write_text(default_car_path().read_text().replace("mass_kg ", "mass_kgx "))
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(toml), "-o", str(out)]) == 2
    _one_line_error(capsys, str(toml))
    assert not out.exists()


def test_missing_files_exit_2(model_json, tmp_path, capsys):
    out = tmp_path / "RESULT.json"
    assert (
        main(["build", str(tmp_path / "none.json"), str(default_car_path()), "-o", str(out)]) == 2
    )
    _one_line_error(capsys, "none.json")
    assert main(["build", str(model_json), str(tmp_path / "none.toml"), "-o", str(out)]) == 2
    _one_line_error(capsys, "none.toml")
    assert not out.exists()


@pytest.mark.parametrize(
    "flags,name",
    [
        (["--wheel", "XX"], "--wheel"),
        (["--method", "foo"], "--method"),
        (["--proper", "x"], "--proper"),
        (["--order", "0"], "--order"),
    ],
)
def test_bad_flags_exit_2(model_json, tmp_path, capsys, flags, name):
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(default_car_path()), *flags, "-o", str(out)]) == 2
    _one_line_error(capsys, name)
    assert not out.exists()


def test_plot_writes_figures(model_json, tmp_path):
    out = tmp_path / "RESULT.json"
    d = tmp_path / "figs"
    assert (
        main(["build", str(model_json), str(default_car_path()), "-o", str(out), "--plot", str(d)])
        == 0
    )
    names = sorted(p.name for p in d.iterdir())
    assert names == ["figure11_reduction.png", "figure17_quarter_car.png"]


def test_demo_regenerates_missing_data(tmp_path):
    from gqcar.commands.demo import find_data, regenerate, step_test_files
    from gqcar.io.steptest_csv import read_step_tests

    paths = regenerate(tmp_path / "data" / "fox")
    assert [p.name for p in paths] == [f"step_{c}.csv" for c in ("FL", "FR", "RL", "RR")]
    tests = read_step_tests(step_test_files(tmp_path / "data" / "fox"))
    assert tests["FL"].dt_s == pytest.approx(0.02) and tests["FL"].time_s.size == 76
    d = find_data("fox")  # in the repository: the bundled data
    assert d is None or len(step_test_files(d)) == 4
