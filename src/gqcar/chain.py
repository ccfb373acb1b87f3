"""The chain H -> Hf -> Hn -> G: suspension swap and unsprung masses (eq. 12-25).

Two independent implementations:

* **Frequency domain** (:func:`chain_frequency_response`): pointwise 4x4 complex
  solves of the paper's formulas, valid for every model::

      Hf = (H^-1 - Do + Dn)^-1 = (I + H (Dn - Do))^-1 H            (eq. 16)
      Hn = Hf Dn                                                  (eq. 18)
      Cw = M_u s^2 + Dn + Dt,  A = Cw^-1 Dn,  B = -Cw^-1 Dt          (eq. 21-23)
      G  = (A - Hn^-1)^-1 B = Hn (A Hn - I)^-1 B                    (eq. 25)

  ``D(s) = K + C s`` per corner (eq. 14).  Sign conventions: the unsprung mass
  obeys ``m x_u'' = Dn (x - x_u) + Dt (u_g - x_u)``, so ``U_t = A X - B U_g`` with
  ``B = -Cw^-1 Dt`` (eq. 22), as in the Matlab code.  For a rigid tyre
  (``Dt -> inf``) ``A -> 0`` and ``B -> -I`` (not ``+I`` as the text after eq. (25)
  says), and then ``G -> Hn``.

* **State space** (:func:`suspension_swap`, :func:`ground_to_body_hn`,
  :func:`ground_to_body`, :func:`vehicle_state_space`): an exact real
  interconnection of the body block (:func:`body_state_space`)::

      z' = A z + B f,   x = Cx z + D f,

  ``D`` the static (residual) compliance of the model (``None`` when zero).  H
  already contains the test springs/dampers ``Do`` (the step tests were run on
  them), so ``f`` is the *extra* force on the body: swapping ``Do -> Dn``
  (eq. 15-16) and adding the wheels (eq. 19-25) gives, per corner,
  ``f = -dK x - dC v + Kn x_u + Cn v_u (+ f_ext)`` with ``dK = Kn - Ko``,
  ``dC = Cn - Co`` and ``v = x' = Cx A z + Cx B f + D f'``.

  *No static compliance* (``D = None``): ``f`` is algebraic,
  ``(I + dC Cx B) f = -(dK Cx + dC Cx A) z + ...`` (a loop only when the model
  has relative degree one, ``Cx B = x'(0+) != 0``), solved exactly.

  *With a static compliance* the damper loop contains ``s dC D``: the
  compliance D in series with the dampers is a **Maxwell element**, and the
  damper-loop equation is a differential equation for the forces,

      dC D f' = -(I + dK D + dC Cx B) f - (dK Cx + dC Cx A) z + Kn x_u + Cn v_u,

  with fast real poles near ``-1/(dC D)`` (the paper's ~1e4 rad/s real poles and
  its s^6 numerator term of Appendix C).  The system is assembled as a
  descriptor system ``E xi' = Abar xi + B0 u + B1 u'`` in ``xi = [z, f, x_u, v_u]``
  (Hf: ``[z, f]``), whose unsprung rows are
  ``m_u v_u' - Cn D f' = Kn (x - x_u) + Cn (Cx A z + Cx B f - v_u) + Kt (u_g - x_u)
  + Ct (u_g' - v_u)``, and reduced to a standard one: ``A = E^-1 Abar``, and the
  input derivative is absorbed by ``xi~ = xi - E^-1 B1 u`` (so
  ``B = A E^-1 B1 + E^-1 B0`` and a feedthrough ``C E^-1 B1``).  A corner whose
  force row ``dC_i D[i, :]`` vanishes (the same damper before and after,
  ``dC_i = 0``) has an algebraic force row ``c_i(xi, u) = 0``; it is written as
  ``(d/dt + 1) c_i = 0`` (``E_i = -Abar_i``, ``B1_i = B0_i``), which keeps E
  regular and fixed in size and adds an uncontrollable pole at -1 that the
  numpy wrappers project out (left eigenvector ``E_i``): their realisations
  have exactly ``body + (active Maxwell corners) + 8`` states.  The jnp
  assembly keeps the fixed size (traceable, vmappable).  ``D`` must be
  nonsingular on the active corners (a fitted D is).

  *Hn* (eq. 18) is ``Hf`` driven by ``f_ext = Kn u + Cn u'``:
  ``Hn = Cf (sI - Af)^-1 (Bf Kn + Af Bf Cn) + (Df Kn + Cf Bf Cn) + Df Cn s``.  It
  is improper (the last term) exactly when ``Hf(inf) = Df != 0``, i.e. with a
  static compliance on a corner with ``dC = 0``: a base displacement through a
  damper into a compliance.  G (with the unsprung masses) is always proper.

  The Maxwell poles are stable when ``dC D`` has eigenvalues with positive real
  part (a new damping above the test damping and a positive definite D, the
  paper's case).  A new damping *below* the test damping gives an unstable real
  pole near ``+1/(|dC| D)``: the model's residual compliance stands for modes
  whose mass it does not carry, and the removed test damper in series with it
  is not passive.  The chain is exact all the same; :func:`maxwell_poles` lists
  these poles and :func:`gqcar.build.build` refuses to reduce such a system.

The state-space assembly (:func:`hf_matrices`, :func:`hn_matrices`,
:func:`chain_matrices`, :func:`vehicle_matrices`) is written in ``jax.numpy`` and
is traceable: G(jw) and the DC gain ``D - C A^-1 B`` are differentiable w.r.t.
the per-corner suspension, unsprung-mass and tyre parameters (one exception:
with a static compliance, exactly at ``c_new == c_old`` on a corner the
realisation changes structure and the derivative w.r.t. that damping misses
the Maxwell term; use :func:`chain_frequency_response`-style pointwise
formulas there).  Call ``jax.grad`` on them inside ``with
expfit.numerics():`` (float64, CPU); the numpy-facing wrappers do this
themselves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from expfit import in_numerics
from gqcar.lti.statespace import StateSpace
from gqcar.modal import ModalModel
from gqcar.params import CarParameters, CornerParameters, Suspension, Unsprung
from gqcar.receptance import receptance_frequency_response, receptance_state_space

Stage = Literal["H", "Hf", "Hn", "G"]

__all__ = [
    "BodyMatrices",
    "ImproperChainError",
    "OUTPUT_GROUPS",
    "VehicleOutputs",
    "VehicleStateSpace",
    "PointwiseChain",
    "body_state_space",
    "chain_frequency_response",
    "chain_from_receptance",
    "chain_matrices",
    "dc_gain",
    "ground_to_body",
    "ground_to_body_hn",
    "hf_matrices",
    "hn_matrices",
    "maxwell_poles",
    "suspension_swap",
    "transfer_at",
    "vehicle_matrices",
    "vehicle_outputs",
    "vehicle_state_space",
]


class ImproperChainError(ValueError):
    """A requested transfer matrix has no proper realisation (e.g. Hn with D and dC = 0)."""


class BodyMatrices(NamedTuple):
    """The body block ``z' = A z + B f``, ``x = Cx z + D f`` (eq. 6-7).

    ``D`` is the static compliance ``[point, excited]`` (m/N), or ``None`` when the
    model has none (a pytree leaf of ``None`` keeps that case static under ``jit``).
    The jnp functions also accept the former 5-tuple ``(A, B, Cx, Cx A, Cx B)``
    (no static compliance).
    """

    A: np.ndarray
    B: np.ndarray
    Cx: np.ndarray
    D: np.ndarray | None


# ----------------------------------------------------------------------------- body


def body_state_space(model: ModalModel, rank_rtol: float | None = None) -> BodyMatrices:
    """The body block of the chain from a modal model (:func:`receptance_state_space`)."""
    ss = receptance_state_space(model, outputs="displacement", rank_rtol=rank_rtol)
    return BodyMatrices(ss.A, ss.B, ss.C, ss.D if model.has_static_compliance else None)


def _body_from_ss(ss: StateSpace) -> BodyMatrices:
    if ss.n_inputs != 4 or ss.n_outputs not in (4, 8):
        raise ValueError(
            "the body block needs 4 force inputs and 4 displacement outputs (or 8: "
            f"[displacements; velocities]), got {ss.n_inputs} inputs and {ss.n_outputs} outputs"
        )
    D = ss.D[:4]
    return BodyMatrices(ss.A, ss.B, ss.C[:4], D if np.any(D != 0.0) else None)


def _as_body(body: ModalModel | BodyMatrices | StateSpace | tuple) -> BodyMatrices:
    if isinstance(body, BodyMatrices):
        return body
    if isinstance(body, ModalModel):
        return body_state_space(body)
    if isinstance(body, StateSpace):
        return _body_from_ss(body)
    if isinstance(body, tuple) and len(body) in (4, 5):
        return BodyMatrices(*body[:3], body[3] if len(body) == 4 else None)
    raise TypeError(f"expected a ModalModel, BodyMatrices or StateSpace, got {type(body)!r}")


# ------------------------------------------------------------------ jnp assembly


def _unpack(body):
    if len(body) == 5:  # the former (A, B, Cx, Cv = Cx A, Dv = Cx B): no static compliance
        A, B, Cx, D = body[0], body[1], body[2], None
    else:
        A, B, Cx, D = body
    A, B, Cx = jnp.asarray(A), jnp.asarray(B), jnp.asarray(Cx)
    return A, B, Cx, (None if D is None else jnp.asarray(D))


def _closed_loop_force(A, B, Cx, dk, dc):
    """No static compliance: ``W = (I + dC Cx B)^-1``, ``Fz = -W (dK Cx + dC Cx A)``."""
    Cv, Dv = Cx @ A, Cx @ B
    W = jnp.linalg.solve(jnp.eye(4) + dc[:, None] * Dv, jnp.eye(4))
    Fz = -W @ (dk[:, None] * Cx + dc[:, None] * Cv)
    return Cv, Dv, W, Fz


def _inactive(D, dc):
    """1.0 on corners whose Maxwell row ``dC_i D[i, :]`` vanishes, else 0.0."""
    row_zero = jnp.all(D == 0.0, axis=1)
    return jnp.where((dc == 0.0) | row_zero, 1.0, 0.0)


def _descriptor_to_standard(E, Ab, B0, B1):
    """``A = E^-1 Abar``, ``B = A E^-1 B1 + E^-1 B0``, shift ``Bd = E^-1 B1`` (xi = xi~ + Bd u)."""
    m = B0.shape[1]
    sol = jnp.linalg.solve(E, jnp.hstack([Ab, B0, B1]))
    n = Ab.shape[1]
    A = sol[:, :n]
    Bs = sol[:, n : n + m]
    Bd = sol[:, n + m :]
    return A, A @ Bd + Bs, Bd


def _force_rows(A, B, Cx, D, dk, dc):
    """Active-form node rows ``E_f xi' = Af_z z + Af_f f + ...``: (E_ff, Af_z, Af_f)."""
    Vz, Vf = Cx @ A, Cx @ B
    E_ff = dc[:, None] * D
    Af_z = -(dk[:, None] * Cx + dc[:, None] * Vz)
    Af_f = -(jnp.eye(4) + dk[:, None] * D + dc[:, None] * Vf)
    return E_ff, Af_z, Af_f, Vz, Vf


