"""The fitting problem as arrays: data on one or several time grids, ties, scaling.

:class:`Problem` is a JAX pytree (``data`` and the two scales are leaves, ``structure`` static), so
the objective, its Jacobian and the solver can be jitted and vmapped over
datasets of the same structure.

Scaling (why the solver's tolerances mean the same for every unit system):
the data are divided by their RMS value (``y_scale``), the inputs by theirs
(``u_scale``, one for all blocks so that ties across blocks stay ties; 1 for
the ideal step) and time is measured in units of ``1 / omega_max`` where
``omega_max = pi / T`` is the Nyquist frequency of the coarsest grid.  The
nonlinear parameters are then O(1) and the cost is relative, whether the
responses are in metres per newton (1e-5) or in millimetres (1e1).

Decay bound: ``sigma < sigma_max = SIGMA_BOUND * pi / T_min`` (finest grid).  A
pair decaying faster than ``e^{-pi}`` per sample is not a mode the record
resolves: it fits the first samples' noise or duplicates the static term (seen
on a stiff frame: sigma = 1.9e20 1/s with an unbounded parametrisation).  The
bound keeps such a pair finite; :mod:`expfit.diagnostics` flags it.

Ties: channels in the same group share one coefficient row (reciprocity
H_ij = H_ji, lateral symmetry).  On a single grid the least-squares problem of
a group is that of the group mean (sum_c ||y_c - Q r||^2 = |g| ||y_mean - Q r||^2
+ const), so one QR serves every channel; on several grids each group stacks
its members' rows and gets its own QR.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from expfit.basis import constraint_matrix, n_basis, null_space_basis

SIGMA_BOUND = 1.0
"""sigma_max = SIGMA_BOUND * pi / T_min: at the bound a pair decays by e^-pi per sample."""


@dataclass(frozen=True)
class Structure:
    """Static (hashable) description of a problem: shapes and constraint choices."""

    n_pairs: int
    n_channels: int
    n_blocks: int
    n_groups: int
    group_size: int
    zero_velocity: bool
    static_term: bool
    ideal_step: bool
    block_sizes: tuple[int, ...] = ()
    """Channels per block (channels are numbered consecutively over the blocks)."""

    @property
    def single_grid(self) -> bool:
        return self.n_blocks == 1

    @property
    def n_constraints(self) -> int:
        return int(self.zero_velocity)

    @property
    def n_basis(self) -> int:
        return n_basis(self.n_pairs, self.static_term)

    @property
    def n_free_per_row(self) -> int:
        """Free linear coefficients per coefficient row: 2j (+1) minus the constraints."""
        return self.n_basis - self.n_constraints

    def null_space(self) -> np.ndarray:
        """Orthonormal basis N (p, p') of the constrained coefficients (a constant, read-only)."""
        return _null_space(self.n_pairs, self.static_term, self.zero_velocity)


@lru_cache(maxsize=64)
def _null_space(n_pairs: int, static_term: bool, zero_velocity: bool) -> np.ndarray:
    # one SVD per constraint choice and order, not one per fit: the basis is a constant
    C = constraint_matrix(n_pairs, static_term, zero_velocity)
    N = null_space_basis(C, n_basis(n_pairs, static_term))
    N.flags.writeable = False  # shared by every problem of this structure
    return N


@jax.tree_util.register_pytree_node_class
@dataclass(frozen=True)
class Problem:
    """Arrays of a fitting problem (all in scaled units, see module docstring).

    A pytree: ``data``, ``omega_max`` and ``y_scale`` are leaves, ``structure``
    is static, so one compiled solver serves every dataset of a structure.

    ``data`` keys:
        tau: (B, n) scaled sample times per block (padded).
        u: (B, n) scaled input per block (padded with its last value; ones for the ideal step).
        N: (p, p') null-space basis of the constraints.
        mask: (B, n) 1 for a real sample, 0 for padding.
        y: (m, n) scaled data per channel (zero where padded).
        block: (m,) block (time grid) of each channel.
        group: (m,) coefficient group of each channel.
        members: (U, G) channels of each group (padded with 0, see member_mask).
        member_mask: (U, G) 1 for a real member.
        slot: (m,) position of each channel inside its group.
        group_mean: (U, n) group means (single grid only).
        group_weight: (U,) sqrt of group sizes (single grid only).
    ``omega_max``, ``y_scale`` and ``u_scale`` convert back to physical units;
    ``sigma_max`` is the decay bound in scaled units.
    """

    data: dict
    structure: Structure
    omega_max: float
    y_scale: float
    u_scale: float = 1.0
    sigma_max: float = SIGMA_BOUND

    # The scales are leaves, not static: they change with every dataset
    # (y_scale is its RMS), and as static data each new dataset of the same
    # shape would recompile the solver.
    def tree_flatten(self):
        return (
            self.data,
            self.omega_max,
            self.y_scale,
            self.u_scale,
            self.sigma_max,
        ), self.structure

    @classmethod
    def tree_unflatten(cls, aux, children):
        data, omega_max, y_scale, u_scale, sigma_max = children
        return cls(data, aux, omega_max, y_scale, u_scale, sigma_max)

    def replace_data(self, data: dict) -> Problem:
        return Problem(
            data, self.structure, self.omega_max, self.y_scale, self.u_scale, self.sigma_max
        )

    @property
    def coefficient_scale(self) -> jax.Array:
        """(p,) factors from scaled to physical linear coefficients [a, b, ..., (d)].

        The scaled basis is g_s = (omega_max / u_scale) g and u_s = u / u_scale,
        so a_phys = a_s y_scale omega_max / u_scale and d_phys = d_s y_scale / u_scale.
        """
        st = self.structure
        modal = self.y_scale * self.omega_max / self.u_scale
        parts = [jnp.full(2 * st.n_pairs, modal)]
        if st.static_term:
            parts.append(jnp.full(1, self.y_scale / self.u_scale))
        return jnp.concatenate(parts)

    @property
    def n_samples(self) -> int:
        """Number of real (unpadded) scalar observations."""
        counts = np.asarray(self.data["mask"]).sum(axis=1)
        return int(counts[np.asarray(self.data["block"])].sum())

    def with_data(self, y_physical: np.ndarray) -> Problem:
        """Same structure and scaling, new data (physical units, (m, n) padded like ``y``)."""
        y = (
            np.asarray(y_physical, float)
            / self.y_scale
            * np.asarray(self.data["mask"])[np.asarray(self.data["block"])]
        )
        data = dict(self.data, y=y)
        if self.structure.single_grid:
            data["group_mean"] = _group_means(
                y, np.asarray(self.data["group"]), self.structure.n_groups
            )
        return self.replace_data(data)


def _group_means(y: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    if n_groups == y.shape[0] and np.array_equal(group, np.arange(n_groups)):
        return y.copy()  # no ties: each channel is its own group (its mean, exactly)
    sums = np.zeros((n_groups, y.shape[1]))
    np.add.at(sums, group, y)
    return sums / np.bincount(group, minlength=n_groups)[:, None]


def build_problem(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]],
    n_pairs: int,
    *,
    tie_groups: Sequence[Sequence[int]] = (),
    zero_velocity: bool = False,
    static_term: bool = False,
    inputs: Sequence[np.ndarray] | None = None,
    y_scale: float | None = None,
    u_scale: float | None = None,
) -> Problem:
    """Assemble a :class:`Problem` from validated blocks ``[(t_b, Y_b), ...]``.

    Channels are numbered consecutively over the blocks.  ``tie_groups`` lists
    sets of channel numbers that share a coefficient row; every other channel
    is its own group.  ``inputs``: None (ideal unit step on every block) or one
    validated (n_b,) input per block.
    """
    sizes = [t.size for t, _ in blocks]
    n_max = max(sizes)
    dts = [float((t[-1] - t[0]) / (t.size - 1)) for t, _ in blocks]
    dt_min = min(float(np.min(np.diff(t))) for t, _ in blocks)
    omega_max = float(np.pi / max(dts))
    sigma_max = SIGMA_BOUND * float(np.pi / dt_min) / omega_max

    n_blocks = len(blocks)
    ideal = inputs is None
    if u_scale is None:
        if ideal:
            u_scale = 1.0
        else:
            u_all = np.concatenate([np.asarray(u, float) for u in inputs])
            u_scale = float(np.sqrt(np.mean(u_all**2)))
            if not np.isfinite(u_scale) or u_scale == 0.0:
                raise ValueError("all inputs are zero: nothing drives the model")
    rows = [Y.shape[0] for _, Y in blocks]
    block_of = np.repeat(np.arange(n_blocks), rows)
    if n_blocks == 1 and sizes[0] == n_max:  # one grid: nothing to pad
        t, Y = blocks[0]
        tau = (t * omega_max)[None, :]
        mask = np.ones((1, n_max))
        uu = np.ones((1, n_max)) if ideal else (np.asarray(inputs[0], float) / u_scale)[None, :]
        y = np.array(Y, dtype=float)
    else:
        tau = np.zeros((n_blocks, n_max))
        uu = np.ones((n_blocks, n_max))
        mask = np.zeros((n_blocks, n_max))
        y = np.zeros((len(block_of), n_max))
        row = 0
        for b, (t, Y) in enumerate(blocks):
            tau[b, : t.size] = t * omega_max
            # Padding times repeat the last time: zero steps keep the response constant there.
            tau[b, t.size :] = tau[b, t.size - 1] if t.size else 0.0
            if not ideal:
                ub = np.asarray(inputs[b], float) / u_scale
                uu[b, : t.size] = ub
                uu[b, t.size :] = ub[-1]
            mask[b, : t.size] = 1.0
            y[row : row + rows[b], : t.size] = Y
            row += rows[b]
    m = y.shape[0]
    if y_scale is None:
        # the real samples in reading order (also without padding: the same summation
        # order as always, so that a scale, and every fit, stays bit for bit)
        y_scale = float(np.sqrt(np.mean(y[mask[block_of] > 0] ** 2)))
        if not np.isfinite(y_scale) or y_scale == 0.0:
            raise ValueError("all data are zero: nothing to fit")
    y /= y_scale

    group, member_arr, member_mask, slot = _groups(tie_groups, m)
    n_groups, group_size = member_arr.shape

    structure = Structure(
        n_pairs=int(n_pairs),
        n_channels=m,
        n_blocks=n_blocks,
        n_groups=n_groups,
        group_size=group_size,
        zero_velocity=bool(zero_velocity),
        static_term=bool(static_term),
        ideal_step=bool(ideal),
        block_sizes=tuple(int(Y.shape[0]) for _, Y in blocks),
    )
    data = {
        "tau": tau,
        "u": uu,
        "N": structure.null_space(),
        "mask": mask,
        "y": y,
        "block": block_of,
        "group": group,
        "members": member_arr,
        "member_mask": member_mask,
        "slot": slot,
    }
    if structure.single_grid:
        data["group_mean"] = _group_means(y, group, n_groups)
        data["group_weight"] = np.sqrt(member_mask.sum(axis=1))
    return Problem(data, structure, omega_max, float(y_scale), float(u_scale), sigma_max)


