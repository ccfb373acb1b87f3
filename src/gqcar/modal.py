"""The fitted modal model of the body (eq. 1-7) in residue form, with a residual compliance.

The receptance between forces and displacements at B1..B4 (eq. 6-7) is held as
shared poles ``p_k = -sigma_k + i omega_k``, complex residues and a static
(residual) compliance::

    H_pe(s) = sum_k [ r_epk / (s - p_k) + conj(r_epk) / (s - conj(p_k)) ] + D_ep ,

``r_epk = residues_m_per_N[e, p, k]``: response at body point ``p`` (FL, FR, RL,
RR) to a force at corner ``e``; ``D = static_compliance_m_per_N`` (4, 4), the
compliance of the modes above the fitted band (zero when the fit had no static
term).  The response to a unit step force is (section 5, ``H = s X``)::

    x_ep(t) = D_ep + sum_k 2 Re( r_epk (e^{p_k t} - 1) / p_k ),

so ``x(0+) = D`` and ``x'(0+) = sum_k 2 Re r`` (the relative degree of H is 0
when D != 0, 1 when D = 0 and the residues' real parts do not cancel, else 2).

The paper's step basis (eq. 1-2) is an exact re-parametrisation: with
``x(t) = R0 + sum_k e^{-sigma_k t} (a_k sin omega_k t + b_k cos omega_k t)``,

    r_k = (a_k + i b_k)(omega_k + i sigma_k) / 2,     D = R0 + sum_k b_k,

and back ``a_k + i b_k = 2 r_k / (omega_k + i sigma_k)``, ``R0 = D - sum_k b_k``
(:meth:`ModalModel.from_step_coefficients`, :attr:`ModalModel.coefficients_m_per_N`).

MODEL.json: format ``"gqcar.ModalModel/2"`` is written (:meth:`ModalModel.to_dict`,
described in ``docs/formats.md``); ``"gqcar.ModalModel/1"`` (the step-basis
coefficients) is still read and converted exactly.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from expfit import numerics
from expfit.basis import foh_response
from gqcar.corners import CORNERS
from gqcar.errors import InputError

FORMAT = "gqcar.ModalModel/2"
FORMAT_V1 = "gqcar.ModalModel/1"

ZERO_RTOL = 1e-9
"""x(0) or x'(0) below this fraction of its natural scale counts as zero.