def _hf_descriptor(A, B, Cx, D, dk, dc):
    nb = A.shape[0]
    E_ff, Af_z, Af_f, _, _ = _force_rows(A, B, Cx, D, dk, dc)
    n_in = _inactive(D, dc)[:, None]
    Ab_f = jnp.hstack([Af_z, Af_f])
    E_f = jnp.hstack([jnp.zeros((4, nb)), E_ff]) - n_in * Ab_f
    E = jnp.vstack([jnp.hstack([jnp.eye(nb), jnp.zeros((nb, 4))]), E_f])
    Ab = jnp.vstack([jnp.hstack([A, B]), Ab_f])
    B0 = jnp.vstack([jnp.zeros((nb, 4)), jnp.eye(4)])
    B1 = jnp.vstack([jnp.zeros((nb, 4)), n_in * jnp.eye(4)])
    C = jnp.hstack([Cx, D])
    return E, Ab, B0, B1, C


def hf_matrices(body, k_old, c_old, k_new, c_new):
    """(A, B, C, D) of Hf (eq. 16) in ``jax.numpy``: inputs 4 forces, outputs x at B1..B4.

    ``body`` = (A, B, Cx, D) (:class:`BodyMatrices`); the others are (4,)
    per-corner stiffnesses (N/m) and damping (N s/m), test (old) and new.
    """
    A, B, Cx, D = _unpack(body)
    dk = jnp.asarray(k_new) - jnp.asarray(k_old)
    dc = jnp.asarray(c_new) - jnp.asarray(c_old)
    if D is None:
        _, _, W, Fz = _closed_loop_force(A, B, Cx, dk, dc)
        return A + B @ Fz, B @ W, Cx, jnp.zeros((4, 4))
    E, Ab, B0, B1, C = _hf_descriptor(A, B, Cx, D, dk, dc)
    As, Bs, Bd = _descriptor_to_standard(E, Ab, B0, B1)
    return As, Bs, C, C @ Bd


