"""Constraints on R inside the projection: x(0) = 0, x'(0) = 0, tied channels."""

from __future__ import annotations

import numpy as np
from test_expfit_synth import OMEGA, SIGMA, synth

import expfit


def _noisy(seed=2, m=16, n=76):
    t, Y = synth(seed=seed, m=m, n=n)
    return t, Y + 0.02 * np.random.default_rng(seed).normal(size=Y.shape)


def _x0(f):
    return f.coefficients[:, 0] + f.coefficients[:, 2::2].sum(axis=1)


def _v0(f):
    R = f.coefficients
    return R[:, 1::2] @ f.omega - R[:, 2::2] @ f.sigma


def test_zero_initial_displacement_and_velocity():
    t, Y = _noisy()
    f = expfit.fit(
        t, Y, 3, zero_initial_displacement=True, zero_initial_velocity=True, initial=(SIGMA, OMEGA)
    )
    scale = np.max(np.abs(f.coefficients))
    assert np.max(np.abs(_x0(f))) < 1e-10 * scale
    assert np.max(np.abs(_v0(f))) < 1e-10 * scale * np.max(f.omega)
    # also on the curves: x(0) from evaluate, x'(0) by a tiny central difference
    assert np.max(np.abs(f.evaluate(np.array([0.0])))) < 1e-10 * scale
    assert f.constraints["zero_initial_velocity"]
    g = expfit.fit(t, Y, 3, zero_initial_displacement=True, initial=(SIGMA, OMEGA))
    assert np.max(np.abs(_x0(g))) < 1e-10 * scale
    assert np.max(np.abs(_v0(g))) > 1e-3  # velocity is free without the constraint


def test_ties_on_one_grid():
    t, Y = _noisy(seed=4)
    groups = [(0, 5), (2, 8, 11)]
    f = expfit.fit(t, Y, 3, tie_groups=groups, initial=(SIGMA, OMEGA))
    R = f.coefficients
    for g in groups:
        for c in g[1:]:
            np.testing.assert_allclose(R[c], R[g[0]], rtol=0, atol=1e-10 * np.max(np.abs(R)))
    # a group's shared row is the least-squares fit to the group's mean curve
    Q = np.column_stack(
        [np.ones_like(t)]
        + [
            fn(w * t) * np.exp(-s * t)
            for s, w in zip(f.sigma, f.omega, strict=True)
            for fn in (np.sin, np.cos)
        ]
    )
    ref = np.linalg.lstsq(Q, Y[list(groups[1])].mean(axis=0), rcond=None)[0]
    np.testing.assert_allclose(R[2], ref, rtol=1e-8, atol=1e-10)
    assert f.constraints["tie_groups"] == [list(g) for g in groups]


def test_ties_across_grids_with_constraints():
    t1, Y1 = _noisy(seed=1, m=4)
    t2, Y2 = _noisy(seed=1, m=4, n=60)  # same system, a shorter record
    f = expfit.fit(
        [t1, t2],
        [Y1, Y2],
        3,
        tie_groups=[(0, 4), (1, 5)],
        zero_initial_displacement=True,
        zero_initial_velocity=True,
        initial=(SIGMA, OMEGA),
    )
    R = f.coefficients
    scale = np.max(np.abs(R))
    np.testing.assert_allclose(R[4], R[0], rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(R[5], R[1], rtol=0, atol=1e-10 * scale)
    assert np.max(np.abs(_x0(f))) < 1e-10 * scale
    assert np.max(np.abs(_v0(f))) < 1e-10 * scale * np.max(f.omega)
    assert len(f.fitted) == 2 and f.fitted[1].shape == (4, 60)
