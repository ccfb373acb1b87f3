"""The shared-pole basis: responses of first-order systems to the input, and constraints.

Model (one block = one input history u(t), shared by its channels c):

    y_c(t) = sum_k Re(c_ck g_k(t)) + d_c u(t),

where g_k is the response of 1/(s - p_k), p_k = -sigma_k + i omega_k, to u, with
g_k(0) = 0.  For a unit step u = 1 it is g_k(t) = (e^{p_k t} - 1) / p_k, and the
model spans the step basis of eq. (1)-(2) of the paper (constant, e^{-s t} sin,
e^{-s t} cos): with ``d`` it is exactly eq. (1), without it eq. (1) with
x(0) = 0.  For a measured input u is taken linear between samples (first-order
hold), for which the response is exact:

    g[n+1] = e^{p h} g[n] + a0 u[n] + a1 u[n+1],     h = t[n+1] - t[n],
    a0 = h (phi1(p h) - phi2(p h)),   a1 = h phi2(p h),
    phi1(z) = (e^z - 1) / z,   phi2(z) = (e^z - 1 - z) / z^2,

(variation of constants over one step with u(t) = u[n] (1 - s/h) + u[n+1] s/h).
phi1 and phi2 are evaluated without cancellation: by their Taylor series for
|z| < 1/2 and from a cancellation-free complex expm1 otherwise.  The
recursion is evaluated by ``jax.lax.scan`` (sequential, differentiable), once
per block and evaluation, for every channel of the block.  A log-depth
``jax.lax.associative_scan`` runs no faster on the CPU at these sizes, and its
unrolled levels made XLA compile a measured-input fit several times longer.

Real basis columns per block: ``[Re g_1, Im g_1, ..., Re g_j, Im g_j, (u)]``;
the linear coefficients ``[a_1, b_1, ..., a_j, b_j, (d)]`` give
``c_k = a_k - i b_k`` (and the residue r_k = c_k / 2 of
H(s) = sum_k [r_k/(s - p_k) + conj(r_k)/(s - conj p_k)] + d).

Constraint: zero initial velocity, sum_k Re(c_k) = sum_k a_k = 0 (H - d has
relative degree two; for a step x'(0+) = 0).  It is imposed inside the
projection by an orthonormal basis N of the null space of the constraint
row: the coefficients become ``N theta`` with ``theta`` free.

All JAX functions are pure and differentiable in (sigma, omega).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

_SERIES_RADIUS = 0.5
_SERIES_TERMS = 18  # remainder < 0.5^18 / 19! ~ 3e-23 relative to 1/2
_STEP_RADIUS = 0.1  # step_columns: below, the closed form's derivative loses eps / |z|
_STEP_TERMS = 11  # remainder < 0.1^11 / 12! ~ 2e-20


def n_basis(n_pairs: int, static_term: bool = False) -> int:
    """Number of real basis columns: 2j (Re, Im per pair) plus one for the static term."""
    return 2 * n_pairs + int(static_term)


def _expm1_complex(z: Array) -> Array:
    """e^z - 1 for complex z, accurate also when e^z is close to 1."""
    x, y = jnp.real(z), jnp.imag(z)
    half = jnp.sin(0.5 * y)
    re = jnp.expm1(x) * jnp.cos(y) - 2.0 * half * half
    im = jnp.exp(x) * jnp.sin(y)
    return re + 1j * im


def phi_functions(z: Array) -> tuple[Array, Array]:
    """(phi1(z), phi2(z)) = ((e^z - 1)/z, (e^z - 1 - z)/z^2), elementwise, no cancellation."""
    small = jnp.abs(z) < _SERIES_RADIUS
    zs = jnp.where(small, z, 0.0)
    zl = jnp.where(small, 1.0, z)  # keeps the unused branch (and its gradient) finite
    # Horner: phi1 = sum z^k/(k+1)!, phi2 = sum z^k/(k+2)!
    p1 = jnp.zeros_like(zs)
    p2 = jnp.zeros_like(zs)
    for k in range(_SERIES_TERMS - 1, -1, -1):
        p1 = p1 * zs + 1.0 / math.factorial(k + 1)
        p2 = p2 * zs + 1.0 / math.factorial(k + 2)
    em1 = _expm1_complex(zl)
    l1 = em1 / zl
    l2 = (em1 - zl) / (zl * zl)
    return jnp.where(small, p1, l1), jnp.where(small, p2, l2)


def step_response(tau: Array, poles: Array) -> Array:
    """g_k(t) = (e^{p_k t} - 1)/p_k = t phi1(p_k t) for a unit step: (n, j) complex."""
    z = tau[:, None] * poles[None, :]
    return tau[:, None] * phi_functions(z)[0]


def step_columns(tau: Array, sigma: Array, omega: Array) -> Array:
    """``[Re g_1, Im g_1, ..., Re g_j, Im g_j]`` of :func:`step_response`, in real arithmetic.

    Same function, fewer transcendental evaluations (which dominate the cost
    of a small fit): with x = -sigma t, y = omega t, s = sin(y/2), c = cos(y/2),
    ``e^z - 1 = (expm1(x) - 2 s^2 e^x) + i 2 s c e^x`` (no cancellation, as in
    :func:`_expm1_complex`) and g = (e^z - 1) / p; for |z| < 0.1 the Taylor
    series of t phi1, where the closed form's derivative would lose eps / |z|
    to cancellation (accurate derivatives as p -> 0).  Four transcendentals
    per element, shared with the forward-mode derivative.
    """
    t = tau[:, None]
    x, y = -t * sigma, t * omega
    em1x, ex = jnp.expm1(x), jnp.exp(x)
    s, c = jnp.sin(0.5 * y), jnp.cos(0.5 * y)
    er, ei = em1x - 2.0 * s * s * ex, 2.0 * s * c * ex
    d = sigma * sigma + omega * omega
    gr = (-er * sigma + ei * omega) / d
    gi = (-ei * sigma - er * omega) / d
    small = x * x + y * y < _STEP_RADIUS**2
    xs, ys = jnp.where(small, x, 0.0), jnp.where(small, y, 0.0)
    pr, pi = jnp.zeros_like(xs), jnp.zeros_like(xs)
    for k in range(_STEP_TERMS - 1, -1, -1):  # phi1 = sum z^k / (k+1)!, complex Horner
        pr, pi = pr * xs - pi * ys + 1.0 / math.factorial(k + 1), pr * ys + pi * xs
    gr = jnp.where(small, t * pr, gr)
    gi = jnp.where(small, t * pi, gi)
    return jnp.stack([gr, gi], axis=-1).reshape(tau.shape[0], -1)


def foh_response(tau: Array, u: Array, poles: Array) -> Array:
    """Exact response of 1/(s - p_k) to the first-order hold of ``u``, g(0) = 0: (n, j).

    ``tau`` (n,) need not be uniform; a zero step (padding) keeps g constant.
    """
    h = jnp.diff(tau)[:, None]  # (n-1, 1)
    z = h * poles[None, :]
    phi1, phi2 = phi_functions(z)
    E = jnp.exp(z)
    b = h * (phi1 - phi2) * u[:-1, None] + h * phi2 * u[1:, None]  # (n-1, j)

    def step(g, eb):
        e, bb = eb
        g = e * g + bb
        return g, g

    _, g = jax.lax.scan(step, jnp.zeros(poles.shape[0], b.dtype), (E, b))
    return jnp.concatenate([jnp.zeros((1, poles.shape[0]), g.dtype), g], axis=0)


def design_matrix(
    tau: Array, u: Array, sigma: Array, omega: Array, *, ideal_step: bool, static_term: bool
) -> Array:
    """Real basis of one block, one row per sample: (n, 2j [+1]).

    Args:
        tau: (n,) times; sigma, omega: (j,) in the same time unit.
        u: (n,) input (ignored, taken as 1, when ``ideal_step``).
    """
    if ideal_step:
        cols = step_columns(tau, sigma, omega)
    else:
        g = foh_response(tau, u, -sigma + 1j * omega)
        cols = jnp.stack([jnp.real(g), jnp.imag(g)], axis=-1).reshape(tau.shape[0], -1)
    if static_term:
        uu = jnp.ones_like(tau) if ideal_step else u
        cols = jnp.concatenate([cols, uu[:, None]], axis=1)
    return cols


def constraint_matrix(n_pairs: int, static_term: bool, zero_velocity: bool) -> np.ndarray | None:
    """Rows ``C`` with ``C @ beta = 0`` on the coefficients ``[a_1, b_1, ..., (d)]``."""
    if not zero_velocity:
        return None
    row = np.zeros(n_basis(n_pairs, static_term))
    row[0 : 2 * n_pairs : 2] = 1.0  # sum_k Re(c_k) = sum_k a_k
    return row[None, :]


def null_space_basis(constraints: np.ndarray | None, size: int) -> np.ndarray:
    """Orthonormal basis of ``{beta : constraints @ beta = 0}``: (size, size - rank).

    The constraint rows do not depend on the poles, so this is a constant of
    the problem (computed once, by a complete SVD).
    """
    if constraints is None:
        return np.eye(size)
    _, s, vt = np.linalg.svd(np.atleast_2d(constraints), full_matrices=True)
    rank = int(np.count_nonzero(s > 1e-12 * s[0]))
    return np.ascontiguousarray(vt[rank:].T)
