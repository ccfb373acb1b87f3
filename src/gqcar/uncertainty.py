"""Uncertainty of G from the fit: covariance of the modal model, linearised propagation.

The paper ("A generalized quarter car modelling approach with frame flexibility
and other nonlocal effects") turns the fitted modal model of the step tests
(eq. 1-5) into H (eq. 6-11), swaps the suspension (eq. 12-18), adds the wheels
(eq. 19-25) and reduces G_ii (section 8).  Every number it prints -- G_ii(j w),
the DC gain, the poles of G_red, the wheel hop -- is a function of the fitted
parameters; this module carries the fit's covariance through that chain.

**Parameters of the modal model** (:class:`ModelLayout`, the vector ``theta``)::

    theta = [sigma (j), omega (j), Re r (4, 4, j), Im r (4, 4, j), D (4, 4)]

with ``r[e, p, k]`` the residue of pole ``p_k = -sigma_k + i omega_k`` of the
response at body point ``p`` to a force at corner ``e`` and ``D`` the static
compliance, so that (eq. 6-7 in pole-residue form)::

    H_pe(s) = sum_k [ r_epk / (s - p_k) + conj(r_epk) / (s - conj p_k) ] + D_ep.

Residues in m/N, D in m/N, flattened in C order ``[e, p, k]`` / ``[e, p]``.

**The fit's free parameters** (:class:`FitStructure`, the vector ``phi``): the
shared ``sigma, omega`` and, per *group* of cells (e, p) that the fit ties to one
response (reciprocity eq. 11 ``(e, p) ~ (p, e)``; lateral symmetry
``(e, p) ~ (mirror e, mirror p)``, section 9, which also completes the FL+RL
half set), ``Re r`` (j values, or j - 1 under ``x'(0) = 0``, which fixes
``sum_k Re r_k = 0``), ``Im r`` (j) and ``D`` (one, with a static term).
``theta = T phi`` is linear (:meth:`FitStructure.expansion`); cells of one group
are copies, so ``Cov(theta) = T Cov(phi) T^T`` is singular by construction.

**Covariance** (:func:`fisher_covariance`): the Gauss-Newton covariance
``s^2 (J^T J)^+`` of the fit, ``J`` the Jacobian of the predicted recorded
displacements w.r.t. ``phi`` at the solution (by ``jax.jacfwd`` of the model's
response to the recorded force, first-order hold, the model of ``expfit``),
``s^2`` the residual variance; pseudo-inverse by the SVD of the column-scaled
``J``.  The same function at *planned* settings is the Fisher information of a
test not yet run (:mod:`gqcar.plan`).

**Propagation** (:func:`propagate`): first-order (delta method)
``var f = g^T Cov(theta) g`` with ``g = df/dtheta``:

* G(j w) (4x4) and G_ii: the exact differential of the pointwise chain
  (eq. 16, 18, 21-25), :func:`chain_tangents`, for all principal axes of the
  covariance at once (checked against ``jax.jacfwd`` of the traceable copy
  :func:`chain_jnp`); ``d|G| = Re(conj(G) dG) / |G|``, ``d arg G = Im(dG / G)``;
* the DC gain: the same chain at ``s = 0``;
* the wheel-hop pole of the *full-order* G: first-order eigenvalue perturbation
  ``d lambda = y^H dA x / (y^H x)`` (left/right eigenvectors of the state matrix
  of eq. 25, :func:`gqcar.chain.chain_matrices`, ``dA`` by ``jax.jacfwd``);
* the poles of G_red, its wheel hop and ``|G_red(j w)|``: the balanced
  reduction (scipy) is not traced, so its derivative is a central difference
  along each principal axis of ``Cov(theta)`` (``theta +- h sqrt(lambda_i) v_i``,
  ``h`` = :data:`FD_STEP_SD` standard deviations): exactly ``g^T Cov g`` to
  second order, one reduction per axis and sign.

Standard errors are linearised: they hold while the band is narrow compared with
the curvature of the map (checked by Monte Carlo in ``tests/test_uncertainty.py``
and ``benchmarks/bench_uncertainty.py``).  The wheel hop of G_red is the exception
where the reduction switches between poles: its differences are repeated at one
standard deviation along the dominant axes and
:attr:`UncertaintyFlag.REDUCED_HOP_NONLINEAR` is raised when they depart from the
tangents by more than a quarter of the hop's standard error beyond the reduction's
own round-off (:func:`reduction_resolution`, measured per model);
:attr:`UncertaintyFlag.REDUCED_HOP_AT_RESOLUTION` says when that round-off, not the
fit, makes most of the standard error (a nearly exact fit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from expfit import in_numerics
from gqcar.aliased import aliased_pair_indices, fold_aliased_pairs, fold_theta
from gqcar.corners import CORNERS, corner_index
from gqcar.errors import InputError
from gqcar.hop import full_order_wheel_hop_mode
from gqcar.lti.band_limited import DEFAULT_REDUCTION_BAND_HZ
from gqcar.lti.modes import HOP_BAND_HZ
from gqcar.lti.residualize import residualize_maxwell_artefacts
from gqcar.lti.threads import one_blas_thread
from gqcar.modal import ModalModel
from gqcar.params import CarParameters

__all__ = [
    "COVARIANCE_FORMAT",
    "FD_STEP_SD",
    "ModelFormComparison",
    "SupportFlag",
    "SupportLimit",
    "SupportWarning",
    "SupportedRange",
    "compare_orders",
    "covariance_from_fit",
    "fit_to_model_map",
    "relative_band_width",
    "report_lines",
    "support_warnings",
    "supported_range",
    "FitStructure",
    "ModelCovariance",
    "ModelLayout",
    "PoleUncertainty",
    "Uncertainty",
    "UncertaintyFlag",
    "default_frequency_grid",
    "fisher_covariance",
    "fit_structure",
    "modal_arrays",
    "model_covariance",
    "propagate",
]

FD_STEP_SD = 0.05
"""Central-difference step for the reduced model, in standard deviations along each axis.

Small enough that the third-order term of the central difference is negligible (the
map is smooth on the scale of one standard deviation, which :func:`_hop_linearity`
checks for the hop).  The reduction's round-off in the poles is far above machine
precision (Gramian factors good to ~sqrt(eps) in the directions of tiny Hankel
values, :mod:`gqcar.lti.reduction`); on a nearly exact fit one step moves the hop
by only a few round-offs, which :func:`reduction_resolution` measures and
:attr:`UncertaintyFlag.REDUCED_HOP_AT_RESOLUTION` reports."""

COVARIANCE_FORMAT = "gqcar.uncertainty.ModelLayout/1"
"""``layout`` of the ``covariance`` object of MODEL.json (:meth:`ModelCovariance.to_dict`)."""

NONLINEAR_AXES = 4
"""Axes (largest contributions to the G_red hop variance) re-differenced at one sd."""
NONLINEAR_RTOL = 0.25
"""One-sd secants off the tangents by more than this fraction of the G_red hop's standard
error (beyond round-off) flag it as not locally linear (:func:`_hop_linearity`)."""
RESOLUTION_PROBES = 6
"""Reductions at void perturbations that measure the round-off of the G_red hop."""
RESOLUTION_STEP_SD = 1e-6
"""Size of those perturbations in standard deviations (far below any information)."""

COV_RTOL = 1e-12
"""Eigenvalues of Cov(theta) below this fraction of the largest are dropped (the ties)."""

_MIRROR = (1, 0, 3, 2)  # FL <-> FR, RL <-> RR


# ------------------------------------------------------------------ layout
@dataclass(frozen=True)
class ModelLayout:
    """Positions in ``theta = [sigma, omega, Re r (4,4,j), Im r (4,4,j), D (4,4)]``."""

    n_pairs: int

    @property
    def size(self) -> int:
        return 2 * self.n_pairs + 32 * self.n_pairs + 16

    def sigma(self, k: int) -> int:
        return k

    def omega(self, k: int) -> int:
        return self.n_pairs + k

    def re(self, e: int, p: int, k: int) -> int:
        return 2 * self.n_pairs + (4 * e + p) * self.n_pairs + k

    def im(self, e: int, p: int, k: int) -> int:
        return 2 * self.n_pairs + 16 * self.n_pairs + (4 * e + p) * self.n_pairs + k

    def static(self, e: int, p: int) -> int:
        return 2 * self.n_pairs + 32 * self.n_pairs + 4 * e + p


def pack(sigma, omega, residues, static) -> np.ndarray:
    """``theta`` of :class:`ModelLayout` from the arrays (numpy)."""
    r = np.asarray(residues, complex)
    return np.concatenate(
        [
            np.asarray(sigma, float).ravel(),
            np.asarray(omega, float).ravel(),
            r.real.ravel(),
            r.imag.ravel(),
            np.asarray(static, float).ravel(),
        ]
    )


def unpack(theta, n_pairs: int):
    """``(sigma (j), omega (j), residues (4,4,j) complex, static (4,4))`` (jnp, traceable)."""
    j = n_pairs
    sigma = theta[:j]
    omega = theta[j : 2 * j]
    re = theta[2 * j : 2 * j + 16 * j].reshape(4, 4, j)
    im = theta[2 * j + 16 * j : 2 * j + 32 * j].reshape(4, 4, j)
    static = theta[2 * j + 32 * j :].reshape(4, 4)
    return sigma, omega, re + 1j * im, static


def modal_arrays(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(sigma, omega, residues (4,4,j) complex [e,p,k], static (4,4) [e,p])`` of a model.

    Reads :class:`gqcar.modal.ModalModel` in either form: pole-residue
    (``residues_m_per_N``, ``static_compliance_m_per_N``) or the step basis of
    eq. (2) (``coefficients_m_per_N``: ``[R0, sin_1, cos_1, ...]``), for which the
    step response ``R0 + sum_k e^{-s t}(a sin + b cos)`` gives ``r = (b - i a) p / 2``
    and ``D = x(0) = R0 + sum_k b_k``.
    """
    sigma = np.asarray(model.sigma, float)
    omega = np.asarray(model.omega, float)
    res = getattr(model, "residues_m_per_N", None)
    if res is not None:
        r = np.asarray(res, complex)
        d = getattr(model, "static_compliance_m_per_N", None)
        d = np.zeros((4, 4)) if d is None else np.asarray(d, float)
        return sigma, omega, r, d
    coef = np.asarray(model.coefficients_m_per_N, float)
    poles = -sigma + 1j * omega
    a, b = coef[:, :, 1::2], coef[:, :, 2::2]
    r = 0.5 * (b - 1j * a) * poles[None, None, :]
    d = coef[:, :, 0] + b.sum(axis=2)
    if getattr(model, "zero_initial_displacement", False):
        d = np.zeros((4, 4))
    return sigma, omega, r, d


