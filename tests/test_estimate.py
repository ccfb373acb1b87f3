"""Tests for expfit.estimate (paper Appendix B, eq. 28-31)."""

from __future__ import annotations

import numpy as np
import pytest

from expfit.estimate import InitialEstimate, initial_estimate

# Three well separated, paper-like pairs (rad/s); truth ordered by omega.
SIGMA3 = np.array([1.5, 2.5, 4.0])
OMEGA3 = np.array([8.0, 15.0, 25.0])


def synth(
    t: np.ndarray,
    sigma: np.ndarray,
    omega: np.ndarray,
    m: int,
    seed: int,
    amp: np.ndarray | None = None,
) -> np.ndarray:
    """(m, n) data of the expfit model with random R's (constants included)."""
    rng = np.random.default_rng(seed)
    amp = np.ones(sigma.shape) if amp is None else amp
    y = rng.normal(size=(m, 1)) * np.ones_like(t)
    for s, w, a in zip(sigma, omega, amp, strict=True):
        r_sin, r_cos = a * rng.normal(size=(m, 1)), a * rng.normal(size=(m, 1))
        y = y + np.exp(-s * t) * (r_sin * np.sin(w * t) + r_cos * np.cos(w * t))
    return y


def assert_poles(est: InitialEstimate, sigma: np.ndarray, omega: np.ndarray, rtol: float) -> None:
    order = np.argsort(omega)
    assert est.sigma.shape == sigma.shape, est.warnings
    np.testing.assert_allclose(est.omega, omega[order], rtol=rtol)
    np.testing.assert_allclose(est.sigma, sigma[order], rtol=rtol)


def era_eigenvalues(y: np.ndarray, order: int, rows: int) -> np.ndarray:
    """ERA / Ho-Kalman, independent of the module under test.

    The increments h_k = x_{k+1} - x_k are the Markov parameters C A^k B of a
    free response (outputs = channels, stacked in the rows of the block
    Hankel matrix, unlike the module, which puts channels in columns).
    """
    h = np.diff(y, axis=1)  # (m, N)
    m, n_h = h.shape
    cols = n_h - rows
    h0 = np.vstack([h[:, i : i + cols] for i in range(rows)])  # (m rows, cols)
    h1 = np.vstack([h[:, i + 1 : i + 1 + cols] for i in range(rows)])
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    u, s, v = u[:, :order], s[:order], vt[:order].T
    s_isqrt = np.diag(1.0 / np.sqrt(s))
    a = s_isqrt @ u.T @ h1 @ v @ s_isqrt
    lam = np.linalg.eigvals(a)
    return np.sort_complex(lam[lam.imag > 0])


# --------------------------------------------------------------------------- #
# noise-free recovery
# --------------------------------------------------------------------------- #


def test_noise_free_three_pairs_sixteen_channels() -> None:
    t = np.arange(151) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=0)
    est = initial_estimate(t, y, 3)
    assert_poles(est, SIGMA3, OMEGA3, rtol=1e-6)
    assert est.rank == (6,)  # the relative floor keeps exactly the signal subspace
    assert est.warnings == ()
    assert est.method == "hankel"
    assert est.steps == pytest.approx((0.01,))
    assert np.all(np.diff(est.omega) > 0)
    assert est.candidates.energy_share.sum() == pytest.approx(1.0)
    assert est.candidates.selected.sum() == 3
    np.testing.assert_allclose(est.poles, -est.sigma + 1j * est.omega)
    with pytest.raises(ValueError, match="read-only"):  # frozen all the way down
        est.sigma[0] = 1.0


