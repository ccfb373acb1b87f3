"""``gqcar build`` (docs/formats.md): exit codes, RESULT.json, nothing left on failure."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from gqcar.build import build
from gqcar.cli import main
from gqcar.errors import ImplausibleInputError
from gqcar.io.car_toml import default_car_path, read_car
from gqcar.io.model_json import STATIC_RATIO_RANGE, check_static_compliance
from gqcar.params import Axles, paper_baseline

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


def test_build_value_error_is_one_line_exit_2(model_json, tmp_path, capsys, monkeypatch):
    """Whatever the chain refuses (a ValueError) is bad input naming the model: exit 2."""
    import gqcar.build

    def refuse(*args, **kwargs):
        raise ValueError("the chain cannot be built\nsecond line")

    monkeypatch.setattr(gqcar.build, "build", refuse)
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(default_car_path()), "-o", str(out)]) == 2
    err = _one_line_error(capsys, str(model_json))
    assert err.endswith("the chain cannot be built second line")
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
        (["--band", "20", "0.5"], "--band"),
        (["--band", "-1", "20"], "--band"),
    ],
)
def test_bad_flags_exit_2(model_json, tmp_path, capsys, flags, name):
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(default_car_path()), *flags, "-o", str(out)]) == 2
    _one_line_error(capsys, name)
    assert not out.exists()


def test_band_and_plain_choose_the_reduction(model, model_json, tmp_path):
    """Default: balanced over 0.5-20 Hz; --plain: the paper's balred; --band: another band.
    Each RESULT.json equals the library's build with that band (a second route)."""
    car = read_car(default_car_path())
    for flags, band in (([], (0.5, 20.0)), (["--plain"], None), (["--band", "1", "15"], (1, 15))):
        out = tmp_path / "RESULT.json"
        assert (
            main(["build", str(model_json), str(default_car_path()), *flags, "-o", str(out)]) == 0
        )
        doc = json.loads(out.read_text())
        ref = build(model, car, band_hz=band).to_result_json()
        assert doc["reduced"]["band_hz"] == (None if band is None else list(band))
        assert doc["reduced"]["den"] == pytest.approx(ref["reduced"]["den"], rel=1e-10)
        assert doc["reduction_check"] == pytest.approx(ref["reduction_check"], rel=1e-9)
        # the plain reduction has Glover's bound; the frequency-limited one has none
        assert (doc["reduced"]["error_bound_hinf"] is None) == (band is not None)
        assert doc["order_advice"]["orders"], doc["order_advice"]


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
    assert d is not None and d.parts[-2:] == ("data", "fox")
    assert [p.name for p in step_test_files(d)] == [
        f"step_{c}.csv" for c in ("FL", "FR", "RL", "RR")
    ]


# --------------------------------------------------------------------------- output paths


def _build(model_json, *extra):
    return main(["build", str(model_json), str(default_car_path()), *map(str, extra)])


def test_plot_onto_an_existing_file_exit_2(model_json, tmp_path, capsys):
    """Issue: --plot fit.png (an existing file) ended in a traceback and no RESULT.json."""
    png = tmp_path / "fit.png"
    png.write_bytes(b"not a folder")
    out = tmp_path / "RESULT.json"
    assert _build(model_json, "-o", out, "--plot", png) == 2
    err = _one_line_error(capsys, str(png))
    assert "is a file; --plot needs a folder" in err
    assert not out.exists() and png.read_bytes() == b"not a folder"


def test_plot_into_a_missing_folder_creates_it(model_json, tmp_path):
    out = tmp_path / "RESULT.json"
    d = tmp_path / "new" / "figs"
    assert _build(model_json, "-o", out, "--plot", d) == 0
    assert sorted(p.name for p in d.iterdir()) == [
        "figure11_reduction.png",
        "figure17_quarter_car.png",
    ]
    assert out.exists()


@pytest.mark.parametrize(
    ("target", "message"),
    [
        ("dir", "is a directory; -o needs a file name"),
        ("missing/RESULT.json", "does not exist (create it first)"),
        ("afile/RESULT.json", "is a file, not a folder"),
    ],
)
def test_bad_output_paths_exit_2(model_json, tmp_path, capsys, target, message):
    (tmp_path / "dir").mkdir()
    (tmp_path / "afile").write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert _build(model_json, "-o", tmp_path / target) == 2
    assert message in _one_line_error(capsys, str(tmp_path / target))
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_outputs_are_0644(model_json, tmp_path):
    out = tmp_path / "RESULT.json"
    d = tmp_path / "figs"
    old = os.umask(0o022)
    try:
        assert _build(model_json, "-o", out, "--plot", d) == 0
    finally:
        os.umask(old)
    for p in (out, *d.iterdir()):
        assert p.stat().st_mode & 0o777 == 0o644, p


