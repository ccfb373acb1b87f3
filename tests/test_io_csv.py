"""Step-test CSV reading and writing (``docs/formats.md``, step-test CSV), and atomic writes."""

from __future__ import annotations

import math
import os
import stat
import warnings

import numpy as np
import pytest

import gqcar.io.steptest_csv as io_csv
from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.io.atomic import atomic_write_bytes, atomic_write_files, atomic_write_text
from gqcar.io.steptest_csv import (
    CsvNote,
    parse_trigger,
    read_step_tests,
    write_step_tests,
    write_step_tests_dir,
)
from gqcar.steptests import StepTest, StepTests

HEADER = "excited,time_s,force_N,FL_mm,FR_mm,RL_mm,RR_mm"


def synthetic(corners=CORNERS, n=150, dt=1e-3, force=250.0) -> StepTests:
    """Damped step responses in metres, zero at t = 0, distinct per test and channel."""
    dts = dt if isinstance(dt, dict) else dict.fromkeys(corners, dt)
    ns = n if isinstance(n, dict) else dict.fromkeys(corners, n)
    tests = []
    for i, c in enumerate(corners):
        t = dts[c] * np.arange(ns[c])
        gains = 1e-3 * (1.0 + np.arange(4) + 0.37 * i)
        shape = 1.0 - np.exp(-t / 0.03) * np.cos(2 * np.pi * 9.0 * t)
        tests.append(StepTest(c, t, gains[:, None] * shape[None, :], force * (1 + 0.1 * i), "x"))
    return StepTests(tuple(tests))


def assert_same(got: StepTests, want: StepTests, rtol=1e-9) -> None:
    assert got.excited == want.excited
    for g, w in zip(got, want, strict=True):
        assert g.time_s.shape == w.time_s.shape
        np.testing.assert_allclose(g.time_s, w.time_s, rtol=0, atol=rtol * w.time_s[-1])
        scale = np.max(np.abs(w.displacement_m))
        np.testing.assert_allclose(g.displacement_m, w.displacement_m, rtol=0, atol=rtol * scale)
        fscale = np.max(np.abs(w.force_N))
        np.testing.assert_allclose(g.force_N, w.force_N, rtol=0, atol=rtol * fscale)
        assert g.step_force_N == pytest.approx(w.step_force_N, rel=rtol)


def csv_file(tmp_path, lines, name="steps.csv", header=HEADER, newline="\n", bom=False):
    path = tmp_path / name
    text = newline.join([header, *lines]) + newline
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    return path


def step_lines(corner, n=12, dt=0.01, force=100.0, start=0, mm=(0.0, 0.0, 0.0, 0.0)):
    """Rows of a flat test: ``n`` samples from sample ``start`` with constant channels."""
    out = []
    for k in range(start, start + n):
        f = force if k >= 0 else 0.0
        out.append(f"{corner},{k * dt!r},{f!r}," + ",".join(repr(v) for v in mm))
    return out


def half_file(tmp_path, fl_lines, name="steps.csv", **kw):
    """A file with the given FL rows and a valid RL test."""
    return csv_file(tmp_path, [*fl_lines, *step_lines("RL")], name=name, **kw)


# --------------------------------------------------------------------------- good input


@pytest.mark.parametrize("pretrigger_s", [0.0, 0.02])
def test_round_trip_all_four(tmp_path, pretrigger_s):
    tests = synthetic()
    path = tmp_path / "out.csv"
    offsets = [12.5, -3.25, 700.0, 0.001] if pretrigger_s else None
    write_step_tests(tests, path, pretrigger_s=pretrigger_s, offsets_mm=offsets)
    got = read_step_tests(path)
    assert_same(got, tests)
    assert all(t.source == str(path) for t in got)
    assert got[CORNERS[0]].time_s[0] == 0.0


def test_round_trip_offsets_without_pretrigger(tmp_path):
    # Without pre-trigger rows the t = 0 sample (0 + offset) is the offset.
    tests = synthetic()
    path = tmp_path / "out.csv"
    write_step_tests(tests, path, offsets_mm=[1.0, 2.0, 3.0, 4.0])
    assert_same(read_step_tests(path), tests)


def test_pretrigger_rows_written_on_grid(tmp_path):
    tests = synthetic(corners=("FL", "RL"), dt=2e-3)
    path = tmp_path / "out.csv"
    write_step_tests(tests, path, pretrigger_s=0.01)
    rows = [r.split(",") for r in path.read_text().splitlines()[1:]]
    fl = [r for r in rows if r[0] == "FL"]
    want = [-0.01, -0.008, -0.006, -0.004, -0.002, 0]
    assert [float(r[1]) for r in fl[:6]] == pytest.approx(want)
    assert all(float(r[2]) == 0.0 for r in fl[:5])
    assert len(fl) == 5 + tests["FL"].time_s.size


def test_round_trip_dir(tmp_path):
    tests = synthetic()
    out = tmp_path / "new" / "dir"
    paths = write_step_tests_dir(tests, out, pretrigger_s=0.005, offsets_mm=[1, 2, 3, 4])
    assert [p.name for p in paths] == [f"step_{c}.csv" for c in CORNERS]
    assert sorted(os.listdir(out)) == sorted(p.name for p in paths)
    assert_same(read_step_tests(paths), tests)
    assert_same(read_step_tests(out), tests)  # a directory means its *.csv
    assert read_step_tests(paths)["RL"].source == str(out / "step_RL.csv")


def test_dir_and_single_file_hold_the_same_noisy_rows(tmp_path):
    tests = synthetic()
    kw = dict(pretrigger_s=0.01, noise_mm=0.01, force_noise_N=1.0, seed=3)
    write_step_tests(tests, tmp_path / "all.csv", **kw)
    paths = write_step_tests_dir(tests, tmp_path / "d", **kw)
    rows = (tmp_path / "all.csv").read_text().splitlines()[1:]
    split = [line for p in paths for line in p.read_text().splitlines()[1:]]
    assert rows == split


