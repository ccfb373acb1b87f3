"""From a fitted modal model to the generalized quarter car: the paper's sections 6-8 in one call.

Data flow (numerically, in state space -- never through the 28th/36th-order
polynomials of the paper's symbolic route)::

    ModalModel --(eq. 6-11)--> H --(eq. 12-18)--> Hn --(eq. 19-25)--> G (4x4)
        --> G_ii (SISO, wheel i) --(section 8, balred)--> G_red (order n)

:func:`build` returns a :class:`BuildResult` with the full G, the SISO G_ii and
its DC gain, the Hankel singular values, the reduced model with its
feedthrough and transfer function (Appendix C form), the poles of G_red in Hz
with their damping, the wheel-hop frequency from those poles and from eq. (27),
and the classic quarter car of the same corner (Appendix D) beside it.

**Which balanced reduction.**  The paper balances G_ii over all frequencies
(``balred``).  On a car whose frame torsion sits next to the wheel hop that spends
the states on the wrong poles; :func:`build` balances the frequency-limited
gramians over 0.5-20 Hz instead (:data:`DEFAULT_REDUCTION_BAND_HZ`,
:func:`gqcar.lti.band_limited.band_reduce`, MatchDC kept), the default that served
best on a sweep of random vehicles (docs/warnings.md); ``band_hz=None`` is the
paper's reduction.  Either way the build measures G_red against the full-order
G_ii it has in hand (:func:`check_reduction`: the error over 0.1-100 Hz, each
dominant pole pair against the nearest dominant mode, the two wheel hops) and its
warnings rest on those measures; :func:`order_advice` names the smallest order
that passes, with the plain reduction's error bound.

**The strictly-proper choice.**  Singular-perturbation reduction
(``method="matchdc"``, Matlab's ``balred`` with 'MatchDC', the paper's footnote
11) of a strictly proper G_ii gives a reduced model with a feedthrough
``D_red != 0`` (Appendix C: the ``8.3e-3 s^6`` numerator term).  The paper
dropped that term by hand.  Here the choice is explicit:

* ``proper="keep"`` (default): keep ``D_red``.  The reduced model is what the
  reduction produced: DC gain exact, and the best approximation of G_ii in the
  frequency band; ``D_red`` is reported.
* ``proper="drop"``: the paper's Appendix C edit -- remove the ``s^n``
  numerator term.  The DC gain is unchanged, the high-frequency gain becomes 0.
* ``proper="zero_d"`` (library only): set ``D = 0``, shifting the DC gain by ``-D_red``.

**Models with a static compliance** (a residual compliance fitted for the modes
above the band, or the paper's unconstrained eq. (1), whose ``x(0) != 0``): H has
relative degree zero and the chain realises the Maxwell elements it implies
exactly (:mod:`gqcar.chain`); G keeps a few fast real poles (the paper's ~1e4
rad/s), which the reduction discards.  A new damping below the test damping
(or a fitted compliance that is not positive definite) makes those poles
unstable: the compliance stands for modes above the band whose mass it does
not carry, so the pole is an artefact far above every identified mode.
:func:`build` residualises such poles (:func:`gqcar.lti.residualize.residualize`:
their steady state replaces them, DC gain exact, in-band change of order
``|s| / |pole|``) when they lie above :data:`gqcar.lti.residualize.ARTEFACT_POLE_FACTOR` times the
fastest identified mode, and says so in :attr:`BuildResult.residualized`;
any other unstable pole raises :class:`UnstableChainError` (the
frequency-domain chain, :func:`frequency_domain_g_ii`, still works).
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from gqcar.chain import chain_frequency_response, ground_to_body, maxwell_poles
from gqcar.corners import CORNERS, corner_index
from gqcar.hop import full_order_wheel_hop_mode
from gqcar.lti.band_limited import DEFAULT_BAND_HZ, DEFAULT_REDUCTION_BAND_HZ
from gqcar.lti.modes import (
    HOP_BAND_HZ,
    HOP_MAX_DAMPING,
    Mode,
    NoWheelHopError,
    modes_of,
    real_poles,
    wheel_hop_mode,
)
from gqcar.lti.reduction import BalredResult, balred, hankel_singular_values
from gqcar.lti.residualize import residualize_maxwell_artefacts
from gqcar.lti.statespace import StateSpace
from gqcar.lti.threads import one_blas_thread
from gqcar.modal import ModalModel
from gqcar.params import CarParameters
from gqcar.quarter_car import QuarterCar
from gqcar.uncertainty import (
    ModelCovariance,
    ModelFormComparison,
    SupportedRange,
    SupportFlag,
    Uncertainty,
    compare_orders,
    propagate,
    support_warnings,
    supported_range,
)

FORMAT = "gqcar.Result/1"

__all__ = [
    "DEFAULT_REDUCTION_BAND_HZ",
    "HOP_BAND_HZ",
    "HOP_MAX_DAMPING",
    "BuildFlag",
    "BuildResult",
    "BuildWarning",
    "ModalSISO",
    "ModelFormStatus",
    "OrderAdvice",
    "ReductionCheck",
    "Sampling",
    "UnstableChainError",
    "build",
    "check_reduction",
    "order_advice",
    "frequency_domain_g_ii",
    "residualize_maxwell_artefacts",
    "poly_text",
]


class UnstableChainError(ValueError):
    """G has poles in the right half-plane: nothing to reduce (``poles`` lists them, rad/s)."""

    def __init__(self, message: str, poles: np.ndarray):
        super().__init__(message)
        self.poles = poles


CHECK_BAND_HZ = (0.1, 100.0)
"""Where :func:`check_reduction` measures G_red against the full-order G_ii (Figure 11's band)."""
REDUCTION_ERROR_LIMIT = 0.08
"""``max |G_red - G_ii| / max |G_ii|`` over :data:`CHECK_BAND_HZ` above this is reported
(calibrated by ``benchmarks/bench_warnings.py``, docs/warnings.md)."""
MODE_SHIFT_LIMIT = 0.02
"""A dominant pole pair of G_red further than this (relative, natural frequency) from the
nearest dominant mode of G_ii is reported (docs/warnings.md)."""
HOP_SHIFT_LIMIT = 0.08
"""G_red's wheel hop further than this (relative) from G_ii's is reported (docs/warnings.md)."""
DOMINANCE = 0.05
"""A pole pair is *dominant* when its own peak ``|r/(j w - p) + conj|`` at ``w = |p|`` is at
least this fraction of max |G_ii|: a pair below it cannot move |G| by a tenth of the peak on
its own, so its frequency is not a claim about a mode of the car."""
RECOMMEND_MAX_ORDER = 14
"""The highest order :func:`order_advice` tries."""
HOP_WARN_RATIO = 1.2
"""A reduced-model hop pair further than this factor from eq. (27) is reported as not the hop."""


class BuildFlag(enum.Enum):
    """A doubt about a build; each member carries the template of its message.

    Code decides by member (``flag in result.flags``), never by text: the
    human-readable :attr:`BuildResult.warnings` are made from the members and
    the numbers of their :class:`BuildWarning`; RESULT.json keeps the texts
    (``warnings``) and the member names (``flags``).
    """

    REDUCTION_ERROR = (
        "G_red departs from the full-order G_ii by {percent:.1f}% of max |G_ii| "
        "(at {at_hz:.3g} Hz; measured over {low_hz:g}-{high_hz:g} Hz, limit "
        "{limit_percent:g}%): {advice}"
    )
    REDUCED_MODE_SHIFTED = (
        "the pole pair of G_red at {frequency_hz:.3g} Hz lies {percent:.1f}% from the nearest "
        "mode of the full-order G_ii ({full_hz:.3g} Hz; limit {limit_percent:g}%): it stands "
        "for no mode of the car: {advice}"
    )
    REDUCED_HOP_SHIFTED = (
        "the wheel hop of G_red, {hop_hz:.3g} Hz, is {percent:.1f}% from that of the "
        "full-order G_ii ({full_hz:.3g} Hz; limit {limit_percent:g}%): {advice}"
    )
    REDUCED_UNSTABLE = (
        "G_red of order {order} is unstable (the frequency-limited reduction does not "
        "preserve stability): {advice}"
    )
    NO_HOP_PAIR = (
        "G_red has no pole pair near the wheel-hop estimate of eq. (27) ({eq27_hz:.2f} Hz): "
        "the nearest, {hop_hz:.2f} Hz, is another mode; the reduction kept that mode instead "
        "of the hop: raise the order"
    )
    HOP_ABOVE_SUPPORTED_RANGE = (
        "the wheel hop of G_red, {frequency_hz:.3g} Hz, lies above the range the recording "
        "supports ({low_hz:.3g}-{high_hz:.3g} Hz, ended by {limit}): the step tests hardly "
        "inform G there"
    )
    HOP_BELOW_SUPPORTED_RANGE = (
        "the wheel hop of G_red, {frequency_hz:.3g} Hz, lies below the range the recording "
        "supports ({low_hz:.3g}-{high_hz:.3g} Hz): less than one period in the record"
    )
    POLE_ABOVE_SUPPORTED_RANGE = (
        "a pole of G_red at {frequency_hz:.3g} Hz lies above the range the recording supports "
        "({low_hz:.3g}-{high_hz:.3g} Hz, ended by {limit}): the step tests hardly inform it"
    )
    POLE_BELOW_SUPPORTED_RANGE = (
        "a pole of G_red at {frequency_hz:.3g} Hz lies below the range the recording supports "
        "({low_hz:.3g}-{high_hz:.3g} Hz): less than one period in the record"
    )
    MODEL_FORM = (
        "the fits of order {j} and {j1} differ by {max_z:.1f} standard errors of |G_ii| "
        "(up to {percent:.1f}% at {at_hz:.3g} Hz) and their wheel hops by {hop_z:.1f}: the "
        "model form, not the noise, limits the accuracy; the error bars understate the error"
    )

    @property
    def template(self) -> str:
        return self.value


_SUPPORT_FLAGS = {
    SupportFlag.HOP_ABOVE: BuildFlag.HOP_ABOVE_SUPPORTED_RANGE,
    SupportFlag.HOP_BELOW: BuildFlag.HOP_BELOW_SUPPORTED_RANGE,
    SupportFlag.POLE_ABOVE: BuildFlag.POLE_ABOVE_SUPPORTED_RANGE,
    SupportFlag.POLE_BELOW: BuildFlag.POLE_BELOW_SUPPORTED_RANGE,
}


class ModalSISO:
    """A SISO system in modal form (eigen-decomposition of A): poles, residues, feedthrough.

    ``G(s) = D + sum_k r_k / (s - p_k)`` (Gilbert's realisation; eq. (6)'s form).  The
    residues give each pole pair's own peak, what :data:`DOMINANCE` measures, and a
    response in O(n) per frequency for systems too large for a dense solve per point.
    """

    def __init__(self, sys: StateSpace):
        if not sys.is_siso:
            raise ValueError("ModalSISO needs a SISO system")
        self.system = sys
        lam, V = scipy.linalg.eig(sys.A)
        self.poles = lam
        self.residues = (sys.C @ V)[0] * np.linalg.solve(V, sys.B.astype(complex))[:, 0]
        self.feedthrough = float(sys.D[0, 0])
        self._solved: dict[complex, complex] = {}

    def response(self, s: np.ndarray) -> np.ndarray:
        """G(s) at complex ``s``: a dense solve per point for small systems (exact), the
        modal sum beyond 100 states (round-off of order cond(V) eps).

        The dense solves are kept per point: :func:`order_advice` checks one G_ii against
        several orders on grids that share all but the reduced model's pole frequencies
        (each point is its own solve, so a kept value is the value a new solve gives).
        """
        s = np.asarray(s, complex)
        if self.system.n_states <= 100:
            pts = s.ravel().tolist()
            new = [x for x in dict.fromkeys(pts) if x not in self._solved]
            if new:
                g = self.system.frequency_response(np.asarray(new, complex))[:, 0, 0]
                self._solved.update(zip(new, g.tolist(), strict=True))
            return np.asarray([self._solved[x] for x in pts], complex).reshape(s.shape)
        return self.feedthrough + np.sum(
            self.residues[None, :] / (s[:, None] - self.poles[None, :]), axis=1
        )

    def pair_peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p, peak)``: the upper-half-plane poles and each pair's ``|r/(j w - p) +
        conj(r)/(j w - conj p)|`` at ``w = |p|`` (its own resonance peak)."""
        up = self.poles.imag > 1e-9 * np.abs(self.poles)
        p, r = self.poles[up], self.residues[up]
        jw = 1j * np.abs(p)
        return p, np.abs(r / (jw - p) + np.conj(r) / (jw - np.conj(p)))


@dataclass(frozen=True)
class ReductionCheck:
    """G_red measured against the full-order G_ii it was reduced from (:func:`check_reduction`).

    Attributes:
        error_relative: ``max |G_red - G_ii|`` over :data:`CHECK_BAND_HZ` / ``max |G_ii|``.
        error_at_hz: where that maximum lies.
        band_error_relative: the same over :data:`DEFAULT_BAND_HZ` (relative to the band's
            peak).
        mode_shift: the largest relative distance (natural frequency) of a dominant pole
            pair of G_red other than its hop from the nearest dominant mode of G_ii
            (:data:`DOMINANCE`; 0 when G_red has no such pair).
        mode_hz, mode_full_hz: that pair and its nearest mode (None: no pair).
        hop_hz, full_hop_hz: the wheel hop of G_red and of G_ii (the pole pair nearest
            eq. (27), :func:`gqcar.lti.modes.wheel_hop_mode`, for both).
        hop_shift: ``|hop_hz / full_hop_hz - 1|``.
        stable: G_red is asymptotically stable.
    """

    error_relative: float
    error_at_hz: float
    band_error_relative: float
    mode_shift: float
    mode_hz: float | None
    mode_full_hz: float | None
    hop_hz: float
    full_hop_hz: float
    hop_shift: float
    stable: bool

    @property
    def acceptable(self) -> bool:
        """No limit exceeded (:data:`REDUCTION_ERROR_LIMIT`, :data:`MODE_SHIFT_LIMIT`,
        :data:`HOP_SHIFT_LIMIT`) and stable."""
        return (
            self.stable
            and self.error_relative <= REDUCTION_ERROR_LIMIT
            and self.mode_shift <= MODE_SHIFT_LIMIT
            and self.hop_shift <= HOP_SHIFT_LIMIT
        )

    def to_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, float) else v) for k, v in vars(self).items()}

    def describe(self) -> str:
        """One line for the build report."""
        mode = (
            "no dominant pair off a mode"
            if self.mode_hz is None
            else f"dominant pairs within {100 * self.mode_shift:.1f}% of a mode"
        )
        return (
            f"largest error {100 * self.error_relative:.2f}% of max |G_ii| (at "
            f"{self.error_at_hz:.3g} Hz), {100 * self.band_error_relative:.2f}% in "
            f"{DEFAULT_BAND_HZ[0]:g}-{DEFAULT_BAND_HZ[1]:g} Hz; hop {self.hop_hz:.2f} Hz against "
            f"{self.full_hop_hz:.2f} Hz ({100 * self.hop_shift:.1f}%); {mode}"
            + ("" if self.stable else "; UNSTABLE")
        )


def _check_grid(*systems: ModalSISO) -> np.ndarray:
    """:data:`CHECK_BAND_HZ`, 400 log-spaced points plus every pole's natural and damped
    frequency inside it (a resonance peak is never stepped over)."""
    lo, hi = CHECK_BAND_HZ
    extra = [np.abs(m.poles) / (2 * math.pi) for m in systems]
    extra += [np.abs(m.poles.imag) / (2 * math.pi) for m in systems]
    f = np.concatenate([np.geomspace(lo, hi, 400), *extra])
    return np.unique(f[(f >= lo) & (f <= hi)])


def check_reduction(
    full: StateSpace | ModalSISO,
    reduced: StateSpace,
    eq27_hz: float,
    full_hop_hz: float | None = None,
) -> ReductionCheck:
    """Measure G_red against the full-order G_ii (what the reduction's warnings rest on).

    The build has G_ii in hand, so the reduction's error need not be guessed from its
    Hankel singular values: this measures it -- the largest ``|G_red - G_ii|`` over
    :data:`CHECK_BAND_HZ`, each dominant pole pair of G_red against the nearest dominant
    mode of G_ii, and the two wheel hops (section 8; the hop of section 10.2).
    """
    fm = full if isinstance(full, ModalSISO) else ModalSISO(full)
    rm = ModalSISO(reduced)
    f = _check_grid(fm, rm)
    s = 2j * np.pi * f
    g, r = fm.response(s), rm.response(s)
    err = np.abs(r - g)
    gmax = float(np.max(np.abs(g)))
    k = int(np.argmax(err))
    inb = (f >= DEFAULT_BAND_HZ[0]) & (f <= DEFAULT_BAND_HZ[1])
    band_err = float(np.max(err[inb]) / np.max(np.abs(g[inb])))
    hop_red = wheel_hop_mode(modes_of(rm.poles), eq27_hz)
    # G_ii has the hops of all four wheels, a few per cent apart: the full-order hop is
    # the one the build picked by mode shape (gqcar.hop, ``full_hop_hz``); the pole
    # nearest eq. (27) only without it
    hop_full = wheel_hop_mode(modes_of(fm.poles), eq27_hz if full_hop_hz is None else full_hop_hz)
    pf, peak_f = fm.pair_peaks()
    pr, peak_r = rm.pair_peaks()
    full_hz = np.abs(pf[peak_f >= DOMINANCE * gmax]) / (2 * math.pi)
    shift, at, near_hz = 0.0, None, None
    for p in pr[peak_r >= DOMINANCE * gmax]:
        hz = abs(p) / (2 * math.pi)
        if abs(p - hop_red.pole) <= 1e-9 * abs(p) or full_hz.size == 0:
            continue
        near = float(full_hz[np.argmin(np.abs(np.log(full_hz / hz)))])
        d = abs(hz / near - 1.0)
        if d > shift:
            shift, at, near_hz = d, float(hz), near
    return ReductionCheck(
        error_relative=float(err[k] / gmax),
        error_at_hz=float(f[k]),
        band_error_relative=band_err,
        mode_shift=float(shift),
        mode_hz=at,
        mode_full_hz=near_hz,
        hop_hz=float(hop_red.frequency_hz),
        full_hop_hz=float(hop_full.frequency_hz),
        hop_shift=float(abs(hop_red.frequency_hz / hop_full.frequency_hz - 1.0)),
        stable=bool(np.all(rm.poles.real < 0.0)),
    )


@dataclass(frozen=True)
class OrderAdvice:
    """The orders of the reduction tried, and the smallest acceptable one (:func:`order_advice`).

    Attributes:
        recommended_order: the smallest order whose :class:`ReductionCheck` is
            acceptable (None: none up to :data:`RECOMMEND_MAX_ORDER`).
        rows: per order ``(order, ReductionCheck, error_bound)``; ``error_bound`` is
            ``2 sum(discarded Hankel values) / max |G_ii|`` of plain balanced reduction
            (Glover 1984) -- a bound for the plain reduction only; a frequency-limited one
            has none and its measured error is the figure.
        band_hz: the reduction's band (None: plain balanced).
    """

    recommended_order: int | None
    rows: tuple[tuple[int, ReductionCheck, float], ...]
    band_hz: tuple[float, float] | None

    def to_dict(self) -> dict:
        return {
            "recommended_order": self.recommended_order,
            "band_hz": None if self.band_hz is None else list(self.band_hz),
            "orders": [
                {"order": n, **c.to_dict(), "error_bound_relative": _finite_or_none(b)}
                for n, c, b in self.rows
            ],
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@one_blas_thread()  # reductions and checks of one small G_ii (gqcar.lti.threads)
def order_advice(
    G_ii: StateSpace,
    eq27_hz: float,
    *,
    method: str = "matchdc",
    proper: str = "keep",
    band_hz: tuple[float, float] | None = None,
    max_order: int = RECOMMEND_MAX_ORDER,
    stop_at_first: bool = True,
    full_hop_hz: float | None = None,
    modal: ModalSISO | None = None,
    hsv: np.ndarray | None = None,
) -> OrderAdvice:
    """Reduce G_ii at orders 2, 3, ... and check each (:func:`check_reduction`).

    The recommended order is the smallest that keeps the hop pair and the dominant modes
    (within :data:`HOP_SHIFT_LIMIT` and :data:`MODE_SHIFT_LIMIT`), stays within
    :data:`REDUCTION_ERROR_LIMIT` of G_ii and is stable.  ``stop_at_first``: stop there.
    ``modal``, ``hsv``: ``ModalSISO(G_ii)`` and ``hankel_singular_values(G_ii)`` when
    already at hand (the build's).
    """
    fm = ModalSISO(G_ii) if modal is None else modal
    gmax = float(np.max(np.abs(fm.response(2j * np.pi * _check_grid(fm)))))
    hsv = hankel_singular_values(G_ii) if hsv is None else np.asarray(hsv)
    n_max = min(int(max_order), int(np.sum(hsv > 1e-10 * hsv[0])))
    rows, best = [], None
    for n in range(2, n_max + 1):
        try:
            red = balred(G_ii, n, method=method, proper=proper, band_hz=band_hz)
            c = check_reduction(fm, red.reduced, eq27_hz, full_hop_hz)
        except (ValueError, np.linalg.LinAlgError, NoWheelHopError):
            continue
        rows.append((n, c, float(2.0 * np.sum(hsv[n:]) / gmax)))
        if c.acceptable and best is None:
            best = n
            if stop_at_first:
                break
    return OrderAdvice(best, tuple(rows), band_hz)


@dataclass(frozen=True)
class BuildWarning:
    """One :class:`BuildFlag` with the numbers its message is made from (SI, Hz)."""

    flag: BuildFlag
    values: Mapping[str, float | int | str] = field(default_factory=dict)

    @property
    def message(self) -> str:
        return self.flag.template.format(**self.values)

    def to_dict(self) -> dict:
        return {"flag": self.flag.name, **dict(self.values), "message": self.message}


class ModelFormStatus(enum.Enum):
    """Whether the build compared the fitted order j with order j+1 (issue: model form)."""

    COMPARED = "order {j} compared with the fit of order {j1}"
    NOT_AVAILABLE = (
        "order {j} not compared with order {j1}: MODEL.json holds the order-{j} fit only "
        "(fit the same tests with --pairs {j1} and pass that MODEL.json with --compare)"
    )
    NOT_ADMISSIBLE = (
        "order {j} not compared with order {j1}: the fit's order selection rejected "
        "order {j1} ({verdict})"
    )
    NO_UNCERTAINTY = (
        "order {j} not compared with order {j1}: MODEL.json carries no covariance, so "
        "there is no standard error to measure the difference in"
    )

    def message(self, **values) -> str:
        return self.value.format(**values)


@dataclass(frozen=True)
class Sampling:
    """The recording's time grid, for the supported frequency range.

    Attributes:
        dt_s: the coarsest sampling interval of the tests (s): Nyquist ``1 / (2 dt)``.
        duration_s: the shortest record (s): one period per record length.
    """

    dt_s: float
    duration_s: float

    def __post_init__(self):
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"dt_s must be a positive number, got {self.dt_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > self.dt_s):
            raise ValueError(
                f"duration_s must be a number above dt_s = {self.dt_s}, got {self.duration_s!r}"
            )


def _finite_json(v):
    """``v`` with every non-finite float replaced by None (lists and dicts walked)."""
    if isinstance(v, dict):
        return {k: _finite_json(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite_json(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass(frozen=True, eq=False)
class BuildResult:
    """Everything :func:`build` computed (SI units; transfer functions in m/m, s in rad/s).

    Attributes:
        model, car: the inputs.
        wheel: the corner i of G_ii (FL, FR, RL, RR).
        G: full ground-to-body G (eq. 25), 4 inputs -> 4 outputs.
        G_ii: the SISO element for ``wheel``.
        full_order: state dimension of G (and of G_ii's realisation).
        dc_gain: G_ii(0).
        reduction: the :class:`gqcar.lti.reduction.BalredResult` (hsv, D_red, ...).
        reduced: the reduced model G_red (after the ``proper`` choice).
        num, den: its transfer function, descending powers of s, den monic.
        modes: complex pole pairs of G_red (natural frequency Hz, damping ratio).
        real_poles: real poles of G_red (rad/s).
        wheel_hop_hz: natural frequency of the hop pair of G_red
            (:func:`gqcar.lti.modes.wheel_hop_mode`).
        wheel_hop_eq27_hz: eq. (27) for this corner.
        quarter_car: the classic 2-DOF quarter car of this corner (Appendix D).

    Doubts are data: :attr:`flags` (a frozenset of :class:`BuildFlag`) and
    :attr:`diagnostics` (each flag with its numbers); :attr:`warnings` are the
    texts made from them, for people.
    """

    model: ModalModel
    car: CarParameters
    wheel: str
    G: StateSpace
    G_ii: StateSpace
    reduction: BalredResult
    num: np.ndarray
    den: np.ndarray
    modes: list[Mode]
    real_poles: np.ndarray
    wheel_hop_mode: Mode
    wheel_hop_eq27_hz: float
    quarter_car: QuarterCar
    check: ReductionCheck
    """G_red measured against G_ii (:func:`check_reduction`): what the flags rest on."""
    extra: dict = field(default_factory=dict)
    residualized: tuple[float, ...] = ()
    """Unstable Maxwell-artefact poles of G (rad/s) replaced by their steady state."""
    uncertainty: Uncertainty | None = None
    """Standard errors from the fit's covariance (:func:`gqcar.uncertainty.propagate`)."""
    sampling: Sampling | None = None
    """The recording's time grid (MODEL.json ``tests``), when known."""
    supported: SupportedRange | None = None
    """The frequency range the recording supports (:func:`gqcar.uncertainty.supported_range`;
    needs :attr:`uncertainty` and :attr:`sampling`)."""
    model_form: ModelFormComparison | None = None
    """Order j against j+1 (:func:`gqcar.uncertainty.compare_orders`), when compared."""
    model_form_status: ModelFormStatus | None = None
    """Whether and why (not) order j was compared with j+1; numbers in ``model_form_values``."""
    model_form_values: Mapping[str, float | int | str] | None = None
    input_diagnostics: tuple[BuildWarning, ...] = ()
    """Warnings that need more than the reduction (supported range, model form)."""
    g_ii_modal: ModalSISO | None = field(default=None, repr=False, compare=False)
    """G_ii's eigen-decomposition and its solved responses, as :attr:`check` used them
    (:attr:`order_advice` checks the other orders against the same)."""

    # ------------------------------------------------------------ shortcuts
    @property
    def full_order(self) -> int:
        return self.G.n_states

    @property
    def order(self) -> int:
        return self.reduction.order

    @property
    def reduced(self) -> StateSpace:
        return self.reduction.reduced

    @property
    def dc_gain(self) -> float:
        return float(self.reduction.dc_gain_full[0, 0])

    @property
    def dc_gain_reduced(self) -> float:
        return float(self.reduction.dc_gain_reduced[0, 0])

    @property
    def hsv(self) -> np.ndarray:
        return self.reduction.hsv

    @property
    def diagnostics(self) -> tuple[BuildWarning, ...]:
        """The build's doubts as data: :class:`BuildWarning` (a :class:`BuildFlag` and numbers).

        The reduction's flags rest on G_red *measured* against the full-order G_ii
        (:attr:`check`, :func:`check_reduction`), with limits calibrated on a sweep of
        random vehicles (docs/warnings.md):

        * :attr:`BuildFlag.REDUCTION_ERROR`: ``max |G_red - G_ii| / max |G_ii|`` above
          :data:`REDUCTION_ERROR_LIMIT`;
        * :attr:`BuildFlag.REDUCED_MODE_SHIFTED`: a dominant pole pair of G_red further
          than :data:`MODE_SHIFT_LIMIT` from every dominant mode of G_ii;
        * :attr:`BuildFlag.REDUCED_HOP_SHIFTED`: G_red's hop further than
          :data:`HOP_SHIFT_LIMIT` from G_ii's;
        * :attr:`BuildFlag.REDUCED_UNSTABLE`: G_red has a pole in the right half-plane;
        * :attr:`BuildFlag.NO_HOP_PAIR`: the pair of G_red nearest eq. (27) is further
          than :data:`HOP_WARN_RATIO` from it;
        * the supported-range and model-form flags (:attr:`input_diagnostics`).

        Each reduction flag names the order :func:`order_advice` recommends.
        """
        out = []
        c = self.check
        if not c.stable:
            out.append(
                BuildWarning(
                    BuildFlag.REDUCED_UNSTABLE,
                    {"order": int(self.order), "advice": self.advice_text},
                )
            )
        if c.error_relative > REDUCTION_ERROR_LIMIT:
            out.append(
                BuildWarning(
                    BuildFlag.REDUCTION_ERROR,
                    {
                        "percent": 100 * c.error_relative,
                        "at_hz": c.error_at_hz,
                        "low_hz": CHECK_BAND_HZ[0],
                        "high_hz": CHECK_BAND_HZ[1],
                        "limit_percent": 100 * REDUCTION_ERROR_LIMIT,
                        "advice": self.advice_text,
                    },
                )
            )
        if c.mode_shift > MODE_SHIFT_LIMIT:
            out.append(
                BuildWarning(
                    BuildFlag.REDUCED_MODE_SHIFTED,
                    {
                        "frequency_hz": float(c.mode_hz),
                        "full_hz": float(c.mode_full_hz),
                        "percent": 100 * c.mode_shift,
                        "limit_percent": 100 * MODE_SHIFT_LIMIT,
                        "advice": self.advice_text,
                    },
                )
            )
        if c.hop_shift > HOP_SHIFT_LIMIT:
            out.append(
                BuildWarning(
                    BuildFlag.REDUCED_HOP_SHIFTED,
                    {
                        "hop_hz": c.hop_hz,
                        "full_hz": c.full_hop_hz,
                        "percent": 100 * c.hop_shift,
                        "limit_percent": 100 * HOP_SHIFT_LIMIT,
                        "advice": self.advice_text,
                    },
                )
            )
        ratio = self.wheel_hop_hz / self.wheel_hop_eq27_hz
        if not 1 / HOP_WARN_RATIO <= ratio <= HOP_WARN_RATIO:
            out.append(
                BuildWarning(
                    BuildFlag.NO_HOP_PAIR,
                    {"eq27_hz": float(self.wheel_hop_eq27_hz), "hop_hz": float(self.wheel_hop_hz)},
                )
            )
        return tuple(out) + tuple(self.input_diagnostics)

    @functools.cached_property
    def order_advice(self) -> OrderAdvice:
        """Orders 2 ... of the same reduction checked against G_ii (:func:`order_advice`)."""
        return order_advice(
            self.G_ii,
            self.wheel_hop_eq27_hz,
            method=self.reduction.method,
            proper=self.reduction.proper,
            band_hz=self.reduction.band_hz,
            full_hop_hz=self.check.full_hop_hz,
            modal=self.g_ii_modal,
            hsv=self.reduction.hsv,
        )

    @property
    def advice_text(self) -> str:
        """What to do about a flagged reduction: the recommended order, or why there is none."""
        a = self.order_advice
        if a.recommended_order is None:
            return (
                f"no order up to {RECOMMEND_MAX_ORDER} of this reduction passes; use the "
                "full-order G_ii (RESULT.json uncertainty, Figure 11) or another band"
            )
        n, c, bound = next(r for r in a.rows if r[0] == a.recommended_order)
        b = "" if not math.isfinite(bound) else f", plain-balanced bound {100 * bound:.1f}%"
        return (
            f"order {n} keeps the hop ({c.hop_hz:.2f} Hz) within {100 * c.error_relative:.1f}% "
            f"of G_ii{b} (--order {n})"
        )

    @property
    def flags(self) -> frozenset[BuildFlag]:
        """The :class:`BuildFlag` members raised (:attr:`diagnostics`)."""
        return frozenset(w.flag for w in self.diagnostics)

    @property
    def warnings(self) -> tuple[str, ...]:
        """The messages of :attr:`diagnostics`, in their order (for people, not programs)."""
        return tuple(w.message for w in self.diagnostics)

    @property
    def model_form_text(self) -> str | None:
        """The report's model-form line: the comparison, or why there is none."""
        if self.model_form is not None:
            return self.model_form.message
        if self.model_form_status is None:
            return None
        return self.model_form_status.message(**(self.model_form_values or {}))

    @property
    def D_red(self) -> float:
        """Feedthrough the reduction produced (before the ``proper`` choice)."""
        return float(self.reduction.D_red[0, 0])

    @property
    def wheel_hop_hz(self) -> float:
        return self.wheel_hop_mode.frequency_hz

    @property
    def quarter_car_ss(self) -> StateSpace:
        """Ground -> sprung-mass displacement of the quarter car (SISO)."""
        return self.quarter_car.state_space().subsystem(0, 0)

    # ------------------------------------------------------ responses (numpy)
    def frequency_response(self, f_hz) -> dict[str, np.ndarray]:
        """``{"full", "reduced", "quarter_car"}`` -> complex (k,) at ``f_hz``."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, float))
        return {
            "full": self.G_ii.frequency_response(s)[:, 0, 0],
            "reduced": self.reduced.frequency_response(s)[:, 0, 0],
            "quarter_car": self.quarter_car_ss.frequency_response(s)[:, 0, 0],
        }

    def step_response(self, t_s) -> dict[str, np.ndarray]:
        """Unit-step (1 m at the ground under ``wheel``) responses, (n,) each, m."""
        t = np.asarray(t_s, float)
        return {
            "full": self.G_ii.step_response(t).ravel(),
            "reduced": self.reduced.step_response(t).ravel(),
            "quarter_car": self.quarter_car_ss.step_response(t).ravel(),
        }

    # ------------------------------------------------------------- output
    def _uncertainty_json(self) -> dict:
        """RESULT.json ``uncertainty``: the propagated standard errors, or, where the
        model came without a covariance, the same fields with |G_ii| and null errors
        (``available`` false), so that the document always has its fields."""
        if self.uncertainty is not None:
            # strict JSON: a standard error the linearisation cannot give is null, not NaN
            return _finite_json({"available": True, **self.uncertainty.to_dict()})
        from gqcar.uncertainty import default_frequency_grid

        f = default_frequency_grid()
        g = self.G_ii.frequency_response(2j * np.pi * f)[:, 0, 0]
        return {
            "available": False,
            "reason": "the model has no parameter covariance (MODEL.json covariance is null)",
            "freq_hz": f.tolist(),
            "G_abs": np.abs(g).tolist(),
            "G_abs_std": [None] * f.size,
            "dc_gain_std": None,
            "wheel_hop_hz_std": None,
        }

    def to_result_json(self) -> dict:
        """RESULT.json (docs/formats.md section 5, plus poles, quarter car, settings)."""
        qc = self.quarter_car
        qc_modes = modes_of(qc.state_space())
        return {
            "format": FORMAT,
            "wheel": self.wheel,
            "dc_gain": self.dc_gain,
            "reduced": {
                "num": [float(v) for v in self.num],
                "den": [float(v) for v in self.den],
                "order": self.order,
                "method": self.reduction.method,
                "proper": self.reduction.proper,
                "feedthrough": float(self.reduced.D[0, 0]),
                "feedthrough_from_reduction": self.D_red,
                "dc_gain": self.dc_gain_reduced,
                "error_bound_hinf": _finite_or_none(self.reduction.error_bound),
                "band_hz": None if self.reduction.band_hz is None else list(self.reduction.band_hz),
                "poles": [
                    {"frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio}
                    for m in self.modes
                ],
                "real_poles_rad_s": [float(p) for p in self.real_poles],
            },
            "wheel_hop_hz": self.wheel_hop_hz,
            "wheel_hop_damping_ratio": self.wheel_hop_mode.damping_ratio,
            "wheel_hop_eq27_hz": self.wheel_hop_eq27_hz,
            "full_order": self.full_order,
            "hankel_singular_values": [float(v) for v in self.hsv],
            "residualized_poles_rad_s": list(self.residualized),
            "uncertainty": self._uncertainty_json(),
            "warnings": list(self.warnings),
            "flags": [w.flag.name for w in self.diagnostics],
            "diagnostics": [w.to_dict() for w in self.diagnostics],
            "supported_range": None if self.supported is None else self.supported.to_dict(),
            "reduction_check": self.check.to_dict(),
            "order_advice": self.order_advice.to_dict(),
            "model_form": self._model_form_json(),
            "quarter_car": {
                "sprung_mass_kg": qc.sprung_mass_kg,
                "unsprung_mass_kg": qc.unsprung_mass_kg,
                "dc_gain": float(qc.state_space().dcgain()[0, 0]),
                "poles": [
                    {"frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio}
                    for m in qc_modes
                ],
            },
            "units": {
                "transfer_functions": "m/m, s in rad/s, descending powers",
                "frequency": "Hz",
                "hankel_singular_values": "m/m",
            },
            "model": {
                "n_pairs": self.model.n_pairs,
                "zero_initial_displacement": bool(self.model.zero_initial_displacement),
                "zero_initial_velocity": bool(self.model.zero_initial_velocity),
                "static_compliance": bool(self.model.has_static_compliance),
            },
            **self.extra,
        }

    def _model_form_json(self) -> dict | None:
        if self.model_form_status is None:
            return None
        out = {
            "status": self.model_form_status.name,
            "message": self.model_form_text,
            **dict(self.model_form_values or {}),
        }
        if self.model_form is not None:
            out["comparison"] = self.model_form.to_dict()
        return out

    def tf_text(self, digits: int = 2) -> str:
        """G_red(s) in the paper's Appendix C form, e.g. ``(1.1s^5 + ...)/(s^6 + ...)``."""
        return f"({poly_text(self.num, digits)}) / ({poly_text(self.den, digits)})"

    def summary(self) -> str:
        lines = [
            f"G_{corner_index(self.wheel) + 1}{corner_index(self.wheel) + 1} "
            f"(ground under {self.wheel} -> body point {self.wheel})",
            f"  full order {self.full_order} (4x4 G), reduced order {self.order} "
            f"(method {self.reduction.method}, proper={self.reduction.proper}, "
            + (
                "plain balanced)"
                if self.reduction.band_hz is None
                else "balanced over {:g}-{:g} Hz)".format(*self.reduction.band_hz)
            ),
            f"  DC gain: full {self.dc_gain:.6g}, reduced {self.dc_gain_reduced:.6g} m/m "
            f"(quarter car: 1)",
            f"  feedthrough of the reduction D_red = {self.D_red:.3g}"
            + (" (kept)" if self.reduction.proper == "keep" else f" ({self.reduction.proper})"),
            "  Hankel singular values: "
            + " ".join(f"{v:.3g}" for v in self.hsv[: max(self.order + 2, 8)])
            + (" ..." if self.hsv.size > max(self.order + 2, 8) else ""),
            "  poles of G_red:",
        ]
        for m in self.modes:
            tag = "  <- wheel hop" if m is self.wheel_hop_mode else ""
            lines.append(f"    {m.frequency_hz:8.3f} Hz   zeta {m.damping_ratio:.3f}{tag}")
        for p in self.real_poles:
            lines.append(f"    real pole {p:.4g} rad/s")
        if self.residualized:
            lines.append(
                "  residualised (steady state) unstable Maxwell pole(s) of G at "
                + ", ".join(f"{p:.3g}" for p in self.residualized)
                + " rad/s: the static compliance in series with a softer damper "
                "(far above the identified modes; DC gain unchanged)"
            )
        lines += [
            f"  wheel hop: {self.wheel_hop_hz:.2f} Hz from the poles of G_red, "
            f"{self.wheel_hop_eq27_hz:.2f} Hz from eq. (27)",
            f"  G_red(s) = {self.tf_text()}",
            f"  G_red against the full-order G_ii: {self.check.describe()}",
        ]
        if self.uncertainty is not None:
            lines.append(
                "  uncertainty (linearised from the fit's covariance, +/- one standard error):"
            )
            lines += [f"  {x}" for x in self.uncertainty.summary_lines()]
        if self.supported is not None:
            lines.append(f"  supported range: {self.supported.describe()}")
        elif self.uncertainty is not None:
            lines.append(
                "  supported range: not determined (MODEL.json names no sampling of the tests)"
            )
        if self.model_form_text is not None:
            lines.append(f"  model form: {self.model_form_text}")
        lines += [f"  WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)


def poly_text(coeffs, digits: int = 2) -> str:
    """Descending coefficients as ``1.1s^5 + 2.1e2s^4 + ... + 1.9e8`` (Appendix C style)."""
    c = np.asarray(coeffs, float)
    n = c.size - 1
    terms = []
    for k, v in enumerate(c):
        p = n - k
        if v == 0.0 and not (p == 0 and not terms):
            continue
        mag = abs(v)
        num = "" if (mag == 1.0 and p > 0) else _short(mag, digits)
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        sign = "-" if v < 0 else "+"
        terms.append((sign, num + var))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


def _short(x: float, digits: int) -> str:
    if x == 0.0:
        return "0"
    e = int(math.floor(math.log10(x)))
    if 0 <= e < 2:
        return f"{x:.{max(digits - 1 - e, 0)}f}".rstrip("0").rstrip(".") or "0"
    m = x / 10.0**e
    ms = f"{m:.{digits - 1}f}"
    if ms.startswith("10"):
        ms, e = f"{1.0:.{digits - 1}f}", e + 1
    return f"{ms}e{e}"


def build(
    model: ModalModel,
    car: CarParameters,
    *,
    order: int = 6,
    wheel: str = "FL",
    method: str = "matchdc",
    proper: str = "keep",
    band_hz: tuple[float, float] | None = DEFAULT_REDUCTION_BAND_HZ,
    covariance: ModelCovariance | None = None,
    uncertainty_grid_hz: np.ndarray | None = None,
    sampling: Sampling | None = None,
    compare_with: ModalModel | None = None,
    order_selection: Sequence[Mapping] = (),
) -> BuildResult:
    """The chain H -> Hf -> Hn -> G (eq. 6-25) and the balanced reduction of G_ii (section 8).

    Args:
        model: fitted modal model (with or without a static compliance).
        car: test suspension (Do), new suspension (Dn), unsprung masses and tyres.
        order: reduced order n (the paper: 6).
        wheel: corner i of G_ii.
        method: ``"matchdc"`` (singular perturbation, DC gain exact) or ``"truncate"``.
        proper: ``"keep"`` (default) or ``"drop"`` the reduced feedthrough (module docstring).
        band_hz: balance over this band (Hz; frequency-limited balanced reduction,
            :func:`gqcar.lti.band_limited.band_reduce`, with ``method`` as above) or, with
            None, over all frequencies (the paper's plain ``balred``).  The default,
            :data:`DEFAULT_REDUCTION_BAND_HZ`, is the one that served best on the sweep of
            docs/warnings.md.
        covariance: the fit's parameter covariance (MODEL.json ``covariance``); with it
            the result carries :attr:`BuildResult.uncertainty` on ``uncertainty_grid_hz``
            (default :func:`gqcar.uncertainty.default_frequency_grid`).
        sampling: the recording's time grid; with ``covariance`` the result names the
            supported frequency range (:func:`gqcar.uncertainty.supported_range`: Nyquist,
            highest identified mode, where the 95 % band of |G_ii| is wider than 10 %)
            and flags the wheel hop and the poles of G_red outside it.
        compare_with: the fit of the same tests at another order (j+1), for the
            model-form comparison (:func:`gqcar.uncertainty.compare_orders`; needs
            ``covariance``).  A MODEL.json holds one order, so this is a second fit;
            without it the result says that order j+1 was not compared.
        order_selection: the fit's order-selection table (MODEL.json
            ``order_selection``): an order j+1 that it rejected is reported as such.

    Raises:
        ValueError: unknown wheel/method/proper, order out of range.
        UnstableChainError: G has unstable poles (module docstring).
    """
    if wheel not in CORNERS:
        raise ValueError(f"wheel must be one of {', '.join(CORNERS)}, got {wheel!r}")
    if proper not in ("keep", "drop", "zero_d"):
        raise ValueError(f"proper must be 'keep' or 'drop', got {proper!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    i = corner_index(wheel)
    G = ground_to_body(model, car)
    G, residualized = residualize_maxwell_artefacts(
        G, float(np.max(np.hypot(model.sigma, model.omega)))
    )
    p_all = G.poles()
    if np.any(p_all.real >= 0.0):
        bad = p_all[p_all.real >= 0.0]
        fast = maxwell_poles(model, car)
        why = (
            " (the Maxwell poles of the static compliance in series with the dampers: "
            "new damping below the test damping, or a compliance that is not positive "
            "definite)"
            if np.any(np.real(fast) > 0)
            else ""
        )
        raise UnstableChainError(
            f"G has {bad.size} unstable pole(s), largest real part {bad.real.max():.4g} "
            f"rad/s{why}; balanced reduction needs a stable system (the frequency-domain "
            "chain, gqcar.chain.chain_frequency_response, still applies)",
            bad,
        )
    G_ii = G.subsystem(i, i)
    if band_hz is not None:
        band_hz = (float(band_hz[0]), float(band_hz[1]))
    red = balred(G_ii, int(order), method=method, proper=proper, band_hz=band_hz)
    num, den = red.tf()
    poles = red.reduced.poles()
    modes = modes_of(poles)
    real = real_poles(poles)
    qc = QuarterCar.from_car(car, wheel)
    eq27 = qc.wheel_hop_eq27_hz()
    hop = wheel_hop_mode(modes, eq27)
    g_ii_modal = ModalSISO(G_ii)
    check = check_reduction(
        g_ii_modal, red.reduced, eq27, full_order_wheel_hop_mode(model, car, wheel).frequency_hz
    )
    unc = (
        None
        if covariance is None
        else propagate(
            model,
            covariance,
            car,
            wheel,
            uncertainty_grid_hz,
            order=int(order),
            method=method,
            proper=proper,
            band_hz=band_hz,
        )
    )
    rng, extra = _support(unc, model, sampling, hop, modes)
    status, values, comparison = _model_form(model, car, unc, rng, compare_with, order_selection)
    if comparison is not None and comparison.flag is not None:
        extra += (
            BuildWarning(
                BuildFlag.MODEL_FORM,
                {
                    "j": comparison.n_pairs[0],
                    "j1": comparison.n_pairs[1],
                    "max_z": comparison.max_z,
                    "percent": 100 * comparison.max_relative_difference,
                    "at_hz": comparison.at_hz,
                    "hop_z": comparison.hop_z,
                },
            ),
        )
    return BuildResult(
        model=model,
        car=car,
        wheel=wheel,
        G=G,
        G_ii=G_ii,
        reduction=red,
        num=np.asarray(num, float),
        den=np.asarray(den, float),
        modes=modes,
        real_poles=real,
        wheel_hop_mode=hop,
        wheel_hop_eq27_hz=eq27,
        quarter_car=qc,
        check=check,
        residualized=residualized,
        uncertainty=unc,
        sampling=sampling,
        supported=rng,
        model_form=comparison,
        model_form_status=status,
        model_form_values=values,
        input_diagnostics=extra,
        g_ii_modal=g_ii_modal,
    )


def _support(unc, model, sampling, hop, modes):
    """The supported range and the warnings for the hop and the poles of G_red outside it."""
    if unc is None or sampling is None:
        return None, ()
    rng = supported_range(unc, model, sampling.dt_s, sampling.duration_s)
    out = []
    for w in support_warnings(rng, hop.frequency_hz, [m.frequency_hz for m in modes]):
        values = {"frequency_hz": w.frequency_hz, "low_hz": w.low_hz, "high_hz": w.high_hz}
        if w.flag in (SupportFlag.HOP_ABOVE, SupportFlag.POLE_ABOVE):
            values["limit"] = rng.high_limit.value
        out.append(BuildWarning(_SUPPORT_FLAGS[w.flag], values))
    return rng, tuple(out)


def _model_form(model, car, unc, rng, compare_with, order_selection):
    """``(ModelFormStatus, its numbers, ModelFormComparison | None)`` of order j against j+1."""
    j = int(model.n_pairs)
    j1 = int(compare_with.n_pairs) if compare_with is not None else j + 1
    values: dict = {"j": j, "j1": j1}
    row = next((r for r in order_selection if int(r.get("n_pairs", -1)) == j1), None)
    if row is not None and row.get("admissible") is not None:
        values["j1_admissible"] = bool(row["admissible"])
    if unc is None:
        return ModelFormStatus.NO_UNCERTAINTY, values, None
    if compare_with is None:
        if row is not None and row.get("admissible") is False:
            values["verdict"] = str(row.get("verdict", "inadmissible"))
            return ModelFormStatus.NOT_ADMISSIBLE, values, None
        return ModelFormStatus.NOT_AVAILABLE, values, None
    comparison = compare_orders(model, unc, compare_with, car, rng)
    return ModelFormStatus.COMPARED, values, comparison


def frequency_domain_g_ii(model: ModalModel, car: CarParameters, f_hz, wheel: str = "FL"):
    """G_ii(j 2 pi f) by the pointwise frequency-domain chain: works for every fit."""
    i = corner_index(wheel)
    s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, float))
    return chain_frequency_response(model, car, s, "G")[:, i, i]
