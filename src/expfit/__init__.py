"""expfit: one set of decay rates and frequencies shared by many step responses.

Fits ``x_c(t) = R_c0 + sum_k e^{-sigma_k t}(R_c,2k-1 sin w_k t + R_c,2k cos w_k t)``
to every channel c with shared ``(sigma_k, w_k)`` (eq. 1-5 of the generalized
quarter-car paper), eliminating the linear coefficients R by variable
projection, started from the Appendix B incremental-DMD estimate, solved by
Levenberg-Marquardt on a JAX-differentiated objective.  It knows nothing of
cars.

    >>> import expfit
    >>> fit = expfit.fit(t, Y, n_pairs=3)     # t: (n,), Y: (channels, n)
    >>> fit.sigma, fit.omega                  # 1/s, rad/s, ordered by omega

JAX runs in float64 on the CPU inside the package only (see
:func:`expfit.numerics`); importing expfit changes no global JAX setting.
"""

from expfit._numerics import numerics
from expfit.estimate import InitialEstimate, initial_estimate
from expfit.fit import fit
from expfit.refit import BatchRefit, GradientRefit, refit, refit_batch
from expfit.result import FitResult
from expfit.solver import LevenbergMarquardt

__all__ = [
    "BatchRefit",
    "FitResult",
    "GradientRefit",
    "InitialEstimate",
    "LevenbergMarquardt",
    "fit",
    "initial_estimate",
    "numerics",
    "refit",
    "refit_batch",
]