# --------------------------------------------------------------- fit structure
@dataclass(frozen=True)
class FitStructure:
    """The fit's free parameters ``phi`` and their map to ``theta`` (module docstring).

    Attributes:
        n_pairs: j.
        groups: the cells ``(e, p)`` (corner indices: excited, point) of each
            tied group; together they cover all 16 cells.
        observed: per test given, ``(e, (group of point 0..3))``: which group each
            recorded channel observes.
        zero_initial_velocity: ``sum_k Re r_k = 0`` per group (x'(0) = 0).
        static_term: a free static compliance D per group (else D = 0: x(0) = 0).
    """

    n_pairs: int
    groups: tuple[tuple[tuple[int, int], ...], ...]
    observed: tuple[tuple[int, tuple[int, int, int, int]], ...]
    zero_initial_velocity: bool = True
    static_term: bool = False

    @property
    def n_re(self) -> int:
        return self.n_pairs - 1 if self.zero_initial_velocity else self.n_pairs

    @property
    def per_group(self) -> int:
        return self.n_re + self.n_pairs + int(self.static_term)

    @property
    def size(self) -> int:
        return 2 * self.n_pairs + self.per_group * len(self.groups)

    def expansion(self) -> np.ndarray:
        """``T`` (layout size, phi size) with ``theta = T phi`` (constant: the map is linear)."""
        j = self.n_pairs
        lay = ModelLayout(j)
        T = np.zeros((lay.size, self.size))
        for k in range(j):
            T[lay.sigma(k), k] = 1.0
            T[lay.omega(k), j + k] = 1.0
        # Re r = N a: identity, or under x'(0) = 0 the last one is minus the sum of the others
        N = np.eye(j)
        if self.zero_initial_velocity:
            N = np.vstack([np.eye(j - 1), -np.ones((1, j - 1))])
        for g, cells in enumerate(self.groups):
            base = 2 * j + g * self.per_group
            for e, p in cells:
                for k in range(j):
                    T[lay.re(e, p, k), base : base + self.n_re] = N[k]
                    T[lay.im(e, p, k), base + self.n_re + k] = 1.0
                if self.static_term:
                    T[lay.static(e, p), base + self.n_re + j] = 1.0
        return T

    def group_of(self, e: int, p: int) -> int:
        return next(g for g, cells in enumerate(self.groups) if (e, p) in cells)


def fit_structure(
    n_pairs: int,
    excited: Sequence[str],
    *,
    reciprocity: bool = True,
    lateral_symmetry: bool = False,
    zero_initial_velocity: bool = True,
    static_term: bool = False,
) -> FitStructure:
    """The tie groups of :func:`gqcar.identify.fit_step_tests` as a :class:`FitStructure`.

    Cells are tied by reciprocity (eq. 11) and lateral symmetry (section 9);
    every group must contain a recorded cell (a test in ``excited``), else the
    4x4 model is not determined (``ValueError``).
    """
    parent = list(range(16))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def tie(a: int, b: int) -> None:
        parent[find(a)] = find(b)

    for e in range(4):
        for p in range(4):
            if reciprocity:
                tie(4 * e + p, 4 * p + e)
            if lateral_symmetry:
                tie(4 * e + p, 4 * _MIRROR[e] + _MIRROR[p])
    roots: dict[int, list[tuple[int, int]]] = {}
    for c in range(16):
        roots.setdefault(find(c), []).append(divmod(c, 4))
    groups = tuple(tuple(v) for _, v in sorted(roots.items(), key=lambda kv: min(kv[1])))
    tested = [corner_index(e) for e in excited]
    for cells in groups:
        if not any(e in tested for e, _ in cells):
            names = ", ".join(f"{CORNERS[e]}->{CORNERS[p]}" for e, p in cells)
            raise ValueError(
                f"no test records the response(s) {names}; the model is not determined"
            )
    st = FitStructure(n_pairs, groups, (), zero_initial_velocity, static_term)
    observed = tuple((e, tuple(st.group_of(e, p) for p in range(4))) for e in tested)
    return FitStructure(n_pairs, groups, observed, zero_initial_velocity, static_term)


# ---------------------------------------------------------------- covariance
def _phi12(z):
    """``((e^z - 1)/z, (e^z - 1 - z)/z^2)`` without cancellation (series for |z| < 0.5)."""
    small = jnp.abs(z) < 0.5
    zs = jnp.where(small, z, 0.0)
    zl = jnp.where(small, 1.0, z)
    p1 = jnp.zeros_like(zs)
    p2 = jnp.zeros_like(zs)
    for k in range(17, -1, -1):
        p1 = p1 * zs + 1.0 / math.factorial(k + 1)
        p2 = p2 * zs + 1.0 / math.factorial(k + 2)
    x, y = jnp.real(zl), jnp.imag(zl)
    em1 = jnp.expm1(x) * jnp.cos(y) - 2.0 * jnp.sin(0.5 * y) ** 2 + 1j * jnp.exp(x) * jnp.sin(y)
    return jnp.where(small, p1, em1 / zl), jnp.where(small, p2, (em1 - zl) / (zl * zl))


def _foh_response(t, u, poles):
    """Response g_k of 1/(s - p_k) to the first-order hold of ``u``, g(0) = 0: (n, j).

    ``g[n+1] = e^{p h} g[n] + h (phi1 - phi2) u[n] + h phi2 u[n+1]`` (exact for u linear
    between samples; the model of :mod:`expfit`).
    """
    h = jnp.diff(t)[:, None]
    z = h * poles[None, :]
    p1, p2 = _phi12(z)
    E = jnp.exp(z)
    b = h * (p1 - p2) * u[:-1, None] + h * p2 * u[1:, None]

    def step(g, eb):
        g = eb[0] * g + eb[1]
        return g, g

    _, g = jax.lax.scan(step, jnp.zeros(poles.shape[0], complex), (E, b))
    return jnp.concatenate([jnp.zeros((1, poles.shape[0]), g.dtype), g], axis=0)


@jax.jit
def _responses(sigma, omega, t, u):
    """g (n, j) and its derivatives w.r.t. sigma_k and omega_k (g_k depends on p_k only)."""

    def g_of(s_, w_):
        return _foh_response(t, u, -s_ + 1j * w_)

    ones = jnp.ones_like(sigma)
    g, dg_ds = jax.jvp(lambda s_: g_of(s_, omega), (sigma,), (ones,))
    _, dg_dw = jax.jvp(lambda w_: g_of(sigma, w_), (omega,), (ones,))
    return g, dg_ds, dg_dw


def _predicted_and_jacobian(sigma, omega, r, D, tests):
    """Predicted displacements (m) of every recorded channel and their Jacobian w.r.t. theta.

    ``y_ep(t) = sum_k 2 Re(r_epk g_k(t)) + D_ep u_e(t)`` (rows: test, point, sample).
    """
    j = sigma.size
    lay = ModelLayout(j)
    preds, rows = [], []
    for e, t, u in tests:
        g, dgs, dgw = (
            np.asarray(a) for a in _responses(jnp.asarray(sigma), jnp.asarray(omega), t, u)
        )
        n = t.size
        for p in range(4):
            preds.append(2.0 * np.real(g @ r[e, p]) + D[e, p] * u)
            J = np.zeros((n, lay.size))
            J[:, :j] = 2.0 * np.real(dgs * r[e, p][None, :])
            J[:, j : 2 * j] = 2.0 * np.real(dgw * r[e, p][None, :])
            re0, im0 = lay.re(e, p, 0), lay.im(e, p, 0)
            J[:, re0 : re0 + j] = 2.0 * np.real(g)
            J[:, im0 : im0 + j] = -2.0 * np.imag(g)
            J[:, lay.static(e, p)] = u
            rows.append(J)
    return np.concatenate(preds), np.vstack(rows)