def test_noise_is_deterministic_and_readable(tmp_path):
    tests = synthetic(n=400)
    a, b, c = (tmp_path / f"{x}.csv" for x in "abc")
    kw = dict(pretrigger_s=0.05, offsets_mm=[5, 5, 5, 5], noise_mm=1e-3, force_noise_N=2.5)
    write_step_tests(tests, a, seed=1, **kw)
    write_step_tests(tests, b, seed=1, **kw)
    write_step_tests(tests, c, seed=2, **kw)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    got = read_step_tests(a)
    for g, w in zip(got, tests, strict=True):
        # 1 % force noise (2.5 N): the median of 400 samples (standard error
        # 1.25 sigma / sqrt(400)) less the mean of 50 pre-trigger samples (sigma / sqrt(50))
        # is within 4 standard errors of the step; a constant force within noise is ideal.
        se = math.hypot(1.25 * 2.5 / math.sqrt(400), 2.5 / math.sqrt(50))
        assert g.step_force_N == pytest.approx(w.step_force_N, abs=4 * se)
        assert g.is_ideal_step
        assert np.max(np.abs(g.force_N - w.force_N)) < 6 * 2.5
        np.testing.assert_allclose(g.displacement_m, w.displacement_m, atol=1e-5)


def test_hand_made_file_offsets_and_force(tmp_path):
    # FL: two pre-trigger rows with mean (1, 2, 3, 4) mm; RL: no pre-trigger rows,
    # the t = 0 row (10, 20, 30, 40) is the offset.  Force means 50 N and -80 N.
    lines = [
        "FL,-0.2,0.0,0.5,1.5,2.5,3.5",
        "FL,-0.1,0.0,1.5,2.5,3.5,4.5",
    ]
    for k in range(10):
        lines.append(f"FL,{k / 10},{49.0 if k % 2 else 51.0},{1 + k},{2 + 2 * k},3,{4 - k}")
        lines.append(f"RL,{k / 20},-80,{10 + k},20,30,{40 + 0.5 * k}")
    got = read_step_tests(csv_file(tmp_path, lines))
    assert got.is_half and got.excited == ("FL", "RL")
    fl, rl = got["FL"], got["RL"]
    k = np.arange(10)
    np.testing.assert_allclose(fl.time_s, k / 10, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rl.time_s, k / 20, rtol=0, atol=1e-15)
    assert fl.dt_s == pytest.approx(0.1) and rl.dt_s == pytest.approx(0.05)
    assert fl.step_force_N == pytest.approx(50.0)  # median of 49, 51, ...
    np.testing.assert_array_equal(fl.force_N, np.where(k % 2, 49.0, 51.0))  # pre-trigger mean 0
    assert rl.step_force_N == pytest.approx(-80.0)
    np.testing.assert_array_equal(rl.force_N, np.full(10, -80.0))  # no pre-trigger: offset 0
    want_fl = np.array([k, 2 * k, 0 * k, -k]) * 1e-3
    want_rl = np.array([k, 0 * k, 0 * k, 0.5 * k]) * 1e-3
    np.testing.assert_allclose(fl.displacement_m, want_fl, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rl.displacement_m, want_rl, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rl.receptance_m_per_N, want_rl / -80.0, atol=1e-18)


