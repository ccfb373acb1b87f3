"""The chain H -> Hf -> Hn -> G: suspension swap and unsprung masses (eq. 12-25).

Two independent implementations:

* **Frequency domain** (:func:`chain_frequency_response`): pointwise 4x4 complex
  solves of the paper's formulas, valid for every fit (constrained or not)::

      Hf = (H^-1 - Do + Dn)^-1 = (I + H (Dn - Do))^-1 H            (eq. 16)
      Hn = Hf Dn                                                  (eq. 18)
      Cw = M_u s^2 + Dn + Dt,  A = Cw^-1 Dn,  B = -Cw^-1 Dt          (eq. 21-23)
      G  = (A - Hn^-1)^-1 B = Hn (A Hn - I)^-1 B                    (eq. 25)

  ``D(s) = K + C s`` per corner (eq. 14).  Sign conventions: the unsprung mass
  obeys ``m x_u'' = Dn (x - x_u) + Dt (u_g - x_u)``, so ``U_t = A X - B U_g`` with
  ``B = -Cw^-1 Dt`` (eq. 22), as in the Matlab code.  Note: for a rigid tyre
  (``Dt -> inf``) ``A -> 0`` and ``B -> -I`` (not ``+I`` as the text after eq. (25)
  says), and then ``G -> Hn``.

* **State space** (:func:`suspension_swap`, :func:`ground_to_body_hn`,
  :func:`ground_to_body`): a proper real interconnection of the body block (the
  receptance realisation with displacement and velocity outputs,
  :func:`gqcar.receptance.receptance_state_space`)::

      z' = A z + B f,   x = Cx z,   v = Cv z + Dv f.

  H already contains the test springs/dampers ``Do`` (the step tests were run on
  them), so the force entering H is the *extra* force.  Swapping ``Do -> Dn``
  (eq. 15-16) is the feedback ``f = f_ext - dK x - dC v`` with ``dK = Kn - Ko``,
  ``dC = Cn - Co``; the velocity output makes the dashpots static gains.  With
  ``x(0) = 0`` only (relative degree one, ``Dv != 0``) the loop through the
  dampers is algebraic and solved exactly: ``(I + dC Dv) f = f_ext - (dK Cx + dC Cv) z``.

  *Hn* (eq. 18): a base displacement ``u`` gives ``f_ext = Kn u + Cn u'``.  The
  input derivative is removed by the change of variables ``z~ = z - Bf Cn u``:
  ``z~' = Af z~ + (Bf Kn + Af Bf Cn) u``, ``x = Cx z~ + Cx Bf Cn u`` (proper; D = 0
  iff relative degree two).

  *G* (eq. 19-25): each wheel adds the states ``x_u`` and ``w = v_u - (Ct/m_u) u_g``;
  the change of variables removes the tyre-damper input derivative:
  ``m_u w' = Kn (x - x_u) + Cn (v - v_u) + Kt (u_g - x_u) - Ct v_u``, ``x_u' = v_u``,
  and the body sees ``f = Kn x_u + Cn v_u - dK x - dC v`` (again an algebraic
  loop when ``Dv != 0``).  Output: displacements of B1..B4; ``D = 0``.

  A model fitted without the ``x(0) = 0`` constraint has ``H(inf) != 0`` (the
  residual compliance of the modes left out); then ``s H`` is improper and the
  state-space chain is refused with a ``ValueError``; the frequency-domain
  chain remains available.

The state-space assembly (:func:`hf_matrices`, :func:`hn_matrices`,
:func:`chain_matrices`) is written in ``jax.numpy`` and is traceable: G(jw) and the
DC gain ``D - C A^-1 B`` are differentiable w.r.t. the per-corner suspension,
unsprung-mass and tyre parameters.  Call ``jax.grad`` on them inside
``with expfit._numerics.numerics():`` (float64, CPU); the numpy-facing wrappers
do this themselves.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from expfit._numerics import in_numerics
from gqcar.lti.statespace import StateSpace
from gqcar.modal import ModalModel
from gqcar.params import CarParameters, Suspension, Unsprung
from gqcar.receptance import receptance_frequency_response, receptance_state_space

Stage = Literal["H", "Hf", "Hn", "G"]

_IMPROPER_MESSAGE = (
    "the model's receptance H(s) is not strictly proper (fitted step responses do "
    "not start at zero, x(0) != 0: residual compliance of the modes left out), so the "
    "state-space chain would be improper. Refit with the zero_initial_displacement/"
    "zero_initial_velocity constraints, or use the frequency-domain chain "
    "(chain_frequency_response)"
)


class BodyMatrices(NamedTuple):
    """The body block ``z' = A z + B f``, ``x = Cx z``, ``v = Cv z + Dv f`` (eq. 6-7)."""

    A: np.ndarray
    B: np.ndarray
    Cx: np.ndarray
    Cv: np.ndarray
    Dv: np.ndarray


