"""Input checks with messages that say what is wrong and where (one home for
:func:`expfit.fit`, :func:`expfit.refit` and :func:`expfit.initial_estimate`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

UNIFORM_RTOL = 1e-6
"""Relative tolerance on the sample spacing for a grid to count as uniform."""
CONSTANT_RTOL = 16 * np.finfo(np.float64).eps
"""A channel whose range is below this fraction of its largest value is constant."""


def _first_nonfinite(a: np.ndarray) -> tuple[tuple[int, ...], str]:
    idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
    v = a[idx]
    return idx, ("nan" if np.isnan(v) else "inf" if v > 0 else "-inf")


def _as_float(a, name: str, label: str) -> np.ndarray:
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{label}{name} must be a real numeric array ({exc})") from None


def validate_block(
    t_in, y_in, label: str = "", *, uniform: bool = True, uniform_hint: str = ""
) -> tuple[np.ndarray, np.ndarray]:
    """The one check of a block ``(t (n,), Y (m, n))`` for :func:`expfit.fit` and the estimate.

    Finite values, a 1-D strictly increasing (and, if asked, uniform) time
    grid, matching shapes, at least 3 samples, no constant channel.  Errors
    name the block (``label``, e.g. ``"block 1: "``), the index and the fix.

    Returns:
        ``(t, Y)`` as float arrays, ``Y`` 2-D.
    """
    t = _as_float(t_in, "t", label)
    y = _as_float(y_in, "Y", label)
    if t.ndim != 1:
        raise ValueError(f"{label}t must be 1-D of shape (n,), got shape {t.shape}")
    n = t.shape[0]
    if y.ndim == 1:
        y = y[None, :]  # a single channel
    if y.ndim != 2:
        raise ValueError(f"{label}Y must be 2-D of shape (m, n), got shape {y.shape}")
    if y.shape[1] != n:
        hint = " (did you pass Y transposed?)" if y.shape[0] == n else ""
        raise ValueError(
            f"{label}shapes inconsistent: t has shape ({n},) so Y must have shape (m, {n}), "
            f"got {y.shape}{hint}"
        )
    if n < 3:
        raise ValueError(f"{label}need at least 3 samples, got {n}")
    if y.shape[0] < 1:
        raise ValueError(f"{label}Y has no channels (shape {y.shape})")
    if not np.isfinite(t).all():
        (i,), what = _first_nonfinite(t)
        raise ValueError(f"{label}t[{i}] is {what}: times must be finite")
    # one pass each for the channels' extremes: a NaN or inf anywhere shows in them, and
    # they give the range and the largest value of the constant-channel check below
    y_max, y_min = y.max(axis=1), y.min(axis=1)
    if not (np.isfinite(y_max).all() and np.isfinite(y_min).all()):
        (c, i), what = _first_nonfinite(y)
        raise ValueError(f"{label}Y[{c}, {i}] is {what}: data must be finite")
    dt = np.diff(t)
    if not (dt > 0).all():  # the index only on failure: this runs on every fit
        k = int(np.flatnonzero(~(dt > 0))[0])
        raise ValueError(
            f"{label}t must be strictly increasing: t[{k + 1}] = {float(t[k + 1])!r} <= "
            f"t[{k}] = {float(t[k])!r}"
        )
    if uniform:
        step = float((t[-1] - t[0]) / (n - 1))
        dev = np.abs(dt - step)
        k = int(dev.argmax())
        if dev[k] > UNIFORM_RTOL * step:
            raise ValueError(
                f"{label}t is not uniformly sampled: t[{k + 1}] - t[{k}] = {float(dt[k])!r} "
                f"differs from the mean step T = {step!r} by more than {UNIFORM_RTOL:g} * T; "
                + (uniform_hint or "resample first")
            )
    scale = np.maximum(np.abs(y_max), np.abs(y_min))  # = max |y| per channel, exactly
    const = y_max - y_min <= CONSTANT_RTOL * scale
    if const.any():
        c = int(np.flatnonzero(const)[0])
        kind = " (all zero)" if scale[c] == 0 else f" (every sample equals {float(y[c, 0])!r})"
        raise ValueError(
            f"{label}channel {c} is constant{kind}: it carries no information on the poles; "
            f"remove it"
        )
    return t, y


def as_blocks(t, Y, *, uniform: bool = True) -> list[tuple[np.ndarray, np.ndarray]]:
    """Validated ``[(t_b (n_b,), Y_b (m_b, n_b)), ...]`` from :func:`expfit.fit`'s ``(t, Y)``.

    ``t`` and ``Y`` are either arrays (one time grid) or equally long
    sequences of arrays (one grid per block, e.g. one per test).
    """
    if isinstance(t, list | tuple) and len(t) and not np.isscalar(t[0]):
        if not isinstance(Y, list | tuple) or len(Y) != len(t):
            raise ValueError("t is a list of time grids, so Y must be a list of the same length")
        pairs = list(zip(t, Y, strict=True))
    else:
        pairs = [(t, Y)]
    hint = "pass initial=(sigma, omega) to fit non-uniform data"
    return [
        validate_block(
            tb, Yb, f"block {b}: " if len(pairs) > 1 else "", uniform=uniform, uniform_hint=hint
        )
        for b, (tb, Yb) in enumerate(pairs)
    ]


def check_inputs(blocks: Sequence[tuple[np.ndarray, np.ndarray]], inputs) -> list | None:
    """``inputs`` of :func:`expfit.fit` as one finite (n_b,) float array per block, or None.

    A single array is accepted for a single block.  An input that is zero
    everywhere drives nothing and is refused.
    """
    if inputs is None:
        return None
    if isinstance(inputs, np.ndarray) or (
        isinstance(inputs, list | tuple) and len(inputs) and np.isscalar(inputs[0])
    ):
        inputs = [inputs]
    if not isinstance(inputs, list | tuple) or len(inputs) != len(blocks):
        n = len(inputs) if isinstance(inputs, list | tuple) else type(inputs).__name__
        raise ValueError(
            f"inputs must be one 1-D array per block ({len(blocks)} block(s)), got {n}"
        )
    out = []
    for b, (u, (t, _)) in enumerate(zip(inputs, blocks, strict=True)):
        label = f"block {b}: " if len(blocks) > 1 else ""
        u = _as_float(u, "inputs", label)
        if u.shape != t.shape:
            raise ValueError(f"{label}the input must have shape {t.shape} like t, got {u.shape}")
        if not np.all(np.isfinite(u)):
            (i,), what = _first_nonfinite(u)
            raise ValueError(f"{label}input[{i}] is {what}: inputs must be finite")
        if not np.any(u):
            raise ValueError(f"{label}the input is zero everywhere: it drives nothing")
        out.append(u)
    return out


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
