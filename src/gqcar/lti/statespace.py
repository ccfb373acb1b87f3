"""A minimal real state-space system (A, B, C, D), python-control's vocabulary.

Continuous time, ``x' = A x + B u``, ``y = C x + D u``.

Besides the frequency response this module gives the exact step response
(zero-order-hold discretisation, exact for a step input), the SISO transfer
function as descending polynomial coefficients (``to_tf``, via the poles and
the transmission zeros, the pole-zero-gain route rather than the
characteristic-polynomial trick of :func:`scipy.signal.ss2tf`), sub-systems
and Bode data.  The model-order reduction of the paper's section 8 lives in
:mod:`gqcar.lti.reduction`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg


@dataclass(frozen=True, eq=False)
class StateSpace:
    """Continuous-time LTI system with real matrices.

    Shapes: A (n, n), B (n, m), C (p, n), D (p, m).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        A, B, C, D = (
            np.atleast_2d(np.asarray(M, dtype=float)) for M in (self.A, self.B, self.C, self.D)
        )
        n = A.shape[0]
        if (
            A.shape != (n, n)
            or B.shape[0] != n
            or C.shape[1] != n
            or D.shape != (C.shape[0], B.shape[1])
        ):
            raise ValueError(
                f"inconsistent state-space shapes A{A.shape} B{B.shape} C{C.shape} D{D.shape}"
            )
        for name, M in zip("ABCD", (A, B, C, D), strict=True):
            object.__setattr__(self, name, M)

    # ------------------------------------------------------------------ basics
    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def is_siso(self) -> bool:
        return self.n_inputs == 1 and self.n_outputs == 1

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (rad/s)."""
        return np.linalg.eigvals(self.A)

    def is_stable(self) -> bool:
        """All poles strictly in the open left half-plane."""
        return self.n_states == 0 or bool(np.all(self.poles().real < 0.0))

    def frequency_response(self, s: np.ndarray) -> np.ndarray:
        """Transfer matrix C (sI - A)^-1 B + D at complex points ``s``: shape (len(s), p, m).

        Uses a Hessenberg-free but vectorised solve per point (no inverse).
        """
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.n_states
        if n == 0:
            return np.broadcast_to(self.D, (s.size, *self.D.shape)).astype(complex)
        M = s[:, None, None] * np.eye(n) - self.A  # (k, n, n)
        X = np.linalg.solve(M, np.broadcast_to(self.B, (s.size, n, self.n_inputs)))
        return self.C @ X + self.D

    def dcgain(self) -> np.ndarray:
        """Steady-state gain -C A^-1 B + D, shape (p, m)."""
        return self.D - self.C @ np.linalg.solve(self.A, self.B)

    def subsystem(self, out: int, inp: int) -> StateSpace:
        """The SISO system from input ``inp`` to output ``out`` (same A; not minimal).

        E.g. ``G.subsystem(0, 0)`` is the paper's G_11(s) of section 8 when G is the
        4x4 ground-to-body system of eq. (25).
        """
        if not (0 <= out < self.n_outputs and 0 <= inp < self.n_inputs):
            raise IndexError(
                f"subsystem({out}, {inp}) of a system with {self.n_outputs} outputs "
                f"and {self.n_inputs} inputs"
            )
        return StateSpace(
            self.A,
            self.B[:, inp : inp + 1],
            self.C[out : out + 1, :],
            self.D[out : out + 1, inp : inp + 1],
        )

    # -------------------------------------------------------------- time domain
    def step_response(self, t: np.ndarray, input: int = 0) -> np.ndarray:  # noqa: A002
        """Response to a unit step applied at t = 0 on input ``input``: shape (len(t), p).

        Exact up to rounding: a step is constant between samples, so the
        zero-order-hold discretisation is exact.  The ZOH pair (Ad, Bd) comes
        from one matrix exponential of the augmented matrix
        ``[[A, b], [0, 0]] * h`` (Van Loan 1978), and the state follows the
        recursion ``x_{k+1} = Ad x_k + Bd``.  ``y(0) = D`` (the step is on at
        t = 0, as in Matlab's ``step``).  ``t`` must be non-decreasing and
        ``t[0] >= 0``; uniform spacing uses one exponential, otherwise one per
        distinct step (still exact).  The state starts at zero.
        """
        t = np.asarray(t, dtype=float).ravel()
        if t.size == 0:
            return np.zeros((0, self.n_outputs))
        if t[0] < 0 or np.any(np.diff(t) < 0):
            raise ValueError("step_response needs non-decreasing times with t[0] >= 0")
        if not 0 <= input < self.n_inputs:
            raise IndexError(f"input {input} of a system with {self.n_inputs} inputs")
        n = self.n_states
        b = self.B[:, input]
        d = self.D[:, input]
        if n == 0:
            return np.broadcast_to(d, (t.size, self.n_outputs)).copy()

        def zoh(h: float) -> tuple[np.ndarray, np.ndarray]:
            M = np.zeros((n + 1, n + 1))
            M[:n, :n] = self.A * h
            M[:n, n] = b * h
            E = scipy.linalg.expm(M)
            return E[:n, :n], E[:n, n]

        X = np.empty((t.size, n))
        X[0] = zoh(t[0])[1] if t[0] > 0 else 0.0
        dt = np.diff(t)
        uniform = dt.size > 0 and np.allclose(dt, dt[0], rtol=1e-10, atol=0.0)
        if uniform:
            Ad, bd = zoh(float(dt[0]))
            for k in range(dt.size):
                X[k + 1] = Ad @ X[k] + bd
        else:
            cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
            for k, h in enumerate(dt):
                h = float(h)
                if h not in cache:
                    cache[h] = zoh(h)
                Ad, bd = cache[h]
                X[k + 1] = Ad @ X[k] + bd
        return X @ self.C.T + d

    # ---------------------------------------------------------- transfer function
    def zeros(self, tol: float | None = None) -> np.ndarray:
        """Finite transmission zeros of a SISO system (rad/s).

        Finite generalised eigenvalues of the Rosenbrock pencil
        ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]`` (QZ).  An eigenvalue
        ``alpha/beta`` counts as finite when ``|alpha/beta| <= ||M||_F / tol``
        (default ``tol = 1e3 (n+1) eps``): QZ returns the infinite eigenvalues
        as ``O(||M|| / eps)``.  A and
        (B, C) are first scaled by a diagonal power-of-2 balancing so that the
        threshold is meaningful for badly scaled realisations.
        """
        if not self.is_siso:
            raise ValueError("zeros() is implemented for SISO systems; use subsystem()")
        n = self.n_states
        if n == 0:
            return np.zeros(0, dtype=complex)
        A, B, C = _diag_balance(self.A, self.B, self.C)
        D = self.D
        M = np.block([[A, B], [C, D]])
        N = np.zeros((n + 1, n + 1))
        N[:n, :n] = np.eye(n)
        alpha, beta = scipy.linalg.eig(M, N, right=False, homogeneous_eigvals=True)
        if tol is None:
            tol = 1e3 * (n + 1) * np.finfo(float).eps
        # QZ returns spurious infinite eigenvalues as |alpha/beta| ~ ||M|| / eps;
        # a zero is finite when |alpha| <= ||M|| |beta| / tol.
        finite = np.abs(alpha) * tol <= np.linalg.norm(M) * np.abs(beta)
        return alpha[finite] / beta[finite]

    def zpk(self) -> tuple[np.ndarray, np.ndarray, float]:
        """SISO (zeros, poles, gain) with G(s) = k prod(s - z) / prod(s - p).

        The gain is D when D != 0 and there are n finite zeros; otherwise it is
        the median over a few points s0 = j w (w spread around the pole
        magnitudes) of ``G(s0) prod(s0 - p) / prod(s0 - z)``, products taken
        factor by factor so that nothing overflows.
        """
        z = self.zeros()
        p = self.poles()
        n = self.n_states
        d = float(self.D[0, 0])
        if d != 0.0 and z.size == n:
            return z, p, d
        if n == 0:
            return z, p, d
        w0 = float(np.exp(np.mean(np.log(np.maximum(np.abs(p), 1e-300))))) if p.size else 1.0
        if not np.isfinite(w0) or w0 == 0.0:
            w0 = 1.0
        ks = []
        for f in (0.71, 1.0, 1.37, 1.93, 2.71):
            s0 = 1j * w0 * f + 0.1 * w0
            g = self.frequency_response(np.array([s0]))[0, 0, 0]
            ratio = g
            # interleave the factors to keep the running product near 1
            num_f = list(s0 - p)
            den_f = list(s0 - z)
            for i in range(max(len(num_f), len(den_f))):
                if i < len(num_f):
                    ratio *= num_f[i]
                if i < len(den_f):
                    ratio /= den_f[i]
            ks.append(ratio)
        ks = np.asarray(ks)
        k = ks[np.argsort(ks.real)[len(ks) // 2]]
        return z, p, float(k.real)

    def to_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """SISO transfer function ``(num, den)``, descending powers of s, den monic.

        ``den = poly(eig(A))`` and ``num = k poly(zeros)`` from :meth:`zpk`,
        with ``num`` padded with leading zeros to length n+1 (so ``num[0]``
        is the s^n coefficient, i.e. D).  Accuracy: roots are computed
        backward-stably (eig / QZ), so the *factored* form is accurate to a few
        ulps relative to the pole/zero conditioning; expanding to coefficients
        is exact up to rounding in each product, but coefficients of
        high-order polynomials (the paper's 36th order G_11 of Appendix C) are
        themselves ill-conditioned data: use them for reporting low-order
        models (the reduced G_red), evaluate high-order models with
        :meth:`frequency_response`.  Imaginary parts from rounding are
        dropped (conjugate pairs).  Non-minimal realisations give common
        pole-zero factors, which are kept.
        """
        z, p, k = self.zpk()
        n = self.n_states
        den = np.real(np.poly(p)) if n else np.ones(1)
        num = k * np.real(np.poly(z)) if z.size else np.array([k])
        num = np.concatenate([np.zeros(n + 1 - num.size), num])
        return num, den

    @staticmethod
    def from_tf(num: np.ndarray, den: np.ndarray) -> StateSpace:
        """Realisation of a proper SISO ``num/den`` (descending powers), via
        :func:`scipy.signal.tf2ss` (controller canonical form, then a diagonal
        power-of-2 balancing).  Companion forms are poorly conditioned beyond
        order ~10; fine for the reduced models and the 2-DOF quarter car.
        """
        import scipy.signal

        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        A, B, C, D = scipy.signal.tf2ss(num, den)
        if A.size:
            A, B, C = _diag_balance(A, B, C)
        return StateSpace(A, B, C, D)

    # ---------------------------------------------------------------- frequency
    def bode(self, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Magnitude (absolute, not dB) and unwrapped phase in degrees at ``f_hz``.

        For a SISO system both arrays have shape (k,); otherwise (k, p, m).
        The phase is unwrapped along the frequency axis starting from the
        principal value at the first frequency (pass increasing ``f_hz``).
        """
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        G = self.frequency_response(2j * np.pi * f)
        mag = np.abs(G)
        phase = np.degrees(np.unwrap(np.angle(G), axis=0))
        if self.is_siso:
            return mag[:, 0, 0], phase[:, 0, 0]
        return mag, phase


def _diag_balance(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, ...]:
    """Diagonal power-of-2 similarity T^-1 A T (Parlett-Reinsch via LAPACK gebal);
    exact in floating point and transfer-function preserving."""
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return (A * sc[None, :]) / sc[:, None], B / sc[:, None], C * sc[None, :]
