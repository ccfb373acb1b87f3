"""Step-test CSV files (CONTRACT section 1): read and write.

Format: comma-separated, one header row, columns in any order::

    excited,time_s,force_N,FL_mm,FR_mm,RL_mm,RR_mm
    FL,-0.002,0,1.20,0.80,0.35,0.41
    ...

One test is all rows with the same ``excited``; a file may hold several tests
and several files may be given.  The reader returns :class:`StepTests` in SI
units with the static offset removed; the writer produces the same format
(optionally with pre-trigger rows, offsets and noise, to make realistic test
files from a model).

Rules and tolerances of :func:`read_step_tests` (each violation is an
:class:`~gqcar.errors.InputError` naming the file and the row/column/test):

* Encoding UTF-8, with or without a BOM; ``\\n`` or ``\\r\\n`` line endings.
  Blank lines are skipped.  Row numbers in messages are the file's line
  numbers, the header being row 1.
* Required columns ``excited, time_s, force_N, FL_mm, FR_mm, RL_mm, RR_mm``;
  any other column is ignored with an :class:`~gqcar.errors.InputWarning`.
  Every cell of a required numeric column must be a finite number.
* Rows of one test need not be contiguous, but must appear in increasing
  ``time_s`` (no sorting is done: an out-of-order or repeated time is an
  error; a test whose time restarts at or before its first sample within one
  file is reported as "given twice").
* Uniform sampling, ``_GRID_RTOL = 1e-3``: a straight line ``t_k = a + k dt``
  is fitted (least squares) to all samples of the test and every sample must
  lie within ``1e-3 * dt`` of it.  This accepts times printed with a few
  significant digits (6 decimals at 1 kHz is an error of at most ``5e-4 dt``)
  while a missing, duplicated or shifted sample (an error of ``dt`` or more)
  is caught.  The returned ``time_s`` is the exact grid ``k * dt``.
* The step instant must be a sample: the sample nearest to ``time_s = 0``
  must be within ``1e-3 * dt`` of 0 (it is then taken as exactly 0).  A grid
  that straddles 0 is an error rather than a silent shift of up to ``dt/2``,
  which would bias the fitted responses.
* Samples before the zero sample (``time_s < 0``) are pre-trigger: their
  per-channel mean is the static offset.  Without pre-trigger samples the
  ``time_s = 0`` sample is the offset.  At least ``MIN_STEP_SAMPLES = 10``
  samples at ``time_s >= 0`` are required.
* The step magnitude is the mean of ``force_N`` over ``time_s >= 0``; the
  sign is kept (a downward step is allowed).  It is an error when it is zero
  or indistinguishable from zero (standard deviation >= |mean|), or when the
  force is not constant: standard deviation over ``time_s >= 0`` larger than
  ``FORCE_RTOL = 5 %`` of |mean|.  The standard deviation, not the maximum
  deviation, is used so that measurement noise on the force channel (a few
  percent rms; its maximum over thousands of samples is 3-4 times larger)
  passes, while a ramp (58 %), a force that drops out for the last 10 % of
  the record (30 %) or a missing step are caught.
  A pre-trigger force whose mean exceeds 5 % of the step gives a warning.
* The set of tests is all four corners or only ``FL`` and ``RL``.

Millimetres become metres in exactly one place, :func:`_test_from_rows`.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gqcar.corners import CORNERS
from gqcar.errors import InputError, InputWarning
from gqcar.steptests import StepTest, StepTests

__all__ = [
    "COLUMNS",
    "FORCE_RTOL",
    "MIN_STEP_SAMPLES",
    "atomic_write_text",
    "read_step_tests",
    "write_step_tests",
    "write_step_tests_dir",
]

MM_CHANNELS: tuple[str, ...] = tuple(f"{c}_mm" for c in CORNERS)
COLUMNS: tuple[str, ...] = ("excited", "time_s", "force_N", *MM_CHANNELS)
"""Required columns, in the order the writer uses."""

M_PER_MM = 1e-3
MIN_STEP_SAMPLES = 10
"""Fewest samples at ``time_s >= 0`` a test may have."""
FORCE_RTOL = 0.05
"""Largest standard deviation of the force after the step, relative to its mean."""
PRETRIGGER_FORCE_RTOL = 0.05
_GRID_RTOL = 1e-3
_NUMERIC = ("time_s", "force_N", *MM_CHANNELS)
_VALID_SETS = (CORNERS, ("FL", "RL"))

PathLike = str | os.PathLike


# --------------------------------------------------------------------------- reading


@dataclass
class _Rows:
    """The raw rows of one test in one file, in file order."""

    file: str
    line: list[int] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)  # time, force, 4 x mm


def _as_path_list(paths: PathLike | Iterable[PathLike]) -> list[Path]:
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(p.glob("*.csv"))
            if not found:
                raise InputError(f"{p}: directory holds no *.csv files")
            out.extend(found)
        else:
            out.append(p)
    if not out:
        raise InputError("no step-test CSV file given")
    return out


def _read_text(path: Path) -> str:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a CSV file") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None


def _parse_file(path: Path) -> dict[str, _Rows]:
    """Rows of each test in one file, checked cell by cell."""
    name = str(path)
    text = _read_text(path)
    reader = csv.reader(text.splitlines(keepends=True))
    header: list[str] | None = None
    tests: dict[str, _Rows] = {}
    try:
        for cells in reader:
            if not cells or all(not c.strip() for c in cells):
                continue
            line = reader.line_num
            if header is None:
                header = [c.strip() for c in cells]
                index = _column_index(name, header)
                continue
            if len(cells) != len(header):
                raise InputError(
                    f"{name}: row {line}: {len(cells)} cells, the header has {len(header)}"
                )
            corner = cells[index["excited"]].strip()
            if corner not in CORNERS:
                raise InputError(
                    f"{name}: row {line}, column excited: unknown corner {corner!r} "
                    f"(expected one of {', '.join(CORNERS)})"
                )
            values = [_number(name, line, col, cells[index[col]]) for col in _NUMERIC]
            rows = tests.setdefault(corner, _Rows(name))
            rows.line.append(line)
            rows.values.append(values)
    except csv.Error as e:
        raise InputError(f"{name}: row {reader.line_num}: malformed CSV: {e}") from None
    if header is None:
        raise InputError(f"{name}: empty file (no header row)")
    if not tests:
        raise InputError(f"{name}: no data rows after the header")
    return tests


def _column_index(name: str, header: list[str]) -> dict[str, int]:
    for col in COLUMNS:
        if header.count(col) > 1:
            raise InputError(f"{name}: row 1: column {col} appears {header.count(col)} times")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"{name}: row 1: missing column(s) {', '.join(missing)} "
            f"(required: {', '.join(COLUMNS)})"
        )
    extra = [c for c in header if c not in COLUMNS]
    if extra:
        warnings.warn(
            f"{name}: ignoring extra column(s) {', '.join(repr(c) for c in extra)}",
            InputWarning,
            stacklevel=4,
        )
    return {c: header.index(c) for c in COLUMNS}


def _number(name: str, line: int, col: str, cell: str) -> float:
    text = cell.strip()
    if not text:
        raise InputError(f"{name}: row {line}, column {col}: empty cell")
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"{name}: row {line}, column {col}: not a number: {text!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name}: row {line}, column {col}: not a finite number: {text!r}")
    return x


def _test_from_rows(corner: str, rows: _Rows) -> StepTest:
    """Check one test's rows and build the :class:`StepTest` (offset removed, SI units)."""
    name, lines = rows.file, rows.line
    where = f"{name}: test {corner}"
    data = np.asarray(rows.values, dtype=float)
    t, force, y_mm = data[:, 0], data[:, 1], data[:, 2:].T
    n = t.size

    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        j = back[0] + 1
        if t[j] <= t[0]:
            raise InputError(
                f"{name}: row {lines[j]}: test {corner} given twice in this file "
                f"(time_s restarts at {t[j]:g} after {t[j - 1]:g} at row {lines[j - 1]})"
            )
        raise InputError(
            f"{name}: row {lines[j]}, column time_s: time not strictly increasing in test "
            f"{corner} ({t[j]:g} after {t[j - 1]:g} at row {lines[j - 1]})"
        )
    if n < 2:
        raise InputError(
            f"{where}: only 1 sample (row {lines[0]}); at least {MIN_STEP_SAMPLES} "
            "are needed at time_s >= 0"
        )

    # Uniform grid: least-squares line through (k, t_k); see the module docstring.
    k = np.arange(n, dtype=float)
    kc = k - k.mean()
    dt = float(kc @ (t - t.mean()) / (kc @ kc))
    a = float(t.mean() - dt * k.mean())
    tol = _GRID_RTOL * dt
    if np.max(np.abs(t - (a + dt * k))) > tol:
        steps = np.diff(t)
        typical = float(np.median(steps))
        j = int(np.argmax(np.abs(steps - typical))) + 1
        raise InputError(
            f"{name}: row {lines[j]}, column time_s: sampling not uniform in test {corner}: "
            f"step {steps[j - 1]:.6g} s from row {lines[j - 1]}, the typical step is "
            f"{typical:.6g} s (tolerance {_GRID_RTOL:g} of a step)"
        )

    k0 = int(np.argmin(np.abs(t)))
    if abs(t[k0]) > tol:
        if t[-1] < 0:
            raise InputError(f"{where}: no samples at time_s >= 0 (last is {t[-1]:g})")
        raise InputError(
            f"{where}: no sample at time_s = 0 (nearest is {t[k0]:g} at row {lines[k0]}, "
            f"step {dt:.6g} s); the step instant must be a sample"
        )
    n_step = n - k0
    if n_step < MIN_STEP_SAMPLES:
        raise InputError(
            f"{where}: only {n_step} sample(s) at time_s >= 0 (rows {lines[k0]}-{lines[-1]}); "
            f"at least {MIN_STEP_SAMPLES} are needed"
        )

    f_step = force[k0:]
    magnitude = float(np.mean(f_step))
    spread = float(np.std(f_step))
    if magnitude == 0.0 or spread >= abs(magnitude):
        raise InputError(
            f"{where}, column force_N: the step force is zero (mean {magnitude:.6g} N, "
            f"standard deviation {spread:.6g} N over time_s >= 0)"
        )
    if spread > FORCE_RTOL * abs(magnitude):
        raise InputError(
            f"{where}, column force_N: force not constant after the step: standard deviation "
            f"{spread:.6g} N is {100 * spread / abs(magnitude):.3g} % of the mean "
            f"{magnitude:.6g} N (tolerance {100 * FORCE_RTOL:g} %)"
        )
    if k0 > 0 and abs(np.mean(force[:k0])) > PRETRIGGER_FORCE_RTOL * abs(magnitude):
        warnings.warn(
            f"{where}: force_N before the step averages {np.mean(force[:k0]):.6g} N, "
            f"{100 * abs(np.mean(force[:k0]) / magnitude):.3g} % of the step {magnitude:.6g} N",
            InputWarning,
            stacklevel=4,
        )

    offset_mm = y_mm[:, :k0].mean(axis=1) if k0 > 0 else y_mm[:, 0]
    displacement_m = (y_mm[:, k0:] - offset_mm[:, None]) * M_PER_MM  # the one mm -> m
    return StepTest(
        excited=corner,
        time_s=dt * np.arange(n_step, dtype=float),
        displacement_m=displacement_m,
        force_N=magnitude,
        source=name,
    )


