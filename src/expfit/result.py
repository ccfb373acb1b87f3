"""The fit result: parameters, uncertainties, diagnostics, evaluation, JSON."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path

import numpy as np

from expfit.status import FitFlag, SolverStatus
from expfit.stepbasis import residues_from_step_coefficients, step_basis

FORMAT = "expfit.FitResult/2"
"""JSON format written; ``expfit.FitResult/1`` (step model only) is still read."""
_FORMATS_READ = ("expfit.FitResult/1", FORMAT)


@dataclass(frozen=True, eq=False)
class FitResult:
    """A shared-pole fit (eq. 1-5), to an ideal step or to measured inputs.

    Model per channel c (block b with input u_b; u = 1 for the ideal step)::

        y_c(t) = sum_k Re(2 r_ck g_k(t)) + d_c u_b(t),

    g_k the response of 1/(s - p_k), p_k = -sigma_k + i omega_k, to u_b
    (first-order hold, g_k(0) = 0), so that the transfer function of channel c is
    ``H_c(s) = sum_k [r_ck/(s - p_k) + conj(r_ck)/(s - conj p_k)] + d_c``.

    Parameters are ordered by increasing ``omega``.  ``coefficients[c]`` is the
    row R_c of eq. (2), ``[R_c0, R_c1 (sin 1), R_c2 (cos 1), ...]``, of the
    response of H_c to a *unit* step (for ``inputs=None`` this is the fitted
    curve itself): ``R_0 = d - sum_k Re(w_k)``, ``R_sin,k = -Im(w_k)``,
    ``R_cos,k = Re(w_k)`` with ``w_k = 2 r_k / p_k``.
    Standard errors are Gauss-Newton (linearised) ones scaled by the residual
    variance ``noise_std**2``: meaningful when the residual is noise, a lower
    bound when it is model error.

    Attributes (shapes: j pairs, m channels, B blocks):
        sigma, omega: (j,) decay rates (1/s) and angular frequencies (rad/s).
        residues: (m, j) complex r_ck (data units per input unit, times 1/s).
        static: (m,) static terms d_c (zeros without ``static_term``).
        coefficients: (m, 2j+1) unit-step coefficients (see above).
        covariance: (2j, 2j) of ``[sigma_1..sigma_j, omega_1..omega_j]``.
        covariance_full: joint covariance of all parameters, in the order of
            :attr:`parameter_labels`: ``sigma_1..sigma_j, omega_1..omega_j``,
            then per channel c ``Re r_c1, Im r_c1, ..., Re r_cj, Im r_cj``
            and ``d_c`` when ``constraints["static_term"]``; None above
            :data:`expfit.diagnostics.FULL_COVARIANCE_MAX` parameters.
        sigma_se, omega_se, frequency_hz_se, damping_ratio_se: (j,) standard errors.
        times, data: per block (n_b,) and (m_b, n_b) (what was fitted).
        inputs: per block the input u_b (n_b,) in its own units, or None (ideal unit step).
        nrmse: (m,) RMS residual / range of the channel.  r2: (m,) coefficient of determination.
        cost: 0.5 * sum of squared residuals (data units).  noise_std: residual RMS per dof.
        solver: iterations, n_residual, n_jacobian, status (a :class:`SolverStatus`
            name), message, initial_cost, method.
        constraints: zero_initial_displacement (holds, by construction, without a
            static term), zero_initial_velocity, static_term, tie_groups.
        initial_sigma, initial_omega: the starting point (the Appendix B estimate by default).
        order_selection: the candidate-order table when ``n_pairs="auto"`` (else empty).
        flags: frozenset of :class:`FitFlag`; ``admissible`` is False when one
            of them is disqualifying.
        warnings: the texts made from the flags (with their numbers) and the
            initial estimate's notes.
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
    residues: np.ndarray | None = None
    static: np.ndarray | None = None
    inputs: tuple[np.ndarray, ...] | None = None
    covariance_full: np.ndarray | None = None
    flags: frozenset[FitFlag] = frozenset()
    fitted_curves: tuple[np.ndarray, ...] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.residues is None or self.static is None:
            r, d = residues_from_step_coefficients(self.poles, self.coefficients)
            object.__setattr__(self, "residues", r)
            object.__setattr__(self, "static", d)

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
    def status(self) -> SolverStatus:
        return SolverStatus.parse(self.solver.get("status", "RUNNING"))

    @property
    def converged(self) -> bool:
        return self.status.converged

    @property
    def admissible(self) -> bool:
        """No disqualifying flag (the criterion of ``n_pairs="auto"``)."""
        return not any(f.disqualifying for f in self.flags)

    @property
    def parameter_labels(self) -> tuple[str, ...]:
        """Names of the rows of :attr:`covariance_full`, e.g. ``"re_r[3,1]"`` (channel, pair)."""
        j = self.n_pairs
        names = [f"sigma[{k}]" for k in range(j)] + [f"omega[{k}]" for k in range(j)]
        for c in range(self.n_channels):
            for k in range(j):
                names += [f"re_r[{c},{k}]", f"im_r[{c},{k}]"]
            if self.constraints.get("static_term", False):
                names.append(f"d[{c}]")
        return tuple(names)

    def step_response(self, t: np.ndarray) -> np.ndarray:
        """Response of every channel's H_c to a unit step at t = 0: shape (m, len(t))."""
        return self.coefficients @ step_basis(t, self.sigma, self.omega)

    def evaluate(self, t: np.ndarray, inputs: np.ndarray | None = None) -> np.ndarray:
        """Model curves of every channel at times ``t``: shape (m, len(t)).

        ``inputs=None``: the unit-step response (for a fit to the ideal step,
        the fitted curves at any times); else the response to ``inputs`` (n,)
        sampled on ``t`` (first-order hold, zero state at ``t[0]``).
        """
        if inputs is None:
            return self.step_response(t)
        from expfit.evaluation import input_response

        return input_response(self, np.asarray(t, float), np.asarray(inputs, float))

    @property
    def fitted(self) -> tuple[np.ndarray, ...]:
        """Fitted curves on each block's grid (channels of that block only)."""
        if self.fitted_curves is not None:
            return self.fitted_curves
        out, start = [], 0
        for b, (t, Y) in enumerate(zip(self.times, self.data, strict=True)):
            rows = slice(start, start + Y.shape[0])
            if self.inputs is None:
                out.append(self.coefficients[rows] @ step_basis(t, self.sigma, self.omega))
            else:
                out.append(self.evaluate(t, self.inputs[b])[rows])
            start += Y.shape[0]
        fitted = tuple(out)
        object.__setattr__(self, "fitted_curves", fitted)
        return fitted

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
        if self.constraints.get("static_term", False):
            lines.append(
                f"  static term d: max |d| {np.max(np.abs(self.static)):.4g} "
                f"(data units per input unit)"
            )
        if self.inputs is not None:
            lines.append(f"  inputs: measured, {len(self.inputs)} block(s) (first-order hold)")
        if self.flags:
            lines.append(
                "  flags: "
                + ", ".join(sorted(f.value for f in self.flags))
                + ("" if self.admissible else " (inadmissible)")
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
            if f.name == "fitted_curves":
                continue  # recomputed from the model
            if f.name == "residues":
                v = {"real": v.real.tolist(), "imag": v.imag.tolist()}
            elif f.name == "flags":
                v = sorted(flag.value for flag in v)
            elif f.name == "inputs":
                v = None if v is None else [np.asarray(a).tolist() for a in v]
            elif isinstance(v, np.ndarray):
                v = v.tolist()
            elif f.name in ("times", "data"):
                v = [np.asarray(a).tolist() for a in v]
            elif f.name == "order_selection":
                v = [{k: _jsonable(x) for k, x in row.items()} for row in v]
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> FitResult:
        fmt = d.get("format")
        if fmt not in _FORMATS_READ:
            raise ValueError(f"not an expfit result (format {fmt!r}, expected {FORMAT!r})")
        kw = {}
        j = len(d.get("sigma", ()))
        for f in fields(cls):
            if f.name == "fitted_curves":
                continue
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
                "static",
            ):
                v = np.asarray(v, dtype=float)
                if f.name == "coefficients":
                    v = v.reshape(-1, 2 * j + 1)
                if f.name == "covariance":
                    v = v.reshape(2 * j, 2 * j)
            elif f.name == "covariance_full":
                v = None if v is None else np.asarray(v, dtype=float)
            elif f.name == "residues":
                re = np.asarray(v["real"], dtype=float).reshape(-1, j)
                v = re + 1j * np.asarray(v["imag"], dtype=float).reshape(-1, j)
            elif f.name == "inputs":
                v = None if v is None else tuple(np.asarray(a, dtype=float) for a in v)
            elif f.name == "flags":
                v = frozenset(FitFlag(x) for x in v)
            elif f.name in ("times", "data"):
                v = tuple(np.asarray(a, dtype=float) for a in v)
                if f.name == "data":
                    v = tuple(a.reshape(-1, len(t)) for a, t in zip(v, d["times"], strict=True))
            elif f.name in ("order_selection", "warnings"):
                v = tuple(v)
            elif f.name == "solver" and fmt == "expfit.FitResult/1":
                v = dict(v, status=SolverStatus.parse(v.get("status", 0)).name)
            kw[f.name] = v
        if fmt == "expfit.FitResult/1":
            c = kw["constraints"]
            kw["constraints"] = dict(c, static_term=not c.get("zero_initial_displacement", False))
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


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, list | tuple):
        return [_jsonable(a) for a in x]
    return x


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
