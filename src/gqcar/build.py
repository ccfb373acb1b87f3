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
``|s| / |pole|``) when they lie above :data:`ARTEFACT_POLE_FACTOR` times the
fastest identified mode, and says so in :attr:`BuildResult.residualized`;
any other unstable pole raises :class:`UnstableChainError` (the
frequency-domain chain, :func:`frequency_domain_g_ii`, still works).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gqcar.chain import chain_frequency_response, ground_to_body, maxwell_poles
from gqcar.corners import CORNERS, corner_index
from gqcar.lti.modes import HOP_BAND_HZ, HOP_MAX_DAMPING, Mode, modes_of, real_poles, wheel_hop_mode
from gqcar.lti.reduction import BalredResult, balred
from gqcar.lti.residualize import residualize
from gqcar.lti.statespace import StateSpace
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
    "HOP_BAND_HZ",
    "HOP_MAX_DAMPING",
    "BuildFlag",
    "BuildResult",
    "BuildWarning",
    "ModelFormStatus",
    "Sampling",
    "UnstableChainError",
    "build",
    "frequency_domain_g_ii",
    "residualize_maxwell_artefacts",
    "poly_text",
]


class UnstableChainError(ValueError):
    """G has poles in the right half-plane: nothing to reduce (``poles`` lists them, rad/s)."""

    def __init__(self, message: str, poles: np.ndarray):
        super().__init__(message)
        self.poles = poles


def residualize_maxwell_artefacts(
    G: StateSpace, fastest_mode_rad_s: float
) -> tuple[StateSpace, tuple[float, ...]]:
    """``G`` without its unstable Maxwell-artefact poles, and those poles (rad/s).

    An unstable pole beyond :data:`ARTEFACT_POLE_FACTOR` times the fastest
    identified mode is replaced by its steady state (module docstring); other
    poles are left as they are.
    """
    p_all = G.poles()
    artefact = (p_all.real > 0.0) & (np.abs(p_all) > ARTEFACT_POLE_FACTOR * fastest_mode_rad_s)
    if not np.any(artefact):
        return G, ()
    poles = tuple(float(p.real) for p in np.sort_complex(p_all[artefact]))
    return residualize(G, artefact), poles


ARTEFACT_POLE_FACTOR = 100.0
"""An unstable real pole of G beyond this multiple of the fastest identified mode
(|p_k| of the fit) is a Maxwell artefact of the static compliance and is residualised."""

HSV_WARN_RATIO = 0.01
"""A first discarded Hankel singular value above this fraction of the largest is reported."""
HOP_WARN_RATIO = 1.2
"""A reduced-model hop pair further than this factor from eq. (27) is reported as not the hop."""


class BuildFlag(enum.Enum):
    """A doubt about a build; each member carries the template of its message.

    Code decides by member (``flag in result.flags``), never by text: the
    human-readable :attr:`BuildResult.warnings` are made from the members and
    the numbers of their :class:`BuildWarning`; RESULT.json keeps the texts
    (``warnings``) and the member names (``flags``).
    """

    HANKEL_VALUE_DISCARDED = (
        "order {order} discards a Hankel singular value of {hsv:.3g} "
        "({percent:.1f}% of the largest; error bound {error_bound:.3g}): G_red misses a mode "
        "of G_ii; order {better} keeps every value above {limit_percent:g}%"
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

        * :attr:`BuildFlag.HANKEL_VALUE_DISCARDED`: ``2 * sum(discarded HSV)`` bounds the
          H-infinity error of the reduction; a first discarded value above
          :data:`HSV_WARN_RATIO` of the largest means a mode of G_ii is missing from
          G_red (the reference vehicle's 18.4 Hz frame torsion at order 6);
        * :attr:`BuildFlag.NO_HOP_PAIR`: the pair of G_red nearest eq. (27) is further
          than :data:`HOP_WARN_RATIO` from it;
        * the supported-range and model-form flags (:attr:`input_diagnostics`).
        """
        out = []
        hsv = self.hsv
        if self.order < hsv.size and hsv[self.order] > HSV_WARN_RATIO * hsv[0]:
            better = next(
                (k for k in range(self.order + 1, hsv.size) if hsv[k] <= HSV_WARN_RATIO * hsv[0]),
                hsv.size,
            )
            out.append(
                BuildWarning(
                    BuildFlag.HANKEL_VALUE_DISCARDED,
                    {
                        "order": int(self.order),
                        "hsv": float(hsv[self.order]),
                        "percent": float(100 * hsv[self.order] / hsv[0]),
                        "error_bound": float(self.reduction.error_bound),
                        "better": int(better),
                        "limit_percent": 100 * HSV_WARN_RATIO,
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
                "error_bound_hinf": self.reduction.error_bound,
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
            "uncertainty": None if self.uncertainty is None else self.uncertainty.to_dict(),
            "warnings": list(self.warnings),
            "flags": [w.flag.name for w in self.diagnostics],
            "diagnostics": [w.to_dict() for w in self.diagnostics],
            "supported_range": None if self.supported is None else self.supported.to_dict(),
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
            f"(method {self.reduction.method}, proper={self.reduction.proper})",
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
    red = balred(G_ii, int(order), method=method, proper=proper)
    num, den = red.tf()
    poles = red.reduced.poles()
    modes = modes_of(poles)
    real = real_poles(poles)
    qc = QuarterCar.from_car(car, wheel)
    eq27 = qc.wheel_hop_eq27_hz()
    hop = wheel_hop_mode(modes, eq27)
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
        residualized=residualized,
        uncertainty=unc,
        sampling=sampling,
        supported=rng,
        model_form=comparison,
        model_form_status=status,
        model_form_values=values,
        input_diagnostics=extra,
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
