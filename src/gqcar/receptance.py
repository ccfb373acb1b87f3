"""The receptance H(s) between forces and displacements at B1..B4 (eq. 6-11).

From the residue form of :mod:`gqcar.modal`::

    H(s) = sum_k [ R_k / (s - p_k) + conj(R_k) / (s - conj(p_k)) ] + D,

with ``R_k[p, e] = residues_m_per_N[e, p, k]`` and ``D[p, e] =
static_compliance_m_per_N[e, p]``.  Matrix convention: ``H[p, e]`` is the
displacement at point ``p`` per newton at corner ``e`` -- the *transpose* of the
model's ``[excited, point]`` arrays.  For a fit of a reciprocal car (eq. 8-11) H
is symmetric, so the distinction only matters for fits that do not tie
reciprocity.

Relative degree and feedthrough (what :mod:`gqcar.chain` has to handle):

* ``D != 0`` (a fit with a residual compliance, or the paper's unconstrained
  eq. (1): ``D = x(0) = R0 + sum b_k``): relative degree zero.  The chain's damper
  loops then contain ``s C D``: a compliance in series with a damper (a Maxwell
  element), realised with the damper forces as states.
* ``D = 0`` and ``sum_k 2 Re R_k = x'(0) != 0``: relative degree one; the
  velocity output ``s H`` has the feedthrough ``x'(0)``.
* ``D = 0`` and ``x'(0) = 0``: relative degree two, as the receptance of a
  mechanical system (eq. 9).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from gqcar.aliased import fold_aliased_pairs
from gqcar.lti.statespace import StateSpace
from gqcar.modal import ModalModel


def initial_values(model: ModalModel) -> tuple[np.ndarray, np.ndarray]:
    """``(x(0+), x'(0+))`` of the unit-step responses as (4, 4) [point, excited] matrices.

    ``x(0+) = D = H(inf)`` and ``x'(0+) = sum_k 2 Re R_k`` (:mod:`gqcar.modal`).
    """
    return model.static_compliance_m_per_N.T.copy(), model.initial_velocity_m_per_Ns.T


def receptance_frequency_response(model: ModalModel, s: np.ndarray) -> np.ndarray:
    """H(s) of eq. (6-7) at complex points ``s``: shape (len(s), 4, 4), ``H[k, p, e]``.

    Pointwise evaluation of the residue form, valid for every model; aliased pairs
    enter as their static share (:func:`gqcar.aliased.fold_aliased_pairs`).
    """
    return fold_aliased_pairs(model).receptance(s)


def _modal_realisation(
    model: ModalModel, rank_rtol: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Real ``(A, B, Cx)`` of the modal sum ``sum_k R_k/(s - p_k) + conj`` (no D)."""
    sig = model.sigma
    om = model.omega
    res_pe = np.transpose(model.residues_m_per_N, (2, 1, 0))  # [pair, point, excited]
    blocks_A, blocks_B, blocks_C = [], [], []
    for k in range(model.n_pairs):
        res = res_pe[k]
        if rank_rtol is None:
            cc, bc = res, np.eye(4, dtype=complex)
        else:
            u, sv, vh = np.linalg.svd(res)
            r = int(np.count_nonzero(sv > rank_rtol * sv[0])) if sv[0] > 0 else 0
            if r == 0:
                continue
            cc, bc = u[:, :r], sv[:r, None] * vh[:r]
        n = cc.shape[1]
        eye = np.eye(n)
        # complex state zeta = p + i q, zeta' = lambda zeta + b f, x = 2 Re(c zeta)
        blocks_A.append(np.block([[-sig[k] * eye, -om[k] * eye], [om[k] * eye, -sig[k] * eye]]))
        blocks_B.append(np.vstack([bc.real, bc.imag]))
        blocks_C.append(2.0 * np.hstack([cc.real, -cc.imag]))
    n_states = sum(m.shape[0] for m in blocks_A)
    A = np.zeros((n_states, n_states))
    i = 0
    for blk in blocks_A:
        m = blk.shape[0]
        A[i : i + m, i : i + m] = blk
        i += m
    B = np.vstack(blocks_B) if blocks_B else np.zeros((0, 4))
    Cx = np.hstack(blocks_C) if blocks_C else np.zeros((4, 0))
    return A, B, Cx


def receptance_state_space(
    model: ModalModel,
    outputs: Literal["both", "displacement"] = "both",
    rank_rtol: float | None = None,
) -> StateSpace:
    """A real state-space realisation of H(s) (eq. 6-7): inputs the 4 forces at B1..B4.

    Outputs: ``"displacement"`` gives the 4 displacements, ``x = Cx z + D f``
    (``D`` the static compliance); ``"both"`` adds the 4 velocities ``v = s x``
    (``C_vel = Cx A``, ``D_vel = Cx B``), which exist as a proper system only
    when ``D = 0``.

    Each pair k contributes ``R_k/(s - p_k) + conj``, realised with real
    coordinates ``(p, q)`` of a complex state: ``A_k = [[-s_k, -w_k], [w_k, -s_k]]``
    per state pair.  With ``rank_rtol=None`` one complex state per input is used
    (``B = I``, ``C = R_k``: ``8 j`` real states, always exact).  With a float,
    ``R_k`` is factored by SVD and singular values below ``rank_rtol * max`` are
    dropped (``2 rank(R_k)`` states per pair): minimal and exact for a true
    mechanical H (rank-one residues of distinct modes), an approximation of
    relative size ``rank_rtol`` otherwise.

    Aliased pairs enter as their static share (:func:`gqcar.aliased.fold_aliased_pairs`).

    Raises:
        ValueError: ``outputs="both"`` for a model with a static compliance
            (the velocity output ``s H(s)`` is then improper).
    """
    if outputs not in ("both", "displacement"):
        raise ValueError(f"outputs must be 'both' or 'displacement', got {outputs!r}")
    model = fold_aliased_pairs(model)
    A, B, Cx = _modal_realisation(model, rank_rtol)
    Dx = model.static_compliance_m_per_N.T.copy()
    if outputs == "displacement":
        return StateSpace(A, B, Cx, Dx)
    if model.has_static_compliance:
        raise ValueError(
            "the model has a static compliance (x(0+) = D != 0): the velocity output "
            "s H(s) is improper; use outputs='displacement' (the chain, gqcar.chain, "
            "handles D itself)"
        )
    return StateSpace(A, B, np.vstack([Cx, Cx @ A]), np.vstack([Dx, Cx @ B]))


_FR = [1, 0, 3, 2]  # lateral mirror: FL<->FR, RL<->RR


def _half_pattern(fl: np.ndarray, rl: np.ndarray) -> np.ndarray:
    """(4, 4, ...) ``[excited, point, ...]`` from the FL and RL rows (section 9)."""
    out = np.empty((4, *fl.shape), dtype=np.result_type(fl, rl))
    out[0] = fl  # column H1
    out[1] = fl[_FR]  # column H2 = mirror of H1
    out[2] = np.stack([fl[2], fl[3], rl[2], rl[3]])  # column H3
    out[3] = out[2][_FR]  # column H4 = mirror of H3
    return out


def assemble_from_half(
    sigma: np.ndarray,
    omega: np.ndarray,
    fl: np.ndarray,
    rl: np.ndarray,
    *,
    static_fl: np.ndarray | None = None,
    static_rl: np.ndarray | None = None,
    zero_initial_displacement: bool = False,
    zero_initial_velocity: bool = False,
    info: dict | None = None,
) -> ModalModel:
    """The full four-test ModalModel from the FL and RL tests only (section 9).

    ``fl``, ``rl``: the 4 points (FL, FR, RL, RR) for a force at FL, resp. RL,
    either as residues (4, j) complex, with ``static_fl`` / ``static_rl`` (4,) the
    static compliances (None: zeros), or as step-basis coefficients (4, 2j+1)
    (``gqcar.ModalModel/1``; then ``zero_initial_displacement`` sets D = 0
    exactly).  Lateral symmetry and reciprocity give, exactly as the paper's
    Matlab code (``H1 = fl``, ``H3 = rl`` as columns of H)::

        H = [H1(1) H1(2) H3(1) H1(4);      H3(1) := H1(3)   (reciprocity)
             H1(2) H1(1) H3(2) H1(3);      H3(2) := H1(4)   (reciprocity + symmetry)
             H1(3) H1(4) H3(3) H3(4);
             H1(4) H1(3) H3(4) H3(3)]

    i.e. the RL test's FL and FR channels are not used (replaced by the FL test's
    RL and RR channels).  ``zero_initial_velocity`` is accepted for the legacy
    callers and has no effect (the property is computed from the residues).
    """
    del zero_initial_velocity
    j = int(np.size(sigma))
    fl = np.asarray(fl)
    rl = np.asarray(rl)
    info = dict(info or {}, assembled_from_half=True)
    if fl.shape == (4, 2 * j + 1) and rl.shape == (4, 2 * j + 1):
        if static_fl is not None or static_rl is not None:
            raise ValueError("step-basis coefficients carry their static term (R0)")
        coef = _half_pattern(fl.astype(float), rl.astype(float))
        return ModalModel.from_step_coefficients(
            sigma, omega, coef, zero_initial_displacement=zero_initial_displacement, info=info
        )
    if fl.shape != (4, j) or rl.shape != (4, j):
        raise ValueError(
            f"fl and rl must be residues of shape (4, {j}) or step coefficients of shape "
            f"(4, {2 * j + 1}), got {fl.shape} and {rl.shape}"
        )
    res = _half_pattern(fl.astype(complex), rl.astype(complex))
    sfl = np.zeros(4) if static_fl is None else np.asarray(static_fl, float)
    srl = np.zeros(4) if static_rl is None else np.asarray(static_rl, float)
    return ModalModel(sigma, omega, res, _half_pattern(sfl, srl), info)


def complete_from_half(model: ModalModel) -> ModalModel:
    """:func:`assemble_from_half` using rows FL (0) and RL (2) of ``model`` (others ignored)."""
    r = model.residues_m_per_N
    d = model.static_compliance_m_per_N
    return assemble_from_half(
        model.sigma,
        model.omega,
        r[0],
        r[2],
        static_fl=d[0],
        static_rl=d[2],
        info=model.info,
    )
