"""Ride comfort and road holding on ISO 8608 roads (four wheels, wheelbase delay).

Data flow: road spectra and the four contact points (:mod:`~gqcar.ride.road`) ->
transfer from the ground to each output (:mod:`~gqcar.ride.response`, the
paper's eq. 12-25 pointwise) -> PSDs and RMS, ISO 2631-1 W_k weighted
(:mod:`~gqcar.ride.weighting`, :mod:`~gqcar.ride.metrics`), beside the classic
quarter car; static loads from the fit (:mod:`~gqcar.ride.statics`); measured
profiles in time (:mod:`~gqcar.ride.profile`).
"""

from gqcar.ride.metrics import METRICS, RideResult, RoadSpec, ride, ride_batch
from gqcar.ride.response import (
    CornerParameters,
    Outputs,
    outputs_from_receptance,
    quarter_car_outputs,
    vehicle_outputs,
)
from gqcar.ride.road import (
    ISO8608_BAND_CYCLES_PER_M,
    ISO8608_GD_N0_M3,
    Coherence,
    RoadProfile,
    coherence,
    input_cross_spectrum,
    iso8608_psd,
    read_profile,
    temporal_psd,
)
from gqcar.ride.statics import MassProperties, mass_properties
from gqcar.ride.weighting import WK, weighting, wk

__all__ = [
    "ISO8608_BAND_CYCLES_PER_M",
    "ISO8608_GD_N0_M3",
    "METRICS",
    "WK",
    "Coherence",
    "CornerParameters",
    "MassProperties",
    "Outputs",
    "RideResult",
    "RoadProfile",
    "RoadSpec",
    "coherence",
    "input_cross_spectrum",
    "iso8608_psd",
    "mass_properties",
    "outputs_from_receptance",
    "quarter_car_outputs",
    "read_profile",
    "ride",
    "ride_batch",
    "temporal_psd",
    "vehicle_outputs",
    "weighting",
    "wk",
]
