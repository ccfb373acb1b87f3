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

import math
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
from gqcar.uncertainty import ModelCovariance, Uncertainty, propagate

FORMAT = "gqcar.Result/1"

__all__ = [
    "HOP_BAND_HZ",
    "HOP_MAX_DAMPING",
    "BuildResult",
    "UnstableChainError",
    "build",
    "frequency_domain_g_ii",
    "residualize_maxwell_artefacts",
    "poly_text",
    "wheel_hop_mode_near",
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


def wheel_hop_mode_near(modes: list[Mode], estimate_hz: float) -> Mode:
    """The wheel-hop pair nearest the eq. (27) estimate (:func:`gqcar.lti.modes.wheel_hop_mode`)."""
    return wheel_hop_mode(modes, estimate_hz)


ARTEFACT_POLE_FACTOR = 100.0
"""An unstable real pole of G beyond this multiple of the fastest identified mode
(|p_k| of the fit) is a Maxwell artefact of the static compliance and is residualised."""

HSV_WARN_RATIO = 0.01
"""A first discarded Hankel singular value above this fraction of the largest is reported."""
HOP_WARN_RATIO = 1.2
"""A reduced-model hop pair further than this factor from eq. (27) is reported as not the hop."""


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
        wheel_hop_hz: natural frequency of the hop pair of G_red (:func:`wheel_hop_mode_near`).
        wheel_hop_eq27_hz: eq. (27) for this corner.
        quarter_car: the classic 2-DOF quarter car of this corner (Appendix D).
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
    def warnings(self) -> tuple[str, ...]:
        """Doubts about the reduction: a discarded Hankel singular value that is not small.

        ``2 * sum(discarded HSV)`` bounds the H-infinity error of the reduction; a
        first discarded value above :data:`HSV_WARN_RATIO` of the largest means a
        mode of G_ii is missing from G_red (the reference vehicle's 18.4 Hz frame
        torsion at order 6).
        """
        out = []
        hsv = self.hsv
        if self.order < hsv.size and hsv[self.order] > HSV_WARN_RATIO * hsv[0]:
            better = next(
                (k for k in range(self.order + 1, hsv.size) if hsv[k] <= HSV_WARN_RATIO * hsv[0]),
                hsv.size,
            )
            out.append(
                f"order {self.order} discards a Hankel singular value of {hsv[self.order]:.3g} "
                f"({100 * hsv[self.order] / hsv[0]:.1f}% of the largest; error bound "
                f"{self.reduction.error_bound:.3g}): G_red misses a mode of G_ii; order {better} "
                f"keeps every value above {100 * HSV_WARN_RATIO:g}%"
            )
        ratio = self.wheel_hop_hz / self.wheel_hop_eq27_hz
        if not 1 / HOP_WARN_RATIO <= ratio <= HOP_WARN_RATIO:
            out.append(
                f"G_red has no pole pair near the wheel-hop estimate of eq. (27) "
                f"({self.wheel_hop_eq27_hz:.2f} Hz): the nearest, {self.wheel_hop_hz:.2f} Hz, is "
                f"another mode; the reduction kept that mode instead of the hop: raise the order"
            )
        return tuple(out)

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
            lines += [f"  {x}" for x in self.uncertainty.summary_lines()]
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
        wheel_hop_mode=wheel_hop_mode_near(modes, eq27),
        wheel_hop_eq27_hz=eq27,
        quarter_car=qc,
        residualized=residualized,
        uncertainty=(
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
        ),
    )


def frequency_domain_g_ii(model: ModalModel, car: CarParameters, f_hz, wheel: str = "FL"):
    """G_ii(j 2 pi f) by the pointwise frequency-domain chain: works for every fit."""
    i = corner_index(wheel)
    s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, float))
    return chain_frequency_response(model, car, s, "G")[:, i, i]