def test_nyquist_near_pair_does_not_crowd_out_body_modes() -> None:
    step = 0.01
    t = np.arange(201) * step
    w_nyq = 0.9 * np.pi / step  # close to Nyquist
    sigma = np.array([1.5, 2.5, 4.0, 6.0, 8.0])
    omega = np.array([8.0, 15.0, 25.0, 60.0, w_nyq])
    amp = np.array([1.0, 1.0, 1.0, 0.1, 0.15])
    y = synth(t, sigma, omega, 16, seed=1, amp=amp)

    # Premise: in the increments the Nyquist-near pair outweighs a body mode.
    def inc_energy(k: int) -> float:
        one = synth(t, sigma[k : k + 1], omega[k : k + 1], 16, seed=1, amp=amp[k : k + 1])
        return float(np.sum(np.diff(one, axis=1) ** 2))

    assert inc_energy(4) > inc_energy(0)

    all5 = initial_estimate(t, y, 5)
    assert_poles(all5, sigma, omega, rtol=1e-6)

    top3 = initial_estimate(t, y, 3)
    assert_poles(top3, sigma[:3], omega[:3], rtol=1e-6)
    assert not np.any(np.isclose(top3.omega, w_nyq, rtol=1e-3))
    cand = top3.candidates
    assert len(cand) == 5
    i_nyq = int(np.argmin(np.abs(cand.omega - w_nyq)))
    assert cand.omega[i_nyq] == pytest.approx(w_nyq, rel=1e-6)  # found ...
    assert not cand.selected[i_nyq]  # ... but not chosen
    assert cand.energy_share[i_nyq] < 0.01 < cand.energy_share[cand.selected].min()


def test_agrees_with_era_ho_kalman() -> None:
    step = 0.01
    t = np.arange(151) * step
    y = synth(t, SIGMA3, OMEGA3, 16, seed=2)
    est = initial_estimate(t, y, 3)
    lam_est = np.sort_complex(np.exp((-est.sigma + 1j * est.omega) * step))
    lam_era = era_eigenvalues(y, order=6, rows=20)
    np.testing.assert_allclose(lam_est, lam_era, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------- #
# noise
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_data_within_few_percent_and_true_rank(seed: int) -> None:
    t = np.arange(201) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=seed)
    noise = np.random.default_rng(100 + seed).normal(scale=0.01, size=y.shape)
    est = initial_estimate(t, y + noise, 3)
    assert est.rank == (6,)
    assert_poles(est, SIGMA3, OMEGA3, rtol=0.03)


def test_noisy_without_whitening_still_close() -> None:
    t = np.arange(201) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=3)
    noise = np.random.default_rng(7).normal(scale=0.003, size=y.shape)
    est = initial_estimate(t, y + noise, 3, whiten=False)
    assert_poles(est, SIGMA3, OMEGA3, rtol=0.05)


def test_tls_removes_noise_bias_on_oversampled_record() -> None:
    t = np.arange(2000) * 0.001  # long, oversampled: plain DMD over-damps
    y = synth(t, SIGMA3, OMEGA3, 4, seed=0)
    y = y + np.random.default_rng(50).normal(scale=0.01, size=y.shape)
    plain = initial_estimate(t, y, 3, tls=False)
    tls = initial_estimate(t, y, 3)
    assert np.max(np.abs(plain.sigma / SIGMA3 - 1)) > 0.1
    assert_poles(tls, SIGMA3, OMEGA3, rtol=0.05)


def test_short_delay_window_warns() -> None:
    t = np.arange(2000) * 0.001
    y = synth(t, SIGMA3, OMEGA3, 2, seed=0)
    est = initial_estimate(t, y, 3, delays=40)
    assert_poles(est, SIGMA3, OMEGA3, rtol=1e-5)  # noise-free: still exact
    assert any("oversampled" in w and "decimate" in w for w in est.warnings)


# --------------------------------------------------------------------------- #
# fewer pairs, blocks, paper variant, options
# --------------------------------------------------------------------------- #


def test_fewer_pairs_than_asked_warns() -> None:
    t = np.arange(101) * 0.01
    y = synth(t, SIGMA3[:2], OMEGA3[:2], 4, seed=4)
    est = initial_estimate(t, y, 3)
    assert_poles(est, SIGMA3[:2], OMEGA3[:2], rtol=1e-6)
    assert any("found only 2" in w and "n_pairs=3" in w for w in est.warnings)


