"""Ride and road-holding metrics on an ISO 8608 road, generalized model and classic quarter car.

For an output ``y = T(s) U_g`` (:mod:`gqcar.ride.response`) and the one-sided
cross-spectral matrix ``S_uu(f)`` of the four wheel inputs (:mod:`gqcar.ride.road`)
the one-sided PSD of output ``p`` is::

    S_p(f) = sum_ij T_pi(j 2 pi f) S_ij(f) conj(T_pj(j 2 pi f)),    RMS_p^2 = int S_p(f) df.

Metrics per corner and speed:

* ``a_w_rms_mps2``: body vertical acceleration at B_i, ISO 2631-1 W_k weighted
  (:mod:`gqcar.ride.weighting`): ``int |W_k|^2 S_a df``;
* ``a_rms_mps2``: the same unweighted;
* ``tyre_load_rms_N``: dynamic tyre load ``Dt (U_g - X_u)``; and relative to the
  static tyre load (:mod:`gqcar.ride.statics`);
* ``travel_rms_m``: suspension travel (working space) ``X - X_u``;
* ``body_rms_m``: body displacement.

The classic quarter car of each corner (its new suspension, wheel and tyre,
sprung mass = the corner's static sprung load / g) runs on that corner's own
track, so it sees the same single-track PSD but neither the other wheels nor
the frame.

Integration
-----------
Over the spatial band ``band_cycles_per_m`` (default ISO 8608's 0.011-2.83
cycles/m; the road PSD is zero outside, see :mod:`gqcar.ride.road`), on one grid
of ``n_points`` log-spaced spatial frequencies shared by all speeds (``f = v n``),
by the trapezoidal rule in ``ln n`` (``df = f d ln n``).  The integrand is smooth
in ``ln n`` (the narrowest resonances have widths ``~ zeta`` in ``ln f``), the
rule's error is ``O(h^2)`` from the band edges; the default grid gives a
relative change below 1e-6 when doubled (``tests/test_ride_metrics.py``).

Everything is computed in one jitted call: ``jax.vmap`` over the parameter
variants of :func:`ride_batch` of a kernel that broadcasts over speeds and
frequencies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from expfit import numerics
from gqcar.corners import CORNERS
from gqcar.modal import ModalModel
from gqcar.params import CarParameters, CornerParameters, Geometry
from gqcar.receptance import receptance_frequency_response
from gqcar.ride.response import outputs_from_receptance, quarter_car_outputs
from gqcar.ride.road import (
    ISO8608_BAND_CYCLES_PER_M,
    Coherence,
    input_cross_spectrum,
    road_class,
)
from gqcar.ride.statics import (
    GRAVITY_MPS2,
    MassProperties,
    mass_properties,
    rigid_jacobian,
    static_sprung_loads,
)
from gqcar.ride.weighting import wk

__all__ = [
    "DEFAULT_N_POINTS",
    "METRICS",
    "RideResult",
    "RoadSpec",
    "log_grid",
    "ride",
    "ride_batch",
    "ride_function",
]

DEFAULT_N_POINTS = 2001
"""Spatial-frequency grid points over the band (see *Integration*)."""
METRICS = ("a_w_rms_mps2", "a_rms_mps2", "tyre_load_rms_N", "travel_rms_m", "body_rms_m")
"""Per-corner RMS metrics, in the order of the kernel's output."""


@dataclass(frozen=True)
class RoadSpec:
    """An ISO 8608 road: class, waviness, left-right coherence and the band integrated."""

    road_class: str = "C"
    coherence: Coherence = Coherence.INDEPENDENT
    waviness: float = 2.0
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M

    @property
    def gd_n0_m3(self) -> float:
        return road_class(self.road_class)


