"""The classic 2-DOF quarter car (Appendix D, Table 7) and wheel-hop estimates (section 10.2).

Equations of motion, ground displacement u, sprung x_s, unsprung x_u::

    m_s x_s'' = -k_s (x_s - x_u) - c_s (x_s' - x_u')
    m_u x_u'' =  k_s (x_s - x_u) + c_s (x_s' - x_u') - k_t (x_u - u) - c_t (x_u' - u')

The tyre dashpot makes the input enter through u'.  A proper realisation
without u' uses the states ``z = [x_s, x_u, v_s, w]`` with
``w = x_u' - (c_t/m_u) u`` (so ``x_u' = w + (c_t/m_u) u``); substituting, the
u' terms cancel in ``w'`` and::

    x_s' = v_s
    x_u' = w + (c_t/m_u) u
    v_s' = [-k_s (x_s - x_u) - c_s (v_s - w)] / m_s  +  c_s c_t / (m_s m_u) u
    w'   = [k_s (x_s - x_u) - k_t x_u + c_s v_s - (c_s + c_t) w] / m_u
           + [k_t - c_t (c_s + c_t) / m_u] / m_u u

exactly (the matrices are in :meth:`QuarterCar.state_space`).  Outputs
``[x_s, x_u]`` with D = 0.  In the Laplace domain, with
``P_s = m_s s^2 + c_s s + k_s``, ``S = c_s s + k_s``, ``T = c_t s + k_t``,
``P_u = m_u s^2 + (c_s + c_t) s + k_s + k_t``::

    X_s / U = S T / (P_s P_u - S^2),   X_u / U = P_s T / (P_s P_u - S^2)

and the DC gain of both is 1 (Appendix D: "the steady-state displacement of
a quarter-car model for a unit step displacement input will necessarily be
unity").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gqcar.corners import FRONT_REAR, corner_index
from gqcar.lti.modes import HOP_BAND_HZ, HOP_MAX_DAMPING, wheel_hop_mode
from gqcar.lti.statespace import StateSpace
from gqcar.params import N_PER_MM, CarParameters

__all__ = [
    "PAPER_SPRUNG_MASS_KG",
    "QuarterCar",
    "wheel_hop_eq26_damping",
    "wheel_hop_eq27_hz",
    "wheel_hop_from_poles",
]

PAPER_SPRUNG_MASS_KG = 548.0 / 4.0
"""Table 7: a quarter of the 548 kg sprung mass (Appendix D)."""


@dataclass(frozen=True)
class QuarterCar:
    """2-DOF quarter-car parameters in SI units (kg, N/m, N s/m)."""

    sprung_mass_kg: float
    unsprung_mass_kg: float
    suspension_stiffness_N_per_m: float
    tyre_stiffness_N_per_m: float
    suspension_damping_Ns_per_m: float
    tyre_damping_Ns_per_m: float

    @classmethod
    def paper(cls) -> QuarterCar:
        """Table 7: 137 kg, 45 kg, K_s 23.6 N/mm, K_t 250 N/mm, C_s 0.62, C_t 0.05 N s/mm."""
        return cls(
            sprung_mass_kg=PAPER_SPRUNG_MASS_KG,
            unsprung_mass_kg=45.0,
            suspension_stiffness_N_per_m=23.6 * N_PER_MM,
            tyre_stiffness_N_per_m=250.0 * N_PER_MM,
            suspension_damping_Ns_per_m=0.62 * N_PER_MM,
            tyre_damping_Ns_per_m=0.05 * N_PER_MM,
        )

    @classmethod
    def from_car(
        cls,
        car: CarParameters,
        corner: str = "FL",
        sprung_mass_kg: float = PAPER_SPRUNG_MASS_KG,
    ) -> QuarterCar:
        """The quarter car of one corner: the *new* suspension (D_n) and that axle's wheel.

        ``sprung_mass_kg`` is not part of :class:`CarParameters` (the chain
        never needs it); the default is the paper's 548/4 kg.
        """
        axle = FRONT_REAR[corner_index(corner)]

        def pick(a) -> float:
            return float(getattr(a, axle))

        return cls(
            sprung_mass_kg=float(sprung_mass_kg),
            unsprung_mass_kg=pick(car.unsprung.mass_kg),
            suspension_stiffness_N_per_m=pick(car.suspension.stiffness_N_per_m),
            tyre_stiffness_N_per_m=pick(car.unsprung.tyre_stiffness_N_per_m),
            suspension_damping_Ns_per_m=pick(car.suspension.damping_Ns_per_m),
            tyre_damping_Ns_per_m=pick(car.unsprung.tyre_damping_Ns_per_m),
        )

    def state_space(self) -> StateSpace:
        """Ground displacement u -> [x_s, x_u] (m/m).

        States ``[x_s, x_u, v_s, x_u' - (c_t/m_u) u]``.

        Exact and proper (D = 0) despite the tyre dashpot; module docstring.
        """
        ms, mu = self.sprung_mass_kg, self.unsprung_mass_kg
        ks, kt = self.suspension_stiffness_N_per_m, self.tyre_stiffness_N_per_m
        cs, ct = self.suspension_damping_Ns_per_m, self.tyre_damping_Ns_per_m
        A = np.array(
            [
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [-ks / ms, ks / ms, -cs / ms, cs / ms],
                [ks / mu, -(ks + kt) / mu, cs / mu, -(cs + ct) / mu],
            ]
        )
        B = np.array(
            [
                [0.0],
                [ct / mu],
                [cs * ct / (ms * mu)],
                [(kt - ct * (cs + ct) / mu) / mu],
            ]
        )
        C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
        return StateSpace(A, B, C, np.zeros((2, 1)))

    def transfer_functions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(num_s, num_u, den)``: X_s/U and X_u/U as polynomial coefficients (descending)."""
        ms, mu = self.sprung_mass_kg, self.unsprung_mass_kg
        ks, kt = self.suspension_stiffness_N_per_m, self.tyre_stiffness_N_per_m
        cs, ct = self.suspension_damping_Ns_per_m, self.tyre_damping_Ns_per_m
        Ps = np.array([ms, cs, ks])
        Pu = np.array([mu, cs + ct, ks + kt])
        S = np.array([cs, ks])
        T = np.array([ct, kt])
        den = np.polysub(np.polymul(Ps, Pu), np.polymul(S, S))
        return np.polymul(S, T), np.polymul(Ps, T), den

    def wheel_hop_eq27_hz(self) -> float:
        """Eq. (27) for this corner: sqrt((K_t + K_s) / M_u) / (2 pi)."""
        return wheel_hop_eq27_hz(
            self.unsprung_mass_kg, self.tyre_stiffness_N_per_m, self.suspension_stiffness_N_per_m
        )


def wheel_hop_eq27_hz(
    unsprung_mass_kg: float,
    tyre_stiffness_N_per_m: float,
    suspension_stiffness_N_per_m: float,
) -> float:
    """Wheel-hop estimate of eq. (26)-(27), sprung mass held still: sqrt((K_t + K_s)/M_u) / 2 pi.

    Table 4: 33.75, 45, 56.25 kg with K_t = 250 N/mm, K_s = 23.6 N/mm give
    14.3, 12.4, 11.1 Hz.
    """
    if unsprung_mass_kg <= 0:
        raise ValueError(f"unsprung mass must be positive, got {unsprung_mass_kg} kg")
    k = tyre_stiffness_N_per_m + suspension_stiffness_N_per_m
    return math.sqrt(k / unsprung_mass_kg) / (2.0 * math.pi)


def wheel_hop_eq26_damping(
    unsprung_mass_kg: float,
    tyre_stiffness_N_per_m: float,
    suspension_stiffness_N_per_m: float,
    tyre_damping_Ns_per_m: float,
    suspension_damping_Ns_per_m: float,
) -> float:
    """Damping ratio of eq. (26): (C_t + C_s) / (2 sqrt((K_t + K_s) M_u))."""
    k = tyre_stiffness_N_per_m + suspension_stiffness_N_per_m
    c = tyre_damping_Ns_per_m + suspension_damping_Ns_per_m
    return c / (2.0 * math.sqrt(k * unsprung_mass_kg))


def wheel_hop_from_poles(
    sys_or_poles: StateSpace | np.ndarray,
    band_hz: tuple[float, float] = HOP_BAND_HZ,
    max_damping: float = HOP_MAX_DAMPING,
) -> float:
    """Wheel-hop natural frequency in Hz: the fastest pole pair in ``band_hz`` with damping
    below ``max_damping`` (:func:`gqcar.lti.modes.wheel_hop_mode` without an estimate).

    ``NoWheelHopError`` (a ValueError) when no pair qualifies.
    """
    return wheel_hop_mode(sys_or_poles, None, band_hz, max_damping).frequency_hz
