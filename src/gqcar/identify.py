"""Step tests -> shared-pole fit to the measured force -> :class:`~gqcar.modal.ModalModel`.

:func:`fit_step_tests` is the bridge between the car's data and :mod:`expfit`,
which knows nothing of cars (sections 4-5, 9 of "A generalized quarter car
modelling approach with frame flexibility and other nonlocal effects").  Each
(test, point) pair is one channel: the displacement of ``point`` per newton of
the nominal step force of test ``e``; all channels share the poles
``p_k = -sigma_k + i omega_k`` (eq. 5).

Model of one channel (``input="measured"``, the default)::

    x_ep(t) = sum_k 2 Re(r_epk g_k(t)) + D_ep f_e(t) / F_e

with ``f_e`` the recorded force history of test ``e`` (its nominal step ``F_e``),
``g_k`` the exact response of ``1/(s - p_k)`` to ``f_e / F_e`` taken linear
between samples (first-order hold), ``g_k(0) = 0``.  Each test is one expfit
block (it has its own force history).  A test whose force is an ideal step
(constant to within its noise from the first sample,
:attr:`gqcar.steptests.StepTest.is_ideal_step`) is fitted to the ideal step
instead of its noisy record: feeding the force noise into the regressor only
adds errors in the variables.  ``input="step"`` treats every force as an ideal
step of size ``F_e`` (the paper's model, eq. 1); tests on one time grid then
share one block.

Terms and ties:

* **residual compliance** ``D`` (``static_term=True``, default): a static,
  symmetric compliance standing for every mode above the fitted band, so that
  ``H(s) = sum of modes + D``.  It replaces the old ``x(0) = 0`` on a truncated
  modal sum (which biased the kept pairs).  For an ideal step it is exactly the
  free constant of eq. (1).  ``static_term=False`` gives ``x(0) = 0`` by
  construction (``g_k(0) = 0``);
* **x'(0) = 0** (``zero_initial_velocity``): ``sum_k Re r_k = 0`` per channel,
  i.e. ``H - D`` of relative degree two.  Off by default
  (:data:`DEFAULT_ZERO_INITIAL_VELOCITY`): the modes above the band carry part of
  the initial velocity too, and imposing it on the kept pairs biases them --
  measured on the reference vehicle in ``data/README.md`` ("Choice of the
  defaults");
* **reciprocity** ``H_ij = H_ji`` (eq. 11): channel (test i, point j) and
  (test j, point i) share one coefficient row (residues and static term),
  across blocks;
* FL and RL only (section 9): lateral symmetry and reciprocity tie
  (FL test, point RL) with (RL test, point FL) and (FL test, point RR) with
  (RL test, point FR); the 4x4 model follows by mirroring.

* **rank-one residues** (``residues="rank_one"``, the default with reciprocity):
  per mode the residues of all channels are ``psi_k[p] psi_k[e]``, one complex
  mode shape per mode, the modal model of a reciprocal structure with distinct
  poles (:mod:`expfit.rank_one`); 8 real numbers per mode on four tests instead
  of 20, so the poles are not pulled by fitting noise.  The order is chosen
  with free residues, residual pairs keep them, and where the data reject
  rank one the free fit is kept (``FitFlag.RANK_ONE_REJECTED``, a note).

``constraints=False`` drops x'(0) = 0 and x(0) = 0 (the static term stays);
``reciprocity=False`` fits each recorded channel on its own coefficients.
``gqcar fit --no-constraints`` is both: every recorded channel on its own
coefficients, no x'(0) = 0 (for FL+RL input reciprocity and lateral symmetry
stay: the 4x4 model is built on them); the poles stay shared.  It checks the
data's reciprocity; it is not a better model.

The default order is automatic: BIC over 1..``max_pairs``, the search of
:mod:`expfit.order` with *residual pairs* admitted
(``residual_pairs=expfit.ResidualPairs.ADMIT``, :func:`expfit.residual_pairs`).
A pair at omega ~ 0, at omega ~ pi/T or beyond the resolvable decay is how a
sampled record shows the modes above the band (aliased frame modes, the
transient of the fast ones); expfit's default rule rejects every order with
such a pair, so the order would stop below them and the kept pairs absorb
their deterministic share.  Here such a pair is admitted when it is well
determined; BIC still prices it.  Residual pairs stay in the model (they are
part of the fitted H); ``model.info["residual_pairs"]`` lists them.  Measured
effect in ``data/README.md`` ("Peer benchmark", "Rig recordings").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

import expfit
from expfit import FitFlag, FitResult, ResidualPairs, ResidueModel, aliased_pairs, residual_pairs
from expfit.result import order_selection_lines
from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.modal import ModalModel
from gqcar.steptests import (
    FIRST_INTERVAL_RISE_FRACTION,
    INPUT_MODELS,
    SETTLED_FORCE_MODELS,
    StepTests,
    fit_input_history,
)
from gqcar.uncertainty import model_covariance

__all__ = [
    "DEFAULT_ZERO_INITIAL_VELOCITY",
    "INPUT_MODELS",
    "SETTLED_FORCE_MODELS",
    "Identified",
    "LOW_ORDER_CONSTRAINED",
    "RESIDUE_MODELS",
    "fit_step_tests",
]


DEFAULT_ZERO_INITIAL_VELOCITY = False
"""Default of x'(0) = 0 (see the module docstring and ``data/README.md``)."""

