"""Static loads from the fitted model: rigid-body mass properties and the corner loads.

The car TOML has no sprung mass, yet the static tyre load (to judge the dynamic
one against) and the classic quarter car (its sprung mass per corner) need
one.  Both are taken from the fitted receptance and the ``[geometry]``:

1. **Mass line.**  A step force ``f`` at t = 0+ accelerates the body by
   ``x''(0+) = M_c^-1 f``: springs and dampers do not act yet.  In the
   frequency domain ``M_c^-1 = lim s^2 (H(s) - H(inf))``.  It is read off ``H``
   on the imaginary axis far above the fitted modes: ``-W^2 Re H(jW) = -W^2 D
   + M_c^-1 - m3 / W^2 + O(W^-4)`` (``D = H(inf)``, the odd terms are
   imaginary), three frequencies ``W, 2W, 4W`` with ``W = 100 max |p_k|``
   eliminate ``D`` and ``m3`` (remaining error ``~ 1e-8``).  For the body modes
   of a fit (the rigid heave, pitch and roll on the suspension) this is
   ``J M^-1 J^T``, with ``J`` (4 x 3) the rigid motion of the body points
   ``w_i = h + phi y_i - theta x_i`` at ``(+-wheelbase/2, +-track/2)`` (ISO
   axes, origin mid-wheelbase on the centre line, pitch nose down, as in
   :mod:`gqcar.reference`).
2. **Rigid mass matrix.**  ``M^-1 = J^+ M_c^-1 J^+T`` (least squares: a warp
   (frame-torsion) mode in the fit, orthogonal to the rigid patterns, drops
   out); ``M = [m, m y_c, -m x_c; ...]`` gives the sprung mass ``m`` and the
   centre of mass ``(x_c, y_c)``.
3. **Corner loads.**  The rigid body on the four corner springs ``k_eff =
   k_s k_t / (k_s + k_t)`` (new suspension in series with the tyre) under
   gravity: ``J^T K J q = g M[0, :]``, sprung load ``F = K J q`` (N, positive
   in compression).  ``sum F = m g``, the moments balance; the fourth condition
   is the rigid body's compatibility (no warp), so the load split between
   diagonals follows the springs, as for a real car on its springs.

The static tyre load is ``F_i + m_u,i g``; the classic quarter car of corner
``i`` gets the sprung mass ``F_i / g``, so both models carry the same weight.
A fit that is far from rigid-body-like below its highest mode (or fitted
without enough modes) gives a poor ``m``: it is reported (``ride.json``
``static``) so that it can be checked against the car's known mass.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from gqcar.modal import ModalModel
from gqcar.params import Geometry
from gqcar.receptance import receptance_frequency_response

__all__ = [
    "GRAVITY_MPS2",
    "MassProperties",
    "corner_points",
    "mass_line",
    "mass_properties",
    "rigid_jacobian",
    "static_sprung_loads",
]

GRAVITY_MPS2 = 9.80665
"""Standard gravity (m/s^2)."""
MASS_LINE_FACTOR = 100.0
"""The mass line is read at W = this factor times the largest fitted |p_k|."""


class MassProperties(NamedTuple):
    """Rigid-body properties estimated from the fit (module docstring)."""

    mass_kg: float
    x_cg_m: float
    y_cg_m: float
    matrix: np.ndarray  # (3, 3) M in (heave m, roll rad, pitch rad) about the origin


def corner_points(geometry: Geometry) -> np.ndarray:
    """(4, 2) ``(x, y)`` of B1..B4 (FL, FR, RL, RR): ``(+-L/2, +-t/2)``, x forward, y left."""
    a, b = 0.5 * geometry.wheelbase_m, 0.5 * geometry.track_m
    return np.array([[a, b], [a, -b], [-a, b], [-a, -b]])


def rigid_jacobian(geometry: Geometry) -> np.ndarray:
    """(4, 3) ``J``: ``w_i = h + phi y_i - theta x_i`` (heave, roll, pitch nose down)."""
    xy = corner_points(geometry)
    return np.column_stack([np.ones(4), xy[:, 1], -xy[:, 0]])


def mass_line(h_of_s, w_rad_s: float) -> np.ndarray:
    """``lim s^2 (H(s) - H(inf))`` (4, 4) from ``h_of_s`` at ``jW, 2jW, 4jW`` (module doc)."""
    w = w_rad_s * np.array([1.0, 2.0, 4.0])
    g = -(w**2)[:, None, None] * np.real(h_of_s(1j * w))  # (3, 4, 4)
    # g(W) = -W^2 D + M0 - m3 W^-2: solve the 3x3 system per entry
    V = np.column_stack([-(w**2), np.ones(3), -(w**-2.0)])
    coef = np.linalg.solve(V, g.reshape(3, 16))
    m0 = coef[1].reshape(4, 4)
    return 0.5 * (m0 + m0.T)


def mass_properties(model: ModalModel, geometry: Geometry) -> MassProperties:
    """Sprung mass and centre of mass from the fitted model's mass line (module docstring)."""
    pmax = float(np.max(np.hypot(model.sigma, model.omega)))
    m0 = mass_line(lambda s: receptance_frequency_response(model, s), MASS_LINE_FACTOR * pmax)
    J = rigid_jacobian(geometry)
    # M^-1 = J^+ M0 J^+T with J^+ from a least-squares solve (no explicit inverse)
    Jp = np.linalg.lstsq(J, np.eye(4), rcond=None)[0]  # (3, 4)
    minv = Jp @ m0 @ Jp.T
    M = np.linalg.solve(0.5 * (minv + minv.T), np.eye(3))
    M = 0.5 * (M + M.T)
    m = float(M[0, 0])
    return MassProperties(m, float(-M[0, 2] / m), float(M[0, 1] / m), M)


def static_sprung_loads(mass_row, J, k_eff):
    """Sprung static load per corner (N): ``F = K J q``, ``J^T K J q = g M[0, :]`` (jnp).

    ``mass_row`` = ``M[0, :]`` = ``m [1, y_c, -x_c]``; ``k_eff`` (..., 4) corner
    stiffness in series with the tyre.  Traceable and differentiable in ``k_eff``.
    """
    J = jnp.asarray(J)
    KJ = k_eff[..., :, None] * J
    q = jnp.linalg.solve(J.T @ KJ, GRAVITY_MPS2 * jnp.asarray(mass_row))
    return KJ @ q
