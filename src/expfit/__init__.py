"""expfit: one set of poles shared by many step (or input) responses.

Fits, to every channel c with shared poles p_k = -sigma_k + i omega_k (eq. 1-5
of "A generalized quarter car modelling approach with frame flexibility and
other nonlocal effects"),

    y_c(t) = sum_k Re(c_ck g_k(t)) + d_c u(t),

g_k the exact (first-order-hold) response of 1/(s - p_k) to the block's input
u (an ideal unit step by default, when the model is eq. 1), eliminating the
linear coefficients by variable projection, started from the Appendix B
incremental-DMD estimate, solved by Levenberg-Marquardt on a JAX-differentiated
objective.  It knows nothing of cars.

    >>> import expfit
    >>> fit = expfit.fit(t, Y, n_pairs=3)     # t: (n,), Y: (channels, n)
    >>> fit.sigma, fit.omega                  # 1/s, rad/s, ordered by omega
    >>> fit.residues, fit.static              # H_c(s) = sum r/(s-p) + conj + d
    >>> fit.admissible, fit.flags             # diagnostics as data

JAX runs in float64 on the CPU inside the package only (see
:func:`expfit.numerics`); importing expfit changes no global JAX setting.

Layout (imports point one way): ``basis``/``stepbasis`` -> ``problem`` ->
``projection`` -> ``solver`` -> ``diagnostics`` -> ``fixed_order`` -> ``order``
-> ``rank_one`` (the rank-one residue refinement) -> ``api`` (:func:`fit`);
``refit`` beside ``order``; ``status`` and
``validate`` are leaves.
"""

from expfit._numerics import in_numerics, numerics
from expfit.api import fit
from expfit.diagnostics import aliased_pairs, residual_pairs
from expfit.estimate import InitialEstimate, initial_estimate
from expfit.rank_one import refine_rank_one
from expfit.refit import BatchRefit, GradientRefit, refit, refit_batch
from expfit.result import FitResult, order_selection_lines
from expfit.solver import LevenbergMarquardt
from expfit.status import FitFlag, ResidualPairs, ResidueModel, SolverStatus
from expfit.stepbasis import residues_from_step_coefficients, step_basis, step_coefficients

__all__ = [
    "BatchRefit",
    "FitFlag",
    "FitResult",
    "GradientRefit",
    "InitialEstimate",
    "LevenbergMarquardt",
    "ResidualPairs",
    "ResidueModel",
    "SolverStatus",
    "fit",
    "in_numerics",
    "initial_estimate",
    "numerics",
    "order_selection_lines",
    "refit",
    "refine_rank_one",
    "refit_batch",
    "residual_pairs",
    "aliased_pairs",
    "residues_from_step_coefficients",
    "step_basis",
    "step_coefficients",
]
