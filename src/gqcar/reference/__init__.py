"""The flexible-frame reference vehicle: the stand-in for the paper's Adams model.

It produces the step tests (sampled exactly) and the exact H(s), Hn(s) and
G(s) that every identified model is checked against.  One job per module:
:mod:`~gqcar.reference.design` (what it is built from),
:mod:`~gqcar.reference.assembly` (the beam grillage, bodies and frame damping),
:mod:`~gqcar.reference.secondorder` (exact realisation and solves of
``M q'' + C q' + K q``), :mod:`~gqcar.reference.vehicle` (the response API),
:mod:`~gqcar.reference.modes` (modes and their names),
:mod:`~gqcar.reference.force` (non-ideal rig forces).
"""

from gqcar.reference.design import FOX_DESIGN, FrameDesign, RigidBody
from gqcar.reference.force import IDEAL_STEP, ActuatorForce, with_noise
from gqcar.reference.modes import VehicleMode, format_modes
from gqcar.reference.vehicle import ReferenceVehicle, build_reference, fox_like, soft_frame_like

__all__ = [
    "ActuatorForce",
    "IDEAL_STEP",
    "soft_frame_like",
    "with_noise",
    "FOX_DESIGN",
    "FrameDesign",
    "ReferenceVehicle",
    "RigidBody",
    "VehicleMode",
    "build_reference",
    "fox_like",
    "format_modes",
]
