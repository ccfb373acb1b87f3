"""The fit result: parameters, uncertainties, diagnostics, evaluation, JSON."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

import numpy as np

from expfit.basis import n_basis

FORMAT = "expfit.FitResult/1"


def basis_numpy(t: np.ndarray, sigma: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Basis of eq. (2) in numpy, shape (2j+1, n)."""
    t = np.asarray(t, dtype=float)
    decay = np.exp(-np.outer(sigma, t))
    phase = np.outer(omega, t)
    q = np.empty((n_basis(np.size(sigma)), t.size))
    q[0] = 1.0
    q[1::2] = decay * np.sin(phase)
    q[2::2] = decay * np.cos(phase)
    return q


@dataclass(frozen=True, eq=False)
class FitResult:
    """A shared-pole damped-exponential fit (eq. 1-5).

    Parameters are ordered by increasing ``omega``.  ``coefficients[c]`` is the
    row R_c of eq. (2): ``[R_c0, R_c1 (sin 1), R_c2 (cos 1), ...]``.
    Standard errors are Gauss-Newton (linearised) ones scaled by the residual
    variance ``noise_std**2``: meaningful when the residual is noise, a lower
    bound when it is model error.

    Attributes (shapes: j pairs, m channels, B blocks):
        sigma, omega: (j,) decay rates (1/s) and angular frequencies (rad/s).
        coefficients: (m, 2j+1) in the data's units.
        covariance: (2j, 2j) of ``[sigma_1..sigma_j, omega_1..omega_j]``.
        sigma_se, omega_se, frequency_hz_se, damping_ratio_se: (j,) standard errors.
        times, data: per block (n_b,) and (m_b, n_b) (what was fitted).
        nrmse: (m,) RMS residual / range of the channel.  r2: (m,) coefficient of determination.
        cost: 0.5 * sum of squared residuals (data units).  noise_std: residual RMS per dof.
        solver: iterations, n_residual, n_jacobian, status, message, initial_cost, method.
        constraints: zero_initial_displacement, zero_initial_velocity, tie_groups.
        initial_sigma, initial_omega: the starting point (the Appendix B estimate by default).
        order_selection: the candidate-order table when ``n_pairs="auto"`` (else empty).
        warnings: doubts about the fit (parameter at a bound, rank-deficient Jacobian,
            poor fit, not converged, poorly determined parameters).
    """

    sigma: np.ndarray
    omega: np.ndarray
    coefficients: np.ndarray
    covariance: np.ndarray
    times: tuple[np.ndarray, ...]
    data: tuple[np.ndarray, ...]
    nrmse: np.ndarray
    r2: np.ndarray
    cost: float
    noise_std: float
    n_observations: int
    n_parameters: int
    solver: dict
    constraints: dict
    initial_sigma: np.ndarray
    initial_omega: np.ndarray
    order_selection: tuple[dict, ...] = ()
    warnings: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)

    # ----------------------------------------------------------------- derived
    @property
    def n_pairs(self) -> int:
        return int(self.sigma.size)

    @property
    def n_channels(self) -> int:
        return int(self.coefficients.shape[0])

    @property
    def sigma_se(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance)[: self.n_pairs], 0, None))

    @property
    def omega_se(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance)[self.n_pairs :], 0, None))

    @property
    def natural_frequency(self) -> np.ndarray:
        """Undamped natural frequency |s| = sqrt(sigma^2 + omega^2) in rad/s."""
        return np.hypot(self.sigma, self.omega)

    @property
    def frequency_hz(self) -> np.ndarray:
        """Undamped natural frequency in Hz."""
        return self.natural_frequency / (2 * np.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        """zeta = sigma / sqrt(sigma^2 + omega^2)."""
        return self.sigma / self.natural_frequency

    def _derived_se(self, grad_sigma: np.ndarray, grad_omega: np.ndarray) -> np.ndarray:
        """Delta-method standard error of a per-pair function of (sigma_k, omega_k)."""
        j = self.n_pairs
        out = np.empty(j)
        for k in range(j):
            idx = [k, j + k]
            g = np.array([grad_sigma[k], grad_omega[k]])
            out[k] = np.sqrt(max(g @ self.covariance[np.ix_(idx, idx)] @ g, 0.0))
        return out

    @property
    def frequency_hz_se(self) -> np.ndarray:
        r = self.natural_frequency
        return self._derived_se(self.sigma / (2 * np.pi * r), self.omega / (2 * np.pi * r))

    @property
    def damping_ratio_se(self) -> np.ndarray:
        r3 = self.natural_frequency**3
        return self._derived_se(self.omega**2 / r3, -self.sigma * self.omega / r3)

    @property
    def poles(self) -> np.ndarray:
        """Continuous-time poles -sigma + i omega (upper half plane), rad/s."""
        return -self.sigma + 1j * self.omega

    @property
    def converged(self) -> bool:
        return int(self.solver.get("status", 0)) in (1, 2, 3, 4)

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Fitted curves of every channel at any times ``t``: shape (m, len(t))."""
        return self.coefficients @ basis_numpy(t, self.sigma, self.omega)

    @property
    def fitted(self) -> tuple[np.ndarray, ...]:
        """Fitted curves on each block's grid (channels of that block only)."""
        out, start = [], 0
        for t, Y in zip(self.times, self.data, strict=True):
            out.append(
                self.coefficients[start : start + Y.shape[0]]
                @ basis_numpy(t, self.sigma, self.omega)
            )
            start += Y.shape[0]
        return tuple(out)

    @property
    def residuals(self) -> tuple[np.ndarray, ...]:
        return tuple(Y - F for Y, F in zip(self.data, self.fitted, strict=True))

    # ------------------------------------------------------------------ report
    def report(self) -> str:
        """A readable table: pairs with standard errors, channel fit quality, solver, warnings."""
        lines = [
            f"expfit: {self.n_pairs} pair(s), {self.n_channels} channel(s), "
            f"{self.n_observations} samples",
            f"  {'k':>2} {'sigma [1/s]':>20} {'omega [rad/s]':>20} {'f_n [Hz]':>16} {'zeta':>16}",
        ]
        for k in range(self.n_pairs):
            lines.append(
                f"  {k + 1:>2} {self.sigma[k]:>10.4f} ± {self.sigma_se[k]:<7.2g} "
                f"{self.omega[k]:>10.4f} ± {self.omega_se[k]:<7.2g} "
                f"{self.frequency_hz[k]:>7.4f} ± {self.frequency_hz_se[k]:<6.2g} "
                f"{self.damping_ratio[k]:>7.4f} ± {self.damping_ratio_se[k]:<6.2g}"
            )
        lines.append(
            f"  NRMSE per channel: max {np.max(self.nrmse):.3g}, "
            f"median {np.median(self.nrmse):.3g}; R² min {np.min(self.r2):.6f}"
        )
        s = self.solver
        lines.append(
            f"  solver: {s.get('method', '?')}, {s.get('iterations')} iterations, "
            f"{s.get('n_residual')} residual + {s.get('n_jacobian')} Jacobian evaluations, "
            f"cost {self.cost:.6g}; {s.get('message')}"
        )
        lines += order_selection_lines(self.order_selection)
        for w in self.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()

    # -------------------------------------------------------------------- JSON
    def to_dict(self) -> dict:
        """A JSON-ready dict (floats written in full precision: exact round trip)."""
        out: dict = {"format": FORMAT}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif f.name in ("times", "data"):
                v = [np.asarray(a).tolist() for a in v]
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> FitResult:
        if d.get("format") != FORMAT:
            raise ValueError(
                f"not an expfit result (format {d.get('format')!r}, expected {FORMAT!r})"
            )
        kw = {}
        for f in fields(cls):
            if f.name not in d:
                if f.default is not MISSING or f.default_factory is not MISSING:
                    continue
                raise ValueError(f"expfit result is missing the field {f.name!r}")
            v = d[f.name]
            if f.name in (
                "sigma",
                "omega",
                "coefficients",
                "covariance",
                "nrmse",
                "r2",
                "initial_sigma",
                "initial_omega",
            ):
                v = np.asarray(v, dtype=float)
                if f.name == "coefficients":
                    v = v.reshape(-1, 2 * len(d["sigma"]) + 1)
                if f.name == "covariance":
                    v = v.reshape(2 * len(d["sigma"]), 2 * len(d["sigma"]))
            elif f.name in ("times", "data"):
                v = tuple(np.asarray(a, dtype=float) for a in v)
                if f.name == "data":
                    v = tuple(a.reshape(-1, len(t)) for a, t in zip(v, d["times"], strict=True))
            elif f.name in ("order_selection", "warnings"):
                v = tuple(v)
            kw[f.name] = v
        return cls(**kw)

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_json(cls, text: str) -> FitResult:
        return cls.from_dict(json.loads(text))

    def save(self, path: str | os.PathLike) -> None:
        """Write JSON atomically (a temporary file renamed into place)."""
        write_text_atomic(Path(path), self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> FitResult:
        return cls.from_json(Path(path).read_text())


def order_selection_lines(rows) -> list[str]:
    """The candidate-order table of ``n_pairs="auto"`` as report lines (empty without one)."""
    if not rows:
        return []
    lines = [
        "  order selection (BIC over admissible orders):",
        f"    {'j':>2} {'RSS':>12} {'BIC':>12} {'max NRMSE':>10}  verdict",
    ]
    for row in rows:
        mark = "<- chosen" if row.get("chosen") else row.get("verdict", "")
        lines.append(
            f"    {row['n_pairs']:>2} {row['rss']:>12.4g} {row['bic']:>12.5g} "
            f"{row['max_nrmse']:>10.3g}  {mark}"
        )
    return lines


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a failure leaves no partial file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}."
    )
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
