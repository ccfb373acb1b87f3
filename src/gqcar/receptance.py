"""The receptance H(s) between forces and displacements at B1..B4 (eq. 6-11).

The fitted step response per newton of a step force at corner ``e`` is (eq. 1)::

    x_e(t) = R0 + sum_k e^{-sigma_k t} (a_k sin(omega_k t) + b_k cos(omega_k t)),

with ``R0, a_k, b_k`` the 4-vectors ``coefficients_m_per_N[e, :, 0 | 2k-1 | 2k]``.
Its Laplace transform is ``X_e(s) = R0/s + sum_k [a_k w_k + b_k (s + s_k)] / ((s + s_k)^2 + w_k^2)``
and, since the step force is ``1/s``, the e-th column of H is ``H_e(s) = s X_e(s)`` (section 5)::

    H(s) = R0 + sum_k s [a_k w_k + b_k (s + s_k)] / ((s + s_k)^2 + w_k^2).

Matrix convention: ``H[p, e]`` is the displacement at point ``p`` per newton at
corner ``e`` -- the *transpose* of ``coefficients_m_per_N[e, p]``.  For a fit of a
reciprocal car (eq. 8-11) H is symmetric, so the distinction only matters for
fits that do not enforce reciprocity.

Splitting off the value at infinity, each pair contributes
``b_k + [c1_k (s + s_k) + c0_k] / ((s + s_k)^2 + w_k^2)`` with

* ``c1_k = a_k w_k - b_k s_k`` (its share of the initial velocity x'(0)),
* ``c0_k = -w_k d_k``, ``d_k = a_k s_k + b_k w_k``,

equivalently a complex residue ``r_k = (c1_k + i d_k) / 2`` at the pole
``lambda_k = -s_k + i w_k`` and its conjugate.  Hence the feedthrough rules used by
:func:`receptance_state_space`:

* displacement output: ``D_disp = H(inf) = R0 + sum_k b_k = x(0)``.  It is zero
  iff the fit imposed ``x(0) = 0`` (``zero_initial_displacement``); then H is
  strictly proper.
* velocity output ``s H(s)`` (what turns the suspension dashpots into static
  gains in :mod:`gqcar.chain`): proper only if ``D_disp = 0``; its feedthrough
  is ``D_vel = C_disp B = sum_k c1_k = x'(0)``, zero iff ``x'(0) = 0`` is also
  imposed (``zero_initial_velocity``): then H has relative degree two, as the
  receptance of a mechanical system (eq. 9) does.  With ``x(0) = 0`` only, H
  has relative degree one and ``D_vel != 0``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from gqcar.lti.statespace import StateSpace
from gqcar.modal import ModalModel

ZERO_RTOL = 1e-9
"""A feedthrough below this fraction of its natural scale is treated as exactly zero."""


def _pair_matrices(model: ModalModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``R0 (4,4)``, ``a (j,4,4)``, ``b (j,4,4)`` as [point, excited] matrices."""
    coef = np.asarray(model.coefficients_m_per_N, dtype=float)
    j = model.n_pairs
    if coef.shape != (4, 4, 2 * j + 1):
        raise ValueError(f"coefficients must have shape (4, 4, {2 * j + 1}), got {coef.shape}")
    coef_pe = np.transpose(coef, (1, 0, 2))  # [point, excited, basis]
    r0 = coef_pe[:, :, 0]
    a = np.moveaxis(coef_pe[:, :, 1::2], 2, 0)
    b = np.moveaxis(coef_pe[:, :, 2::2], 2, 0)
    return r0, a, b


def initial_values(model: ModalModel) -> tuple[np.ndarray, np.ndarray]:
    """``(x(0), x'(0))`` of the fitted step responses as (4, 4) [point, excited] matrices.

    ``x(0) = R0 + sum b_k = H(inf)`` and ``x'(0) = sum (a_k w_k - b_k s_k)`` (eq. 1).
    """
    r0, a, b = _pair_matrices(model)
    sig = np.asarray(model.sigma, dtype=float)[:, None, None]
    om = np.asarray(model.omega, dtype=float)[:, None, None]
    return r0 + b.sum(axis=0), (a * om - b * sig).sum(axis=0)