def test_explicit_small_rank_warns() -> None:
    t = np.arange(151) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=5)
    est = initial_estimate(t, y, 3, rank=4)
    assert est.rank == (4,)
    assert len(est.sigma) <= 2
    assert any("rank=4" in w for w in est.warnings)


def test_multi_block_different_steps_same_poles() -> None:
    t = np.arange(201) * 0.01
    single = initial_estimate(t, synth(t, SIGMA3, OMEGA3, 8, seed=6), 3)

    t_a = np.arange(161) * 0.01 + 0.3  # offset start: basis uses local time
    t_b = np.arange(73) * 0.025
    t_c = np.arange(120) * 0.01
    blocks = [
        (t_a, synth(t_a, SIGMA3, OMEGA3, 8, seed=7)),
        (t_b, synth(t_b, SIGMA3, OMEGA3, 5, seed=8)),
        (t_c, synth(t_c, SIGMA3, OMEGA3, 3, seed=9)),
    ]
    multi = initial_estimate(blocks, n_pairs=3)
    assert multi.steps == pytest.approx((0.01, 0.025))
    assert len(multi.rank) == 2 and len(multi.delays) == 2
    assert len(multi.candidates) == 3  # the two steps' estimates were merged
    np.testing.assert_allclose(multi.sigma, single.sigma, rtol=1e-8)
    np.testing.assert_allclose(multi.omega, single.omega, rtol=1e-8)


@pytest.mark.parametrize("m", [16, 4])
def test_paper_method_three_delays(m: int) -> None:
    t = np.arange(76) * 0.02  # the paper's record: T = 0.02 s, N = 75
    y = synth(t, SIGMA3, OMEGA3, m, seed=10)
    est = initial_estimate(t, y, 3, method="paper", delays=3)
    assert est.method == "paper"
    assert est.delays == (3,)
    assert_poles(est, SIGMA3, OMEGA3, rtol=1e-6)


def test_paper_method_default_delays_is_n_pairs() -> None:
    t = np.arange(76) * 0.02
    y = synth(t, SIGMA3[:1], OMEGA3[:1], 4, seed=11)
    est = initial_estimate(t, y, 1, method="paper")  # Table 6's single-time-step model
    assert est.delays == (1,)
    assert_poles(est, SIGMA3[:1], OMEGA3[:1], rtol=1e-6)


def test_explicit_delays_and_single_channel_1d() -> None:
    t = np.arange(101) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 1, seed=12)[0]
    est = initial_estimate(t, y, 3, delays=10)
    assert est.delays == (10,)
    assert_poles(est, SIGMA3, OMEGA3, rtol=1e-6)


def test_deterministic() -> None:
    t = np.arange(201) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=13)
    y = y + np.random.default_rng(0).normal(scale=0.01, size=y.shape)
    a, b = initial_estimate(t, y, 3), initial_estimate(t, y, 3)
    np.testing.assert_array_equal(a.sigma, b.sigma)
    np.testing.assert_array_equal(a.omega, b.omega)


# --------------------------------------------------------------------------- #
# validation
# --------------------------------------------------------------------------- #

_T = np.arange(60) * 0.01
_Y = synth(_T, SIGMA3, OMEGA3, 6, seed=14)


def _with(a: np.ndarray, idx: tuple[int, ...], value: float) -> np.ndarray:
    a = a.copy()
    a[idx] = value
    return a


def _nonuniform() -> np.ndarray:
    t = _T.copy()
    t[30:] += 1e-4
    return t


def _constant_channel() -> np.ndarray:
    y = _Y.copy()
    y[4] = 2.5
    return y


