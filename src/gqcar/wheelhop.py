"""Wheel hop against unsprung mass: the paper's Table 4 and Figure 15 (section 10.2).

For the unsprung mass of one axle at 75, 100 and 125 % of the baseline, side by side:

* ``eq27_hz`` -- the quarter-car estimate of eq. (27), sprung mass held still:
  ``sqrt((K_t + K_s) / M_u) / 2 pi`` with the *new* suspension stiffness;
* ``reduced_hz`` -- the wheel-hop pole of the reduced model G_red of G_ii
  (:func:`gqcar.build.build`: balred 'MatchDC', the pole pair nearest eq. (27));
* ``full_order_hz`` -- the wheel-hop pole of the full-order G (the pole with the
  largest unsprung participation at the wheel, :mod:`gqcar.study`), taken from a study
  the caller has run already when it holds that car (``study=``, e.g. the Figure 15
  study of ``gqcar demo``), else from a study of the table's masses;
* ``reference_hz`` -- the reference vehicle's exact wheel-hop frequency
  (:meth:`gqcar.reference.ReferenceVehicle.wheel_hop_hz`), when a reference is given;
* ``paper_*`` -- the paper's Table 4 (its Adams car, not our reference vehicle),
  for the 75/100/125 % rows of the paper's baseline.

All frequencies are undamped natural frequencies ``|lambda| / 2 pi`` in Hz.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gqcar.build import BuildFlag, build
from gqcar.corners import FRONT_REAR, corner_index
from gqcar.io.car_toml import apply_override, get_value
from gqcar.modal import ModalModel
from gqcar.params import CarParameters
from gqcar.quarter_car import QuarterCar
from gqcar.study import StudyResult, run_study

SCALES = (0.75, 1.0, 1.25)
"""Table 4: 75, 100 and 125 % of the baseline unsprung mass."""

PAPER_TABLE_4 = {0.75: (14.3, 13.2), 1.0: (12.4, 11.8), 1.25: (11.1, 10.9)}
"""Table 4 of the paper: scale -> (eq. 27 Hz, from the poles of G_red Hz)."""


@dataclass(frozen=True)
class WheelHopRow:
    """One row of Table 4 (frequencies in Hz; NaN where not computed)."""

    scale: float
    unsprung_mass_kg: float
    eq27_hz: float
    reduced_hz: float
    full_order_hz: float
    reference_hz: float
    paper_eq27_hz: float
    paper_reduced_hz: float
    car: CarParameters
    notes: tuple[str, ...] = ()
    """Doubts from :attr:`gqcar.build.BuildResult.warnings` (e.g. G_red kept no hop pair)."""
    flags: frozenset[BuildFlag] = frozenset()
    """The same doubts as data (:attr:`gqcar.build.BuildResult.flags`): what code reads."""

    @property
    def hop_missing(self) -> bool:
        """G_red kept another mode instead of the hop (:attr:`BuildFlag.NO_HOP_PAIR`)."""
        return BuildFlag.NO_HOP_PAIR in self.flags


def wheel_hop_table(
    model: ModalModel,
    car: CarParameters,
    wheel: str = "FL",
    scales: Sequence[float] = SCALES,
    reference=None,
    order: int = 6,
    *,
    study: StudyResult | None = None,
) -> list[WheelHopRow]:
    """Table 4 for ``wheel``: the unsprung mass of its axle scaled by each of ``scales``.

    Args:
        model: the fitted modal model (constrained fit).
        car: the baseline car parameters.
        wheel: FL, FR, RL or RR; the mass of its axle (``unsprung.mass_kg.front`` for FL)
            is varied.
        scales: fractions of the baseline mass.
        reference: a :class:`gqcar.reference.ReferenceVehicle` for the exact column
            (e.g. :func:`gqcar.reference.fox_like`), or None.
        order: reduced-model order (the paper: 6).
        study: a :func:`gqcar.study.run_study` result of the same ``model`` at ``wheel``
            (e.g. the unsprung-mass study of Figure 15): its full-order hop is used for
            every car of the table it holds, so no second study runs for them.
    """
    key = f"unsprung.mass_kg.{FRONT_REAR[corner_index(wheel)]}"
    base = get_value(car, key)
    values = [base * s for s in scales]
    cars = [apply_override(car, key, m) for m in values]
    full_order = [_hop_in_study(study, wheel, c) for c in cars]
    missing = [k for k, hz in enumerate(full_order) if hz is None]
    if missing:
        # only the hop is read: a two-point time grid and no reductions
        extra = run_study(
            model,
            car,
            [(key, [values[k] for k in missing])],
            order=order,
            wheel=wheel,
            reduce=False,
            t_s=np.array([0.0, 1e-3]),
        )
        for v, k in enumerate(missing):
            full_order[k] = float(extra.wheel_hop_hz[v + 1])
    rows = []
    for s, m, c, hop_full in zip(scales, values, cars, full_order, strict=True):
        res = build(model, c, order=order, wheel=wheel)
        ref = reference.wheel_hop_hz(c, wheel) if reference is not None else float("nan")
        paper = PAPER_TABLE_4.get(round(float(s), 6), (float("nan"), float("nan")))
        rows.append(
            WheelHopRow(
                scale=float(s),
                unsprung_mass_kg=float(m),
                eq27_hz=QuarterCar.from_car(c, wheel).wheel_hop_eq27_hz(),
                reduced_hz=float(res.wheel_hop_hz),
                full_order_hz=float(hop_full),
                reference_hz=float(ref),
                paper_eq27_hz=paper[0],
                paper_reduced_hz=paper[1],
                car=c,
                notes=res.warnings,
                flags=res.flags,
            )
        )
    return rows


_SAME_CAR_RTOL = 1e-12
"""Two cars are one when their SI corner parameters agree to this (a percentage applied as
``x * 75 / 100`` or as ``x * 0.75`` differs in the last bit)."""


def _hop_in_study(study: StudyResult | None, wheel: str, car: CarParameters) -> float | None:
    """The full-order hop (Hz) of ``car`` at ``wheel`` from ``study``; None if it lacks it."""
    if study is None or study.wheel != wheel:
        return None
    want = np.stack(car.corner_arrays())
    for v, c in enumerate(study.cars):
        if np.allclose(np.stack(c.corner_arrays()), want, rtol=_SAME_CAR_RTOL, atol=0.0):
            return float(study.wheel_hop_hz[v])
    return None


def format_wheel_hop_table(rows: Sequence[WheelHopRow], wheel: str = "FL") -> str:
    """Table 4 as fixed-width text."""
    lines = [
        f"Wheel hop at {wheel} (Hz, undamped natural frequency)",
        f"{'M_u kg':>8} {'% base':>7} {'eq.(27)':>8} {'G_red':>8} {'full G':>8} "
        f"{'reference':>10} {'G_red/ref':>10}   {'paper (27)':>10} {'paper G_red':>11}",
    ]
    for r in rows:
        rel = (r.reduced_hz / r.reference_hz - 1.0) * 100.0
        lines.append(
            f"{r.unsprung_mass_kg:8.2f} {100 * r.scale:6.0f}% {r.eq27_hz:8.2f} {r.reduced_hz:8.2f} "
            f"{r.full_order_hz:8.2f} {r.reference_hz:10.2f} {rel:+9.1f}%   "
            f"{r.paper_eq27_hz:10.1f} {r.paper_reduced_hz:11.1f}" + ("  *" if r.hop_missing else "")
        )
    if any(r.hop_missing for r in rows):
        lines.append(
            "  * G_red kept another mode instead of the hop (no pole pair near eq. (27)): "
            "its value is not a wheel hop; raise the order"
        )
    return "\n".join(lines)
