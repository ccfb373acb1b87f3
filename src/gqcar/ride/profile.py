"""A measured road profile driven over in time: output histories and their RMS.

The four wheel inputs at a speed (:func:`gqcar.ride.road.profile_inputs`: the
car starts at rest, the rear wheels see each track ``wheelbase / v`` later)
are sampled every ``dt_s``.  The response of every output
(:mod:`gqcar.ride.response`, generalized model and classic quarter car) is
the linear convolution with its impulse response, computed by FFT:

* after the profile the inputs are brought back to zero by a raised-cosine
  ramp of :data:`RAMP_S` (no jump, so the band-limited interpolation of the
  samples does not ring back into the record), then zeros;
* the record is zero-padded by ``max(PAD_MIN_S, PAD_DECAYS / sigma_min)`` so that
  the circular convolution equals the linear one from rest to within
  ``e^-PAD_DECAYS`` of the slowest fitted decay ``sigma_min``;
* ``Y(f) = T(j 2 pi f) U(f)`` on the FFT grid, back-transformed, cut to the record.

This works for every fit (constrained or not: only ``H(j w)`` is needed).
``tests/test_ride_profile.py`` checks it against ``scipy.signal.lsim`` of the
classic quarter car's and the chain's state spaces.  RMS values are over the
record ``0 <= t <= length / v``; the W_k-weighted acceleration is the
acceleration filtered by W_k (causal, the same FFT product).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from expfit import numerics
from gqcar.modal import ModalModel
from gqcar.params import CarParameters, Geometry
from gqcar.receptance import receptance_frequency_response
from gqcar.ride.response import outputs_from_receptance, quarter_car_outputs
from gqcar.ride.road import RoadProfile, profile_inputs
from gqcar.ride.statics import GRAVITY_MPS2, mass_properties, rigid_jacobian, static_sprung_loads
from gqcar.ride.weighting import wk

__all__ = ["PAD_DECAYS", "PAD_MIN_S", "RAMP_S", "ProfileResponse", "fft_response", "simulate"]

RAMP_S = 1.0
"""Raised-cosine return of the inputs to zero after the profile (s)."""
PAD_MIN_S = 20.0
"""Least zero padding after the ramp (s)."""
PAD_DECAYS = 30.0
"""Padding in units of the slowest fitted decay time 1/sigma_min."""

_OUTPUTS = ("body_displacement", "body_acceleration", "tyre_load", "suspension_travel")


@dataclass(frozen=True, eq=False)
class ProfileResponse:
    """Histories (4, n) per output and model; ``rms[model][metric]`` (4,) over the record.

    ``series[model]`` has ``a_w`` (W_k-weighted acceleration, m/s^2), ``a``,
    ``body`` (m), ``tyre_load`` (dynamic, N), ``travel`` (m); model
    ``"generalized"`` or ``"quarter_car"``.
    """

    t_s: np.ndarray
    inputs_m: np.ndarray
    series: dict
    rms: dict
    static_tyre_load_N: np.ndarray
    sprung_mass_kg: np.ndarray


def fft_response(transfer, u: np.ndarray, dt_s: float, pad_s: float) -> np.ndarray:
    """Linear response of ``transfer(s) -> (F, p, e)`` to inputs ``u`` (e, n) from rest, (p, n).

    The inputs get the raised-cosine ramp to zero and ``pad_s`` of zeros (module
    docstring); ``transfer`` is evaluated once on the FFT grid.
    """
    e, n = u.shape
    nr = int(math.ceil(RAMP_S / dt_s))
    ramp = 0.5 * (1.0 + np.cos(math.pi * np.arange(1, nr + 1) / (nr + 1)))
    ext = np.concatenate([u, u[:, -1:] * ramp[None, :]], axis=1)
    N = scipy.fft.next_fast_len(ext.shape[1] + int(math.ceil(pad_s / dt_s)), real=True)
    Uf = scipy.fft.rfft(ext, N, axis=1)  # (e, F)
    f = scipy.fft.rfftfreq(N, dt_s)
    T = np.asarray(transfer(2j * math.pi * f))  # (F, p, e)
    Yf = np.einsum("kpe,ek->pk", T, Uf)
    return scipy.fft.irfft(Yf, N, axis=1)[:, :n]


def simulate(
    model: ModalModel,
    car: CarParameters,
    profile: RoadProfile,
    speed_mps: float,
    dt_s: float = 1e-3,
    geometry: Geometry | None = None,
) -> ProfileResponse:
    """Drive over ``profile`` at ``speed_mps``: both models' outputs in time (module docstring).

    Raises:
        ValueError: no geometry, non-positive speed or time step.
    """
    geometry = geometry or car.geometry
    if geometry is None:
        raise ValueError("a road profile needs the car's [geometry] (wheelbase_m, track_m)")
    if not (speed_mps > 0 and dt_s > 0):
        raise ValueError(f"speed and time step must be positive, got {speed_mps}, {dt_s}")
    t, u = profile_inputs(profile, speed_mps, geometry.wheelbase_m, dt_s)
    p = car.corner_arrays()
    mass = mass_properties(model, geometry)
    pad = max(PAD_MIN_S, PAD_DECAYS / float(np.min(model.sigma)))
    with numerics():
        k_eff = p.k_new * p.k_t / (p.k_new + p.k_t)
        sprung = np.asarray(static_sprung_loads(mass.matrix[0], rigid_jacobian(geometry), k_eff))
        m_s = sprung / GRAVITY_MPS2

        def gen(s):
            o = outputs_from_receptance(receptance_frequency_response(model, s), p, s)
            return np.concatenate([np.asarray(getattr(o, k)) for k in _OUTPUTS], axis=1)

        def qc(s):
            o = quarter_car_outputs(m_s, p, s)
            return np.concatenate(
                [np.asarray(getattr(o, k))[:, :, None] * np.eye(4) for k in _OUTPUTS], axis=1
            )

        def weighted(tf):
            def inner(s):
                T = tf(s)
                acc = T[:, 4:8].copy()
                T[:, 4:8] *= wk(s.imag / (2 * math.pi))[:, None, None]  # the acceleration rows
                return np.concatenate([T, acc], axis=1)

            return inner

        series, rms = {}, {}
        for tag, tf in (("generalized", gen), ("quarter_car", qc)):
            y = fft_response(weighted(tf), u, dt_s, pad)
            parts = dict(
                zip(("body", "a_w", "tyre_load", "travel", "a"), np.split(y, 5), strict=True)
            )
            series[tag] = parts
            rms[tag] = {k: np.sqrt(np.mean(v**2, axis=1)) for k, v in parts.items()}
    return ProfileResponse(t, u, series, rms, sprung + p.m_u * GRAVITY_MPS2, m_s)