For x(0) = D the scale is max |H(0)|.  A fitted D that small is round-off (a
noise-free record of a system without feedthrough fits D ~ 1e-16 |H(0)|), not
a compliance: in the chain it would put Maxwell poles ~1/(c D) some 1e9 times
above the band, where no float64 residualisation keeps the DC gain; the
model is strictly proper (:attr:`ModalModel.has_static_compliance`)."""


def _corner(name: str) -> int:
    return CORNERS.index(name)


class ModalModel:
    """Shared poles with per-test, per-point residues and a static compliance (module docstring).

    Args:
        sigma: (j,) decay rates in 1/s.
        omega: (j,) damped angular frequencies in rad/s.
        residues_m_per_N: (4, 4, j) complex, ``[excited, point, pair]``.
        static_compliance_m_per_N: (4, 4) real ``[excited, point]`` (None: zeros).
        info: free-form provenance (fit statistics, sources, input model).

    Legacy keywords (the step-basis form of ``gqcar.ModalModel/1``, kept so that
    callers written for it keep working): ``coefficients_m_per_N`` (4, 4, 2j+1)
    instead of the residues and the static compliance, with the flags
    ``zero_initial_displacement`` (D set to exactly 0) and
    ``zero_initial_velocity`` (accepted; the property is recomputed from the residues).
    Prefer :meth:`from_step_coefficients`.
    """

    __slots__ = ("sigma", "omega", "residues_m_per_N", "static_compliance_m_per_N", "info")

    def __init__(
        self,
        sigma,
        omega,
        residues_m_per_N=None,
        static_compliance_m_per_N=None,
        info: Mapping | None = None,
        *,
        coefficients_m_per_N=None,
        zero_initial_displacement: bool = False,
        zero_initial_velocity: bool = False,
    ) -> None:
        sigma = np.asarray(sigma, dtype=float).ravel()
        omega = np.asarray(omega, dtype=float).ravel()
        if sigma.shape != omega.shape:
            raise ValueError(f"sigma {sigma.shape} and omega {omega.shape} differ in length")
        if coefficients_m_per_N is not None:
            if residues_m_per_N is not None or static_compliance_m_per_N is not None:
                raise ValueError("give either coefficients_m_per_N or residues/static compliance")
            residues_m_per_N, static_compliance_m_per_N = _from_step(
                sigma, omega, coefficients_m_per_N
            )
            if zero_initial_displacement:
                static_compliance_m_per_N = np.zeros((4, 4))
        j = sigma.size
        res = np.zeros((4, 4, j), complex) if residues_m_per_N is None else residues_m_per_N
        res = np.asarray(res, dtype=complex)
        if res.shape != (4, 4, j):
            raise ValueError(f"residues_m_per_N must have shape (4, 4, {j}), got {res.shape}")
        if static_compliance_m_per_N is None:
            d = np.zeros((4, 4))
        else:
            d = np.asarray(static_compliance_m_per_N)
            if np.iscomplexobj(d):
                raise ValueError("static_compliance_m_per_N must be real")
            d = d.astype(float)
        if d.shape != (4, 4):
            raise ValueError(f"static_compliance_m_per_N must have shape (4, 4), got {d.shape}")
        object.__setattr__(self, "sigma", sigma)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "residues_m_per_N", res)
        object.__setattr__(self, "static_compliance_m_per_N", d)
        object.__setattr__(self, "info", dict(info or {}))

    def __setattr__(self, name, value):
        raise AttributeError(f"ModalModel is immutable (cannot set {name!r})")

    def __repr__(self) -> str:
        return (
            f"ModalModel(n_pairs={self.n_pairs}, static={self.has_static_compliance}, "
            f"omega={np.round(self.omega, 3).tolist()})"
        )

    # ------------------------------------------------------------ construction
    @classmethod
    def from_step_coefficients(
        cls,
        sigma,
        omega,
        coefficients_m_per_N,
        *,
        zero_initial_displacement: bool = False,
        info: Mapping | None = None,
    ) -> ModalModel:
        """The model from the paper's step-basis coefficients (eq. 1-2), exactly.

        ``coefficients_m_per_N[e, p]`` = ``[R0, a_1, b_1, ..., a_j, b_j]`` of the
        displacement at ``p`` per newton of step force at ``e``.  With
        ``zero_initial_displacement`` (the fit imposed x(0) = 0) the static
        compliance ``R0 + sum b`` is set to exactly zero instead of its rounding.
        """
        return cls(
            sigma,
            omega,
            info=info,
            coefficients_m_per_N=coefficients_m_per_N,
            zero_initial_displacement=zero_initial_displacement,
        )

    def replace(self, **changes) -> ModalModel:
        """A copy with some of sigma, omega, residues_m_per_N, static_compliance_m_per_N, info."""
        kw = {k: getattr(self, k) for k in self.__slots__}
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(f"unknown fields {sorted(unknown)}")
        kw.update(changes)
        return ModalModel(**kw)

    # ------------------------------------------------------------------ basics
    @property
    def n_pairs(self) -> int:
        return int(self.sigma.size)

    @property
    def poles(self) -> np.ndarray:
        """(j,) ``p_k = -sigma_k + i omega_k`` (rad/s)."""
        return -self.sigma + 1j * self.omega

    @property
    def has_static_compliance(self) -> bool:
        """True when D is above round-off, :data:`ZERO_RTOL` of max |H(0)| (relative degree 0)."""
        D = self.static_compliance_m_per_N
        d = float(np.max(np.abs(D)))
        if d == 0.0:
            return False
        r = self.residues_m_per_N
        p = -np.asarray(self.sigma, float) + 1j * np.asarray(self.omega, float)
        H0 = D + 2.0 * np.real(-r / p).sum(axis=2)  # H(0) = D + sum_k 2 Re(-r_k / p_k)
        return d > ZERO_RTOL * float(np.max(np.abs(H0)))

    @property
    def initial_velocity_m_per_Ns(self) -> np.ndarray:
        """(4, 4) ``x'(0+) = sum_k 2 Re r_k`` of the step response, ``[excited, point]``."""
        return 2.0 * self.residues_m_per_N.real.sum(axis=2)

    @property
    def zero_initial_displacement(self) -> bool:
        """x(0+) = D = 0: the step responses start at zero (H strictly proper)."""
        return not self.has_static_compliance

    @property
    def zero_initial_velocity(self) -> bool:
        """x'(0+) = 0 to within :data:`ZERO_RTOL` of ``max |r|`` (and D = 0: relative degree 2)."""
        scale = np.abs(self.residues_m_per_N).max(initial=0.0)
        v0 = np.abs(self.initial_velocity_m_per_Ns).max(initial=0.0)
        return self.zero_initial_displacement and v0 <= ZERO_RTOL * max(scale, 1e-300)

    @property
    def coefficients_m_per_N(self) -> np.ndarray:
        """(4, 4, 2j+1) the same model on the step basis of eq. (2) (module docstring)."""
        w = 2.0 * self.residues_m_per_N / (self.omega + 1j * self.sigma)  # a + i b
        coef = np.empty((4, 4, 2 * self.n_pairs + 1))
        coef[:, :, 0] = self.static_compliance_m_per_N - w.imag.sum(axis=2)
        coef[:, :, 1::2] = w.real
        coef[:, :, 2::2] = w.imag
        return coef

    # ------------------------------------------------------------ evaluation
    def receptance(self, s) -> np.ndarray:
        """H(s) at complex points: (len(s), 4, 4) as ``[k, point, excited]`` (eq. 6-7)."""
        s = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
        p = self.poles
        w1 = 1.0 / (s[:, None] - p[None, :])
        w2 = 1.0 / (s[:, None] - np.conj(p)[None, :])
        r = self.residues_m_per_N
        H = np.einsum("kj,epj->kpe", w1, r) + np.einsum("kj,epj->kpe", w2, np.conj(r))
        return H + self.static_compliance_m_per_N.T[None]

    def step_response(self, t) -> np.ndarray:
        """(4, 4, n) displacement per newton of an ideal step force at t = 0, ``[e, p, n]``."""
        t = np.asarray(t, dtype=float).ravel()
        p = self.poles
        g = t[None, :] * _phi1(p[:, None] * t[None, :])  # (e^{pt} - 1)/p, no cancellation
        x = 2.0 * np.einsum("epk,kn->epn", self.residues_m_per_N, g).real
        return x + self.static_compliance_m_per_N[:, :, None]

    def response(self, t, force_N, excited: str | int = "FL") -> np.ndarray:
        """(4, n) displacements (m) of B1..B4 for a force history at one corner.

        The force is taken linear between samples (first-order hold) and the body
        at rest at ``t[0]``; the response is then exact:
        ``x(t) = sum_k 2 Re(r_k g_k(t)) + D f(t)`` with ``g_k`` the response of
        ``1/(s - p_k)`` to the force, ``g_k(t[0]) = 0``.  A force equal to 1 from
        ``t[0]`` on gives :meth:`step_response`.  ``t`` need not be uniform.
        """
        t = np.asarray(t, dtype=float).ravel()
        f = np.asarray(force_N, dtype=float).ravel()
        if f.shape != t.shape:
            raise ValueError(f"force_N has {f.size} samples, t has {t.size}")
        if t.size and np.any(np.diff(t) < 0):
            raise ValueError("t must be non-decreasing")
        e = _corner(excited) if isinstance(excited, str) else int(excited)
        if not 0 <= e < 4:
            raise ValueError(f"excited must be one of {', '.join(CORNERS)}, got {excited!r}")
        if t.size == 0:
            return np.zeros((4, 0))
        with numerics():
            g = np.asarray(_foh(jnp.asarray(t - t[0]), jnp.asarray(f), jnp.asarray(self.poles)))
        x = 2.0 * (self.residues_m_per_N[e] @ g.T).real  # (4, n)
        return x + self.static_compliance_m_per_N[e][:, None] * f[None, :]

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """MODEL.json content, format ``gqcar.ModalModel/2`` (``docs/formats.md``).

        Pairs are written ordered by increasing ``omega``; residues per test and
        channel as ``{"real": [...], "imag": [...]}``; the static compliance as
        ``static_compliance_m_per_N[test][point]``.
        """
        order = np.argsort(self.omega, kind="stable")
        res = self.residues_m_per_N[:, :, order]
        D = self.static_compliance_m_per_N
        return {
            "format": FORMAT,
            "sigma": self.sigma[order].tolist(),
            "omega": self.omega[order].tolist(),
            "transfer_function": (
                "H[test][point](s) = sum_k r_k/(s - p_k) + conj(r_k)/(s - conj(p_k)) "
                "+ static_compliance[test][point], p_k = -sigma_k + i omega_k"
            ),
            "units": {
                "sigma": "1/s",
                "omega": "rad/s",
                "residues": "m/(N s) (residue of the receptance in m/N at a pole in rad/s)",
                "static_compliance": "m/N",
            },
            "residues_m_per_N": {
                e: {
                    p: {"real": res[i, k].real.tolist(), "imag": res[i, k].imag.tolist()}
                    for k, p in enumerate(CORNERS)
                }
                for i, e in enumerate(CORNERS)
            },
            "static_compliance_m_per_N": {
                e: {p: float(D[i, k]) for k, p in enumerate(CORNERS)} for i, e in enumerate(CORNERS)
            },
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "MODEL.json") -> ModalModel:
        """Inverse of :meth:`to_dict`, also reading ``gqcar.ModalModel/1``.

        Raises:
            InputError: (a ``ValueError``) one line naming ``source``, the key and the problem.
        """
        try:
            fmt = d.get("format")
            if fmt not in (FORMAT, FORMAT_V1):
                raise ValueError(
                    f"format is {fmt!r}, expected {FORMAT!r} (or {FORMAT_V1!r}); "
                    "write it with `gqcar fit`"
                )
            sigma = np.asarray(d["sigma"], float)
            omega = np.asarray(d["omega"], float)
            if sigma.ndim != 1 or sigma.shape != omega.shape or sigma.size == 0:
                raise ValueError("sigma and omega must be equally long non-empty lists")
            if not (np.all(np.isfinite(sigma)) and np.all(np.isfinite(omega))):
                raise ValueError("sigma, omega: non-finite values")
            j = sigma.size
            info = dict(d.get("info", {}))
            if fmt == FORMAT_V1:
                coef = np.empty((4, 4, 2 * j + 1))
                for i, e in enumerate(CORNERS):
                    for k, p in enumerate(CORNERS):
                        row = np.asarray(d["coefficients_m_per_N"][e][p], float)
                        if row.shape != (2 * j + 1,):
                            raise ValueError(
                                f"coefficients_m_per_N.{e}.{p} has {row.size} entries, "
                                f"expected {2 * j + 1}"
                            )
                        if not np.all(np.isfinite(row)):
                            raise ValueError(f"coefficients_m_per_N.{e}.{p}: non-finite values")
                        coef[i, k] = row
                return cls.from_step_coefficients(
                    sigma,
                    omega,
                    coef,
                    zero_initial_displacement=bool(d.get("zero_initial_displacement", False)),
                    info=info,
                )
            res = np.empty((4, 4, j), complex)
            D = np.empty((4, 4))
            for i, e in enumerate(CORNERS):
                for k, p in enumerate(CORNERS):
                    key = f"residues_m_per_N.{e}.{p}"
                    entry = d["residues_m_per_N"][e][p]
                    re_ = np.asarray(entry["real"], float)
                    im_ = np.asarray(entry["imag"], float)
                    if re_.shape != (j,) or im_.shape != (j,):
                        raise ValueError(
                            f"{key}: real/imag have {re_.size}/{im_.size} entries, expected {j}"
                        )
                    if not (np.all(np.isfinite(re_)) and np.all(np.isfinite(im_))):
                        raise ValueError(f"{key}: non-finite values")
                    res[i, k] = re_ + 1j * im_
                    v = d["static_compliance_m_per_N"][e][p]
                    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                        raise ValueError(
                            f"static_compliance_m_per_N.{e}.{p}: not a finite number: {v!r}"
                        )
                    D[i, k] = float(v)
            return cls(sigma, omega, res, D, info)
        except KeyError as err:
            raise InputError(f"{source}: missing key {err.args[0]!r}") from None
        except (TypeError, ValueError, AttributeError) as err:
            # the checks above name the key, never the file: it is added here, once
            raise InputError(f"{source}: {' '.join(str(err).split())}") from None


