"""Non-ideal step forces of a test rig: actuator rise, overshoot, sag (exact input model).

A hydraulic or pneumatic rig does not apply an ideal step.  Its force, as the
load cell sees it, rises in 5-30 ms, overshoots by a few per cent, sags slowly
while the body moves and carries measurement noise.  :class:`ActuatorForce`
models the *true* force on the body as the response of a second-order
actuator to the commanded step plus a linear sag::

    f(t) = F0 [a(t) - sag * t / T]          (t >= 0, f = 0 before)
    a'' + 2 zeta w_a a' + w_a^2 a = w_a^2   (a(0) = a'(0) = 0)

with ``T`` the record length, ``zeta`` from the overshoot
(``overshoot = exp(-pi zeta / sqrt(1 - zeta^2))``; critically damped,
``zeta = 1``, for no overshoot) and ``w_a`` from the 10-90 % rise time.
``rise_time_s = 0`` is the ideal step (``a = 1``).

The force is an autonomous linear system (two actuator states, a constant
and a ramp), so :meth:`ActuatorForce.augment` appends it to the vehicle's
state space: the step tests of :meth:`gqcar.reference.ReferenceVehicle.step_tests`
are then the exact samples of ``z' = A_aug z`` (one ``expm``), not an ODE
integration nor a zero-order hold of the force.

Force *noise* is not part of this model: it is measurement noise of the load
cell, added to the recorded force column only (the body sees the true force;
:func:`with_noise`, ``gqcar simulate --force-noise``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

__all__ = ["ActuatorForce", "IDEAL_STEP", "rise_time_factor", "with_noise"]


def _unit_step(zeta: float, tau: np.ndarray | float) -> np.ndarray:
    """Step response of ``1 / (s^2 + 2 zeta s + 1)`` at normalised time ``tau = w_a t``."""
    tau = np.asarray(tau, dtype=float)
    if zeta >= 1.0:
        if zeta == 1.0:
            return 1.0 - (1.0 + tau) * np.exp(-tau)
        r = math.sqrt(zeta**2 - 1.0)
        p1, p2 = -zeta + r, -zeta - r
        return 1.0 + (p2 * np.exp(p1 * tau) - p1 * np.exp(p2 * tau)) / (p1 - p2)
    wd = math.sqrt(1.0 - zeta**2)
    return 1.0 - np.exp(-zeta * tau) * (np.cos(wd * tau) + zeta / wd * np.sin(wd * tau))


def rise_time_factor(zeta: float) -> float:
    """``w_a * t_r`` of the 10-90 % rise (first crossings) of the second-order step."""

    def crossing(level: float) -> float:
        hi = 1.0
        while _unit_step(zeta, hi) < level:
            hi *= 2.0
        return brentq(lambda x: float(_unit_step(zeta, x)) - level, 0.0, hi, xtol=1e-14)

    return crossing(0.9) - crossing(0.1)


def _zeta_from_overshoot(overshoot: float) -> float:
    if overshoot <= 0.0:
        return 1.0
    lg = math.log(overshoot)
    return -lg / math.sqrt(math.pi**2 + lg**2)


@dataclass(frozen=True)
class ActuatorForce:
    """The true force of a non-ideal step (module docstring), per unit of nominal force.

    Attributes:
        rise_time_s: 10-90 % rise time of the actuator; 0 is an ideal step.
        overshoot: peak overshoot as a fraction of the nominal force (0.05 = 5 %);
            needs ``rise_time_s > 0``.
        sag: force lost linearly over the record, a fraction of the nominal force
            (0.03: the force ends 3 % below its nominal value).
    """

    rise_time_s: float = 0.0
    overshoot: float = 0.0
    sag: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rise_time_s", "overshoot", "sag"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if self.overshoot >= 1.0:
            raise ValueError(f"overshoot is a fraction below 1, got {self.overshoot!r}")
        if self.sag >= 1.0:
            raise ValueError(f"sag is a fraction below 1, got {self.sag!r}")
        if self.overshoot > 0 and self.rise_time_s == 0:
            raise ValueError("an overshoot needs a rise time > 0 (an ideal step has none)")

    @property
    def is_ideal(self) -> bool:
        """An ideal step: no rise, no sag."""
        return self.rise_time_s == 0.0 and self.sag == 0.0

    @property
    def damping_ratio(self) -> float:
        """``zeta`` of the actuator (1 for no overshoot)."""
        return _zeta_from_overshoot(self.overshoot)

    @property
    def natural_frequency_rad_s(self) -> float:
        """``w_a`` of the actuator (inf for an ideal step)."""
        if self.rise_time_s == 0.0:
            return math.inf
        return rise_time_factor(self.damping_ratio) / self.rise_time_s

    def unit_force(self, t_s, duration_s: float) -> np.ndarray:
        """``f(t) / F0`` at times ``t_s >= 0`` (analytic; 0 for ``t < 0``)."""
        t = np.asarray(t_s, dtype=float)
        a = (
            np.ones_like(t)
            if self.rise_time_s == 0.0
            else _unit_step(self.damping_ratio, self.natural_frequency_rad_s * t)
        )
        return np.where(t >= 0, a - self.sag * t / duration_s, 0.0)

    def augment(
        self, A: np.ndarray, b: np.ndarray, duration_s: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Append the force to ``x' = A x + b f`` as autonomous states.

        Returns ``(A_aug, z0, c_f)``: ``z' = A_aug z``, ``z(0) = z0``, ``x = z[:n]`` and
        ``f / F0 = c_f @ z``.  States after ``x``: ``[a, a'/w_a]`` (actuator, scaled
        so that ``A_aug`` stays of the order of ``w_a``; absent for an ideal step),
        then the constant 1 and the ramp ``t / T``.
        """
        n = A.shape[0]
        b = np.asarray(b, dtype=float).reshape(n)
        ideal_rise = self.rise_time_s == 0.0
        na = 0 if ideal_rise else 2
        N = n + na + 2
        Aa = np.zeros((N, N))
        Aa[:n, :n] = A
        i1, ir = n + na, n + na + 1  # constant, ramp
        cf = np.zeros(N)
        if ideal_rise:
            cf[i1] = 1.0
        else:
            w, z = self.natural_frequency_rad_s, self.damping_ratio
            ia, iv = n, n + 1
            Aa[ia, iv] = w  # a' = w (a'/w)
            Aa[iv, ia] = -w  # (a'/w)' = w (1 - a) - 2 zeta w (a'/w)
            Aa[iv, iv] = -2.0 * z * w
            Aa[iv, i1] = w
            cf[ia] = 1.0
        Aa[ir, i1] = 1.0 / duration_s  # (t/T)' = 1/T
        cf[ir] = -self.sag
        Aa[:n, :] += np.outer(b, cf)
        z0 = np.zeros(N)
        z0[i1] = 1.0
        return Aa, z0, cf