def hn_matrices(body, k_old, c_old, k_new, c_new):
    """(A, B, C, D) of Hn = Hf Dn (eq. 18) in ``jax.numpy``: inputs 4 base displacements.

    The suspension force ``Dn(s) u = Kn u + Cn s u`` enters the force rows of the
    Hf descriptor, its derivative absorbed as in the module docstring.  The
    improper part ``Hf(inf) Cn s`` (nonzero only with a static compliance on a
    corner with ``dC = 0``) is *not* represented here (the numpy wrapper
    :func:`ground_to_body_hn` refuses such a case).
    """
    A, B, Cx, D = _unpack(body)
    k_new = jnp.asarray(k_new)
    c_new = jnp.asarray(c_new)
    if D is None:
        Af, Bf, Cf, Df = hf_matrices(body, k_old, c_old, k_new, c_new)
        Bn = Bf * k_new[None, :] + Af @ (Bf * c_new[None, :])
        Dn = Df * k_new[None, :] + Cf @ (Bf * c_new[None, :])
        return Af, Bn, Cf, Dn
    dk = k_new - jnp.asarray(k_old)
    dc = c_new - jnp.asarray(c_old)
    E, Ab, _, _, C = _hf_descriptor(A, B, Cx, D, dk, dc)
    nb = A.shape[0]
    n_in = _inactive(D, dc)
    zb = jnp.zeros((nb, 4))
    # active rows: f_ext = Kn u + Cn u'; algebraic rows (d/dt + 1) c = 0: B1 = Kn + Cn (u'' dropped)
    B0 = jnp.vstack([zb, jnp.diag(k_new)])
    B1 = jnp.vstack([zb, jnp.diag(c_new + n_in * k_new)])
    As, Bs, Bd = _descriptor_to_standard(E, Ab, B0, B1)
    return As, Bs, C, C @ Bd


