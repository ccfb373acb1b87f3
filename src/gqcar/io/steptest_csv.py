"""Step-test CSV files (``docs/formats.md``, step-test CSV): read and write.

Format: one header row, columns in any order::

    excited,time_s,force_N,FL_mm,FR_mm,RL_mm,RR_mm
    FL,-0.002,0.3,1.20,0.80,0.35,0.41
    ...

One test is all rows with the same ``excited``; a file may hold several tests
and several files (or a directory of them) may be given.  ``force_N`` is the
force as measured, sample by sample: it is the input of the fit.  The reader
returns :class:`~gqcar.steptests.StepTests` in SI units with the static
offsets removed and the notes it made (:class:`CsvNote`); the writer produces
the same format (optionally with pre-trigger rows, offsets and noise, to make
realistic test files from a model).

Rules of :func:`read_step_tests`.  Each violation is an
:class:`~gqcar.errors.InputError` naming the file and the row / column / test,
the problem and what to do; each accepted oddity is a note
(:class:`~gqcar.errors.InputNote` in ``StepTests.notes``, printed by the CLI):

* **Encoding**: UTF-8 with or without a BOM; UTF-16 with a BOM, or without one
  when every other byte is NUL (decoded, with a note).  Anything else is
  refused with the byte and row and a hint to save as UTF-8.  ``\\n`` or
  ``\\r\\n`` line endings; blank lines are skipped.  Row numbers in messages are
  the file's line numbers.
* **Delimiter**: comma, semicolon or tab, taken from an Excel ``sep=;`` first
  line where there is one, otherwise the one that splits the header into the
  most required column names (comma on a tie).  With a semicolon or tab a
  decimal comma is read (``1,25``; a number with both ``,`` and ``.`` is refused:
  thousands separators are not read).  A non-comma delimiter and decimal
  commas are noted.
* **Columns**: ``excited, time_s, force_N, FL_mm, FR_mm, RL_mm, RR_mm``
  required; other named columns are ignored with a note, unnamed (empty)
  ones silently (a trailing delimiter).  A units row directly under the
  header (``-,s,N,mm,mm,mm,mm``: a row whose ``time_s`` cell is not a number)
  is skipped with a note; its units must be ``s``, ``N`` and ``mm`` (or ``-`` /
  empty): any other unit is an error (the column names fix the units).
* **Directories**: a directory stands for its ``*.csv`` files (any case of the
  suffix, sorted, names starting with ``.`` left out).  A file from a directory
  whose header holds fewer than 4 of the 7 required columns (``notes.csv``), or
  that is empty, is skipped with a note; a file named explicitly is an error.
* **Cells**: every cell of a required numeric column must be a finite number
  of magnitude at most ``MAX_ABS = 1e9`` (seconds, newtons, millimetres).
* **Time**: rows of one test need not be contiguous, but must appear in
  increasing ``time_s`` (no sorting: an out-of-order or repeated time is an
  error; a test whose time restarts at or before its first sample within one
  file is reported as "given twice").  Uniform sampling, ``_GRID_RTOL = 1e-3``:
  a straight line ``t_k = a + k dt`` is fitted (least squares) to all samples
  of the test and every sample must lie within ``1e-3 dt`` of it.  Times that
  are exact multiples of ``q = 10^-d`` with ``q >= 1.2 dt`` (repeated times), or
  with at least 20 % of the steps off the median step, are rounded prints:
  "time_s printed with too few digits", naming the decimals needed, instead
  of a repeated time or a non-uniform grid.  Different tests may
  use different time steps and durations.  The returned ``time_s`` is the exact
  grid ``k dt``.
* **Step instant** (``trigger_s``): ``None`` (default): the step is at
  ``time_s = 0``, which must be a sample (within ``1e-3 dt``).  A number: the
  step is at that time of the file's clock, every test (the nearest sample;
  time is shifted so that it is 0).  ``"auto"``: a test whose step is at
  ``time_s = 0`` by the rules of ``None`` stays as it is; otherwise the step is
  found from the force: the last sample still at the level of the record's
  first samples before the force crosses half its final level, or the sample
  after it when that one already has 90 % of the step (an ideal step); time
  is shifted, the earlier samples become pre-trigger samples, with a note.  A force that
  already changes before the step instant (by more than 20 % of the step or 10
  noise standard deviations, 5-sample median) or starts rising late (10 %
  crossing later than one rise time plus 3 samples after the step instant) is
  an error that suggests ``trigger_s="auto"``.
* **Offsets**: samples before the step instant are pre-trigger: their
  per-channel mean is the static offset of the displacements and of the force.
  Without pre-trigger samples the step-instant sample is the displacement
  offset and the force offset is 0 (a force is about 0 before its step).  A
  force offset larger than 5 % of the step is noted.  At least
  ``MIN_STEP_SAMPLES = 10`` samples from the step instant on are required.
* **Force**: a genuine step force (rise time, overshoot, sag and noise are
  fine) by the rules of :func:`gqcar.steptests.analyse_force`, with the noise
  of the pre-trigger samples (at least 5) as the noise floor.  A force that is
  zero, never rises, changes sign, drops out, steps twice or does not settle
  is an error naming the row.
* The set of tests is all four corners or only ``FL`` and ``RL``.

Millimetres become metres in exactly one place, :func:`_test_from_rows`.
"""