def test_columns_in_any_order_extra_columns_noted_crlf_bom(tmp_path):
    header = "RR_mm,note,time_s,FL_mm,excited,RL_mm,force_N,FR_mm,temp_C"
    lines = []
    for c in ("RL", "FL"):
        for k in range(-2, 10):
            f = 0 if k < 0 else 10
            lines.append(f"{4 + max(k, 0)},hi,{k * 0.001},{1},{c},{3},{f},{2},21.5")
    path = csv_file(tmp_path, lines, header=header, newline="\r\n", bom=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a note is data, never a Python warning
        got = read_step_tests(path)
    assert [n.kind for n in got.notes] == [CsvNote.EXTRA_COLUMNS]
    assert str(got.notes[0]) == f"{path}: row 1: ignoring extra column(s) 'note', 'temp_C'"
    assert got.excited == ("FL", "RL")
    np.testing.assert_allclose(got["FL"].displacement_m[3], np.arange(10) * 1e-3, atol=1e-15)
    np.testing.assert_allclose(got["FL"].displacement_m[:3], 0.0, atol=1e-15)


def test_rows_of_a_test_need_not_be_contiguous(tmp_path):
    fl = step_lines("FL", n=12, mm=(1, 1, 1, 1))
    rl = step_lines("RL", n=12)
    lines = [x for pair in zip(fl, rl, strict=True) for x in pair]  # interleaved
    got = read_step_tests(csv_file(tmp_path, lines))
    assert got.excited == ("FL", "RL")
    assert got["FL"].time_s.size == 12


def test_several_files_different_dt_and_duration(tmp_path):
    tests = synthetic(
        n={"FL": 100, "FR": 120, "RL": 80, "RR": 150},
        dt={"FL": 1e-3, "FR": 2e-3, "RL": 5e-4, "RR": 1e-3},
    )
    write_step_tests(StepTests(tests.tests[:2]), tmp_path / "front.csv", pretrigger_s=0.004)
    write_step_tests(StepTests(tests.tests[2:]), tmp_path / "rear.csv")
    got = read_step_tests([str(tmp_path / "front.csv"), tmp_path / "rear.csv"])
    assert_same(got, tests)
    assert [t.dt_s for t in got] == pytest.approx([1e-3, 2e-3, 5e-4, 1e-3])


def test_times_printed_with_few_decimals_are_accepted(tmp_path):
    # dt = 1/3000 s with 7 decimals: rounding errors up to 1.5e-4 dt, within the 1e-3 tolerance.
    lines = [f"FL,{k / 3000:.7f},{5 * (k >= 0)},{k},0,0,0" for k in range(-3, 30)]
    got = read_step_tests(half_file(tmp_path, lines))
    assert got["FL"].dt_s == pytest.approx(1 / 3000, rel=1e-6)
    assert got["FL"].time_s[0] == 0.0


def test_trailing_blank_lines_are_skipped(tmp_path):
    path = csv_file(tmp_path, [*step_lines("FL"), *step_lines("RL"), "", ""])
    assert len(read_step_tests(path)) == 2


# --------------------------------------------------------------------------- bad input


def test_missing_column(tmp_path):
    path = csv_file(tmp_path, ["FL,0,1,0,0,0"], header=HEADER.replace(",RR_mm", ""))
    with pytest.raises(InputError, match=r"steps\.csv: row 1: missing column\(s\) RR_mm"):
        read_step_tests(path)


def test_duplicate_column(tmp_path):
    path = csv_file(tmp_path, ["FL,0,1,0,0,0,0,0"], header=HEADER + ",FL_mm")
    with pytest.raises(InputError, match=r"steps\.csv: row 1: column FL_mm appears 2 times"):
        read_step_tests(path)


@pytest.mark.parametrize(
    ("cell", "column", "problem"),
    [
        ("nan", "FL_mm", "not a finite number: 'nan'"),
        ("NaN", "force_N", "not a finite number: 'NaN'"),
        ("inf", "RR_mm", "not a finite number: 'inf'"),
        ("-inf", "time_s", "not a finite number: '-inf'"),
        ("abc", "FR_mm", "not a number: 'abc'"),
        ("1e308", "force_N", r"'1e308' is out of range \(\|value\| > 1e\+09\)"),
        ("1,5", "RL_mm", None),  # a decimal comma makes one cell too many
        ("", "force_N", "empty cell"),
    ],
)
def test_bad_cells_name_row_and_column(tmp_path, cell, column, problem):
    lines = step_lines("FL")
    cols = HEADER.split(",")
    cells = lines[3].split(",")
    cells[cols.index(column)] = cell
    lines[3] = ",".join(cells)
    path = half_file(tmp_path, lines)
    if problem is None:
        match = r"steps\.csv: row 5: 8 cells, the header has 7"
    else:
        match = rf"steps\.csv: row 5, column {column}: {problem}"
    with pytest.raises(InputError, match=match):
        read_step_tests(path)


def test_too_few_cells(tmp_path):
    lines = step_lines("FL")
    lines[0] = "FL,0,1"
    with pytest.raises(InputError, match=r"steps\.csv: row 2: 3 cells, the header has 7"):
        read_step_tests(half_file(tmp_path, lines))


def test_unknown_corner(tmp_path):
    lines = step_lines("FL")
    lines[5] = lines[5].replace("FL", "XX", 1)
    with pytest.raises(InputError, match=r"steps\.csv: row 7, column excited: unknown corner 'XX'"):
        read_step_tests(half_file(tmp_path, lines))


def test_non_increasing_time(tmp_path):
    lines = step_lines("FL")
    lines[4], lines[5] = lines[5], lines[4]
    with pytest.raises(
        InputError,
        match=r"steps\.csv: row 7, column time_s: time not strictly increasing in test FL",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_repeated_time(tmp_path):
    lines = step_lines("FL")
    lines[6] = lines[5]
    with pytest.raises(InputError, match=r"steps\.csv: row 8, column time_s: time not strictly"):
        read_step_tests(half_file(tmp_path, lines))


def test_test_given_twice_in_one_file(tmp_path):
    lines = step_lines("FL") + step_lines("FL")
    with pytest.raises(InputError, match=r"steps\.csv: row 14: test FL given twice in this file"):
        read_step_tests(half_file(tmp_path, lines))


def test_test_given_twice_across_files(tmp_path):
    a = half_file(tmp_path, step_lines("FL"), name="a.csv")
    b = csv_file(tmp_path, step_lines("FL"), name="b.csv")
    with pytest.raises(InputError, match=r"b\.csv: test FL given twice \(also in .*a\.csv\)"):
        read_step_tests([a, b])


def test_same_file_twice(tmp_path):
    a = half_file(tmp_path, step_lines("FL"), name="a.csv")
    with pytest.raises(InputError, match=r"a\.csv: file given twice"):
        read_step_tests([a, a])


@pytest.mark.parametrize(
    ("corners", "listed"),
    [
        (("FL",), "FL"),
        (("FL", "FR"), "FL, FR"),
        (("FL", "FR", "RL"), "FL, FR, RL"),
        (("FR", "RR"), "FR, RR"),
    ],
)
def test_wrong_set_of_tests(tmp_path, corners, listed):
    path = csv_file(tmp_path, [x for c in corners for x in step_lines(c)])
    with pytest.raises(InputError, match=rf"steps\.csv: tests for {listed} given; need all four"):
        read_step_tests(path)


def test_wrong_set_names_all_files(tmp_path):
    a = csv_file(tmp_path, step_lines("FL"), name="a.csv")
    b = csv_file(tmp_path, step_lines("FR"), name="b.csv")
    with pytest.raises(InputError, match=r"a\.csv, .*b\.csv: tests for FL, FR given"):
        read_step_tests([a, b])


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (b"", "empty file"),
        (b"\n\r\n\n", "empty file"),
        (b"\xef\xbb\xbf", "empty file"),
        ((HEADER + "\n").encode(), "no data rows after the header"),
    ],
)
def test_empty_files(tmp_path, text, problem):
    path = tmp_path / "steps.csv"
    path.write_bytes(text)
    with pytest.raises(InputError, match=rf"steps\.csv: {problem}"):
        read_step_tests(path)