def _groups(
    tie_groups: Sequence[Sequence[int]], m: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(group (m,), members (U, G), member_mask (U, G), slot (m,))`` of the channels.

    The tie groups first, in order; then every other channel as its own group, in
    channel order.  Checked as arrays: the first entry that is out of range or seen
    before (in reading order) is the one reported.
    """
    if not tie_groups:  # every channel its own group
        one = np.arange(m)
        return one, one[:, None].copy(), np.ones((m, 1)), np.zeros(m, dtype=int)
    tied = [[int(c) for c in g] for g in tie_groups]
    lengths = np.array([len(g) for g in tied], dtype=int)
    flat = np.array([c for g in tied for c in g], dtype=int)
    if flat.size:
        gid = np.repeat(np.arange(len(tied)), lengths)
        bad = np.flatnonzero((flat < 0) | (flat >= m))
        _, first = np.unique(flat, return_index=True)
        repeat = np.setdiff1d(np.arange(flat.size), first, assume_unique=True)
        where = min(bad[0] if bad.size else flat.size, repeat[0] if repeat.size else flat.size)
        if where < flat.size:
            g, c = tied[gid[where]], int(flat[where])
            if not 0 <= c < m:
                raise ValueError(f"tie group {g} names channel {c}, but there are {m} channels")
            raise ValueError(f"channel {c} is in two tie groups")
    free = np.ones(m, dtype=bool)
    free[flat] = False
    singles = np.flatnonzero(free)
    n_groups = len(tied) + singles.size
    group_size = int(lengths.max()) if lengths.size and lengths.max() > 1 else 1
    sizes = np.concatenate([lengths, np.ones(singles.size, dtype=int)])
    channels = np.concatenate([flat, singles])
    owner = np.repeat(np.arange(n_groups), sizes)
    pos = np.arange(channels.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    group = np.empty(m, dtype=int)
    group[channels] = owner
    slot = np.empty(m, dtype=int)
    slot[channels] = pos
    member_arr = np.zeros((n_groups, group_size), dtype=int)
    member_arr[owner, pos] = channels
    member_mask = np.zeros((n_groups, group_size))
    member_mask[owner, pos] = 1.0
    return group, member_arr, member_mask, slot
