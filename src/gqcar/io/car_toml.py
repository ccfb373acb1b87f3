"""Car parameter files (CONTRACT section 2): TOML in N/mm, N s/mm and kg.

::

    [test]        # suspension the step tests were recorded with (D_o)
    stiffness_N_per_mm = { front = 25.0, rear = 30.0 }
    damping_Ns_per_mm  = { front = 0.50, rear = 0.75 }

    [suspension]  # new suspension (D_n)
    stiffness_N_per_mm = { front = 23.6, rear = 34.9 }
    damping_Ns_per_mm  = { front = 0.62, rear = 0.76 }

    [unsprung]    # unsprung mass and tyre per wheel
    mass_kg                 = { front = 45.0, rear = 50.0 }
    tyre_stiffness_N_per_mm = { front = 250.0, rear = 275.0 }
    tyre_damping_Ns_per_mm  = { front = 0.05, rear = 0.06 }

    [reduction]   # optional
    order  = 6    # integer >= 1
    wheel  = "FL" # FL, FR, RL or RR
    method = "balred"

Rules (each violation is an :class:`~gqcar.errors.InputError` whose message
starts with the file name and names the dotted key, e.g.
``car.toml: suspension.stiffness_N_per_mm.front: must be > 0, got -3``):

* The three tables and all their keys are required, each key an inline
  table with exactly ``front`` and ``rear``.
* Values are numbers (integers or floats; booleans, strings, NaN and inf are
  errors).  Stiffnesses and masses must be > 0; dampings must be >= 0: an
  undamped suspension or tyre is physically meaningful (and the paper's
  tyre damping is small), whereas a zero spring or mass makes the model
  singular.
* ``[reduction]`` is the only optional table (it goes to
  :attr:`CarParameters.extra`); any other table or key is an error.

This module is the only place where N/mm and N s/mm become N/m and N s/m
(:data:`gqcar.params.N_PER_MM`), in :func:`_to_si` and back in :func:`_from_si`.
The conversion is done in decimal arithmetic (TOML floats are parsed as
:class:`~decimal.Decimal`), so each SI value is the double nearest to the
decimal in the file and :func:`write_car` -> :func:`read_car` is bit-exact.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import replace
from decimal import Decimal, localcontext
from importlib.resources import files
from pathlib import Path

from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.io.steptest_csv import atomic_write_text
from gqcar.params import N_PER_MM, Axles, CarParameters, Suspension, Unsprung

__all__ = [
    "PARAMETER_KEYS",
    "apply_override",
    "car_to_toml",
    "default_car_path",
    "get_value",
    "read_car",
    "write_car",
]

# TOML key -> (field of the SI dataclass, factor TOML unit -> SI, lower bound rule)
_SUSPENSION_KEYS: dict[str, tuple[str, float, str]] = {
    "stiffness_N_per_mm": ("stiffness_N_per_m", N_PER_MM, ">0"),
    "damping_Ns_per_mm": ("damping_Ns_per_m", N_PER_MM, ">=0"),
}
_UNSPRUNG_KEYS: dict[str, tuple[str, float, str]] = {
    "mass_kg": ("mass_kg", 1.0, ">0"),
    "tyre_stiffness_N_per_mm": ("tyre_stiffness_N_per_m", N_PER_MM, ">0"),
    "tyre_damping_Ns_per_mm": ("tyre_damping_Ns_per_m", N_PER_MM, ">=0"),
}
_SCHEMA: dict[str, dict[str, tuple[str, float, str]]] = {
    "test": _SUSPENSION_KEYS,
    "suspension": _SUSPENSION_KEYS,
    "unsprung": _UNSPRUNG_KEYS,
}
_COMMENTS = {
    "test": "suspension the step tests were recorded with (baseline, Do)",
    "suspension": "new suspension (Dn)",
    "unsprung": "unsprung mass and tyre per wheel",
}
_AXLES = ("front", "rear")
_REDUCTION_KEYS = ("order", "wheel", "method")

PARAMETER_KEYS: tuple[str, ...] = tuple(
    f"{table}.{key}.{axle}" for table, keys in _SCHEMA.items() for key in keys for axle in _AXLES
)
"""Every numeric dotted key, e.g. ``"suspension.stiffness_N_per_mm.front"``."""


# --------------------------------------------------------------------------- units


def _to_si(value: float | int | Decimal, factor: float) -> float:
    """SI value of a TOML-unit number, correctly rounded from its decimal form.

    TOML floats are parsed as :class:`~decimal.Decimal` and a Python float
    is taken as its shortest decimal (``repr``), so ``0.62`` N s/mm is the
    double nearest to 620 N s/m whichever way it arrives.
    """
    if not isinstance(value, Decimal):
        value = Decimal(repr(float(value))) if isinstance(value, float) else Decimal(value)
    with localcontext(prec=60):
        return float(value * Decimal(factor))


def _from_si(si: float, factor: float) -> Decimal:
    """The exact decimal that :func:`_to_si` maps back to ``si``: write -> read is bit-exact.

    ``repr(si)`` is the shortest decimal of the double; dividing it by a power
    of ten is exact, so a value read as ``0.62`` is written as ``0.62``.
    """
    with localcontext(prec=60):
        return (Decimal(repr(float(si))) / Decimal(factor)).normalize()


def _decimal_text(d: Decimal) -> str:
    """A TOML float literal for a finite decimal (``0.62``, ``25000.0``, ``1.5e-09``)."""
    if -12 <= d.adjusted() <= 15:
        text = format(d, "f")
        return text if "." in text else text + ".0"
    return format(d, "e")


# --------------------------------------------------------------------------- reading


def _show(value) -> str:
    if isinstance(value, Decimal):
        return str(value) if value.is_finite() else str(float(value))
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "[" + ", ".join(map(_show, value)) + "]"
    return repr(value)


def _check_number(where: str, value, rule: str) -> int | float | Decimal:
    """``value`` checked, or :class:`InputError` with message ``"<where>: ..."``."""
    if isinstance(value, bool) or not isinstance(value, int | float | Decimal):
        raise InputError(f"{where}: must be a number, got {_show(value)}")
    x = value
    if not math.isfinite(x):
        raise InputError(f"{where}: must be a finite number, got {_show(value)}")
    if rule == ">0" and not x > 0:
        raise InputError(f"{where}: must be > 0, got {_show(value)}")
    if rule == ">=0" and not x >= 0:
        raise InputError(f"{where}: must be >= 0, got {_show(value)}")
    return x


def _table(name: str, dotted: str, value) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"{name}: {dotted}: must be a table, got {_show(value)}")
    return value


def _unknown(name: str, dotted: str, expected) -> InputError:
    return InputError(f"{name}: {dotted}: unknown key (expected {', '.join(expected)})")


def _read_axles(name: str, dotted: str, value, factor: float, rule: str) -> Axles:
    if not isinstance(value, dict):
        raise InputError(
            f"{name}: {dotted}: must be an inline table {{ front = ..., rear = ... }}, "
            f"got {_show(value)}"
        )
    for axle in value:
        if axle not in _AXLES:
            raise _unknown(name, f"{dotted}.{axle}", _AXLES)
    out = []
    for axle in _AXLES:
        if axle not in value:
            raise InputError(f"{name}: {dotted}.{axle}: missing key")
        x = _check_number(f"{name}: {dotted}.{axle}", value[axle], rule)
        out.append(_to_si(x, factor))
    return Axles(*out)


def _read_section(name: str, table: str, doc: dict) -> dict[str, Axles]:
    if table not in doc:
        raise InputError(f"{name}: {table}: missing table [{table}]")
    section = _table(name, table, doc[table])
    keys = _SCHEMA[table]
    for key in section:
        if key not in keys:
            raise _unknown(name, f"{table}.{key}", keys)
    out = {}
    for key, (field_name, factor, rule) in keys.items():
        if key not in section:
            raise InputError(f"{name}: {table}.{key}: missing key")
        out[field_name] = _read_axles(name, f"{table}.{key}", section[key], factor, rule)
    return out


def _read_reduction(name: str, value) -> dict:
    section = _table(name, "reduction", value)
    out: dict = {}
    for key, v in section.items():
        where = f"{name}: reduction.{key}"
        if key == "order":
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{where}: must be an integer >= 1, got {_show(v)}")
        elif key == "wheel":
            if v not in CORNERS:
                raise InputError(f"{where}: must be one of {', '.join(CORNERS)}, got {_show(v)}")
        elif key == "method":
            if not isinstance(v, str) or not v:
                raise InputError(f"{where}: must be a non-empty string, got {_show(v)}")
        else:
            raise _unknown(name, f"reduction.{key}", _REDUCTION_KEYS)
        out[key] = v
    return out


def read_car(path: str | os.PathLike) -> CarParameters:
    """Read a car TOML file (CONTRACT section 2) into SI :class:`CarParameters`.

    Raises:
        InputError: unreadable file, invalid TOML, or any rule in this
            module's docstring broken; the message starts with the file name
            and names the dotted key.
    """
    name = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{name}: is a directory, not a TOML file") from None
    except OSError as e:
        raise InputError(f"{name}: cannot read: {e.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{name}: not UTF-8 text (byte {e.start})") from None
    try:
        doc = tomllib.loads(text, parse_float=Decimal)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{name}: invalid TOML: {e}") from None

    for key in doc:
        if key not in _SCHEMA and key != "reduction":
            raise _unknown(name, key, (*_SCHEMA, "reduction"))
    sections = {table: _read_section(name, table, doc) for table in _SCHEMA}
    extra = {"reduction": _read_reduction(name, doc["reduction"])} if "reduction" in doc else {}
    return CarParameters(
        test=Suspension(**sections["test"]),
        suspension=Suspension(**sections["suspension"]),
        unsprung=Unsprung(**sections["unsprung"]),
        extra=extra,
    )


# --------------------------------------------------------------------------- writing


def _toml_scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        # A JSON string with ASCII escapes is a valid TOML basic string (bar DEL).
        return json.dumps(value).replace("\x7f", "\\u007f")
    raise ValueError(f"cannot write {value!r} to TOML")


def car_to_toml(car: CarParameters) -> str:
    """The TOML text of ``car`` in the units of CONTRACT section 2; reads back exactly.

    Raises:
        ValueError: ``car.extra`` holds something other than a ``reduction``
            table with ``order``/``wheel``/``method`` (it could not be read back).
    """
    lines = ["# Car parameters for gqcar (N/mm, N s/mm, kg); CONTRACT section 2.", ""]
    for table, keys in _SCHEMA.items():
        lines.append(f"[{table}]  # {_COMMENTS[table]}")
        obj = getattr(car, table)
        width = max(map(len, keys))
        for key, (field_name, factor, _) in keys.items():
            axles: Axles = getattr(obj, field_name)
            front = _decimal_text(_from_si(axles.front, factor))
            rear = _decimal_text(_from_si(axles.rear, factor))
            lines.append(f"{key:<{width}} = {{ front = {front}, rear = {rear} }}")
        lines.append("")
    for table, content in car.extra.items():
        if table != "reduction" or not isinstance(content, dict):
            raise ValueError(f"car.extra[{table!r}] cannot be written to the car TOML")
        lines.append("[reduction]")
        for key, value in content.items():
            if key not in _REDUCTION_KEYS:
                raise ValueError(f"car.extra['reduction'][{key!r}] is not a known key")
            lines.append(f"{key} = {_toml_scalar(value)}")
        lines.append("")
    return "\n".join(lines)


def write_car(car: CarParameters, path: str | os.PathLike) -> None:
    """Write ``car`` as TOML (atomically: temporary file, then rename)."""
    atomic_write_text(path, car_to_toml(car))


# --------------------------------------------------------------------------- dotted keys


def _resolve(key: str) -> tuple[str, str, str, float, str]:
    parts = key.split(".")
    table = parts[0]
    if table not in _SCHEMA:
        raise InputError(
            f"{key}: unknown parameter (the table must be one of {', '.join(_SCHEMA)})"
        )
    keys = _SCHEMA[table]
    if len(parts) != 3 or parts[1] not in keys or parts[2] not in _AXLES:
        raise InputError(
            f"{key}: unknown parameter (expected {table}.<key>.<front|rear> with key one of "
            f"{', '.join(keys)})"
        )
    field_name, factor, rule = keys[parts[1]]
    return table, field_name, parts[2], factor, rule


def get_value(car: CarParameters, key: str) -> float:
    """The value of a dotted key (see :data:`PARAMETER_KEYS`) in the TOML's units."""
    table, field_name, axle, factor, _ = _resolve(key)
    return float(_from_si(getattr(getattr(getattr(car, table), field_name), axle), factor))


def apply_override(car: CarParameters, key: str, value: float) -> CarParameters:
    """A copy of ``car`` with one parameter set, e.g. for a parametric study.

    Args:
        car: the parameters to start from (unchanged).
        key: a dotted TOML key, one of :data:`PARAMETER_KEYS`, e.g.
            ``"suspension.stiffness_N_per_mm.front"``.
        value: the new value in the TOML's units (N/mm, N s/mm, kg).

    Raises:
        InputError: unknown key, or a value the TOML would reject
            (``"<key>: must be > 0, got -3"``).
    """
    table, field_name, axle, factor, rule = _resolve(key)
    x = _check_number(key, value, rule)
    section = getattr(car, table)
    axles = replace(getattr(section, field_name), **{axle: _to_si(x, factor)})
    return car.replace(**{table: replace(section, **{field_name: axles})})


def default_car_path() -> Path:
    """Path of the bundled ``data/paper.toml`` (the paper's Tables 2 and 3)."""
    return Path(str(files("gqcar") / "data" / "paper.toml"))