def _g_descriptor(A, B, Cx, D, dk, dc, kn, cn, m_u, k_t, c_t):
    """Descriptor of the full car, ``xi = [z, f, x_u, v_u]`` (module docstring)."""
    nb = A.shape[0]
    E_ff, Af_z, Af_f, Vz, Vf = _force_rows(A, B, Cx, D, dk, dc)
    n_in = _inactive(D, dc)[:, None]
    Z4, I4 = jnp.zeros((4, 4)), jnp.eye(4)
    Ab_f = jnp.hstack([Af_z, Af_f, jnp.diag(kn), jnp.diag(cn)])
    E_f = jnp.hstack([jnp.zeros((4, nb)), E_ff, Z4, Z4]) - n_in * Ab_f
    E = jnp.vstack(
        [
            jnp.hstack([jnp.eye(nb), jnp.zeros((nb, 12))]),
            E_f,
            jnp.hstack([jnp.zeros((4, nb)), Z4, I4, Z4]),
            jnp.hstack([jnp.zeros((4, nb)), -cn[:, None] * D, Z4, jnp.diag(m_u)]),
        ]
    )
    Ab = jnp.vstack(
        [
            jnp.hstack([A, B, jnp.zeros((nb, 8))]),
            Ab_f,
            jnp.hstack([jnp.zeros((4, nb)), Z4, Z4, I4]),
            jnp.hstack(
                [
                    kn[:, None] * Cx + cn[:, None] * Vz,
                    kn[:, None] * D + cn[:, None] * Vf,
                    -jnp.diag(kn + k_t),
                    -jnp.diag(cn + c_t),
                ]
            ),
        ]
    )
    zb = jnp.zeros((nb + 8, 4))
    B0 = jnp.vstack([zb, jnp.diag(k_t)])
    B1 = jnp.vstack([zb, jnp.diag(c_t)])
    return E, Ab, B0, B1


def _g_params(k_old, c_old, k_new, c_new, m_u, k_t, c_t):
    kn, cn = jnp.asarray(k_new), jnp.asarray(c_new)
    return (
        kn - jnp.asarray(k_old),
        cn - jnp.asarray(c_old),
        kn,
        cn,
        jnp.asarray(m_u),
        jnp.asarray(k_t),
        jnp.asarray(c_t),
    )


def chain_matrices(body, k_old, c_old, k_new, c_new, m_u, k_t, c_t):
    """(A, B, C, D) of G (eq. 25) in ``jax.numpy``: inputs 4 ground displacements u_g,
    outputs the displacements of B1..B4.

    States: without a static compliance ``[z (body), x_u (4), w (4)]`` with
    ``w = v_u - (c_t/m_u) u_g``; with one ``[z, f (4), x_u (4), v_u~ (4)]`` (the
    descriptor reduction of the module docstring; 4 Maxwell states, one of them
    an uncontrollable pole at -1 on a corner with ``dC = 0``).  The unsprung
    displacements are always the states ``n-8 .. n-5``.  All parameters are (4,)
    per-corner arrays in SI units; the result is differentiable w.r.t. each of them.
    """
    A, B, Cx, D = _unpack(body)
    dk, dc, kn, cn, m_u, k_t, c_t = _g_params(k_old, c_old, k_new, c_new, m_u, k_t, c_t)
    if D is not None:
        E, Ab, B0, B1 = _g_descriptor(A, B, Cx, D, dk, dc, kn, cn, m_u, k_t, c_t)
        As, Bs, Bd = _descriptor_to_standard(E, Ab, B0, B1)
        C = jnp.hstack([Cx, D, jnp.zeros((4, 8))])
        return As, Bs, C, C @ Bd
    Cv, Dv, W, Fz = _closed_loop_force(A, B, Cx, dk, dc)
    nb = A.shape[0]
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
    inv_m = (1.0 / m_u)[:, None]
    Aw = inv_m * (
        kn[:, None] * X - (kn + k_t)[:, None] * Xu + cn[:, None] * V - (cn + c_t)[:, None] * Vu
    )
    Bw = inv_m * (cn[:, None] * Vg - (cn + c_t)[:, None] * Vug + jnp.diag(k_t))
    return jnp.vstack([Az, Vu, Aw]), jnp.vstack([Bz, Vug, Bw]), X, jnp.zeros((4, 4))


def transfer_at(matrices, s):
    """``C (sI - A)^-1 B + D`` at one complex point ``s`` (jnp, traceable)."""
    A, B, C, D = matrices[:4]
    n = A.shape[0]
    return C @ jnp.linalg.solve(s * jnp.eye(n) - A, B.astype(complex)) + D


def dc_gain(matrices):
    """``D - C A^-1 B`` (jnp, traceable)."""
    A, B, C, D = matrices[:4]
    return D - C @ jnp.linalg.solve(A, B)


# ----------------------------------------------------------- vehicle outputs (jnp)

OUTPUT_GROUPS = (
    "body_displacement",
    "body_velocity",
    "body_acceleration",
    "unsprung_displacement",
    "tyre_deflection",
    "tyre_load",
    "suspension_travel",
)
"""Output groups of :func:`vehicle_matrices` / :func:`vehicle_state_space`, 4 rows each
(corners FL, FR, RL, RR), in this order (module :func:`vehicle_outputs` for the units)."""


