"""Vehicle outputs from the four ground inputs, pointwise in frequency (eq. 12-25).

From the receptance ``H(s)`` of the body on the *test* suspension (eq. 6-7) the
paper's chain (:func:`gqcar.chain.chain_from_receptance`, the one implementation
of these formulas) gives, at each complex ``s`` (``D(s) = K + C s`` per corner,
eq. 14)::

    Hf = (I + H (Dn - Do))^-1 H                                   (eq. 16)
    Hn = Hf Dn                                                    (eq. 18)
    Cw = M_u s^2 + Dn + Dt,  A = Cw^-1 Dn,  B = -Cw^-1 Dt           (eq. 21-23)
    G  = Hn (A Hn - I)^-1 B                                       (eq. 25)

and, from the unsprung-mass equation ``m_u x_u'' = Dn (x - x_u) + Dt (u_g - x_u)``
(sign conventions of :mod:`gqcar.chain`), ``X_u = Cw^-1 (Dn X + Dt U_g) = A X - B U_g``.
Every output is then a 4x4 transfer matrix from the ground displacements
``U_g`` under FL, FR, RL, RR (m):

* ``body_displacement``   ``X = G U_g`` at B1..B4 (m/m);
* ``body_acceleration``   ``s^2 G`` ((m/s^2)/m);
* ``unsprung_displacement``  ``T_u = A G - B`` (m/m);
* ``tyre_deflection``     ``U_g - X_u``: ``I - T_u`` (compression positive, m/m);
* ``tyre_load``           ``Dt (U_g - X_u)``: the dynamic tyre force on the wheel,
  positive up (more load), N/m;
* ``suspension_travel``   ``X - X_u``: ``G - T_u`` (extension positive, m/m).

The same outputs of the classic 2-DOF quarter car (:mod:`gqcar.quarter_car`,
``X_s/U = S T / Delta``, ``X_u/U = P_s T / Delta``) per corner are given by
:func:`quarter_car_outputs` (diagonal: each wheel on its own road).

All functions here are ``jax.numpy`` and traceable: vectorise them over
frequencies, speeds and parameter variants with broadcasting / ``vmap`` and
differentiate them w.r.t. the per-corner parameters.  Call them inside
``expfit.numerics()`` (float64).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from gqcar.chain import chain_from_receptance
from gqcar.modal import ModalModel
from gqcar.params import CornerParameters
from gqcar.receptance import receptance_frequency_response

__all__ = [
    "CornerParameters",
    "Outputs",
    "outputs_from_receptance",
    "quarter_car_outputs",
    "vehicle_outputs",
]

OUTPUT_NAMES = (
    "body_displacement",
    "body_acceleration",
    "unsprung_displacement",
    "tyre_deflection",
    "tyre_load",
    "suspension_travel",
)


class Outputs(NamedTuple):
    """Transfer from the four ground displacements to each output (module docstring).

    Generalized model: each field (..., F, 4, 4), ``[..., k, p, e]`` = output at
    corner p per metre of ground input under wheel e.  Quarter car: (..., F, 4),
    output of corner p per metre under its own wheel.
    """

    body_displacement: jnp.ndarray
    body_acceleration: jnp.ndarray
    unsprung_displacement: jnp.ndarray
    tyre_deflection: jnp.ndarray
    tyre_load: jnp.ndarray
    suspension_travel: jnp.ndarray


def outputs_from_receptance(H, p: CornerParameters, s) -> Outputs:
    """All outputs from ``H`` (..., F, 4, 4) at ``s`` (..., F) (eq. 16-25; module docstring).

    The chain itself is :func:`gqcar.chain.chain_from_receptance` (four-by-four
    complex solves per point, no inverses); ``p`` fields broadcast against
    ``(..., 4)`` (one car: shape (4,), :meth:`gqcar.params.CarParameters.corner_arrays`).
    """
    s = jnp.asarray(s)
    ch = chain_from_receptance(jnp.asarray(H), p, s)
    G, Tu = ch.G, ch.unsprung
    defl = jnp.eye(4) - Tu
    return Outputs(
        body_displacement=G,
        body_acceleration=(s**2)[..., None, None] * G,
        unsprung_displacement=Tu,
        tyre_deflection=defl,
        tyre_load=ch.tyre[..., :, None] * defl,
        suspension_travel=G - Tu,
    )


def vehicle_outputs(model: ModalModel, p: CornerParameters, s) -> Outputs:
    """:func:`outputs_from_receptance` with ``H`` of the fitted ``model`` at ``s`` (..., F).

    ``H`` depends on the model only (numpy); the chain after it is traceable in ``p``.
    """
    s_np = np.asarray(s, dtype=complex)
    H = receptance_frequency_response(model, s_np.ravel()).reshape(*s_np.shape, 4, 4)
    return outputs_from_receptance(H, p, s_np)


def quarter_car_outputs(m_s, p: CornerParameters, s) -> Outputs:
    """The classic quarter car of each corner (sprung mass ``m_s`` (..., 4), new suspension).

    ``P_s = m_s s^2 + S``, ``S = c s + k``, ``T = c_t s + k_t``, ``P_u = m_u s^2 + S + T``,
    ``Delta = P_s P_u - S^2``: ``X_s/U = S T / Delta``, ``X_u/U = P_s T / Delta``
    (:mod:`gqcar.quarter_car`).  Fields (..., F, 4).
    """
    s = jnp.asarray(s)[..., None]
    S = p.k_new + p.c_new * s
    T = p.k_t + p.c_t * s
    Ps = m_s * s**2 + S
    Pu = p.m_u * s**2 + S + T
    delta = Ps * Pu - S**2
    xs = S * T / delta
    xu = Ps * T / delta
    return Outputs(
        body_displacement=xs,
        body_acceleration=s**2 * xs,
        unsprung_displacement=xu,
        tyre_deflection=1.0 - xu,
        tyre_load=T * (1.0 - xu),
        suspension_travel=xs - xu,
    )