# --------------------------------------------------------------------------- --order limits


def test_order_limits_have_one_wording(model_json, tmp_path, capsys):
    out = tmp_path / "RESULT.json"
    assert _build(model_json, "-o", out, "--order", "0") == 2
    low = _one_line_error(capsys, "--order")
    m = re.fullmatch(
        r"gqcar build: error: --order: must be an integer from 1 to (\d+) for this model and "
        r"car, got 0",
        low,
    )
    assert m, low
    limit = int(m.group(1))
    assert _build(model_json, "-o", out, "--order", "60") == 2
    high = _one_line_error(capsys, "--order")
    assert high == low.replace("got 0", "got 60")
    assert _build(model_json, "-o", out, "--order", limit + 1) == 2
    assert _one_line_error(capsys, "--order") == low.replace("got 0", f"got {limit + 1}")
    assert not out.exists()
    assert _build(model_json, "-o", out, "--order", limit) == 0  # the limit itself is allowed
    assert json.loads(out.read_text())["reduced"]["order"] == limit


def test_method_names_the_allowed_values(model_json, tmp_path, capsys):
    toml = tmp_path / "car.toml"
    toml.write_text(default_car_path().read_text() + '\n[reduction]\nmethod = "balred"\n')
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model_json), str(toml), "-o", str(out)]) == 2
    err = _one_line_error(capsys, "car.toml")
    assert err.endswith("reduction.method: must be one of 'matchdc', 'truncate', got 'balred'")


# --------------------------------------------------------------------------- plausibility


def _static_ratios_from_the_body() -> np.ndarray:
    """H_ii(0) k_i of the synthetic body, from its stiffness matrix: diag(E^T K^-1 E) k."""
    body, _ = syn.paper_body_model(seed=1)
    k = paper_baseline().test.stiffness_N_per_m.per_corner()
    K, _ = syn.with_suspension(body, k, paper_baseline().test.damping_Ns_per_m.per_corner())
    E = body["E"]
    return np.diag(E.T @ np.linalg.solve(K, E)) * k


def _scaled_model_json(model, factor: float, path: Path) -> Path:
    """MODEL.json with every displacement-per-newton number times ``factor`` (units slip)."""

    def scale(node, key=""):
        if isinstance(node, dict):
            return {k: scale(v, k if "m_per_N" in k else key) for k, v in node.items()}
        if isinstance(node, list):
            return [scale(v, key) for v in node]
        if isinstance(node, float | int) and not isinstance(node, bool) and "m_per_N" in key:
            return node * factor
        return node

    path.write_text(json.dumps(scale(model.to_dict())))
    return path


def test_static_compliance_matches_the_body(model):
    ratio = check_static_compliance(model, paper_baseline())
    np.testing.assert_allclose(ratio, _static_ratios_from_the_body(), rtol=1e-8)
    assert np.all((ratio > 0.7) & (ratio < 0.9))  # a rigid rectangle on equal springs: 0.75


def test_static_compliance_threshold_both_sides(model):
    ratio = _static_ratios_from_the_body()
    lo, hi = STATIC_RATIO_RANGE
    base = paper_baseline()
    for limit, r in ((lo, ratio.min()), (hi, ratio.max())):
        for inside, f in (
            ((True, 1.001), (False, 0.999)) if limit == lo else ((True, 0.999), (False, 1.001))
        ):
            scale = limit / r * f  # scale the test springs: the ratio scales with k
            test = dataclasses.replace(
                base.test,
                stiffness_N_per_m=Axles(
                    *(
                        scale * base.test.stiffness_N_per_m.front,
                        scale * base.test.stiffness_N_per_m.rear,
                    )
                ),
            )
            car = base.replace(test=test)
            if inside:
                check_static_compliance(model, car, "m.json")
            else:
                with pytest.raises(ImplausibleInputError, match=r"^m\.json: static deflection at"):
                    check_static_compliance(model, car, "m.json")