def read_step_tests(paths: PathLike | Sequence[PathLike]) -> StepTests:
    """Read step tests from one or more CSV files (CONTRACT section 1).

    Args:
        paths: a file, a directory (all its ``*.csv``, sorted), or a sequence of them.

    Returns:
        :class:`StepTests` with, per test, ``time_s`` (n,) from 0 on a uniform
        grid, ``displacement_m`` (4, n) in metres with the static offset
        removed, ``force_N`` the step magnitude and ``source`` the file.

    Raises:
        InputError: any violation of the rules in this module's docstring; the
            message names the file and the row, column or test.
    """
    files = _as_path_list(paths)
    found: dict[str, _Rows] = {}
    for path in files:
        for corner, rows in _parse_file(path).items():
            if corner in found:
                other = found[corner].file
                if other == rows.file:
                    raise InputError(f"{rows.file}: file given twice (test {corner} given twice)")
                raise InputError(f"{rows.file}: test {corner} given twice (also in {other})")
            found[corner] = rows
    present = tuple(c for c in CORNERS if c in found)
    if present not in _VALID_SETS:
        names = ", ".join(dict.fromkeys(r.file for r in found.values()))
        raise InputError(
            f"{names}: tests for {', '.join(present)} given; need all four "
            f"({', '.join(CORNERS)}) or only FL and RL"
        )
    return StepTests(tuple(_test_from_rows(c, found[c]) for c in present))


