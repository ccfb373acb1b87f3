"""``gqcar fit`` and ``simulate`` in-process via ``gqcar.cli.main`` (docs/formats.md §3-4)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gqcar.cli import main
from gqcar.modal import ModalModel
from gqcar.reference import fox_like

DATA = Path(__file__).resolve().parents[1] / "data"
FOX = [str(p) for p in sorted((DATA / "fox").glob("*.csv"))]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "MODEL.json"
    png = out.with_name("fit.png")
    rc = main(["fit", *FOX, "--pairs", "3", "--no-constraints", "-o", str(out), "--plot", str(png)])
    return rc, out, png


def test_fit_writes_model(fitted, capsys):
    rc, out, png = fitted
    assert rc == 0
    d = json.loads(out.read_text())
    m = ModalModel.from_dict(d)
    assert m.n_pairs == 3 and not m.zero_initial_velocity and m.has_static_compliance
    assert d["constraints"]["reciprocity"] is False and d["constraints"]["tie_groups"] == []
    ref = fox_like().modes()[:3]
    np.testing.assert_allclose(d["omega"], [x.omega_rad_s for x in ref], rtol=0.01)
    np.testing.assert_allclose(d["sigma"], [x.sigma_per_s for x in ref], rtol=0.01)
    assert d["force_N"]["RR"] == 1000.0 and d["units"]["sigma"] == "1/s"
    assert "nrmse" in d["statistics"]["per_test"]["FL"]
    assert png.stat().st_size > 10_000


def test_fit_prints_table(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["fit", str(DATA / "fox"), "--pairs", "3", "--no-constraints", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sigma" in text and "NRMSE" in text and "wrote" in text


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--pairs", "zero"], "--pairs"),
        (["--pairs", "0"], "--pairs"),
        (["--max-pairs", "0"], "--max-pairs"),
    ],
)
def test_bad_options(tmp_path, capsys, argv, needle):
    out = tmp_path / "m.json"
    assert main(["fit", *FOX, *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_csv(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    lines = (DATA / "fox" / "step_FL.csv").read_text().splitlines()
    lines[5] = lines[5].replace(lines[5].split(",")[3], "nan", 1)
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "m.json"
    assert main(["fit", str(bad), *FOX[1:], "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "bad.csv" in err and len(err.splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".m.json*"))


def test_missing_tests_and_files(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["fit", FOX[1], "-o", str(out)]) == 2  # FR only
    assert "FR" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "nope.csv"), "-o", str(out)]) == 2
    assert "nope.csv" in capsys.readouterr().err
    assert not out.exists()


def test_simulate_half_round_trip(tmp_path, capsys):
    d = tmp_path / "sim"
    argv = ["simulate", "--corners", "FL,RL", "--pretrigger", "0.1", "--offsets", "1,2,3,4"]
    assert main([*argv, "--force", "950", "-o", str(d)]) == 0
    from gqcar.io.steptest_csv import read_step_tests

    tests = read_step_tests(d)
    assert tests.is_half and tests["RL"].step_force_N == pytest.approx(950.0)
    exact = fox_like().step_tests(corners=("FL", "RL"))
    np.testing.assert_allclose(
        tests["RL"].displacement_m * 1000 / 950, exact["RL"].displacement_m, atol=1e-12
    )
    assert main(["simulate", "--offsets", "1,2", "-o", str(tmp_path / "x")]) == 2
    assert "--offsets" in capsys.readouterr().err
    assert main(["simulate", "--dt", "-1", "-o", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_fit_input_option_recorded(tmp_path, capsys):
    out = tmp_path / "m.json"
    argv = ["fit", *FOX, "--pairs", "3", "--input", "step", "-o", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "input: step" in text and "ideal step of the nominal force: FL, FR, RL, RR" in text
    d = json.loads(out.read_text())
    assert d["input_model"]["option"] == "step"
    assert d["tests"]["FL"]["input_model"] == "step"
    assert d["tests"]["FL"]["force"]["rise_time_s"] == 0.0
    assert main(["fit", *FOX, "--input", "ideal", "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--input" in err and "measured, step" in err and len(err.splitlines()) == 1


def test_simulate_actuator_force(tmp_path, capsys):
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.reference import ActuatorForce

    d = tmp_path / "hyd"
    argv = ["simulate", "--corners", "FL,RL", "--dt", "0.005", "--duration", "1"]
    argv += ["--rise-time", "0.015", "--overshoot", "8", "--sag", "2", "--pretrigger", "0.05"]
    assert main([*argv, "-o", str(d)]) == 0
    tests = read_step_tests(d)
    exact = fox_like().step_tests(
        dt_s=0.005, duration_s=1.0, corners=("FL", "RL"), actuator=ActuatorForce(0.015, 0.08, 0.02)
    )
    np.testing.assert_allclose(tests["RL"].force_N, exact["RL"].force_N, atol=1e-9)
    np.testing.assert_allclose(tests["RL"].displacement_m, exact["RL"].displacement_m, atol=1e-12)
    assert main(["simulate", "--overshoot", "5", "-o", str(tmp_path / "x")]) == 2
    assert "--overshoot" in capsys.readouterr().err
    assert main(["simulate", "--sag", "-1", "-o", str(tmp_path / "x")]) == 2
    assert "--sag" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
