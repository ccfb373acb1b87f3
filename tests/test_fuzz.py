"""Fuzz the command line with malformed and hostile input files (issue: no traceback, ever).

Every case is a file made from a valid step-test CSV, car TOML or MODEL.json
by a deterministic mutation (seeded): truncated, huge values, NaN/Inf, wrong
types, deep nesting, very long lines, binary, wrong encodings, random byte
flips.  Each goes through ``gqcar.cli.main([...])`` in-process and must end in

* exit 2 with exactly one line on stderr and no output file, or
* acceptance by the reader, checked for a correct result (finite numbers,
  positive masses and stiffnesses, ...);

never exit 1 (a traceback), a hang (pytest-timeout), or a partial output.

The numerical work is stubbed where a reader has accepted its input: the
fit of ``gqcar fit`` and the model check of ``gqcar build`` are replaced by a
probe that records what was read and stops with a one-line error, so the
whole run stays within seconds.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from gqcar.cli import main
from gqcar.io.car_toml import default_car_path

pytestmark = pytest.mark.timeout(120)

SEED = 20261217
ACCEPTED = "fuzz probe: input accepted"


# --------------------------------------------------------------------------- valid bases


def _valid_csv() -> str:
    """Two step tests (FL, RL), 40 samples at 0.02 s, a 1 kN step, damped responses in mm."""
    t = np.arange(40) * 0.02
    lines = ["excited,time_s,force_N,FL_mm,FR_mm,RL_mm,RR_mm"]
    for e, gains in (("FL", (0.8, 0.3, 0.25, -0.2)), ("RL", (0.25, -0.2, 0.7, 0.2))):
        for tk in t:
            shape = 1.0 - math.exp(-6.0 * tk) * (math.cos(12.0 * tk) + 0.5 * math.sin(12.0 * tk))
            ys = ",".join(f"{g * shape:.6f}" for g in gains)
            lines.append(f"{e},{tk:.4f},1000.0,{ys}")
    return "\n".join(lines) + "\n"


def _valid_toml() -> str:
    return default_car_path().read_text(encoding="utf-8")


def _valid_model() -> dict:
    """A format-1 MODEL.json (j = 2) with the structure ``gqcar fit`` writes."""
    corners = ("FL", "FR", "RL", "RR")
    rng = np.random.default_rng(SEED)
    coeffs = {
        e: {p: [float(x) for x in rng.normal(scale=1e-5, size=5)] for p in corners} for e in corners
    }
    return {
        "format": "gqcar.ModalModel/1",
        "sigma": [2.0, 9.0],
        "omega": [12.0, 70.0],
        "units": {"sigma": "1/s", "omega": "rad/s"},
        "coefficients_m_per_N": coeffs,
        "zero_initial_displacement": True,
        "zero_initial_velocity": True,
        "info": {},
    }


# --------------------------------------------------------------------------- mutations


def _text_mutations(text: str, rng: random.Random, numbers: list[str]) -> list[tuple[str, bytes]]:
    """Generic mutations of a text file; ``numbers`` are tokens in it that may be replaced."""
    raw = text.encode()
    out: list[tuple[str, bytes]] = [
        ("empty", b""),
        ("whitespace", b"   \n\t\n"),
        ("nul-bytes", b"\x00" * 64),
        ("utf16", text.encode("utf-16")),
        ("utf8-bom", b"\xef\xbb\xbf" + raw),
        ("latin1-bytes", raw.replace(b"_", b"\xe9", 3)),
        ("crlf", text.replace("\n", "\r\n").encode()),
        ("no-final-newline", raw.rstrip(b"\n")),
        ("very-long-line", raw + b"x" * 2_000_000 + b"\n"),
        ("long-first-line", b"y" * 500_000 + b"\n" + raw),
        ("only-first-line", raw.split(b"\n")[0]),
    ]
    for k in range(12):
        out.append((f"truncated-{k}", raw[: rng.randrange(1, len(raw))]))
    for k in range(8):
        blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 3000)))
        out.append((f"binary-{k}", blob))
    for k in range(8):
        b = bytearray(raw)
        for _ in range(rng.randrange(1, 6)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        out.append((f"byte-flips-{k}", bytes(b)))
    hostile = [
        "nan",
        "NaN",
        "inf",
        "-inf",
        "1e400",
        "-1e400",
        "1e308",
        "1e-320",
        "0",
        "-0",
        "-5",
        "9" * 400,
        "1" * 5000,
        "0x1F",
        "1,5",
        "true",
        '"12"',
        "[]",
        "{}",
        "",
    ]
    for k, bad in enumerate(hostile):
        target = numbers[k % len(numbers)]
        out.append((f"value-{bad[:12]}-{k}", text.replace(target, bad, 1).encode()))
    return out


def _csv_cases() -> list[tuple[str, bytes]]:
    rng = random.Random(SEED)
    text = _valid_csv()
    header, *rows = text.splitlines()
    numbers = ["1000.0", "0.0200", rows[5].split(",")[3], rows[9].split(",")[5]]
    cases = _text_mutations(text, rng, numbers)
    cases += [
        ("semicolon", text.replace(",", ";").encode()),
        ("tab", text.replace(",", "\t").encode()),
        ("sep-line", ("sep=,\n" + text).encode()),
        ("header-only", (header + "\n").encode()),
        ("header-twice", (header + "\n" + text).encode()),
        (
            "missing-column",
            "\n".join(",".join(r.split(",")[:-1]) for r in text.splitlines()).encode(),
        ),
        ("extra-column", "\n".join(r + ",7" for r in text.splitlines()).encode()),
        ("unknown-corner", text.replace("RL,", "XX,").encode()),
        ("lowercase-corner", text.replace("FL,", "fl,").encode()),
        ("time-decreasing", text.replace("0.0400", "0.0100").encode()),
        ("time-duplicated", text.replace("0.0400", "0.0200").encode()),
        ("short-row", (text + "FL,1.0\n").encode()),
        ("long-row", (text + "FL,1.0,1,2,3,4,5,6,7,8\n").encode()),
        (
            "quoted-fields",
            "\n".join('"' + '","'.join(r.split(",")) + '"' for r in text.splitlines()).encode(),
        ),
        ("unterminated-quote", (text + 'FL,"0.1,1000\n').encode()),
        ("units-row", (header + "\n-,s,N,mm,mm,mm,mm\n" + "\n".join(rows)).encode()),
        ("force-zero", text.replace("1000.0", "0.0").encode()),
        ("force-negative-half", text.replace("1000.0", "-1000.0", 40).encode()),
        ("single-row-per-test", (header + "\n" + rows[0] + "\n" + rows[40] + "\n").encode()),
        (
            "million-columns",
            (header + "," + ",".join(f"c{k}" for k in range(100_000)) + "\n").encode(),
        ),
    ]
    return cases


def _toml_cases() -> list[tuple[str, bytes]]:
    rng = random.Random(SEED + 1)
    text = _valid_toml()
    numbers = ["25.0", "0.75", "23.6", "45.0", "250.0", "0.06"]
    cases = _text_mutations(text, rng, numbers)
    cases += [
        ("deep-array", (text + "\nx = " + "[" * 20000 + "]" * 20000 + "\n").encode()),
        ("deep-inline", (text + "\nx = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n").encode()),
        ("deep-table-header", (text + "\n[" + ".".join(["a"] * 5000) + "]\n").encode()),
        ("table-twice", (text + "\n[test]\n").encode()),
        ("key-twice", text.replace("[unsprung]", "[unsprung]\nmass_kg = 3", 1).encode()),
        ("unknown-table", (text + "\n[body]\nmass_kg = 1200\n").encode()),
        ("reduction-bad-order", (text + "\n[reduction]\norder = -3\n").encode()),
        ("reduction-float-order", (text + "\n[reduction]\norder = 6.5\n").encode()),
        ("reduction-huge-order", (text + "\n[reduction]\norder = " + "9" * 30 + "\n").encode()),
        ("reduction-method", (text + '\n[reduction]\nmethod = "balred"\n').encode()),
        ("reduction-wheel", (text + '\n[reduction]\nwheel = "fl"\n').encode()),
        ("reduction-not-table", (text + "\nreduction = 6\n").encode()),
        (
            "geometry-negative",
            (text + "\n[geometry]\nwheelbase_m = -2.5\ntrack_m = 1.5\n").encode(),
        ),
        ("geometry-string", (text + '\n[geometry]\nwheelbase_m = "2.5"\ntrack_m = 1.5\n').encode()),
        ("n-per-m", text.replace("25.0, rear = 30.0", "25000.0, rear = 30000.0").encode()),
        ("grams", text.replace("45.0, rear = 50.0", "45000.0, rear = 50000.0").encode()),
        ("one-axle-n-per-m", text.replace("front = 0.50", "front = 500.0").encode()),
        ("datetime", text.replace("45.0", "1979-05-27T07:32:00Z", 1).encode()),
        ("array-value", text.replace("45.0", "[45.0, 46.0]", 1).encode()),
        ("string-table", text.replace("[test]", 'test = "x"\n[testx]', 1).encode()),
    ]
    return cases


def _model_cases() -> list[tuple[str, bytes]]:
    rng = random.Random(SEED + 2)
    base = _valid_model()
    text = json.dumps(base, indent=1)
    numbers = ["2.0", "12.0", "70.0", "9.0"]
    cases = _text_mutations(text, rng, numbers)

    def variant(name, **changes):
        doc = json.loads(text)
        for k, v in changes.items():
            if v is KeyError:
                doc.pop(k, None)
            else:
                doc[k] = v
        return (name, json.dumps(doc).encode())

    def nested(depth):
        return "[" * depth + "]" * depth

    cases += [
        ("top-list", b"[1, 2, 3]"),
        ("top-string", b'"MODEL"'),
        ("top-number", b"3.5"),
        ("top-null", b"null"),
        ("deep-list", nested(100_000).encode()),
        ("deep-object", ('{"a":' * 50_000 + "1" + "}" * 50_000).encode()),
        ("deep-in-info", text.replace('"info": {}', '"info": ' + nested(50_000)).encode()),
        ("huge-int", text.replace("2.0", "1" * 10_000, 1).encode()),
        ("nan-literal", text.replace("2.0", "NaN", 1).encode()),
        ("infinity-literal", text.replace("12.0", "Infinity", 1).encode()),
        ("trailing-garbage", (text + "\n}}}").encode()),
        ("two-objects", (text + text).encode()),
        variant("no-format", format=KeyError),
        variant("format-v9", format="gqcar.ModalModel/9"),
        variant("format-other", format="expfit.FitResult/1"),
        variant("format-number", format=1),
        variant("sigma-missing", sigma=KeyError),
        variant("sigma-string", sigma="2.0"),
        variant("sigma-empty", sigma=[]),
        variant("sigma-negative", sigma=[-2.0, 9.0]),
        variant("sigma-zero", sigma=[0.0, 9.0]),
        variant("sigma-bool", sigma=[True, 9.0]),
        variant("sigma-nested", sigma=[[2.0], [9.0]]),
        variant("sigma-object", sigma={"a": 2.0}),
        variant("sigma-null", sigma=[None, 9.0]),
        variant("sigma-long", sigma=[2.0, 9.0, 11.0]),
        variant("omega-short", omega=[12.0]),
        variant("omega-strings", omega=["12", "70"]),
        variant("coeffs-missing", coefficients_m_per_N=KeyError),
        variant("coeffs-list", coefficients_m_per_N=[1, 2, 3]),
        variant(
            "coeffs-short",
            coefficients_m_per_N={
                e: {p: [0.0] for p in "FL FR RL RR".split()} for e in "FL FR RL RR".split()
            },
        ),
        variant(
            "coeffs-no-RR",
            coefficients_m_per_N={
                e: {p: [0.0] * 5 for p in "FL FR RL".split()} for e in "FL FR RL RR".split()
            },
        ),
        variant(
            "coeffs-strings",
            coefficients_m_per_N={
                e: {p: ["x"] * 5 for p in "FL FR RL RR".split()} for e in "FL FR RL RR".split()
            },
        ),
        variant("info-string", info="x"),
        variant("info-list", info=[1, 2]),
        variant("flags-strings", zero_initial_velocity="yes"),
        variant("huge-sigma", sigma=[1e300, 9.0]),
        variant("tiny-sigma", sigma=[1e-300, 9.0]),
        variant("huge-omega", omega=[1e300, 1e301]),
    ]
    return cases


CASES = (
    [("csv", n, d) for n, d in _csv_cases()]
    + [("toml", n, d) for n, d in _toml_cases()]
    + [("model", n, d) for n, d in _model_cases()]
)


def test_enough_cases():
    assert len(CASES) >= 200
    assert len({(kind, name) for kind, name, _ in CASES}) == len(CASES)  # names are unique


# --------------------------------------------------------------------------- probes


@pytest.fixture()
def probes(monkeypatch):
    """Stop at the first numerical step: record what the readers accepted."""
    seen: dict = {}
    from gqcar.errors import InputError

    def fit_step_tests(tests, *args, **kwargs):
        seen["tests"] = tests
        raise InputError(ACCEPTED)

    import gqcar.identify  # the real module (its other names stay usable by the command)

    monkeypatch.setattr(gqcar.identify, "fit_step_tests", fit_step_tests)

    import gqcar.io.model_json as model_json

    def check_static_compliance(model, car, source="MODEL.json"):
        seen["model"] = model
        raise InputError(ACCEPTED)

    monkeypatch.setattr(model_json, "check_static_compliance", check_static_compliance)
    return seen


def _check_accepted_tests(tests) -> None:
    assert len(tests.tests) in (2, 4)
    for t in tests:
        assert np.all(np.isfinite(t.time_s)) and np.all(np.diff(t.time_s) > 0)
        assert np.all(np.isfinite(t.displacement_m))
        assert np.all(np.isfinite(t.force_N))


def _check_accepted_model(model) -> None:
    assert np.all(np.isfinite(model.sigma)) and np.all(np.asarray(model.sigma) > 0)
    assert np.all(np.isfinite(model.omega)) and np.size(model.sigma) == np.size(model.omega)


def _check_accepted_car(path: Path) -> None:
    from gqcar.io.car_toml import read_car

    car = read_car(path)  # the same reader: it must not have thrown anything but InputError
    for axles in (
        car.test.stiffness_N_per_m,
        car.unsprung.mass_kg,
        car.unsprung.tyre_stiffness_N_per_m,
    ):
        assert axles.front > 0 and axles.rear > 0 and math.isfinite(axles.front + axles.rear)


@pytest.mark.parametrize(("kind", "name", "data"), CASES, ids=[f"{k}-{n}" for k, n, _ in CASES])
def test_hostile_input(tmp_path, capsys, probes, kind, name, data):
    inputs = tmp_path / "in"
    outputs = tmp_path / "out"
    inputs.mkdir()
    outputs.mkdir()
    car = default_car_path()
    if kind == "csv":
        f = inputs / "step.csv"
        f.write_bytes(data)
        argv = ["fit", str(f), "--pairs", "2", "-o", str(outputs / "MODEL.json")]
    elif kind == "toml":
        f = inputs / "car.toml"
        f.write_bytes(data)
        argv = ["build", str(inputs / "none.json"), str(f), "-o", str(outputs / "RESULT.json")]
    else:
        f = inputs / "MODEL.json"
        f.write_bytes(data)
        argv = ["build", str(f), str(car), "-o", str(outputs / "RESULT.json")]

    rc = main(argv)
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err, cap.err[-3000:]
    assert rc == 2, f"exit {rc}: {cap.err[-2000:]}"
    errors = [line for line in cap.err.splitlines() if ": error: " in line]
    assert len(errors) == 1, cap.err[:2000]
    line = errors[0]
    if ACCEPTED not in line:  # refused by a reader: that one line and nothing else
        assert cap.err.splitlines() == [line], cap.err[:2000]
    assert len(line) < 2000, line[:300]
    assert sorted(p.name for p in outputs.iterdir()) == []  # nothing written, nothing partial
    assert sorted(p.name for p in inputs.iterdir()) == [f.name]
    if ACCEPTED in line:  # the reader took it: check what it read
        if kind == "csv":
            _check_accepted_tests(probes["tests"])
        else:
            _check_accepted_model(probes["model"])
    elif kind == "toml":
        if str(inputs / "none.json") in line:  # TOML accepted, then the missing model
            _check_accepted_car(f)
        else:
            assert line.startswith(f"gqcar build: error: {f}:"), line[:300]
    else:
        assert line.startswith(f"gqcar {argv[0]}: error: {f}"), line[:300]


# --------------------------------------------------------------------------- real builds


@pytest.fixture(scope="module")
def plausible_model_doc() -> dict:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_syn_fuzz", Path(__file__).with_name("test_receptance.py")
    )
    syn = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(syn)
    return syn.paper_body_model(seed=1)[1].to_dict()


@pytest.mark.parametrize(
    ("name", "expect"),
    [
        ("huge-sigma", "sigma[0] = 1e+20 1/s: beyond 1e+06 1/s"),
        ("huge-omega", "omega[5] = 1e+300 rad/s: beyond 1e+06 rad/s"),
        ("tiny-sigma", None),
        ("zero-omega", None),
        ("duplicated-pair", None),
    ],
)
def test_extreme_models_through_the_real_build(tmp_path, capsys, plausible_model_doc, name, expect):
    """Models the reader accepts or refuses at the edges: exit 0 or one line, never exit 1."""
    doc = json.loads(json.dumps(plausible_model_doc))
    s, w = doc["sigma"], doc["omega"]
    if name == "huge-sigma":
        s[0] = 1e20
    elif name == "huge-omega":
        w[-1] = 1e300
    elif name == "tiny-sigma":
        s[0] = 1e-300
    elif name == "zero-omega":
        w[0] = 0.0
    else:
        s[1], w[1] = s[0], w[0]
    f = tmp_path / "MODEL.json"
    f.write_text(json.dumps(doc))
    out = tmp_path / "RESULT.json"
    rc = main(["build", str(f), str(default_car_path()), "-o", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err and rc in (0, 2), err[-2000:]
    if rc == 2:
        assert len(err.strip().splitlines()) == 1 and str(f) in err and not out.exists()
        if expect is not None:
            assert expect in err
    else:
        assert expect is None
        result = json.loads(out.read_text())
        assert math.isfinite(result["dc_gain"]) and result["full_order"] >= 8
