"""Step tests -> shared-pole exponential fit -> :class:`~gqcar.modal.ModalModel` (sections 4-5, 9).

:func:`fit_step_tests` is the bridge between the car's data and :mod:`expfit`,
which knows nothing of cars.  Each (test, point) pair is one channel, the
displacement of ``point`` per newton of step force at ``test`` (eq. 1); all
channels share ``(sigma_k, omega_k)`` (eq. 5).  Tests on the same time grid
form one expfit block (one basis ``Q`` of eq. 4); tests on different grids are
separate blocks that still share the poles.

Physical constraints (on by default, ``constraints=True``):

* ``x(0) = 0`` and ``x'(0) = 0`` on every channel: a step *force* on a
  mechanical system (eq. 8) moves no point instantly and gives it no initial
  velocity, so its receptance H(s) has relative degree two (see
  :mod:`gqcar.receptance`);
* reciprocity ``H_ij = H_ji`` (eq. 11): channel (test i, point j) and
  channel (test j, point i) share one coefficient row;
* FL and RL only (section 9): lateral symmetry and reciprocity tie
  (FL test, point RL) with (RL test, point FL) and (FL test, point RR) with
  (RL test, point FR); the full 4x4 model follows from
  :func:`gqcar.receptance.assemble_from_half`.

When to use which -- the truncation trade-off
---------------------------------------------
Modes left out of the model still contribute to ``x(0)`` and ``x'(0)``.  The
true step response has both zero only as a sum over *all* modes, so imposing
both on too few pairs forces the kept pairs to absorb the truncated modes'
share, which biases their decay rates.  Measured on the reference vehicle
(:func:`gqcar.reference.fox_like`, noise-free, the paper's T = 0.02 s, 1.5 s;
relative error of sigma / omega of the three body modes):

==========================  ==================  ==================  ==================
setting                     roll                heave               pitch
==========================  ==================  ==================  ==================
j = 3, no constraints       -0.09 % / +0.07 %   +0.65 % / +0.01 %   +0.04 % / -0.01 %
j = 3, x(0) = x'(0) = 0     +0.22 % / +0.04 %   +1.27 % / +0.06 %   +0.12 % / -0.01 %
auto (j = 5), constrained   +0.18 % / +0.00 %   +0.12 % / +0.03 %   +0.01 % / +0.00 %
==========================  ==================  ==================  ==================

(the frame torsion mode at 18.5 Hz is the fourth pair that auto adds; the
fifth absorbs the 50-55 Hz frame modes aliased at T = 0.02 s).  Hence:

* **default -- automatic order with the constraints**: the order grows until
  the residual is noise (BIC, :mod:`expfit.order`), so the modes that carry
  the initial displacement and velocity are in the model and the constraints
  cost nothing; the identified H(s) is then a proper receptance (relative
  degree two), which the chain H -> Hn -> G needs;
* **a fixed low order** (the paper's j = 3, e.g. to reproduce Table 1): use
  ``constraints=False`` (``--no-constraints``); the constant term and the free
  initial values absorb what the truncated modes do at t = 0.  With the
  constraints at a fixed low order the report prints a note.  On the
  reference car the bias is about 1 %; on a car whose frame modes carry more
  of the early response it exceeds 10 % (shift of the pitch/roll pair).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

import expfit
from expfit import FitResult
from expfit.result import order_selection_lines
from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.modal import ModalModel
from gqcar.receptance import assemble_from_half
from gqcar.steptests import StepTests

__all__ = ["Identified", "fit_step_tests", "LOW_ORDER_CONSTRAINED"]

LOW_ORDER_CONSTRAINED = 3
"""A constrained fit with at most this many pairs gets the truncation note in its report."""

_MIRROR = {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL"}


@dataclass(frozen=True, eq=False)
class Identified:
    """A step-test fit in car terms.

    Attributes:
        model: the full 4x4 :class:`ModalModel` (for FL+RL input completed by
            lateral symmetry and reciprocity, section 9).
        fit: the expfit result; channel ``c`` is ``channel_labels[c]``.
        tests: the step tests that were fitted.
        channel_labels: ``"FL->RR"`` (test -> point) per fit channel.
        constraints: the constraints used (x(0), x'(0), reciprocity, symmetry, ties).
        notes: advice about the constraints/order (also printed by :meth:`report`).
    """

    model: ModalModel
    fit: FitResult
    tests: StepTests
    channel_labels: tuple[str, ...]
    constraints: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self.fit.warnings)

    def channel(self, test: str, point: str) -> int:
        """Fit channel index of the response at ``point`` to a step at ``test``."""
        return self.channel_labels.index(f"{test}->{point}")

    def nrmse_grid(self) -> np.ndarray:
        """(4, 4) NRMSE [test, point]; NaN for tests not given."""
        grid = np.full((4, 4), np.nan)
        for c, label in enumerate(self.channel_labels):
            e, p = label.split("->")
            grid[CORNERS.index(e), CORNERS.index(p)] = self.fit.nrmse[c]
        return grid

    def report(self) -> str:
        """A readable table: pairs with standard errors, NRMSE per test/channel, warnings."""
        f = self.fit
        c = self.constraints
        cons = []
        if c.get("zero_initial_displacement"):
            cons.append("x(0)=0")
        if c.get("zero_initial_velocity"):
            cons.append("x'(0)=0")
        if c.get("reciprocity"):
            cons.append("reciprocity")
        if c.get("lateral_symmetry"):
            cons.append("lateral symmetry")
        grids = sorted({(t.dt_s, t.time_s.size) for t in self.tests})
        lines = [
            f"gqcar fit: {len(self.tests)} test(s) ({', '.join(self.tests.excited)}), "
            f"{f.n_channels} channels, {f.n_observations} samples, "
            + "; ".join(f"T = {dt:g} s x {n}" for dt, n in grids),
            f"  {f.n_pairs} pair(s){' (auto)' if f.order_selection else ''}; constraints: "
            + (", ".join(cons) if cons else "none"),
            f"  {'k':>2} {'sigma [1/s]':>19} {'omega [rad/s]':>21} {'f_n [Hz]':>17} {'zeta':>17}",
        ]
        for k in range(f.n_pairs):
            lines.append(
                f"  {k + 1:>2} {f.sigma[k]:>9.4f} ± {f.sigma_se[k]:<7.2g} "
                f"{f.omega[k]:>10.4f} ± {f.omega_se[k]:<8.2g} "
                f"{f.frequency_hz[k]:>8.4f} ± {f.frequency_hz_se[k]:<6.2g} "
                f"{f.damping_ratio[k]:>8.4f} ± {f.damping_ratio_se[k]:<6.2g}"
            )
        lines.append("  NRMSE (RMS residual / range) per test (row) and point (column):")
        lines.append("    test " + "".join(f"{p:>10}" for p in CORNERS))
        grid = self.nrmse_grid()
        for i, e in enumerate(CORNERS):
            if e not in self.tests.excited:
                continue
            lines.append(f"    {e:<4} " + "".join(f"{v:>10.2e}" for v in grid[i]))
        lines += order_selection_lines(f.order_selection)
        s = f.solver
        lines.append(
            f"  solver: {s.get('method', '?')}, {s.get('iterations')} iterations; "
            f"{s.get('message')}"
        )
        for n in self.notes:
            lines.append(f"  NOTE: {n}")
        for w in f.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()

    def to_model_json(self) -> dict:
        """MODEL.json (CONTRACT section 4): :meth:`ModalModel.to_dict` plus the
        force normalisation, units, fit statistics, order selection, constraints,
        warnings and sources.  :meth:`ModalModel.from_dict` reads it back."""
        f = self.fit
        d = self.model.to_dict()
        per_test: dict = {}
        for c, label in enumerate(self.channel_labels):
            e, p = label.split("->")
            per_test.setdefault(e, {"nrmse": {}, "r2": {}})
            per_test[e]["nrmse"][p] = float(f.nrmse[c])
            per_test[e]["r2"][p] = float(f.r2[c])
        d["units"] = {
            **d["units"],
            "force_N": "N",
            "frequency_hz": "Hz",
            "damping_ratio": "1",
            "input_displacement": "mm (CSV), fitted in m per N of step force",
        }
        d["n_pairs"] = f.n_pairs
        d["force_N"] = {t.excited: float(t.force_N) for t in self.tests}
        d["force_normalisation"] = (
            "each test's responses are divided by its step force force_N (mean force "
            "after the step); coefficients are per newton"
        )
        d["tests"] = {
            t.excited: {
                "source": t.source,
                "dt_s": t.dt_s,
                "n_samples": int(t.time_s.size),
                "duration_s": float(t.time_s[-1]),
                "force_N": float(t.force_N),
            }
            for t in self.tests
        }
        d["channels"] = list(self.channel_labels)
        d["statistics"] = {
            "per_test": per_test,
            "sigma_se": f.sigma_se.tolist(),
            "omega_se": f.omega_se.tolist(),
            "frequency_hz": f.frequency_hz.tolist(),
            "frequency_hz_se": f.frequency_hz_se.tolist(),
            "damping_ratio": f.damping_ratio.tolist(),
            "damping_ratio_se": f.damping_ratio_se.tolist(),
            "noise_std_m_per_N": float(f.noise_std),
            "cost": float(f.cost),
            "n_observations": int(f.n_observations),
            "n_parameters": int(f.n_parameters),
            "max_nrmse": float(np.max(f.nrmse)),
            "min_r2": float(np.min(f.r2)),
        }
        d["frequency_hz"] = f.frequency_hz.tolist()
        d["frequency_hz_se"] = f.frequency_hz_se.tolist()
        d["damping_ratio"] = f.damping_ratio.tolist()
        d["damping_ratio_se"] = f.damping_ratio_se.tolist()
        d["sigma_se"] = f.sigma_se.tolist()
        d["omega_se"] = f.omega_se.tolist()
        d["order_selection"] = [_jsonable(r) for r in f.order_selection]
        d["constraints"] = _jsonable(self.constraints)
        d["solver"] = _jsonable(f.solver)
        d["warnings"] = list(f.warnings)
        d["notes"] = list(self.notes)
        d["sources"] = sorted({t.source for t in self.tests})
        return d


def _jsonable(v):
    """Plain JSON values (NaN/inf -> None, numpy scalars -> Python)."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    return v


def _merge_groups(pairs: Sequence[Sequence[int]]) -> list[list[int]]:
    """Union of overlapping tie pairs (expfit needs each channel in one group at most)."""
    parent: dict[int, int] = {}

    def find(a: int) -> int:
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for g in pairs:
        for c in g[1:]:
            parent[find(c)] = find(g[0])
    groups: dict[int, list[int]] = {}
    for c in parent:
        groups.setdefault(find(c), []).append(c)
    return sorted(sorted(g) for g in groups.values() if len(g) > 1)


def _check_order(n_pairs) -> int | str:
    if isinstance(n_pairs, str):
        if n_pairs == "auto":
            return n_pairs
        raise InputError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
    if isinstance(n_pairs, bool) or not isinstance(n_pairs, int | np.integer) or n_pairs < 1:
        raise InputError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
    return int(n_pairs)


def fit_step_tests(
    tests: StepTests,
    n_pairs: int | str = "auto",
    *,
    constraints: bool = True,
    zero_initial_displacement: bool | None = None,
    zero_initial_velocity: bool | None = None,
    reciprocity: bool = True,
    lateral_symmetry: bool | None = None,
    max_pairs: int = 8,
) -> Identified:
    """Fit shared decay rates and frequencies to step tests (eq. 1-5) and build H's model.

    Args:
        tests: four tests (FL, FR, RL, RR) or FL and RL only.
        n_pairs: number j of pairs, or ``"auto"`` (default; BIC, see
            :mod:`expfit.order`), which is the recommended setting with the
            constraints (module docstring).
        constraints: default for both ``zero_initial_*`` flags.
        zero_initial_displacement, zero_initial_velocity: x(0) = 0 / x'(0) = 0
            on every channel (None: ``constraints``).
        reciprocity: tie H_ij = H_ji (eq. 11) where both tests exist.
        lateral_symmetry: tie mirrored channels (FL<->FR, RL<->RR).  None: only
            for FL+RL input, where it is required to build the 4x4 model.
        max_pairs: largest order tried by ``"auto"``.

    Returns:
        :class:`Identified`.

    Raises:
        InputError: bad order, or a test set that is neither four tests nor FL+RL.
    """
    n_pairs = _check_order(n_pairs)
    zd = constraints if zero_initial_displacement is None else bool(zero_initial_displacement)
    zv = constraints if zero_initial_velocity is None else bool(zero_initial_velocity)
    excited = tests.excited
    half = tests.is_half
    if excited != CORNERS and not half:
        raise InputError(
            f"tests for {', '.join(excited)} given; need all four ({', '.join(CORNERS)}) "
            "or only FL and RL"
        )
    if lateral_symmetry is None:
        lateral_symmetry = half
    if half and not lateral_symmetry:
        raise InputError("FL and RL tests alone need lateral_symmetry=True to build the 4x4 model")

    # Channels: one per (test, point); tests on one grid share one block (one basis Q).
    grids: dict[tuple[float, int], list] = {}
    for t in tests:
        grids.setdefault((round(t.dt_s, 15), t.time_s.size), []).append(t)
    chan: dict[tuple[str, str], int] = {}
    labels: list[str] = []
    t_blocks, y_blocks = [], []
    for group in grids.values():
        t_blocks.append(np.asarray(group[0].time_s, float))
        y_blocks.append(np.concatenate([np.asarray(g.receptance_m_per_N, float) for g in group]))
        for g in group:
            for p in CORNERS:
                chan[(g.excited, p)] = len(labels)
                labels.append(f"{g.excited}->{p}")

    ties: list[list[int]] = []
    if reciprocity:
        for i, a in enumerate(excited):
            for b in excited[i + 1 :]:
                ties.append([chan[(a, b)], chan[(b, a)]])
    if lateral_symmetry:
        for (e, p), c in chan.items():
            mirror = (_MIRROR[e], _MIRROR[p])
            if mirror in chan:
                ties.append([c, chan[mirror]])
        if half and reciprocity:
            # H_{RL,FR} = H_{FR,RL} (reciprocity) = H_{FL,RR} (mirror): section 9, footnote 12
            ties.append([chan[("FL", "RR")], chan[("RL", "FR")]])
    tie_groups = _merge_groups(ties)

    single = len(t_blocks) == 1
    result = expfit.fit(
        t_blocks[0] if single else t_blocks,
        y_blocks[0] if single else y_blocks,
        n_pairs=n_pairs,
        zero_initial_displacement=zd,
        zero_initial_velocity=zv,
        tie_groups=tie_groups,
        max_pairs=max_pairs,
    )

    R = np.asarray(result.coefficients, float)
    info = {
        "n_pairs_requested": n_pairs,
        "order_selection": result.info.get("order_selection", ""),
        "sources": sorted({t.source for t in tests}),
    }
    if half:
        model = assemble_from_half(
            result.sigma,
            result.omega,
            np.stack([R[chan[("FL", p)]] for p in CORNERS]),
            np.stack([R[chan[("RL", p)]] for p in CORNERS]),
            zero_initial_displacement=zd,
            zero_initial_velocity=zv,
            info=info,
        )
    else:
        coef = np.empty((4, 4, R.shape[1]))
        for (e, p), c in chan.items():
            coef[CORNERS.index(e), CORNERS.index(p)] = R[c]
        model = ModalModel(
            sigma=np.asarray(result.sigma, float),
            omega=np.asarray(result.omega, float),
            coefficients_m_per_N=coef,
            zero_initial_displacement=zd,
            zero_initial_velocity=zv,
            info=info,
        )

    notes: list[str] = []
    if (zd or zv) and result.n_pairs <= LOW_ORDER_CONSTRAINED:
        which = " and ".join(n for n, on in (("x(0)=0", zd), ("x'(0)=0", zv)) if on)
        notes.append(
            f"{which} imposed with only {result.n_pairs} pair(s): modes left out of the model "
            "still contribute to x(0) and x'(0), so the constraints bias the kept pairs "
            "(on the reference car j=3 shifts the heave decay rate by ~1%, on stiffer-coupled "
            "frames >10%); use --pairs auto (more pairs) or --no-constraints for a fixed low order"
        )
    cons = {
        "zero_initial_displacement": zd,
        "zero_initial_velocity": zv,
        "reciprocity": bool(reciprocity),
        "lateral_symmetry": bool(lateral_symmetry),
        "tie_groups": [[labels[c] for c in g] for g in tie_groups],
    }
    return Identified(
        model=model,
        fit=result,
        tests=tests,
        channel_labels=tuple(labels),
        constraints=cons,
        notes=tuple(notes),
    )
