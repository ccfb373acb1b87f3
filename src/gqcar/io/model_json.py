"""MODEL.json (written by ``gqcar fit``, read by ``build``, ``study``, ``ride``): clear errors.

:func:`read_model` turns any problem with the file into one
:class:`~gqcar.errors.InputError` line that starts with the file name: not
found, a directory, not UTF-8, not JSON (with the line), nested too deeply,
not an object, an unknown ``format``, ``sigma`` / ``omega`` that are not
equally long lists of finite numbers, a mode that does not decay, a rate
beyond :data:`MAX_RATE`, and
whatever :meth:`gqcar.modal.ModalModel.from_dict` refuses.  The format is
described in ``docs/formats.md``.

:func:`check_static_compliance` is the plausibility check of a model against
the car it is used with (``gqcar build`` and ``gqcar study`` run it): the
static deflection at a body point per newton of force at that point, the
diagonal of H(0), is compared with the compliance 1/k of the test spring
there.  A body on four springs deflects at the loaded corner by about
0.75/k (a rigid rectangle on equal springs: heave, pitch and roll each
give 0.25/k); frame flexibility adds to it.  A ratio outside
:data:`STATIC_RATIO_RANGE` is not a car: displacements in metres under
``_mm`` headers give about 1e-3, micrometres about 1e3.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from gqcar.corners import CORNERS
from gqcar.errors import ImplausibleInputError, InputError

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "FORMAT_PREFIX",
    "MAX_RATE",
    "STATIC_RATIO_RANGE",
    "check_static_compliance",
    "read_model",
    "read_model_document",
    "read_model_with_covariance",
    "static_compliance_m_per_N",
]

FORMAT_PREFIX = "gqcar.ModalModel/"
"""Every MODEL.json ``format`` starts with this; the version after the slash is checked by
:meth:`gqcar.modal.ModalModel.from_dict`."""

STATIC_RATIO_RANGE = (0.01, 100.0)
"""Allowed ``H_ii(0) * k_i`` (static deflection per newton at the loaded point times the test
spring rate there).  Reference vehicle and synthetic bodies: 0.73-0.82; a rigid rectangle on
equal springs: 0.75.  A factor 100 either way leaves room for any frame and any spring layout
and still catches a factor 1000 unit mistake (m vs mm, um vs mm)."""

MAX_RATE = 1e6
"""Largest ``sigma`` (1/s) and ``omega`` (rad/s) read: a time constant or period under a
microsecond is no vehicle mode but a numerical artefact of a fit (it would break the chain's
linear algebra with a message about stability instead of its cause)."""

MAX_BYTES = 256 * 1024 * 1024
"""A MODEL.json larger than this is refused before it is parsed (a j = 8 model is ~30 kB)."""


def _fail(path: str, what: str) -> InputError:
    return InputError(f"{path}: {what}")


def _finite_list(path: str, doc: dict, key: str) -> list[float]:
    if key not in doc:
        raise _fail(path, f"missing key {key!r} (not a MODEL.json from `gqcar fit`?)")
    value = doc[key]
    if not isinstance(value, list) or not value:
        raise _fail(path, f"{key}: must be a non-empty list of numbers, got {_kind(value)}")
    for k, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise _fail(path, f"{key}[{k}]: must be a number, got {_kind(x)}")
        try:
            finite = math.isfinite(float(x))
        except OverflowError:  # an integer beyond the float range
            finite = False
        if not finite:
            digits = int(x.bit_length() * 0.30103) + 1 if isinstance(x, int) else 0
            shown = f"an integer of about {digits} digits" if digits else repr(x)
            raise _fail(path, f"{key}[{k}]: must be a finite number, got {shown}")
    return [float(x) for x in value]


def _kind(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return repr(value[:40] + ("..." if len(value) > 40 else ""))
    return {dict: "an object", list: "a list", type(None): "null"}.get(type(value), "a value")


def read_model(path: str | os.PathLike):
    """MODEL.json -> :class:`gqcar.modal.ModalModel`; :class:`InputError` naming the file.

    Raises:
        InputError: any problem with the file (module docstring), one line.
    """
    return _model_from_doc(str(path), _read_doc(path))


def read_model_document(path: str | os.PathLike) -> dict:
    """The checked JSON object of a MODEL.json, for callers that read more of it than the model.

    Raises:
        InputError: an unreadable file, not UTF-8, not a JSON object (one line naming it).
    """
    return _read_doc(path)


def read_model_with_covariance(path: str | os.PathLike, doc: dict | None = None):
    """``(ModalModel, ModelCovariance | None)``: the model and the fit's parameter covariance.

    The covariance (key ``covariance``, written by ``gqcar fit``) is what
    ``gqcar build`` propagates to the standard errors of G; a MODEL.json without
    it (older files, hand-made models) gives None.  ``doc``: the file's
    :func:`read_model_document`, when the caller has it already.

    Raises:
        InputError: any problem with the file, one line naming it and the key.
    """
    name = str(path)
    doc = _read_doc(path) if doc is None else doc
    model = _model_from_doc(name, doc)
    if doc.get("covariance") is None:
        return model, None
    # Imported here, not above: this module is imported by every command's parser
    # (`gqcar --help`, and the file checks run before JAX), and gqcar.uncertainty
    # imports JAX.  The covariance layout is parsed where ModelCovariance lives.
    from gqcar.uncertainty import ModelCovariance

    try:
        return model, ModelCovariance.from_dict(doc["covariance"], model, source=name)
    except InputError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        raise _fail(name, f"covariance: {msg}") from None


def _read_doc(path: str | os.PathLike) -> dict:
    """The checked JSON object of a MODEL.json (module docstring)."""
    name = str(path)
    p = Path(path)
    try:
        if p.is_dir():
            raise _fail(name, "is a directory, not a MODEL.json")
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise _fail(name, f"{size} bytes: too large for a MODEL.json (at most {MAX_BYTES})")
        raw = p.read_bytes()
    except FileNotFoundError:
        raise _fail(name, "no such file") from None
    except OSError as e:
        raise _fail(name, f"cannot read: {e.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        hint = " (UTF-16? save it as UTF-8)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise _fail(name, f"not UTF-8 text (byte {e.start}){hint}") from None
    if not text.strip():
        raise _fail(name, "empty file (expected the MODEL.json written by `gqcar fit`)")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise _fail(name, f"invalid JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    except RecursionError:
        raise _fail(name, "invalid MODEL.json: nested too deeply") from None
    except ValueError as e:  # e.g. an integer literal with more digits than Python converts
        raise _fail(name, f"invalid JSON: {' '.join(str(e).split())}") from None
    if not isinstance(doc, dict):
        raise _fail(name, f"expected a JSON object (MODEL.json from `gqcar fit`), got {_kind(doc)}")
    fmt = doc.get("format")
    if not isinstance(fmt, str) or not fmt.startswith(FORMAT_PREFIX):
        raise _fail(
            name,
            f"format: expected '{FORMAT_PREFIX}<version>' (a MODEL.json from `gqcar fit`), "
            f"got {_kind(fmt) if 'format' in doc else 'no format key'}",
        )
    sigma = _finite_list(name, doc, "sigma")
    omega = _finite_list(name, doc, "omega")
    if len(sigma) != len(omega):
        raise _fail(name, f"sigma has {len(sigma)} entries, omega {len(omega)}: must be equal")
    for k, s in enumerate(sigma):
        if not s > 0.0:
            raise _fail(name, f"sigma[{k}] = {s!r}: a decay rate must be > 0 1/s")
    for key, values, unit in (("sigma", sigma, "1/s"), ("omega", omega, "rad/s")):
        for k, x in enumerate(values):
            if abs(x) > MAX_RATE:
                raise _fail(
                    name,
                    f"{key}[{k}] = {x:.3g} {unit}: beyond {MAX_RATE:g} {unit} (a time scale under "
                    "a microsecond) is no vehicle mode; refit with gqcar fit (fewer pairs)",
                )
    return doc


def _model_from_doc(name: str, doc: dict):
    # gqcar.modal imports JAX: only once the document's own checks have passed
    from gqcar.modal import ModalModel

    try:
        return ModalModel.from_dict(doc, source=name)
    except InputError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError) as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        raise _fail(name, msg) from None


def static_compliance_m_per_N(model) -> np.ndarray:
    """H(0): (4, 4) static deflection at body point p per newton of force at corner e, [e, p].

    Format 1 models (step basis ``[1, e^-st sin, e^-st cos, ...]``): the constant
    coefficient.  Residue models: ``sum_k -2 Re(r_k / p_k) + D`` with
    ``p_k = -sigma_k + i omega_k``.
    """
    import numpy as np

    residues = getattr(model, "residues_m_per_N", None)
    if residues is not None:
        p = -np.asarray(model.sigma, float) + 1j * np.asarray(model.omega, float)
        H0 = -2.0 * np.real(np.asarray(residues) / p).sum(axis=-1)
        D = getattr(model, "static_compliance_m_per_N", None)
        return H0 + (0.0 if D is None else np.asarray(D, float))
    return np.asarray(model.coefficients_m_per_N, float)[:, :, 0]


def check_static_compliance(model, car, source: str = "MODEL.json") -> np.ndarray:
    """``H_ii(0) * k_i`` per tested corner; :class:`ImplausibleInputError` outside the range.

    Args:
        model: the fitted :class:`~gqcar.modal.ModalModel`.
        car: :class:`~gqcar.params.CarParameters`; ``car.test`` are the springs the step
            tests were recorded with.
        source: the MODEL.json name for the message.

    Returns:
        (4,) the ratios ``H_ii(0) k_i`` (module docstring).
    """
    import numpy as np

    H0 = static_compliance_m_per_N(model)
    k = car.test.stiffness_N_per_m.per_corner()
    ratio = np.diag(H0) * k
    lo, hi = STATIC_RATIO_RANGE
    for i, corner in enumerate(CORNERS):
        r = float(ratio[i])
        if lo <= r <= hi:
            continue
        h_mm_per_kN = float(H0[i, i]) * 1e6
        base = (
            f"{source}: static deflection at {corner} per force at {corner} is "
            f"{h_mm_per_kN:.4g} mm/kN, {r:.3g} times 1/k of the test spring there "
            f"({1e6 / k[i]:.4g} mm/kN for {k[i] / 1e3:.4g} N/mm); a car gives about 0.75 "
            f"(allowed {lo:g} to {hi:g}): "
        )
        if r < 0:
            raise ImplausibleInputError(
                base + "the body moves against the force: check the sign of force_N or of the "
                "displacement columns"
            )
        if r < lo:
            likely = (
                "displacements in metres under the _mm headers?"
                if 1e-4 <= r / 0.75 <= 1e-2
                else "displacements in other units than mm, or test springs in other units "
                "than N/mm?"
            )
        else:
            likely = (
                "displacements in micrometres under the _mm headers, or test.stiffness in N/m "
                "under _N_per_mm?"
                if 1e2 <= r / 0.75 <= 1e4
                else "displacements or test springs in other units than mm and N/mm?"
            )
        raise ImplausibleInputError(base + likely)
    return ratio