@dataclass(frozen=True, eq=False)
class ModelCovariance:
    """The modal model as ``theta`` (:class:`ModelLayout`) with its covariance.

    Attributes:
        theta: (n,) the parameters.
        covariance: (n, n) ``T Cov(phi) T^T``.
        axes: (n, r) a factor ``L`` with ``L L^T = covariance`` (``s T V S^-1`` of the SVD).
        n_pairs: j.
        noise_std_m: the displacement noise standard deviation used (m).
        n_observations, n_parameters: samples and free parameters of the fit.
        rank_deficient: the Jacobian was numerically rank-deficient (a parameter
            the data do not determine; its direction got no variance).
    """

    theta: np.ndarray
    covariance: np.ndarray
    axes: np.ndarray
    n_pairs: int
    noise_std_m: float
    n_observations: int
    n_parameters: int
    rank_deficient: bool = False

    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def to_dict(self) -> dict:
        """For MODEL.json: the factor ``axes`` (``covariance = axes axes^T``) in
        :class:`ModelLayout` order; the parameters themselves are the model's."""
        return {
            "layout": COVARIANCE_FORMAT,
            "n_pairs": self.n_pairs,
            "parameters": "sigma (j), omega (j), Re r [e,p,k] (16 j), Im r (16 j), D [e,p] (16)",
            "axes": self.axes.tolist(),
            "noise_std_m": _finite(self.noise_std_m),
            "n_observations": self.n_observations,
            "n_parameters": self.n_parameters,
            "rank_deficient": self.rank_deficient,
        }

    @classmethod
    def from_dict(cls, d: dict, model, source: str = "MODEL.json") -> ModelCovariance:
        """Inverse of :meth:`to_dict` for ``model``.

        Raises:
            InputError: (a ``ValueError``) one line naming ``source`` and the key.
        """
        sigma, omega, r, D = modal_arrays(model)
        j = sigma.size
        n = ModelLayout(j).size
        if d.get("layout") != COVARIANCE_FORMAT:
            raise InputError(
                f"{source}: covariance.layout is {d.get('layout')!r}, "
                f"expected {COVARIANCE_FORMAT!r}"
            )
        try:
            axes = np.asarray(d["axes"], float)
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{source}: covariance.axes must be a list of {n} number rows"
            ) from None
        if axes.ndim != 2 or axes.shape[0] != n or not np.all(np.isfinite(axes)):
            raise InputError(
                f"{source}: covariance.axes must be {n} rows of finite numbers for {j} pairs, "
                f"got shape {axes.shape}"
            )
        noise = d.get("noise_std_m")
        return cls(
            theta=pack(sigma, omega, r, D),
            covariance=axes @ axes.T,
            axes=axes,
            n_pairs=j,
            noise_std_m=float("nan") if noise is None else float(noise),
            n_observations=int(d.get("n_observations", 0)),
            n_parameters=int(d.get("n_parameters", 0)),
            rank_deficient=bool(d.get("rank_deficient", False)),
        )

    def sigma_omega_std(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.std()
        j = self.n_pairs
        return s[:j], s[j : 2 * j]


def _test_arrays(tests) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """(corner, t, force history (N), displacements (4, n) m) per step test."""
    out = []
    for t in tests:
        f = np.asarray(t.force_N, float)
        tt = np.asarray(t.time_s, float)
        if f.ndim == 0:  # a test that carries only its step size: an ideal step
            f = np.full(tt.shape, float(f))
        out.append((corner_index(t.excited), tt, f, np.asarray(t.displacement_m, float)))
    return out


@in_numerics
def fisher_covariance(
    model,
    structure: FitStructure,
    tests: Sequence[tuple[str, np.ndarray, np.ndarray]],
    noise_std_m: float,
    *,
    rank_rtol: float = 1e-10,
) -> ModelCovariance:
    """Gauss-Newton covariance ``s^2 (J^T J)^+`` of the fit of ``model`` (module docstring).

    Args:
        model: the modal model at which J is evaluated (the fit's solution, or the
            planned vehicle).
        structure: the fit's free parameters and ties (:func:`fit_structure`).
        tests: ``(excited corner, t (n,) s, force (n,) N)`` per recorded test.
        noise_std_m: displacement noise standard deviation, m.
        rank_rtol: relative singular value of the column-scaled J below which
            a direction is treated as undetermined (as :mod:`expfit`).
    """
    sigma, omega, r, D = modal_arrays(model)
    j = sigma.size
    if j != structure.n_pairs:
        raise ValueError(f"model has {j} pairs, the structure {structure.n_pairs}")
    theta = pack(sigma, omega, r, D)
    arrs = [(corner_index(e), np.asarray(t, float), np.asarray(u, float)) for e, t, u in tests]
    _, J_theta = _predicted_and_jacobian(sigma, omega, r, D, arrs)
    T = structure.expansion()
    J = J_theta @ T
    scale = np.linalg.norm(J, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    _, S, Vt = np.linalg.svd(J / scale, full_matrices=False)
    keep = S > rank_rtol * S[0]
    V = Vt.T / scale[:, None]
    axes = noise_std_m * T @ (V[:, keep] / S[keep])
    return ModelCovariance(
        theta=theta,
        covariance=axes @ axes.T,
        axes=axes,
        n_pairs=j,
        noise_std_m=float(noise_std_m),
        n_observations=int(J.shape[0]),
        n_parameters=int(structure.size),
        rank_deficient=bool(not np.all(keep)),
    )


@in_numerics
def residual_noise_std(model, structure: FitStructure, tests) -> float:
    """RMS residual per degree of freedom (m) of ``model`` on the recorded ``tests``."""
    sigma, omega, r, D = modal_arrays(model)
    arr = _test_arrays(tests)
    pred, _ = _predicted_and_jacobian(sigma, omega, r, D, [(e, t, u) for e, t, u, _ in arr])
    meas = np.concatenate([x.ravel() for *_, x in arr])
    dof = max(meas.size - structure.size, 1)
    return float(np.sqrt(np.sum((meas - pred) ** 2) / dof))


def _structure_of(identified) -> FitStructure:
    c = identified.constraints
    static = bool(c.get("static_term", not c.get("zero_initial_displacement", True)))
    return fit_structure(
        identified.model.n_pairs,
        identified.tests.excited,
        reciprocity=bool(c.get("reciprocity", True)),
        lateral_symmetry=bool(c.get("lateral_symmetry", False)),
        zero_initial_velocity=bool(c.get("zero_initial_velocity", False)),
        static_term=static,
    )


def fit_to_model_map(identified) -> np.ndarray:
    """``M`` (layout size, fit parameters) with ``theta = M psi`` for the fit's parameters ``psi``.

    ``psi`` is the order of ``FitResult.covariance_full`` (``expfit``'s
    ``parameter_labels``): ``sigma (j), omega (j)``, then per channel c
    ``Re r_c1, Im r_c1, ..., Re r_cj, Im r_cj`` and ``d_c`` with a static term.
    Cell (e, p) of the 4x4 model takes channel ``"e->p"`` when it was recorded,
    else a channel tied to it (reciprocity; lateral symmetry completes the FL+RL
    half set, section 9): tied channels are copies, so the choice is immaterial.
    The residues of the fit and of the model must agree (per newton); a cell
    whose source channel does not reproduce it raises ``ValueError``.
    """
    fit = identified.fit
    j = fit.n_pairs
    static = bool(fit.constraints.get("static_term", False))
    per = 2 * j + int(static)
    lay = ModelLayout(j)
    st = _structure_of(identified)
    labels = list(identified.channel_labels)
    chan = {tuple(CORNERS.index(x) for x in lab.split("->")): c for c, lab in enumerate(labels)}
    M = np.zeros((lay.size, 2 * j + per * len(labels)))
    for k in range(j):
        M[lay.sigma(k), k] = 1.0
        M[lay.omega(k), j + k] = 1.0
    _, _, r_model, d_model = modal_arrays(identified.model)
    r_fit = np.asarray(fit.residues, complex)
    for e in range(4):
        for p in range(4):
            # the cell's own channel first, then the recorded channels tied to it: with
            # rank-one residues a FL+RL half set ties by reciprocity only, and the 4x4
            # assembly (section 9) takes a mirrored cell from the channel it mirrors
            g = st.group_of(e, p)
            tied = [chan[cell] for cell in st.groups[g] if cell in chan and cell != (e, p)]
            candidates = ([chan[(e, p)]] if (e, p) in chan else []) + tied
            scale = np.max(np.abs(r_model[e, p])) or 1.0
            matching = [
                c for c in candidates if np.max(np.abs(r_fit[c] - r_model[e, p])) <= 1e-8 * scale
            ]
            c = matching[0] if matching else candidates[0]
            if not matching:
                raise ValueError(
                    f"channel {labels[c]} does not reproduce cell {CORNERS[e]}->{CORNERS[p]} "
                    "of the model (residues differ): the map from the fit to the model is not "
                    "the identity on this cell"
                )
            base = 2 * j + per * c
            for k in range(j):
                M[lay.re(e, p, k), base + 2 * k] = 1.0
                M[lay.im(e, p, k), base + 2 * k + 1] = 1.0
            if static:
                M[lay.static(e, p), base + 2 * j] = 1.0
    return M


def covariance_from_fit(identified) -> ModelCovariance:
    """``M Cov(psi) M^T`` from the fit's own joint covariance ``FitResult.covariance_full``."""
    fit = identified.fit
    cov = getattr(fit, "covariance_full", None)
    if cov is None:
        raise ValueError("the fit has no joint covariance (covariance_full)")
    sigma, omega, r, D = modal_arrays(identified.model)
    M = fit_to_model_map(identified)
    theta = pack(sigma, omega, r, D)
    cov_theta = M @ np.asarray(cov, float) @ M.T
    return ModelCovariance(
        theta=theta,
        covariance=cov_theta,
        axes=_axes(cov_theta),
        n_pairs=int(sigma.size),
        noise_std_m=float("nan"),
        n_observations=int(fit.n_observations),
        n_parameters=int(fit.n_parameters),
        rank_deficient=bool(fit.solver.get("rank_deficient", False)),
    )


def model_covariance(
    identified, noise_std_m: float | None = None, *, source: str = "auto"
) -> ModelCovariance:
    """The covariance of an :class:`gqcar.identify.Identified` fit's 4x4 modal model.

    ``source="auto"``: the fit's own ``covariance_full`` (mapped by
    :func:`fit_to_model_map`) when it has one and ``noise_std_m`` is None, else
    ``"fisher"``: :func:`fisher_covariance` at the fit's solution on the recorded
    tests (their time grids and force histories), the structure (ties,
    constraints) read from the fit's ``constraints``, the noise the residual RMS
    of the model on the recorded displacements (m) unless ``noise_std_m`` is given.
    """
    if source not in ("auto", "fit", "fisher"):
        raise ValueError(f"source must be 'auto', 'fit' or 'fisher', got {source!r}")
    has_full = getattr(identified.fit, "covariance_full", None) is not None
    if source == "fit" or (source == "auto" and has_full and noise_std_m is None):
        return covariance_from_fit(identified)
    model = identified.model
    st = _structure_of(identified)
    if noise_std_m is None:
        noise_std_m = residual_noise_std(model, st, identified.tests)
    tests = [(CORNERS[e], t, u) for e, t, u, _ in _test_arrays(identified.tests)]
    return fisher_covariance(model, st, tests, noise_std_m)


# ------------------------------------------------------------ chain in jnp
def _car_arrays(car: CarParameters) -> tuple[np.ndarray, ...]:
    """(k_old, c_old, k_new, c_new, m_u, k_t, c_t), (4,) each, SI."""
    return tuple(car.corner_arrays())


def receptance_jnp(theta, n_pairs: int, s):
    """H(s) [k, p, e] (eq. 6-7, pole-residue form) at complex points ``s`` (jnp)."""
    sigma, omega, r, D = unpack(theta, n_pairs)
    poles = -sigma + 1j * omega
    w = 1.0 / (s[:, None] - poles[None, :])  # (n, j)
    wc = 1.0 / (s[:, None] - jnp.conj(poles)[None, :])
    H = jnp.einsum("nk,epk->npe", w, r) + jnp.einsum("nk,epk->npe", wc, jnp.conj(r))
    return H + D.T[None]


def chain_jnp(theta, n_pairs: int, car_arrays, s):
    """G(s) (eq. 25) pointwise, (n, 4, 4) [k, body point, ground input], jnp (eq. 16-25):
    :func:`gqcar.chain.chain_from_receptance` on :func:`receptance_jnp`."""
    from gqcar.chain import chain_from_receptance
    from gqcar.params import CornerParameters

    p = CornerParameters(*(jnp.asarray(a) for a in car_arrays))
    return chain_from_receptance(receptance_jnp(theta, n_pairs, s), p, s).G


def body_matrices_jnp(theta, n_pairs: int, static: bool = False):
    """The body block of :func:`gqcar.chain.chain_matrices` from ``theta``, jnp.

    One complex state per input and pair, in real coordinates ``(u, v)``:
    ``u' = -sigma u - omega v + f``, ``v' = omega u - sigma v``,
    ``x = 2 (Re R^T u - Im R^T v) + D^T f`` (``R^T[p, e] = r[e, p, k]``).
    ``static=False``: the 5-tuple ``(A, B, Cx, Cx A, Cx B)`` (no static compliance);
    ``static=True``: ``(A, B, Cx, D^T)`` (a chain that takes the static compliance).
    """
    sigma, omega, r, D = unpack(theta, n_pairs)
    j = n_pairs
    eye = jnp.eye(4)
    blocks = []
    for k in range(j):
        blocks.append(
            jnp.block([[-sigma[k] * eye, -omega[k] * eye], [omega[k] * eye, -sigma[k] * eye]])
        )
    A = jax.scipy.linalg.block_diag(*blocks)
    B = jnp.tile(jnp.vstack([eye, jnp.zeros((4, 4))]), (j, 1))
    rt = jnp.transpose(r, (1, 0, 2))  # [point, excited, k]
    Cx = jnp.concatenate(
        [jnp.hstack([2.0 * jnp.real(rt[:, :, k]), -2.0 * jnp.imag(rt[:, :, k])]) for k in range(j)],
        axis=1,
    )
    if static:
        return A, B, Cx, D.T
    return A, B, Cx, Cx @ A, Cx @ B


def body_matrices_np(theta: np.ndarray, n_pairs: int, static: bool = False):
    """:func:`body_matrices_jnp` in numpy, for one call where compiling it would cost more.

    The same operations in the same order (the same values to the bit on the demo's
    perturbations): the finite differences of :func:`reduced_model` call it a few hundred
    times per propagation, and each distinct ``(n_pairs, static)`` would otherwise be a
    separate compilation.
    """
    sigma, omega, r, D = (np.asarray(a) for a in unpack(np.asarray(theta, float), n_pairs))
    j = n_pairs
    eye = np.eye(4)
    A = np.zeros((8 * j, 8 * j))
    for k in range(j):  # block diagonal: one 8x8 block per pair
        A[8 * k : 8 * k + 8, 8 * k : 8 * k + 8] = np.block(
            [[-sigma[k] * eye, -omega[k] * eye], [omega[k] * eye, -sigma[k] * eye]]
        )
    B = np.tile(np.vstack([eye, np.zeros((4, 4))]), (j, 1))
    rt = np.transpose(r, (1, 0, 2))  # [point, excited, k]
    Cx = np.concatenate(
        [np.hstack([2.0 * np.real(rt[:, :, k]), -2.0 * np.imag(rt[:, :, k])]) for k in range(j)],
        axis=1,
    )
    if static:
        return A, B, Cx, D.T
    return A, B, Cx, Cx @ A, Cx @ B


def chain_takes_static_compliance() -> bool:
    """Whether :func:`gqcar.chain.chain_matrices` accepts a body with a static compliance."""
    from gqcar import chain

    return tuple(getattr(chain.BodyMatrices, "_fields", ())) == ("A", "B", "Cx", "D")


def _g_matrices(theta, n_pairs, car_arrays, static=False):
    from gqcar.chain import chain_matrices

    return chain_matrices(body_matrices_jnp(theta, n_pairs, static), *car_arrays)


def _eig_form(theta, n_pairs, car_arrays, y, x, static=False):
    """``y^H A(theta) x``, y and x held fixed: its derivative is ``y^H dA x``."""
    return jnp.vdot(y, _g_matrices(theta, n_pairs, car_arrays, static)[0] @ x)


_eig_jac_jit = jax.jit(jax.jacfwd(_eig_form), static_argnums=(1, 5))


def default_frequency_grid(n: int = 240) -> np.ndarray:
    """0.1-100 Hz, logarithmic: the band of Figure 11."""
    return np.geomspace(0.1, 100.0, n)


# ---------------------------------------------------------------- results
class UncertaintyFlag(Enum):
    """What the propagation could not do; each member carries its message."""

    STATIC_COMPLIANCE = (
        "the model has a static compliance (x(0) != 0): the state-space chain is improper, "
        "so the poles of the full-order G and of G_red have no propagated standard error"
    )
    RANK_DEFICIENT = (
        "the fit's Jacobian is rank-deficient: some parameter combination is not determined "
        "by the data and got no variance, so the standard errors are lower bounds"
    )
    RESIDUAL_POLES_HELD = (
        "the poles of the fit's residual pairs (the trace of the modes above the band) are "
        "held where the fit put them; their coefficients carry their uncertainty"
    )
    STATIC_TERM_HELD = (
        "the fit's static compliance is of round-off size: G_red's standard errors are "
        "taken with it held at zero (the full-order ones keep it free)"
    )
    REDUCTION_FAILED = (
        "the reduction of G_ii failed (e.g. an unstable G): G_red, its poles and its wheel "
        "hop have no propagated standard error"
    )
    REDUCED_HOP_NONLINEAR = (
        "the wheel hop of G_red moves non-linearly within one standard error of the fit (the "
        "reduction switches between poles): its standard error understates the spread; use "
        "the full-order hop or a band-limited reduction"
    )
    REDUCED_HOP_AT_RESOLUTION = (
        "the standard error of the wheel hop of G_red is at the round-off resolution of the "
        "balanced reduction (the fit is nearly exact): it is an upper bound; the full-order "
        "hop's standard error is exact"
    )
    REDUCED_HOP_UNMATCHED = (
        "a perturbed G_red lost its wheel-hop pair (no pole within 20 % of it): the reduced "
        "model's hop is not a smooth function of the fit here, its standard error is omitted"
    )

    @property
    def message(self) -> str:
        return self.value


@dataclass(frozen=True)
class PoleUncertainty:
    """A complex pole pair with the standard errors of its natural frequency and damping."""

    frequency_hz: float
    frequency_hz_std: float
    damping_ratio: float
    damping_ratio_std: float

    def to_dict(self) -> dict:
        return {
            "frequency_hz": self.frequency_hz,
            "frequency_hz_std": self.frequency_hz_std,
            "damping_ratio": self.damping_ratio,
            "damping_ratio_std": self.damping_ratio_std,
        }


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Linearised standard errors of what ``gqcar build`` reports (SI; G in m/m).

    Attributes:
        wheel: the corner i of G_ii.
        freq_hz: (n,) grid.
        G_abs, G_abs_std: (n,) |G_ii(j 2 pi f)| of the full-order model and its std.
        G_phase_rad, G_phase_std_rad: (n,) its phase (wrapped) and std.
        G_matrix_abs_std: (n, 4, 4) std of |G_pe| for the whole 4x4 G [body point, input].
        dc_gain, dc_gain_std: G_ii(0).
        wheel_hop_full: the hop pole pair of the full-order G (None when unavailable).
        reduced_order: order of G_red (0 when not computed).
        reduced_poles: the complex pole pairs of G_red, by frequency.
        wheel_hop: the hop pair of G_red (what RESULT.json's ``wheel_hop_hz`` is).
        G_red_abs, G_red_abs_std: (n,) |G_red| and its std (empty when not computed).
        dc_gain_reduced_std: std of G_red(0).
        flags: :class:`UncertaintyFlag` raised.
    """

    wheel: str
    freq_hz: np.ndarray
    G_abs: np.ndarray
    G_abs_std: np.ndarray
    G_phase_rad: np.ndarray
    G_phase_std_rad: np.ndarray
    G_matrix_abs_std: np.ndarray
    dc_gain: float
    dc_gain_std: float
    wheel_hop_full: PoleUncertainty | None
    reduced_order: int = 0
    reduced_poles: tuple[PoleUncertainty, ...] = ()
    wheel_hop: PoleUncertainty | None = None
    G_red_abs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    G_red_abs_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dc_gain_reduced_std: float = float("nan")
    flags: frozenset[UncertaintyFlag] = frozenset()

    @property
    def wheel_hop_hz_std(self) -> float:
        """Std of the wheel hop of G_red (else of the full-order G; NaN if neither)."""
        hop = self.wheel_hop or self.wheel_hop_full
        return hop.frequency_hz_std if hop is not None else float("nan")

    def band(self, z: float = 1.959963984540054) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper |G_ii| of the ``z``-sigma band (default 95 %), clipped at 0."""
        return np.clip(self.G_abs - z * self.G_abs_std, 0.0, None), self.G_abs + z * self.G_abs_std

    def at(self, f_hz: float) -> tuple[float, float]:
        """(|G_ii|, std) interpolated (log-log) at ``f_hz``."""
        lf = np.log(self.freq_hz)
        x = math.log(f_hz)
        return (
            float(np.exp(np.interp(x, lf, np.log(self.G_abs)))),
            float(np.exp(np.interp(x, lf, np.log(np.maximum(self.G_abs_std, 1e-300))))),
        )

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(f.message for f in sorted(self.flags, key=lambda f: f.name))

    def summary_lines(self) -> list[str]:
        """Report lines: ``wheel hop 12.21 +/- 0.31 Hz`` style (two significant digits of
        the standard error, the value to the same decimal)."""
        out = [f"  DC gain {_pm(self.dc_gain, self.dc_gain_std)} m/m (full order)"]
        for what, h in (("G_red", self.wheel_hop), ("full G", self.wheel_hop_full)):
            if h is not None:
                out.append(
                    f"  wheel hop ({what}) {_pm(h.frequency_hz, h.frequency_hz_std)} Hz, "
                    f"zeta {_pm(h.damping_ratio, h.damping_ratio_std, 3)}"
                )
        for p in self.reduced_poles:
            if p is not self.wheel_hop:
                out.append(
                    f"  pole of G_red {_pm(p.frequency_hz, p.frequency_hz_std, 3)} Hz, "
                    f"zeta {_pm(p.damping_ratio, p.damping_ratio_std, 3)}"
                )
        return out + [f"  NOTE: {w}" for w in self.warnings]

    def to_dict(self) -> dict:
        """The ``uncertainty`` object of RESULT.json (``docs/formats.md``)."""

        def pole(p):
            return None if p is None else p.to_dict()

        return {
            "freq_hz": self.freq_hz.tolist(),
            "G_abs": self.G_abs.tolist(),
            "G_abs_std": self.G_abs_std.tolist(),
            "dc_gain_std": float(self.dc_gain_std),
            "wheel_hop_hz_std": _finite(self.wheel_hop_hz_std),
            "G_phase_rad": self.G_phase_rad.tolist(),
            "G_phase_std_rad": self.G_phase_std_rad.tolist(),
            "G_red_abs": self.G_red_abs.tolist(),
            "G_red_abs_std": self.G_red_abs_std.tolist(),
            "dc_gain_reduced_std": _finite(self.dc_gain_reduced_std),
            "wheel_hop": pole(self.wheel_hop),
            "wheel_hop_full_order": pole(self.wheel_hop_full),
            "reduced_poles": [p.to_dict() for p in self.reduced_poles],
            "flags": sorted(f.name for f in self.flags),
            "method": "linearised (delta method) from the fit's Gauss-Newton covariance",
        }


def _pm(x: float, sd: float, min_decimals: int = 2) -> str:
    """``x +/- sd`` with two significant digits of ``sd`` and ``x`` to the same decimal."""
    if not (math.isfinite(sd) and sd > 0):
        return f"{x:.{min_decimals}f} +/- {sd:.2g}"
    decimals = max(min_decimals, 1 - int(math.floor(math.log10(sd))))
    if decimals > 8:  # far below any displayed digit of x: give the std on its own
        return f"{x:.{min_decimals + 3}g} +/- {sd:.2g}"
    return f"{x:.{decimals}f} +/- {sd:.{decimals}f}"


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _pole_std(lam: complex, dlam: np.ndarray) -> PoleUncertainty:
    """Natural frequency |lambda|/2pi and damping -Re/|lambda| with std from ``dlam`` (axes)."""
    r = abs(lam)
    df = np.real(np.conj(lam) * dlam) / r / (2 * math.pi)
    # zeta = -Re(lambda)/|lambda|: d zeta = -(Re dl |l| - Re l d|l|)/|l|^2
    dr = np.real(np.conj(lam) * dlam) / r
    dz = -(np.real(dlam) * r - lam.real * dr) / r**2
    return PoleUncertainty(
        r / (2 * math.pi),
        float(np.sqrt(np.sum(df**2))),
        -lam.real / r,
        float(np.sqrt(np.sum(dz**2))),
    )


def _axes(cov: np.ndarray) -> np.ndarray:
    """``L`` (n, r) with ``L L^T = cov``: principal axes of the correlation matrix, scaled.

    The parameters differ in scale by many orders (1/s against m/N), so the
    eigen-decomposition is of ``S^-1 cov S^-1`` (``S`` the standard deviations),
    where the ties give exact zero eigenvalues and :data:`COV_RTOL` is meaningful.
    """
    cov = 0.5 * (cov + cov.T)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    live = sd > 0
    if not np.any(live):
        return np.zeros((cov.shape[0], 0))
    c = cov[np.ix_(live, live)] / np.outer(sd[live], sd[live])
    lam, V = scipy.linalg.eigh(c)
    keep = lam > COV_RTOL * max(lam.max(), 1e-300)
    L = np.zeros((cov.shape[0], int(keep.sum())))
    L[live] = (V[:, keep] * np.sqrt(lam[keep])[None, :]) * sd[live][:, None]
    return L


def _receptance_tangents(theta: np.ndarray, n_pairs: int, L: np.ndarray, s: np.ndarray):
    """H(s) [n, p, e] and its derivative along each column of ``L``: (n, 4, 4, r) (exact).

    ``d/dp (r / (s - p)) = r / (s - p)^2`` with ``dp = -d sigma + i d omega``; linear in r, D.
    """
    sigma, omega, r, D = (np.asarray(a) for a in unpack(np.asarray(theta), n_pairs))
    j = n_pairs
    lay = ModelLayout(j)
    p = -sigma + 1j * omega
    w = 1.0 / (s[:, None] - p[None, :])  # (n, j)
    wc = 1.0 / (s[:, None] - np.conj(p)[None, :])
    H = np.einsum("nk,epk->npe", w, r) + np.einsum("nk,epk->npe", wc, np.conj(r)) + D.T[None]
    dsig, dom = L[:j], L[j : 2 * j]
    dp = -dsig + 1j * dom  # (j, r)
    dr = (
        L[lay.re(0, 0, 0) : lay.re(0, 0, 0) + 16 * j]
        + 1j * L[lay.im(0, 0, 0) : lay.im(0, 0, 0) + 16 * j]
    ).reshape(4, 4, j, -1)
    dD = L[lay.static(0, 0) :].reshape(4, 4, -1)
    dH = (
        np.einsum("nk,epka->npea", w, dr)
        + np.einsum("nk,epka->npea", wc, np.conj(dr))
        + np.einsum("nk,epk,ka->npea", w**2, r, dp)
        + np.einsum("nk,epk,ka->npea", wc**2, np.conj(r), np.conj(dp))
        + np.transpose(dD, (1, 0, 2))[None]
    )
    return H, dH


def chain_tangents(theta: np.ndarray, n_pairs: int, car: CarParameters, s, L: np.ndarray):
    """G(s) (eq. 25) and its derivative along each column of ``L``, (n, 4, 4) and (n, 4, 4, r).

    The chain of eq. (16), (18), (21)-(25) and its exact differential: with
    ``M = I + H Delta`` (``Delta = Dn - Do``), ``N = A Hn - I``,
    ``dG = (I - Hn N^-1 A) M^-1 dH (I - Delta Hf) Dn N^-1 B`` -- one pair of 4x4
    solves per frequency for all directions at once.
    """
    ko, co, kn, cn, mu, kt, ct = _car_arrays(car)
    s = np.atleast_1d(np.asarray(s, complex))
    H, dH = _receptance_tangents(theta, n_pairs, L, s)
    do = ko[None, :] + co[None, :] * s[:, None]
    dn = kn[None, :] + cn[None, :] * s[:, None]
    dt = kt[None, :] + ct[None, :] * s[:, None]
    eye = np.eye(4)
    delta = dn - do
    M = eye + H * delta[:, None, :]
    Hf = np.linalg.solve(M, H)  # eq. 16
    Hn = Hf * dn[:, None, :]  # eq. 18
    cw = mu[None, :] * s[:, None] ** 2 + dn + dt  # eq. 21
    a = dn / cw  # eq. 23
    b = -dt / cw
    N = a[:, :, None] * Hn - eye
    NiB = np.linalg.solve(N, np.broadcast_to(eye, Hn.shape) * b[:, None, :])
    G = Hn @ NiB  # eq. 25
    # left factor P = (I - Hn N^-1 A) M^-1; right factor Q = (I - Delta Hf) Dn N^-1 B
    NiA = np.linalg.solve(N, np.broadcast_to(eye, Hn.shape) * a[:, :, None])
    P = np.swapaxes(np.linalg.solve(np.swapaxes(M, 1, 2), np.swapaxes(eye - Hn @ NiA, 1, 2)), 1, 2)
    Q = (eye - delta[:, :, None] * Hf) @ (dn[:, :, None] * NiB)
    dG = np.einsum("nij,njka,nkl->nila", P, dH, Q)
    return G, dG


# --------------------------------------------------------------- propagate
def conditioned_axes(L: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Axes of the covariance ``L L^T`` conditioned on the parameters ``rows`` held fixed.

    With ``theta = theta0 + L z`` (z standard normal), holding ``L_h z = 0`` (``L_h`` the
    held rows) leaves z in the null space of ``L_h``, spanned by the orthonormal columns
    ``W`` of its SVD: the conditional covariance is ``(L W)(L W)^T`` (the Schur complement
    of the held block, not the marginal: dropping the rows would cut the correlations
    that make the held parameters and their coefficients well determined together).
    Exact in ``L``'s own scaling: no eigenvalue of a badly scaled matrix is cut.
    """
    Lh = L[rows]
    sc = np.linalg.norm(Lh, axis=1)
    Lh = Lh[sc > 0] / sc[sc > 0][:, None]  # row scaling leaves the null space as it is
    if Lh.shape[0] == 0:
        return L
    _, sh, Vt = np.linalg.svd(Lh, full_matrices=True)
    k = int(np.sum(sh > 1e-12 * sh[0]))
    return L @ Vt[k:].T


def residual_pair_indices(model) -> np.ndarray:
    """Indices (pairs ordered as ``model.sigma``) of the fit's residual pairs, from
    ``model.info["residual_pairs"]`` (MODEL.json ``info``; empty when not recorded)."""
    info = getattr(model, "info", None) or {}
    idx = np.asarray(info.get("residual_pairs", ()), int).ravel()
    n = int(np.asarray(model.sigma).size)
    return idx[(idx >= 0) & (idx < n)]


@in_numerics
def propagate(
    model,
    covariance: ModelCovariance | np.ndarray,
    car: CarParameters,
    wheel: str = "FL",
    freq_hz: np.ndarray | None = None,
    *,
    order: int | None = 6,
    method: str = "matchdc",
    proper: str = "keep",
    band_hz: tuple[float, float] | None | str = "build",
) -> Uncertainty:
    """Linearised standard errors of G, G_ii, the DC gain, the poles and the wheel hop.

    Args:
        model: the fitted :class:`gqcar.modal.ModalModel`.
        covariance: :class:`ModelCovariance` or a (n, n) matrix in :class:`ModelLayout`.
        car: the car of :func:`gqcar.build.build`.
        wheel: corner i of G_ii.
        freq_hz: grid (default :func:`default_frequency_grid`).
        order, method, proper, band_hz: the reduction of :func:`gqcar.build.build`
            (``band_hz="build"``: its default, :data:`gqcar.build.DEFAULT_REDUCTION_BAND_HZ`)
            (``order=None``: no reduced-model uncertainty, the fast path of
            :mod:`gqcar.plan`).

    Returns:
        :class:`Uncertainty`.
    """

    if isinstance(band_hz, str):
        if band_hz != "build":
            raise ValueError(f"band_hz must be (low, high), None or 'build', got {band_hz!r}")
        band_hz = DEFAULT_REDUCTION_BAND_HZ
    from gqcar.lti.modes import modes_of, wheel_hop_mode
    from gqcar.quarter_car import QuarterCar

    i = corner_index(wheel)
    sigma, omega, r, D = modal_arrays(model)
    j = sigma.size
    theta0 = pack(sigma, omega, r, D)
    cov = covariance.covariance if isinstance(covariance, ModelCovariance) else covariance
    cov = np.asarray(cov, float)
    if cov.shape != (theta0.size, theta0.size):
        raise ValueError(f"covariance must be ({theta0.size}, {theta0.size}), got {cov.shape}")
    flags: set[UncertaintyFlag] = set()
    if isinstance(covariance, ModelCovariance) and covariance.rank_deficient:
        flags.add(UncertaintyFlag.RANK_DEFICIENT)
    L = covariance.axes if isinstance(covariance, ModelCovariance) else _axes(cov)
    aliased = aliased_pair_indices(model)
    if aliased.size:
        # the chain sees aliased pairs as their static share (gqcar.aliased); their poles
        # are residual pairs, held below before the fold maps the axes
        held = residual_pair_indices(model)
        L = conditioned_axes(L, np.concatenate([held, j + held]))
        L[held] = 0.0
        L[j + held] = 0.0
        theta0, J = fold_theta(theta0, j, aliased)
        L = J @ L
        model = fold_aliased_pairs(model)
        sigma, omega, r, D = modal_arrays(model)
        j = sigma.size
        cov = L @ L.T
    held = residual_pair_indices(model)
    if held.size:
        # A residual pair (omega at 0 or pi/T, or a decay the sampling does not resolve) is
        # the fit's trace of the modes above the band, the discrete-time counterpart of the
        # static term (expfit.residual_pairs): its pole is no mode, and its sigma and omega
        # are ill-determined (at omega ~ 0 the response is even in omega: the linearisation
        # is degenerate, one standard error of omega spans the band).  Its coefficients keep
        # their variance; its pole is held where the fit put it, as the fit treats it.
        L = conditioned_axes(L, np.concatenate([held, j + held]))
        L[held] = 0.0  # exactly (the projection leaves round-off)
        L[j + held] = 0.0
        flags.add(UncertaintyFlag.RESIDUAL_POLES_HELD)
    f = default_frequency_grid() if freq_hz is None else np.asarray(freq_hz, float).ravel()
    ca = _car_arrays(car)
    th = jnp.asarray(theta0)

    # G(0) and G(j w), 4x4, and their derivatives along the principal axes
    G, dG = chain_tangents(theta0, j, car, np.concatenate([[0.0], 2j * np.pi * f]), L)
    Gm, dGm = G[1:], dG[1:]
    dabs = np.real(np.conj(Gm)[..., None] * dGm) / np.abs(Gm)[..., None]
    mat_std = np.sqrt(np.sum(dabs**2, axis=-1))
    gii, dgii = Gm[:, i, i], dGm[:, i, i]
    phase_std = np.sqrt(np.sum(np.imag(dgii / gii[:, None]) ** 2, axis=-1))
    dc = float(G[0, i, i].real)
    dc_std = float(np.sqrt(np.sum(np.real(dG[0, i, i]) ** 2)))

    eq27 = QuarterCar.from_car(car, wheel).wheel_hop_eq27_hz()
    hop_full = None
    reduced_poles: tuple[PoleUncertainty, ...] = ()
    hop_red = None
    red_abs = red_std = np.zeros(0)
    dc_red_std = float("nan")
    static = bool(np.any(D != 0.0))
    if static and not chain_takes_static_compliance():
        flags.add(UncertaintyFlag.STATIC_COMPLIANCE)
    else:
        from gqcar.chain import BodyMatrices, _chain_jit

        # the chain's own compiled program (the build's G used it already), on the body
        # of body_matrices_np: the same A to the bit as the chain of body_matrices_jnp
        # under one jit of its own, without compiling that
        body = body_matrices_np(theta0, j, static)
        A = np.asarray(_chain_jit(BodyMatrices(*body) if static else body, *ca)[0])
        lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
        modes = [m for m in modes_of(lam) if HOP_BAND_HZ[0] <= m.frequency_hz <= HOP_BAND_HZ[1]]
        # the hop of this wheel by mode shape (gqcar.hop), as the build's check: G has
        # the hops of all four wheels, a few per cent apart
        # (a bare pole-residue model, e.g. gqcar.plan's, has no body block: eq. (27) then)
        near = (
            full_order_wheel_hop_mode(model, car, wheel).frequency_hz
            if isinstance(model, ModalModel)
            else eq27
        )
        hop = wheel_hop_mode(modes, near)
        k = int(np.argmin(np.abs(lam - hop.pole)))
        x, y = vr[:, k], vl[:, k]
        yx = np.vdot(y, x)

        dlam = np.asarray(_eig_jac_jit(th, j, ca, jnp.asarray(y), jnp.asarray(x / yx), static))
        dlam = dlam @ L
        hop_full = _pole_std(complex(lam[k]), dlam)
        if order is not None:
            args = (j, car, i, f, int(order), method, proper, band_hz, eq27)
            try:
                try:
                    red = _reduced_fd(theta0, L, *args)
                except (ValueError, np.linalg.LinAlgError):
                    if not (np.any(D != 0.0) and negligible_static(theta0, j)):
                        raise
                    # a round-off compliance (its Maxwell poles flip sign within its
                    # standard error): G_red's differences with it held at zero
                    # (conditioned on it); the full-order errors keep it free
                    theta_r = theta0.copy()
                    theta_r[-16:] = 0.0
                    L_r = conditioned_axes(L, np.arange(theta0.size - 16, theta0.size))
                    L_r[-16:] = 0.0  # exactly: a round-off compliance brings its poles back
                    red = _reduced_fd(theta_r, L_r, *args)
                    flags.add(UncertaintyFlag.STATIC_TERM_HELD)
            except (ValueError, np.linalg.LinAlgError):
                flags.add(UncertaintyFlag.REDUCTION_FAILED)
            else:
                reduced_poles, hop_red, red_abs, red_std, dc_red_std, lost, nonlin, fine = red
                if lost:
                    flags.add(UncertaintyFlag.REDUCED_HOP_UNMATCHED)
                if nonlin:
                    flags.add(UncertaintyFlag.REDUCED_HOP_NONLINEAR)
                if fine:
                    flags.add(UncertaintyFlag.REDUCED_HOP_AT_RESOLUTION)
    return Uncertainty(
        wheel=wheel,
        freq_hz=f,
        G_abs=np.abs(gii),
        G_abs_std=np.sqrt(np.sum(dabs[:, i, i] ** 2, axis=-1)),
        G_phase_rad=np.angle(gii),
        G_phase_std_rad=phase_std,
        G_matrix_abs_std=mat_std,
        dc_gain=dc,
        dc_gain_std=dc_std,
        wheel_hop_full=hop_full,
        reduced_order=0 if order is None else int(order),
        reduced_poles=reduced_poles,
        wheel_hop=hop_red,
        G_red_abs=red_abs,
        G_red_abs_std=red_std,
        dc_gain_reduced_std=dc_red_std,
        flags=frozenset(flags),
    )


STATIC_NEGLIGIBLE = 1e-9
"""A static compliance below this fraction of the modes' own static receptance (max |r / p|)
is round-off of a fitted term at zero (:func:`negligible_static`)."""


def negligible_static(theta: np.ndarray, n_pairs: int) -> bool:
    """The static compliance in ``theta`` is round-off (below :data:`STATIC_NEGLIGIBLE`).

    A residual compliance fitted at ~1e-16 m/N (a fit whose residual pairs carry the
    modes above the band) realises as Maxwell poles at ~1e14 rad/s whose sign flips
    within its standard error: the perturbed chains of the reduced model's differences
    are then numerically unstable although G hardly changes."""
    sigma, omega, r, D = unpack(np.asarray(theta, float), n_pairs)
    p = -np.asarray(sigma) + 1j * np.asarray(omega)
    scale = float(np.max(np.abs(np.asarray(r) / p[None, None, :]))) if p.size else 0.0
    return bool(np.max(np.abs(np.asarray(D))) <= STATIC_NEGLIGIBLE * scale)


@in_numerics
def reduced_model(theta, n_pairs, car, i, order, method, proper, band_hz=None):
    """G_red of G_ii for parameters ``theta`` (numpy StateSpace), as :func:`gqcar.build.build`:
    :func:`gqcar.chain.ground_to_body` of the body block, element (i, i), ``balred``."""
    from gqcar.chain import ground_to_body
    from gqcar.lti.reduction import balred

    theta = np.asarray(theta, float)
    static = bool(np.any(theta[-16:] != 0.0))
    body = body_matrices_np(theta, n_pairs, static)
    fastest = float(np.max(np.hypot(theta[:n_pairs], theta[n_pairs : 2 * n_pairs])))
    G, _ = residualize_maxwell_artefacts(ground_to_body(body, car), fastest)
    return balred(G.subsystem(i, i), order, method=method, proper=proper, band_hz=band_hz).reduced


@one_blas_thread()  # a few hundred reductions of a small G_ii (gqcar.lti.threads)
def _reduced_fd(theta0, L, j, car, i, f, order, method, proper, band_hz, eq27):
    from gqcar.lti.modes import modes_of, wheel_hop_mode

    s = 2j * np.pi * f
    nominal = reduced_model(theta0, j, car, i, order, method, proper, band_hz)
    modes0 = modes_of(nominal.poles())
    hop0 = wheel_hop_mode(modes0, eq27)
    p0 = np.array([m.pole for m in modes0])
    g0 = nominal.frequency_response(s)[:, 0, 0]
    h = FD_STEP_SD
    r = L.shape[1]
    dp = np.zeros((p0.size, r), complex)
    dabs = np.zeros((f.size, r))
    ddc = np.zeros(r)
    lost = np.zeros(p0.size, bool)
    for a in range(r):
        if not np.any(L[:, a]):  # a direction held fixed (residual poles): no change
            continue
        out = []
        for sign in (1.0, -1.0):
            red = reduced_model(
                theta0 + sign * h * L[:, a], j, car, i, order, method, proper, band_hz
            )
            p = red.poles()
            p = p[p.imag > 0]
            match = np.array([p[np.argmin(np.abs(p - q))] if p.size else np.nan for q in p0])
            lost |= ~(np.abs(match - p0) <= 0.2 * np.abs(p0))
            out.append(
                (match, np.abs(red.frequency_response(s)[:, 0, 0]), float(red.dcgain()[0, 0]))
            )
        dp[:, a] = (out[0][0] - out[1][0]) / (2 * h)
        dabs[:, a] = (out[0][1] - out[1][1]) / (2 * h)
        ddc[a] = (out[0][2] - out[1][2]) / (2 * h)
    poles = tuple(
        _pole_std(complex(q), np.full(r, np.nan) if lost[m] else dp[m]) for m, q in enumerate(p0)
    )
    k = int(np.argmin(np.abs(p0 - hop0.pole)))
    hop = None if lost[k] else poles[k]
    std = np.sqrt(np.sum(dabs**2, axis=1))
    nonlinear = at_resolution = False
    if hop is not None:
        df = np.real(np.conj(p0[k]) * dp[k]) / abs(p0[k])  # d|p| per standard deviation
        nonlinear, at_resolution = _hop_linearity(
            theta0, L, j, car, i, order, method, proper, band_hz, p0[k], df, h, nominal
        )
    return (
        poles,
        hop,
        np.abs(g0),
        std,
        float(np.linalg.norm(ddc)),
        bool(lost[k]),
        nonlinear,
        at_resolution,
    )


def _hop_of(red, p_ref: complex) -> float:
    """|p| (rad/s) of the upper-half-plane pole of ``red`` nearest ``p_ref`` (NaN: none)."""
    p = red.poles()
    p = p[p.imag > 0]
    return float(abs(p[np.argmin(np.abs(p - p_ref))])) if p.size else float("nan")


def reduction_resolution(
    theta0, L, j, car, i, order, method, proper, band_hz, p_ref: complex, nominal=None
) -> float:
    """Round-off of the G_red hop |p| (rad/s): its largest change under void perturbations.

    The balanced reduction of a G_ii of several dozen states computes its poles to
    far worse than machine precision: the Cholesky-type Gramian factors are good to
    about ``sqrt(eps)`` in the directions of tiny Hankel values
    (:mod:`gqcar.lti.reduction`), and the error is heavy-tailed (occasional jumps
    several times the typical one).  :data:`RESOLUTION_PROBES` reductions at
    ``theta0 + e L z`` (``z`` standard normal, ``e`` = :data:`RESOLUTION_STEP_SD`:
    a change inside the fitted model class that moves the hop by a millionth of its
    standard error) measure it; the largest deviation is kept (a conservative bound).
    ``nominal``: the reduction at ``theta0`` when already at hand.
    """
    if nominal is None:
        nominal = reduced_model(theta0, j, car, i, order, method, proper, band_hz)
    hop0 = _hop_of(nominal, p_ref)
    rng = np.random.default_rng(0)  # fixed: the same result for the same model
    r = max(L.shape[1], 1)
    dev = []
    for _ in range(RESOLUTION_PROBES):
        z = rng.standard_normal(L.shape[1]) / math.sqrt(r)
        th = theta0 + RESOLUTION_STEP_SD * (L @ z)
        dev.append(
            _hop_of(reduced_model(th, j, car, i, order, method, proper, band_hz), p_ref) - hop0
        )
    return float(np.max(np.abs(dev)))


def _hop_linearity(theta0, L, j, car, i, order, method, proper, band_hz, p_hop, df, h, nominal):
    """``(nonlinear, at_resolution)`` of the G_red hop (flags REDUCED_HOP_NONLINEAR and
    REDUCED_HOP_AT_RESOLUTION).

    The delta method is right when, along each axis, the hop at +/- one standard
    deviation ``f+-`` is the tangent ``f0 +- df`` (d|p| per sd).  Its departures are
    the odd part ``(f+ - f-)/2 - df`` (the secant is not the tangent) and the even part
    ``(f+ + f-)/2 - f0 = f'' sd^2 / 2``, which adds ``f''^2 sd^4 / 2 = 2 even^2`` to the
    variance of a Gaussian input.  What matters is the *total* standard error
    ``S = sqrt(sum df^2)``: the flag fires when ``sqrt(sum odd^2 + 2 even^2)`` over
    the :data:`NONLINEAR_AXES` axes that carry most of the variance exceeds
    :data:`NONLINEAR_RTOL` of ``S`` by more than three times what the reduction's
    round-off ``delta`` (:func:`reduction_resolution`) explains (``delta / (sqrt 2 h)``
    in each tangent, ``delta / sqrt 2`` in each secant, ``1.22 delta`` in each even
    part).  A per-axis relative test (the old criterion) compared round-off with
    round-off on noise-free fits, where one standard deviation moves the hop by less
    than ten round-offs.

    ``at_resolution``: the round-off of the tangents, ``sqrt(r) delta / (sqrt 2 h)``
    over all ``r`` axes, is more than :data:`NONLINEAR_RTOL` of ``S``: the G_red hop's
    standard error is mostly round-off (an upper bound).
    """
    delta = reduction_resolution(
        theta0, L, j, car, i, order, method, proper, band_hz, p_hop, nominal
    )
    hop0 = _hop_of(nominal, p_hop)  # the reduction at theta0, already at hand
    r = df.size
    total = float(np.sqrt(np.sum(df**2)))
    tangent_noise = delta / (math.sqrt(2.0) * h)
    at_resolution = math.sqrt(r) * tangent_noise > NONLINEAR_RTOL * total
    top = np.argsort(-np.abs(df))[:NONLINEAR_AXES]
    miss = []
    for a in top:
        fp, fm = (
            _hop_of(
                reduced_model(theta0 + sg * L[:, a], j, car, i, order, method, proper, band_hz),
                p_hop,
            )
            for sg in (1.0, -1.0)
        )
        odd = (fp - fm) / 2.0 - df[a]  # the secant's departure from the tangent
        even = (fp + fm) / 2.0 - hop0  # f'' sd^2 / 2: adds 2 even^2 to the variance
        miss.append(odd**2 + 2.0 * even**2)
    miss = np.asarray(miss)
    if not np.all(np.isfinite(miss)):  # the hop pair vanished within one sd
        return True, at_resolution
    # round-off in each term: tangent_noise^2 + delta^2 / 2 (odd), 2 * 1.5 delta^2 (even)
    noise = math.sqrt(top.size * (tangent_noise**2 + 3.5 * delta**2))
    nonlinear = float(np.sqrt(np.sum(miss))) > NONLINEAR_RTOL * total + 3.0 * noise
    return nonlinear, at_resolution


# ------------------------------------------------- where the data say nothing
REL_WIDTH_LIMIT = 0.10
"""Full width of the 95 % band relative to |G_ii| above which G_ii is not supported."""
Z95 = 1.959963984540054
MODEL_FORM_Z = 2.0
"""Order j and j+1 differing by more than this many standard errors: model-form error."""


class SupportLimit(Enum):
    """What ends the supported frequency range."""

    NYQUIST = "the Nyquist frequency of the sampling"
    HIGHEST_MODE = "the highest identified mode"
    BAND_WIDTH = "the 95 % band of |G_ii| wider than 10 % of |G_ii|"
    RECORD_LENGTH = "one period per recording length (1 / duration)"


class SupportFlag(Enum):
    """Typed warnings about the supported range; messages are made from them and the numbers."""

    HOP_ABOVE = "wheel hop above the supported range"
    HOP_BELOW = "wheel hop below the supported range"
    POLE_ABOVE = "pole of G_red above the supported range"
    POLE_BELOW = "pole of G_red below the supported range"
    MODEL_FORM = "order j and j+1 differ by more than their standard errors"


@dataclass(frozen=True)
class SupportedRange:
    """The frequency range the recording supports (:func:`supported_range`).

    Attributes:
        low_hz, high_hz: the range; ``low_limit``, ``high_limit`` what sets each end.
        nyquist_hz: ``1 / (2 dt)`` of the coarsest test.
        highest_mode_hz: natural frequency of the fastest identified pair.
        band_width_hz: lowest frequency (above ``low_hz``) where the 95 % band of
            |G_ii| is wider than :data:`REL_WIDTH_LIMIT` of |G_ii| (None: nowhere).
        wide_bands_hz: every interval of the grid where it is.
    """

    low_hz: float
    high_hz: float
    low_limit: SupportLimit
    high_limit: SupportLimit
    nyquist_hz: float
    highest_mode_hz: float
    band_width_hz: float | None
    wide_bands_hz: tuple[tuple[float, float], ...]

    def contains(self, f_hz: float) -> bool:
        return self.low_hz <= f_hz <= self.high_hz

    def describe(self) -> str:
        return (
            f"the recording supports {self.low_hz:.3g}-{self.high_hz:.3g} Hz "
            f"(below: {self.low_limit.value}; above: {self.high_limit.value}; Nyquist "
            f"{self.nyquist_hz:.3g} Hz, highest mode {self.highest_mode_hz:.3g} Hz"
            + (
                f", band wider than {100 * REL_WIDTH_LIMIT:g} % from {self.band_width_hz:.3g} Hz"
                if self.band_width_hz is not None
                else ""
            )
            + ")"
        )

    def to_dict(self) -> dict:
        return {
            "low_hz": self.low_hz,
            "high_hz": self.high_hz,
            "low_limit": self.low_limit.name,
            "high_limit": self.high_limit.name,
            "nyquist_hz": self.nyquist_hz,
            "highest_mode_hz": self.highest_mode_hz,
            "band_width_hz": self.band_width_hz,
            "wide_bands_hz": [list(b) for b in self.wide_bands_hz],
        }


@dataclass(frozen=True)
class SupportWarning:
    """One :class:`SupportFlag` with the numbers its message is made from."""

    flag: SupportFlag
    frequency_hz: float
    low_hz: float
    high_hz: float
    detail: str = ""

    @property
    def message(self) -> str:
        return (
            f"{self.flag.value}: {self.frequency_hz:.3g} Hz is outside "
            f"{self.low_hz:.3g}-{self.high_hz:.3g} Hz, where the step tests inform G"
            + (f" ({self.detail})" if self.detail else "")
        )

    def to_dict(self) -> dict:
        return {"flag": self.flag.name, "frequency_hz": self.frequency_hz, "message": self.message}


def relative_band_width(unc: Uncertainty) -> np.ndarray:
    """Full width of the 95 % band of |G_ii| over |G_ii| on ``unc.freq_hz``."""
    return 2.0 * Z95 * unc.G_abs_std / np.maximum(unc.G_abs, 1e-300)


def supported_range(
    unc: Uncertainty, model, dt_s: float, duration_s: float, rel_width: float = REL_WIDTH_LIMIT
) -> SupportedRange:
    """The frequency range a recording supports (item: where the data say nothing).

    Upper end: the lowest of the Nyquist frequency ``1/(2 dt)`` (no information
    above it), the highest identified mode (the fit says nothing about the body
    above its fastest pair) and the lowest frequency where the 95 % band of
    |G_ii| is wider than ``rel_width`` of |G_ii|.  Lower end: ``1 / duration``
    (less than one period in the recording).
    """
    sigma, omega, _, _ = modal_arrays(model)
    highest = float(np.max(np.hypot(sigma, omega)) / (2 * math.pi))
    nyq = 0.5 / float(dt_s)
    low = 1.0 / float(duration_s)
    f = unc.freq_hz
    wide = relative_band_width(unc) > rel_width
    bands = []
    k = 0
    while k < f.size:
        if wide[k]:
            m = k
            while m + 1 < f.size and wide[m + 1]:
                m += 1
            bands.append((float(f[k]), float(f[m])))
            k = m + 1
        else:
            k += 1
    above = [b for b in bands if b[1] >= low]
    bw = max(above[0][0], low) if above else None
    cands = [(nyq, SupportLimit.NYQUIST), (highest, SupportLimit.HIGHEST_MODE)]
    if bw is not None:
        cands.append((bw, SupportLimit.BAND_WIDTH))
    high, lim = min(cands, key=lambda c: c[0])
    return SupportedRange(
        low_hz=low,
        high_hz=high,
        low_limit=SupportLimit.RECORD_LENGTH,
        high_limit=lim,
        nyquist_hz=nyq,
        highest_mode_hz=highest,
        band_width_hz=bw,
        wide_bands_hz=tuple(bands),
    )


def support_warnings(
    rng: SupportedRange, hop_hz: float, reduced_poles_hz: Sequence[float] = ()
) -> tuple[SupportWarning, ...]:
    """Warnings when the wheel hop or a pole of G_red lies outside the supported range."""
    out = []
    if hop_hz > rng.high_hz:
        out.append(
            SupportWarning(
                SupportFlag.HOP_ABOVE, hop_hz, rng.low_hz, rng.high_hz, rng.high_limit.value
            )
        )
    elif hop_hz < rng.low_hz:
        out.append(SupportWarning(SupportFlag.HOP_BELOW, hop_hz, rng.low_hz, rng.high_hz))
    for f in reduced_poles_hz:
        if abs(f - hop_hz) <= 1e-9 * hop_hz:
            continue
        if f > rng.high_hz:
            out.append(
                SupportWarning(
                    SupportFlag.POLE_ABOVE, f, rng.low_hz, rng.high_hz, rng.high_limit.value
                )
            )
        elif f < rng.low_hz:
            out.append(SupportWarning(SupportFlag.POLE_BELOW, f, rng.low_hz, rng.high_hz))
    return tuple(out)


@dataclass(frozen=True)
class ModelFormComparison:
    """Order j against j+1 (both admissible): a model-form indicator beside the noise band.

    Attributes:
        n_pairs: (j, j+1).
        max_relative_difference: max over the supported range of ``|G_j - G_j+1| / |G_j+1|``.
        at_hz: where it is largest.
        max_z: max over the range of ``||G_j| - |G_j+1|| / std|G_j|``.
        hop_hz: full-order hop of each model; ``hop_z`` their difference over its std.
        flag: :data:`SupportFlag.MODEL_FORM` when ``max_z`` or ``hop_z`` exceeds
            :data:`MODEL_FORM_Z` (the error bars understate the error), else None.
    """

    n_pairs: tuple[int, int]
    max_relative_difference: float
    at_hz: float
    max_z: float
    hop_hz: tuple[float, float]
    hop_z: float
    flag: SupportFlag | None

    @property
    def message(self) -> str:
        j, j1 = self.n_pairs
        text = (
            f"order {j} vs {j1}: |G_ii| differs by up to "
            f"{100 * self.max_relative_difference:.1f} % "
            f"(at {self.at_hz:.3g} Hz, {self.max_z:.1f} standard errors); wheel hop "
            f"{self.hop_hz[0]:.2f} vs {self.hop_hz[1]:.2f} Hz ({self.hop_z:.1f} standard errors)"
        )
        if self.flag is not None:
            text += ": the model form, not the noise, limits the accuracy"
        return text

    def to_dict(self) -> dict:
        return {
            "n_pairs": list(self.n_pairs),
            "max_relative_difference": self.max_relative_difference,
            "at_hz": self.at_hz,
            "max_z": self.max_z,
            "hop_hz": list(self.hop_hz),
            "hop_z": self.hop_z,
            "flag": None if self.flag is None else self.flag.name,
            "message": self.message,
        }


def compare_orders(
    model_j, unc_j: Uncertainty, model_j1, car: CarParameters, rng: SupportedRange | None = None
) -> ModelFormComparison:
    """Compare the model of order j (with its :class:`Uncertainty`) with the fit of order j+1.

    Both should be admissible fits of the same tests.  The difference of the
    full-order |G_ii| over the supported range and of the full-order wheel hop
    is measured in units of the order-j standard errors.
    """
    f = unc_j.freq_hz
    sig, om, r, D = modal_arrays(model_j1)
    G1, _ = chain_tangents(
        pack(sig, om, r, D),
        sig.size,
        car,
        2j * np.pi * f,
        np.zeros((ModelLayout(sig.size).size, 0)),
    )
    i = corner_index(unc_j.wheel)
    g1 = np.abs(G1[:, i, i])
    inside = np.ones(f.size, bool) if rng is None else (f >= rng.low_hz) & (f <= rng.high_hz)
    if not np.any(inside):
        inside[:] = True
    rel = np.abs(unc_j.G_abs - g1) / np.maximum(g1, 1e-300)
    z = np.abs(unc_j.G_abs - g1) / np.maximum(unc_j.G_abs_std, 1e-300)
    k = int(np.argmax(np.where(inside, rel, -1.0)))
    unc1 = propagate(
        model_j1, np.zeros((ModelLayout(sig.size).size,) * 2), car, unc_j.wheel, f[:2], order=None
    )
    h0 = unc_j.wheel_hop_full
    h1 = unc1.wheel_hop_full
    hop_z = (
        abs(h0.frequency_hz - h1.frequency_hz) / max(h0.frequency_hz_std, 1e-300)
        if h0 is not None and h1 is not None
        else float("nan")
    )
    max_z = float(np.max(z[inside]))
    bad = max_z > MODEL_FORM_Z or (math.isfinite(hop_z) and hop_z > MODEL_FORM_Z)
    j = int(np.size(model_j.sigma))
    return ModelFormComparison(
        n_pairs=(j, sig.size),
        max_relative_difference=float(rel[k]),
        at_hz=float(f[k]),
        max_z=max_z,
        hop_hz=(
            h0.frequency_hz if h0 else float("nan"),
            h1.frequency_hz if h1 else float("nan"),
        ),
        hop_z=float(hop_z),
        flag=SupportFlag.MODEL_FORM if bad else None,
    )


def report_lines(
    unc: Uncertainty,
    rng: SupportedRange | None = None,
    warnings: Sequence[SupportWarning] = (),
    model_form: ModelFormComparison | None = None,
) -> list[str]:
    """The build report's uncertainty block (``wheel hop 12.21 +/- 0.31 Hz`` style)."""
    lines = ["  uncertainty (linearised, from the fit's covariance; +/- one standard error):"]
    lines += ["  " + x for x in unc.summary_lines()]
    if rng is not None:
        lines.append(f"    {rng.describe()}")
    if model_form is not None:
        lines.append(f"    model form: {model_form.message}")
    lines += [f"  WARNING: {w.message}" for w in warnings]
    return lines