def _zero_channel() -> np.ndarray:
    y = _Y.copy()
    y[1] = 0.0
    return y


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Y": _with(_Y, (3, 17), np.nan)}, r"Y\[3, 17\] is nan"),
        ({"Y": _with(_Y, (0, 5), np.inf)}, r"Y\[0, 5\] is inf"),
        ({"t": _with(_T, (8,), np.nan)}, r"t\[8\] is nan"),
        ({"t": _with(_T, (10,), _T[9])}, r"strictly increasing.*t\[10\]"),
        ({"t": _nonuniform()}, r"not uniformly sampled.*t\[30\] - t\[29\]"),
        ({"Y": _Y.T}, r"shapes inconsistent.*\(m, 60\).*transposed"),
        ({"Y": _Y[:, :-1]}, r"shapes inconsistent"),
        ({"t": _T[:, None]}, r"t must be 1-D"),
        ({"Y": _Y[None]}, r"Y must be 2-D"),
        ({"t": _T[:18], "Y": _Y[:, :18]}, r"need at least 19 samples for n_pairs=3.*got 18"),
        ({"n_pairs": 0}, r"n_pairs must be >= 1"),
        ({"n_pairs": 2.5}, r"n_pairs must be an integer"),
        ({"n_pairs": None}, r"n_pairs is required"),
        ({"Y": _constant_channel()}, r"channel 4 is constant"),
        ({"Y": _zero_channel()}, r"channel 1 is constant \(all zero\)"),
        ({"delays": 5}, r"delays=5 is too few for n_pairs=3"),
        ({"delays": 55}, r"need at least 62 samples.*delays=55"),
        ({"rank": 0}, r"rank must be >= 1"),
        ({"rank": 40}, r"rank=40 exceeds the number of delays"),
        ({"method": "era"}, r"method must be 'hankel' or 'paper'"),
        ({"method": "paper", "rank": 6}, r"rank= applies to method='hankel' only"),
        ({"method": "paper", "Y": _Y[:1], "delays": 2}, r"state of dimension 2 < 2 \* n_pairs"),
        ({"Y": np.full((2, 60), "a")}, r"Y must be a real numeric array"),
    ],
)
def test_bad_input_raises(kwargs: dict, match: str) -> None:
    args = {"t": _T, "Y": _Y, "n_pairs": 3} | kwargs
    with pytest.raises(ValueError, match=match):
        initial_estimate(
            args["t"],
            args["Y"],
            args["n_pairs"],
            **{k: v for k, v in args.items() if k not in ("t", "Y", "n_pairs")},
        )


def test_bad_blocks_raise() -> None:
    with pytest.raises(ValueError, match="Y is missing"):
        initial_estimate(_T, None, 3)
    with pytest.raises(ValueError, match="Y is missing"):
        initial_estimate([], n_pairs=3)
    with pytest.raises(ValueError, match=r"block 1 must be a pair"):
        initial_estimate([(_T, _Y), (_T,)], n_pairs=3)
    with pytest.raises(ValueError, match=r"block 1: Y\[2, 7\] is nan"):
        initial_estimate([(_T, _Y), (_T, _with(_Y, (2, 7), np.nan))], n_pairs=3)
    with pytest.raises(ValueError, match=r"block 1: need at least"):
        initial_estimate([(_T, _Y), (_T[:18], _Y[:, :18])], n_pairs=3)
    with pytest.raises(ValueError, match=r"same number of channels"):
        initial_estimate([(_T, _Y), (_T, _Y[:3])], n_pairs=3, method="paper")


# --------------------------------------------------------------------------- #
# the snapshot factor: structured (channel rotation + Hankel Gram) vs. direct
# --------------------------------------------------------------------------- #


