"""Diagnostics as data: SolverStatus and FitFlag carry their messages; decisions read members."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_expfit_synth import synth

import expfit
from expfit import FitFlag, ResidualPairs, SolverStatus
from expfit.order import order_verdict


def test_solver_status_members_carry_messages_and_parse():
    assert SolverStatus.FTOL.converged and not SolverStatus.MAX_ITERATIONS.converged
    assert SolverStatus.NONFINITE.message.startswith("failed")
    assert SolverStatus.parse("XTOL") is SolverStatus.XTOL
    assert SolverStatus.parse(4) is SolverStatus.EXACT_FIT  # format-1 integer codes
    with pytest.raises(ValueError, match="unknown solver status 'DONE'"):
        SolverStatus.parse("DONE")


def test_fit_status_and_flags_are_members():
    t, Y = synth(seed=12)
    f = expfit.fit(t, Y, 3)
    # noise-free data: the Appendix B start is already at round-off (cost ~1e-26 on
    # unit-RMS data), so the first step is below xtol; EXACT_FIT needs cost <= 1e-30 n
    assert f.status is SolverStatus.XTOL and f.solver["status"] == "XTOL"
    assert f.status.converged and f.solver["initial_cost"] < 1e-20
    assert f.flags == frozenset() and f.admissible
    noisy = Y + 0.01 * np.random.default_rng(0).normal(size=Y.shape)
    start = (np.array([2.0, 5.0, 3.5]), np.array([12.0, 16.0, 18.0]))
    capped = expfit.fit(
        t, noisy, 3, initial=start, solver=expfit.LevenbergMarquardt(max_iterations=1)
    )
    assert capped.status is SolverStatus.MAX_ITERATIONS
    assert FitFlag.NOT_CONVERGED in capped.flags and not capped.admissible


def test_admissibility_reads_flags_not_texts():
    t, Y = synth(seed=12)
    f = expfit.fit(t, Y, 3)
    reworded = dataclasses.replace(f, warnings=("rank-deficient Jacobian, did not converge",))
    assert order_verdict(reworded) == (True, None) and reworded.admissible
    flagged = dataclasses.replace(f, flags=frozenset({FitFlag.COINCIDENT_PAIRS}), warnings=())
    assert not flagged.admissible
    assert order_verdict(flagged) == (False, FitFlag.COINCIDENT_PAIRS)
    # residual pairs admitted: a bound flag alone no longer rejects a determined fit,
    # any other disqualifying flag still does
    bound = dataclasses.replace(f, flags=frozenset({FitFlag.OMEGA_AT_NYQUIST}), warnings=())
    assert order_verdict(bound) == (False, FitFlag.OMEGA_AT_NYQUIST)
    assert order_verdict(bound, ResidualPairs.ADMIT) == (True, None)
    assert order_verdict(flagged, ResidualPairs.ADMIT) == (False, FitFlag.COINCIDENT_PAIRS)
    assert {flag.value for flag in FitFlag} >= {"decay_unresolved", "rank_deficient"}
    assert not FitFlag.POOR_FIT.disqualifying and FitFlag.DECAY_UNRESOLVED.disqualifying
    assert np.all([isinstance(flag.summary, str) for flag in FitFlag])
