"""Poles as modes, and the wheel-hop pair (section 10.2, Table 4): the one home of both.

A :class:`Mode` is a complex pole pair ``p, conj(p)`` (``Im p > 0`` kept) with its
undamped natural frequency ``|p| / 2 pi`` and damping ratio ``-Re p / |p|``;
:func:`modes_of` lists them for a system or an array of poles, :func:`real_poles`
the real poles (which are not modes).

:func:`wheel_hop_mode` picks the wheel-hop pair among the modes in
:data:`HOP_BAND_HZ` with damping below :data:`HOP_MAX_DAMPING`: the one nearest
(in log frequency) to an estimate when one is given -- eq. (27), the sprung mass
held still, is within ~5 % of the true hop in every case of Table 4, much closer
than any body or frame mode -- else the fastest.  The estimate matters: a reduced
model of order >= 8 of a car with a flexible frame keeps a frame mode above the
hop (18.4 Hz torsion on the reference vehicle), which "the fastest pair" would
report as wheel hop.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from gqcar.lti.statespace import StateSpace

__all__ = [
    "HOP_BAND_HZ",
    "HOP_MAX_DAMPING",
    "Mode",
    "NoWheelHopError",
    "modes_of",
    "real_poles",
    "wheel_hop_mode",
]

HOP_BAND_HZ = (5.0, 30.0)
"""Natural frequencies (Hz, inclusive) considered for wheel hop."""
HOP_MAX_DAMPING = 0.7
"""Pairs with at least this damping ratio are not taken for wheel hop."""

_REAL_RTOL = 1e-9


class Mode(NamedTuple):
    """A complex pole pair: natural frequency |p|/2pi (Hz), damping -Re p/|p|, pole (Im > 0)."""

    frequency_hz: float
    damping_ratio: float
    pole: complex

    @property
    def sigma_per_s(self) -> float:
        """Decay rate ``-Re p`` (the paper's sigma)."""
        return -self.pole.real

    @property
    def omega_rad_s(self) -> float:
        """Damped angular frequency ``Im p`` (the paper's omega)."""
        return self.pole.imag

    @classmethod
    def from_pole(cls, p: complex) -> Mode:
        p = complex(p)
        if p.imag < 0:
            p = p.conjugate()
        return cls(abs(p) / (2.0 * math.pi), -p.real / abs(p), p)


class NoWheelHopError(ValueError):
    """No pole pair qualifies as wheel hop (``modes`` lists what there was)."""

    def __init__(self, band_hz: tuple[float, float], max_damping: float, modes: list[Mode]):
        self.band_hz = band_hz
        self.max_damping = max_damping
        self.modes = modes
        found = ", ".join(f"{m.frequency_hz:.3g} Hz (zeta {m.damping_ratio:.2f})" for m in modes)
        super().__init__(
            f"no pole pair in {band_hz[0]}-{band_hz[1]} Hz with damping < {max_damping}; "
            f"modes: {found or 'none'}"
        )


def _poles(sys_or_poles: StateSpace | np.ndarray) -> np.ndarray:
    if isinstance(sys_or_poles, StateSpace):
        return sys_or_poles.poles()
    return np.asarray(sys_or_poles, dtype=complex).ravel()


def modes_of(sys_or_poles: StateSpace | np.ndarray) -> list[Mode]:
    """The complex pole pairs as :class:`Mode` (one per pair, Im p > 0), sorted by frequency."""
    p = _poles(sys_or_poles)
    upper = p[p.imag > _REAL_RTOL * np.maximum(np.abs(p), 1e-300)]
    return sorted((Mode.from_pole(q) for q in upper), key=lambda m: m.frequency_hz)


def real_poles(sys_or_poles: StateSpace | np.ndarray) -> np.ndarray:
    """The real poles (rad/s), ascending."""
    p = _poles(sys_or_poles)
    return np.sort(p[np.abs(p.imag) <= _REAL_RTOL * np.maximum(np.abs(p), 1e-300)].real)


def wheel_hop_mode(
    modes: Iterable[Mode] | StateSpace | np.ndarray,
    estimate_hz: float | None = None,
    band_hz: tuple[float, float] = HOP_BAND_HZ,
    max_damping: float = HOP_MAX_DAMPING,
) -> Mode:
    """The wheel-hop pair (module docstring): nearest to ``estimate_hz``, else the fastest.

    ``modes``: a list of :class:`Mode`, a system or an array of poles.

    Raises:
        NoWheelHopError: no pair in ``band_hz`` with damping below ``max_damping``.
    """
    if isinstance(modes, StateSpace | np.ndarray):
        modes = modes_of(modes)
    modes = list(modes)
    lo, hi = band_hz
    cands = [m for m in modes if lo <= m.frequency_hz <= hi and m.damping_ratio < max_damping]
    if not cands:
        raise NoWheelHopError(band_hz, max_damping, modes)
    if estimate_hz is None:
        return max(cands, key=lambda m: m.frequency_hz)
    return min(cands, key=lambda m: abs(math.log(m.frequency_hz / estimate_hz)))
