"""Input checks with messages that say what is wrong and where."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

UNIFORM_RTOL = 1e-6
"""Relative tolerance on the sample spacing for a grid to count as uniform."""


def as_blocks(t, Y) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normalise ``(t, Y)`` to a list of ``(t_b (n_b,), Y_b (m_b, n_b))`` float arrays.

    ``t`` and ``Y`` are either arrays (one time grid) or equally long
    sequences of arrays (one grid per block, e.g. one per test).
    """
    if isinstance(t, list | tuple) and not np.isscalar(t[0]):
        if not isinstance(Y, list | tuple) or len(Y) != len(t):
            raise ValueError("t is a list of time grids, so Y must be a list of the same length")
        pairs = list(zip(t, Y, strict=True))
    else:
        pairs = [(t, Y)]
    blocks = []
    for b, (tb, Yb) in enumerate(pairs):
        where = f" (block {b})" if len(pairs) > 1 else ""
        tb = np.asarray(tb, dtype=float)
        Yb = np.asarray(Yb, dtype=float)
        if tb.ndim != 1:
            raise ValueError(f"t{where} must be 1-D (samples,), got shape {tb.shape}")
        if Yb.ndim == 1:
            Yb = Yb[None, :]
        if Yb.ndim != 2 or Yb.shape[1] != tb.size:
            raise ValueError(
                f"Y{where} must have shape (channels, {tb.size}) to match t, got {Yb.shape}"
            )
        blocks.append((tb, Yb))
    return blocks


def check_blocks(blocks: Sequence[tuple[np.ndarray, np.ndarray]], *, uniform: bool = True) -> None:
    """Finite values, strictly increasing (and, if asked, uniform) time, no constant channel."""
    channel = 0
    for b, (t, Y) in enumerate(blocks):
        where = f" (block {b})" if len(blocks) > 1 else ""
        if t.size < 3:
            raise ValueError(f"t{where} has {t.size} samples; at least 3 are needed")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise ValueError(f"t{where}[{bad[0]}] is {t[bad[0]]}: times must be finite")
        bad = np.argwhere(~np.isfinite(Y))
        if bad.size:
            c, k = bad[0]
            raise ValueError(f"Y{where}[{c}, {k}] is {Y[c, k]}: data must be finite")
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            k = bad[0]
            raise ValueError(
                f"t{where} is not strictly increasing at sample {k + 1} ({t[k]!r} -> {t[k + 1]!r})"
            )
        if uniform:
            step = (t[-1] - t[0]) / (t.size - 1)
            dev = np.abs(dt - step)
            k = int(np.argmax(dev))
            if dev[k] > UNIFORM_RTOL * step:
                raise ValueError(
                    f"t{where} is not uniformly sampled: step {dt[k]!r} at sample {k + 1} "
                    f"vs mean step {step!r} (the initial estimate needs uniform sampling; "
                    f"pass initial=(sigma, omega) to fit non-uniform data)"
                )
        for c in range(Y.shape[0]):
            row = Y[c]
            if np.ptp(row) <= 1e-14 * max(np.max(np.abs(row)), 1e-300):
                what = "all zero" if not np.any(row) else "constant"
                raise ValueError(
                    f"channel {channel + c}{where} (row {c} of Y) is {what}: it carries no "
                    f"information on the decay rates; remove it"
                )
        channel += Y.shape[0]


def check_order(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]],
    n_pairs: int,
    n_free_per_row: int,
    n_rows: int,
) -> None:
    """Enough samples for the parameters, and j pairs resolvable on the record."""
    if not isinstance(n_pairs, int | np.integer) or n_pairs < 1:
        raise ValueError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
    for b, (t, _) in enumerate(blocks):
        if t.size < 2 * n_pairs + 2:
            where = f" (block {b})" if len(blocks) > 1 else ""
            raise ValueError(
                f"n_pairs={n_pairs} is too large for the record{where}: {t.size} samples "
                f"resolve at most {(t.size - 2) // 2} pairs"
            )
    n_obs = sum(t.size * Y.shape[0] for t, Y in blocks)
    n_params = 2 * n_pairs + n_free_per_row * n_rows
    if n_obs <= n_params:
        raise ValueError(
            f"fewer samples ({n_obs}) than parameters ({n_params}: {2 * n_pairs} nonlinear + "
            f"{n_free_per_row * n_rows} linear) for n_pairs={n_pairs}"
        )


def check_tie_groups(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]], tie_groups
) -> tuple[tuple[int, ...], ...]:
    """Tie groups as tuples of channel numbers: integers in range, each channel at most once.

    Tied channels share one coefficient row, so on one grid they must have the
    same length; channels of different blocks may be tied (multi-grid ties).
    """
    m = sum(Y.shape[0] for _, Y in blocks)
    if isinstance(tie_groups, str) or not isinstance(tie_groups, Sequence):
        raise ValueError(
            f"tie_groups must be a sequence of channel-number sequences, got {tie_groups!r}"
        )
    seen: dict[int, int] = {}
    out = []
    for k, g in enumerate(tie_groups):
        if isinstance(g, str) or not isinstance(g, Sequence | np.ndarray) or len(g) < 2:
            raise ValueError(
                f"tie group {k} ({g!r}) must be a sequence of at least two channel numbers"
            )
        group = []
        for c in g:
            if isinstance(c, bool) or not isinstance(c, int | np.integer):
                raise ValueError(f"tie group {k} ({list(g)!r}) holds {c!r}: not a channel number")
            c = int(c)
            if not 0 <= c < m:
                raise ValueError(
                    f"tie group {k} ({list(g)!r}) names channel {c}, but there are {m} "
                    f"channels (0..{m - 1})"
                )
            if c in seen:
                where = "twice" if seen[c] == k else f"also in tie group {seen[c]}"
                raise ValueError(f"channel {c} of tie group {k} is {where}")
            seen[c] = k
            group.append(c)
        out.append(tuple(group))
    return tuple(out)
