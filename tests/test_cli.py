"""The ``gqcar`` entry point: help, --version, one-line usage errors, exit codes, start-up imports.

Expected texts come from argparse's own wording (the conversion error of
``type=int``) and from the package metadata (``importlib.metadata``), not
from the code under test.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from gqcar.cli import COMMANDS, build_parser, main, plain
from gqcar.io.car_toml import default_car_path

ROOT = Path(__file__).resolve().parents[1]
SUBCOMMANDS = list(build_parser()._subparsers._actions[-1].choices)


def test_every_command_is_registered_once():
    assert sorted(SUBCOMMANDS) == sorted(set(COMMANDS)) and len(COMMANDS) == len(set(COMMANDS))


def _err_line(capsys) -> str:
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert "Traceback" not in cap.err and "usage:" not in cap.err
    return lines[0]


# --------------------------------------------------------------------------- help and version


def test_every_help_exits_0_without_markup_or_outside_pointers(capsys):
    texts = []
    assert main(["--help"]) == 0
    texts.append(capsys.readouterr().out)
    for name in SUBCOMMANDS:
        assert main([name, "--help"]) == 0, name
        texts.append(capsys.readouterr().out)
    assert all(t.startswith("usage: gqcar") for t in texts)
    for name, text in zip(["gqcar", *SUBCOMMANDS], texts, strict=True):
        for bad in (":func:", ":mod:", ":class:", ":data:", ":meth:", "``", "CONTRACT", "shared/"):
            assert bad not in text, f"{name} --help contains {bad!r}"
    assert "docs/formats.md" in texts[0]


def test_plain_strips_sphinx_roles():
    assert plain(":func:`gqcar.build.build` and ``--plot``") == "gqcar.build.build and --plot"
    assert plain(":class:`~gqcar.errors.InputError`") == "gqcar.errors.InputError"
    assert plain(":mod:`gqcar.io <gqcar.io>`") == "gqcar.io"


def test_version_from_package_metadata(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gqcar {metadata.version('gqcar')}"


# --------------------------------------------------------------------------- usage errors


def test_argparse_error_is_one_line_with_hint(capsys, tmp_path):
    m = tmp_path / "MODEL.json"
    argv = ["build", str(m), str(default_car_path()), "--order", "abc", "-o", "r.json"]
    assert main(argv) == 2
    assert _err_line(capsys) == (
        "gqcar build: error: argument --order: invalid int value: 'abc' (see gqcar build --help)"
    )


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["build", "m.json", "car.toml"],
            "gqcar build: error: the following arguments are "
            "required: -o/--output (see gqcar build --help)",
        ),
        ([], "gqcar: error: the following arguments are required: COMMAND (see gqcar --help)"),
        (["nope"], "gqcar: error: argument COMMAND: invalid choice: 'nope'"),
        (["--bogus"], "gqcar: error:"),
        (
            ["study", "m.json", "c.toml", "-o", "d"],
            "gqcar study: error: the following arguments "
            "are required: --vary (see gqcar study --help)",
        ),
    ],
)
def test_usage_errors_one_line_exit_2(capsys, argv, expected):
    assert main(argv) == 2
    line = _err_line(capsys)
    assert line.startswith(expected), line
    assert line.endswith("--help)")


MINIMAL_ARGV = {
    "fit": ["x.csv", "-o", "m.json"],
    "simulate": ["-o", "sim"],
    "build": ["m.json", "car.toml", "-o", "r.json"],
    "demo": ["-o", "out"],
    "study": ["m.json", "car.toml", "--vary", "a=1", "-o", "out"],
    "tables": [],
    "ride": ["m.json", "car.toml", "--road", "C", "--speed", "20", "-o", "out"],
    "plan": ["-o", "plan.json"],
}


def test_minimal_argv_covers_every_subcommand():
    assert sorted(MINIMAL_ARGV) == sorted(SUBCOMMANDS)


@pytest.mark.parametrize("name", sorted(MINIMAL_ARGV))
def test_unknown_option_one_line_exit_2_nothing_written(capsys, monkeypatch, tmp_path, name):
    """A misspelt option is refused before any work: one line naming it, exit 2, no file."""
    monkeypatch.chdir(tmp_path)
    assert main([name, *MINIMAL_ARGV[name], "--bogus-opt"]) == 2
    line = _err_line(capsys)
    assert line.startswith("gqcar") and "error: unrecognized arguments: --bogus-opt" in line
    assert line.endswith("--help)")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- exit statuses


def test_internal_failure_exit_1_with_traceback(capsys, monkeypatch, tmp_path):
    import gqcar.commands.build as cmd

    def boom(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cmd, "run", boom)  # main() builds its parser afresh: it binds boom
    argv = ["build", "m.json", str(default_car_path()), "-o", str(tmp_path / "r.json")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().endswith("gqcar build: internal error: a bug")


def test_os_error_on_output_is_exit_2(capsys, monkeypatch, tmp_path):
    import gqcar.commands.build as cmd

    def denied(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "r.json"))

    monkeypatch.setattr(cmd, "run", denied)
    assert main(["build", "m.json", "c.toml", "-o", str(tmp_path / "r.json")]) == 2
    assert _err_line(capsys) == f"gqcar build: error: {tmp_path / 'r.json'}: Permission denied"


def test_warnings_are_one_line(capsys, monkeypatch):
    import warnings

    import gqcar.commands.build as cmd
    from gqcar.errors import InputWarning

    def warn(args):
        warnings.warn("extra column 'x' ignored\nsecond line", InputWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(cmd, "run", warn)
    assert main(["build", "m.json", "c.toml", "-o", "r.json"]) == 0
    assert _err_line(capsys) == "gqcar build: warning: extra column 'x' ignored second line"


def test_missing_inputs_exit_2_name_the_file(capsys, tmp_path):
    out = tmp_path / "RESULT.json"
    assert main(["build", str(tmp_path / "no.json"), str(default_car_path()), "-o", str(out)]) == 2
    assert _err_line(capsys) == f"gqcar build: error: {tmp_path / 'no.json'}: no such file"
    assert os.listdir(tmp_path) == []


def test_output_folder_that_is_a_file_exit_2(capsys, tmp_path):
    f = tmp_path / "out"
    f.write_text("a file")
    car = str(default_car_path())
    argv = ["study", str(tmp_path / "none.json"), car, "--vary", "a=1", "-o", str(f)]
    assert main(argv) == 2
    assert _err_line(capsys) == (
        f"gqcar study: error: {f}: exists and is a file; -o needs a folder"
    )
    assert main(["demo", "-o", str(f)]) == 2
    assert _err_line(capsys).startswith(f"gqcar demo: error: {f}: exists and is a file")
    assert f.read_text() == "a file"


def test_demo_default_output_folder_is_demo_out():
    args = build_parser().parse_args(["demo"])
    assert args.output == "demo-out"
    assert "demo-out" in (ROOT / "README.md").read_text()


# --------------------------------------------------------------------------- start-up cost

_PROBE = """
import json, sys
from gqcar.cli import main
rc = main(sys.argv[1:])
heavy = sorted(m for m in ("jax", "jaxlib", "expfit", "scipy", "matplotlib") if m in sys.modules)
print(json.dumps({"rc": rc, "heavy": heavy}), file=sys.__stdout__)
"""


def _probe(tmp_path, *argv) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _bad_toml(tmp_path) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text("[test\n")
    return p


def _bad_csv(tmp_path) -> Path:
    p = tmp_path / "bad.csv"
    p.write_text("excited;time_s;force_N\nFL;0;1\n")
    return p


def _model_stub(tmp_path) -> Path:
    p = tmp_path / "MODEL.json"
    p.write_text("{truncated")
    return p


@pytest.mark.parametrize(
    "case",
    [
        "help",
        "build-help",
        "study-help",
        "missing-model",
        "bad-model",
        "bad-toml",
        "usage",
        "missing-csv",
        "bad-csv-header",
    ],
)
def test_help_and_bad_input_do_not_import_jax(tmp_path, case):
    """Issue: --help and bad-input errors must answer within 1 s: no JAX, SciPy or matplotlib."""
    car = str(default_car_path())
    argv = {
        "help": ["--help"],
        "build-help": ["build", "--help"],
        "study-help": ["study", "--help"],
        "missing-model": ["build", "none.json", car, "-o", "r.json"],
        "bad-model": ["build", str(_model_stub(tmp_path)), car, "-o", "r.json"],
        "bad-toml": ["study", "none.json", str(_bad_toml(tmp_path)), "--vary", "a=1", "-o", "d"],
        "usage": ["build", "m.json", car, "--order", "abc", "-o", "r.json"],
        "missing-csv": ["fit", "none.csv", "-o", "m.json"],
        "bad-csv-header": ["fit", str(_bad_csv(tmp_path)), "-o", "m.json"],
    }[case]
    got = _probe(tmp_path, *argv)
    assert got["rc"] == (0 if "help" in case else 2)
    assert got["heavy"] == [], f"{case} imported {got['heavy']}"


def test_car_is_checked_before_the_model(tmp_path, capsys):
    """The car TOML is read first (it never needs JAX), then MODEL.json."""
    bad = _bad_toml(tmp_path)
    assert main(["build", str(tmp_path / "none.json"), str(bad), "-o", "r.json"]) == 2
    assert _err_line(capsys).startswith(f"gqcar build: error: {bad}: invalid TOML")


def test_bad_model_structure_does_not_import_jax(tmp_path):
    model = tmp_path / "MODEL.json"
    model.write_text(json.dumps({"format": "gqcar.ModalModel/1", "sigma": [1.0], "omega": []}))
    got = _probe(tmp_path, "build", str(model), str(default_car_path()), "-o", "r.json")
    assert got == {"rc": 2, "heavy": []}


# --------------------------------------------------------------------------- JSON schemas

SCHEMAS = ROOT / "docs" / "schemas"


def _schema(name: str) -> dict:
    return json.loads((SCHEMAS / f"{name}.schema.json").read_text())


def test_schemas_are_valid_draft_2020_12():
    import jsonschema

    names = sorted(p.name for p in SCHEMAS.glob("*.schema.json"))
    assert names == [f"{n}.schema.json" for n in ("model", "result", "ride", "study")]
    for name in names:
        jsonschema.Draft202012Validator.check_schema(json.loads((SCHEMAS / name).read_text()))


def _synthetic_model():
    import importlib.util

    spec = importlib.util.spec_from_file_location("_syn_cli", ROOT / "tests" / "test_receptance.py")
    syn = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(syn)
    return syn.paper_body_model(seed=1)[1]


def test_model_json_matches_schema_and_schema_refuses_bad_ones():
    import jsonschema

    schema = _schema("model")
    doc = _synthetic_model().to_dict()
    jsonschema.validate(doc, schema)
    for bad in (
        {**doc, "sigma": [-1.0] * len(doc["sigma"])},
        {**doc, "format": "x"},
        {"sigma": []},
    ):
        with pytest.raises(jsonschema.ValidationError, match="."):
            jsonschema.validate(bad, schema)


def test_result_json_matches_schema(tmp_path):
    import jsonschema

    model = tmp_path / "MODEL.json"
    model.write_text(json.dumps(_synthetic_model().to_dict()))
    out = tmp_path / "RESULT.json"
    assert main(["build", str(model), str(default_car_path()), "-o", str(out)]) == 0
    jsonschema.validate(json.loads(out.read_text()), _schema("result"))
