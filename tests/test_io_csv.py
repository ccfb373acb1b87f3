"""Step-test CSV reading and writing (CONTRACT section 1)."""

from __future__ import annotations

import os

import numpy as np
import pytest

import gqcar.io.steptest_csv as io_csv
from gqcar.corners import CORNERS
from gqcar.errors import InputError, InputWarning
from gqcar.io.steptest_csv import read_step_tests, write_step_tests, write_step_tests_dir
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
        assert g.force_N == pytest.approx(w.force_N, rel=rtol)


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
    got = read_step_tests(a)  # 1 % force noise is within the 5 % tolerance
    for g, w in zip(got, tests, strict=True):
        assert g.force_N == pytest.approx(w.force_N, rel=0.01)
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
    assert fl.force_N == pytest.approx(50.0)
    assert rl.force_N == pytest.approx(-80.0)
    want_fl = np.array([k, 2 * k, 0 * k, -k]) * 1e-3
    want_rl = np.array([k, 0 * k, 0 * k, 0.5 * k]) * 1e-3
    np.testing.assert_allclose(fl.displacement_m, want_fl, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rl.displacement_m, want_rl, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rl.receptance_m_per_N, want_rl / -80.0, atol=1e-18)


def test_columns_in_any_order_extra_columns_warned_crlf_bom(tmp_path):
    header = "RR_mm,note,time_s,FL_mm,excited,RL_mm,force_N,FR_mm,temp_C"
    lines = []
    for c in ("RL", "FL"):
        for k in range(-2, 10):
            f = 0 if k < 0 else 10
            lines.append(f"{4 + max(k, 0)},hi,{k * 0.001},{1},{c},{3},{f},{2},21.5")
    path = csv_file(tmp_path, lines, header=header, newline="\r\n", bom=True)
    with pytest.warns(InputWarning, match=r"steps\.csv: ignoring extra column.*'note'.*'temp_C'"):
        got = read_step_tests(path)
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
    with pytest.raises(InputError, match=r"steps\.csv: not UTF-8"):
        read_step_tests(path)


def test_too_few_samples_after_step(tmp_path):
    lines = step_lines("FL", n=14, start=-5)  # 9 samples at t >= 0
    with pytest.raises(InputError, match=r"steps\.csv: test FL: only 9 sample\(s\) at time_s >= 0"):
        read_step_tests(half_file(tmp_path, lines))


def test_single_sample(tmp_path):
    with pytest.raises(InputError, match=r"steps\.csv: test FL: only 1 sample \(row 2\)"):
        read_step_tests(half_file(tmp_path, step_lines("FL", n=1)))


def test_zero_force(tmp_path):
    with pytest.raises(InputError, match=r"steps\.csv: test FL, column force_N: .* force is zero"):
        read_step_tests(half_file(tmp_path, step_lines("FL", force=0.0)))


def test_zero_mean_noisy_force(tmp_path):
    rng = np.random.default_rng(0)
    lines = [f"FL,{k / 100},{rng.normal(0, 1)!r},0,0,0,0" for k in range(50)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL, column force_N: .* force is zero"):
        read_step_tests(half_file(tmp_path, lines))


def test_force_not_constant(tmp_path):
    lines = [f"FL,{k / 100},{10 + k},0,0,0,0" for k in range(20)]  # a ramp
    with pytest.raises(
        InputError, match=r"steps\.csv: test FL, column force_N: force not constant after the step"
    ):
        read_step_tests(half_file(tmp_path, lines))


def test_force_dropping_out(tmp_path):
    lines = [f"FL,{k / 100},{0 if k >= 90 else 100},0,0,0,0" for k in range(100)]
    with pytest.raises(InputError, match=r"steps\.csv: test FL, column force_N: force not const"):
        read_step_tests(half_file(tmp_path, lines))


def test_force_noise_within_tolerance(tmp_path):
    rng = np.random.default_rng(1)
    f = 100 + rng.normal(0, 3.0, 2000)  # 3 % rms noise, peaks near 12 %
    lines = [f"FL,{k / 1000},{float(f[k])!r},0,0,0,0" for k in range(2000)]
    got = read_step_tests(half_file(tmp_path, lines))
    assert got["FL"].force_N == pytest.approx(np.mean(f))


def test_pretrigger_force_warns(tmp_path):
    lines = [f"FL,{k / 100},{100},0,0,0,0" for k in range(-5, 20)]
    with pytest.warns(InputWarning, match=r"steps\.csv: test FL: force_N before the step"):
        read_step_tests(half_file(tmp_path, lines))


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
