"""Parametric studies of the generalized quarter car (paper section 10.1, Figures 12-15).

A study varies parameters of the car TOML (``docs/formats.md``) and reports, for
the body response ``G_ii`` at one wheel (eq. 25), per variant:

* the resonance frequencies and peak magnitudes of ``|G_ii(j 2 pi f)|``
  (absolute, m/m; up to :data:`N_PEAKS` local maxima);
* the unit-step response: overshoot (%), 2 % settling time, steady state
  (= the DC gain ``-C A^-1 B`` of the full-order ``G_ii``);
* the wheel-hop frequency from the poles (see *What is reported* below).

Variants
--------
``vary`` is a list of ``(key, values)``; ``key`` is a dotted TOML key
(:data:`gqcar.io.car_toml.PARAMETER_KEYS`), ``values`` numbers in the TOML's units
(N/mm, N s/mm, kg) or strings:

* ``"29.5"`` or ``"29.5 N/mm"`` -- an absolute value (unsigned: ``"+25"`` is refused
  as ambiguous, see :func:`parse_value`);
* ``"+25%"`` / ``"-10%"`` -- a *change* relative to the baseline (x 1.25, x 0.9);
* ``"75%"`` (no sign) -- a *fraction* of the baseline (x 0.75, as in Table 4).

The variants are the baseline (the car as given, always first, label
``"baseline"``) followed by the listed values of the key.  With several keys
the listed values form a **cartesian product** (every combination, baseline
values not included unless listed); the baseline car is still prepended.

How the variants are computed together
--------------------------------------
The per-corner SI parameters of all variants are stacked into ``(N, 4)``
arrays and one ``jax.jit(jax.vmap(...))`` kernel (float64, CPU) runs, per
variant: :func:`gqcar.chain.chain_matrices` (the state space of G, eq. 25),
the eigen-decomposition ``A = V diag(lambda) V^-1`` of its state matrix, and from
the residues ``r_k = (c V)_k (V^-1 b)_k`` of ``G_ii``

* the frequency response ``G_ii(s) = sum_k r_k / (s - lambda_k)`` on the grid,
* the exact step response ``y(t) = Re sum_k r_k (e^{lambda_k t} - 1) / lambda_k``
  (no time stepping),
* the DC gain ``-c A^-1 b`` (a linear solve, not the residues).

The kernel runs over chunks of :data:`CHUNK` variants (the last chunk is padded,
so it compiles once) and calls ``progress(done, total)`` after each.  A study of at
most :data:`NUMPY_MAX_VARIANTS` variants (the demo's, a command-line study of a few
values) runs the same steps in numpy, one variant at a time, on the chain's own
compiled state space (:func:`gqcar.chain.ground_to_body`'s): compiling the kernel
costs more than a few variants do.

What is reported (the reduction)
--------------------------------
* ``wheel_hop_hz``: always, from the **full-order** poles of G: the complex pole
  whose mode shape is dominated by the unsprung mass at the wheel
  (:mod:`gqcar.hop`: the largest share of the mode's kinetic energy in that
  unsprung mass, the body's from its mass line), reported as the undamped
  natural frequency ``|lambda| / 2 pi`` -- the definition of
  :meth:`gqcar.reference.ReferenceVehicle.wheel_hop_hz`.
* ``wheel_hop_reduced_hz``: the wheel-hop pole of the balanced reduced model of
  ``G_ii`` of order ``order`` (:func:`gqcar.lti.reduction.balred`, 'MatchDC'; the pair
  nearest the eq. (27) estimate, :func:`gqcar.lti.modes.wheel_hop_mode`) -- the
  number ``gqcar build`` reports.  balred is numpy (two Lyapunov solves per
  variant, ~3 ms), so it runs only when ``reduce=True`` or, with ``reduce="auto"``, for at most
  :data:`REDUCE_AUTO_MAX` variants; otherwise the column is NaN and
  ``StudyResult.reduced_note`` (printed with the table, written to ``study.json``) says why.
* Responses, peaks, step features and DC gain are those of the **full-order**
  ``G_ii`` (exact for the identified model); the reduced model with 'MatchDC'
  has the same DC gain.

Ride and road holding (optional)
--------------------------------
With ``road=`` (a :class:`gqcar.ride.RoadSpec`, ISO 8608 class and left-right
coherence) and ``speeds_mps=``, every variant also drives all four wheels over
the road (the rear ones ``wheelbase / v`` later; the car's ``[geometry]`` is
required) and the study gains, per speed and corner, for the generalized model
and for the classic quarter car (:mod:`gqcar.ride.metrics`): the ISO 2631-1
W_k-weighted body acceleration RMS, the dynamic tyre load RMS (N and relative to
the static tyre load), the suspension travel RMS, and the worst corner's
weighted acceleration and relative tyre load; plus the static tyre loads.  They
are computed by :func:`gqcar.ride.study.ride_variants` (batched
:func:`gqcar.ride.ride_batch`); :attr:`StudyResult.ride` keeps the result.  Column
names: ``{metric}.{corner}.v{speed}`` (generalized), ``quarter_car.{metric}.{corner}.v{speed}``,
``a_w_max_mps2.v{speed}``, ``tyre_load_rel_max.v{speed}`` (worst corner),
``static_tyre_load_N.{corner}``; speeds in m/s (:func:`gqcar.ride.study.speed_tag`).
Without ``road`` nothing of this is computed and the car needs no geometry.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from expfit import numerics
from gqcar.build import DEFAULT_REDUCTION_BAND_HZ
from gqcar.chain import BodyMatrices, body_state_space, chain_matrices
from gqcar.corners import CORNERS, corner_index
from gqcar.errors import InputError
from gqcar.hop import body_energy_weights, wheel_hop_scores
from gqcar.io.car_toml import apply_override, check_plausible, get_value
from gqcar.lti.modes import modes_of, wheel_hop_mode
from gqcar.lti.reduction import balred
from gqcar.lti.statespace import StateSpace
from gqcar.lti.threads import one_blas_thread
from gqcar.modal import ModalModel
from gqcar.params import CarParameters
from gqcar.quarter_car import QuarterCar
from gqcar.ride.metrics import RideResult, RoadSpec
from gqcar.ride.study import RIDE_COLUMN_METRICS, ride_columns, ride_variants

__all__ = [
    "CHUNK",
    "N_PEAKS",
    "REDUCE_AUTO_MAX",
    "StudyResult",
    "Vary",
    "default_frequency_grid",
    "default_time_grid",
    "parse_value",
    "parse_vary",
    "resolve_vary",
    "run_study",
    "variant_cars",
]

N_PEAKS = 3
"""Resonances reported per variant (the paper's G_11 has three: front, rear, wheel hop)."""
CHUNK = 128
"""Variants per kernel call (one compilation; progress after each chunk)."""
LANES = 8
"""Variants vmapped together inside a kernel call."""
REDUCE_AUTO_MAX = 256
"""``reduce="auto"``: balred per variant up to this many variants."""
NUMPY_MAX_VARIANTS = 16
"""Studies up to this many variants skip the batched kernel (:func:`_one_variant_np`):
compiling it takes longer than a few variants do in numpy (``benchmarks/bench_demo.py``)."""
SETTLING_BAND = 0.02
"""Settling-time band: |y - y_ss| <= 2 % of |y_ss|."""

Progress = Callable[[int, int], None]


# ----------------------------------------------------------------------------- parsing

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"


@dataclass(frozen=True)
class Vary:
    """One ``--vary`` option: a dotted TOML key and its value specs (strings or numbers)."""

    key: str
    values: tuple[str | float, ...]

    def resolve(self, car: CarParameters) -> tuple[float, ...]:
        """The values in the TOML's units (percentages taken of ``car``'s value)."""
        return resolve_vary(car, self.key, self.values)


_UNITS = {"N_per_mm": "N/mm", "Ns_per_mm": "N s/mm", "kg": "kg"}
_UNIT_SPELLINGS = {"N/mm": ("N/mm",), "N s/mm": ("N s/mm", "Ns/mm", "N*s/mm"), "kg": ("kg",)}


def unit_of(key: str) -> str:
    """The TOML unit of a dotted key (``N/mm``, ``N s/mm``, ``kg``); ``""`` if none is known."""
    parts = key.split(".")
    name = parts[-2] if len(parts) >= 2 else key
    return next((u for suffix, u in _UNITS.items() if name.endswith(suffix)), "")


def _strip_unit(text: str, key: str) -> str:
    """``"25 N/mm"`` -> ``"25"`` when the unit is the key's; InputError for another unit."""
    m = re.fullmatch(rf"({_NUMBER})\s*([A-Za-z][A-Za-z/* ]*)", text)
    if not m:
        return text
    unit = unit_of(key)
    given = " ".join(m.group(2).split())
    if unit and given in _UNIT_SPELLINGS[unit]:
        return m.group(1)
    raise InputError(
        f"{key}: value {text!r} is in {given!r}, but this key is in {unit or 'its TOML unit'}: "
        f"give the number in {unit or 'that unit'} (e.g. {m.group(1)}), or a change such as +25%"
    )


def parse_value(spec: str | float, baseline: float, key: str = "value") -> float:
    """One value spec in the TOML's units.

    Grammar (``docs/formats.md``, studies):

    * ``29.5`` or ``29.5 N/mm`` -- an absolute value in the key's unit (unsigned);
    * ``+25%`` / ``-10%`` -- a change relative to the baseline (x 1.25, x 0.9);
    * ``75%`` (no sign) -- a fraction of the baseline (x 0.75, as in Table 4).

    A signed number without ``%`` (``+25``, ``-3``) is refused: it reads as a
    change but is an absolute value, the ambiguity that turns "+25 %" into 25 N/mm.
    Python numbers (``int``/``float``) are absolute values.

    Raises:
        InputError: not one of the forms above (the message names ``key``).
    """
    if isinstance(spec, bool):
        raise InputError(f"{key}: not a number: {spec!r}")
    if isinstance(spec, int | float):
        v = float(spec)
    else:
        text = " ".join(str(spec).split())
        m = re.fullmatch(rf"({_NUMBER})\s*%", text)
        if m:
            p = float(m.group(1))
            signed = text[0] in "+-"
            v = baseline * (1.0 + p / 100.0) if signed else baseline * p / 100.0
        else:
            text = _strip_unit(text, key)
            if re.fullmatch(_NUMBER, text) and text[0] in "+-":
                unit = unit_of(key)
                raise InputError(
                    f"{key}: {text!r} is ambiguous: write {text}% for a change relative to the "
                    f"baseline ({baseline:.6g}{' ' + unit if unit else ''}), or an unsigned "
                    f"absolute value such as {abs(float(text)):g}{' ' + unit if unit else ''}"
                )
            try:
                v = float(text) if re.fullmatch(_NUMBER, text) else math.nan
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise InputError(
                    f"{key}: bad value {str(spec)[:60]!r} (expected an absolute value such as "
                    "29.5, a change such as +25% or a fraction of the baseline such as 75%)"
                )
    if not math.isfinite(v):
        raise InputError(f"{key}: not a finite number: {spec!r}")
    return v


def parse_vary(text: str) -> Vary:
    """``"KEY=V1,V2,..."`` -> :class:`Vary` (values still as strings; see :func:`resolve_vary`).

    >>> parse_vary("suspension.stiffness_N_per_mm.front=+25%,+50%")
    Vary(key='suspension.stiffness_N_per_mm.front', values=('+25%', '+50%'))

    Raises:
        InputError: no ``=``, empty key or empty value list.
    """
    key, sep, rest = str(text).partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError(
            f"--vary {text!r}: expected KEY=V1,V2,... (e.g. "
            "suspension.stiffness_N_per_mm.front=+25%,+50%)"
        )
    values = tuple(v.strip() for v in rest.split(","))
    if not values or any(v == "" for v in values):
        raise InputError(f"{key}: empty value in --vary {text!r}")
    return Vary(key, values)


def resolve_vary(car: CarParameters, key: str, values: Sequence[str | float]) -> tuple[float, ...]:
    """Check ``key`` and turn ``values`` into numbers in the TOML's units.

    Raises:
        InputError: unknown key, unparsable value, or a value the TOML would reject
            (e.g. a stiffness <= 0), each naming the key.
    """
    base = get_value(car, key)  # InputError naming an unknown key
    out = tuple(parse_value(v, base, key) for v in values)
    for v in out:
        apply_override(car, key, v)  # InputError "<key>: must be > 0, got ..."
    if not out:
        raise InputError(f"{key}: no values to vary")
    return out


def _as_vary_list(vary) -> list[Vary]:
    if isinstance(vary, Vary | str):
        vary = [vary]
    out = []
    for item in vary:
        if isinstance(item, Vary):
            out.append(item)
        elif isinstance(item, str):
            out.append(parse_vary(item))
        else:
            key, values = item
            if isinstance(values, str | int | float):
                values = [values]
            out.append(Vary(str(key), tuple(values)))
    keys = [v.key for v in out]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise InputError(f"{sorted(dup)[0]}: varied twice (give all its values in one --vary)")
    return out


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def variant_cars(
    car: CarParameters, vary
) -> tuple[list[CarParameters], list[str], dict[str, np.ndarray]]:
    """The variants of a study: ``(cars, labels, values)``.

    ``values[key]`` is the (N,) array of each key's value per variant (TOML units).
    The baseline comes first; then the cartesian product of the listed values.
    """
    vlist = _as_vary_list(vary)
    resolved = [(v.key, v.resolve(car)) for v in vlist]
    base = {k: get_value(car, k) for k, _ in resolved}
    cars = [car]
    labels = ["baseline"]
    rows = [dict(base)]
    for combo in itertools.product(*(vals for _, vals in resolved)):
        c = car
        parts = []
        row = {}
        for (key, _), v in zip(resolved, combo, strict=True):
            c = apply_override(c, key, v)
            rel = (v / base[key] - 1.0) * 100.0 if base[key] else math.nan
            parts.append(f"{key}={_fmt(v)} ({rel:+.4g}%)")
            row[key] = v
        label = ", ".join(parts)
        check_plausible(c, f"variant {label}")  # a unit slip in a --vary value
        cars.append(c)
        labels.append(label)
        rows.append(row)
    values = {k: np.array([r[k] for r in rows]) for k, _ in resolved}
    return cars, labels, values


# ----------------------------------------------------------------------------- grids


def default_frequency_grid(n: int = 1200) -> np.ndarray:
    """0.1 to 100 Hz, log-spaced (the paper's Bode range goes to 100 Hz)."""
    return np.geomspace(0.1, 100.0, n)


def default_time_grid(duration_s: float = 3.0, dt_s: float = 0.002) -> np.ndarray:
    """0 to 3 s in 2 ms steps (the paper's step plots show 2 s)."""
    return np.arange(int(round(duration_s / dt_s)) + 1) * dt_s


# ----------------------------------------------------------------------------- kernel


def _param_arrays(cars: Sequence[CarParameters]) -> np.ndarray:
    """(N, 7, 4) SI per-corner parameters in :func:`chain_matrices` order."""
    return np.stack([np.stack(c.corner_arrays()) for c in cars])


def _one_variant(body, weights, p, i, s, t):
    """Everything about G_ii of one variant (traced; see module docstring)."""
    A, B, C, Dg = chain_matrices(body, *(p[k] for k in range(7)))
    d = Dg[i, i]  # nonzero only with a static compliance on a corner with unchanged damping
    b = jax.lax.dynamic_index_in_dim(B, i, axis=1, keepdims=False)
    c = jax.lax.dynamic_index_in_dim(C, i, axis=0, keepdims=False)
    lam, V = jnp.linalg.eig(A)
    cv = c.astype(complex) @ V
    wb = jnp.linalg.solve(V, b.astype(complex))
    r = cv * wb
    H = jnp.sum(r[None, :] / (s[:, None] - lam[None, :]), axis=1) + d
    y = jnp.real(jnp.sum((r / lam)[None, :] * (jnp.exp(t[:, None] * lam[None, :]) - 1.0), axis=1))
    y = y + d
    dc = d - c @ jnp.linalg.solve(A, b)
    score = wheel_hop_scores(lam, V, C, weights, p[4], i)  # gqcar.hop: the full-order hop
    return H, y, dc, lam, score, A, b, c


def _one_variant_np(body, weights, p, i, s, t):
    """:func:`_one_variant` in numpy on :func:`gqcar.chain.chain_matrices`' compiled program
    (the one :func:`gqcar.chain.ground_to_body` runs), for a study of a few variants."""
    from gqcar.chain import _chain_jit

    A, B, C, Dg = (np.asarray(m) for m in _chain_jit(body, *(p[k] for k in range(7))))
    d = Dg[i, i]
    b, c = B[:, i], C[i]
    lam, V = np.linalg.eig(A)
    r = (c.astype(complex) @ V) * np.linalg.solve(V, b.astype(complex))
    H = np.sum(r[None, :] / (s[:, None] - lam[None, :]), axis=1) + d
    y = np.real(np.sum((r / lam)[None, :] * (np.exp(t[:, None] * lam[None, :]) - 1.0), axis=1))
    dc = d - c @ np.linalg.solve(A, b)
    score = wheel_hop_scores(lam, V, C, weights, p[4], i)
    return H, y + d, dc, lam, score, A, b, c


@jax.jit
def _kernel(body, weights, params, i, s, t):
    # vmapped in groups of LANES inside a sequential lax.map: one wide vmap of the
    # eigen-decomposition over a whole chunk has been seen to hang XLA's CPU runtime
    return jax.lax.map(lambda p: _one_variant(body, weights, p, i, s, t), params, batch_size=LANES)


# ----------------------------------------------------------------------------- features


def _peaks(freq_hz: np.ndarray, mag: np.ndarray, n_peaks: int) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n_peaks`` largest local maxima of each row of ``mag``, sorted by frequency.

    Each is refined by a parabola through log|G| over log f at the three grid
    points around it.  NaN where fewer maxima exist.
    """
    N = mag.shape[0]
    lf = np.log(freq_hz)
    lm = np.log(np.maximum(mag, 1e-300))
    is_max = (lm[:, 1:-1] > lm[:, :-2]) & (lm[:, 1:-1] >= lm[:, 2:])
    hz = np.full((N, n_peaks), np.nan)
    pk = np.full((N, n_peaks), np.nan)
    for v in range(N):
        idx = np.flatnonzero(is_max[v]) + 1
        if idx.size == 0:
            continue
        idx = idx[np.argsort(mag[v, idx])[::-1][:n_peaks]]
        idx = np.sort(idx)
        y0, y1, y2 = lm[v, idx - 1], lm[v, idx], lm[v, idx + 1]
        h = lf[idx + 1] - lf[idx]  # log-uniform grid: equal spacing either side
        den = y0 - 2.0 * y1 + y2
        off = np.where(den < 0.0, 0.5 * (y0 - y2) / np.where(den < 0, den, -1.0), 0.0)
        off = np.clip(off, -1.0, 1.0)
        hz[v, : idx.size] = np.exp(lf[idx] + off * h)
        pk[v, : idx.size] = np.exp(y1 - 0.25 * (y0 - y2) * off)
    return hz, pk


def _step_features(t: np.ndarray, y: np.ndarray, y_ss: np.ndarray):
    """Overshoot (% of |y_ss|) and 2 % settling time (s; NaN when not settled in ``t``)."""
    scale = np.abs(y_ss)[:, None]
    sgn = np.sign(y_ss)[:, None]
    overshoot = np.maximum(np.max(sgn * (y - y_ss[:, None]), axis=1), 0.0) / scale[:, 0] * 100.0
    outside = np.abs(y - y_ss[:, None]) > SETTLING_BAND * scale
    last = np.where(outside.any(axis=1), t.size - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    settle = np.where(last < 0, 0.0, t[np.minimum(last + 1, t.size - 1)])
    settle = np.where(last >= t.size - 1, np.nan, settle)
    return overshoot, settle


# ----------------------------------------------------------------------------- result


@dataclass(frozen=True, eq=False)
class StudyResult:
    """Outcome of :func:`run_study`; arrays have the variants along axis 0 (N variants).

    Attributes:
        labels: (N,) variant names, ``"baseline"`` first.
        values: key -> (N,) value of each varied key per variant (TOML units).
        cars: the N :class:`CarParameters`.
        wheel: the corner i of ``G_ii``.
        order: reduced-model order used for ``wheel_hop_reduced_hz``.
        freq_hz: (F,) frequency grid; ``response``: (N, F) complex ``G_ii(j 2 pi f)`` (m/m).
        t_s: (T,) time grid; ``step``: (N, T) unit-step response (m/m).
        dc_gain: (N,) steady state of the step (m/m).
        resonance_hz, peak_magnitude: (N, N_PEAKS) local maxima of |G_ii| (absolute, m/m),
            sorted by frequency, NaN-padded.
        overshoot_pct: (N,) ``(max y - y_ss) / |y_ss|`` in %; ``settling_time_s``: (N,) 2 %.
        wheel_hop_hz: (N,) from the full-order poles (module docstring).
        wheel_hop_reduced_hz: (N,) from the reduced model's poles, NaN when not reduced
            (``reduced_note`` says why) or when the reduced model keeps no wheel-hop pair.
        poles: (N, n) full-order poles of G (rad/s).
        timings_s: wall-clock seconds per phase (``"kernel"``, ``"features"``, ``"reduce"``,
            ``"ride"``).
        ride: the ride metrics of every variant (:class:`gqcar.ride.RideResult`, RMS only)
            when the study was run with a road, else None (module docstring).
    """

    labels: list[str]
    values: dict[str, np.ndarray]
    cars: list[CarParameters]
    wheel: str
    order: int
    freq_hz: np.ndarray
    response: np.ndarray
    t_s: np.ndarray
    step: np.ndarray
    dc_gain: np.ndarray
    resonance_hz: np.ndarray
    peak_magnitude: np.ndarray
    overshoot_pct: np.ndarray
    settling_time_s: np.ndarray
    wheel_hop_hz: np.ndarray
    wheel_hop_reduced_hz: np.ndarray
    poles: np.ndarray
    timings_s: dict[str, float] = field(default_factory=dict)
    reduced_note: str = ""
    """Why ``wheel_hop_reduced_hz`` is empty (``""`` when it was computed)."""
    ride: RideResult | None = None

    def __len__(self) -> int:
        return len(self.labels)

    def ride_columns(self) -> dict[str, np.ndarray]:
        """The ride columns (name -> (N,) values; module docstring); ``{}`` without a road."""
        if self.ride is None:
            return {}
        cols = {
            f"static_tyre_load_N.{c}": self.ride.static_tyre_load_N[:, i]
            for i, c in enumerate(CORNERS)
        }
        cols.update(ride_columns(self.ride, "generalized"))
        cols.update(ride_columns(self.ride, "quarter_car"))
        return cols

    def columns(self) -> list[str]:
        cols = ["variant", *self.values]
        for k in range(self.resonance_hz.shape[1]):
            cols += [f"resonance_{k + 1}_hz", f"peak_{k + 1}_m_per_m"]
        return cols + [
            "overshoot_pct",
            "settling_time_s",
            "steady_state_m_per_m",
            "wheel_hop_hz",
            "wheel_hop_reduced_hz",
            *self.ride_columns(),
        ]

    def rows(self) -> list[dict]:
        """One dict per variant with the :meth:`columns` as keys."""
        out = []
        ride = self.ride_columns()
        for v in range(len(self)):
            row: dict = {"variant": self.labels[v]}
            for key, vals in self.values.items():
                row[key] = float(vals[v])
            for k in range(self.resonance_hz.shape[1]):
                row[f"resonance_{k + 1}_hz"] = float(self.resonance_hz[v, k])
                row[f"peak_{k + 1}_m_per_m"] = float(self.peak_magnitude[v, k])
            row["overshoot_pct"] = float(self.overshoot_pct[v])
            row["settling_time_s"] = float(self.settling_time_s[v])
            row["steady_state_m_per_m"] = float(self.dc_gain[v])
            row["wheel_hop_hz"] = float(self.wheel_hop_hz[v])
            row["wheel_hop_reduced_hz"] = float(self.wheel_hop_reduced_hz[v])
            for name, vals in ride.items():
                row[name] = float(vals[v])
            out.append(row)
        return out

    def to_csv(self) -> str:
        """The per-variant table as CSV text (header = :meth:`columns`; NaN written empty)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        cols = self.columns()
        w.writerow(cols)
        for row in self.rows():
            w.writerow(
                [
                    ""
                    if isinstance(row[c], float) and math.isnan(row[c])
                    else (f"{row[c]:.8g}" if isinstance(row[c], float) else row[c])
                    for c in cols
                ]
            )
        return buf.getvalue()

    def format_table(self, max_rows: int | None = 40) -> str:
        """A fixed-width table for the terminal (first ``max_rows`` variants)."""
        head = (
            f"{'#':>4}  "
            + "".join(f"{k.split('.')[-2][:10] + '.' + k.split('.')[-1]:>17}" for k in self.values)
            + "".join(
                f"{'f' + str(k + 1) + ' Hz':>8}{'|G|' + str(k + 1):>7}"
                for k in range(self.resonance_hz.shape[1])
            )
            + f"{'OS %':>7}{'Ts s':>7}{'y_ss':>8}{'hop Hz':>8}{'hop_r Hz':>9}"
            + "".join(f"{'a_w@' + f'{v:g}':>9}{'Fz@' + f'{v:g}':>8}" for v in self._ride_speeds())
        )
        lines = [
            f"G_{self.wheel}{self.wheel} study, {len(self)} variants "
            "(|G| absolute m/m; hop: full-order poles, hop_r: reduced order "
            f"{self.order})",
            head,
        ]
        n = len(self) if max_rows is None else min(len(self), max_rows)
        ride_worst = []
        if self.ride is not None:
            a = self.ride.rms["generalized"]["a_w_rms_mps2"].max(axis=2)
            r = self.ride.relative_tyre_load("generalized").max(axis=2)
            ride_worst = [(a[:, k], r[:, k]) for k in range(a.shape[1])]
        for v in range(n):
            s = f"{v:>4}  " + "".join(f"{vals[v]:>17.6g}" for vals in self.values.values())
            for k in range(self.resonance_hz.shape[1]):
                s += f"{self.resonance_hz[v, k]:>8.3f}{self.peak_magnitude[v, k]:>7.3f}"
            s += (
                f"{self.overshoot_pct[v]:>7.1f}{self.settling_time_s[v]:>7.3f}"
                f"{self.dc_gain[v]:>8.4f}{self.wheel_hop_hz[v]:>8.3f}"
                f"{self.wheel_hop_reduced_hz[v]:>9.3f}"
            )
            for a, r in ride_worst:
                s += f"{a[v]:>9.4f}{r[v]:>8.3f}"
            lines.append(s)
        if n < len(self):
            lines.append(f"... {len(self) - n} more variants (see the CSV)")
        if self.reduced_note:
            lines.append(f"hop_r: {self.reduced_note}")
        if self.ride is not None:
            rd = self.ride.road
            lines.append(
                f"a_w@v: W_k-weighted body acceleration RMS m/s^2, Fz@v: dynamic tyre load RMS / "
                f"static, worst corner, generalized model, at v m/s on ISO 8608 class "
                f"{rd.road_class} ({rd.coherence.value} tracks); every corner and the quarter "
                "car in the CSV"
            )
        return "\n".join(lines)

    def _ride_speeds(self) -> list[float]:
        return [] if self.ride is None else [float(v) for v in self.ride.speeds_mps]

    def ride_summary(self) -> dict | None:
        """``study.json``'s ``"ride"``: road, speeds, geometry, grid, units; None without a road."""
        if self.ride is None:
            return None
        r = self.ride
        return {
            "speeds_mps": r.speeds_mps.tolist(),
            "road": {
                "iso8608_class": r.road.road_class,
                "gd_n0_m3": r.road.gd_n0_m3,
                "n0_cycles_per_m": 0.1,
                "waviness": r.road.waviness,
                "coherence": r.road.coherence.value,
                "band_cycles_per_m": list(r.road.band_cycles_per_m),
            },
            "geometry": {"wheelbase_m": r.geometry.wheelbase_m, "track_m": r.geometry.track_m},
            "n_points": int(r.info.get("n_points", r.n_cycles_per_m.size)),
            "weighting": "ISO 2631-1 W_k",
            "models": ["generalized", "quarter_car"],
            "metrics": list(RIDE_COLUMN_METRICS),
            "column_names": {
                "generalized": "{metric}.{corner}.v{speed_mps}",
                "quarter_car": "quarter_car.{metric}.{corner}.v{speed_mps}",
                "worst_corner": "[quarter_car.]a_w_max_mps2.v{speed_mps}, "
                "[quarter_car.]tyre_load_rel_max.v{speed_mps}",
                "static": "static_tyre_load_N.{corner}",
            },
            "units": {
                "a_w_rms_mps2": "m/s^2",
                "a_w_max_mps2": "m/s^2",
                "tyre_load_rms_N": "N",
                "tyre_load_rel": "1 (dynamic RMS / static tyre load)",
                "tyre_load_rel_max": "1",
                "travel_rms_m": "m",
                "static_tyre_load_N": "N",
            },
            "quarter_car_sprung_mass_kg": {
                c: r.sprung_mass_kg[:, i].tolist() for i, c in enumerate(CORNERS)
            },
        }

    def to_dict(self) -> dict:
        """JSON-ready summary: the :meth:`rows` (NaN as null), wheel, order, ``reduced_note``."""
        rows = [
            {
                k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in r.items()
            }
            for r in self.rows()
        ]
        return {
            "wheel": self.wheel,
            "reduced_order": self.order,
            "n_variants": len(self),
            "reduced_note": self.reduced_note or None,
            "columns": self.columns(),
            "variants": rows,
            "ride": self.ride_summary(),
        }


# ----------------------------------------------------------------------------- driver


def _run_kernel(body, cars, i, freq_hz, t_s, progress):
    """:func:`_kernel` over chunks of :data:`CHUNK` variants: per chunk the outputs of
    :func:`_one_variant` (numpy), ``progress(done, N)`` after each when given."""
    N = len(cars)
    with numerics():
        body_j = tuple(None if m is None else jnp.asarray(m) for m in body)
        weights = jnp.asarray(body_energy_weights(body))
        P = _param_arrays(cars)
        s = jnp.asarray(2j * np.pi * freq_hz)
        tj = jnp.asarray(t_s)
        chunk = min(CHUNK, N)
        outs = []
        for start in range(0, N, chunk):
            block = P[start : start + chunk]
            n_real = block.shape[0]
            if n_real < chunk:  # pad: one compiled shape
                block = np.concatenate([block, np.repeat(block[-1:], chunk - n_real, axis=0)])
            res = _kernel(body_j, weights, jnp.asarray(block), i, s, tj)
            outs.append([np.asarray(x)[:n_real] for x in res])
            if progress is not None:
                progress(start + n_real, N)
    return outs


def run_study(
    model: ModalModel | BodyMatrices,
    car: CarParameters,
    vary,
    order: int = 6,
    wheel: str = "FL",
    progress: Progress | None = None,
    *,
    freq_hz: np.ndarray | None = None,
    t_s: np.ndarray | None = None,
    reduce: bool | str = "auto",
    band_hz: tuple[float, float] | None = DEFAULT_REDUCTION_BAND_HZ,
    n_peaks: int = N_PEAKS,
    road: RoadSpec | None = None,
    speeds_mps: Sequence[float] | float = (20.0,),
    ride_points: int | None = None,
) -> StudyResult:
    """Compute every variant of a parametric study together (module docstring).

    Args:
        model: the fitted modal model (or its :class:`~gqcar.chain.BodyMatrices`).
        car: the baseline car parameters.
        vary: list of ``(key, values)`` pairs, :class:`Vary` objects or ``"KEY=V1,V2"``
            strings; several keys give the cartesian product of their values.
        order: reduced-model order for ``wheel_hop_reduced_hz``.
        wheel: the corner of ``G_ii`` (FL, FR, RL, RR).
        progress: ``progress(done, total)`` with ``total`` the number of variants and
            ``done`` those finished: ``(0, N)`` first, then after each kernel chunk, or
            after each variant's reduction when there is one; e.g. to print to stderr.
        freq_hz, t_s: grids (defaults :func:`default_frequency_grid`,
            :func:`default_time_grid`; ``t_s`` must start at 0).
        reduce: ``True``, ``False`` or ``"auto"`` (<= :data:`REDUCE_AUTO_MAX` variants);
            when it is not computed, ``StudyResult.reduced_note`` says why.
        band_hz: the reduction's band, as :func:`gqcar.build.build` (default the same;
            None: the paper's plain balanced truncation).
        road: an ISO 8608 road (:class:`gqcar.ride.RoadSpec`): add the ride metrics of
            every variant at ``speeds_mps`` (m/s) on a grid of ``ride_points`` spatial
            frequencies (default :data:`gqcar.ride.metrics.DEFAULT_N_POINTS`); needs
            ``car.geometry`` and a :class:`ModalModel` (module docstring).  ``progress``
            then counts the variants whose ride metrics are done.

    Raises:
        InputError: unknown key, bad value, bad wheel, a road without the car's geometry.
        ValueError: the model cannot give a proper state-space chain (fit without constraints).
    """
    if wheel not in CORNERS:
        raise InputError(f"--wheel {wheel!r}: expected one of {', '.join(CORNERS)}")
    i = corner_index(wheel)
    if road is not None:
        if car.geometry is None:
            raise InputError(
                "geometry: the car has no [geometry] table (wheelbase_m, track_m), needed for "
                "the ride metrics of a study on a road"
            )
        if not isinstance(model, ModalModel):
            raise ValueError("the ride metrics need the ModalModel (its receptance), not matrices")
    cars, labels, values = variant_cars(car, vary)
    freq_hz = default_frequency_grid() if freq_hz is None else np.asarray(freq_hz, float)
    t_s = default_time_grid() if t_s is None else np.asarray(t_s, float)
    N = len(cars)
    if reduce not in (True, False, "auto"):
        raise ValueError(f"reduce must be True, False or 'auto', got {reduce!r}")
    do_reduce = (N <= REDUCE_AUTO_MAX) if reduce == "auto" else bool(reduce)
    if do_reduce:
        note = ""
    elif reduce == "auto":
        note = (
            f"not computed: {N} variants > {REDUCE_AUTO_MAX} (one balanced reduction each); "
            "ask for it with reduce=True (gqcar study --reduce)"
        )
    else:
        note = "not computed (reduce=False)"
    timings: dict[str, float] = {}
    # progress counts variants that are finished: after the last phase that runs
    # (kernel, each variant's reduction, ride chunks)
    last = "ride" if road is not None else ("reduce" if do_reduce else "kernel")
    if progress is not None:
        progress(0, N)

    t0 = time.perf_counter()
    with numerics():
        body = model if isinstance(model, BodyMatrices) else body_state_space(model)
    if N <= NUMPY_MAX_VARIANTS:
        P, w, s = _param_arrays(cars), body_energy_weights(body), 2j * np.pi * freq_hz
        with numerics():
            per = [_one_variant_np(body, w, P[v], i, s, t_s) for v in range(N)]
        outs = [[np.stack(x) for x in zip(*per, strict=True)]]  # one "chunk"
        if progress is not None and last == "kernel":
            progress(N, N)
    else:
        outs = _run_kernel(body, cars, i, freq_hz, t_s, progress if last == "kernel" else None)
    H, y, dc, lam, score, A, b, c = (np.concatenate(parts) for parts in zip(*outs, strict=True))
    timings["kernel"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    hz, pk = _peaks(freq_hz, np.abs(H), n_peaks)
    overshoot, settle = _step_features(t_s, y, dc)
    best = np.argmax(score, axis=1)
    hop = np.abs(lam[np.arange(N), best]) / (2.0 * np.pi)
    timings["features"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    hop_r = np.full(N, np.nan)
    if do_reduce:
        with one_blas_thread():  # one small reduction each (gqcar.lti.threads)
            for v in range(N):
                g = StateSpace(A[v], b[v][:, None], c[v][None, :], np.zeros((1, 1)))
                try:
                    modes = modes_of(balred(g, order, band_hz=band_hz).reduced.poles())
                    hop_r[v] = wheel_hop_mode(
                        modes, QuarterCar.from_car(cars[v], wheel).wheel_hop_eq27_hz()
                    ).frequency_hz
                except ValueError:
                    pass  # no wheel-hop pair in the reduced model: NaN
                if progress is not None and last == "reduce":
                    progress(v + 1, N)
    timings["reduce"] = time.perf_counter() - t2
    missing = int(np.sum(np.isnan(hop_r))) if do_reduce else 0
    if missing:
        note = (
            f"{missing} of {N} variants: the order-{order} reduced model has no wheel-hop pair "
            "or could not be reduced to that order (raise the order)"
        )
    ride = None
    if road is not None:
        t3 = time.perf_counter()
        ride = ride_variants(
            model,
            cars,
            speeds_mps,
            road,
            n_points=ride_points,
            progress=progress if last == "ride" else None,
        )
        timings["ride"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0

    return StudyResult(
        labels=labels,
        values=values,
        cars=cars,
        wheel=wheel,
        order=int(order),
        freq_hz=freq_hz,
        response=H,
        t_s=t_s,
        step=y,
        dc_gain=dc,
        resonance_hz=hz,
        peak_magnitude=pk,
        overshoot_pct=overshoot,
        settling_time_s=settle,
        wheel_hop_hz=hop,
        wheel_hop_reduced_hz=hop_r,
        poles=lam,
        timings_s=timings,
        reduced_note=note,
        ride=ride,
    )
