"""No hang, ever: repeated fits must finish and give the same answer every time.

The hang of record: on two or more cores, jaxlib 0.10's batched LAPACK kernels
(``jnp.linalg.qr`` over several blocks at once) fan their batch out onto
XLA's CPU worker pool and block until it is done; when every worker is inside
such a call, nothing runs the chunks and the process waits forever with no
CPU use.  ``import expfit`` limits that pool to one thread (``PJRT_NPROC=1``,
see ``expfit._numerics``), with which the kernels run inline.

Each loop below repeats one workload 20 times in this process (the deadlock
is a race at execution time, not at compilation, so repeated executions are
what exercises it) and asserts identical sigma and omega on every repetition
(one XLA thread: the arithmetic is in one fixed order) and agreement with the
synthetic system's known poles.  pytest-timeout (``pyproject.toml``, thread
method) turns a hang into a failure; each test also carries a tighter limit.
The batched-refit and 1,000-variant study loops cost minutes with today's
refit and study code, so they are marked ``stress`` (run with ``-m stress``);
the mixed-time-step, automatic-order and fresh-process loops run in the
default suite.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import expfit

REPEATS = 20
MIXED_DT_S = (0.002, 0.004, 0.006, 0.010)
DURATION_S = 0.8
"""Short recordings keep 20 repetitions cheap; the 0.002 s block (401 samples) still
makes the batched QR over the four blocks large enough for jaxlib to fan it out."""

# A synthetic 4-mode system (damping ratios 0.03-0.15, 4-27 Hz: all resolved at dt = 0.01 s).
F_HZ = np.array([4.0, 9.0, 16.0, 27.0])
ZETA = np.array([0.15, 0.08, 0.05, 0.03])
OMEGA = 2 * np.pi * F_HZ * np.sqrt(1 - ZETA**2)
SIGMA = 2 * np.pi * F_HZ * ZETA
NOISE_REL = 1e-5
"""Gaussian noise std as a fraction of each channel's peak."""
POLE_RTOL = 5e-4
"""Relative error allowed on sigma and omega.  Measured at this noise: 1.3e-5 on sigma
and 9e-7 on omega for the 0.8 s recordings; the 0.4 s ones of the automatic order
hold fewer cycles (error growing about as duration^-1.5, so some 4e-5).  5e-4 leaves
a factor 10 for other machines' rounding and still catches a wrong or swapped pole
(the poles are 25 % or more apart)."""


def step_response(t: np.ndarray, residues: np.ndarray) -> np.ndarray:
    """Exact step response sum_k Re(2 r_k (e^{p_k t} - 1) / p_k), one row per channel.

    Zero at t = 0, a constant plus damped sinusoids: inside both the step
    basis [1, e^-st sin, e^-st cos] and the force-driven model with an ideal step.
    """
    p = -SIGMA + 1j * OMEGA
    g = (np.exp(np.outer(p, t)) - 1.0) / p[:, None]  # (j, n)
    return np.real(2 * residues @ g)


def mixed_blocks(seed: int = 0, duration_s: float = DURATION_S):
    """Four tests, four channels each, sampled at 0.002, 0.004, 0.006 and 0.010 s."""
    rng = np.random.default_rng(seed)
    t_list, Y_list = [], []
    for dt in MIXED_DT_S:
        t = np.arange(round(duration_s / dt) + 1) * dt
        # every mode in every channel, oscillation amplitude |2 r / p| between 0.3 and 1
        r = (0.3 + 0.7 * rng.random((4, 4))) * np.exp(2j * np.pi * rng.random((4, 4)))
        Y = step_response(t, 0.5 * r * np.abs(-SIGMA + 1j * OMEGA))
        Y += NOISE_REL * np.abs(Y).max(axis=1, keepdims=True) * rng.standard_normal(Y.shape)
        t_list.append(t)
        Y_list.append(Y)
    return t_list, Y_list


def assert_poles(sigma, omega):
    np.testing.assert_allclose(omega, OMEGA, rtol=POLE_RTOL)
    np.testing.assert_allclose(sigma, SIGMA, rtol=POLE_RTOL)


def assert_all_identical(runs: list[tuple[np.ndarray, np.ndarray]]):
    first_sigma, first_omega = runs[0]
    for k, (sigma, omega) in enumerate(runs[1:], start=2):
        assert np.array_equal(sigma, first_sigma), f"repetition {k}: sigma differs"
        assert np.array_equal(omega, first_omega), f"repetition {k}: omega differs"


@pytest.mark.timeout(240)
def test_mixed_time_steps_fit_repeats_identically():
    """The reported hang: four tests of different time steps, four pairs.

    Started from given poles: the Appendix B estimate is numpy/SciPy (it cannot
    meet XLA's pool) and is exercised by the automatic-order loop below.
    """
    t, Y = mixed_blocks()
    start = (1.2 * SIGMA, 1.03 * OMEGA)
    runs = []
    for _ in range(REPEATS):
        fit = expfit.fit(t, Y, n_pairs=4, initial=start)
        runs.append((np.asarray(fit.sigma).copy(), np.asarray(fit.omega).copy()))
    assert_poles(*runs[0])
    assert_all_identical(runs)


