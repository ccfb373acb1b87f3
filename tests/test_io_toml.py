"""Car parameter TOML reading and writing (docs/formats.md), plausibility checks."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

import gqcar.io.atomic as atomic
from gqcar.errors import ImplausibleInputError, InputError
from gqcar.io.car_toml import (
    AXLE_RATIO_MAX,
    PARAMETER_KEYS,
    WHEEL_HOP_RANGE_HZ,
    apply_override,
    car_to_toml,
    check_plausible,
    default_car_path,
    get_value,
    read_car,
    write_car,
)
from gqcar.params import Axles, CarParameters, Suspension, Unsprung, paper_baseline

FORMATS_EXAMPLE = """\
[test]        # suspension the step tests were recorded with (baseline, Do)
stiffness_N_per_mm = { front = 25.0, rear = 30.0 }
damping_Ns_per_mm  = { front = 0.50, rear = 0.75 }

[suspension]  # new suspension (Dn)
stiffness_N_per_mm = { front = 23.6, rear = 34.9 }
damping_Ns_per_mm  = { front = 0.62, rear = 0.76 }

[unsprung]    # unsprung mass and tyre per wheel
mass_kg                 = { front = 45.0, rear = 50.0 }
tyre_stiffness_N_per_mm = { front = 250.0, rear = 275.0 }
tyre_damping_Ns_per_mm  = { front = 0.05, rear = 0.06 }
"""


def car_file(tmp_path, text=FORMATS_EXAMPLE, name="car.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def edited(old: str, new: str) -> str:
    assert old in FORMATS_EXAMPLE
    return FORMATS_EXAMPLE.replace(old, new, 1)


# --------------------------------------------------------------------------- good input


def test_contract_example_in_si(tmp_path):
    car = read_car(car_file(tmp_path))
    # N/mm -> N/m and N s/mm -> N s/m is a factor 1000, written out here on purpose.
    assert car.test == Suspension(Axles(25_000.0, 30_000.0), Axles(500.0, 750.0))
    assert car.suspension.stiffness_N_per_m == Axles(23_600.0, 34_900.0)
    assert car.suspension.damping_Ns_per_m.front == pytest.approx(620.0, rel=1e-15)
    assert car.unsprung.mass_kg == Axles(45.0, 50.0)
    assert car.unsprung.tyre_stiffness_N_per_m == Axles(250_000.0, 275_000.0)
    assert car.unsprung.tyre_damping_Ns_per_m.rear == pytest.approx(60.0, rel=1e-15)
    np.testing.assert_array_equal(car.unsprung.mass_kg.per_corner(), [45.0, 45.0, 50.0, 50.0])
    assert car.extra == {}
    assert car == paper_baseline()


def test_bundled_paper_file():
    path = default_car_path()
    assert path.name == "paper.toml" and path.is_file()
    assert "Table 2" in path.read_text() and "Table 3" in path.read_text()
    assert read_car(path) == paper_baseline()


def test_integers_bom_and_crlf_accepted(tmp_path):
    text = edited("front = 45.0, rear = 50.0", "front = 45, rear = 50")
    path = tmp_path / "car.toml"
    path.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    car = read_car(path)
    assert car.unsprung.mass_kg == Axles(45.0, 50.0)
    assert isinstance(car.unsprung.mass_kg.front, float)


def test_zero_damping_allowed(tmp_path):
    text = edited("damping_Ns_per_mm  = { front = 0.62", "damping_Ns_per_mm  = { front = 0")
    text = text.replace(
        "tyre_damping_Ns_per_mm  = { front = 0.05", "tyre_damping_Ns_per_mm = { front = 0.0"
    )
    car = read_car(car_file(tmp_path, text))
    assert car.suspension.damping_Ns_per_m.front == 0.0
    assert car.unsprung.tyre_damping_Ns_per_m.front == 0.0


def test_reduction_table_goes_to_extra(tmp_path):
    text = FORMATS_EXAMPLE + '\n[reduction]\norder = 4\nwheel = "RL"\nmethod = "truncate"\n'
    car = read_car(car_file(tmp_path, text))
    assert car.extra == {"reduction": {"order": 4, "wheel": "RL", "method": "truncate"}}
    car = read_car(car_file(tmp_path, FORMATS_EXAMPLE + "[reduction]\norder = 6\n"))
    assert car.extra == {"reduction": {"order": 6}}


def test_round_trip_exact(tmp_path):
    text = FORMATS_EXAMPLE + '[reduction]\norder = 6\nwheel = "FL"\nmethod = "matchdc"\n'
    car = read_car(car_file(tmp_path, text))
    out = tmp_path / "out.toml"
    write_car(car, out)
    back = read_car(out)
    assert back == car
    assert back.extra["reduction"]["method"] == "matchdc"
    assert car_to_toml(back) == out.read_text()


def test_round_trip_exact_for_awkward_values(tmp_path):
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = rng.lognormal(0.0, 3.0, size=10).tolist()
        car = CarParameters(
            test=Suspension(Axles(v[0], v[1]), Axles(v[2], 0.0)),
            suspension=Suspension(Axles(v[3], v[4]), Axles(v[5], v[6])),
            unsprung=Unsprung(Axles(v[7], 1e-3), Axles(v[8], 1e9), Axles(v[9], 0.1 + 0.2)),
        )
        # random magnitudes are no car: the format round trip only, without plausibility
        back = read_car(car_file(tmp_path, car_to_toml(car)), plausibility=False)
        assert back == car  # bit-exact, although x * 1000 / 1000 != x for some x


def test_written_values_keep_their_decimals(tmp_path):
    rng = np.random.default_rng(1)
    values = [float(f"{x:.4g}") for x in rng.lognormal(0.0, 2.0, size=400)]
    car = read_car(car_file(tmp_path))
    for i in range(0, len(values), 2):
        car = apply_override(car, "suspension.stiffness_N_per_mm.front", values[i])
        car = apply_override(car, "test.damping_Ns_per_mm.rear", values[i + 1])
        text = car_to_toml(car)
        assert f"front = {values[i]!r}," in text
        assert f"rear = {values[i + 1]!r} }}" in text
    assert "damping_Ns_per_mm  = { front = 0.62, rear = 0.76 }" in text


def test_write_car_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "out.toml"
    path.write_text("old")

    def boom(fd):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        write_car(paper_baseline(), path)
    assert os.listdir(tmp_path) == ["out.toml"]
    assert path.read_text() == "old"


def test_car_to_toml_rejects_unwritable_extra():
    car = paper_baseline().replace(extra={"notes": {"a": 1}})
    with pytest.raises(ValueError, match="notes"):
        car_to_toml(car)


# --------------------------------------------------------------------------- dotted keys


def test_parameter_keys():
    assert len(PARAMETER_KEYS) == 2 * (2 + 2 + 3)
    assert "suspension.stiffness_N_per_mm.front" in PARAMETER_KEYS
    assert "unsprung.mass_kg.rear" in PARAMETER_KEYS


def test_get_value_in_toml_units():
    car = paper_baseline()
    assert get_value(car, "suspension.stiffness_N_per_mm.front") == 23.6
    assert get_value(car, "test.damping_Ns_per_mm.rear") == 0.75
    assert get_value(car, "unsprung.mass_kg.rear") == 50.0
    assert get_value(car, "unsprung.tyre_damping_Ns_per_mm.front") == 0.05


def test_apply_override():
    car = paper_baseline()
    new = apply_override(car, "suspension.stiffness_N_per_mm.front", 30)
    assert new.suspension.stiffness_N_per_m == Axles(
        30_000.0, car.suspension.stiffness_N_per_m.rear
    )
    assert get_value(new, "suspension.stiffness_N_per_mm.front") == 30.0
    assert car == paper_baseline()  # the input is not modified
    assert new.test == car.test and new.unsprung == car.unsprung
    new = apply_override(car, "unsprung.mass_kg.rear", 55.5)
    assert new.unsprung.mass_kg == Axles(45.0, 55.5)
    assert apply_override(car, "test.damping_Ns_per_mm.front", 0.0).test.damping_Ns_per_m.front == 0
    for key in PARAMETER_KEYS:
        assert get_value(apply_override(car, key, 1.25), key) == 1.25


@pytest.mark.parametrize(
    "key",
    [
        "suspension.stiffness_N_per_mm.middle",
        "suspension.stiffness_N_per_m.front",
        "suspension.stiffness_N_per_mm",
        "body.mass_kg.front",
        "unsprung.mass_kg.front.x",
        "reduction.order",
    ],
)
def test_unknown_override_key(key):
    with pytest.raises(InputError, match="^" + re.escape(key) + ": unknown parameter"):
        apply_override(paper_baseline(), key, 1.0)
    with pytest.raises(InputError, match="unknown parameter"):
        get_value(paper_baseline(), key)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("suspension.stiffness_N_per_mm.front", -3, "must be > 0, got -3"),
        ("unsprung.mass_kg.rear", 0.0, "must be > 0, got 0.0"),
        ("test.damping_Ns_per_mm.front", -0.1, "must be >= 0, got -0.1"),
        ("test.damping_Ns_per_mm.front", float("nan"), "must be a finite number"),
        ("test.damping_Ns_per_mm.front", True, "must be a number, got true"),
        ("test.damping_Ns_per_mm.front", "1", "must be a number, got '1'"),
    ],
)
def test_bad_override_value(key, value, problem):
    with pytest.raises(InputError, match="^" + re.escape(f"{key}: {problem}")):
        apply_override(paper_baseline(), key, value)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        # negative / zero stiffness or mass
        (
            "stiffness_N_per_mm = { front = 23.6",
            "stiffness_N_per_mm = { front = -3",
            r"car\.toml: suspension\.stiffness_N_per_mm\.front: must be > 0, got -3$",
        ),
        (
            "rear = 30.0 }",
            "rear = 0.0 }",
            r"car\.toml: test\.stiffness_N_per_mm\.rear: must be > 0, got 0\.0$",
        ),
        (
            "mass_kg                 = { front = 45.0",
            "mass_kg = { front = 0",
            r"car\.toml: unsprung\.mass_kg\.front: must be > 0, got 0$",
        ),
        (
            "front = 250.0",
            "front = -250.0",
            r"car\.toml: unsprung\.tyre_stiffness_N_per_mm\.front: must be > 0, got -250\.0$",
        ),
        # negative damping
        (
            "rear = 0.76",
            "rear = -0.76",
            r"car\.toml: suspension\.damping_Ns_per_mm\.rear: must be >= 0, got -0\.76$",
        ),
        (
            "front = 0.05",
            "front = -1e-3",
            r"car\.toml: unsprung\.tyre_damping_Ns_per_mm\.front: must be >= 0, got -0\.001$",
        ),
        # non-numeric, boolean, NaN, inf
        (
            "front = 0.50",
            'front = "0.5"',
            r"car\.toml: test\.damping_Ns_per_mm\.front: must be a number, got '0\.5'$",
        ),
        (
            "front = 0.50",
            "front = true",
            r"car\.toml: test\.damping_Ns_per_mm\.front: must be a number, got true$",
        ),
        (
            "front = 0.50",
            "front = nan",
            r"car\.toml: test\.damping_Ns_per_mm\.front: must be a finite number, got nan$",
        ),
        (
            "rear = 50.0",
            "rear = inf",
            r"car\.toml: unsprung\.mass_kg\.rear: must be a finite number, got inf$",
        ),
        (
            "rear = 50.0",
            "rear = [50.0]",
            r"car\.toml: unsprung\.mass_kg\.rear: must be a number, got \[50\.0\]$",
        ),
        # unknown keys and tables
        (
            "front = 23.6, rear = 34.9 }",
            "front = 23.6, rear = 34.9, middle = 1.0 }",
            r"car\.toml: suspension\.stiffness_N_per_mm\.middle: unknown key \(expected front",
        ),
        (
            "damping_Ns_per_mm  = { front = 0.50, rear = 0.75 }",
            "damping_Ns_per_mm  = { front = 0.50, rear = 0.75 }\nstiffness = 3",
            r"car\.toml: test\.stiffness: unknown key \(expected stiffness_N_per_mm, damping",
        ),
        (
            "[unsprung]",
            "[body]\nmass_kg = 1200\n\n[unsprung]",
            r"car\.toml: body: unknown key \(expected test, suspension, unsprung, reduction",
        ),
        (
            "[test]",
            "order = 6\n[test]",
            r"car\.toml: order: unknown key",
        ),
        # missing keys and tables, wrong shapes
        (
            "front = 23.6, rear = 34.9 }",
            "front = 23.6 }",
            r"car\.toml: suspension\.stiffness_N_per_mm\.rear: missing key$",
        ),
        (
            "tyre_damping_Ns_per_mm  = { front = 0.05, rear = 0.06 }",
            "",
            r"car\.toml: unsprung\.tyre_damping_Ns_per_mm: missing key$",
        ),
        (
            "stiffness_N_per_mm = { front = 25.0, rear = 30.0 }",
            "stiffness_N_per_mm = 25.0",
            r"car\.toml: test\.stiffness_N_per_mm: must be an inline table .* got 25\.0$",
        ),
    ],
)
def test_bad_values_and_keys(tmp_path, old, new, message):
    path = car_file(tmp_path, edited(old, new))
    with pytest.raises(InputError, match=message):
        read_car(path)


def test_missing_table(tmp_path):
    text = FORMATS_EXAMPLE[: FORMATS_EXAMPLE.index("[unsprung]")]
    with pytest.raises(InputError, match=r"car\.toml: unsprung: missing table \[unsprung\]"):
        read_car(car_file(tmp_path, text))


def test_table_not_a_table(tmp_path):
    text = "test = 5\n" + FORMATS_EXAMPLE[FORMATS_EXAMPLE.index("[suspension]") :]
    with pytest.raises(InputError, match=r"car\.toml: test: must be a table, got 5"):
        read_car(car_file(tmp_path, text))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("order = 0", r"reduction\.order: must be an integer >= 1, got 0"),
        ("order = 6.0", r"reduction\.order: must be an integer >= 1, got 6\.0"),
        ("order = true", r"reduction\.order: must be an integer >= 1, got true"),
        ('wheel = "XX"', r"reduction\.wheel: must be one of FL, FR, RL, RR, got 'XX'"),
        ("method = 3", r"reduction\.method: must be one of 'matchdc', 'truncate', got 3$"),
        (
            'method = "balred"',
            r"reduction\.method: must be one of 'matchdc', 'truncate', got 'balred'$",
        ),
        (
            "tolerance = 1e-6",
            r"reduction\.tolerance: unknown key \(expected order, wheel, method\)",
        ),
    ],
)
def test_bad_reduction(tmp_path, table, message):
    path = car_file(tmp_path, FORMATS_EXAMPLE + f"\n[reduction]\n{table}\n")
    with pytest.raises(InputError, match=rf"/car\.toml: {message}"):
        read_car(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match=r"nope\.toml: no such file"):
        read_car(tmp_path / "nope.toml")
    with pytest.raises(InputError, match=r"car\.toml: invalid TOML"):
        read_car(car_file(tmp_path, FORMATS_EXAMPLE + "[test\n"))
    with pytest.raises(InputError, match=r"car\.toml: invalid TOML"):
        read_car(car_file(tmp_path, FORMATS_EXAMPLE + "[test]\n"))  # a table twice
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match=r"bin\.toml: not UTF-8"):
        read_car(bad)
    with pytest.raises(InputError, match=r"is a directory"):
        read_car(tmp_path)


def test_messages_are_one_line(tmp_path):
    with pytest.raises(InputError, match=r"car\.toml: invalid TOML: \S") as err:
        read_car(car_file(tmp_path, FORMATS_EXAMPLE + "[test\n"))
    assert "\n" not in str(err.value)


def test_written_files_have_the_usual_permissions(tmp_path):
    path = tmp_path / "car.toml"
    old = os.umask(0o022)
    try:
        write_car(paper_baseline(), path)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_utf16_hint(tmp_path):
    bad = tmp_path / "u16.toml"
    bad.write_bytes(FORMATS_EXAMPLE.encode("utf-16"))
    with pytest.raises(InputError, match=r"u16\.toml: not UTF-8 text \(byte 0\) \(UTF-16\?"):
        read_car(bad)


@pytest.mark.parametrize(
    "text",
    ["a = " + "[" * 5000 + "]" * 5000, "a = " + "1" * 5000, "a = {" * 3000],
)
def test_hostile_toml_is_one_line_input_error(tmp_path, text):
    with pytest.raises(InputError, match=r"car\.toml: invalid TOML") as err:
        read_car(car_file(tmp_path, text + "\n" + FORMATS_EXAMPLE))
    assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- plausibility


def _hop(m_kg, kt_N_per_mm, ks_N_per_mm):
    """Eq. (27) by hand, in the file's units: sqrt((Kt + Ks) / Mu) / 2 pi."""
    return np.sqrt((kt_N_per_mm + ks_N_per_mm) * 1e3 / m_kg) / (2 * np.pi)