from __future__ import annotations

import csv
import enum
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from gqcar.corners import CORNERS
from gqcar.errors import InputError, InputNote
from gqcar.io.atomic import atomic_write_files, atomic_write_text
from gqcar.steptests import (
    DROP_FRACTION,
    MIN_STEP_TO_NOISE,
    StepTest,
    StepTests,
    analyse_force,
    force_noise_N,
    median5,
)

__all__ = [
    "COLUMNS",
    "MIN_STEP_SAMPLES",
    "CsvNote",
    "Trigger",
    "atomic_write_text",
    "parse_trigger",
    "read_step_tests",
    "write_step_tests",
    "write_step_tests_dir",
]

MM_CHANNELS: tuple[str, ...] = tuple(f"{c}_mm" for c in CORNERS)
COLUMNS: tuple[str, ...] = ("excited", "time_s", "force_N", *MM_CHANNELS)
"""Required columns, in the order the writer uses."""

M_PER_MM = 1e-3
MIN_STEP_SAMPLES = 10
"""Fewest samples from the step instant on a test may have."""
PRETRIGGER_FORCE_RTOL = 0.05
"""A pre-trigger force offset above this fraction of the step is noted."""
MIN_NOISE_SAMPLES = 5
"""Fewest pre-trigger samples whose standard deviation is used as the force noise floor."""
LATE_RISE_FACTOR = 1.0
LATE_SAMPLES = 3
SKIP_BELOW_COLUMNS = 4
"""A file from a directory with fewer required columns than this is not a step test: skipped."""
MAX_ABS = 1e9
"""Largest magnitude of a numeric cell (s, N, mm): beyond it a value is a unit or export error."""
_GRID_RTOL = 1e-3
_NUMERIC = ("time_s", "force_N", *MM_CHANNELS)
_VALID_SETS = (CORNERS, ("FL", "RL"))
_DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab"}
_UNITS = {"time_s": "s", "force_N": "n", **dict.fromkeys(MM_CHANNELS, "mm")}
_SEP_LINE = re.compile(r'^\s*"?sep=(.)"?\s*$', re.IGNORECASE)

PathLike = str | os.PathLike
Trigger = float | None | Literal["auto"]


class CsvNote(enum.Enum):
    """Kinds of :class:`~gqcar.errors.InputNote` the step-test reader makes."""

    ENCODING = "decoded from another encoding"
    DELIMITER = "not comma-separated"
    DECIMAL_COMMA = "decimal commas"
    EXTRA_COLUMNS = "extra columns ignored"
    UNITS_ROW = "units row skipped"
    SKIPPED_FILE = "not a step-test file, skipped"
    TRIGGER_SHIFT = "time shifted to the step"
    FORCE_OFFSET = "force offset before the step"


def parse_trigger(text: str) -> Trigger:
    """The value of a ``--trigger`` option: ``"auto"`` or a time in seconds.

    Raises:
        InputError: anything else (one line naming the option).
    """
    word = text.strip()
    if word.lower() == "auto":
        return "auto"
    try:
        value = float(word)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InputError(f"--trigger: expected 'auto' or the step's time in seconds, got {text!r}")
    return value


# --------------------------------------------------------------------------- reading


