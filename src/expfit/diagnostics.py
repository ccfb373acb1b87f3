"""Statistics at the solution: joint covariance, standard errors and the flags of a fit.

Joint covariance (Gauss-Newton, scaled by the residual variance s^2 = RSS / dof).
The full Jacobian of the separable model y = Phi(sigma, omega) N theta is
``J = [A | B]``: ``A`` the columns of the nonlinear parameters at fixed theta,
``B`` block diagonal over coefficient groups (``B_u`` = the basis rows of the
group's channels; ties share a group, the constraints are in N).  With
``K_u = B_u^T B_u`` and ``W_u = K_u^+ B_u^T A`` the inverse of J^T J is, by
block elimination,

    cov(sigma, omega)   = s^2 S^+,             S = (A - B W)^T (A - B W),
    cov(theta_u, nl)    = -W_u cov(sigma, omega),
    cov(theta_u, theta_v) = s^2 delta_uv K_u^+ + W_u cov(sigma, omega) W_v^T.

``A - B W`` is A projected off the span of the basis (Kaufman's Jacobian); S is
formed from its SVD (column-scaled), ``K_u`` from the SVD of the stacked
triangular factors of the group's blocks, so no normal equations are formed.
In a fit (:func:`joint_covariance_factored_traced`) ``A`` is not formed
either: ``A_c = V_b B(beta_c)`` with V_b the pole derivatives of block b's
basis, so S comes from the SVD of the stacked small factors
``R_b [-W_g; B(beta_c)]`` of ``[Phi_b, V_b] = Q_b R_b`` (same singular values).
theta is mapped to the residues and static terms of every channel
(``r = (a - i b)/2``, ``d``), which carries the ties and the constraint into the
covariance (it is singular along a constraint, and tied channels are
perfectly correlated).
"""

from __future__ import annotations

import numpy as np

from expfit.status import FitFlag, SolverStatus

POOR_FIT_NRMSE = 0.05
"""A channel whose RMS residual exceeds this fraction of its range is flagged."""
RANK_RTOL = 1e-10
"""Relative singular value of a column-scaled Jacobian below which it is rank-deficient."""
DECAY_UNRESOLVED_FRACTION = 0.5
"""A pair with sigma above this fraction of the decay bound (pi/T: it loses 80 % of its
amplitude per sample) is flagged as unresolved: not a mode."""
OMEGA_NYQUIST_RATIO = 0.98
"""omega / (pi/T) above this: a pair at the Nyquist frequency (a negative real z-plane pole)."""
OMEGA_ZERO_RATIO = 1e-3
"""omega / (pi/T) below this: a pair at frequency 0 (a positive real z-plane pole)."""
FULL_COVARIANCE_MAX = 2000
"""Largest number of parameters for which ``covariance_full`` is formed (memory, JSON size)."""


def _pinv_sym_from_svd(S: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, bool]:
    """(V S^-2 V^T truncated, rank_deficient) from singular values S and right vectors V."""
    if S.size == 0:
        return np.zeros((V.shape[0], V.shape[0])), True
    keep = S > RANK_RTOL * S[..., :1]
    inv2 = np.where(keep, 1.0 / np.where(keep, S, 1.0) ** 2, 0.0)
    return (V * inv2[..., None, :]) @ np.swapaxes(V, -1, -2), bool(np.any(~keep))