# ---------------------------------------------------------------------- helpers


def _from_step(sigma: np.ndarray, omega: np.ndarray, coefficients) -> tuple[np.ndarray, np.ndarray]:
    """(residues (4, 4, j), D (4, 4)) from step-basis coefficients (module docstring)."""
    coef = np.asarray(coefficients, dtype=float)
    j = sigma.size
    if coef.shape != (4, 4, 2 * j + 1):
        raise ValueError(f"coefficients must have shape (4, 4, {2 * j + 1}), got {coef.shape}")
    a, b = coef[:, :, 1::2], coef[:, :, 2::2]
    res = 0.5 * (a + 1j * b) * (omega + 1j * sigma)
    return res, coef[:, :, 0] + b.sum(axis=2)


def _phi1(z: np.ndarray) -> np.ndarray:
    """(e^z - 1)/z without cancellation near 0 (series below |z| = 1e-3)."""
    z = np.asarray(z, dtype=complex)
    small = np.abs(z) < 1e-3
    zl = np.where(small, 1.0, z)
    # e^z - 1 = expm1(x) cos y - 2 sin^2(y/2) + i e^x sin y  (no cancellation)
    x, y = zl.real, zl.imag
    em1 = np.expm1(x) * np.cos(y) - 2.0 * np.sin(0.5 * y) ** 2 + 1j * np.exp(x) * np.sin(y)
    series = 1.0 + z / 2.0 + z * z / 6.0 + z**3 / 24.0
    return np.where(small, series, em1 / zl)


_foh = jax.jit(foh_response)
"""(n, j) responses of 1/(s - p) to the first-order hold of ``u``, g(0) = 0: the
basis of the force-driven fit (:func:`expfit.basis.foh_response`), so that a
model's response to a recorded force is the fit's own model."""