def test_paper_car_is_plausible():
    check_plausible(paper_baseline())  # eq. (27): 12.4 Hz front, 12.2 Hz rear
    assert _hop(45.0, 250.0, 23.6) == pytest.approx(12.4, abs=0.05)  # the paper's Table 4


def test_spring_in_N_per_m_under_N_per_mm(tmp_path):
    # 25000 "N/mm" (N/m typed): eq. (27) gives sqrt(25.25e6 / 45) / 2 pi = 119 Hz at the front
    text = edited(
        "stiffness_N_per_mm = { front = 25.0, rear = 30.0 }",
        "stiffness_N_per_mm = { front = 25000.0, rear = 30000.0 }",
    )
    f = _hop(45.0, 250.0, 25000.0)
    assert f == pytest.approx(119.2, abs=0.1)
    with pytest.raises(
        ImplausibleInputError,
        match=r"car\.toml: test\.stiffness_N_per_mm\.front: the wheel-hop estimate "
        r"sqrt\(\(Kt \+ Ks\)/Mu\)/2pi \(eq\. 27\) is 119 Hz, outside 3-40 Hz .*"
        r"in N/m under a _N_per_mm key\? \(25000 N/m is 25 N/mm\)",
    ):
        read_car(car_file(tmp_path, text))


def test_tyre_in_N_per_m(tmp_path):
    text = edited("front = 250.0, rear = 275.0", "front = 250000.0, rear = 275000.0")
    f = _hop(45.0, 250000.0, 25.0)  # the test spring: 375.2 Hz
    with pytest.raises(
        ImplausibleInputError,
        match=rf"unsprung\.tyre_stiffness_N_per_mm\.front: .* is {f:.3g} Hz.*"
        r"\(250000 N/m is 250 N/mm\)",
    ):
        read_car(car_file(tmp_path, text))
    assert f == pytest.approx(375.2, abs=0.1)