def reference_hankel_poles(y: np.ndarray, step: float, n_pairs: int) -> np.ndarray:
    """The ``"hankel"`` candidates computed the direct way, sorted by omega: (p, 2).

    Explicit (d, C) snapshot matrices of every channel's increments, an
    explicit Cholesky factor for the whitening, the SVD of X itself and of
    [X; X'] for TLS, no factorisation shortcut: the textbook algorithm of the
    module docstring (what the module computed before its factor was
    structured), slow but independent of the code under test except for the
    Gavish-Donoho rule.
    """
    from expfit.estimate import gavish_donoho_rank

    z = np.diff(y, axis=1)
    n = y.shape[1]
    d = max(4 * n_pairs, min((n - 1) // 2, 400))
    win = [np.lib.stride_tricks.sliding_window_view(row, d) for row in z]
    x = np.hstack([w[:-1].T for w in win])
    xp = np.hstack([w[1:].T for w in win])
    chol = np.linalg.cholesky(2 * np.eye(d) - np.eye(d, k=1) - np.eye(d, k=-1))
    x, xp = np.linalg.solve(chol, x), np.linalg.solve(chol, xp)
    s = np.linalg.svd(x, compute_uv=False)
    r = gavish_donoho_rank(s, x.shape, n_signal=2 * n_pairs)
    v = np.linalg.svd(np.vstack([x, xp]), full_matrices=False)[2][:r].T
    x, xp = x @ v, xp @ v  # TLS: both onto the leading right singular vectors
    u, s_p, vt = np.linalg.svd(x, full_matrices=False)
    lam = np.linalg.eigvals(u[:, :r].T @ xp @ vt[:r].T / s_p[:r])
    keep = (np.angle(lam) > 1e-10) & (np.angle(lam) < np.pi * (1 - 1e-3)) & (np.abs(lam) < 1)
    sw = np.log(lam[keep]) / step
    out = np.column_stack([-sw.real, sw.imag])
    return out[np.argsort(out[:, 1])]


def candidate_poles(est: InitialEstimate) -> np.ndarray:
    out = np.column_stack([est.candidates.sigma, est.candidates.omega])
    return out[np.argsort(out[:, 1])]


@pytest.fixture
def gram_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Send every rotated channel but the first through the Hankel Gram (the
    long-record fallback), whatever the problem size."""
    import expfit.estimate as mod

    monkeypatch.setattr(mod, "_QR_BUDGET_FLOPS", 0.0)
    monkeypatch.setattr(mod, "_QR_LEAD_FLOPS", 0.0)
    monkeypatch.setattr(mod, "_FACTOR_CACHE", {})


def test_hankel_gram_equals_explicit_product() -> None:
    from expfit.estimate import _hankel_gram

    z = np.random.default_rng(3).normal(size=(7, 263))
    for w in (1, 2, 41, 263):
        h = np.vstack([np.lib.stride_tricks.sliding_window_view(row, w) for row in z])
        # Sums of ~260 products of O(1) terms: round-off ~ 1e-14 of the largest entry.
        np.testing.assert_allclose(_hankel_gram(z, w), h.T @ h, rtol=0, atol=1e-12 * 263)


@pytest.mark.parametrize("path", ["default", "gram"])
def test_structured_factor_matches_direct_algorithm(path: str, request) -> None:
    """Same candidates as the direct algorithm to 1e-9 (issue: results unchanged)."""
    if path == "gram":
        request.getfixturevalue("gram_only")
    t = np.arange(600) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 24, seed=11)
    y += 1e-3 * np.std(y) * np.random.default_rng(12).normal(size=y.shape)
    est = initial_estimate(t, y, 4)
    ref = reference_hankel_poles(y, 0.01, 4)
    got = candidate_poles(est)
    assert got.shape == ref.shape
    # Both are backward stable; measured agreement ~1e-12.  1e-9 is the bar.
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_gram_path_noise_free_keeps_exact_rank_and_poles(gram_only: None) -> None:
    """Noise-free data through the Gram fallback: the round-off floor it reports
    keeps the rank at the signal's and the poles exact."""
    t = np.arange(400) * 0.01
    sigma = np.array([1.5, 2.5, 4.0, 3.0, 5.0])
    omega = np.array([8.0, 15.0, 25.0, 33.0, 41.0])
    y = synth(t, sigma, omega, 16, seed=4)
    est = initial_estimate(t, y, 5)
    assert est.rank == (10,)
    assert_poles(est, sigma, omega, rtol=1e-6)


@pytest.mark.parametrize("path", ["long-record loop", "whole components"])
def test_snapshot_factor_update_paths_match_direct_algorithm(
    path: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both ways of feeding the windows to the incremental QR (whole components per
    update for short records, slices of a component for long ones) give the direct
    algorithm's candidates to 1e-9 (the issue's bar), here on one 16-channel record."""
    import expfit.estimate as mod

    monkeypatch.setattr(mod, "_FACTOR_CACHE", {})
    if path == "long-record loop":  # fewer rows per update than windows per component
        monkeypatch.setattr(mod, "_QR_CHUNK_ROWS", 50)
    t = np.arange(300) * 0.01
    y = synth(t, SIGMA3, OMEGA3, 16, seed=21)
    y += 1e-3 * np.std(y) * np.random.default_rng(22).normal(size=y.shape)
    est = initial_estimate(t, y, 3)
    ref = reference_hankel_poles(y, 0.01, 3)
    got = candidate_poles(est)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_lapack_calls_reproduce_scipy_linalg_bit_for_bit() -> None:
    """The direct LAPACK calls (no per-call checks) return scipy.linalg's very bits:
    the estimate is unchanged by them (same routines, same workspace)."""
    import scipy.linalg

    from expfit.estimate import _eigvals, _lstsq, _svd, _whiten

    rng = np.random.default_rng(5)
    for shape in [(37, 38), (74, 38), (16, 16), (5, 9)]:
        a = rng.normal(size=shape)
        for got, want in zip(_svd(a), scipy.linalg.svd(a, full_matrices=False), strict=True):
            assert np.array_equal(got, want)
        assert np.array_equal(_svd(a, compute_uv=False), scipy.linalg.svd(a, compute_uv=False))
    a = rng.normal(size=(6, 6))
    assert np.array_equal(_eigvals(a), scipy.linalg.eigvals(a))
    q, b = rng.normal(size=(76, 9)), rng.normal(size=(76, 16))
    assert np.array_equal(_lstsq(q, b), scipy.linalg.lstsq(q, b)[0])
    m = rng.normal(size=(37, 38))
    d = np.arange(37.0)
    lower = np.zeros((2, 37))
    lower[0] = np.sqrt((d + 2) / (d + 1))
    lower[1, :-1] = -1.0 / lower[0, :-1]
    assert np.array_equal(_whiten(m), scipy.linalg.solve_banded((1, 0), lower, m))
    # and the whitening is L^-1 with L L^T = tridiag(-1, 2, -1) (an explicit Cholesky)
    chol = np.linalg.cholesky(2 * np.eye(37) - np.eye(37, k=1) - np.eye(37, k=-1))
    np.testing.assert_allclose(chol @ _whiten(m), m, rtol=0, atol=1e-13 * np.abs(m).max())


@pytest.mark.parametrize("multi", [False, True])
def test_estimate_checked_equals_initial_estimate(multi: bool) -> None:
    """expfit.fit's entry (blocks validated once) returns initial_estimate's result."""
    from expfit.estimate import estimate_checked

    t = np.arange(120) * 0.02
    y = synth(t, SIGMA3, OMEGA3, 6, seed=31)
    y += 1e-3 * np.std(y) * np.random.default_rng(32).normal(size=y.shape)
    blocks = [(t, y), (t[::2], y[:3, ::2])] if multi else [(t, y)]
    want = initial_estimate(blocks, n_pairs=3) if multi else initial_estimate(t, y, 3)
    got = estimate_checked(blocks, 3)
    for name in ("sigma", "omega", "rank", "delays", "steps", "warnings"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name
    assert np.array_equal(got.candidates.energy_share, want.candidates.energy_share)