# ----------------------------------------------------------------------------- body


def body_state_space(model: ModalModel, rank_rtol: float | None = None) -> BodyMatrices:
    """The body block of the chain from a fitted model (see :func:`receptance_state_space`).

    Raises:
        ValueError: the model has ``x(0) != 0`` (fitted without constraints).
    """
    try:
        ss = receptance_state_space(model, outputs="both", rank_rtol=rank_rtol)
    except ValueError:
        raise ValueError(_IMPROPER_MESSAGE) from None
    return _body_from_ss(ss)


def _body_from_ss(ss: StateSpace) -> BodyMatrices:
    if ss.n_inputs != 4 or ss.n_outputs != 8:
        raise ValueError(
            "the body block needs 4 force inputs and 8 outputs [displacements; velocities], "
            f"got {ss.n_inputs} inputs and {ss.n_outputs} outputs"
        )
    if np.any(ss.D[:4] != 0.0):
        raise ValueError(_IMPROPER_MESSAGE)
    return BodyMatrices(ss.A, ss.B, ss.C[:4], ss.C[4:], ss.D[4:])


def _as_body(body: ModalModel | BodyMatrices | StateSpace) -> BodyMatrices:
    if isinstance(body, BodyMatrices):
        return body
    if isinstance(body, ModalModel):
        return body_state_space(body)
    if isinstance(body, StateSpace):
        return _body_from_ss(body)
    raise TypeError(f"expected a ModalModel, BodyMatrices or StateSpace, got {type(body)!r}")


# ------------------------------------------------------------------ jnp assembly


def _closed_loop_force(body, dk, dc):
    """``W = (I + dC Dv)^-1`` and ``Fz = -W (dK Cx + dC Cv)``: ``f = W f_ext + Fz z``."""
    A, B, Cx, Cv, Dv = (jnp.asarray(m) for m in body)
    loop = jnp.eye(4) + dc[:, None] * Dv
    W = jnp.linalg.solve(loop, jnp.eye(4))
    Fz = -W @ (dk[:, None] * Cx + dc[:, None] * Cv)
    return A, B, Cx, Cv, Dv, W, Fz


def hf_matrices(body, k_old, c_old, k_new, c_new):
    """(A, B, C, D) of Hf (eq. 16) in ``jax.numpy``: inputs 4 forces, outputs x at B1..B4.

    ``body`` = (A, B, Cx, Cv, Dv) (:class:`BodyMatrices`); the others are (4,)
    per-corner stiffnesses (N/m) and damping (N s/m), test (old) and new.
    """
    dk = jnp.asarray(k_new) - jnp.asarray(k_old)
    dc = jnp.asarray(c_new) - jnp.asarray(c_old)
    A, B, Cx, _, _, W, Fz = _closed_loop_force(body, dk, dc)
    return A + B @ Fz, B @ W, Cx, jnp.zeros((4, 4))