def log_grid(
    band: tuple[float, float], n_points: int = DEFAULT_N_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """``(n, w)``: log-spaced points over ``band`` and trapezoid weights in ``ln n``.

    ``int F(n) dn ~= sum_k w_k n_k F(n_k)``.
    """
    if n_points < 3:
        raise ValueError(f"n_points must be >= 3, got {n_points}")
    lo, hi = band
    u = np.linspace(math.log(lo), math.log(hi), n_points)
    w = np.full(n_points, u[1] - u[0])
    w[[0, -1]] *= 0.5
    return np.exp(u), w


def _psd_full(T, S):
    """diag(T S T^H).real: (..., F, 4) from T, S (..., F, 4, 4)."""
    return jnp.real(jnp.einsum("...pi,...ij,...pj->...p", T, S, jnp.conj(T)))


def _kernel(H, s, Suu, wk2, wq, J, mass_row, p: CornerParameters):
    """One variant: PSDs (V, F, 4) and RMS (V, 4) of both models (module docstring)."""
    k_eff = p.k_new * p.k_t / (p.k_new + p.k_t)
    sprung = static_sprung_loads(mass_row, J, k_eff)
    m_s = sprung / GRAVITY_MPS2
    static = sprung + p.m_u * GRAVITY_MPS2

    gen = outputs_from_receptance(H, p, s)
    qc = quarter_car_outputs(m_s, p, s)
    own = jnp.real(jnp.diagonal(Suu, axis1=-2, axis2=-1))  # (V, F, 4) single-track PSD

    def gen_psd(T):
        return _psd_full(T, Suu)

    def qc_psd(T):
        return jnp.abs(T) ** 2 * own

    out = {}
    for tag, psd, o in (("generalized", gen_psd, gen), ("quarter_car", qc_psd, qc)):
        sa = psd(o.body_acceleration)
        saw = wk2[..., None] * sa
        spsd = {
            "a_w": saw,
            "a": sa,
            "tyre_load": psd(o.tyre_load),
            "travel": psd(o.suspension_travel),
            "body": psd(o.body_displacement),
        }
        rms = {k: jnp.sqrt(jnp.sum(wq[..., None] * v, axis=-2)) for k, v in spsd.items()}
        out[tag] = (spsd, rms)
    return out, static, m_s


_batched = jax.jit(jax.vmap(_kernel, in_axes=(None,) * 7 + (0,)))


@dataclass(frozen=True, eq=False)
class RideResult:
    """Outcome of :func:`ride_batch`: variants x speeds x corners.

    Attributes:
        speeds_mps: (V,) speeds.
        n_cycles_per_m: (F,) spatial-frequency grid; ``freq_hz`` (V, F) = v n.
        rms: ``rms[model][metric]`` (N, V, 4), model ``"generalized"`` or
            ``"quarter_car"``, metric one of :data:`METRICS`.
        psd: ``psd[model][name]`` (N, V, F, 4) one-sided PSDs, name ``a_w``
            ((m/s^2)^2/Hz, weighted), ``a``, ``tyre_load`` (N^2/Hz), ``travel``,
            ``body`` (m^2/Hz).
        static_tyre_load_N: (N, 4); ``sprung_mass_kg`` (N, 4): the quarter cars'.
        mass: the rigid-body estimate (:mod:`gqcar.ride.statics`).
        road: the road; ``geometry`` the car's.
    """

    speeds_mps: np.ndarray
    n_cycles_per_m: np.ndarray
    freq_hz: np.ndarray
    rms: dict
    psd: dict
    static_tyre_load_N: np.ndarray
    sprung_mass_kg: np.ndarray
    mass: MassProperties
    road: RoadSpec
    geometry: Geometry
    info: dict = field(default_factory=dict)

    def relative_tyre_load(self, model: str = "generalized") -> np.ndarray:
        """Dynamic tyre load RMS / static tyre load, (N, V, 4)."""
        return self.rms[model]["tyre_load_rms_N"] / self.static_tyre_load_N[:, None, :]

    def to_json(self, variant: int = 0) -> dict:
        """``ride.json`` content of one variant (``docs/formats.md``)."""

        def corners(model: str) -> dict:
            rel = self.relative_tyre_load(model)[variant]
            d = {}
            for i, c in enumerate(CORNERS):
                d[c] = {m: self.rms[model][m][variant, :, i].tolist() for m in METRICS}
                d[c]["tyre_load_rel"] = rel[:, i].tolist()
                d[c]["static_tyre_load_N"] = float(self.static_tyre_load_N[variant, i])
            return d

        doc = {"format": "gqcar.ride/1", "speeds_mps": self.speeds_mps.tolist()}
        doc.update(corners("generalized"))
        qc = corners("quarter_car")
        for i, c in enumerate(CORNERS):
            qc[c]["sprung_mass_kg"] = float(self.sprung_mass_kg[variant, i])
        doc["quarter_car"] = qc
        doc["road"] = {
            "iso8608_class": self.road.road_class,
            "gd_n0_m3": self.road.gd_n0_m3,
            "n0_cycles_per_m": 0.1,
            "waviness": self.road.waviness,
            "coherence": self.road.coherence.value,
            "band_cycles_per_m": list(self.road.band_cycles_per_m),
        }
        doc["geometry"] = {
            "wheelbase_m": self.geometry.wheelbase_m,
            "track_m": self.geometry.track_m,
        }
        doc["static"] = {
            "sprung_mass_kg": self.mass.mass_kg,
            "x_cg_m": self.mass.x_cg_m,
            "y_cg_m": self.mass.y_cg_m,
            "method": "rigid-body mass line of the fitted H and the [geometry]; "
            "loads of the rigid body on suspension and tyre springs in series",
        }
        doc["weighting"] = "ISO 2631-1 W_k"
        doc["units"] = {
            "a_w_rms_mps2": "m/s^2",
            "a_rms_mps2": "m/s^2",
            "tyre_load_rms_N": "N",
            "tyre_load_rel": "1 (dynamic RMS / static tyre load)",
            "travel_rms_m": "m",
            "body_rms_m": "m",
        }
        doc["info"] = self.info
        return doc


def _speeds(speeds_mps) -> np.ndarray:
    v = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"speeds must be positive finite numbers, got {speeds_mps!r}")
    return v