def test_mass_in_grams(tmp_path):
    text = edited("front = 45.0, rear = 50.0", "front = 45000.0, rear = 50000.0")
    with pytest.raises(
        ImplausibleInputError,
        match=r"unsprung\.mass_kg\.front: .* is 0\.393 Hz, outside 3-40 Hz .* in g instead of kg\? "
        r"\(45000 g is 45 kg\)",
    ):
        read_car(car_file(tmp_path, text))


def _car_with_mass(m_kg: float):
    return apply_override(paper_baseline(), "unsprung.mass_kg.front", m_kg)


def test_wheel_hop_threshold_both_sides():
    lo, hi = WHEEL_HOP_RANGE_HZ
    kt = 250.0e3
    # front springs: test 25 N/mm (the higher eq. 27 frequency), new 23.6 N/mm (the lower)
    for f_limit, ks in ((lo, 23.6e3), (hi, 25.0e3)):
        m_edge = (kt + ks) / (2 * np.pi * f_limit) ** 2  # the mass at which eq. (27) = limit
        inside = m_edge * (0.999 if f_limit == lo else 1.001)
        outside = m_edge * (1.001 if f_limit == lo else 0.999)
        check_plausible(_car_with_mass(inside))
        with pytest.raises(ImplausibleInputError, match=r"unsprung\.mass_kg\.front|stiffness"):
            check_plausible(_car_with_mass(outside))