def joint_covariance(
    A: np.ndarray,
    basis: np.ndarray,
    block_sizes: tuple[int, ...],
    group: np.ndarray,
    n_groups: int,
    s2: float,
    linear_map: np.ndarray,
    *,
    full: bool,
) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Covariance of [sigma, omega] (2j, 2j) and of all parameters (solver order).

    Args:
        A: (m, n, 2j) derivative of every channel's model w.r.t. [sigma, omega].
        basis: (B, n, p') derivative of a channel's model w.r.t. its free theta.
        block_sizes: channels per block; group: (m,) coefficient group per channel.
        s2: residual variance.
        linear_map: (q, p') theta -> the channel's reported linear parameters.
        full: also form the (2j + m q)^2 joint covariance.

    Returns:
        (cov_nonlinear, cov_full or None, rank_deficient).
    """
    m, _, P = A.shape
    B, _, p = basis.shape
    block = np.repeat(np.arange(B), block_sizes)
    Rb = np.empty((B, p, p))
    BtA = np.empty((m, p, P))  # B_c^T A_c
    start = 0
    for b, size in enumerate(block_sizes):  # loop over blocks (few), not samples
        Qb, Rb[b] = np.linalg.qr(basis[b])
        BtA[start : start + size] = np.einsum(
            "pq,mqk->mpk", Rb[b].T, np.einsum("np,mnk->mpk", Qb, A[start : start + size])
        )
        start += size
    # K_u = sum_{c in u} R_b(c)^T R_b(c), from the SVD of the stacked factors.
    sizes = np.bincount(group, minlength=n_groups)
    G = int(sizes.max())
    stacked = np.zeros((n_groups, G, p, p))
    slot = np.zeros(m, dtype=int)
    seen = np.zeros(n_groups, dtype=int)
    for c in range(m):  # channel bookkeeping (m small), no sample loop
        slot[c] = seen[group[c]]
        seen[group[c]] += 1
    stacked[group, slot] = Rb[block]
    _, Su, Vut = np.linalg.svd(stacked.reshape(n_groups, G * p, p), full_matrices=False)
    Kinv, lin_deficient = _pinv_sym_from_svd(Su, np.swapaxes(Vut, -1, -2))
    rhs = np.zeros((n_groups, p, P))
    np.add.at(rhs, group, BtA)
    W = Kinv @ rhs  # (U, p', 2j)

    E = np.empty_like(A)
    start = 0
    for b, size in enumerate(block_sizes):
        sl = slice(start, start + size)
        E[sl] = A[sl] - np.einsum("np,mpk->mnk", basis[b], W[group[sl]])
        start += size
    J = E.reshape(-1, P)
    colnorm = np.linalg.norm(J, axis=0)
    colnorm = np.where(colnorm > 0, colnorm, 1.0)
    _, S, Vt = np.linalg.svd(J / colnorm, full_matrices=False)
    Sinv_sq, nl_deficient = _pinv_sym_from_svd(S, Vt.T)
    cov_nn = s2 * Sinv_sq / np.outer(colnorm, colnorm)
    deficient = nl_deficient or lin_deficient
    if not full:
        return cov_nn, None, deficient

    # Free parameters: [nl (P), theta_0 (p'), ..., theta_{U-1}] -> reported per channel.
    U = n_groups
    L = linear_map  # (q, p')
    q = L.shape[0]
    W2 = W.reshape(U * p, P)
    cov_tn = -W2 @ cov_nn  # (U p', P)
    cov_tt = -cov_tn @ W2.T  # W cov_nn W^T
    for u in range(U):  # the block diagonal s^2 K_u^+ (groups, not samples)
        cov_tt[u * p : (u + 1) * p, u * p : (u + 1) * p] += s2 * Kinv[u]
    LL = np.kron(np.eye(U), L)  # (U q, U p')
    lin_tn = LL @ cov_tn  # (U q, P)
    lin_tt = LL @ cov_tt @ LL.T  # (U q, U q)
    rows = (group[:, None] * q + np.arange(q)[None, :]).ravel()  # channel -> its group's rows
    n_full = P + m * q
    cov = np.empty((n_full, n_full))
    cov[:P, :P] = cov_nn
    cov[P:, :P] = lin_tn[rows]
    cov[:P, P:] = lin_tn[rows].T
    cov[P:, P:] = lin_tt[np.ix_(rows, rows)]
    return cov_nn, cov, deficient


def flags_and_warnings(
    *,
    status: SolverStatus,
    sigma: np.ndarray,
    omega: np.ndarray,
    cov_nn: np.ndarray,
    nrmse: np.ndarray,
    omega_max: float,
    sigma_max: float,
    rank_deficient: bool,
    start_padded: int = 0,
    notes: tuple[str, ...] = (),
) -> tuple[frozenset[FitFlag], tuple[str, ...]]:
    """The flags of a fit (pairs ordered by omega) and the warning texts made from them."""
    j = sigma.size
    flags: set[FitFlag] = set()
    texts = list(notes)

    def raise_(flag: FitFlag, text: str) -> None:
        flags.add(flag)
        texts.append(text)

    if start_padded:
        raise_(
            FitFlag.START_PADDED,
            f"the Appendix B estimate found {j - start_padded} of {j} pairs; "
            f"{start_padded} start(s) were spread over the band: consider fewer pairs",
        )
    if not status.converged:
        raise_(FitFlag.NOT_CONVERGED, f"solver did not converge ({status.message})")
    if rank_deficient:
        raise_(
            FitFlag.RANK_DEFICIENT,
            "rank-deficient Jacobian: some sigma/omega or coefficients are not identifiable "
            "from these data; use fewer pairs",
        )
    ratio = omega / omega_max
    se = np.sqrt(np.clip(np.diag(cov_nn), 0, None))
    # The tests as arrays; texts are made only for the pairs that raise a flag.
    at_nyquist = ratio > OMEGA_NYQUIST_RATIO
    at_zero = ratio < OMEGA_ZERO_RATIO
    sigma_zero = sigma < 1e-6 * omega_max
    unresolved = sigma > DECAY_UNRESOLVED_FRACTION * sigma_max
    loose = (se[:j] > 0.5 * sigma) | (se[j:] > 0.5 * omega)
    for k in np.flatnonzero(at_nyquist | at_zero | sigma_zero | unresolved | loose):
        if at_nyquist[k]:
            raise_(
                FitFlag.OMEGA_AT_NYQUIST,
                f"pair {k + 1}: omega = {omega[k]:.4g} rad/s is at the Nyquist bound "
                f"pi/T = {omega_max:.4g} (aliased or spurious mode)",
            )
        if at_zero[k]:
            raise_(
                FitFlag.OMEGA_AT_ZERO,
                f"pair {k + 1}: omega = {omega[k]:.4g} rad/s is at the lower bound 0",
            )
        if sigma_zero[k]:
            raise_(
                FitFlag.SIGMA_AT_ZERO,
                f"pair {k + 1}: sigma = {sigma[k]:.3g} 1/s is at the lower bound 0",
            )
        if unresolved[k]:
            raise_(
                FitFlag.DECAY_UNRESOLVED,
                f"pair {k + 1}: sigma = {sigma[k]:.4g} 1/s decays faster than the sampling "
                f"resolves (above {DECAY_UNRESOLVED_FRACTION:g} x pi/T_min = "
                f"{DECAY_UNRESOLVED_FRACTION * sigma_max:.4g} 1/s): not a mode; "
                f"use fewer pairs",
            )
        if loose[k]:
            raise_(
                FitFlag.POORLY_DETERMINED,
                f"pair {k + 1} is poorly determined (standard error above half its value)",
            )
    poles = -sigma + 1j * omega
    close = np.abs(poles[:, None] - poles[None, :]) < 1e-3 * np.abs(poles)[:, None]
    for a, b in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        raise_(FitFlag.COINCIDENT_PAIRS, f"pairs {a + 1} and {b + 1} coincide: use fewer pairs")
    worst = int(np.argmax(nrmse))
    if nrmse[worst] > POOR_FIT_NRMSE:
        raise_(
            FitFlag.POOR_FIT,
            f"poor fit: channel {worst} has NRMSE {nrmse[worst]:.3g} "
            f"(> {POOR_FIT_NRMSE}); {int(np.sum(nrmse > POOR_FIT_NRMSE))} channel(s) above",
        )
    return frozenset(flags), tuple(texts)


def residual_pair_mask(
    sigma: np.ndarray, omega: np.ndarray, omega_max: float, sigma_max: float
) -> np.ndarray:
    """Boolean mask of the *residual pairs*: where a continuous-time mode is not resolved.

    A pair with ``omega / omega_max`` below :data:`OMEGA_ZERO_RATIO` or above
    :data:`OMEGA_NYQUIST_RATIO` (a real z-plane pole, positive or negative), or
    with ``sigma`` above :data:`DECAY_UNRESOLVED_FRACTION` of ``sigma_max``, is
    not a mode of the band (the same bounds as the flags of
    :func:`flags_and_warnings`).  On a record of modes above the band it is how
    the sampling shows them: a mode above pi/T aliases to a real z-plane pole
    pair, and a fast mode leaves a transient of a few samples.  Such pairs are
    the discrete-time counterpart of a static term: they carry the
    deterministic share of the modes left out, which a static term cannot.
    """
    ratio = np.asarray(omega, float) / omega_max
    return (
        (ratio < OMEGA_ZERO_RATIO)
        | (ratio > OMEGA_NYQUIST_RATIO)
        | (np.asarray(sigma, float) > DECAY_UNRESOLVED_FRACTION * sigma_max)
    )


def residual_pairs(fit) -> np.ndarray:
    """:func:`residual_pair_mask` of a :class:`~expfit.FitResult` (pairs ordered by omega).

    ``omega_max = pi / T`` of the coarsest block, ``sigma_max`` the fit's decay
    bound (``fit.info["sigma_max"]``), as in the fit's flags.
    """
    dt = max(float(t[1] - t[0]) for t in fit.times)
    omega_max = np.pi / dt
    return residual_pair_mask(
        fit.sigma, fit.omega, omega_max, float(fit.info.get("sigma_max", omega_max))
    )


def aliased_pairs(fit) -> np.ndarray:
    """Boolean mask of the residual pairs at the Nyquist bound (``omega / (pi/T)`` above
    :data:`OMEGA_NYQUIST_RATIO`, pairs ordered by omega): a negative real z-plane pole,
    whose ``omega`` is not a frequency (every ``pi/T + 2 pi k/T`` gives the same samples),
    so that its continuous-time response between the samples is not determined."""
    dt = max(float(t[1] - t[0]) for t in fit.times)
    return np.asarray(fit.omega, float) / (np.pi / dt) > OMEGA_NYQUIST_RATIO


def joint_covariance_traced(
    A,
    basis,
    block_sizes: tuple[int, ...],
    group,
    slot,
    n_groups: int,
    group_size: int,
    s2,
    linear_map,
    *,
    full: bool,
):
    """:func:`joint_covariance` as traced JAX, for the compiled call that also solves.

    Same algebra and the same arguments (plus ``slot`` (m,), each channel's
    position in its group, and ``group_size``, the largest group); returns
    (cov_nonlinear, cov_full or None, rank_deficient as a JAX bool).  At the
    sizes of a rig test the numpy version's cost is its per-call overhead,
    not its arithmetic.
    """
    import jax.numpy as jnp

    m, _, P = A.shape
    B, _, p = basis.shape
    block = np.repeat(np.arange(B), block_sizes)  # static: block_sizes is structure
    Rbs, BtAs = [], []
    start = 0
    for b, size in enumerate(block_sizes):  # loop over blocks (few), not samples
        Qb, Rb = jnp.linalg.qr(basis[b])
        Rbs.append(Rb)
        BtAs.append(
            jnp.einsum("pq,mqk->mpk", Rb.T, jnp.einsum("np,mnk->mpk", Qb, A[start : start + size]))
        )
        start += size
    Rb = jnp.stack(Rbs)
    BtA = jnp.concatenate(BtAs, axis=0)
    stacked = jnp.zeros((n_groups, group_size, p, p)).at[group, slot].set(Rb[block])
    _, Su, Vut = jnp.linalg.svd(stacked.reshape(n_groups, group_size * p, p), full_matrices=False)
    keep_u = Su > RANK_RTOL * Su[:, :1]
    inv2_u = jnp.where(keep_u, 1.0 / jnp.where(keep_u, Su, 1.0) ** 2, 0.0)
    Vu = jnp.swapaxes(Vut, -1, -2)
    Kinv = (Vu * inv2_u[:, None, :]) @ Vut
    rhs = jnp.zeros((n_groups, p, P)).at[group].add(BtA)
    W = Kinv @ rhs  # (U, p', 2j)

    Es = []
    start = 0
    for b, size in enumerate(block_sizes):
        sl = slice(start, start + size)
        Es.append(A[sl] - jnp.einsum("np,mpk->mnk", basis[b], W[group[sl]]))
        start += size
    J = jnp.concatenate(Es, axis=0).reshape(-1, P)
    cov_nn, deficient = _nonlinear_covariance(J, s2)
    deficient = deficient | jnp.any(~keep_u)
    if not full:
        return cov_nn, None, deficient

    return cov_nn, _full_covariance_traced(cov_nn, W, Kinv, group, s2, linear_map), deficient


def joint_covariance_factored_traced(
    dbasis,
    pair,
    basis,
    block_sizes: tuple[int, ...],
    group,
    slot,
    n_groups: int,
    group_size: int,
    s2,
    linear_map,
    *,
    full: bool,
):
    """:func:`joint_covariance_traced` from the per-block factors, without the (m, n, 2j) ``A``.

    ``A_c = dbasis[b(c)] @ pair[g(c)]`` (``dbasis`` (B, n, 2j), ``pair`` (U, 2j,
    2j), see :func:`expfit.projection.at_solution_factored`).  Same algebra:
    ``B_c^T A_c = (Phi_b^T dbasis_b) pair_g``, and the projected Jacobian
    ``E_c = A_c - Phi_b W_g = [Phi_b, dbasis_b] [-W_g; pair_g]``, so with the
    thin QR ``[Phi_b, dbasis_b] = Q_b R_b`` (one per block) the SVD of the
    stacked ``R_b [-W_g; pair_g]`` ((m (p' + 2j)) x 2j) has the singular values
    and right vectors of E's: O(n (p' + 2j)^2) per block instead of O(m n 2j^2).
    """
    import jax.numpy as jnp

    B, _, p = basis.shape
    P = dbasis.shape[-1]
    block = np.repeat(np.arange(B), block_sizes)  # static: block_sizes is structure
    Rbs, Gs, RMs = [], [], []
    for b in range(B):  # loop over blocks (few), not samples
        Qb, Rb = jnp.linalg.qr(basis[b])
        Rbs.append(Rb)
        Gs.append(Rb.T @ (Qb.T @ dbasis[b]))  # Phi_b^T dbasis_b (p', 2j)
        RMs.append(jnp.linalg.qr(jnp.concatenate([basis[b], dbasis[b]], axis=1))[1])
    Rb = jnp.stack(Rbs)
    BtA = jnp.stack(Gs)[block] @ pair[group]  # (m, p', 2j)
    stacked = jnp.zeros((n_groups, group_size, p, p)).at[group, slot].set(Rb[block])
    _, Su, Vut = jnp.linalg.svd(stacked.reshape(n_groups, group_size * p, p), full_matrices=False)
    keep_u = Su > RANK_RTOL * Su[:, :1]
    inv2_u = jnp.where(keep_u, 1.0 / jnp.where(keep_u, Su, 1.0) ** 2, 0.0)
    Vu = jnp.swapaxes(Vut, -1, -2)
    Kinv = (Vu * inv2_u[:, None, :]) @ Vut
    rhs = jnp.zeros((n_groups, p, P)).at[group].add(BtA)
    W = Kinv @ rhs  # (U, p', 2j)

    C = jnp.concatenate([-W[group], pair[group]], axis=1)  # (m, p' + 2j, 2j)
    J = (jnp.stack(RMs)[block] @ C).reshape(-1, P)  # R_b has min(n, p' + 2j) rows
    cov_nn, deficient = _nonlinear_covariance(J, s2)
    deficient = deficient | jnp.any(~keep_u)
    if not full:
        return cov_nn, None, deficient
    return cov_nn, _full_covariance_traced(cov_nn, W, Kinv, group, s2, linear_map), deficient


def _nonlinear_covariance(J, s2):
    """``s2 (J^T J)^+`` from the SVD of the column-scaled J, and whether J is rank-deficient
    (singular values below :data:`RANK_RTOL` of the largest get no variance)."""
    import jax.numpy as jnp

    colnorm = jnp.linalg.norm(J, axis=0)
    colnorm = jnp.where(colnorm > 0, colnorm, 1.0)
    _, S, Vt = jnp.linalg.svd(J / colnorm, full_matrices=False)
    keep = S > RANK_RTOL * S[:1]
    inv2 = jnp.where(keep, 1.0 / jnp.where(keep, S, 1.0) ** 2, 0.0)
    cov_nn = s2 * ((Vt.T * inv2[None, :]) @ Vt) / jnp.outer(colnorm, colnorm)
    return cov_nn, jnp.any(~keep)


def _full_covariance_traced(cov_nn, W, Kinv, group, s2, linear_map):
    """The (2j + m q)^2 joint covariance from the block elimination (module docstring)."""
    import jax.numpy as jnp

    U, p, P = W.shape
    m = group.shape[0]
    L = jnp.asarray(linear_map)  # (q, p')
    q = L.shape[0]
    W2 = W.reshape(U * p, P)
    cov_tn = -W2 @ cov_nn  # (U p', P)
    # W cov_nn W^T plus the block diagonal s^2 K_u^+, mapped by L per group
    lin_tn = jnp.einsum("qp,upk->uqk", L, cov_tn.reshape(U, p, P))  # (U, q, P)
    WL = jnp.einsum("qp,upk->uqk", L, W)  # (U, q, 2j)
    lin_tt = jnp.einsum("uqk,kl,vrl->uqvr", WL, cov_nn, WL)
    diag = s2 * jnp.einsum("qp,upr,sr->uqs", L, Kinv, L)
    lin_tt = lin_tt + jnp.einsum("uv,uqs->uqvs", jnp.eye(U), diag)
    rows_tn = lin_tn[group].reshape(m * q, P)
    rows_tt = lin_tt[group][:, :, group].reshape(m * q, m * q)
    cov = jnp.block([[cov_nn, rows_tn.T], [rows_tn, rows_tt]])
    return cov
