"""The one-line fit: ``expfit.fit(t, Y, n_pairs=3)`` (a dispatcher over fixed order and auto).

Kept in a module not named ``fit`` so that the function ``expfit.fit`` does not
shadow a module of the same name.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from expfit._numerics import in_numerics
from expfit.fixed_order import fit_blocks
from expfit.order import select_order
from expfit.rank_one import check_points, refine_rank_one
from expfit.result import FitResult
from expfit.solver import LevenbergMarquardt
from expfit.status import ResidualPairs, ResidueModel
from expfit.validate import as_blocks, check_inputs, check_tie_groups


@in_numerics
def fit(
    t,
    Y,
    n_pairs: int | str = 3,
    *,
    inputs=None,
    static_term: bool | None = None,
    zero_initial_displacement: bool = False,
    zero_initial_velocity: bool = False,
    tie_groups: Sequence[Sequence[int]] = (),
    initial: tuple[Sequence[float], Sequence[float]] | None = None,
    solver: LevenbergMarquardt = LevenbergMarquardt(),
    max_pairs: int = 8,
    residual_pairs: ResidualPairs | str = ResidualPairs.REJECT,
    residues: ResidueModel | str = ResidueModel.FREE,
    points: Sequence[Sequence[int]] | None = None,
) -> FitResult:
    """Fit one set of poles shared by all channels to step or input responses (eq. 1-5).

    Model of channel c in block b (see :mod:`expfit.basis`)::

        y_c(t) = sum_k Re(c_ck g_k(t)) + d_c u_b(t),

    g_k the exact response of 1/(s - p_k), p_k = -sigma_k + i omega_k, to the
    first-order hold of u_b, g_k(0) = 0.  For the ideal step (``inputs=None``)
    with a static term this is eq. (1) exactly; without it, eq. (1) with x(0) = 0.

    Args:
        t: (n,) sample times in s, or a list of per-block time grids.
        Y: (m, n) data, one row per channel, or a list of (m_b, n_b) blocks
            matching ``t`` (channels are numbered consecutively over blocks).
        n_pairs: number j of damped-oscillation pairs, or ``"auto"`` to choose
            it by BIC over admissible orders 1..``max_pairs`` (see
            :mod:`expfit.order`).
        inputs: None for an ideal unit step u = 1 (t >= 0) on every block, or
            one (n_b,) array per block (a single array for a single block):
            the measured input u(t_k) in its own units, shared by the
            block's channels; the response is taken as zero at the block's
            first sample.
        static_term: add d_c u(t) per channel (a residual compliance), tied like
            the modal coefficients.  Default (None): ``not
            zero_initial_displacement``, which reproduces the models of
            earlier versions (free constant R_0, or x(0) = 0).
        zero_initial_displacement: x(0) = 0; holds by construction without a
            static term, and contradicts one (ValueError).
        zero_initial_velocity: impose sum_k Re(c_ck) = 0 (H - d of relative
            degree two; for a step, x'(0+) = 0).
        tie_groups: sets of channels that share one coefficient row (modal
            coefficients and static term).
        initial: ``(sigma, omega)`` to start from instead of the Appendix B
            estimate (then the sampling need not be uniform).
        solver: the nonlinear least-squares solver and its tolerances.
        max_pairs: largest order tried by ``n_pairs="auto"``.
        residual_pairs: :class:`ResidualPairs` (or ``"reject"``, ``"admit"``):
            whether ``n_pairs="auto"`` may admit an order with pairs at omega ~ 0,
            omega ~ pi/T or a decay beyond the sampling, the sampled trace of
            modes above the band (see :mod:`expfit.order`).  Default: rejected,
            like every pair at a bound.  Ignored at a fixed order.
        residues: :class:`ResidueModel` (or ``"free"``, ``"rank_one"``).
            ``"rank_one"``: after the free fit (whose order ``"auto"`` chooses),
            refit with a symmetric rank-one residue matrix per pair over
            ``points`` (:mod:`expfit.rank_one`; residual pairs stay free);
            where the data reject it, the free fit is returned, flagged
            :attr:`FitFlag.RANK_ONE_REJECTED`.
        points: for ``residues="rank_one"``: ``(response point, input point)``
            of every channel, points numbered 0..P-1.

    Returns:
        :class:`FitResult` with ``.sigma`` and ``.omega`` ordered by omega.  A
        fit that is not admissible (a disqualifying :class:`FitFlag`, e.g. a
        pair whose decay the sampling does not resolve) is returned with
        ``admissible == False``, its flags and warning texts; it is never
        returned silently.

    Raises:
        ValueError: for unusable input (message names the block, index and fix).
    """
    if not (
        n_pairs == "auto"
        if isinstance(n_pairs, str)
        else isinstance(n_pairs, int | np.integer)
        and not isinstance(n_pairs, bool)
        and n_pairs >= 1
    ):
        raise ValueError(f"n_pairs must be a positive integer or 'auto', got {n_pairs!r}")
    if initial is not None and n_pairs == "auto":
        raise ValueError(
            "initial=(sigma, omega) fixes the order: it cannot be combined with n_pairs='auto'"
        )
    if static_term is None:
        static_term = not zero_initial_displacement
    elif static_term and zero_initial_displacement:
        raise ValueError(
            "static_term=True contradicts zero_initial_displacement=True: the static term is "
            "the response at t = 0 (x(0) = d u(0)); drop one of them (without a static term "
            "x(0) = 0 holds by construction)"
        )
    residual_pairs = ResidualPairs.parse(residual_pairs)
    residues = ResidueModel.parse(residues)
    if residues is ResidueModel.RANK_ONE and points is None:
        raise ValueError(
            "residues='rank_one' needs points=[(response point, input point), ...], one per channel"
        )
    if residues is ResidueModel.RANK_ONE and zero_initial_velocity:
        raise ValueError(
            "residues='rank_one' with zero_initial_velocity=True is not supported (the "
            "constraint is not linear in the mode shapes); drop one of them"
        )
    blocks = as_blocks(t, Y, uniform=initial is None)
    if points is not None:
        points = check_points(points, sum(Yb.shape[0] for _, Yb in blocks))
    inputs = check_inputs(blocks, inputs)
    tie_groups = check_tie_groups(blocks, tie_groups)
    options = dict(
        inputs=inputs,
        static_term=bool(static_term),
        zero_initial_velocity=bool(zero_initial_velocity),
        tie_groups=tie_groups,
        solver=solver,
    )
    if isinstance(n_pairs, str):
        free = select_order(blocks, max_pairs=max_pairs, residual_pairs=residual_pairs, **options)
    else:
        free = fit_blocks(blocks, int(n_pairs), initial=initial, **options)
    if residues is ResidueModel.FREE:
        return free
    return refine_rank_one(free, points)