@dataclass
class _Rows:
    """The raw rows of one test in one file, in file order."""

    file: str
    line: list[int] = field(default_factory=list)
    index: list[int] = field(default_factory=list)  # rows of the file's data
    values: np.ndarray | None = None  # (rows, 6): time, force, 4 x mm


def _expand(paths: PathLike | Iterable[PathLike]) -> list[tuple[Path, bool]]:
    """The files to read, each with whether it came from a directory."""
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    out: list[tuple[Path, bool]] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(
                q
                for q in p.iterdir()
                if q.suffix.lower() == ".csv" and not q.name.startswith(".") and q.is_file()
            )
            if not found:
                raise InputError(f"{p}: directory holds no *.csv files")
            out.extend((q, True) for q in found)
        else:
            out.append((p, False))
    if not out:
        raise InputError("no step-test CSV file given")
    return out


def _read_text(path: Path, notes: list[InputNote]) -> str:
    name = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a CSV file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None
    encoding = None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        encoding = "utf-16"
    elif b"\x00" in raw[:4096]:
        head = raw[: len(raw) & ~1][:4096]
        odd, even = head[1::2].count(0), head[0::2].count(0)
        if odd > 0.9 * (len(head) // 2) and even == 0:
            encoding = "utf-16-le"
        elif even > 0.9 * (len(head) // 2) and odd == 0:
            encoding = "utf-16-be"
        else:
            raise InputError(
                f"{name}: a binary file, not CSV text (NUL bytes): export the data as "
                "CSV (text), UTF-8"
            )
    if encoding is not None:
        try:
            text = raw.decode(encoding)
        except UnicodeDecodeError as e:
            raise InputError(
                f"{name}: looks like UTF-16 text but does not decode (byte {e.start}): "
                "save it as UTF-8 ('CSV UTF-8' in Excel)"
            ) from None
        notes.append(InputNote(CsvNote.ENCODING, name, "UTF-16 text, decoded (UTF-8 is usual)"))
        return text.removeprefix("\ufeff")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        row = raw[: e.start].count(b"\n") + 1
        raise InputError(
            f"{name}: row {row}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start}): "
            "save the file as UTF-8 ('CSV UTF-8' in Excel)"
        ) from None


def _split(line: str, delimiter: str) -> list[str]:
    try:
        return next(csv.reader([line], delimiter=delimiter), [])
    except csv.Error:  # e.g. a field beyond csv.field_size_limit(): not a header of ours
        return [line]


def _shown(cell: str, limit: int = 40) -> str:
    """A cell quoted for a message, cut so that an error stays one readable line."""
    text = cell.strip()
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def _choose_delimiter(lines: list[str]) -> tuple[str, int, bool]:
    """Delimiter, index of the header line, and whether a ``sep=`` line gave it."""
    first = next((i for i, s in enumerate(lines) if s.strip()), None)
    if first is None:
        return ",", 0, False
    m = _SEP_LINE.match(lines[first].rstrip("\r\n"))
    if m and m.group(1) in _DELIMITERS:
        return m.group(1), first + 1, True
    header = lines[first]
    score = {d: sum(c.strip() in COLUMNS for c in _split(header, d)) for d in _DELIMITERS}
    best = max(_DELIMITERS, key=lambda d: score[d])  # dict order: comma wins a tie
    return best, first, False


def _missing_hint(header: list[str], missing: list[str], delimiter: str) -> str:
    lower = {c.lower(): c for c in header}
    near = [f"{_shown(lower[m.lower()])} for {m}" for m in missing if m.lower() in lower]
    if near:
        return f"; found {', '.join(near)}: column names are case-sensitive"
    if len(header) == 1:
        return (
            f"; the header row is a single cell {header[0][:60]!r}: columns must be separated "
            "by commas, semicolons or tabs"
        )
    if all(_is_number(c) for c in header if c):
        return "; the first row looks like data: the first row must be the header"
    return f" (read as {_DELIMITERS[delimiter]}-separated)"


def _is_number(text: str) -> bool:
    try:
        float(text.replace(",", "."))
    except ValueError:
        return False
    return True


def _units_row(name: str, line: int, cells: list[str], index: dict[str, int]) -> None:
    """Check the units of a units row (raise on a unit that contradicts a column name)."""
    for col in _NUMERIC:
        token = cells[index[col]].strip().strip("[]()").strip()
        if token in ("", "-") or token.lower() == _UNITS[col]:
            continue
        want = {"s": "seconds (s)", "n": "newtons (N)", "mm": "millimetres (mm)"}[_UNITS[col]]
        raise InputError(
            f"{name}: row {line}, column {col}: the units row gives {_shown(token)}, "
            f"but {col} is in {want}: convert the column (the column names fix the units)"
        )


def _parse_file(path: Path, from_dir: bool, notes: list[InputNote]) -> dict[str, _Rows] | None:
    """Rows of each test in one file, checked cell by cell; None for a skipped file."""
    name = str(path)
    file_notes: list[InputNote] = []
    text = _read_text(path, file_notes)
    lines = text.splitlines(keepends=True)
    delimiter, start, from_sep = _choose_delimiter(lines)
    reader = csv.reader(lines[start:], delimiter=delimiter)
    header: list[str] | None = None
    index: dict[str, int] = {}
    tests: dict[str, _Rows] = {}
    raw_lines: list[int] = []
    raw_corners: list[str] = []
    raw_cells: list[list[str]] = []
    numeric: list[int] = []
    decimal_comma = False
    first_data = True
    try:
        for cells in reader:
            if not "".join(cells).strip():
                continue
            line = reader.line_num + start
            if header is None:
                header = [c.strip() for c in cells]
                present = [c for c in COLUMNS if c in header]
                if from_dir and len(present) < SKIP_BELOW_COLUMNS:
                    notes.append(
                        InputNote(
                            CsvNote.SKIPPED_FILE,
                            name,
                            "skipped: not a step-test file (its header has "
                            f"{len(present)} of the columns {', '.join(COLUMNS)})",
                        )
                    )
                    return None
                index = _column_index(name, line, header, delimiter, file_notes)
                numeric = [index[col] for col in _NUMERIC]
                continue
            if len(cells) != len(header):
                hint = ""
                if delimiter == "," and len(cells) > len(header):
                    hint = (
                        " (a decimal comma? in a comma-separated file numbers need a decimal "
                        "point; or separate the columns with semicolons)"
                    )
                raise InputError(
                    f"{name}: row {line}: {len(cells)} cells, the header has {len(header)}{hint}"
                )
            corner = cells[index["excited"]].strip()
            if first_data and corner not in CORNERS and not _is_number(cells[index["time_s"]]):
                _units_row(name, line, cells, index)
                file_notes.append(
                    InputNote(
                        CsvNote.UNITS_ROW,
                        name,
                        f"skipped the units row {_shown(','.join(c.strip() for c in cells), 80)}",
                        row=line,
                    )
                )
                first_data = False
                continue
            first_data = False
            if corner not in CORNERS:
                hint = " (upper case)" if corner.upper() in CORNERS else ""
                raise InputError(
                    f"{name}: row {line}, column excited: unknown corner {_shown(corner)} "
                    f"(expected one of {', '.join(CORNERS)}{hint})"
                )
            raw_lines.append(line)
            raw_corners.append(corner)
            raw_cells.append([cells[j] for j in numeric])
    except csv.Error as e:
        raise InputError(
            f"{name}: row {reader.line_num + start}: malformed CSV: {e} (check the quotes)"
        ) from None
    if header is not None and raw_cells:
        values, decimal_comma = _numbers(name, raw_lines, raw_cells, delimiter)
        for i, corner in enumerate(raw_corners):
            rows = tests.setdefault(corner, _Rows(name))
            rows.line.append(raw_lines[i])
            rows.index.append(i)
        for rows in tests.values():
            rows.values = values[rows.index]
    if header is None:
        if from_dir:
            notes.append(InputNote(CsvNote.SKIPPED_FILE, name, "skipped: empty file"))
            return None
        raise InputError(f"{name}: empty file (no header row)")
    if not tests:
        raise InputError(f"{name}: no data rows after the header")
    if delimiter != "," or from_sep:
        how = f"{_DELIMITERS[delimiter]}-separated" + (
            f" (from its 'sep={delimiter}' line)" if from_sep else ""
        )
        file_notes.append(InputNote(CsvNote.DELIMITER, name, f"read as {how}"))
    if decimal_comma:
        file_notes.append(InputNote(CsvNote.DECIMAL_COMMA, name, "read decimal commas as points"))
    notes.extend(file_notes)
    return tests


def _numbers(
    name: str, lines: list[int], cells: list[list[str]], delimiter: str
) -> tuple[np.ndarray, bool]:
    """(rows, 6) floats of the numeric cells, and whether decimal commas were read.

    One ``float`` per cell without per-cell checks (fast); on any bad cell the
    rows are scanned in file order so that the message names the first bad cell.
    """
    flat = [c for row in cells for c in row]
    decimal_comma = False
    if delimiter != "," and any("," in c for c in flat):
        width = len(_NUMERIC)
        for k, c in enumerate(flat):
            if "," in c:
                flat[k] = _decimal_comma(name, lines[k // width], _NUMERIC[k % width], c)
        decimal_comma = True
    try:
        values = np.fromiter(map(float, flat), dtype=float, count=len(flat))
    except ValueError:
        values = None
    width = len(_NUMERIC)
    if values is None or not np.all(np.isfinite(values)):
        for k, c in enumerate(flat):
            _number(name, lines[k // width], _NUMERIC[k % width], c)
    huge = np.flatnonzero(np.abs(values) > MAX_ABS)
    if huge.size:
        k = int(huge[0])
        raise InputError(
            f"{name}: row {lines[k // width]}, column {_NUMERIC[k % width]}: {_shown(flat[k])} "
            f"is out of range (|value| > {MAX_ABS:g}): check the column's units"
        )
    return values.reshape(len(cells), width), decimal_comma


def _decimal_comma(name: str, line: int, col: str, cell: str) -> str:
    if "." in cell:
        raise InputError(
            f"{name}: row {line}, column {col}: {_shown(cell)} has both ',' and '.': "
            "thousands separators are not read; export numbers without them"
        )
    return cell.replace(",", ".")


def _column_index(
    name: str, line: int, header: list[str], delimiter: str, notes: list[InputNote]
) -> dict[str, int]:
    for col in COLUMNS:
        if header.count(col) > 1:
            raise InputError(f"{name}: row {line}: column {col} appears {header.count(col)} times")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"{name}: row {line}: missing column(s) {', '.join(missing)} "
            f"(required: {', '.join(COLUMNS)}){_missing_hint(header, missing, delimiter)}"
        )
    extra = [c for c in header if c and c not in COLUMNS]
    if extra:
        notes.append(
            InputNote(
                CsvNote.EXTRA_COLUMNS,
                name,
                f"ignoring extra column(s) {', '.join(repr(c) for c in extra)}",
                row=line,
            )
        )
    return {c: header.index(c) for c in COLUMNS}


def _number(name: str, line: int, col: str, cell: str) -> float:
    text = cell.strip()
    if not text:
        raise InputError(f"{name}: row {line}, column {col}: empty cell")
    try:
        x = float(text)
    except ValueError:
        hint = " (a decimal comma: write a decimal point)" if "," in text else ""
        raise InputError(
            f"{name}: row {line}, column {col}: not a number: {_shown(text)}{hint}"
        ) from None
    if not math.isfinite(x):
        raise InputError(f"{name}: row {line}, column {col}: not a finite number: {_shown(text)}")
    return x


def _print_resolution(t: np.ndarray) -> float | None:
    """The step ``10^-d`` all times are exact multiples of (as printed), or None."""
    for d in range(13):
        q = 10.0**-d
        if np.all(np.abs(t / q - np.round(t / q)) <= 1e-6):
            return q
    return None


def _check_grid(name: str, corner: str, t: np.ndarray, lines: list[int]) -> float:
    """Check time is increasing and uniform; return the time step (module docstring)."""
    n = t.size
    steps = np.diff(t)
    k = np.arange(n, dtype=float)
    kc = k - k.mean()
    dt = float(kc @ (t - t.mean()) / (kc @ kc))
    a = float(t.mean() - dt * k.mean())
    dev = float(np.max(np.abs(t - (a + dt * k))))
    tol = _GRID_RTOL * abs(dt)
    if (np.any(steps <= 0) or dev > tol) and np.all(steps >= 0) and dt > 0:
        q = _print_resolution(t)
        # Rounding to q makes repeated times only when q > dt (for q <= dt rounded
        # times still increase), and otherwise steps of two neighbouring multiples of
        # q in proportion; a missing or repeated sample in exact prints changes one step.
        odd = float(np.mean(np.abs(steps - np.median(steps)) > 0.5 * q)) if q else 0.0
        if q is not None and q > tol and (q >= 1.2 * dt or odd >= 0.2):
            need = max(0, math.ceil(-math.log10(2 * tol)))
            raise InputError(
                f"{name}: test {corner}, column time_s: time_s printed with too few digits: "
                f"the times are given to {q:g} s, the samples are {dt:.6g} s apart; write "
                f"time_s with at least {need} decimals"
            )
    back = np.flatnonzero(steps <= 0)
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
    if dev > tol:
        typical = float(np.median(steps))
        j = int(np.argmax(np.abs(steps - typical))) + 1
        raise InputError(
            f"{name}: row {lines[j]}, column time_s: sampling not uniform in test {corner}: "
            f"step {steps[j - 1]:.6g} s from row {lines[j - 1]}, the typical step is "
            f"{typical:.6g} s (tolerance {_GRID_RTOL:g} of a step)"
        )
    return dt


def _auto_trigger(force: np.ndarray) -> int | None:
    """The step instant found from the force (module docstring), or None when there is no step."""
    n = force.size
    b0 = float(np.median(force[: min(3, n)]))
    final = float(np.median(force[n // 2 :]))
    sigma = force_noise_N(force)
    jump = final - b0
    if jump == 0 or abs(jump) <= MIN_STEP_TO_NOISE * sigma:
        return None
    h = (force - b0) / jump
    k50 = int(np.flatnonzero(h >= 0.5)[0])
    band = max(6.0 * sigma / abs(jump), 0.02)
    base = np.flatnonzero(np.abs(h[:k50]) <= band)
    if not base.size:
        return 0
    kb = int(base[-1])
    return kb + 1 if h[kb + 1] >= 0.9 else kb


def _step_instant(
    where: str, t: np.ndarray, force: np.ndarray, dt: float, lines: list[int], trigger: Trigger
) -> tuple[int, bool]:
    """Index of the step instant, and whether it differs from the file's ``time_s = 0``."""
    tol = _GRID_RTOL * dt
    k_zero = int(np.argmin(np.abs(t)))
    zero_ok = abs(t[k_zero]) <= tol
    if trigger is None:
        if zero_ok:
            return k_zero, False
        if t[-1] < 0:
            raise InputError(f"{where}: no samples at time_s >= 0 (last is {t[-1]:g})")
        raise InputError(
            f"{where}: no sample at time_s = 0 (nearest is {t[k_zero]:g} at row {lines[k_zero]}, "
            f"step {dt:.6g} s); the step instant must be a sample, or give the step's time "
            "(trigger)"
        )
    if trigger == "auto":
        k = _auto_trigger(force)
        if k is None:
            return (k_zero, False) if zero_ok else (0, True)
        return k, not (zero_ok and k == k_zero)
    value = float(trigger)
    if not t[0] - 0.5 * dt <= value <= t[-1] + 0.5 * dt:
        raise InputError(
            f"{where}: trigger {value:g} s is outside the record (time_s {t[0]:g} to {t[-1]:g})"
        )
    k = int(np.argmin(np.abs(t - value)))
    return k, not (zero_ok and k == k_zero)


def _test_from_rows(corner: str, rows: _Rows, trigger: Trigger, notes: list[InputNote]):
    """Check one test's rows and build the :class:`StepTest` (offsets removed, SI units)."""
    name, lines = rows.file, rows.line
    where = f"{name}: test {corner}"
    data = rows.values
    t, force = data[:, 0], data[:, 1]
    n = t.size
    if n < 2:
        raise InputError(
            f"{where}: only 1 sample (row {lines[0]}); at least {MIN_STEP_SAMPLES} "
            "are needed from the step on"
        )
    dt = _check_grid(name, corner, t, lines)
    if trigger == "auto":
        k_zero = int(np.argmin(np.abs(t)))
        if abs(t[k_zero]) <= _GRID_RTOL * dt:
            # A step that is at time_s = 0 by the rules of trigger None stays there.
            mine: list[InputNote] = []
            try:
                test = _build(corner, rows, dt, k_zero, False, None, mine)
            except InputError:
                pass
            else:
                notes.extend(mine)
                return test
    k0, shifted = _step_instant(where, t, force, dt, lines, trigger)
    return _build(corner, rows, dt, k0, shifted, trigger, notes)


def _build(
    corner: str,
    rows: _Rows,
    dt: float,
    k0: int,
    shifted: bool,
    trigger: Trigger,
    notes: list[InputNote],
) -> StepTest:
    """The :class:`StepTest` with its step instant at sample ``k0`` (checks, offsets, SI)."""
    name, lines = rows.file, rows.line
    where = f"{name}: test {corner}"
    data = rows.values
    t, force, y_mm = data[:, 0], data[:, 1], data[:, 2:].T
    n = t.size
    n_step = n - k0
    if n_step < MIN_STEP_SAMPLES:
        raise InputError(
            f"{where}: only {n_step} sample(s) from the step instant on (rows "
            f"{lines[k0]}-{lines[-1]}); at least {MIN_STEP_SAMPLES} are needed"
        )
    if shifted:
        notes.append(
            InputNote(
                CsvNote.TRIGGER_SHIFT,
                name,
                f"test {corner}: step at time_s = {t[k0]:.6g} s (row {lines[k0]}); time shifted "
                f"so that it is 0, the {k0} sample(s) before it are pre-trigger",
                row=lines[k0],
            )
        )

    def row(k: int) -> str:  # a sample from the step instant on, as a file row
        k = min(max(k0 + k, 0), n - 1)
        return f"row {lines[k]} (time_s = {t[k]:.6g})"

    pre, post = force[:k0], force[k0:]
    hint = (
        "the step is not at the step instant; give the step's time (trigger) instead"
        if trigger == "auto"
        else "the step is not at the step instant: use trigger 'auto' (gqcar fit --trigger "
        "auto) or give the step's time"
    )
    if k0 >= 3:
        m = median5(pre)
        rough = float(np.median(post[n_step // 2 :]) - np.median(pre))
        spread = float(m.max() - m.min())
        if spread > max(DROP_FRACTION * abs(rough), MIN_STEP_TO_NOISE * force_noise_N(pre)):
            lo, hi = sorted((int(np.argmin(m)), int(np.argmax(m))))
            raise InputError(
                f"{where}, column force_N: the force already changes before the step instant, "
                f"from {m[lo]:.4g} N at row {lines[lo]} to {m[hi]:.4g} N at row {lines[hi]} "
                f"(the step is {rough:.4g} N): {hint}"
            )
    offset_N = float(pre.mean()) if k0 > 0 else 0.0
    noise_N = float(pre.std()) if k0 >= MIN_NOISE_SAMPLES else None
    f_step = post - offset_N
    t_step = dt * np.arange(n_step, dtype=float)
    stats, problem = analyse_force(t_step, f_step, noise_N)
    if problem is not None:
        raise InputError(f"{where}, column force_N: {problem.describe(row)}")
    late = LATE_RISE_FACTOR * stats.rise_time_s + LATE_SAMPLES * dt
    if trigger != "auto" and stats.delay_s > late:
        t_rise = t[k0] + stats.delay_s
        raise InputError(
            f"{where}, column force_N: the force starts rising only at time_s = {t_rise:.6g} s "
            f"(10 % of the step), {stats.delay_s:.6g} s after the step instant at {row(0)}: "
            f"{hint}"
        )
    if k0 > 0 and abs(offset_N) > PRETRIGGER_FORCE_RTOL * abs(stats.step_N):
        notes.append(
            InputNote(
                CsvNote.FORCE_OFFSET,
                name,
                f"test {corner}: force_N before the step averages {offset_N:.6g} N, "
                f"{100 * abs(offset_N / stats.step_N):.3g} % of the step "
                f"{stats.step_N:.6g} N; subtracted as the sensor's offset",
            )
        )
    offset_mm = y_mm[:, :k0].mean(axis=1) if k0 > 0 else y_mm[:, k0]
    displacement_m = (y_mm[:, k0:] - offset_mm[:, None]) * M_PER_MM  # the one mm -> m
    return StepTest(
        excited=corner,
        time_s=t_step,
        displacement_m=displacement_m,
        force_N=f_step,
        source=name,
        force_noise_N=noise_N,
    )


def read_step_tests(
    paths: PathLike | Sequence[PathLike], *, trigger_s: Trigger = None
) -> StepTests:
    """Read step tests from one or more CSV files (``docs/formats.md``, step-test CSV).

    Args:
        paths: a file, a directory (its ``*.csv``, sorted), or a sequence of them.
        trigger_s: where the step is: ``None`` at ``time_s = 0`` (the format's
            rule); a number, at that time of the files' clock (every test); or
            ``"auto"``, found per test from the force (module docstring).

    Returns:
        :class:`StepTests` with, per test, ``time_s`` (n,) from 0 on a uniform
        grid, ``displacement_m`` (4, n) in metres and ``force_N`` (n,) in newtons
        with the static offsets removed, ``source`` the file; ``notes`` the
        typed notes (:class:`CsvNote`) about what was accepted.

    Raises:
        InputError: any violation of the rules in this module's docstring; the
            message names the file and the row, column or test.
    """
    if not (trigger_s is None or trigger_s == "auto" or isinstance(trigger_s, int | float)):
        raise InputError(f"trigger: expected None, 'auto' or seconds, got {trigger_s!r}")
    if isinstance(trigger_s, int | float) and not math.isfinite(trigger_s):
        raise InputError(f"trigger: expected a finite time in seconds, got {trigger_s!r}")
    given = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
    notes: list[InputNote] = []
    found: dict[str, _Rows] = {}
    seen: set[str] = set()
    for path, from_dir in _expand(given):
        key = os.path.abspath(path)
        if key in seen:
            raise InputError(f"{path}: file given twice")
        seen.add(key)
        parsed = _parse_file(path, from_dir, notes)
        if parsed is None:
            continue
        for corner, rows in parsed.items():
            if corner in found:
                other = found[corner].file
                raise InputError(f"{rows.file}: test {corner} given twice (also in {other})")
            found[corner] = rows
    if not found:
        raise InputError(
            f"{', '.join(map(str, given))}: no step-test file found (every file was skipped: "
            "not a step-test file or empty)"
        )
    present = tuple(c for c in CORNERS if c in found)
    if present not in _VALID_SETS:
        names = ", ".join(dict.fromkeys(r.file for r in found.values()))
        raise InputError(
            f"{names}: tests for {', '.join(present)} given; need all four "
            f"({', '.join(CORNERS)}) or only FL and RL"
        )
    tests = tuple(_test_from_rows(c, found[c], trigger_s, notes) for c in present)
    return StepTests(tests, notes=tuple(notes))


# --------------------------------------------------------------------------- writing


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
    force = np.concatenate([np.zeros(n_pre), np.asarray(test.force_N, dtype=float)])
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
        tests: the step tests (displacement in m, offset-free; force history in N).
        path: output file; written atomically (:mod:`gqcar.io.atomic`).
        pretrigger_s: duration of pre-trigger rows, at negative times on each
            test's own grid (``round(pretrigger_s / dt)`` rows), force 0.
        offsets_mm: (4,) static offset added to FL, FR, RL, RR (mm).
        noise_mm: standard deviation of Gaussian noise added to every mm cell.
        force_noise_N: standard deviation of Gaussian noise added to every
            force cell (pre-trigger rows included).
        seed: seed of :func:`numpy.random.default_rng`; same inputs, same file.

    The force column is each test's recorded force history (``StepTest.force_N``),
    so non-ideal forces round-trip.  Noise-free data reads back exactly (floats
    are written with ``repr``), provided the displacement at ``t = 0`` is 0 or
    pre-trigger rows are written (without them the ``t = 0`` sample is taken as
    the offset).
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
    the rows :func:`write_step_tests` would write.  The files are written all
    or nothing (:func:`gqcar.io.atomic.atomic_write_files`); a directory this
    call created is removed again on a failure.

    Returns:
        The paths written, in corner order.
    """
    off = _writer_options(pretrigger_s, offsets_mm, noise_mm, force_noise_N)
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory}: exists and is not a directory")
    created_dir = not directory.exists()
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    items = [
        (
            directory / f"step_{test.excited}.csv",
            _HEADER + "".join(_test_lines(test, rng, pretrigger_s, off, noise_mm, force_noise_N)),
        )
        for test in tests
    ]
    try:
        return atomic_write_files(items)
    except BaseException:
        if created_dir:
            try:
                directory.rmdir()
            except OSError:
                pass
        raise