# --------------------------------------------------------------------------- writing


def atomic_write_text(path: PathLike, text: str) -> None:
    """Write ``text`` to ``path`` (UTF-8) via a temporary file and :func:`os.replace`.

    A failure at any point leaves ``path`` as it was (absent or the old
    content) and no temporary file behind.
    """
    path = Path(path)
    tmp = _write_temp(path, text)
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _write_temp(path: Path, text: str) -> Path:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        _unlink_quietly(Path(tmp))
        raise
    return Path(tmp)


def _backup(path: Path) -> Path | None:
    """A hard link to ``path`` to restore it from, or None where links are not supported."""
    bak = path.with_name(f".{path.name}.{os.getpid()}.bak")
    try:
        _unlink_quietly(bak)
        os.link(path, bak)
    except OSError:
        return None
    return bak


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _writer_options(
    pretrigger_s: float, offsets_mm, noise_mm: float, force_noise_N: float
) -> np.ndarray:
    if not (math.isfinite(pretrigger_s) and pretrigger_s >= 0):
        raise ValueError(f"pretrigger_s must be >= 0, got {pretrigger_s!r}")
    if not (math.isfinite(noise_mm) and noise_mm >= 0):
        raise ValueError(f"noise_mm must be >= 0, got {noise_mm!r}")
    if not (math.isfinite(force_noise_N) and force_noise_N >= 0):
        raise ValueError(f"force_noise_N must be >= 0, got {force_noise_N!r}")
    off = np.zeros(4) if offsets_mm is None else np.asarray(offsets_mm, dtype=float)
    if off.shape != (4,) or not np.all(np.isfinite(off)):
        raise ValueError(f"offsets_mm must be 4 finite values (FL, FR, RL, RR), got {offsets_mm!r}")
    return off


