"""Experiment advice: the standard errors a step test *would* give, before it is run.

For a vehicle model -- the bundled reference vehicle, or a fitted MODEL.json as
a stand-in for the car to be tested -- :func:`plan` predicts, per sample rate,
the standard error of the wheel hop and of |G_ii| in the hop band that a fit
of step tests of the given duration, force and displacement noise would have.
No Monte Carlo: the covariance of a least-squares fit at the true parameters is
the inverse Fisher information ``noise^2 (J^T J)^-1``, ``J`` the Jacobian of the
recorded displacements w.r.t. the fit's free parameters on the planned time
grid (:func:`gqcar.uncertainty.fisher_covariance`); it is then propagated
through the chain of the paper ("A generalized quarter car modelling approach
with frame flexibility and other nonlocal effects", eq. 16-25) by
:func:`gqcar.uncertainty.propagate`.

What the prediction assumes: white displacement noise of the given standard
deviation on every sample, an ideal step force, the fit's structure
(reciprocity; lateral symmetry for FL+RL tests; x(0) = x'(0) = 0) and the
modes of the vehicle model below :data:`MAX_MODE_HZ` as the fitted pairs.  It is
a lower bound when the fit has model error (too few pairs).  The standard
error scales as ``noise / force``; doubling the duration or the rate helps
only while the samples still carry the response.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.params import CarParameters

__all__ = [
    "HOP_BAND_HZ",
    "MAX_MODE_HZ",
    "PlanFlag",
    "PlanRow",
    "PoleResidueModel",
    "plan",
    "reference_model",
]

HOP_BAND_HZ = (8.0, 16.0)
"""The wheel-hop band whose mean relative standard error of |G_ii| is reported."""
MAX_MODE_HZ = 30.0
"""Modes of the reference vehicle above this are left out of the planned fit."""


@dataclass(frozen=True, eq=False)
class PoleResidueModel:
    """A modal model in pole-residue form (the fields :func:`gqcar.uncertainty.modal_arrays`
    reads): ``sigma``, ``omega`` (j,), ``residues_m_per_N`` (4, 4, j) [excited, point, k]."""

    sigma: np.ndarray
    omega: np.ndarray
    residues_m_per_N: np.ndarray
    static_compliance_m_per_N: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    info: dict = field(default_factory=dict)

    @property
    def n_pairs(self) -> int:
        return int(np.size(self.sigma))


def reference_model(vehicle=None, max_mode_hz: float = MAX_MODE_HZ) -> PoleResidueModel:
    """The reference vehicle's H(s) (test suspension) as poles and residues, modes below
    ``max_mode_hz``: ``R_k = C x_k y_k^H B / (y_k^H x_k)`` from its left and right
    eigenvectors (exact modal expansion, truncated)."""
    import scipy.linalg

    from gqcar.reference import fox_like

    veh = fox_like() if vehicle is None else vehicle
    ss = veh.body_state_space()
    lam, vl, vr = scipy.linalg.eig(ss.A, left=True, right=True)
    up = np.flatnonzero(
        (lam.imag > 1e-9 * np.abs(lam)) & (np.abs(lam) / (2 * math.pi) <= max_mode_hz)
    )
    up = up[np.argsort(lam[up].imag)]
    res = np.empty((4, 4, up.size), complex)
    for n, k in enumerate(up):
        x, y = vr[:, k], vl[:, k]
        R = np.outer(ss.C @ x, y.conj() @ ss.B) / np.vdot(y, x)  # [point, excited]
        res[:, :, n] = R.T
    return PoleResidueModel(
        sigma=-lam[up].real,
        omega=lam[up].imag,
        residues_m_per_N=res,
        info={"source": "reference vehicle (FOX-like)", "max_mode_hz": max_mode_hz},
    )


class PlanFlag(Enum):
    """Typed notes on a planned setting; each member carries its message."""

    ALIASED = "the Nyquist frequency is below the highest mode of the model: it would alias"
    HOP_NEAR_NYQUIST = "the wheel hop is above half the Nyquist frequency: few samples per period"
    RANK_DEFICIENT = "some parameters are not determined by such a test (rank-deficient)"

    @property
    def message(self) -> str:
        return self.value


@dataclass(frozen=True)
class PlanRow:
    """The predicted standard errors for one setting (SI; frequencies in Hz).

    Attributes:
        rate_hz, duration_s, force_N, noise_m: the setting; n_samples per test.
        hop_hz, hop_hz_std: wheel hop of the full-order G and its standard error.
        G_abs_at_hop, G_abs_std_at_hop: |G_ii| at the hop and its standard error.
        band_relative_std: mean over :data:`HOP_BAND_HZ` of std |G_ii| / |G_ii|.
        flags: :class:`PlanFlag` notes.
    """

    rate_hz: float
    duration_s: float
    force_N: float
    noise_m: float
    n_samples: int
    hop_hz: float
    hop_hz_std: float
    G_abs_at_hop: float
    G_abs_std_at_hop: float
    band_relative_std: float
    flags: frozenset[PlanFlag] = frozenset()

    def to_dict(self) -> dict:
        return {
            "rate_hz": self.rate_hz,
            "duration_s": self.duration_s,
            "force_N": self.force_N,
            "noise_m": self.noise_m,
            "n_samples": self.n_samples,
            "wheel_hop_hz": self.hop_hz,
            "wheel_hop_hz_std": self.hop_hz_std,
            "G_abs_at_hop": self.G_abs_at_hop,
            "G_abs_std_at_hop": self.G_abs_std_at_hop,
            "hop_band_relative_std": self.band_relative_std,
            "flags": sorted(f.name for f in self.flags),
        }


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name}: must be a positive finite number, got {value!r}")
    return v


def plan(
    model,
    car: CarParameters,
    rates_hz: Sequence[float],
    duration_s: float,
    force_N: float,
    noise_m: float,
    *,
    tests: Sequence[str] = CORNERS,
    wheel: str = "FL",
) -> tuple[PlanRow, ...]:
    """Predicted hop-band standard errors of a step-test campaign, one row per rate.

    Args:
        model: the vehicle (:func:`reference_model`, or a fitted ModalModel).
        car: the car of the build (suspensions, unsprung masses).
        rates_hz: sample rates to compare.
        duration_s: recording length per test.
        force_N: step force.
        noise_m: displacement noise standard deviation per sample.
        tests: corners stepped: all four, or FL and RL (lateral symmetry).
        wheel: corner i of G_ii.

    Raises:
        InputError: a non-positive or non-finite setting, an unknown corner, or a
            test set that does not determine the model.
    """
    from gqcar import uncertainty as U

    duration_s = _positive("duration", duration_s)
    force_N = _positive("force", force_N)
    noise_m = _positive("noise", noise_m)
    rates = [_positive("rate", r) for r in rates_hz]
    if not rates:
        raise InputError("rate: give at least one sample rate")
    tests = tuple(tests)
    bad = [c for c in tests if c not in CORNERS]
    if bad or wheel not in CORNERS:
        raise InputError(f"corners must be among {', '.join(CORNERS)}, got {bad or wheel}")
    half = set(tests) == {"FL", "RL"}
    try:
        st = U.fit_structure(model.n_pairs, tests, lateral_symmetry=half)
    except ValueError as err:
        raise InputError(f"tests {', '.join(tests)}: {err}") from None
    sigma, omega, _, _ = U.modal_arrays(model)
    top_hz = float(np.max(np.hypot(sigma, omega)) / (2 * math.pi))
    lo, hi = HOP_BAND_HZ
    band = np.geomspace(lo, hi, 17)
    rows = []
    for rate in rates:
        n = int(round(duration_s * rate)) + 1
        t = np.arange(n) / rate
        u = np.full(n, force_N)
        cov = U.fisher_covariance(model, st, [(c, t, u) for c in tests], noise_m)
        unc = U.propagate(model, cov, car, wheel, band, order=None)
        hop = unc.wheel_hop_full
        g, gs = unc.at(hop.frequency_hz) if hop is not None else (float("nan"),) * 2
        flags = set()
        if 0.5 * rate < top_hz:
            flags.add(PlanFlag.ALIASED)
        if hop is not None and hop.frequency_hz > 0.25 * rate:
            flags.add(PlanFlag.HOP_NEAR_NYQUIST)
        if cov.rank_deficient:
            flags.add(PlanFlag.RANK_DEFICIENT)
        rows.append(
            PlanRow(
                rate_hz=rate,
                duration_s=duration_s,
                force_N=force_N,
                noise_m=noise_m,
                n_samples=n,
                hop_hz=hop.frequency_hz if hop is not None else float("nan"),
                hop_hz_std=hop.frequency_hz_std if hop is not None else float("nan"),
                G_abs_at_hop=g,
                G_abs_std_at_hop=gs,
                band_relative_std=float(np.mean(unc.G_abs_std / unc.G_abs)),
                flags=frozenset(flags),
            )
        )
    return tuple(rows)


def format_table(rows: Sequence[PlanRow], wheel: str = "FL") -> str:
    """The rows as a text table (``gqcar plan``)."""
    lo, hi = HOP_BAND_HZ
    lines = [
        f"  {'rate [Hz]':>9} {'samples':>8} {'wheel hop [Hz]':>19} "
        f"{'|G_' + wheel + '| at hop':>22} {f'band {lo:g}-{hi:g} Hz':>15}",
    ]
    for r in rows:
        rel = 100 * r.G_abs_std_at_hop / r.G_abs_at_hop
        lines.append(
            f"  {r.rate_hz:>9.4g} {r.n_samples:>8d} {r.hop_hz:>9.3f} ± {r.hop_hz_std:<7.2g} "
            f"{r.G_abs_at_hop:>11.4f} ± {rel:>5.2g} % {100 * r.band_relative_std:>12.2g} %"
        )
        for f in sorted(r.flags, key=lambda f: f.name):
            lines.append(f"      NOTE: {f.message}")
    return "\n".join(lines)