def vehicle_matrices(body, k_old, c_old, k_new, c_new, m_u, k_t, c_t):
    """Full-car outputs under ground displacement, in ``jax.numpy``: (A, B, C, D, D1).

    ``y = C xi + D u_g + D1 u_g'`` with the 28 outputs of :data:`OUTPUT_GROUPS`
    (4 each).  The descriptor of the module docstring is used for every model
    (no static compliance: ``D = 0``, all four force rows algebraic, four
    uncontrollable poles at -1).  ``D1`` is nonzero only on the tyre load (the
    tyre damper, ``C_t u_g'``) and, with a static compliance, on the body
    acceleration (the compliance D makes the body point's velocity jump with the
    unsprung velocity).  Rows of ``body_acceleration`` are only meaningful when
    the body displacement has no feedthrough (the numpy wrapper checks it).
    """
    A, B, Cx, D = _unpack(body)
    if D is None:
        D = jnp.zeros((4, 4))
    dk, dc, kn, cn, m_u, k_t, c_t = _g_params(k_old, c_old, k_new, c_new, m_u, k_t, c_t)
    E, Ab, B0, B1 = _g_descriptor(A, B, Cx, D, dk, dc, kn, cn, m_u, k_t, c_t)
    As, Bs, Bd = _descriptor_to_standard(E, Ab, B0, B1)
    nb = A.shape[0]
    Z4, I4 = jnp.zeros((4, 4)), jnp.eye(4)
    zb = jnp.zeros((4, nb))
    # outputs in the descriptor variables xi (then xi = xi~ + Bd u)
    Cxb = jnp.hstack([Cx, D, Z4, Z4])
    Cxu = jnp.hstack([zb, Z4, I4, Z4])
    Cvu = jnp.hstack([zb, Z4, Z4, I4])
    # body displacement y = Cxb xi~ + Dx u ; its derivatives from the standard form
    Dx = Cxb @ Bd
    Cv, Dv, D1v = Cxb @ As, Cxb @ Bs, Dx
    Ca, Da, D1a = Cv @ As, Cv @ Bs, Dv  # (u'' term Dx D ignored: checked by the wrapper)
    Cu, Du = Cxu, Cxu @ Bd
    Cw, Dw = Cvu, Cvu @ Bd
    C = jnp.vstack(
        [
            Cxb,
            Cv,
            Ca,
            Cu,
            Cu,
            -k_t[:, None] * Cu - c_t[:, None] * Cw,
            Cxb - Cu,
        ]
    )
    Dm = jnp.vstack(
        [
            Dx,
            Dv,
            Da,
            Du,
            Du - I4,
            jnp.diag(k_t) - k_t[:, None] * Du - c_t[:, None] * Dw,
            Dx - Du,
        ]
    )
    D1 = jnp.vstack([Z4, D1v, D1a, Z4, Z4, jnp.diag(c_t), Z4])
    return As, Bs, C, Dm, D1


# ------------------------------------------------------------- numpy wrappers


def _susp(s: Suspension) -> tuple[np.ndarray, np.ndarray]:
    return s.stiffness_N_per_m.per_corner(), s.damping_Ns_per_m.per_corner()


def _unsp(u: Unsprung) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        u.mass_kg.per_corner(),
        u.tyre_stiffness_N_per_m.per_corner(),
        u.tyre_damping_Ns_per_m.per_corner(),
    )


def _np(mats) -> tuple[np.ndarray, ...]:
    return tuple(np.asarray(m, dtype=float) for m in mats)


def _to_ss(mats) -> StateSpace:
    return StateSpace(*_np(mats[:4]))


def _dummy_rows(body: BodyMatrices, dc: np.ndarray) -> np.ndarray:
    """Indices of the force rows written as ``(d/dt + 1) c = 0`` (no Maxwell state)."""
    if body.D is None:
        return np.zeros(0, int)
    D = np.asarray(body.D)
    return np.flatnonzero((dc == 0.0) | np.all(D == 0.0, axis=1))


def _project_out(A, B, Cs, nb, rows, E_rows):
    """Restrict to the complement of the uncontrollable modes at -1 (left eigenvectors ``E_rows``).

    ``S = null(E_rows)`` is A-invariant and contains range(B), so with an
    orthonormal basis Q of S the realisation ``(Q^T A Q, Q^T B, C Q)`` is exact.
    """
    if rows.size == 0:
        return A, B, Cs
    _, sv, vt = np.linalg.svd(E_rows)
    Q = vt[rows.size :].T
    return Q.T @ A @ Q, Q.T @ B, [C @ Q for C in Cs]


def _check_regular(E: np.ndarray, what: str) -> None:
    # rows scaled to unit size first: the Maxwell rows (dC D ~ 1e-5) and the mass
    # rows (m_u ~ 50) differ by orders of magnitude without being near-singular
    E = E / np.maximum(np.abs(E).max(axis=1, keepdims=True), 1e-300)
    sv = np.linalg.svd(E, compute_uv=False)
    if not np.all(np.isfinite(sv)) or sv[-1] <= 1e-13 * sv[0]:
        raise ValueError(
            f"{what}: the damper-loop equations are singular (static compliance D singular "
            "on a corner whose damping changes?); the frequency-domain chain "
            "(chain_frequency_response) still applies"
        )


# Jitted once per body size: assembling the interconnection op by op would cost
# milliseconds of dispatch per parameter variant.
_hf_jit = jax.jit(hf_matrices)
_hn_jit = jax.jit(hn_matrices)
_chain_jit = jax.jit(chain_matrices)
_vehicle_jit = jax.jit(vehicle_matrices)
_hf_desc_jit = jax.jit(_hf_descriptor)
_g_desc_jit = jax.jit(_g_descriptor)


def _hf_numpy(b: BodyMatrices, test: Suspension, new: Suspension, hn: bool = False):
    ko, co = _susp(test)
    kn, cn = _susp(new)
    A, B, C, D = _np((_hn_jit if hn else _hf_jit)(b, ko, co, kn, cn))
    if b.D is not None:
        nb = b.A.shape[0]
        rows = _dummy_rows(b, cn - co)
        E, *_ = _np(_hf_desc_jit(b.A, b.B, b.Cx, b.D, kn - ko, cn - co))
        _check_regular(E, "Hf")
        A, B, (C,) = _project_out(A, B, [C], nb, rows, E[nb + rows])
        if rows.size == 0 and not hn:
            D = np.zeros_like(D)  # exactly: every force row of Hf is a Maxwell state
    return A, B, C, D


