"""Step-test container: the 16 (or 8) recorded step-force responses and their forces.

A :class:`StepTest` is one test: a force applied at one body point
(``excited``) from ``time_s = 0`` on, recorded sample by sample, and the
vertical displacement of all four body points B1..B4, offsets removed, in SI
units.  The recorded force history is the input of the fit (a real
actuator's rise, overshoot, sag and noise are modelled, not rejected); an
ideal step is the special case of a constant force.  :class:`StepTests` is
the set of tests of one vehicle, each on its own uniform time grid, with the
notes the reader made.

What counts as a step force (:func:`analyse_force`)
----------------------------------------------------
All thresholds are fractions of the step or multiples of the force noise
``sigma``; the noise is the larger of the value given (the reader passes the
standard deviation of the pre-trigger samples) and a robust estimate from the
force itself, ``1.4826 * MAD(second differences) / sqrt(6)`` (second
differences of white noise have variance ``6 sigma^2``; a smooth rise, sag or
overshoot hardly changes their median).  ``Z_NOISE = 6`` noise standard
deviations is "beyond noise" (a false alarm per Gaussian sample of 2e-9).

A force is rejected, with a :class:`ForceProblem`, when it

* is exactly zero (``ZERO``), or never leaves its noise: largest ``|f|`` at most
  ``MIN_STEP_TO_NOISE = 10`` noise standard deviations (``NEVER_RISES``);
* changes sign after the step: a sample beyond ``max(SIGN_FRACTION = 5 %,
  Z_NOISE sigma)`` on the far side of zero (``SIGN_CHANGE``);
* drops out: after reaching 90 % of the step, a sample below
  ``DROP_FRACTION = 20 %`` of it, or a second half of the record whose median is
  that low (``DROPS_OUT``);
* steps twice: after the rise, the force (median of 5 samples, which ignores
  single-sample spikes) leaves the straight line fitted to it (the sag) by more
  than ``max(SECOND_STEP_FRACTION = 10 %, Z_NOISE * 0.6 sigma)`` of the step
  (0.6 sigma: the noise left after a 5-sample median); or, for a force still
  rising at mid-record, half of its rise lies on one plateau 10 % of the step
  wide (``SECOND_STEP``);
* does not settle: the settled part (below) starts after half the record
  (``NOT_SETTLED``).

The step's sign is that of the first sample beyond half the largest ``|f|``;
a downward step is a step.  Rise: ``t90`` is the first sample at or above 90 % of the level,
``t10`` the 10 % crossing just before it (the last one, so that noise before the
rise does not count), both interpolated linearly between samples; a force at
90 % from the first sample has rise time 0.  The settled part starts at
``t90 + SETTLE_RISE_FACTOR * (t90 - t10)`` with ``SETTLE_RISE_FACTOR = 3`` (a
second-order actuator loop with up to 10 % overshoot has rung down to well
under 1 % of the step by then).  A straight line fitted to the settled part
(least squares) is the sag model: the level of the rise and of the overshoot
is that line at the time of the sample (pass 2; pass 1 uses the median of the
record's second half), the drift is the line's change over the whole record
relative to its value at ``t = 0``, the overshoot is the largest value of the
force relative to the line between ``t10`` and the settled part, refined by a
least-squares parabola through the samples of its lobe (:func:`_peak`; so
that noise does not bias a single-sample maximum).  The nominal step
:attr:`StepTest.step_force_N` is the median of the settled part.  The force is
an ideal step when every sample is within ``Z_NOISE`` noise standard deviations
(and 1e-9 relative) of the nominal step.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from gqcar.corners import CORNERS
from gqcar.errors import InputNote

__all__ = [
    "INPUT_MODELS",
    "SETTLED_FORCE_MODELS",
    "ForceDefect",
    "ForceProblem",
    "ForceStats",
    "StepTest",
    "StepTests",
    "analyse_force",
    "fit_input_history",
    "force_noise_N",
    "line_start",
]

INPUT_MODELS = ("measured", "step")
"""How a fit models each test's force (``gqcar.identify.fit_step_tests(input=...)``,
``gqcar fit --input``): the recorded force history, or an ideal step of the nominal force."""

SETTLED_FORCE_MODELS = ("trend", "samples")
"""How a measured input models the settled part of the force (:func:`fit_input_history`)."""

Z_NOISE = 6.0
MIN_STEP_TO_NOISE = 10.0
SIGN_FRACTION = 0.05
DROP_FRACTION = 0.2
SECOND_STEP_FRACTION = 0.1
SETTLE_RISE_FACTOR = 3.0
SETTLE_MAX_FRACTION = 0.5
PLATEAU_BAND = 0.1
PLATEAU_FRACTION = 0.5
_MEDIAN_NOISE = 0.6  # std of a 5-sample median of Gaussian noise, per noise std (0.54 exact)
_MAD_TO_STD = 1.4826


class ForceProblem(enum.Enum):
    """Why a force history is not a step force; each member carries its short description."""

    ZERO = "the force is zero at every sample"
    NEVER_RISES = "the force never rises above its noise"
    SIGN_CHANGE = "the force changes sign after the step"
    DROPS_OUT = "the force drops out"
    SECOND_STEP = "the force shows a second step"
    NOT_SETTLED = "the force does not settle"

    def __init__(self, summary: str) -> None:
        self.summary = summary


@dataclass(frozen=True)
class ForceDefect:
    """A force history that is not a step force: the problem, where, and the numbers.

    ``index`` is the sample (of the force given, 0 = the step instant) the
    problem is seen at; ``value_N`` the force there; ``step_N`` the step it is
    compared with; ``other_N`` a second level where one applies (the level after a
    second step), ``noise_N`` the noise standard deviation used.
    """

    problem: ForceProblem
    index: int
    value_N: float
    step_N: float
    noise_N: float
    other_N: float = math.nan
    other_index: int = -1

    def describe(self, row=None) -> str:
        """One line: what is wrong and what to do.

        ``row(index)`` names a sample in the message (default ``"sample k"``).
        """
        where = row if row is not None else (lambda k: f"sample {k}")
        p, v, s = self.problem, self.value_N, self.step_N
        if p is ForceProblem.ZERO:
            return (
                f"{p.summary} (after the offset is removed): check that force_N is the "
                "applied force and that the step is in this record"
            )
        if p is ForceProblem.NEVER_RISES:
            return (
                f"{p.summary}: the largest |force| is {abs(v):.4g} N at {where(self.index)}, "
                f"the noise {self.noise_N:.3g} N rms (a step must exceed {MIN_STEP_TO_NOISE:g} "
                "times the noise): check that force_N is the applied force and the step is in "
                "this record"
            )
        if p is ForceProblem.SIGN_CHANGE:
            return (
                f"{p.summary}: {v:.4g} N at {where(self.index)} while the step is {s:+.4g} N: "
                "check the sign and the offset of the force sensor"
            )
        if p is ForceProblem.DROPS_OUT:
            return (
                f"{p.summary}: it reaches {s:.4g} N, then falls to {v:.4g} N at "
                f"{where(self.index)} (below {100 * DROP_FRACTION:g} % of the step): the actuator "
                f"let go; record the test again, or end the record before {where(self.index)}"
            )
        if p is ForceProblem.SECOND_STEP:
            return (
                f"{p.summary}: it changes from {v:.4g} N to {self.other_N:.4g} N around "
                f"{where(self.other_index)}: a test is one step; end the record before the "
                "second step, or give it as a test of its own"
            )
        return (
            f"{p.summary}: it reaches 90 % of its final {s:.4g} N only at "
            f"{where(self.index)}, after more than half the record: record for longer after "
            "the step, or check that force_N is a step"
        )


@dataclass(frozen=True)
class ForceStats:
    """What the recorded force of one test looks like (see the module docstring).

    Attributes:
        step_N: nominal step, the median of the settled part (signed).
        rise_time_s: 10-90 % rise time (0 for a force at the step from the first sample).
        overshoot_pct: largest excess over the settled trend during the rise, % of it (>= 0).
        drift_pct: change of the settled trend over the record, % of its value at the
            step (negative: the force sags).
        noise_N: standard deviation of the force noise used for the checks.
        delay_s: time from the step instant to the 10 % crossing (dead time plus
            the start of the rise).
        settled_from_s: start of the settled part (time since the step).
        is_ideal: every sample within the noise of ``step_N``.
    """

    step_N: float
    rise_time_s: float
    overshoot_pct: float
    drift_pct: float
    noise_N: float
    delay_s: float
    settled_from_s: float
    is_ideal: bool

    def to_dict(self) -> dict:
        """Plain JSON-ready values, units in the keys."""
        return {
            "step_N": self.step_N,
            "rise_time_s": self.rise_time_s,
            "overshoot_pct": self.overshoot_pct,
            "drift_pct": self.drift_pct,
            "noise_N": self.noise_N,
            "delay_s": self.delay_s,
            "settled_from_s": self.settled_from_s,
            "ideal_step": self.is_ideal,
        }


# --------------------------------------------------------------------------- analysis


def force_noise_N(force_N: np.ndarray) -> float:
    """Robust noise standard deviation from second differences (module docstring)."""
    f = np.asarray(force_N, dtype=float)
    if f.size < 5:
        return 0.0
    d2 = f[2:] - 2.0 * f[1:-1] + f[:-2]
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return _MAD_TO_STD * mad / math.sqrt(6.0)


def median5(x: np.ndarray) -> np.ndarray:
    """Running median of 5 samples (3 near the ends, none for fewer than 5 samples)."""
    x = np.asarray(x, dtype=float)
    if x.size < 5:
        return x.copy()
    win = np.lib.stride_tricks.sliding_window_view(x, 5)
    out = x.copy()
    out[2:-2] = np.median(win, axis=1)
    out[1] = np.median(x[:3])
    out[-2] = np.median(x[-3:])
    return out


def _crossing(t: np.ndarray, g: np.ndarray, k: int, level: float) -> float:
    """Time at which ``g`` reaches ``level`` between samples ``k - 1`` and ``k`` (linear)."""
    if k == 0:
        return float(t[0])
    g0, g1 = g[k - 1], g[k]
    return float(t[k - 1] + (level - g0) / (g1 - g0) * (t[k] - t[k - 1]))


def _rise(t: np.ndarray, g: np.ndarray) -> tuple[int, int, float, float]:
    """Indices and times of the 10 % and 90 % crossings of the normalised force ``g``."""
    k90 = int(np.flatnonzero(g >= 0.9)[0])
    below = np.flatnonzero(g[:k90] < 0.1)
    k10 = int(below[-1]) + 1 if below.size else 0
    return k10, k90, _crossing(t, g, k10, 0.1), _crossing(t, g, k90, 0.9)


def _line(t: np.ndarray, f: np.ndarray) -> tuple[float, float, float]:
    """Least-squares line ``a + b (t - tm)`` through ``(t, f)``: returns ``(a, b, tm)``."""
    tm = float(t.mean())
    if t.size < 2:
        return float(f.mean()), 0.0, tm
    A = np.stack([np.ones_like(t), t - tm], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, f, rcond=None)
    return float(a), float(b), tm


def _plateau(g: np.ndarray) -> tuple[int, float] | None:
    """The last sample and level of a plateau holding half of the rise ``g`` (or None)."""
    m = median5(g)
    inner = np.flatnonzero((m > 0.15) & (m < 0.85))
    if inner.size < 3:
        return None
    vals = np.sort(m[inner])
    count = np.searchsorted(vals, vals + PLATEAU_BAND, side="right") - np.arange(vals.size)
    j = int(np.argmax(count))
    if count[j] < max(3, PLATEAU_FRACTION * g.size):
        return None
    lo, hi = vals[j], vals[j] + PLATEAU_BAND
    on = np.flatnonzero((m >= lo) & (m <= hi))
    return int(on[-1]), float(np.median(m[on]))


def _peak(g: np.ndarray, lo: int, hi: int, nu: float) -> float:
    """Largest value of ``g[lo:hi+1]`` (normalised force), refined by a least-squares parabola.

    The parabola is fitted to the raw samples of the lobe around the largest
    5-sample median, where that exceeds 1 by more than 3 noise standard
    deviations (otherwise the median itself is the peak): the contiguous
    samples whose median exceeds 1 by at least 70 % of the peak's excess (for
    a damped oscillation, the central half of the half period, where a
    parabola is within a few per cent of the excess),
    at least the sample and its two neighbours.  Averaging over the lobe keeps
    the noise from biasing the maximum of a single sample upwards.
    """
    m = median5(g)
    kp = lo + int(np.argmax(m[lo : hi + 1]))
    excess = m[kp] - 1.0
    if excess <= 3.0 * nu:  # no lobe above the noise: nothing to refine
        return float(m[kp])
    a, b = kp, kp + 1
    while a > 0 and m[a - 1] - 1.0 >= 0.7 * excess:
        a -= 1
    while b < g.size and m[b] - 1.0 >= 0.7 * excess:
        b += 1
    a, b = min(a, kp - 1), max(b, kp + 2)
    if a < 0 or b > g.size:
        return float(m[kp])
    x = np.arange(a, b, dtype=float) - kp
    A = np.stack([np.ones_like(x), x, x * x], axis=1)
    (c0, c1, c2), *_ = np.linalg.lstsq(A, g[a:b], rcond=None)
    if c2 >= 0:
        return float(m[kp])
    xv = -c1 / (2 * c2)
    if not x[0] <= xv <= x[-1]:
        return float(m[kp])
    return float(c0 + c1 * xv + c2 * xv * xv)


def analyse_force(
    time_s: np.ndarray, force_N: np.ndarray, noise_N: float | None = None
) -> tuple[ForceStats | None, ForceDefect | None]:
    """Check that a force history is a step force, and describe it.

    Args:
        time_s: (n,) uniform sample times, the step at ``time_s[0]``.
        force_N: (n,) force, offset removed (about 0 before the step).
        noise_N: known noise standard deviation (e.g. of the pre-trigger samples);
            the larger of it and the estimate from ``force_N`` is used.

    Returns:
        ``(stats, None)`` for a step force, ``(None, defect)`` otherwise; the
        rules and thresholds are in the module docstring.
    """
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_N, dtype=float)
    n = f.size
    sigma = max(force_noise_N(f), float(noise_N or 0.0))

    def defect(problem, k, value, step, **kw):
        return None, ForceDefect(problem, int(k), float(value), float(step), sigma, **kw)

    k_max = int(np.argmax(np.abs(f)))
    f_max = abs(float(f[k_max]))
    if f_max == 0.0:
        return defect(ForceProblem.ZERO, 0, 0.0, 0.0)
    if f_max <= MIN_STEP_TO_NOISE * sigma:
        return defect(ForceProblem.NEVER_RISES, k_max, f[k_max], 0.0)
    # The step's direction is that of the first large excursion (not of the end of the
    # record, which may have dropped out or changed sign).
    s = math.copysign(1.0, f[int(np.flatnonzero(np.abs(f) >= 0.5 * f_max)[0])])
    level0 = float(np.median(f[n // 2 :]))
    if s * level0 <= max(DROP_FRACTION * f_max, MIN_STEP_TO_NOISE * sigma):
        k_top = int(np.flatnonzero(s * f >= 0.5 * f_max)[0])
        sign_tol = max(SIGN_FRACTION * f_max, Z_NOISE * sigma)
        neg = np.flatnonzero(s * f[k_top:] < -sign_tol)
        if s * level0 < -sign_tol and neg.size:
            k = k_top + int(neg[0])
            return defect(ForceProblem.SIGN_CHANGE, k, f[k], s * f_max)
        low = np.flatnonzero(s * f[k_top:] < DROP_FRACTION * f_max)
        k = k_top + int(low[0]) if low.size else n - 1
        return defect(ForceProblem.DROPS_OUT, k, f[k], s * f_max)
    step0 = abs(level0)
    nu = sigma / step0
    g = s * f / step0
    neg = np.flatnonzero(g < -max(Z_NOISE * nu, SIGN_FRACTION))
    if neg.size:
        return defect(ForceProblem.SIGN_CHANGE, neg[0], f[neg[0]], level0)

    dt = float(t[-1] - t[0]) / (n - 1)
    settle_limit = t[0] + SETTLE_MAX_FRACTION * (t[-1] - t[0])
    trend = np.full(n, level0)
    for _ in range(2):  # pass 1: level = median of the second half; pass 2: the settled trend
        g = f / trend
        k10, k90, t10, t90 = _rise(t, g)
        rise = t90 - t10
        t_settle = t90 + SETTLE_RISE_FACTOR * rise
        if t_settle > settle_limit + 1e-9 * dt:
            plateau = _plateau(g[k10:k90])
            if plateau is not None:
                k_end, level = plateau
                return defect(
                    ForceProblem.SECOND_STEP,
                    k10,
                    level * trend[k10 + k_end],
                    level0,
                    other_N=float(np.median(f[k90:])),
                    other_index=k10 + k_end + 1,
                )
            return defect(ForceProblem.NOT_SETTLED, k90, f[k90], level0)
        drop = np.flatnonzero(s * f[k90:] < DROP_FRACTION * step0)
        if drop.size:
            k = k90 + int(drop[0])
            return defect(ForceProblem.DROPS_OUT, k, f[k], level0)
        k_s = int(np.searchsorted(t, t_settle - 1e-9 * dt))
        a, b, tm = _line(t[k_s:], f[k_s:])
        trend = a + b * (t - tm)
        if np.any(s * trend < DROP_FRACTION * step0):  # the sag line crosses "dropped out"
            k = int(np.flatnonzero(s * trend < DROP_FRACTION * step0)[0])
            return defect(ForceProblem.DROPS_OUT, k, trend[k], level0)

    step = float(np.median(f[k_s:]))
    settled = median5(s * f[k_s:] / step0)
    off = np.abs(settled - s * trend[k_s:] / step0)
    tol = max(SECOND_STEP_FRACTION, Z_NOISE * _MEDIAN_NOISE * nu)
    bad = np.flatnonzero(off > tol)
    if bad.size:
        w = max(1, int(round(rise / dt)) if dt > 0 else 1)
        jumps = np.abs(settled[w:] - settled[:-w]) if settled.size > w else np.zeros(1)
        j = int(np.argmax(jumps)) + (w + 1) // 2
        j = min(j, settled.size - 1)
        before = float(np.median(f[k_s : k_s + max(j, 1)]))
        after = float(np.median(f[k_s + j :]))
        return defect(
            ForceProblem.SECOND_STEP, k_s + bad[0], before, step, other_N=after, other_index=k_s + j
        )

    g = f / trend
    peak = _peak(g, k10, max(k10, k_s), nu)
    tol_ideal = max(Z_NOISE * sigma, 1e-9 * abs(step))
    stats = ForceStats(
        step_N=step,
        rise_time_s=float(rise),
        overshoot_pct=max(0.0, 100.0 * (peak - 1.0)),
        drift_pct=float(100.0 * (trend[-1] - trend[0]) / trend[0]),
        noise_N=sigma,
        delay_s=float(t10 - t[0]),
        settled_from_s=float(t[k_s] - t[0]),
        is_ideal=bool(np.max(np.abs(f - step)) <= tol_ideal),
    )
    return stats, None


# --------------------------------------------------------------------------- containers


def _frozen(x, dtype=float) -> np.ndarray:
    a = np.array(x, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class StepTest:
    """One step-force test; arrays are read-only copies.

    Attributes:
        excited: corner where the force acts (``"FL"``, ``"FR"``, ``"RL"``, ``"RR"``).
        time_s: (n,) sample times, uniform, ``time_s[0] == 0`` (the step instant).
        displacement_m: (4, n) displacement of FL, FR, RL, RR in metres, static
            offset removed.
        force_N: (n,) applied force in newtons per sample, pre-trigger offset
            removed.  A number is taken as an ideal step of that size (a constant
            force).
        source: where the data came from (file name, or a description).
        force_noise_N: noise standard deviation of the force known from elsewhere
            (the reader gives that of the pre-trigger samples); None: estimated
            from ``force_N`` alone.

    Raises:
        ValueError: inconsistent shapes, non-finite values, an unknown corner, or
            a force that is not a step force (:class:`ForceProblem`).
    """

    excited: str
    time_s: np.ndarray
    displacement_m: np.ndarray
    force_N: np.ndarray
    source: str = ""
    force_noise_N: float | None = None
    _stats: ForceStats = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.excited not in CORNERS:
            raise ValueError(f"excited must be one of {', '.join(CORNERS)}, got {self.excited!r}")
        t = _frozen(self.time_s)
        y = _frozen(self.displacement_m)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"time_s must be 1-D with at least 2 samples, got shape {t.shape}")
        force = np.asarray(self.force_N, dtype=float)
        if force.ndim == 0:
            force = np.full(t.shape, float(force))
        force = _frozen(force)
        if y.shape != (4, t.size):
            raise ValueError(f"displacement_m must have shape (4, {t.size}), got {y.shape}")
        if force.shape != t.shape:
            raise ValueError(f"force_N must have shape ({t.size},), got {force.shape}")
        for name, a in (("time_s", t), ("displacement_m", y), ("force_N", force)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} of test {self.excited} is not finite everywhere")
        stats, problem = analyse_force(t, force, self.force_noise_N)
        if problem is not None:
            label = f"{self.source}: " if self.source else ""
            raise ValueError(f"{label}test {self.excited}: {problem.describe()}")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "displacement_m", y)
        object.__setattr__(self, "force_N", force)
        object.__setattr__(self, "_stats", stats)

    @property
    def step_force_N(self) -> float:
        """Nominal step size, N: the median of the settled force (signed)."""
        return self._stats.step_N

    @property
    def force_stats(self) -> ForceStats:
        """Rise time, overshoot, drift and noise of the recorded force."""
        return self._stats

    @property
    def is_ideal_step(self) -> bool:
        """True when the force is constant to within its noise from the first sample."""
        return self._stats.is_ideal

    @property
    def rise_resolved(self) -> bool:
        """False when the force passes from under 10 % to over 90 % of the step between
        two consecutive samples (an ideal step counts as resolved: it is modelled as one).

        The samples then do not say when inside that interval the force rose.  A
        timing error ``d`` of the input rotates every residue by ``e^{-p d}``, which the
        residues absorb, so the poles stay right but the receptance near a mode of
        ``omega`` errs by about ``omega d``: up to ``omega dt / 2`` where the first-order
        hold's ramp (a step at the interval's middle) is kept, ``omega dt / 3`` for a
        rise inside the first interval (:attr:`rises_in_first_interval`).
        """
        if self.is_ideal_step:
            return True
        g = np.asarray(self.force_N, float) / self.step_force_N
        k90 = int(np.flatnonzero(g >= 0.9)[0])
        return bool(np.any(g[:k90] > 0.1))

    @property
    def rises_in_first_interval(self) -> bool:
        """True when the whole 10-90 % rise lies in ``(0, dt)``: under 10 % of the step
        at the step instant ``time_s = 0``, over 90 % one sample later.

        Then the rise is known to *start* at the first sample (the step instant) and to
        end before the second, and :func:`fit_input_history` places its effective time
        at ``FIRST_INTERVAL_RISE_FRACTION * dt`` instead of the hold's ``dt / 2``.
        """
        if self.is_ideal_step or self.time_s.size < 2:
            return False
        g = np.asarray(self.force_N, float) / self.step_force_N
        return bool(g[0] < 0.1 and g[1] >= 0.9)

    @property
    def receptance_m_per_N(self) -> np.ndarray:
        """(4, n) displacement per newton of nominal step force (exact only for an ideal step)."""
        return self.displacement_m / self.step_force_N

    @property
    def dt_s(self) -> float:
        """Sample interval, s."""
        return float(self.time_s[-1] - self.time_s[0]) / (self.time_s.size - 1)


@dataclass(frozen=True, eq=False)
class StepTests:
    """The step tests of one vehicle: all four corners, or FL and RL only.

    Attributes:
        tests: the tests, sorted into corner order FL, FR, RL, RR.
        notes: what the reader accepted but wants to tell (extra columns ignored,
            a units row skipped, a file skipped, a time shift); typed
            :class:`~gqcar.errors.InputNote`, printed by the command line.
    """

    tests: tuple[StepTest, ...]
    notes: tuple[InputNote, ...] = ()

    def __post_init__(self) -> None:
        names = [t.excited for t in self.tests]
        if len(set(names)) != len(names):
            raise ValueError(f"a test is given twice: {names}")
        order = sorted(self.tests, key=lambda t: CORNERS.index(t.excited))
        object.__setattr__(self, "tests", tuple(order))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def excited(self) -> tuple[str, ...]:
        return tuple(t.excited for t in self.tests)

    @property
    def is_half(self) -> bool:
        """True when only FL and RL are given (the paper's section 9)."""
        return self.excited == ("FL", "RL")

    @property
    def all_ideal(self) -> bool:
        """True when every test's force is an ideal step (to within its noise)."""
        return all(t.is_ideal_step for t in self.tests)

    def __getitem__(self, corner: str) -> StepTest:
        for t in self.tests:
            if t.excited == corner:
                return t
        raise KeyError(corner)

    def __iter__(self):
        return iter(self.tests)

    def __len__(self) -> int:
        return len(self.tests)


LINE_ALPHA = 1e-3
"""False-alarm probability (over all windows of one test) of the whiteness test that
decides where the settled force's straight line replaces the samples (:func:`line_start`)."""
LINE_WINDOW_MIN = 10
"""Fewest samples per window of that test (and the fewest settled samples a line needs)."""
_LINE_PASSES = 8


def line_start(test: StepTest) -> int:
    """First sample from which the settled force is its straight line to within the noise.

    The reader's settled part (``settled_from_s``, three rise times after the 90 %
    crossing) is a rule of thumb; an actuator with 10 % overshoot (zeta = 0.59) still
    rings at about 1 % of the step there, three times the 0.3 % of a good load cell,
    and a line fed from that point would feed the fit a smooth, coloured input error
    at the actuator's frequency instead of white noise.  So the line's start is
    tested, not assumed: the residual of the force about the least-squares line
    through ``f[k:]`` is cut into windows of ``W = max(LINE_WINDOW_MIN,
    ceil(rise / dt))`` samples, and each window's ``sum (r / sigma)^2`` (``sigma``
    the reader's noise, :attr:`ForceStats.noise_N`) is compared with the
    ``1 - LINE_ALPHA / m`` quantile of chi-square with ``W`` degrees of freedom
    (``m`` windows, Bonferroni).  Under white noise about a line every window passes
    with probability ``1 - LINE_ALPHA``; a window that fails holds structure the
    line does not explain (ringing, a curved sag), so the line starts after the last
    failing window and is refitted, until every window passes.  What the line then
    leaves out is below what one window can tell from the noise (an rms bias of
    about ``sigma (2 z^2 / W)^(1/4)``, under the samples' own ``sigma``), so the line
    is the smaller input error of the two there.  Returns ``n`` (no line: the
    samples throughout) when fewer than ``W`` samples remain, or when the force has no
    noise to average (``sigma = 0``: the samples are exact).
    """
    from scipy.stats import chi2

    f = np.asarray(test.force_N, float)
    t = np.asarray(test.time_s, float) - float(test.time_s[0])
    n = t.size
    st = test.force_stats
    dt = test.dt_s
    k = int(np.searchsorted(t, st.settled_from_s - 1e-9 * dt))
    sigma = st.noise_N
    if not sigma > 0.0:
        return n
    w = max(LINE_WINDOW_MIN, math.ceil(st.rise_time_s / dt - 1e-9))
    for _ in range(_LINE_PASSES):
        m = (n - k) // w
        if m < 1:
            return n
        a, b, tm = _line(t[k:], f[k:])
        z2 = ((f[k : k + m * w] - (a + b * (t[k : k + m * w] - tm))) / sigma) ** 2
        chi = z2.reshape(m, w).sum(axis=1)
        bad = np.flatnonzero(chi > chi2.isf(LINE_ALPHA / m, w))
        if bad.size == 0:
            return k
        k += (int(bad[-1]) + 1) * w
    return n


def fit_input_history(test: StepTest, settled_force: str = "trend") -> np.ndarray:
    """The force history fed to the fit (N): the samples, or with the settled part's line.

    The load cell's noise is measurement noise: the car is driven by the actuator's
    smooth force.  Fed sample by sample into the regressor, that noise is filtered by
    every pole into a coloured error at the body-mode frequencies (errors in the
    variables), which white-noise least squares reads as signal.  With ``"trend"``
    the least-squares line through the settled force replaces the samples from
    :func:`line_start` on (where the force is that line to within its noise, by a
    whiteness test), so the noise enters there only through the line's two
    coefficients; before it (the rise, the actuator's ringing) the samples are used.

    A rise inside the first interval (:attr:`StepTest.rises_in_first_interval`) gets
    the step-instant sample of :func:`first_interval_sample` in either mode: the hold
    between the first two samples then has the area of a rise centred at ``dt / 3``
    (:data:`FIRST_INTERVAL_RISE_FRACTION`), not that of the ramp over the whole
    interval (``dt / 2``).
    """
    f = np.asarray(test.force_N, float).copy()
    if settled_force != "samples":
        t = np.asarray(test.time_s, float) - float(test.time_s[0])
        k = line_start(test)
        if t.size - k >= 3:
            a, b, tm = _line(t[k:], f[k:])
            f[k:] = a + b * (t[k:] - tm)
    if test.rises_in_first_interval:
        f[0] = first_interval_sample(f[1])
    return f


FIRST_INTERVAL_RISE_FRACTION = 1.0 / 3.0
"""Effective time of a rise inside the first sample interval, as a fraction of ``dt``.

A force ``u`` that rises from 0 at the step instant and reaches ``u1`` inside the first
interval drives every mode, to first order in ``p dt``, like an ideal step of ``u1`` at
its area centroid ``c = integral_0^dt (1 - u / u1) dt``; a centroid error ``d`` rotates
every residue by ``e^{-p d}`` (a phase error of about ``omega d`` in the receptance, which
the cost cannot see: the residues absorb it).  The samples fix only that the rise starts
at 0 and has passed 90 % by ``dt``: a rise of a symmetric shape (linear ramp, raised
cosine, S-curve) that ends at ``tau <= dt`` has ``c = tau / 2`` and a concave one (a
first-order lag) less, so ``c`` lies in ``(0, dt / 2]`` (a little more when ``u1`` is
still short of the overshoot peak).  The first-order hold's ramp over the whole interval
takes the slowest end, ``dt / 2``.  ``dt / 3`` keeps the error within about ``dt / 3``
over the whole range; over second-order actuators of 3-7 ms rise and 0-10 % overshoot
sampled at 100 Hz it gives the smallest worst G_11 error of the fractions tried (the
table and its command are in ``data/README.md``).
"""


def first_interval_sample(u1: float) -> float:
    """The step-instant input sample that gives the hold's first interval the area of a
    rise centred at ``FIRST_INTERVAL_RISE_FRACTION * dt`` and ending at ``u1``.

    The hold's area over ``(0, dt)`` is ``dt (u0 + u1) / 2``; that of the rise is
    ``u1 (dt - c)``; equal for ``u0 = u1 (1 - 2 c / dt)`` (``u1 / 3`` for ``c = dt / 3``).
    """
    return float(u1) * (1.0 - 2.0 * FIRST_INTERVAL_RISE_FRACTION)