def _zero_flags(model: ModalModel) -> tuple[bool, bool, np.ndarray, np.ndarray]:
    """Whether x(0) and x'(0) are (to be treated as) zero, with their values."""
    r0, a, b = _pair_matrices(model)
    x0, v0 = initial_values(model)
    sig = np.asarray(model.sigma, dtype=float)[:, None, None]
    om = np.asarray(model.omega, dtype=float)[:, None, None]
    scale_x = max(np.abs(r0).max(), np.abs(b).max(initial=0.0), np.finfo(float).tiny)
    scale_v = max(
        np.abs(a * om).max(initial=0.0), np.abs(b * sig).max(initial=0.0), np.finfo(float).tiny
    )
    x_zero = bool(model.zero_initial_displacement) or np.abs(x0).max() <= ZERO_RTOL * scale_x
    v_zero = bool(model.zero_initial_velocity) or np.abs(v0).max() <= ZERO_RTOL * scale_v
    return x_zero, v_zero, x0, v0


def receptance_frequency_response(model: ModalModel, s: np.ndarray) -> np.ndarray:
    """H(s) of eq. (6-7) at complex points ``s``: shape (len(s), 4, 4), ``H[k, p, e]``.

    Pointwise evaluation of ``H(s) = R0 + sum_k s [a_k w_k + b_k (s+s_k)] / ((s+s_k)^2 + w_k^2)``
    (``s X(s)`` of the fitted eq. (1)), valid for every fit, constrained or not.
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    r0, a, b = _pair_matrices(model)
    sig = np.asarray(model.sigma, dtype=float)
    om = np.asarray(model.omega, dtype=float)
    sp = s[:, None] + sig[None, :]  # (k, j)
    den = sp**2 + om[None, :] ** 2
    wa = s[:, None] * om[None, :] / den  # weight of a_k
    wb = s[:, None] * sp / den  # weight of b_k
    return r0[None] + np.einsum("kj,jpe->kpe", wa, a) + np.einsum("kj,jpe->kpe", wb, b)


def receptance_state_space(
    model: ModalModel,
    outputs: Literal["both", "displacement"] = "both",
    rank_rtol: float | None = None,
) -> StateSpace:
    """A real state-space realisation of H(s) (eq. 6-7): inputs the 4 forces at B1..B4.

    Outputs: ``"both"`` gives 8 outputs ``[x (4); v (4)]`` (displacements, then
    velocities ``v = s x``, with ``C_vel = C_disp A``, ``D_vel = C_disp B``);
    ``"displacement"`` gives the 4 displacements only.

    Each pair k contributes ``r_k/(s - lambda_k) + conj``, realised with real
    coordinates ``(p, q)`` of a complex state: ``A_k = [[-s_k, -w_k], [w_k, -s_k]]``
    per state pair.  With ``rank_rtol=None`` one complex state per input is used
    (``B = I``, ``C = r_k``: ``8 j`` real states, always exact).  With a float,
    the residue matrix ``r_k`` is factored by SVD and singular values below
    ``rank_rtol * max`` are dropped (``2 rank(r_k)`` states per pair): minimal and
    exact for a true mechanical H (rank-one residues of distinct modes), an
    approximation of relative size ``rank_rtol`` otherwise.

    Feedthrough (see the module docstring): ``D_disp = x(0)``, set to exactly 0
    when the model says ``zero_initial_displacement`` or ``|x(0)|`` is negligible;
    ``D_vel = x'(0)``, likewise 0 under ``zero_initial_velocity``.

    Raises:
        ValueError: ``outputs="both"`` for a model with ``x(0) != 0`` (the velocity
            output ``s H(s)`` is then improper).
    """
    if outputs not in ("both", "displacement"):
        raise ValueError(f"outputs must be 'both' or 'displacement', got {outputs!r}")
    r0, a, b = _pair_matrices(model)
    sig = np.asarray(model.sigma, dtype=float)
    om = np.asarray(model.omega, dtype=float)
    x_zero, v_zero, x0, _ = _zero_flags(model)

    blocks_A, blocks_B, blocks_C = [], [], []
    for k in range(model.n_pairs):
        c1 = a[k] * om[k] - b[k] * sig[k]
        d = a[k] * sig[k] + b[k] * om[k]
        res = 0.5 * (c1 + 1j * d)  # residue at lambda = -sigma + i omega, [point, excited]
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
    Dx = np.zeros((4, 4)) if x_zero else x0

    if outputs == "displacement":
        return StateSpace(A, B, Cx, Dx)
    if not x_zero:
        raise ValueError(
            "the fitted step responses do not start at zero (x(0) != 0): the velocity "
            "output s H(s) is improper. Refit with the zero_initial_displacement (and "
            "zero_initial_velocity) constraints, use outputs='displacement', or use the "
            "frequency-domain chain"
        )
    Cv = Cx @ A
    Dv = np.zeros((4, 4)) if v_zero else Cx @ B
    return StateSpace(A, B, np.vstack([Cx, Cv]), np.vstack([Dx, Dv]))


_FR = [1, 0, 3, 2]  # lateral mirror: FL<->FR, RL<->RR


def assemble_from_half(
    sigma: np.ndarray,
    omega: np.ndarray,
    fl: np.ndarray,
    rl: np.ndarray,
    *,
    zero_initial_displacement: bool = False,
    zero_initial_velocity: bool = False,
    info: dict | None = None,
) -> ModalModel:
    """The full four-test ModalModel from the FL and RL tests only (section 9).

    ``fl``, ``rl``: (4, 2j+1) coefficients of the 4 points (FL, FR, RL, RR) for
    a step force at FL, resp. RL.  Lateral symmetry and reciprocity give, exactly
    as the paper's Matlab code (``H1 = fl``, ``H3 = rl`` as columns of H)::

        H = [H1(1) H1(2) H3(1) H1(4);      H3(1) := H1(3)   (reciprocity)
             H1(2) H1(1) H3(2) H1(3);      H3(2) := H1(4)   (reciprocity + symmetry)
             H1(3) H1(4) H3(3) H3(4);
             H1(4) H1(3) H3(4) H3(3)]

    i.e. the RL test's FL and FR channels are not used (replaced by the FL test's
    RL and RR channels).  Done on the modal coefficients, so the result is an
    ordinary ModalModel with ``coefficients_m_per_N`` of shape (4, 4, 2j+1).
    """
    fl = np.asarray(fl, dtype=float)
    rl = np.asarray(rl, dtype=float)
    nb = 2 * np.size(sigma) + 1
    if fl.shape != (4, nb) or rl.shape != (4, nb):
        raise ValueError(f"fl and rl must have shape (4, {nb}), got {fl.shape} and {rl.shape}")
    coef = np.empty((4, 4, nb))
    coef[0] = fl  # column H1
    coef[1] = fl[_FR]  # column H2 = mirror of H1
    coef[2] = np.stack([fl[2], fl[3], rl[2], rl[3]])  # column H3
    coef[3] = coef[2][_FR]  # column H4 = mirror of H3
    return ModalModel(
        sigma=np.asarray(sigma, dtype=float).copy(),
        omega=np.asarray(omega, dtype=float).copy(),
        coefficients_m_per_N=coef,
        zero_initial_displacement=zero_initial_displacement,
        zero_initial_velocity=zero_initial_velocity,
        info=dict(info or {}, assembled_from_half=True),
    )


def complete_from_half(model: ModalModel) -> ModalModel:
    """:func:`assemble_from_half` using rows FL (0) and RL (2) of ``model`` (others ignored)."""
    coef = np.asarray(model.coefficients_m_per_N, dtype=float)
    return assemble_from_half(
        model.sigma,
        model.omega,
        coef[0],
        coef[2],
        zero_initial_displacement=model.zero_initial_displacement,
        zero_initial_velocity=model.zero_initial_velocity,
        info=model.info,
    )
