"""Linear time-invariant systems that know nothing of cars.

:class:`StateSpace` with python-control's vocabulary (``poles``, ``dcgain``,
``frequency_response``, ``step_response``) and balanced model-order reduction
(``hsvd``, ``balred``), poles as modes and the wheel-hop pick (``modes``).
"""

from gqcar.lti.modes import (
    HOP_BAND_HZ,
    HOP_MAX_DAMPING,
    Mode,
    NoWheelHopError,
    modes_of,
    real_poles,
    wheel_hop_mode,
)
from gqcar.lti.reduction import BalredResult, balred, hankel_singular_values
from gqcar.lti.statespace import StateSpace

__all__ = [
    "HOP_BAND_HZ",
    "HOP_MAX_DAMPING",
    "BalredResult",
    "Mode",
    "NoWheelHopError",
    "StateSpace",
    "balred",
    "hankel_singular_values",
    "modes_of",
    "real_poles",
    "wheel_hop_mode",
]