def _test_lines(
    test: StepTest,
    rng: np.random.Generator,
    pretrigger_s: float,
    offsets_mm: np.ndarray,
    noise_mm: float,
    force_noise_N: float,
) -> list[str]:
    """The data lines of one test (no header), noise drawn from ``rng``."""
    t_step = np.asarray(test.time_s, dtype=float)
    n = t_step.size
    dt = float(t_step[-1] - t_step[0]) / (n - 1)
    n_pre = int(round(pretrigger_s / dt))
    t = np.concatenate([-dt * np.arange(n_pre, 0, -1, dtype=float), t_step])
    y_mm = np.concatenate(
        [np.zeros((4, n_pre)), np.asarray(test.displacement_m, dtype=float) / M_PER_MM], axis=1
    )
    y_mm = y_mm + offsets_mm[:, None] + rng.normal(0.0, noise_mm, size=y_mm.shape)
    force = np.concatenate([np.zeros(n_pre), np.full(n, float(test.force_N))])
    force = force + rng.normal(0.0, force_noise_N, size=force.shape)
    # repr() is the shortest string that reads back to the same float: exact round trip.
    cols = [t.tolist(), force.tolist(), *(row.tolist() for row in y_mm)]
    prefix = f"{test.excited},"
    return [prefix + ",".join(map(repr, vals)) + "\n" for vals in zip(*cols, strict=True)]