def _prepare(model, geometry, speeds_mps, road, n_points):
    """Everything that does not depend on the suspension: grids, H, input spectra, W_k."""
    if geometry is None:
        raise ValueError(
            "the ride analysis needs the car's [geometry] (wheelbase_m, track_m) in the car TOML"
        )
    v = _speeds(speeds_mps)
    n, wn = log_grid(road.band_cycles_per_m, n_points)
    f = v[:, None] * n[None, :]  # (V, F)
    s = 2j * math.pi * f
    H = receptance_frequency_response(model, s.ravel()).reshape(*s.shape, 4, 4)
    Suu = np.stack(
        [
            input_cross_spectrum(
                f[k],
                v[k],
                road.gd_n0_m3,
                geometry.wheelbase_m,
                geometry.track_m,
                road.coherence,
                road.waviness,
            )
            for k in range(v.size)
        ]
    )
    wk2 = np.abs(wk(f)) ** 2
    wq = wn[None, :] * f
    mass = mass_properties(model, geometry)
    J = rigid_jacobian(geometry)
    return v, n, f, (H, s, Suu, wk2, wq, J, mass.matrix[0]), mass


def ride_function(
    model: ModalModel,
    geometry: Geometry,
    speeds_mps,
    road: RoadSpec | None = None,
    n_points: int = DEFAULT_N_POINTS,
):
    """A traceable ``f(p: CornerParameters) -> (rms, static_tyre_load_N)`` for tuning.

    ``rms[model][name]`` (V, 4), model ``"generalized"`` / ``"quarter_car"``, name
    ``a_w``, ``a``, ``tyre_load``, ``travel``, ``body`` (module docstring).  The
    body's ``H`` and the road are fixed; ``f`` is ``jax.jit``/``jax.grad``-able in
    the per-corner parameters (e.g. a weighted-acceleration objective with a
    tyre-load constraint).  Call it inside ``expfit.numerics()``.
    """
    _, _, _, args, _ = _prepare(model, geometry, speeds_mps, road or RoadSpec(), n_points)

    def f(p: CornerParameters):
        out, static, _ = _kernel(*args, p)
        return {tag: out[tag][1] for tag in out}, static

    return f


def ride_batch(
    model: ModalModel,
    cars: Sequence[CarParameters],
    speeds_mps,
    road: RoadSpec | None = None,
    *,
    geometry: Geometry | None = None,
    n_points: int = DEFAULT_N_POINTS,
) -> RideResult:
    """Ride metrics for every car of ``cars`` (variants of one body) at every speed.

    ``geometry`` defaults to the first car's ``[geometry]``.  One jitted,
    vmapped call over the variants.

    Raises:
        ValueError: no geometry, bad speeds or grid.
    """
    road = road or RoadSpec()
    cars = list(cars)
    geometry = geometry or cars[0].geometry
    v, n, f, args, mass = _prepare(model, geometry, speeds_mps, road, n_points)
    per_car = [c.corner_arrays() for c in cars]
    params = CornerParameters(*(np.stack(a) for a in zip(*per_car, strict=True)))
    with numerics():
        out, static, m_s = _batched(*args, params)
        out = jax.tree_util.tree_map(np.asarray, out)
    names = {"a_w": "a_w_rms_mps2", "a": "a_rms_mps2", "tyre_load": "tyre_load_rms_N"}
    names.update({"travel": "travel_rms_m", "body": "body_rms_m"})
    rms = {tag: {names[k]: val for k, val in out[tag][1].items()} for tag in out}
    psd = {tag: dict(out[tag][0]) for tag in out}
    return RideResult(
        speeds_mps=v,
        n_cycles_per_m=n,
        freq_hz=f,
        rms=rms,
        psd=psd,
        static_tyre_load_N=np.asarray(static),
        sprung_mass_kg=np.asarray(m_s),
        mass=mass,
        road=road,
        geometry=geometry,
        info={"n_points": int(n_points)},
    )


def ride(
    model: ModalModel,
    car: CarParameters,
    speeds_mps,
    road: RoadSpec | None = None,
    **kwargs,
) -> RideResult:
    """:func:`ride_batch` for one car (variant axis of length 1)."""
    return ride_batch(model, [car], speeds_mps, road, **kwargs)
