"""The shared-pole basis of eq. (1)-(2) and the physical constraints on R.

Every channel is ``x_c(t) = R_c @ q(t)`` with

    q(t) = [1, e^{-s_1 t} sin w_1 t, e^{-s_1 t} cos w_1 t, ..., e^{-s_j t} sin w_j t,
            e^{-s_j t} cos w_j t]                                          (eq. 2)

Linear constraints on each coefficient row, ``C(s, w) @ R_c = 0``, are imposed
*inside* the projection by a basis ``N`` of the null space of ``C``: the
coefficients become ``R_c = N theta_c`` with ``theta_c`` free, and the
least-squares problem is solved for ``theta`` on the reduced basis ``q^T N``.

* zero initial displacement, x(0) = 0: ``R_c0 + sum_k R_c,2k = 0``;
* zero initial velocity, x'(0) = 0: ``sum_k (w_k R_c,2k-1 - s_k R_c,2k) = 0``.

A step force cannot move a mass instantly, so both hold for a
force-to-displacement response; without them H(s) = s X(s) of the fit has a
feedthrough and the chain of eq. (12)-(25) becomes improper.

All functions are pure ``jax.numpy`` and differentiable in ``(sigma, omega)``.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def n_basis(n_pairs: int) -> int:
    """Number of basis functions 2j + 1 (constant plus a sine and a cosine per pair)."""
    return 2 * n_pairs + 1


def design_matrix(t: Array, sigma: Array, omega: Array) -> Array:
    """Basis q(t) of eq. (2), one row per sample: shape (n, 2j + 1).

    Args:
        t: (n,) times.
        sigma: (j,) decay rates (same time unit as ``t``).
        omega: (j,) angular frequencies.
    """
    decay = jnp.exp(-jnp.outer(t, sigma))  # (n, j)
    phase = jnp.outer(t, omega)
    sines = decay * jnp.sin(phase)
    cosines = decay * jnp.cos(phase)
    pairs = jnp.stack([sines, cosines], axis=-1).reshape(t.shape[0], -1)  # sin, cos interleaved
    return jnp.concatenate([jnp.ones((t.shape[0], 1), t.dtype), pairs], axis=1)


def constraint_matrix(
    sigma: Array, omega: Array, zero_displacement: bool, zero_velocity: bool
) -> Array | None:
    """Rows ``c`` with ``c @ R_c = 0`` for the selected initial conditions, shape (r, 2j+1)."""
    j = sigma.shape[0]
    rows = []
    if zero_displacement:  # q(0) = [1, 0, 1, 0, 1, ...]
        rows.append(jnp.concatenate([jnp.ones(1), jnp.tile(jnp.array([0.0, 1.0]), j)]))
    if zero_velocity:  # q'(0) = [0, w1, -s1, w2, -s2, ...]
        pairs = jnp.stack([omega, -sigma], axis=-1).reshape(-1)
        rows.append(jnp.concatenate([jnp.zeros(1), pairs]))
    return jnp.stack(rows) if rows else None


def null_space_basis(constraints: Array | None, size: int) -> Array:
    """Orthonormal basis of ``{r : constraints @ r = 0}``: shape (size, size - rank).

    Built from explicit Householder reflections of the (at most two)
    Gram-Schmidt-orthonormalised constraint rows, so that it is smooth in the
    constraint coefficients almost everywhere and traceable by JAX (a
    complete-mode QR has no JVP rule).  The projection, hence the residual,
    depends only on the span of the basis, so the sign choices inside the
    reflections do not affect the objective or its derivatives.
    """
    if constraints is None:
        return jnp.eye(size)
    basis = jnp.eye(size)
    directions = []
    for row in constraints:  # modified Gram-Schmidt over <= 2 rows
        v = row
        for d in directions:
            v = v - jnp.dot(d, v) * d
        directions.append(v / jnp.linalg.norm(v))
    # Reflect each direction onto a coordinate axis, then drop those axes.
    for k, d in enumerate(directions):
        d = basis.T @ d  # coordinates in the current basis
        d = d.at[:k].set(0.0)
        e = jnp.zeros(size).at[k].set(1.0)
        sign = jnp.where(d[k] >= 0, 1.0, -1.0)
        w = d + sign * e
        w = w / jnp.linalg.norm(w)
        basis = basis - 2.0 * jnp.outer(basis @ w, w)
    return basis[:, len(directions) :]