def test_axle_ratio_threshold_both_sides(tmp_path):
    car = paper_baseline()
    key = "suspension.damping_Ns_per_mm.front"
    rear = get_value(car, "suspension.damping_Ns_per_mm.rear")  # 0.76
    check_plausible(apply_override(car, key, rear * AXLE_RATIO_MAX * 0.999))
    with pytest.raises(
        ImplausibleInputError,
        match=r"^car: suspension\.damping_Ns_per_mm: front = 76\.076 and rear = 0\.76 are "
        r"100\.1x apart \(more than 100x\): one of them in N/m",
    ):
        check_plausible(apply_override(car, key, rear * AXLE_RATIO_MAX * 1.001))
    # a zero damping has no ratio; the format allows it
    check_plausible(apply_override(car, "unsprung.tyre_damping_Ns_per_mm.front", 0.0))


def test_one_axle_in_N_per_m_names_the_key(tmp_path):
    text = edited(
        "damping_Ns_per_mm  = { front = 0.62, rear = 0.76 }",
        "damping_Ns_per_mm  = { front = 620.0, rear = 0.76 }",
    )
    with pytest.raises(
        ImplausibleInputError, match=r"suspension\.damping_Ns_per_mm: front = 620 and rear = 0\.76"
    ):
        read_car(car_file(tmp_path, text))
    assert (
        read_car(car_file(tmp_path, text), plausibility=False).suspension.damping_Ns_per_m.front
        == 620e3
    )


# --------------------------------------------------------------------------- docs/formats.md

FORMATS_MD = Path(__file__).resolve().parents[1] / "docs" / "formats.md"


def test_formats_md_example_reads(tmp_path):
    text = FORMATS_MD.read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    car = read_car(car_file(tmp_path, block))
    assert car.test == paper_baseline().test and car.unsprung == paper_baseline().unsprung
    assert car.extra == {"reduction": {"order": 6, "wheel": "FL", "method": "matchdc"}}


def test_formats_md_error_example_is_the_real_message(tmp_path):
    text = FORMATS_MD.read_text()
    shown = text.split("gives\n\n```\n", 1)[1].split("```", 1)[0]
    shown = " ".join(shown.split()).removeprefix("gqcar build: error: ")
    path = car_file(
        tmp_path,
        edited(
            "stiffness_N_per_mm = { front = 25.0, rear = 30.0 }",
            "stiffness_N_per_mm = { front = 25000.0, rear = 30000.0 }",
        ),
    )
    with pytest.raises(ImplausibleInputError, match=r"test\.stiffness_N_per_mm\.front: the") as err:
        read_car(path)
    assert str(err.value) == shown.replace("car.toml", str(path), 1)