@in_numerics
def suspension_swap(
    body: ModalModel | BodyMatrices | StateSpace, test: Suspension, new: Suspension
) -> StateSpace:
    """Hf (eq. 16) as a StateSpace: 4 forces at B1..B4 -> 4 displacements (always proper)."""
    return StateSpace(*_hf_numpy(_as_body(body), test, new))


@in_numerics
def ground_to_body_hn(
    body: ModalModel | BodyMatrices | StateSpace, test: Suspension, new: Suspension
) -> StateSpace:
    """Hn (eq. 18) as a StateSpace: 4 displacements of the suspension bases -> 4 at B1..B4.

    Raises:
        ImproperChainError: Hn is improper (static compliance and ``dC = 0`` on a
            corner, module docstring).
    """
    b = _as_body(body)
    _, cn = _susp(new)
    rows = _dummy_rows(b, cn - _susp(test)[1])
    if rows.size and np.any(cn[rows] != 0.0):
        names = ", ".join(("FL", "FR", "RL", "RR")[i] for i in rows)
        raise ImproperChainError(
            "Hn is improper for this model and car: the model's static compliance meets "
            f"an unchanged damper (new damping == test damping on {names}), so Hn(s) ~ "
            "D Cn s; G (with the unsprung masses) is proper, and the frequency-domain "
            "chain gives Hn pointwise"
        )
    return StateSpace(*_hf_numpy(b, test, new, hn=True))


def _g_numpy(b: BodyMatrices, car: CarParameters):
    ko, co, kn, cn, mu, kt, ct = car.corner_arrays()
    A, B, C, D = _np(_chain_jit(b, ko, co, kn, cn, mu, kt, ct))
    if b.D is not None:
        nb = b.A.shape[0]
        rows = _dummy_rows(b, cn - co)
        E, *_ = _np(_g_desc_jit(b.A, b.B, b.Cx, b.D, kn - ko, cn - co, kn, cn, mu, kt, ct))
        _check_regular(E, "G")
        A, B, (C,) = _project_out(A, B, [C], nb, rows, E[nb + rows])
        if rows.size == 0:
            D = np.zeros_like(D)  # exactly: x = Cx z + D f with f a state
    return A, B, C, D


@in_numerics
def ground_to_body(
    model: ModalModel | BodyMatrices | StateSpace, car: CarParameters, unsprung: bool = True
) -> StateSpace:
    """G (eq. 25; ``unsprung=False``: Hn, eq. 18) as a StateSpace, 4 ground inputs -> B1..B4.

    State dimension: body states + 8 (``x_u`` and the unsprung velocities), + one
    Maxwell state per corner whose damping changes when the model has a static
    compliance.
    """
    b = _as_body(model)
    if not unsprung:
        return ground_to_body_hn(b, car.test, car.suspension)
    return StateSpace(*_g_numpy(b, car))


@in_numerics
def maxwell_poles(model: ModalModel | BodyMatrices | StateSpace, car: CarParameters) -> np.ndarray:
    """The fast real poles of G that the Maxwell elements add (rad/s), sorted.

    The finite eigenvalues of the force block ``(dC D) f' = -(I + dK D + dC Cx B) f``
    on the active corners -- the poles the damper forces would have on a rigid
    body and rigid wheels; G's own Maxwell poles are within a fraction of a percent
    of them when they lie far above the body and wheel modes.  Empty without a
    static compliance.  A positive value is an unstable pole (module docstring).
    """
    b = _as_body(model)
    if b.D is None:
        return np.zeros(0)
    ko, co = _susp(car.test)
    kn, cn = _susp(car.suspension)
    dk, dc = kn - ko, cn - co
    act = np.setdiff1d(np.arange(4), _dummy_rows(b, dc))
    if act.size == 0:
        return np.zeros(0)
    D = np.asarray(b.D)
    P = np.eye(4) + dk[:, None] * D + dc[:, None] * (np.asarray(b.Cx) @ np.asarray(b.B))
    L = (dc[:, None] * D)[np.ix_(act, act)]
    lam = np.linalg.eigvals(-np.linalg.solve(L, P[np.ix_(act, act)]))
    return (
        np.sort(lam.real)
        if np.all(np.abs(lam.imag) <= 1e-9 * np.abs(lam))
        else np.sort_complex(lam)
    )


# ----------------------------------------------------------- vehicle outputs (numpy)


class VehicleOutputs(NamedTuple):
    """Frequency responses of the full car to ground displacement, each (n_freq, 4, 4).

    ``[k, i, j]``: output at corner i (FL, FR, RL, RR) per metre of ground
    displacement under wheel j, at ``s[k]`` (rad/s).  Units per metre of ground
    input: displacements, deflections and travel m/m, velocity (m/s)/m,
    acceleration (m/s^2)/m, tyre load N/m.  Signs: displacements positive up;
    ``tyre_deflection = x_u - u_g`` (negative = tyre compressed);
    ``tyre_load = K_t (u_g - x_u) + C_t (u_g' - x_u')`` is the dynamic tyre force
    on the wheel, positive upward (a load increase on the tyre, beyond the
    static load); ``suspension_travel = x - x_u`` (negative = bump/compression).
    """

    body_displacement: np.ndarray
    body_velocity: np.ndarray
    body_acceleration: np.ndarray
    unsprung_displacement: np.ndarray
    tyre_deflection: np.ndarray
    tyre_load: np.ndarray
    suspension_travel: np.ndarray