LOW_ORDER_CONSTRAINED = 3
"""A fit with x'(0) = 0 or x(0) = 0 and at most this many pairs gets the truncation note."""

RESIDUE_MODELS = tuple(m.value for m in ResidueModel)
"""``fit_step_tests(residues=...)``, ``gqcar fit --residues``: ``"rank_one"`` (the default
with reciprocity: per mode the residues of all channels are psi psi^T of one mode shape,
:mod:`expfit.rank_one`) or ``"free"`` (every coefficient row its own residue)."""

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
        constraints: the model options used: input, static_term, x(0), x'(0),
            reciprocity, lateral symmetry, tie groups.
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
        if c.get("static_term"):
            cons.append("residual compliance D")
        if c.get("zero_initial_displacement"):
            cons.append("x(0)=0")
        if c.get("zero_initial_velocity"):
            cons.append("x'(0)=0")
        if c.get("reciprocity"):
            cons.append("reciprocity")
        if c.get("lateral_symmetry"):
            cons.append("lateral symmetry")
        if c.get("residues") == ResidueModel.RANK_ONE.value:
            cons.append("rank-one residues (psi psi^T per mode)")
        grids = sorted({(t.dt_s, t.time_s.size) for t in self.tests})
        lines = [
            f"gqcar fit: {len(self.tests)} test(s) ({', '.join(self.tests.excited)}), "
            f"{f.n_channels} channels, {f.n_observations} samples, "
            + "; ".join(f"T = {dt:g} s x {n}" for dt, n in grids),
            f"  {f.n_pairs} pair(s){' (auto)' if f.order_selection else ''}; constraints: "
            + (", ".join(cons) if cons else "none"),
            f"  {'k':>2} {'sigma [1/s]':>19} {'omega [rad/s]':>21} {'f_n [Hz]':>17} {'zeta':>17}",
        ]
        resid = residual_pairs(f)
        for k in range(f.n_pairs):
            lines.append(
                f"  {k + 1:>2} {f.sigma[k]:>9.4f} ± {f.sigma_se[k]:<7.2g} "
                f"{f.omega[k]:>10.4f} ± {f.omega_se[k]:<8.2g} "
                f"{f.frequency_hz[k]:>8.4f} ± {f.frequency_hz_se[k]:<6.2g} "
                f"{f.damping_ratio[k]:>8.4f} ± {f.damping_ratio_se[k]:<6.2g}"
                + ("  residual pair (modes above the band)" if resid[k] else "")
            )
        lines.append(f"  input: {self.input_description()}")
        lines.append(
            "  force per test: step [N], rise 10-90 % [ms], overshoot [%], drift [%], "
            "noise [N], input model"
        )
        for t in self.tests:
            fs = t.force_stats
            lines.append(
                f"    {t.excited:<4} {fs.step_N:>10.2f} {1e3 * fs.rise_time_s:>7.2f} "
                f"{fs.overshoot_pct:>7.2f} {fs.drift_pct:>7.2f} {fs.noise_N:>8.3g}   "
                f"{self.input_models[t.excited]}"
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

    @property
    def input_models(self) -> dict[str, str]:
        """Per test: ``"measured"`` (its force history) or ``"step"`` (an ideal step)."""
        return dict(self.model.info.get("input_model", {}))

    def input_description(self) -> str:
        """One line: which input model each test was fitted with."""
        m = self.input_models
        parts = []
        for kind, text in (
            ("measured", "measured force history (first-order hold)"),
            ("step", "ideal step of the nominal force"),
        ):
            which = [e for e, k in m.items() if k == kind]
            if which:
                parts.append(f"{text}: {', '.join(which)}")
        return f"{self.constraints.get('input', '?')} -- " + "; ".join(parts)

    def to_model_json(self) -> dict:
        """MODEL.json (``docs/formats.md``): :meth:`ModalModel.to_dict` plus the
        force normalisation, the input model and each test's force statistics
        (rise time, overshoot, drift), units, fit statistics, order selection,
        constraints, warnings and sources.  :meth:`ModalModel.from_dict` reads it back."""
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
            "input_displacement": "mm (CSV), fitted in m per N of nominal step force",
            "rise_time_s": "s",
            "overshoot_pct": "% of the step",
            "drift_pct": "% of the step over the record",
        }
        d["n_pairs"] = f.n_pairs
        d["force_N"] = {t.excited: float(t.step_force_N) for t in self.tests}
        d["force_normalisation"] = (
            "each test's responses and force history are divided by its nominal step "
            "force force_N (median of the settled force); residues and the static "
            "compliance are per newton"
        )
        d["input_model"] = {
            "option": self.constraints.get("input"),
            "per_test": self.input_models,
            "description": self.input_description(),
            "measured": "the recorded force history, linear between samples (first-order hold)",
            "step": "an ideal step of the nominal force from t = 0",
        }
        d["tests"] = {
            t.excited: {
                "source": t.source,
                "dt_s": t.dt_s,
                "n_samples": int(t.time_s.size),
                "duration_s": float(t.time_s[-1]),
                "force_N": float(t.step_force_N),
                "input_model": self.input_models.get(t.excited),
                "force": _jsonable(t.force_stats.to_dict()),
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
        d["covariance"] = self._covariance_json()
        return d

    def _covariance_json(self) -> dict | None:
        """The model's parameter covariance for ``gqcar build``'s standard errors.

        None (and the build then reports no uncertainty) where the fit has no
        usable covariance, e.g. a rank-deficient Jacobian above the size limit.
        """
        try:
            return model_covariance(self).to_dict()
        except (ValueError, np.linalg.LinAlgError):
            return None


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


def _full_from_half(rows: dict[str, np.ndarray]) -> np.ndarray:
    """The 4x4 [excited, point, ...] array from the FL and RL rows (section 9).

    Lateral symmetry and reciprocity, exactly as the paper's Matlab code
    (``H1`` = FL test, ``H3`` = RL test as columns of H): column H2 mirrors H1,
    H3 takes its FL, FR entries from the FL test's RL, RR channels, H4 mirrors H3.
    """
    fl, rl = rows["FL"], rows["RL"]
    out = np.empty((4, *fl.shape), dtype=fl.dtype)
    out[0] = fl
    out[1] = fl[_FR]
    out[2] = np.stack([fl[2], fl[3], rl[2], rl[3]])
    out[3] = out[2][_FR]
    return out


_FR = [1, 0, 3, 2]  # lateral mirror of the points: FL<->FR, RL<->RR


def fit_step_tests(
    tests: StepTests,
    n_pairs: int | str = "auto",
    *,
    input: str = "measured",
    static_term: bool | None = None,
    zero_initial_velocity: bool | None = None,
    constraints: bool = True,
    zero_initial_displacement: bool | None = None,
    reciprocity: bool = True,
    lateral_symmetry: bool | None = None,
    max_pairs: int = 8,
    settled_force: str = "trend",
    residues: str | None = None,
) -> Identified:
    """Fit shared poles, residues and a residual compliance to step tests (eq. 1-5, 11).

    Args:
        tests: four tests (FL, FR, RL, RR) or FL and RL only.
        n_pairs: number j of pairs, or ``"auto"`` (default; BIC with residual pairs
            admitted, :mod:`expfit.order`).
        input: ``"measured"`` (default): each test's recorded force history is the
            input (an ideal-step test is fitted to the ideal step); ``"step"``:
            every force is taken as an ideal step of its nominal size.
        static_term: the residual compliance D (default True; with
            ``zero_initial_displacement=True`` False).
        zero_initial_velocity: x'(0) = 0, i.e. ``sum_k Re r_k = 0`` per channel
            (default :data:`DEFAULT_ZERO_INITIAL_VELOCITY`; with
            ``constraints=False`` False).
        constraints: False: no x'(0) = 0 and no x(0) = 0 (the static term on);
            the paper's unconstrained model at a fixed order.
        zero_initial_displacement: True: no static term, x(0) = 0 by construction
            (the model of earlier versions with ``constraints=True``).
        reciprocity: tie H_ij = H_ji (eq. 11) where both tests exist (always for
            FL+RL, whose 4x4 model rests on it).
        lateral_symmetry: tie mirrored channels (FL<->FR, RL<->RR).  None: only
            for FL+RL input, where it is required to build the 4x4 model.
        max_pairs: largest order tried by ``"auto"``.
        settled_force: for a measured input, the force of the settled part (from
            :func:`~gqcar.steptests.line_start` on, where the residual about the line is
            white): ``"trend"`` (default) its least-squares straight line, the reader's sag
            model; ``"samples"`` the recorded samples (:data:`SETTLED_FORCE_MODELS`).
        residues: ``"rank_one"`` (the default where reciprocity holds and x'(0) is
            free): each mode's residues over the channels (test e, point p) are
            ``psi_k[p] psi_k[e]``, one complex mode shape per mode (the modal
            model of a reciprocal structure, :mod:`expfit.rank_one`); residual pairs
            keep free residues; where the data reject rank one the free fit is kept
            and a note says so.  ``"free"``: every coefficient row its own residues
            (the default with ``reciprocity=False`` or x'(0) = 0).

    Returns:
        :class:`Identified`.

    Raises:
        InputError: bad order or input model, contradicting options, or a test set
            that is neither four tests nor FL+RL.
    """
    n_pairs = _check_order(n_pairs)
    if n_pairs == "auto" and (
        isinstance(max_pairs, bool) or not isinstance(max_pairs, int) or max_pairs < 1
    ):
        raise InputError(f"max_pairs must be a positive integer, got {max_pairs!r}")
    if settled_force not in SETTLED_FORCE_MODELS:
        raise InputError(
            f"settled_force must be one of {', '.join(SETTLED_FORCE_MODELS)}, got {settled_force!r}"
        )
    if input not in INPUT_MODELS:
        raise InputError(f"input must be one of {', '.join(INPUT_MODELS)}, got {input!r}")
    if zero_initial_displacement and static_term:
        raise InputError(
            "zero_initial_displacement=True contradicts static_term=True (the static term is "
            "x(0)); give one of them"
        )
    if static_term is None:
        static_term = not bool(zero_initial_displacement)
    static_term = bool(static_term)
    zd = not static_term
    if zero_initial_velocity is None:
        zero_initial_velocity = DEFAULT_ZERO_INITIAL_VELOCITY if constraints else False
    zv = bool(zero_initial_velocity)
    excited = tests.excited
    half = tests.is_half
    if half:  # FL+RL alone: the 4x4 model is built on reciprocity (section 9)
        reciprocity = True
    if excited != CORNERS and not half:
        raise InputError(
            f"tests for {', '.join(excited)} given; need all four ({', '.join(CORNERS)}) "
            "or only FL and RL"
        )
    if residues is None:
        residues = "rank_one" if reciprocity and not zv else "free"
    if residues not in RESIDUE_MODELS:
        raise InputError(f"residues must be one of {', '.join(RESIDUE_MODELS)}, got {residues!r}")
    if residues == "rank_one" and (zv or not reciprocity):
        raise InputError(
            "residues='rank_one' needs reciprocity and a free x'(0) (psi psi^T is "
            "symmetric, and x'(0) = 0 is not linear in psi); use residues='free'"
        )
    if lateral_symmetry is None:
        lateral_symmetry = half
    if half and not lateral_symmetry:
        raise InputError("FL and RL tests alone need lateral_symmetry=True to build the 4x4 model")

    # Blocks.  Measured input: one block per test (its own force history), except that
    # ideal-step tests on one grid share a step block.  Step input: one block per grid.
    input_of = {
        t.excited: ("step" if input == "step" or t.is_ideal_step else "measured") for t in tests
    }
    groups: dict[tuple, list] = {}
    for t in tests:
        grid = (round(t.dt_s, 15), t.time_s.size)
        key = grid if input_of[t.excited] == "step" else (*grid, t.excited)
        groups.setdefault(key, []).append(t)
    chan: dict[tuple[str, str], int] = {}
    labels: list[str] = []
    t_blocks, y_blocks, u_blocks = [], [], []
    for key, group in groups.items():
        t_blocks.append(np.asarray(group[0].time_s, float))
        y_blocks.append(np.concatenate([np.asarray(g.receptance_m_per_N, float) for g in group]))
        if len(key) == 3:  # measured: the force per newton of nominal step
            g = group[0]
            u_blocks.append(fit_input_history(g, settled_force) / g.step_force_N)
        else:
            u_blocks.append(np.ones_like(t_blocks[-1]))
        for g in group:
            for p in CORNERS:
                chan[(g.excited, p)] = len(labels)
                labels.append(f"{g.excited}->{p}")
    any_measured = any(v == "measured" for v in input_of.values())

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
        if half:
            # H_{RL,FR} = H_{FR,RL} (reciprocity) = H_{FL,RR} (mirror): section 9, footnote 12
            ties.append([chan[("FL", "RR")], chan[("RL", "FR")]])
    tie_groups = _merge_groups(ties)

    single = len(t_blocks) == 1
    # channel (test e, point p): the response at p to the force at e
    points = [None] * len(labels)
    for (e, p), c in chan.items():
        points[c] = (CORNERS.index(p), CORNERS.index(e))

    result = expfit.fit(
        t_blocks[0] if single else t_blocks,
        y_blocks[0] if single else y_blocks,
        n_pairs=n_pairs,
        inputs=(u_blocks[0] if single else u_blocks) if any_measured else None,
        static_term=static_term,
        zero_initial_velocity=zv,
        tie_groups=tie_groups,
        max_pairs=max_pairs,
        residual_pairs=ResidualPairs.ADMIT,
        residues=residues,
        points=points,
    )

    r = np.asarray(result.residues, complex)  # (m, j) per newton
    d = np.asarray(result.static, float)  # (m,)
    if half:
        res = _full_from_half({e: np.stack([r[chan[(e, p)]] for p in CORNERS]) for e in excited})
        D = _full_from_half({e: np.array([d[chan[(e, p)]] for p in CORNERS]) for e in excited})
    else:
        res = np.empty((4, 4, r.shape[1]), complex)
        D = np.empty((4, 4))
        for (e, p), c in chan.items():
            res[CORNERS.index(e), CORNERS.index(p)] = r[c]
            D[CORNERS.index(e), CORNERS.index(p)] = d[c]
    unresolved = [
        t.excited for t in tests if input_of[t.excited] == "measured" and not t.rise_resolved
    ]
    first_interval = [
        t.excited for t in tests if t.excited in unresolved and t.rises_in_first_interval
    ]
    info = {
        "n_pairs_requested": n_pairs,
        "residual_pairs": [int(k) for k in np.flatnonzero(residual_pairs(result))],
        # folded into the static compliance for the chain (gqcar.aliased)
        "aliased_pairs": [int(k) for k in np.flatnonzero(aliased_pairs(result))],
        "input_model": {e: input_of[e] for e in excited},
        "sources": sorted({t.source for t in tests}),
        "rise_unresolved": unresolved,
        "rise_in_first_interval": first_interval,
    }
    if half:
        info["assembled_from_half"] = True
    model = ModalModel(
        sigma=np.asarray(result.sigma, float),
        omega=np.asarray(result.omega, float),
        residues_m_per_N=res,
        static_compliance_m_per_N=D if static_term else np.zeros((4, 4)),
        info=info,
    )

    notes: list[str] = []
    if (zd or zv) and result.n_pairs <= LOW_ORDER_CONSTRAINED:
        which = " and ".join(n for n, on in (("x(0)=0", zd), ("x'(0)=0", zv)) if on)
        notes.append(
            f"{which} imposed with only {result.n_pairs} pair(s): modes left out of the model "
            "still contribute to x(0) and x'(0), so the constraint biases the kept pairs; "
            "keep the residual compliance (static term) and x'(0) free, or use more pairs"
        )
    resid = np.flatnonzero(residual_pairs(result))
    if resid.size:
        which = ", ".join(str(int(k) + 1) for k in resid)
        notes.append(
            f"pair(s) {which} (numbered by omega): residual pair(s), the sampled trace of modes "
            "above the band (omega at 0 or pi/T, or a decay faster than the sampling); kept "
            "in H (a pair at pi/T as its static share: its omega is not a frequency), not "
            "modes of the band: the bound warnings about them are expected"
        )
    if FitFlag.RANK_ONE_REJECTED in result.flags:
        why = result.info.get("rank_one_rejected", {}).get("reason", "")
        notes.append(
            f"rank-one residues asked for, free residues kept: {why}; "
            "the free fit carries more parameters (noisier residues)"
        )
    if input == "measured" and not any_measured:
        notes.append("every force is an ideal step (constant within its noise): fitted as steps")
    if unresolved:
        # The samples do not say when inside one interval the force rose.  Free residues
        # absorb the timing error (a rotation e^{-p d} of every residue), so the poles stay
        # right but |H| near a mode of omega errs by about omega d: up to omega dt / 2 with
        # the hold's ramp, omega dt / 3 for a rise inside the first interval, whose start
        # is the step instant (steptests.FIRST_INTERVAL_RISE_FRACTION).
        in_band = np.asarray(model.omega)[~residual_pairs(result)]
        top = float(np.max(in_band)) if in_band.size else 0.0
        for which, frac, how in (
            (
                first_interval,
                FIRST_INTERVAL_RISE_FRACTION,
                "inside the first interval, so it is taken as centred at dt / 3",
            ),
            (
                [e for e in unresolved if e not in first_interval],
                0.5,
                "later than the step instant, so the hold's ramp (centred at dt / 2) is kept",
            ),
        ):
            if not which:
                continue
            dt = max(t.dt_s for t in tests if t.excited in which)
            bound = max(frac, 0.5 - frac)  # the centroid lies in (0, dt / 2]
            notes.append(
                f"the force of {', '.join(which)} rises from 10 % to 90 % between two "
                f"samples, {how}: when it rose inside that {dt * 1e3:.3g} ms is not in the "
                f"samples, so |H| near a mode of omega is uncertain by about omega dt "
                f"x {bound:.2g} ({100 * top * dt * bound:.2g} % at the highest mode of the "
                "band); record faster, or with an actuator rise spanning at least two samples"
            )
    cons = {
        "input": input,
        "settled_force": settled_force if any_measured else None,
        "static_term": static_term,
        "zero_initial_displacement": zd,
        "zero_initial_velocity": zv,
        "reciprocity": bool(reciprocity),
        "lateral_symmetry": bool(lateral_symmetry),
        "residues": result.constraints.get("residues", ResidueModel.FREE.value),
        "residues_requested": residues,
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
