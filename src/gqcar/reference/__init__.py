"""The flexible-frame reference vehicle: the stand-in for the paper's Adams model.

It produces the step tests (sampled exactly) and the exact H(s), Hn(s) and
G(s) that every identified model is checked against.
"""

from gqcar.reference.force import IDEAL_STEP, ActuatorForce, with_noise
from gqcar.reference.vehicle import (
    FOX_DESIGN,
    FrameDesign,
    Mode,
    ReferenceVehicle,
    RigidBody,
    build_reference,
    format_modes,
    fox_like,
    soft_frame_like,
)

__all__ = [
    "ActuatorForce",
    "IDEAL_STEP",
    "soft_frame_like",
    "with_noise",
    "FOX_DESIGN",
    "FrameDesign",
    "Mode",
    "ReferenceVehicle",
    "RigidBody",
    "build_reference",
    "fox_like",
    "format_modes",
]