@dataclass(frozen=True, eq=False)
class VehicleStateSpace:
    """The full car under ground displacement: ``y = C xi + D u_g + D1 u_g'``.

    Attributes:
        A, B, C, D, D1: real matrices; inputs the 4 ground displacements (m) under
            FL, FR, RL, RR; outputs the groups of :attr:`groups`, 4 rows each.
        groups: output group name -> slice of rows (:data:`OUTPUT_GROUPS`, the
            same meaning and signs as :class:`VehicleOutputs`).
        left_out: groups without a realisation of this form, with the reason
            (``body_acceleration`` when the body displacement has a feedthrough).

    ``D1`` (the input-derivative term) is nonzero only for ``tyre_load`` (the
    tyre damper) and, with a static compliance, ``body_acceleration``; the
    proper part is :meth:`proper_part`.  Time responses to a road profile:
    simulate the proper part and add ``D1 u_g'``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    D1: np.ndarray
    groups: dict[str, slice]
    left_out: dict[str, str]

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def proper_part(self, group: str | None = None) -> StateSpace:
        """``(A, B, C, D)`` of all outputs (or one group), without the ``D1 u'`` term."""
        rows = slice(None) if group is None else self._rows(group)
        return StateSpace(self.A, self.B, self.C[rows], self.D[rows])

    def group(self, name: str) -> StateSpace:
        """One output group as a proper StateSpace (``ImproperChainError`` if it has D1)."""
        rows = self._rows(name)
        if np.any(self.D1[rows] != 0.0):
            raise ImproperChainError(
                f"{name} has an input-derivative term (D1 != 0); use proper_part() plus "
                "D1 u_g', or frequency_response()"
            )
        return self.proper_part(name)

    def frequency_response(self, s) -> dict[str, np.ndarray]:
        """Group name -> (len(s), 4, 4) complex ``C (sI - A)^-1 B + D + s D1``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
        Y = self.proper_part().frequency_response(s) + s[:, None, None] * self.D1[None]
        return {k: Y[:, sl] for k, sl in self.groups.items()}

    def _rows(self, name: str) -> slice:
        if name not in self.groups:
            why = self.left_out.get(name, "unknown group")
            raise KeyError(f"output group {name!r} not available: {why}")
        return self.groups[name]


@in_numerics
def vehicle_state_space(
    model_or_body: ModalModel | BodyMatrices | StateSpace, car: CarParameters
) -> VehicleStateSpace:
    """The full car's ride and road-holding outputs as one state space (:class:`VehicleStateSpace`).

    Inputs: ground displacements (m) under the four contact points; outputs the
    groups of :data:`OUTPUT_GROUPS` (4 corners each).  Exact; the state is that of
    :func:`ground_to_body`.
    """
    b = _as_body(model_or_body)
    ko, co, kn, cn, mu, kt, ct = car.corner_arrays()
    A, B, C, D, D1 = (m.copy() for m in _np(_vehicle_jit(b, ko, co, kn, cn, mu, kt, ct)))
    nb = b.A.shape[0]
    Dz = np.zeros((4, 4)) if b.D is None else np.asarray(b.D)
    E, *_ = _np(_g_desc_jit(b.A, b.B, b.Cx, Dz, kn - ko, cn - co, kn, cn, mu, kt, ct))
    _check_regular(E, "vehicle outputs")
    rows = (
        np.arange(4) if b.D is None else _dummy_rows(b, cn - co)
    )  # D = 0: every force row is algebraic
    A, B, (C,) = _project_out(A, B, [C], nb, rows, E[nb + rows])
    groups = {g: slice(4 * i, 4 * i + 4) for i, g in enumerate(OUTPUT_GROUPS)}
    left_out: dict[str, str] = {}
    if b.D is None or rows.size == 0:
        # structurally zero: the body displacement has relative degree >= 1
        D[groups["body_displacement"]] = 0.0
        D1[groups["body_velocity"]] = 0.0
    else:
        left_out["body_acceleration"] = (
            "the body displacement has a feedthrough (static compliance on a corner with "
            "unchanged damping): its acceleration is improper of degree two; use "
            "vehicle_outputs (frequency domain)"
        )
    keep = [g for g in OUTPUT_GROUPS if g not in left_out]
    idx = np.concatenate([np.arange(groups[g].start, groups[g].stop) for g in keep])
    new_groups = {g: slice(4 * i, 4 * i + 4) for i, g in enumerate(keep)}
    return VehicleStateSpace(A, B, C[idx], D[idx], D1[idx], new_groups, left_out)


def _h_of_body(b: BodyMatrices, s: np.ndarray) -> np.ndarray:
    ss = StateSpace(b.A, b.B, b.Cx, np.zeros((4, 4)) if b.D is None else b.D)
    return ss.frequency_response(s)


def vehicle_outputs(
    model_or_body: ModalModel | BodyMatrices | StateSpace, car: CarParameters, s
) -> VehicleOutputs:
    """Ride and road-holding frequency responses at complex ``s`` (rad/s), pointwise.

    The paper's formulas (eq. 16-25) evaluated per point: ``X = G U_g`` (eq. 25)
    and the unsprung displacement of eq. (21-22),
    ``X_u = Cw^-1 (Dn X + Dt U_g)`` (``Cw = M_u s^2 + Dn + Dt``), from which
    velocity ``s X``, acceleration ``s^2 X``, tyre deflection ``X_u - U_g``, tyre
    load ``Dt (U_g - X_u)`` and suspension travel ``X - X_u`` (signs and units in
    :class:`VehicleOutputs`).  Valid for every model (with or without static
    compliance); the state-space version is :func:`vehicle_state_space`.
    ``model_or_body``: a :class:`ModalModel` (H from its residues) or the body
    block (H from its matrices).
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    if isinstance(model_or_body, ModalModel):
        H = receptance_frequency_response(model_or_body, s)
    else:
        H = _h_of_body(_as_body(model_or_body), s)
    X, Xu, dt = _chain_from_h(H, car, s, with_unsprung=True)
    eye = np.eye(4)[None]
    return VehicleOutputs(
        body_displacement=X,
        body_velocity=s[:, None, None] * X,
        body_acceleration=s[:, None, None] ** 2 * X,
        unsprung_displacement=Xu,
        tyre_deflection=Xu - eye,
        tyre_load=dt[:, :, None] * (eye - Xu),
        suspension_travel=X - Xu,
    )