def test_missing_file_and_no_files(tmp_path):
    with pytest.raises(InputError, match=r"nope\.csv: no such file"):
        read_step_tests(tmp_path / "nope.csv")
    with pytest.raises(InputError, match="no step-test CSV file given"):
        read_step_tests([])
    with pytest.raises(InputError, match=r"holds no \*\.csv files"):
        read_step_tests(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "steps.csv"
    path.write_bytes(HEADER.encode() + b"\nFL,0,1,\xff,0,0,0\n")
    with pytest.raises(
        InputError,
        match=r"steps\.csv: row 2: not UTF-8 text \(byte 0xff at offset \d+\): save the file "
        "as UTF-8",
    ):
        read_step_tests(path)


def test_too_few_samples_after_step(tmp_path):
    lines = step_lines("FL", n=14, start=-5)  # 9 samples at t >= 0
    with pytest.raises(
        InputError, match=r"steps\.csv: test FL: only 9 sample\(s\) from the step instant on"
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_single_sample(tmp_path):
    with pytest.raises(InputError, match=r"steps\.csv: test FL: only 1 sample \(row 2\)"):
        read_step_tests(half_file(tmp_path, step_lines("FL", n=1)))


def test_zero_force(tmp_path):
    with pytest.raises(InputError, match=r"steps\.csv: test FL, column force_N: the force is zero"):
        read_step_tests(half_file(tmp_path, step_lines("FL", force=0.0)))


def test_zero_mean_noisy_force_never_rises(tmp_path):
    rng = np.random.default_rng(0)
    lines = [f"FL,{k / 100},{rng.normal(0, 1)!r},0,0,0,0" for k in range(50)]
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force never rises above its noise: "
        r"the largest \|force\| is [0-9.]+ N at row \d+ \(time_s = [0-9.]+\)",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_constant_force_through_the_trigger_is_zero(tmp_path):
    # The pre-trigger mean is the force offset (like the displacements): a force of 100 N
    # before and after time_s = 0 is no step at all.
    lines = [f"FL,{k / 100},{100},0,0,0,0" for k in range(-5, 20)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL, column force_N: the force is zero"):
        read_step_tests(half_file(tmp_path, lines))


def test_ramp_does_not_settle(tmp_path):
    lines = [f"FL,{k / 100},{10 + k},0,0,0,0" for k in range(20)]
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force does not settle: it reaches 90 % "
        r"of its final 24\.5 N only at row 15 \(time_s = 0\.13\)",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_force_dropping_out_names_the_row(tmp_path):
    lines = [f"FL,{k / 100},{0 if k >= 90 else 100},0,0,0,0" for k in range(100)]
    # sample k is on row k + 2 (the header is row 1)
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force drops out: it reaches 100 N, "
        r"then falls to 0 N at row 92 \(time_s = 0\.9\)",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_force_changing_sign_names_the_row(tmp_path):
    lines = [f"FL,{k / 100},{-40 if k >= 60 else 100},0,0,0,0" for k in range(100)]
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force changes sign after the step: "
        r"-40 N at row 62 \(time_s = 0\.6\) while the step is \+100 N",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_second_step_names_the_row(tmp_path):
    lines = [f"FL,{k / 100},{150 if k >= 70 else 100},0,0,0,0" for k in range(100)]
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force shows a second step: it changes "
        r"from 100 N to 150 N around row 72 \(time_s = 0\.7\)",
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_nan_force_cell(tmp_path):
    lines = step_lines("FL")
    lines[4] = lines[4].replace(",100.0,", ",NaN,")
    with pytest.raises(
        InputError, match=r"steps\.csv: row 6, column force_N: not a finite number: 'NaN'"
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_force_noise_is_accepted_as_an_ideal_step(tmp_path):
    rng = np.random.default_rng(1)
    f = 100 + rng.normal(0, 3.0, 2000)  # 3 % rms noise, peaks near 12 %
    lines = [f"FL,{k / 1000},{float(f[k])!r},0,0,0,0" for k in range(2000)]
    got = read_step_tests(half_file(tmp_path, lines))
    assert got["FL"].step_force_N == pytest.approx(np.median(f))
    assert got["FL"].is_ideal_step
    np.testing.assert_array_equal(got["FL"].force_N, f)


def test_pretrigger_force_offset_is_removed_and_noted(tmp_path):
    # A 30 N preload before the step: subtracted from the whole force history.
    lines = [f"FL,{k / 100},{30 if k < 0 else 130},0,0,0,0" for k in range(-5, 20)]
    got = read_step_tests(half_file(tmp_path, lines))
    np.testing.assert_array_equal(got["FL"].force_N, np.full(20, 100.0))
    (note,) = got.notes
    assert note.kind is CsvNote.FORCE_OFFSET
    assert "force_N before the step averages 30 N, 30 % of the step 100 N" in note.text


def hydraulic_force(t, rise_s=0.02, overshoot=0.05, sag=0.03, duration=None):
    """Second-order actuator response (closed form) with a linear sag; see test_steptests."""
    L = math.log(overshoot)
    zeta = -L / math.sqrt(math.pi**2 + L * L)

    # 10-90 % rise of this zeta at wn = 1, by bisection on the closed form
    def r(x, wn=1.0):
        wd = wn * math.sqrt(1 - zeta**2)
        x = np.asarray(x, dtype=float)
        out = 1 - np.exp(-zeta * wn * x) * (
            np.cos(wd * x) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * x)
        )
        return np.where(x >= 0, out, 0.0)

    def cross(level):
        lo, hi = 0.0, math.pi / math.sqrt(1 - zeta**2)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if r(mid) < level else (lo, mid)
        return lo

    wn = (cross(0.9) - cross(0.1)) / rise_s
    T = t[-1] if duration is None else duration
    return r(t, wn) * (1 - sag * np.clip(t, 0, None) / T)


def test_hydraulic_force_round_trip_and_stats(tmp_path):
    # rise 20 ms, overshoot 5 %, sag 3 %, force noise 0.3 %, at 500 Hz and 1 kHz in one set.
    base = synthetic(corners=("FL", "RL"), n={"FL": 751, "RL": 1501}, dt={"FL": 2e-3, "RL": 1e-3})
    tests = StepTests(
        tuple(
            StepTest(b.excited, b.time_s, b.displacement_m, 1000.0 * hydraulic_force(b.time_s), "x")
            for b in base
        )
    )
    path = tmp_path / "rig.csv"
    write_step_tests(tests, path, pretrigger_s=0.1, offsets_mm=[3, 2, 1, 0], force_noise_N=3.0)
    got = read_step_tests(path)
    for g, w in zip(got, tests, strict=True):
        s = g.force_stats
        assert abs(s.rise_time_s - 0.02) <= g.dt_s  # within one sample
        assert s.overshoot_pct == pytest.approx(5.0, abs=0.5)
        assert s.drift_pct == pytest.approx(-3.0, abs=0.3)  # 5 standard errors of the slope
        assert s.noise_N == pytest.approx(3.0, rel=0.15)  # pre-trigger std of 50-100 samples
        assert not g.is_ideal_step
        # The force history itself: noise only (the pre-trigger mean is ~0 +- 0.4 N).
        assert np.max(np.abs(g.force_N - w.force_N)) < 6 * 3.0
    # "auto" leaves a step that is at time_s = 0 where it is.
    assert read_step_tests(path, trigger_s="auto").notes == ()
    # Noise-free, the force history reads back exactly.
    write_step_tests(tests, path, pretrigger_s=0.1)
    assert_same(read_step_tests(path), tests)


def test_non_uniform_sampling_names_the_gap(tmp_path):
    lines = step_lines("FL", n=20)
    del lines[12]  # a missing sample: the interval ending at row 14 is 2 dt
    with pytest.raises(
        InputError, match=r"steps\.csv: row 14, column time_s: sampling not uniform in test FL"
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_jittered_time_beyond_tolerance(tmp_path):
    lines = [f"FL,{k / 100 + (0.0002 if k == 7 else 0)!r},1,0,0,0,0" for k in range(20)]
    with pytest.raises(InputError, match=r"steps\.csv: row 9, column time_s: sampling not uniform"):
        read_step_tests(half_file(tmp_path, lines))


def test_no_sample_at_time_zero(tmp_path):
    lines = [f"FL,{(k + 0.5) / 100!r},1,0,0,0,0" for k in range(-3, 20)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL: no sample at time_s = 0"):
        read_step_tests(half_file(tmp_path, lines))


def test_record_starting_after_zero(tmp_path):
    lines = [f"FL,{k / 100!r},1,0,0,0,0" for k in range(1, 20)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL: no sample at time_s = 0"):
        read_step_tests(half_file(tmp_path, lines))


def test_only_pretrigger_samples(tmp_path):
    lines = [f"FL,{k / 100!r},0,0,0,0,0" for k in range(-20, -5)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL: no samples at time_s >= 0"):
        read_step_tests(half_file(tmp_path, lines))


# --------------------------------------------------------------------------- atomic writes


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def boom(fd):
        raise OSError("disk full")

    monkeypatch.setattr(io_csv.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        write_step_tests(synthetic(), tmp_path / "out.csv")
    assert os.listdir(tmp_path) == []


def test_failed_rename_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "out.csv"
    path.write_text("old")

    def boom(src, dst):
        raise OSError("rename failed")

    monkeypatch.setattr(io_csv.os, "replace", boom)
    with pytest.raises(OSError, match="rename failed"):
        write_step_tests(synthetic(), path)
    assert os.listdir(tmp_path) == ["out.csv"]
    assert path.read_text() == "old"


def test_failed_dir_write_leaves_nothing(tmp_path, monkeypatch):
    real_replace = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError("rename failed")
        real_replace(src, dst)

    monkeypatch.setattr(io_csv.os, "replace", flaky)
    out = tmp_path / "d"
    with pytest.raises(OSError, match="rename failed"):
        write_step_tests_dir(synthetic(), out)
    assert not out.exists()

    out.mkdir()
    (out / "step_FL.csv").write_text("old FL")
    calls.clear()
    with pytest.raises(OSError, match="rename failed"):
        write_step_tests_dir(synthetic(), out)
    # the new FR file is removed, the replaced FL one restored, no temporaries left
    assert sorted(os.listdir(out)) == ["step_FL.csv"]
    assert (out / "step_FL.csv").read_text() == "old FL"


def test_failed_dir_temp_write_leaves_nothing(tmp_path, monkeypatch):
    real_fsync = os.fsync
    calls = []

    def flaky(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError("disk full")
        real_fsync(fd)

    monkeypatch.setattr(io_csv.os, "fsync", flaky)
    out = tmp_path / "d"
    out.mkdir()
    with pytest.raises(OSError, match="disk full"):
        write_step_tests_dir(synthetic(), out)
    assert os.listdir(out) == []


def test_writer_rejects_bad_options(tmp_path):
    with pytest.raises(ValueError, match="offsets_mm"):
        write_step_tests(synthetic(), tmp_path / "x.csv", offsets_mm=[1, 2])
    with pytest.raises(ValueError, match="noise_mm"):
        write_step_tests(synthetic(), tmp_path / "x.csv", noise_mm=-1)
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- real exports


def flat_rows(n=12, dt=0.01, force=100.0, start=0, corner="FL"):
    """(excited, time, force, 4 x mm) tuples of a flat test, for formatting by hand."""
    return [
        (corner, k * dt, force if k >= 0 else 0.0, 0.1 * max(k, 0), 0.0, 0.0, 0.0)
        for k in range(start, start + n)
    ]


def export(tmp_path, delimiter=",", decimal=".", sep_line=False, units=None, name="steps.csv"):
    rows = flat_rows() + flat_rows(corner="RL")
    lines = [delimiter.join(HEADER.split(","))]
    if units is not None:
        lines.append(delimiter.join(units))
    for r in rows:
        cells = [r[0]] + [repr(float(x)).replace(".", decimal) for x in r[1:]]
        lines.append(delimiter.join(cells))
    if sep_line:
        lines.insert(0, f"sep={delimiter}")
    path = tmp_path / name
    path.write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")
    return path


def kinds(tests):
    return [n.kind for n in tests.notes]


@pytest.mark.parametrize(
    ("delimiter", "decimal", "sep_line", "want"),
    [
        (";", ".", False, [CsvNote.DELIMITER]),
        (";", ",", False, [CsvNote.DELIMITER, CsvNote.DECIMAL_COMMA]),
        ("\t", ",", False, [CsvNote.DELIMITER, CsvNote.DECIMAL_COMMA]),
        (";", ",", True, [CsvNote.DELIMITER, CsvNote.DECIMAL_COMMA]),
        (",", ".", True, [CsvNote.DELIMITER]),
    ],
)
def test_delimiters_and_decimal_commas(tmp_path, delimiter, decimal, sep_line, want):
    path = export(tmp_path, delimiter, decimal, sep_line)
    got = read_step_tests(path)
    assert kinds(got) == want
    np.testing.assert_allclose(got["FL"].displacement_m[0], 1e-4 * np.arange(12), atol=1e-15)
    assert got["FL"].step_force_N == 100.0
    name = {",": "comma", ";": "semicolon", "\t": "tab"}[delimiter]
    assert f"read as {name}-separated" in str(got.notes[0])
    if sep_line:
        assert f"(from its 'sep={delimiter}' line)" in str(got.notes[0])


def test_thousands_separator_is_refused(tmp_path):
    path = export(tmp_path, ";", ",")
    text = path.read_text().replace(";100,0;", ";1.000,0;", 1)
    path.write_text(text)
    with pytest.raises(
        InputError,
        match=r"steps\.csv: row \d+, column force_N: '1\.000,0' has both ',' and '\.': "
        "thousands separators are not read",
    ):
        read_step_tests(path)


def test_decimal_comma_in_a_comma_separated_file_says_so(tmp_path):
    path = export(tmp_path, ",", ",")  # 1,5 splits into two cells
    with pytest.raises(
        InputError, match=r"steps\.csv: row 2: 13 cells, the header has 7 \(a decimal comma\?"
    ):
        read_step_tests(path)


def test_unknown_delimiter_names_the_delimiters(tmp_path):
    path = export(tmp_path, "|")
    with pytest.raises(
        InputError,
        match=r"steps\.csv: row 1: missing column\(s\) excited, .*; the header row is a single "
        r"cell 'excited\|time_s.*: columns must be separated by commas, semicolons or tabs",
    ):
        read_step_tests(path)


def test_column_names_are_case_sensitive_and_say_so(tmp_path):
    path = csv_file(tmp_path, ["FL,0,1,0,0,0,0"], header=HEADER.replace("time_s", "Time_S"))
    with pytest.raises(
        InputError, match=r"missing column\(s\) time_s .*found 'Time_S' for time_s: column names"
    ):
        read_step_tests(path)


def test_header_that_is_data(tmp_path):
    path = tmp_path / "steps.csv"
    path.write_text("\n".join(r.replace("FL,", "1,", 1) for r in step_lines("FL")) + "\n")
    with pytest.raises(InputError, match=r"row 1: missing column.*the first row looks like data"):
        read_step_tests(path)


@pytest.mark.parametrize(
    "units", [["-", "s", "N", "mm", "mm", "mm", "mm"], ["", "[s]", "[N]", "[mm]", "", "-", "MM"]]
)
def test_units_row_is_skipped_with_a_note(tmp_path, units):
    path = export(tmp_path, ";", ",", units=units)
    got = read_step_tests(path)
    assert kinds(got) == [CsvNote.UNITS_ROW, CsvNote.DELIMITER, CsvNote.DECIMAL_COMMA]
    assert got.notes[0].row == 2 and "skipped the units row" in str(got.notes[0])
    assert got["FL"].time_s.size == 12


@pytest.mark.parametrize(
    ("column", "unit", "want"),
    [("FL_mm", "m", "millimetres"), ("time_s", "ms", "seconds"), ("force_N", "kN", "newtons")],
)
def test_units_row_contradicting_a_column_is_an_error(tmp_path, column, unit, want):
    units = ["-", "s", "N", "mm", "mm", "mm", "mm"]
    units[HEADER.split(",").index(column)] = unit
    path = export(tmp_path, units=units)
    with pytest.raises(
        InputError,
        match=rf"steps\.csv: row 2, column {column}: the units row gives '{unit}', but {column} "
        rf"is in {want}",
    ):
        read_step_tests(path)


def test_unit_row_is_only_the_first_data_row(tmp_path):
    lines = step_lines("FL")
    lines[3] = "-,s,N,mm,mm,mm,mm"
    with pytest.raises(InputError, match=r"row 5, column excited: unknown corner '-'"):
        read_step_tests(half_file(tmp_path, lines))


# --------------------------------------------------------------------------- encodings


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_utf16_is_decoded_with_a_note(tmp_path, encoding):
    path = export(tmp_path, "\t", ",")
    path.write_bytes(path.read_text().encode(encoding))  # "utf-16" writes a BOM
    got = read_step_tests(path)
    assert kinds(got)[0] is CsvNote.ENCODING
    assert got["FL"].step_force_N == 100.0


def test_binary_file_is_refused(tmp_path):
    path = tmp_path / "steps.csv"
    path.write_bytes(b"PK\x03\x04\x14\x00\x06\x00" + bytes(range(256)))
    with pytest.raises(InputError, match=r"steps\.csv: a binary file, not CSV text"):
        read_step_tests(path)


# --------------------------------------------------------------------------- step instant


def late_step_lines(corner="FL", t_step=0.2, dt=0.002, n=300, pre=0):
    """A record starting at its own zero (or earlier), the step at ``t_step``."""
    out = []
    for k in range(-pre, n):
        t = k * dt
        on = t >= t_step - 1e-12
        y = 0.5 * (1 - math.exp(-(t - t_step) / 0.02)) if on else 0.0
        out.append(f"{corner},{t:.6f},{100.0 if on else 0.0},{10 + y!r},5,5,5")
    return out


def test_late_step_without_trigger_says_what_to_do(tmp_path):
    path = csv_file(tmp_path, late_step_lines() + late_step_lines("RL"))
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force starts rising only at time_s = "
        r"0\.19\d* s .*: the step is not at the step instant: use trigger 'auto' "
        r"\(gqcar fit --trigger auto\)",
    ):
        read_step_tests(path)


@pytest.mark.parametrize("trigger", ["auto", 0.2, 0.2005])
def test_trigger_shifts_time_to_the_step(tmp_path, trigger):
    path = csv_file(tmp_path, late_step_lines() + late_step_lines("RL", t_step=0.3))
    if trigger != "auto":
        path = csv_file(tmp_path, late_step_lines() + late_step_lines("RL", t_step=0.2))
    got = read_step_tests(path, trigger_s=trigger)
    fl = got["FL"]
    assert fl.time_s[0] == 0.0 and fl.time_s.size == 300 - 100
    assert fl.is_ideal_step and fl.step_force_N == 100.0
    # 100 samples of 10 mm before the step are the offset: the response starts at 0.
    np.testing.assert_allclose(
        fl.displacement_m[0], 5e-4 * (1 - np.exp(-fl.time_s / 0.02)), rtol=0, atol=1e-9
    )
    assert kinds(got) == [CsvNote.TRIGGER_SHIFT, CsvNote.TRIGGER_SHIFT]
    assert "test FL: step at time_s = 0.2 s (row 102); time shifted so that it is 0" in str(
        got.notes[0]
    )


def test_auto_trigger_does_nothing_to_a_step_at_zero(tmp_path):
    tests = synthetic()
    path = tmp_path / "out.csv"
    write_step_tests(tests, path, pretrigger_s=0.02, offsets_mm=[1, 2, 3, 4])
    got = read_step_tests(path, trigger_s="auto")
    assert got.notes == ()
    assert_same(got, tests)


def test_auto_trigger_on_a_real_rise(tmp_path):
    # A hydraulic force whose record starts 0.1 s before the trigger, clock at 0 there.
    t = 1e-3 * np.arange(1600)
    f = 1000.0 * hydraulic_force(t - 0.1, duration=1.5) + np.random.default_rng(2).normal(
        0, 3, 1600
    )
    lines = [f"FL,{t[k]:.4f},{float(f[k])!r},0,0,0,0" for k in range(1600)]
    got = read_step_tests(half_file(tmp_path, lines), trigger_s="auto")
    s = got["FL"].force_stats
    assert abs(got.notes[0].row - 102) <= 3  # the last sample at the baseline, near 0.1 s
    assert s.delay_s < 0.01 and abs(s.rise_time_s - 0.02) <= 1e-3


def test_step_before_time_zero_is_an_error(tmp_path):
    lines = late_step_lines(t_step=-0.05, pre=100, n=200)
    with pytest.raises(
        InputError,
        match=r"steps\.csv: test FL, column force_N: the force already changes before the step "
        r"instant, from 0 N at row \d+ to 100 N at row \d+",
    ):
        read_step_tests(half_file(tmp_path, lines))
    got = read_step_tests(half_file(tmp_path, lines), trigger_s="auto")
    assert got["FL"].time_s.size == 200 + 25


def test_trigger_outside_the_record(tmp_path):
    with pytest.raises(InputError, match=r"test FL: trigger 5 s is outside the record"):
        read_step_tests(half_file(tmp_path, step_lines("FL")), trigger_s=5.0)


@pytest.mark.parametrize("bad", [math.nan, "soon", [1]])
def test_bad_trigger_value(tmp_path, bad):
    with pytest.raises(InputError, match="trigger: expected"):
        read_step_tests(half_file(tmp_path, step_lines("FL")), trigger_s=bad)


def test_parse_trigger():
    assert parse_trigger("auto") == "auto" and parse_trigger(" AUTO ") == "auto"
    assert parse_trigger("0.25") == 0.25 and parse_trigger("-1e-3") == -1e-3
    for bad in ("", "nan", "inf", "x"):
        with pytest.raises(InputError, match=r"--trigger: expected 'auto' or the step's time"):
            parse_trigger(bad)


# --------------------------------------------------------------------------- time resolution


@pytest.mark.parametrize(
    ("dt", "fmt", "need"), [(0.002, ".2f", 6), (1 / 3000, ".4f", 7), (0.001, ".2f", 6)]
)
def test_times_printed_with_too_few_digits(tmp_path, dt, fmt, need):
    lines = [f"FL,{k * dt:{fmt}},{100 * (k >= 0)},{k},0,0,0" for k in range(-3, 60)]
    with pytest.raises(
        InputError,
        match=rf"steps\.csv: test FL, column time_s: time_s printed with too few digits: the "
        rf"times are given to 0\.0\d* s, .* write time_s with at least {need} decimals",
    ):
        read_step_tests(half_file(tmp_path, lines))


# --------------------------------------------------------------------------- directories


def test_stray_file_in_a_directory_is_skipped_with_a_note(tmp_path):
    d = tmp_path / "rig"
    write_step_tests_dir(synthetic(), d)
    (d / "notes.csv").write_text("date,comment\n2026-12-01,new dampers\n")
    (d / "empty.CSV").write_text("")
    (d / ".~lock.step_FL.csv#").write_text("x")
    (d / ".hidden.csv").write_text("junk")
    (d / "readme.txt").write_text("not a csv")
    got = read_step_tests(d)
    assert_same(got, synthetic())
    assert kinds(got) == [CsvNote.SKIPPED_FILE, CsvNote.SKIPPED_FILE]
    assert str(got.notes[0]) == f"{d / 'empty.CSV'}: skipped: empty file"
    assert str(got.notes[1]).startswith(f"{d / 'notes.csv'}: skipped: not a step-test file")
    # named explicitly, the same file is an error
    with pytest.raises(InputError, match=r"notes\.csv: row 1: missing column\(s\)"):
        read_step_tests([*sorted(d.glob("step_*.csv")), d / "notes.csv"])


def test_broken_step_file_in_a_directory_is_an_error(tmp_path):
    d = tmp_path / "rig"
    write_step_tests_dir(synthetic(), d)
    p = d / "step_FR.csv"
    p.write_text(p.read_text().replace("RR_mm", "RR_m", 1))
    with pytest.raises(InputError, match=r"step_FR\.csv: row 1: missing column\(s\) RR_mm"):
        read_step_tests(d)


def test_directory_of_stray_files_only(tmp_path):
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="no step-test file found"):
        read_step_tests(tmp_path)


# --------------------------------------------------------------------------- atomic writer


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.json", "{}\n")
        write_step_tests(synthetic(), tmp_path / "b.csv")
        paths = write_step_tests_dir(synthetic(), tmp_path / "d")
        os.umask(0o027)
        atomic_write_bytes(tmp_path / "c.bin", b"\x00")
    finally:
        os.umask(old)
    for p in [tmp_path / "a.json", tmp_path / "b.csv", *paths]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
    assert stat.S_IMODE((tmp_path / "c.bin").stat().st_mode) == 0o640


def test_replacing_a_file_keeps_its_mode(tmp_path):
    p = tmp_path / "MODEL.json"
    p.write_text("old")
    p.chmod(0o664)
    atomic_write_text(p, "new")
    assert p.read_text() == "new" and stat.S_IMODE(p.stat().st_mode) == 0o664


def test_atomic_write_bad_targets(tmp_path):
    (tmp_path / "out").mkdir()
    with pytest.raises(InputError, match=r"out: is a directory; give the name of the file"):
        atomic_write_text(tmp_path / "out", "x")
    with pytest.raises(InputError, match=r"x\.csv: directory .*nope does not exist"):
        write_step_tests(synthetic(), tmp_path / "nope" / "x.csv")
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_atomic_write_files_text_and_bytes(tmp_path):
    paths = atomic_write_files([(tmp_path / "a.txt", "é\n"), (tmp_path / "b.bin", b"\x01")])
    assert paths == [tmp_path / "a.txt", tmp_path / "b.bin"]
    assert (tmp_path / "a.txt").read_bytes() == "é\n".encode()
    assert (tmp_path / "b.bin").read_bytes() == b"\x01"
    with pytest.raises(ValueError, match="the same target is given twice"):
        atomic_write_files([(tmp_path / "a.txt", "1"), (tmp_path / "a.txt", "2")])


def test_unwritable_directory(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root can write anywhere")
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        with pytest.raises(InputError, match=r"cannot write in .*ro \(permission denied\)"):
            atomic_write_text(d / "x.json", "{}")
    finally:
        d.chmod(0o755)


def test_a_rig_export_with_everything_at_once(tmp_path):
    # Excel "sep=;" line, units row, decimal commas, an extra column, UTF-16, and a
    # record that starts 0.1 s before the trigger at its own zero.
    header = "sep=;\nexcited;time_s;force_N;FL_mm;FR_mm;RL_mm;RR_mm;temp_C\n-;s;N;mm;mm;mm;mm;C\n"
    rows = []
    for c in ("FL", "RL"):
        for k in range(300):
            t = k * 0.002
            on = t >= 0.1 - 1e-12
            y = 2.0 * (1 - math.exp(-(t - 0.1) / 0.03)) if on else 0.0
            cells = [c, f"{t:.6f}", f"{500.0 if on else 0.0:.3f}", f"{7 + y:.6f}", "1", "2", "3"]
            rows.append(";".join(x.replace(".", ",") for x in cells) + ";21,5")
    path = tmp_path / "rig.csv"
    path.write_bytes((header + "\n".join(rows) + "\n").encode("utf-16"))
    with pytest.raises(InputError, match=r"rig\.csv: test FL, column force_N: the force starts"):
        read_step_tests(path)
    got = read_step_tests(path, trigger_s="auto")
    assert kinds(got) == [
        CsvNote.ENCODING,
        CsvNote.EXTRA_COLUMNS,
        CsvNote.UNITS_ROW,
        CsvNote.DELIMITER,
        CsvNote.DECIMAL_COMMA,
        CsvNote.TRIGGER_SHIFT,
        CsvNote.TRIGGER_SHIFT,
    ]
    fl = got["FL"]
    assert fl.time_s.size == 250 and fl.is_ideal_step and fl.step_force_N == 500.0
    want = 2e-3 * (1 - np.exp(-fl.time_s / 0.03))
    np.testing.assert_allclose(fl.displacement_m[0], want, rtol=0, atol=1e-9)  # 6 decimals in mm
