"""Car parameter files (``docs/formats.md``): TOML in N/mm, N s/mm and kg.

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
    method = "matchdc"  # or "truncate" (see gqcar.lti.reduction.balred)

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
* ``[reduction]`` is an optional table (it goes to
  :attr:`CarParameters.extra`); ``method`` is one of :data:`REDUCTION_METHODS`.
  Any unknown table or key is an error.
* ``[geometry]`` is optional (``gqcar ride`` needs it): ``wheelbase_m`` and
  ``track_m``, both required in it and > 0 (metres); it goes to
  :attr:`CarParameters.geometry` and is written back by :func:`car_to_toml`.

Plausibility (:func:`check_plausible`, run by :func:`read_car`; each an
:class:`~gqcar.errors.ImplausibleInputError` with the numbers and the likely
unit mistake):

* front and rear of one key more than :data:`AXLE_RATIO_MAX` apart (a
  unit slip between the axles gives exactly 1000);
* the wheel-hop estimate of eq. (27), ``sqrt((K_t + K_s) / M_u) / 2 pi``,
  outside :data:`WHEEL_HOP_RANGE_HZ` for either axle, with the test and
  with the new suspension: a rate in N/m under a ``_N_per_mm`` key gives
  ~10x too high a frequency (~30x for the tyre), a mass in g under
  ``mass_kg`` ~30x too low.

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
from gqcar.errors import ImplausibleInputError, InputError
from gqcar.io.atomic import atomic_write_text
from gqcar.params import N_PER_MM, Axles, CarParameters, Geometry, Suspension, Unsprung

__all__ = [
    "AXLE_RATIO_MAX",
    "PARAMETER_KEYS",
    "REDUCTION_METHODS",
    "WHEEL_HOP_RANGE_HZ",
    "check_plausible",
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
REDUCTION_METHODS = ("matchdc", "truncate")
"""``[reduction] method``: balred's 'MatchDC' (singular perturbation) or plain truncation."""

AXLE_RATIO_MAX = 100.0
"""Front and rear of one stiffness, damping or mass more than this factor apart: an error.
Cars differ front to rear by a factor of ~3 at most; a unit slip gives 1000."""
WHEEL_HOP_RANGE_HZ = (3.0, 40.0)
"""Allowed eq. (27) wheel-hop estimate.  Road vehicles: 8-18 Hz; the paper's car 12.4 Hz."""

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
    if isinstance(x, int) and abs(x) > 1e300:  # math.isfinite would overflow converting it
        digits = int(x.bit_length() * 0.30103) + 1
        raise InputError(
            f"{where}: must be a finite number, got an integer of about {digits} digits"
        )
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
            if v not in REDUCTION_METHODS:
                raise InputError(
                    f"{where}: must be one of {', '.join(map(repr, REDUCTION_METHODS))}, "
                    f"got {_show(v)}"
                )
        else:
            raise _unknown(name, f"reduction.{key}", _REDUCTION_KEYS)
        out[key] = v
    return out