def hn_matrices(body, k_old, c_old, k_new, c_new):
    """(A, B, C, D) of Hn = Hf Dn (eq. 18) in ``jax.numpy``: inputs 4 base displacements.

    The input derivative of ``Dn(s) u = Kn u + Cn s u`` is absorbed by the change of
    variables ``z~ = z - Bf Cn u`` (module docstring).
    """
    k_new = jnp.asarray(k_new)
    c_new = jnp.asarray(c_new)
    Af, Bf, Cx, _ = hf_matrices(body, k_old, c_old, k_new, c_new)
    Bn = Bf * k_new[None, :] + Af @ (Bf * c_new[None, :])
    Dn = Cx @ (Bf * c_new[None, :])
    return Af, Bn, Cx, Dn


def chain_matrices(body, k_old, c_old, k_new, c_new, m_u, k_t, c_t):
    """(A, B, C, D) of G (eq. 25) in ``jax.numpy``: inputs 4 ground displacements u_g,
    outputs the displacements of B1..B4.

    States ``[z (body), x_u (4), w (4)]`` with ``w = v_u - (c_t/m_u) u_g``
    (module docstring).  All parameters are (4,) per-corner arrays in SI units;
    the result is differentiable w.r.t. each of them.
    """
    kn = jnp.asarray(k_new)
    cn = jnp.asarray(c_new)
    m_u = jnp.asarray(m_u)
    k_t = jnp.asarray(k_t)
    c_t = jnp.asarray(c_t)
    dk = kn - jnp.asarray(k_old)
    dc = cn - jnp.asarray(c_old)
    A, B, Cx, Cv, Dv, W, Fz = _closed_loop_force(body, dk, dc)
    nb = A.shape[0]
    n = nb + 8
    gam = c_t / m_u  # v_u = w + gam u_g
    eye = jnp.eye(4)
    zero = jnp.zeros((4, 4))

    # f = F xi + Fu u_g, with xi = [z, x_u, w]
    F = jnp.hstack([Fz, W * kn[None, :], W * cn[None, :]])
    Fu = W * (cn * gam)[None, :]
    X = jnp.hstack([Cx, zero, zero])  # x = X xi
    Xu = jnp.hstack([jnp.zeros((4, nb)), eye, zero])  # x_u
    V = jnp.hstack([Cv, zero, zero]) + Dv @ F  # v = V xi + Vg u_g
    Vg = Dv @ Fu
    Vu = jnp.hstack([jnp.zeros((4, nb)), zero, eye])  # v_u = Vu xi + diag(gam) u_g
    Vug = jnp.diag(gam)

    Az = jnp.hstack([A, jnp.zeros((nb, 8))]) + B @ F
    Bz = B @ Fu
    Axu, Bxu = Vu, Vug
    inv_m = (1.0 / m_u)[:, None]
    Aw = inv_m * (
        kn[:, None] * X - (kn + k_t)[:, None] * Xu + cn[:, None] * V - (cn + c_t)[:, None] * Vu
    )
    Bw = inv_m * (cn[:, None] * Vg - (cn + c_t)[:, None] * Vug + jnp.diag(k_t))
    A_g = jnp.vstack([Az, Axu, Aw])
    B_g = jnp.vstack([Bz, Bxu, Bw])
    assert A_g.shape == (n, n)
    return A_g, B_g, X, jnp.zeros((4, 4))


def transfer_at(matrices, s):
    """``C (sI - A)^-1 B + D`` at one complex point ``s`` (jnp, traceable)."""
    A, B, C, D = matrices
    n = A.shape[0]
    return C @ jnp.linalg.solve(s * jnp.eye(n) - A, B.astype(complex)) + D


def dc_gain(matrices):
    """``D - C A^-1 B`` (jnp, traceable)."""
    A, B, C, D = matrices
    return D - C @ jnp.linalg.solve(A, B)


# ------------------------------------------------------------- numpy wrappers


def _susp(s: Suspension) -> tuple[np.ndarray, np.ndarray]:
    return s.stiffness_N_per_m.per_corner(), s.damping_Ns_per_m.per_corner()


def _unsp(u: Unsprung) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        u.mass_kg.per_corner(),
        u.tyre_stiffness_N_per_m.per_corner(),
        u.tyre_damping_Ns_per_m.per_corner(),
    )