# ------------------------------------------------------------- frequency domain


class PointwiseChain(NamedTuple):
    """The chain at each point ``s`` (eq. 16-25): :func:`chain_from_receptance`.

    ``Hf``, ``Hn``, ``G`` and ``unsprung`` are (..., F, 4, 4); ``unsprung`` is the
    unsprung displacement per metre of ground input, ``T_u = A G - B``
    (eq. 21-22: ``X_u = A X - B U_g``); ``tyre`` the tyre's ``D_t(s) = K_t + C_t s``
    (..., F, 4), N/m.
    """

    Hf: np.ndarray
    Hn: np.ndarray
    G: np.ndarray
    unsprung: np.ndarray
    tyre: np.ndarray


def chain_from_receptance(H, p: CornerParameters, s) -> PointwiseChain:
    """The paper's formulas (eq. 16, 18, 21-25) at each point, from ``H`` (..., F, 4, 4).

    ``s`` (..., F) complex (rad/s); ``p`` per-corner SI arrays
    (:meth:`gqcar.params.CarParameters.corner_arrays`) broadcasting against
    ``(..., 4)``.  Four-by-four complex solves per point, no inverses.  Numpy in,
    numpy out; with any JAX array among the inputs it is ``jax.numpy`` and
    traceable (differentiable w.r.t. ``p``, vmappable over variants; call it
    inside ``expfit.numerics()`` for float64).
    """
    xp = jnp if any(isinstance(a, jax.Array) for a in (H, s, *p)) else np
    H = xp.asarray(H)
    s = xp.asarray(s)[..., None]  # (..., F, 1) against the corner axis
    do = p.k_old + p.c_old * s  # eq. 14
    dn = p.k_new + p.c_new * s
    dt = p.k_t + p.c_t * s
    eye = xp.eye(4)
    Hf = xp.linalg.solve(eye + H * (dn - do)[..., None, :], H)  # eq. 16
    Hn = Hf * dn[..., None, :]  # eq. 18: Hf @ diag(Dn)
    cw = p.m_u * s**2 + dn + dt  # eq. 21: diagonal
    a = dn / cw  # eq. 23
    b = -dt / cw
    # G = (A - Hn^-1)^-1 B = Hn (A Hn - I)^-1 B   (eq. 25)
    G = Hn @ xp.linalg.solve(a[..., :, None] * Hn - eye, eye * b[..., None, :])
    Tu = a[..., :, None] * G - eye * b[..., None, :]  # eq. 21-22 (diagonal A, B)
    return PointwiseChain(Hf, Hn, G, Tu, dt)


def _chain_from_h(H: np.ndarray, car: CarParameters, s: np.ndarray, stage="G", with_unsprung=False):
    ch = chain_from_receptance(H, car.corner_arrays(), s)
    if stage in ("Hf", "Hn"):
        return getattr(ch, stage)
    if not with_unsprung:
        return ch.G
    return ch.G, ch.unsprung, ch.tyre


def chain_frequency_response(
    model: ModalModel, car: CarParameters, s: np.ndarray, stage: Stage = "G"
) -> np.ndarray:
    """The paper's formulas (eq. 16, 18, 21-25) evaluated pointwise: (len(s), 4, 4) complex.

    ``stage``: ``"H"`` (eq. 7), ``"Hf"`` (eq. 16, force -> displacement), ``"Hn"``
    (eq. 18, suspension-base -> body displacement) or ``"G"`` (eq. 25, ground ->
    body displacement).  Works for every model.
    """
    if stage not in ("H", "Hf", "Hn", "G"):
        raise ValueError(f"stage must be one of 'H', 'Hf', 'Hn', 'G', got {stage!r}")
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    H = receptance_frequency_response(model, s)
    if stage == "H":
        return H
    return _chain_from_h(H, car, s, stage)