IDEAL_STEP = ActuatorForce()
"""The ideal step force of the paper's tests."""


def with_noise(
    tests,
    *,
    displacement_noise_m: float = 0.0,
    force_noise_N: float = 0.0,
    seed: int = 0,
):
    """The tests as a rig records them: white Gaussian noise on every displacement sample
    and on the force column (measurement noise: the body saw the noise-free force).

    ``tests``: :class:`gqcar.steptests.StepTests` with the per-sample force history.
    The noise of sample 0 is kept (a recording has no noise-free first sample).
    One generator runs over the tests in corner order.  The force noise level is
    passed on as the test's known ``force_noise_N`` (as the CSV reader passes that
    of the pre-trigger samples).
    """
    from gqcar.steptests import StepTest, StepTests

    if not (displacement_noise_m >= 0 and force_noise_N >= 0):
        raise ValueError("noise levels must be >= 0")
    rng = np.random.default_rng(seed)
    out = []
    for t in tests:
        x = np.asarray(t.displacement_m, float)
        f = np.asarray(t.force_N, float)
        out.append(
            StepTest(
                excited=t.excited,
                time_s=t.time_s,
                displacement_m=x + rng.normal(0.0, displacement_noise_m, x.shape),
                force_N=f + rng.normal(0.0, force_noise_N, f.shape),
                source=t.source,
                force_noise_N=force_noise_N if force_noise_N > 0 else None,
            )
        )
    return StepTests(tuple(out))
