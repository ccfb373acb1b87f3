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
        (["--residues", "rank1"], "--residues: expected rank_one or free"),
        (["--residues", "rank_one", "--no-constraints"], "needs reciprocity"),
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
    # "all" is the four corners, as the help says; a negative first offset in = form
    argv = ["simulate", "--corners", "all", "--offsets=-1.5,2,0.5,-3", "--duration", "0.5"]
    assert main([*argv, "-o", str(tmp_path / "all")]) == 0
    every = read_step_tests(tmp_path / "all")
    assert [t.excited for t in every] == ["FL", "FR", "RL", "RR"] and not every.is_half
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


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--dt", "0"], "--dt: must be > 0, got 0.0"),
        (["--dt", "abc"], "argument --dt: invalid float value: 'abc' (see gqcar simulate --help)"),
        (["--duration", "0"], "--duration: must be > 0, got 0.0"),
        (
            ["--dt", "2", "--duration", "1"],
            "--duration 1.0 at --dt 2.0 gives fewer than 10 samples",
        ),
        (["--force", "0"], "--force: must be non-zero, got 0.0"),
        (["--noise", "-1"], "--noise: must be >= 0, got -1.0"),
        (["--noise", "nan"], "--noise: must be >= 0, got nan"),
        (["--force-noise", "-1"], "--force-noise: must be >= 0, got -1.0"),
        (["--rise-time", "-1"], "--rise-time: must be >= 0, got -1.0"),
        (["--pretrigger", "-1"], "--pretrigger: must be >= 0, got -1.0"),
        (["--corners", "FX"], "--corners: unknown corner 'FX'; expected FL, FR, RL, RR"),
        (["--corners", "FL,FL"], "--corners: a corner is given twice: 'FL,FL'"),
        (["--vehicle", "nope"], "--vehicle: unknown vehicle 'nope'; known: fox, fox-soft-frame"),
        (["--seed", "abc"], "argument --seed: invalid int value: 'abc'"),
    ],
)
def test_simulate_bad_options_one_line_exit_2_no_output(tmp_path, capsys, argv, message):
    """Every option is checked before anything is simulated or written (one line, exit 2)."""
    out = tmp_path / "sim"
    assert main(["simulate", *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "usage:" not in err
    assert err.startswith(f"gqcar simulate: error: {message}"), err
    assert list(tmp_path.iterdir()) == []


# README "Body modes identified from the step tests", the paper's j = 3 without
# constraints: relative error in % of (sigma, omega) per body mode at T = 0.02 s
DOC_MODES_J3_FREE = {"roll": (0.09, 0.07), "heave": (0.65, 0.01), "pitch": (0.04, 0.01)}


def test_fit_of_tests_with_different_time_steps(tmp_path, capsys):
    """Front tests at T = 0.02 s, rear ones at 0.01 s: one shared-pole fit over two grids.

    The reference vehicle's body modes are the expected values; a record sampled twice as
    finely only adds information, so each mode is held to twice the README's error of the
    all-0.02 s fit (measured: 0.011/0.039 %, 0.45/0.002 %, 0.008/0.005 %).
    """
    coarse, fine = tmp_path / "coarse", tmp_path / "fine"
    assert main(["simulate", "-o", str(coarse)]) == 0
    assert main(["simulate", "--dt", "0.01", "-o", str(fine)]) == 0
    files = [coarse / "step_FL.csv", coarse / "step_FR.csv"]
    files += [fine / "step_RL.csv", fine / "step_RR.csv"]
    out = tmp_path / "MODEL.json"
    capsys.readouterr()
    assert main(["fit", *map(str, files), "--pairs", "3", "--no-constraints", "-o", str(out)]) == 0
    assert "T = 0.01 s x 151; T = 0.02 s x 76" in capsys.readouterr().out
    d = json.loads(out.read_text())
    dt = [d["tests"][c]["dt_s"] for c in ("FL", "FR", "RL", "RR")]
    np.testing.assert_allclose(dt, [0.02, 0.02, 0.01, 0.01], rtol=1e-12)  # times as printed
    assert [d["tests"][c]["n_samples"] for c in ("FL", "RL")] == [76, 151]
    sigma, omega = np.array(d["sigma"]), np.array(d["omega"])
    modes = {
        m.kind: m
        for m in fox_like().modes(max_frequency_hz=5.0)
        if m.kind in ("roll", "heave", "pitch")
    }
    assert sorted(modes) == ["heave", "pitch", "roll"]
    for kind, m in modes.items():
        k = int(np.argmin(np.abs(omega - m.omega_rad_s)))
        tol_s, tol_w = (2e-2 * x for x in DOC_MODES_J3_FREE[kind])
        assert sigma[k] == pytest.approx(m.sigma_per_s, rel=tol_s), kind
        assert omega[k] == pytest.approx(m.omega_rad_s, rel=tol_w), kind


@pytest.mark.parametrize(
    ("output", "plot", "message"),
    [
        ("dir", None, "{o}: is a directory, expected the MODEL.json file to write"),
        ("missing/m.json", None, "{o}: directory {t}/missing does not exist"),
        ("m.json", "missing/fit.png", "{p}: directory {t}/missing does not exist"),
    ],
)
def test_output_paths_refused_before_the_fit(tmp_path, capsys, output, plot, message):
    """-o that is a folder or has no parent, --plot into a missing folder: exit 2, one line."""
    (tmp_path / "dir").mkdir()
    o, p = tmp_path / output, None if plot is None else tmp_path / plot
    argv = ["fit", *FOX, "-o", str(o), *([] if p is None else ["--plot", str(p)])]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"gqcar fit: error: {message.format(o=o, p=p, t=tmp_path)}\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["dir"]


def test_plot_onto_a_folder_exit_2_and_no_model(tmp_path, capsys):
    """--plot naming an existing folder: refused by name, and no MODEL.json is left behind."""
    (tmp_path / "figs").mkdir()
    out = tmp_path / "m.json"
    argv = ["fit", *FOX, "--pairs", "1", "-o", str(out), "--plot", str(tmp_path / "figs")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    want = f"{tmp_path / 'figs'}: is a directory; give the name of the file to write"
    assert err == f"gqcar fit: error: {want}\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["figs"]
    assert list((tmp_path / "figs").iterdir()) == []


@pytest.mark.parametrize("residues", ["rank_one", "free"])
def test_residue_model_is_recorded(tmp_path, capsys, residues):
    """MODEL.json and the report say which residue model was fitted; rank one (the
    default) gives reciprocal channels the same residues and the body modes of the
    reference vehicle within 0.3 % at j = 3 (measured 0.04 % / 0.003 %)."""
    out = tmp_path / "m.json"
    argv = ["fit", str(DATA / "fox"), "--pairs", "3", "-o", str(out)]
    if residues == "free":
        argv[4:4] = ["--residues", "free"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["constraints"]["residues"] == residues
    assert ("rank-one residues" in text) == (residues == "rank_one")
    if residues == "rank_one":
        ref = fox_like().modes()[:3]
        np.testing.assert_allclose(d["sigma"], [x.sigma_per_s for x in ref], rtol=3e-3)
        np.testing.assert_allclose(d["omega"], [x.omega_rad_s for x in ref], rtol=3e-3)
