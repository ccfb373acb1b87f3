"""Typed car parameters in SI units (the car TOML of docs/formats.md).

The boundary (TOML, CLI) speaks N/mm and N s/mm; everything in here is N/m,
N s/m and kg.  The conversion happens in exactly one place,
``gqcar.io.car_toml`` (``_to_si``, ``_from_si``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    import numpy as np

N_PER_MM = 1e3
"""1 N/mm in N/m (and 1 N s/mm in N s/m)."""


@dataclass(frozen=True)
class Axles:
    """A front and a rear value; front applies to FL and FR, rear to RL and RR."""

    front: float
    rear: float

    def per_corner(self) -> np.ndarray:
        """The 4 values in corner order FL, FR, RL, RR."""
        import numpy as np  # here, not at import: the CLI reads car files without numpy

        return np.array([self.front, self.front, self.rear, self.rear], dtype=float)

    def scaled(self, front: float = 1.0, rear: float = 1.0) -> Axles:
        return Axles(self.front * front, self.rear * rear)


@dataclass(frozen=True)
class Suspension:
    """Spring-dashpot between body point B_i and the wheel (eq. 14): D(s) = K + C s."""

    stiffness_N_per_m: Axles
    damping_Ns_per_m: Axles


@dataclass(frozen=True)
class Unsprung:
    """Unsprung mass and tyre (spring-dashpot to the ground) per axle (Table 3)."""

    mass_kg: Axles
    tyre_stiffness_N_per_m: Axles
    tyre_damping_Ns_per_m: Axles


@dataclass(frozen=True)
class Geometry:
    """Optional ``[geometry]`` of the car TOML: wheelbase and track in metres (both > 0).

    Used by the ride analysis (:mod:`gqcar.ride`): the rear wheels see the road
    ``wheelbase_m / v`` later than the front ones, the left and right tracks are
    ``track_m`` apart; the body points B1..B4 are taken above the contact points,
    at ``(+-wheelbase_m / 2, +-track_m / 2)``.
    """

    wheelbase_m: float
    track_m: float


class CornerParameters(NamedTuple):
    """Per-corner SI parameters, each (..., 4) in corner order FL, FR, RL, RR.

    ``k_old, c_old``: test suspension (D_o, N/m, N s/m); ``k_new, c_new``: new
    suspension (D_n); ``m_u`` (kg), ``k_t``, ``c_t``: unsprung mass and tyre
    (eq. 14, 19-25).  The field order is the argument order of
    :func:`gqcar.chain.chain_matrices`, so ``chain_matrices(body, *p)`` works.
    Numpy arrays from :meth:`CarParameters.corner_arrays`; any array type (e.g.
    traced JAX arrays, or stacked ``(N, 4)`` variants) in the traceable code.
    """

    k_old: np.ndarray
    c_old: np.ndarray
    k_new: np.ndarray
    c_new: np.ndarray
    m_u: np.ndarray
    k_t: np.ndarray
    c_t: np.ndarray


@dataclass(frozen=True)
class CarParameters:
    """Everything the chain H -> Hf -> Hn -> G needs besides the fitted H(s).

    ``test`` is the suspension the step tests were recorded with (D_o),
    ``suspension`` the new one (D_n), ``unsprung`` the wheels (eq. 19-25).
    ``extra`` keeps optional tables (e.g. ``{"reduction": {"order": 6}}``).
    """

    test: Suspension
    suspension: Suspension
    unsprung: Unsprung
    extra: dict = field(default_factory=dict)
    geometry: Geometry | None = None

    def replace(self, **changes) -> CarParameters:
        return replace(self, **changes)

    def corner_arrays(self) -> CornerParameters:
        """The (4,) SI numpy arrays of the test and new suspension and the wheels."""
        return CornerParameters(
            self.test.stiffness_N_per_m.per_corner(),
            self.test.damping_Ns_per_m.per_corner(),
            self.suspension.stiffness_N_per_m.per_corner(),
            self.suspension.damping_Ns_per_m.per_corner(),
            self.unsprung.mass_kg.per_corner(),
            self.unsprung.tyre_stiffness_N_per_m.per_corner(),
            self.unsprung.tyre_damping_Ns_per_m.per_corner(),
        )


def paper_baseline() -> CarParameters:
    """The paper's Table 2 (original -> new suspension) and Table 3 (unsprung) values."""
    mm = N_PER_MM
    return CarParameters(
        test=Suspension(Axles(25.0 * mm, 30.0 * mm), Axles(0.50 * mm, 0.75 * mm)),
        suspension=Suspension(Axles(23.6 * mm, 34.9 * mm), Axles(0.62 * mm, 0.76 * mm)),
        unsprung=Unsprung(
            Axles(45.0, 50.0), Axles(250.0 * mm, 275.0 * mm), Axles(0.05 * mm, 0.06 * mm)
        ),
    )
