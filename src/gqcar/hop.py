"""The wheel-hop mode of the full-order G from its mode shapes (section 10.2, Table 4).

The paper calls wheel hop "a response dominated by motion of the unsprung
mass" (section 10.2).  The poles of the full-order G (eq. 25) come with mode
shapes: the chain's states (:func:`gqcar.chain.chain_matrices`) include the
physical unsprung displacements ``x_u`` (states ``n-8 .. n-5``), and the
outputs of G are the body points' displacements ``x``.  The hop mode of corner
``i`` is the complex pole whose mode has the largest share of its kinetic
energy in the unsprung mass at ``i``::

    score = m_u,i |x_u,i|^2 / (sum_j m_u,j |x_u,j|^2 + x^H M_b x)

(velocities are ``lambda`` times displacements within one mode, so the factor
``|lambda|^2`` cancels) -- the definition of
:meth:`gqcar.reference.ReferenceVehicle.wheel_hop_hz`, with the body's kinetic
energy taken from what the model knows of the body: its apparent mass at the
four body points, ``M_b``.  An identified model has no mass matrix, but its
**mass line** ``M_b^-1 = lim s^2 H(s)`` (the 1/s^2 term of H's expansion, real
on the imaginary axis; ``x''(0+) = M_b^-1 f`` for a step force) is
``sum_k Re(c_k lambda_k w_k)`` over the body modes (``c_k``, ``w_k`` the output
and input directions of mode ``k``).  Only the modes below :data:`MASS_LINE_HZ`
are summed: a mode far above the hop band acts there as a stiffness, not as a
mass (the reference vehicle's frame modes up to 18 kHz would otherwise put
the local mass of the frame nodes in place of the body's).
``x^H M_b x`` is then the least kinetic energy a body with that mass line can
have while its four points move with ``x`` (``min q'^T M q'`` subject to the
point velocities), computed from the eigen-decomposition of the symmetric
``M_b^-1`` (directions with a non-positive eigenvalue, possible in a fit, are
dropped).

Why the body term matters: the two hop modes of one axle (wheels in phase and
in antiphase) have nearly the same unsprung energy split, and the hop modes of
the two axles can lie close together (all four within about 1 % on the
reference vehicle, ``docs/reference-vehicle.md``); the mode that moves the
body less is the hop of that corner.

The reduced model G_red has no physical states: its hop pair is the pole pair
nearest the eq. (27) estimate (:func:`gqcar.lti.modes.wheel_hop_mode`).  Both
report the undamped natural frequency ``|lambda| / 2 pi``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from expfit import numerics
from gqcar.chain import BodyMatrices, body_state_space, chain_matrices
from gqcar.corners import corner_index
from gqcar.lti.modes import HOP_BAND_HZ, Mode
from gqcar.modal import ModalModel
from gqcar.params import CarParameters

__all__ = [
    "MASS_LINE_HZ",
    "body_energy_weights",
    "full_order_wheel_hop_mode",
    "wheel_hop_scores",
]

MASS_LINE_HZ = HOP_BAND_HZ[1]
"""Body modes below this natural frequency (Hz) make the body's mass line (module docstring)."""

_TINY = 1e-300
_EIG_RTOL = 1e-9


def body_energy_weights(body: BodyMatrices, below_hz: float = MASS_LINE_HZ) -> np.ndarray:
    """(4, 4) ``W`` with ``x^H M_b x = ||W^T x||^2`` (module docstring), numpy.

    ``M_b^-1`` is the mass line of the body modes of ``body`` below ``below_hz``;
    ``W = Q diag(d^-1/2)`` from its eigen-decomposition ``Q diag(d) Q^T``, with
    zero columns where ``d <= 1e-9 max d``.
    """
    lam, V = np.linalg.eig(np.asarray(body.A))
    out = np.asarray(body.Cx) @ V
    into = np.linalg.solve(V, np.asarray(body.B).astype(complex))
    keep = np.abs(lam) < 2.0 * np.pi * below_hz
    m_inv = np.real((out[:, keep] * lam[keep]) @ into[keep])
    d, Q = np.linalg.eigh(0.5 * (m_inv + m_inv.T))
    ok = d > _EIG_RTOL * max(float(d.max()), _TINY)
    return Q * np.where(ok, 1.0 / np.sqrt(np.where(ok, d, 1.0)), 0.0)


def wheel_hop_scores(lam, V, C, W, m_u, i):
    """The wheel-hop score of every eigenvector of G at corner ``i`` (module docstring).

    Args:
        lam: (n,) eigenvalues of G's state matrix (rad/s).
        V: (n, n) its right eigenvectors (columns), the chain's state order.
        C: (4, n) G's output matrix (the body points' displacements).
        W: (4, 4) :func:`body_energy_weights` of the body.
        m_u: (4,) unsprung masses (kg).
        i: corner index 0..3 (may be traced).

    Returns:
        (n,) scores in [0, 1]; -1 for real poles and for the lower member of each
        complex pair (``Im lambda <= 0``), so ``argmax`` gives the hop pole.

    ``jax.numpy`` (traceable) when ``V`` is a JAX array, else numpy.
    """
    xp = jnp if isinstance(V, jax.Array) else np
    n = V.shape[0]
    unsprung = xp.asarray(m_u)[:, None] * xp.abs(V[n - 8 : n - 4, :]) ** 2  # (4, n)
    x = xp.asarray(C).astype(complex) @ V  # (4, n) body points
    body = xp.sum(xp.abs(xp.asarray(W).T.astype(complex) @ x) ** 2, axis=0)
    score = unsprung[i] / xp.maximum(xp.sum(unsprung, axis=0) + body, _TINY)
    return xp.where(xp.imag(lam) > 0.0, score, -1.0)


def full_order_wheel_hop_mode(
    model: ModalModel | BodyMatrices, car: CarParameters, wheel: str = "FL"
) -> Mode:
    """The wheel-hop mode of corner ``wheel`` of the full-order G of ``car`` (module docstring).

    ``model``: the fitted modal model or its body block
    (:func:`gqcar.chain.body_state_space`).
    """
    i = corner_index(wheel)
    body = body_state_space(model) if isinstance(model, ModalModel) else model
    with numerics():  # the fixed-size chain: x_u are the states n-8 .. n-5
        A, _, C, _ = (np.asarray(m) for m in chain_matrices(body, *car.corner_arrays()))
    lam, V = np.linalg.eig(A)
    scores = wheel_hop_scores(lam, V, C, body_energy_weights(body), car.corner_arrays().m_u, i)
    return Mode.from_pole(complex(lam[int(np.argmax(scores))]))