def _to_ss(mats) -> StateSpace:
    return StateSpace(*(np.asarray(m, dtype=float) for m in mats))


# Jitted once per body size: assembling the interconnection op by op would cost
# milliseconds of dispatch per parameter variant.
_hf_jit = jax.jit(hf_matrices)
_hn_jit = jax.jit(hn_matrices)
_chain_jit = jax.jit(chain_matrices)


@in_numerics
def suspension_swap(
    body: ModalModel | BodyMatrices | StateSpace, test: Suspension, new: Suspension
) -> StateSpace:
    """Hf (eq. 16) as a StateSpace: 4 forces at B1..B4 -> 4 displacements."""
    b = _as_body(body)
    return _to_ss(_hf_jit(b, *_susp(test), *_susp(new)))


@in_numerics
def ground_to_body_hn(
    body: ModalModel | BodyMatrices | StateSpace, test: Suspension, new: Suspension
) -> StateSpace:
    """Hn (eq. 18) as a StateSpace: 4 displacements of the suspension bases -> 4 at B1..B4."""
    b = _as_body(body)
    return _to_ss(_hn_jit(b, *_susp(test), *_susp(new)))


@in_numerics
def ground_to_body(
    model: ModalModel | BodyMatrices | StateSpace, car: CarParameters, unsprung: bool = True
) -> StateSpace:
    """G (eq. 25; ``unsprung=False``: Hn, eq. 18) as a StateSpace, 4 ground inputs -> B1..B4.

    State dimension: body states + 8 (``x_u``, ``w`` per wheel).
    """
    b = _as_body(model)
    if not unsprung:
        return _to_ss(_hn_jit(b, *_susp(car.test), *_susp(car.suspension)))
    return _to_ss(_chain_jit(b, *_susp(car.test), *_susp(car.suspension), *_unsp(car.unsprung)))


# ------------------------------------------------------------- frequency domain


def _dyn(k: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Diagonals of D(s) = K + C s (eq. 14): (len(s), 4)."""
    return k[None, :] + c[None, :] * s[:, None]


def chain_frequency_response(
    model: ModalModel, car: CarParameters, s: np.ndarray, stage: Stage = "G"
) -> np.ndarray:
    """The paper's formulas (eq. 16, 18, 21-25) evaluated pointwise: (len(s), 4, 4) complex.

    ``stage``: ``"H"`` (eq. 7), ``"Hf"`` (eq. 16, force -> displacement), ``"Hn"``
    (eq. 18, suspension-base -> body displacement) or ``"G"`` (eq. 25, ground ->
    body displacement).  Works for every fit, constrained or not.
    """
    if stage not in ("H", "Hf", "Hn", "G"):
        raise ValueError(f"stage must be one of 'H', 'Hf', 'Hn', 'G', got {stage!r}")
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    H = receptance_frequency_response(model, s)
    if stage == "H":
        return H
    ko, co = _susp(car.test)
    kn, cn = _susp(car.suspension)
    do = _dyn(ko, co, s)
    dn = _dyn(kn, cn, s)
    eye = np.eye(4)
    # Hf = (H^-1 - Do + Dn)^-1 = (I + H (Dn - Do))^-1 H   (eq. 16)
    Hf = np.linalg.solve(eye + H * (dn - do)[:, None, :], H)
    if stage == "Hf":
        return Hf
    Hn = Hf * dn[:, None, :]  # eq. 18: Hf @ diag(Dn)
    if stage == "Hn":
        return Hn
    m_u, kt, ct = _unsp(car.unsprung)
    dt = _dyn(kt, ct, s)
    cw = m_u[None, :] * s[:, None] ** 2 + dn + dt  # eq. 21: diagonal
    a = dn / cw  # eq. 23
    b = -dt / cw
    # G = (A - Hn^-1)^-1 B = Hn (A Hn - I)^-1 B   (eq. 25)
    AHn = a[:, :, None] * Hn
    return Hn @ np.linalg.solve(AHn - eye, np.broadcast_to(eye, Hn.shape) * b[:, None, :])
