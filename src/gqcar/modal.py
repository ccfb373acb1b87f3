"""The fitted modal model of the step responses (eq. 1-5), in car terms.

``coefficients_m_per_N[e, p, :]`` are the coefficients of the displacement of
body point ``p`` (FL, FR, RL, RR) per newton of a step force at corner ``e``,
on the basis of eq. (2)::

    q(t) = [1, e^{-s1 t} sin w1 t, e^{-s1 t} cos w1 t, ..., e^{-sj t} sin wj t, e^{-sj t} cos wj t]

so that ``x_p(t) = coefficients_m_per_N[e, p] @ q(t)`` in metres per newton.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gqcar.corners import CORNERS

FORMAT = "gqcar.ModalModel/1"


@dataclass(frozen=True, eq=False)
class ModalModel:
    """Shared decay rates and frequencies with per-test, per-point coefficients.

    Attributes:
        sigma: (j,) decay rates in 1/s, ordered by increasing ``omega``.
        omega: (j,) damped angular frequencies in rad/s.
        coefficients_m_per_N: (4, 4, 2j+1) coefficients, [excited, point, basis].
        zero_initial_displacement: the fit imposed x(0) = 0 on every channel.
        zero_initial_velocity: the fit imposed x'(0) = 0 on every channel.
        info: free-form provenance (fit statistics, source files).
    """

    sigma: np.ndarray
    omega: np.ndarray
    coefficients_m_per_N: np.ndarray
    zero_initial_displacement: bool = False
    zero_initial_velocity: bool = False
    info: dict = field(default_factory=dict)

    @property
    def n_pairs(self) -> int:
        return int(np.size(self.sigma))

    def step_response(self, t: np.ndarray) -> np.ndarray:
        """(4, 4, n) displacement per newton at times ``t`` (eq. 1)."""
        t = np.asarray(t, dtype=float)
        decay = np.exp(-np.outer(self.sigma, t))
        phase = np.outer(self.omega, t)
        basis = np.empty((2 * self.n_pairs + 1, t.size))
        basis[0] = 1.0
        basis[1::2] = decay * np.sin(phase)
        basis[2::2] = decay * np.cos(phase)
        return np.einsum("epk,kn->epn", self.coefficients_m_per_N, basis)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """MODEL.json content (CONTRACT section 4): sigma, omega, coefficients per test and
        channel, units; ``info`` carries the force normalisation and fit statistics."""
        coeffs = {
            e: {p: self.coefficients_m_per_N[i, k].tolist() for k, p in enumerate(CORNERS)}
            for i, e in enumerate(CORNERS)
        }
        return {
            "format": FORMAT,
            "sigma": np.asarray(self.sigma, float).tolist(),
            "omega": np.asarray(self.omega, float).tolist(),
            "units": {
                "sigma": "1/s",
                "omega": "rad/s",
                "time": "s",
                "coefficients": "m/N (displacement per newton of step force)",
            },
            "basis": "[1, exp(-sigma_k t) sin(omega_k t), exp(-sigma_k t) cos(omega_k t), ...]",
            "coefficients_m_per_N": coeffs,
            "zero_initial_displacement": bool(self.zero_initial_displacement),
            "zero_initial_velocity": bool(self.zero_initial_velocity),
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "MODEL.json") -> ModalModel:
        """Inverse of :meth:`to_dict`; ``ValueError`` naming ``source`` and the key on bad input."""
        try:
            if d.get("format") != FORMAT:
                raise ValueError(f"format is {d.get('format')!r}, expected {FORMAT!r}")
            sigma = np.asarray(d["sigma"], float)
            omega = np.asarray(d["omega"], float)
            if sigma.ndim != 1 or sigma.shape != omega.shape or sigma.size == 0:
                raise ValueError("sigma and omega must be equally long non-empty lists")
            j = sigma.size
            coeffs = np.empty((4, 4, 2 * j + 1))
            for i, e in enumerate(CORNERS):
                for k, p in enumerate(CORNERS):
                    row = np.asarray(d["coefficients_m_per_N"][e][p], float)
                    if row.shape != (2 * j + 1,):
                        raise ValueError(
                            f"coefficients_m_per_N.{e}.{p} has {row.size} entries, "
                            f"expected {2 * j + 1}"
                        )
                    coeffs[i, k] = row
            if not (
                np.all(np.isfinite(sigma))
                and np.all(np.isfinite(omega))
                and np.all(np.isfinite(coeffs))
            ):
                raise ValueError("non-finite values")
            return cls(
                sigma=sigma,
                omega=omega,
                coefficients_m_per_N=coeffs,
                zero_initial_displacement=bool(d.get("zero_initial_displacement", False)),
                zero_initial_velocity=bool(d.get("zero_initial_velocity", False)),
                info=dict(d.get("info", {})),
            )
        except KeyError as err:
            raise ValueError(f"{source}: missing key {err.args[0]!r}") from None
        except (TypeError, ValueError) as err:
            msg = str(err)
            raise ValueError(msg if msg.startswith(source) else f"{source}: {msg}") from None