def read_car(path: str | os.PathLike, *, plausibility: bool = True) -> CarParameters:
    """Read a car TOML file (``docs/formats.md``) into SI :class:`CarParameters`.

    Args:
        path: the TOML file.
        plausibility: run :func:`check_plausible` (default); ``False`` accepts any
            values that pass the format rules (e.g. a scale model).

    Raises:
        InputError: unreadable file, invalid TOML, or any rule in this
            module's docstring broken; the message starts with the file name
            and names the dotted key.  :class:`~gqcar.errors.ImplausibleInputError`
            for the plausibility checks.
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
        hint = " (UTF-16? save it as UTF-8)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise InputError(f"{name}: not UTF-8 text (byte {e.start}){hint}") from None
    try:
        doc = tomllib.loads(text, parse_float=Decimal)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{name}: invalid TOML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise InputError(f"{name}: invalid TOML: nested too deeply") from None
    except ValueError as e:  # e.g. an integer with more digits than Python converts
        raise InputError(f"{name}: invalid TOML: {' '.join(str(e).split())}") from None

    for key in doc:
        if key not in _SCHEMA and key not in _OPTIONAL_TABLES:
            raise _unknown(name, key, (*_SCHEMA, *_OPTIONAL_TABLES))
    sections = {table: _read_section(name, table, doc) for table in _SCHEMA}
    extra = {"reduction": _read_reduction(name, doc["reduction"])} if "reduction" in doc else {}
    car = CarParameters(
        test=Suspension(**sections["test"]),
        suspension=Suspension(**sections["suspension"]),
        unsprung=Unsprung(**sections["unsprung"]),
        extra=extra,
        geometry=_read_geometry(name, doc["geometry"]) if "geometry" in doc else None,
    )
    if plausibility:
        check_plausible(car, name)
    return car


# --------------------------------------------------------------------------- plausibility


def _toml_value(si: float, factor: float) -> str:
    return f"{si / factor:.6g}"


def _axle_ratio_check(car: CarParameters, name: str) -> None:
    for table, keys in _SCHEMA.items():
        obj = getattr(car, table)
        for key, (field_name, factor, _) in keys.items():
            a: Axles = getattr(obj, field_name)
            if a.front <= 0.0 or a.rear <= 0.0:
                continue  # zero damping: no ratio to judge
            r = max(a.front, a.rear) / min(a.front, a.rear)
            if r > AXLE_RATIO_MAX:
                hint = (
                    "a mass in g on one axle?"
                    if key == "mass_kg"
                    else "one of them in N/m (or N s/m) instead of N/mm (N s/mm)?"
                )
                raise ImplausibleInputError(
                    f"{name}: {table}.{key}: front = {_toml_value(a.front, factor)} and "
                    f"rear = {_toml_value(a.rear, factor)} are {r:.4g}x apart (more than "
                    f"{AXLE_RATIO_MAX:g}x): {hint}"
                )


def _hop_hz(mass_kg: float, tyre_N_per_m: float, spring_N_per_m: float) -> float:
    """Eq. (27): sqrt((K_t + K_s) / M_u) / 2 pi, sprung mass held still."""
    return math.sqrt((tyre_N_per_m + spring_N_per_m) / mass_kg) / (2.0 * math.pi)


def _hop_check(car: CarParameters, name: str) -> None:
    lo, hi = WHEEL_HOP_RANGE_HZ
    u = car.unsprung
    for table in ("test", "suspension"):
        springs = getattr(car, table).stiffness_N_per_m
        for axle in _AXLES:
            m = getattr(u.mass_kg, axle)
            kt = getattr(u.tyre_stiffness_N_per_m, axle)
            ks = getattr(springs, axle)
            f = _hop_hz(m, kt, ks)
            if lo <= f <= hi:
                continue
            keys = {
                "m": f"unsprung.mass_kg.{axle}",
                "kt": f"unsprung.tyre_stiffness_N_per_mm.{axle}",
                "ks": f"{table}.stiffness_N_per_mm.{axle}",
            }
            given = (
                f"{keys['m']} = {m:.6g}, {keys['kt']} = {kt / N_PER_MM:.6g}, "
                f"{keys['ks']} = {ks / N_PER_MM:.6g}"
            )
            if f > hi:
                culprit = keys["kt"] if kt >= ks else keys["ks"]
                value = max(kt, ks) / N_PER_MM
                likely = (
                    f"{culprit} in N/m under a _N_per_mm key? ({value:.6g} N/m is "
                    f"{value / 1e3:.6g} N/mm), or {keys['m']} not in kg?"
                )
                where = culprit
            else:
                likely = (
                    f"{keys['m']} in g instead of kg? ({m:.6g} g is {m / 1e3:.6g} kg), or "
                    "stiffnesses not in N/mm?"
                )
                where = keys["m"]
            raise ImplausibleInputError(
                f"{name}: {where}: the wheel-hop estimate sqrt((Kt + Ks)/Mu)/2pi (eq. 27) "
                f"is {f:.3g} Hz, outside {lo:g}-{hi:g} Hz ({given}): {likely}"
            )


def check_plausible(car: CarParameters, name: str = "car") -> None:
    """Refuse parameters no car has, naming the key, the numbers and the likely unit mistake.

    Front/rear ratio first (it names the axle), then the eq. (27) wheel-hop
    range for each axle with the test and the new suspension (module docstring).

    Raises:
        ImplausibleInputError: the first failed check.
    """
    _axle_ratio_check(car, name)
    _hop_check(car, name)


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
    """The TOML text of ``car`` in the units of ``docs/formats.md``; reads back exactly.

    Raises:
        ValueError: ``car.extra`` holds something other than a ``reduction``
            table with ``order``/``wheel``/``method`` (it could not be read back).
    """
    lines = ["# Car parameters for gqcar (N/mm, N s/mm, kg); see docs/formats.md.", ""]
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
    if car.geometry is not None:
        lines.append("[geometry]  # metres; needed by `gqcar ride`")
        for key in _GEOMETRY_KEYS:
            lines.append(f"{key} = {_decimal_text(_from_si(getattr(car.geometry, key), 1.0))}")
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


# --------------------------------------------------------------------------- geometry

_GEOMETRY_KEYS = ("wheelbase_m", "track_m")
_OPTIONAL_TABLES = ("reduction", "geometry")


def _read_geometry(name: str, value) -> Geometry:
    """Optional ``[geometry]``: ``wheelbase_m`` and ``track_m``, both required in it and > 0."""
    section = _table(name, "geometry", value)
    for key in section:
        if key not in _GEOMETRY_KEYS:
            raise _unknown(name, f"geometry.{key}", _GEOMETRY_KEYS)
    out = {}
    for key in _GEOMETRY_KEYS:
        if key not in section:
            raise InputError(f"{name}: geometry.{key}: missing key (metres)")
        out[key] = _to_si(_check_number(f"{name}: geometry.{key}", section[key], ">0"), 1.0)
    return Geometry(**out)