def test_displacements_in_metres_under_mm_headers(model, tmp_path, capsys):
    """Issue: metres under _mm headers fit fine and build reported a DC gain of 0.0006."""
    bad = _scaled_model_json(model, 1e-3, tmp_path / "MODEL.json")
    out = tmp_path / "RESULT.json"
    assert _build(bad, "-o", out) == 2
    err = _one_line_error(capsys, str(bad))
    r = _static_ratios_from_the_body()[0] * 1e-3
    assert f"{r:.3g} times 1/k of the test spring" in err
    assert "displacements in metres under the _mm headers?" in err
    assert not out.exists()
    bad = _scaled_model_json(model, 1e3, tmp_path / "MODEL.json")
    assert _build(bad, "-o", out) == 2
    assert "micrometres" in _one_line_error(capsys, str(bad))
    bad = _scaled_model_json(model, -1.0, tmp_path / "MODEL.json")
    assert _build(bad, "-o", out) == 2
    assert "the body moves against the force" in _one_line_error(capsys, str(bad))


# ------------------------------------------ supported range, model form, flags in JSON
def _with_fit_context(model, path, dt_s=0.02, duration_s=1.5, seed=5):
    """MODEL.json as ``gqcar fit`` writes it: a covariance (rank 3, small) and the tests."""
    from gqcar import uncertainty as U

    sig, om, r, D = U.modal_arrays(model)
    theta = U.pack(sig, om, r, D)
    T = U.fit_structure(model.n_pairs, ("FL", "FR", "RL", "RR")).expansion()
    L = np.random.default_rng(seed).normal(size=(theta.size, 3)) * np.abs(theta)[:, None] * 1e-3
    L = T @ np.linalg.lstsq(T, L, rcond=None)[0]
    cov = U.ModelCovariance(theta, L @ L.T, L, model.n_pairs, 1e-5, 300, 60)
    doc = model.to_dict()
    doc["covariance"] = cov.to_dict()
    doc["tests"] = {c: {"dt_s": dt_s, "duration_s": duration_s} for c in ("FL", "RL")}
    doc["tests"]["RL"]["dt_s"] = dt_s / 2  # the coarsest sampling sets the Nyquist frequency
    path.write_text(json.dumps(doc))
    return path


def test_build_reports_supported_range_and_flags(model, tmp_path, capsys):
    mj = _with_fit_context(model, tmp_path / "MODEL.json")
    out = tmp_path / "RESULT.json"
    assert main(["build", str(mj), str(default_car_path()), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    highest = float(np.max(np.hypot(model.sigma, model.omega))) / (2 * np.pi)
    rng = doc["supported_range"]
    assert rng["nyquist_hz"] == pytest.approx(25.0, rel=1e-12)  # 1 / (2 * 0.02 s)
    assert rng["high_hz"] == pytest.approx(highest, rel=1e-12)  # the body's modes end there
    assert "HOP_ABOVE_SUPPORTED_RANGE" in doc["flags"]
    assert len(doc["flags"]) == len(doc["warnings"]) == len(doc["diagnostics"])
    assert doc["model_form"]["status"] == "NOT_AVAILABLE"
    assert "supported range: the recording supports" in text
    assert "model form: order 6 not compared with order 7" in text
    assert re.search(r"wheel hop \(G_red\) \d+\.\d+ \+/- \S+ Hz", text)
    import jsonschema

    schema = json.loads((Path(__file__).parents[1] / "docs/schemas/result.schema.json").read_text())
    jsonschema.validate(doc, schema)
    bad = dict(doc, flags=["WHEEL_HOP_WORDING"])  # a flag name that is no BuildFlag
    with pytest.raises(jsonschema.ValidationError, match="WHEEL_HOP_WORDING"):
        jsonschema.validate(bad, schema)


def test_build_compare_needs_another_order(model, tmp_path, capsys):
    mj = _with_fit_context(model, tmp_path / "MODEL.json")
    out = tmp_path / "RESULT.json"
    args = ["build", str(mj), str(default_car_path()), "--compare", str(mj), "-o", str(out)]
    assert main(args) == 2
    err = _one_line_error(capsys, str(mj))
    assert "has 6 pairs like" in err and "order 7" in err
    assert not out.exists()


def test_build_bad_tests_entry_names_the_key(model, tmp_path, capsys):
    mj = _with_fit_context(model, tmp_path / "MODEL.json")
    doc = json.loads(mj.read_text())
    doc["tests"]["RL"]["duration_s"] = "long"
    mj.write_text(json.dumps(doc))
    out = tmp_path / "RESULT.json"
    assert main(["build", str(mj), str(default_car_path()), "-o", str(out)]) == 2
    err = _one_line_error(capsys, str(mj))
    assert "tests.RL.duration_s: must be a positive number" in err
    assert not out.exists()
