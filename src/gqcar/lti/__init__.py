"""Linear time-invariant systems that know nothing of cars.

:class:`StateSpace` with python-control's vocabulary (``poles``, ``dcgain``,
``frequency_response``, ``step_response``) and balanced model-order reduction
(``hsvd``, ``balred``).
"""

from gqcar.lti.reduction import BalredResult, balred, hankel_singular_values
from gqcar.lti.statespace import StateSpace

__all__ = ["BalredResult", "StateSpace", "balred", "hankel_singular_values"]