@pytest.mark.timeout(280)
def test_automatic_order_repeats_identically():
    t, Y = mixed_blocks(seed=1, duration_s=0.4)
    runs, orders = [], set()
    for _ in range(REPEATS):
        fit = expfit.fit(t, Y, n_pairs="auto", max_pairs=5)
        orders.add(len(fit.sigma))
        runs.append((np.asarray(fit.sigma).copy(), np.asarray(fit.omega).copy()))
    assert orders == {4}  # the system has four modes
    assert_poles(*runs[0])
    assert_all_identical(runs)


@pytest.mark.stress
@pytest.mark.timeout(900)
def test_batched_refit_repeats_identically():
    t, Y = mixed_blocks(seed=2)
    t0, Y0 = t[1], Y[1]  # one block: refit_batch works on one time grid
    previous = expfit.fit(t0, Y0, n_pairs=4)
    rng = np.random.default_rng(3)
    scale = NOISE_REL * np.abs(Y0).max(axis=1, keepdims=True)
    Ys = Y0[None] + scale * rng.standard_normal((16,) + Y0.shape)
    runs = []
    for _ in range(REPEATS):
        batch = expfit.refit_batch(previous, t0, Ys)
        runs.append((np.asarray(batch.sigma).copy(), np.asarray(batch.omega).copy()))
    sigma, omega = runs[0]
    assert sigma.shape == (16, 4)
    for d in range(sigma.shape[0]):
        assert_poles(sigma[d], omega[d])
    assert_all_identical(runs)


_REPRO = textwrap.dedent(
    """
    import os, sys
    import expfit  # sets the XLA CPU thread pool size before the backend starts
    import jax, jax.numpy as jnp

    @jax.jit
    def two_batched_qrs(a, b):  # two independent batched QRs in one program
        qa, ra = jnp.linalg.qr(a)
        qb, rb = jnp.linalg.qr(b)
        return qa.sum() + ra.sum() + qb.sum() + rb.sum()

    with expfit.numerics():
        a = jax.random.normal(jax.random.key(0), (16, 400, 9))
        b = a[::-1]
        for i in range(int(sys.argv[1])):
            float(two_batched_qrs(a + i, b - i))
    names = [open(f"/proc/self/task/{t}/comm").read().strip()
             for t in os.listdir("/proc/self/task")]
    print(os.environ.get("PJRT_NPROC"), names.count("tf_XLAEigen"))
    """
)


@pytest.mark.timeout(300)
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_batched_lapack_in_a_fresh_process_cannot_deadlock():
    """The minimal reproducer of the hang, in a process that only imports expfit.

    Without the one-thread pool it parked 2 of 3 runs on 2 cores within 2,000
    calls (after 690 and 1,464; a watchdog saw no CPU use for 15 s); with it,
    none of 9.  Each call takes a few milliseconds on an idle machine.
    """
    env = {k: v for k, v in os.environ.items() if k not in ("PJRT_NPROC", "EXPFIT_KEEP_XLA_FLAGS")}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _REPRO, "1500"],
            env=env,
            capture_output=True,
            text=True,
            timeout=280,
        )
    except subprocess.TimeoutExpired:
        pytest.fail("two batched QRs in one jitted program hung (XLA CPU pool deadlock)")
    assert proc.returncode == 0, proc.stderr[-2000:]
    nproc, workers = proc.stdout.split()
    assert nproc == "1" and int(workers) == 1, proc.stdout


def _study_model():
    spec = importlib.util.spec_from_file_location(
        "_synthetic_car", Path(__file__).with_name("test_receptance.py")
    )
    syn = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(syn)
    return syn.paper_body_model(seed=1)[1]


@pytest.mark.stress
@pytest.mark.timeout(900)
def test_thousand_variant_study_repeats_identically():
    from gqcar.params import paper_baseline
    from gqcar.study import run_study

    model = _study_model()
    vals = np.linspace(15.0, 40.0, 999)
    key = "suspension.stiffness_N_per_mm.front"
    first = None
    for k in range(REPEATS):
        res = run_study(model, paper_baseline(), [(key, vals)])
        assert len(res) == 1000
        got = (np.asarray(res.dc_gain).copy(), np.asarray(res.wheel_hop_hz).copy())
        if first is None:
            first = got
            assert np.all(np.isfinite(first[0])) and np.all(np.isfinite(first[1]))
        else:
            assert np.array_equal(got[0], first[0]), f"repetition {k + 1}: dc_gain differs"
            assert np.array_equal(got[1], first[1]), f"repetition {k + 1}: wheel hop differs"