_HEADER = ",".join(COLUMNS) + "\n"


def write_step_tests(
    tests: StepTests,
    path: PathLike,
    *,
    pretrigger_s: float = 0.0,
    offsets_mm=None,
    noise_mm: float = 0.0,
    force_noise_N: float = 0.0,
    seed: int = 0,
) -> None:
    """Write all tests to one CSV file in the format :func:`read_step_tests` reads.

    Args:
        tests: the step tests (displacement in m, offset-free).
        path: output file; written atomically (temporary file, then rename).
        pretrigger_s: duration of pre-trigger rows, at negative times on each
            test's own grid (``round(pretrigger_s / dt)`` rows), force 0.
        offsets_mm: (4,) static offset added to FL, FR, RL, RR (mm).
        noise_mm: standard deviation of Gaussian noise added to every mm cell.
        force_noise_N: standard deviation of Gaussian noise added to every
            force cell (pre-trigger rows included).
        seed: seed of :func:`numpy.random.default_rng`; same inputs, same file.

    Noise-free data reads back exactly (floats are written with ``repr``),
    provided the displacement at ``t = 0`` is 0 or pre-trigger rows are written
    (without them the ``t = 0`` sample is taken as the offset).
    """
    off = _writer_options(pretrigger_s, offsets_mm, noise_mm, force_noise_N)
    rng = np.random.default_rng(seed)
    lines = [_HEADER]
    for test in tests:
        lines += _test_lines(test, rng, pretrigger_s, off, noise_mm, force_noise_N)
    atomic_write_text(path, "".join(lines))


def write_step_tests_dir(
    tests: StepTests,
    directory: PathLike,
    *,
    pretrigger_s: float = 0.0,
    offsets_mm=None,
    noise_mm: float = 0.0,
    force_noise_N: float = 0.0,
    seed: int = 0,
) -> list[Path]:
    """Write one file per test, ``step_<corner>.csv``, in ``directory`` (created if needed).

    Same options as :func:`write_step_tests`, and the same noise: one
    generator runs over the tests in corner order, so the files hold exactly
    the rows :func:`write_step_tests` would write.  All files are first
    written as temporaries, then renamed; on a failure the files this call
    created are removed and the ones it replaced are restored (from hard-link
    backups; on a file system without hard links they cannot be restored).

    Returns:
        The paths written, in corner order.
    """
    off = _writer_options(pretrigger_s, offsets_mm, noise_mm, force_noise_N)
    directory = Path(directory)
    created_dir = not directory.exists()
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    targets: list[Path] = []
    temps: list[Path] = []
    renamed: list[Path] = []
    backups: dict[Path, Path] = {}
    try:
        for test in tests:
            target = directory / f"step_{test.excited}.csv"
            text = _HEADER + "".join(
                _test_lines(test, rng, pretrigger_s, off, noise_mm, force_noise_N)
            )
            temps.append(_write_temp(target, text))
            targets.append(target)
        for target in targets:
            if target.exists():
                backups[target] = _backup(target)
        for tmp, target in zip(temps, targets, strict=True):
            os.replace(tmp, target)
            renamed.append(target)
    except BaseException:
        for tmp in temps[len(renamed) :]:
            _unlink_quietly(tmp)
        for target in renamed:
            if backups.get(target) is not None:
                os.replace(backups.pop(target), target)
            else:
                _unlink_quietly(target)
        for bak in backups.values():
            if bak is not None:
                _unlink_quietly(bak)
        if created_dir:
            try:
                directory.rmdir()
            except OSError:
                pass
        raise
    for bak in backups.values():
        if bak is not None:
            _unlink_quietly(bak)
    return targets
