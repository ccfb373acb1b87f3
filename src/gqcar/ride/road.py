"""Road input: ISO 8608 spectra, the four contact points, measured profiles.

Displacement PSD (ISO 8608, one-sided, spatial frequency ``n`` in cycles/m)::

    G_d(n) = G_d(n0) (n / n0)^-w,     n0 = 0.1 cycles/m,  w = 2 (default)

with ``G_d(n0)`` the geometric mean of the class (:data:`ISO8608_GD_N0_M3`,
classes A-H: 16, 64, ..., 262 144 x 1e-6 m^3).  ISO 8608 classifies roads on
``0.011 <= n <= 2.83`` cycles/m (wavelengths 90 m to 0.35 m,
:data:`ISO8608_BAND_CYCLES_PER_M`); the ride metrics integrate over that band:
longer waves are not road roughness but topography, shorter ones are filtered
by the tyre's contact patch (a point-contact tyre with a dashpot would
otherwise see an unbounded tyre-load variance, since ``c_t u'`` has a white
PSD under ``n^-2``).

At speed ``v`` (m/s) the time frequency is ``f = v n`` and the temporal PSD
(m^2/Hz, one-sided) is ``G_t(f) = G_d(f / v) / v``.

Four contact points
-------------------
The wheels FL, FR, RL, RR run on two tracks (left, right) ``track_m`` apart; the
rear wheel of a track sees the front wheel's input ``tau = wheelbase_m / v``
later, ``u_R(t) = u_F(t - tau)``.  The one-sided cross-spectral matrix of the
four inputs ``U_i = e^{-j w tau_i} U_track(i)`` (``tau_i = 0`` front, ``tau`` rear)
is::

    S_ij(f) = G_t(f) Gamma_ij(n) exp(-j 2 pi f (tau_i - tau_j)),

``Gamma_ij = 1`` for two wheels on the same track and ``gamma(n)`` for wheels on
different tracks, ``gamma`` the left-right coherence (real: the road statistics
are symmetric between the tracks).  Models (:class:`Coherence`):

* ``independent``: ``gamma = 0`` (uncorrelated tracks, the most roll input);
* ``coherent``: ``gamma = 1`` (both tracks the same profile, no roll input);
* ``isotropic``: the road surface is a homogeneous *isotropic* 2-D random
  field whose section along any line has the ISO 8608 PSD.  For
  ``G_d ~ n^-w`` the 2-D PSD is ``~ |k|^-(w+1)`` and the coherence of two
  parallel tracks a distance ``B`` apart is (Kamash and Robson, "The
  application of isotropy in road surface modelling", J. Sound Vib. 57(1),
  1978; the general-``w`` form is the integral ``int_0^inf cos(b y) (a^2 +
  y^2)^-(nu+1/2) dy``, Gradshteyn-Ryzhik 3.771.2)::

      gamma(n) = 2^(1-nu) / Gamma(nu) x^nu K_nu(x),   x = 2 pi n B,  nu = w / 2,

  for ``w = 2``: ``gamma = x K_1(x)``: 1 for long waves, falling to 0.5 at
  ``x = 1.6`` (``n ~ 0.28`` cycles/m for ``B = 0.9`` m).

Measured profiles
-----------------
:func:`read_profile` reads a CSV with columns ``distance_m``, ``left_mm``,
``right_mm`` (height of the left and right track at that distance, mm;
uniform or not, increasing distance).  :func:`profile_inputs` turns it into
the four wheel inputs at a speed, sampled uniformly in time.
"""

from __future__ import annotations

import csv
import enum
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.special as sps

from gqcar.errors import InputError

__all__ = [
    "ISO8608_BAND_CYCLES_PER_M",
    "ISO8608_GD_N0_M3",
    "ISO8608_N0_CYCLES_PER_M",
    "Coherence",
    "RoadProfile",
    "coherence",
    "input_cross_spectrum",
    "iso8608_psd",
    "profile_inputs",
    "random_profile",
    "read_profile",
    "road_class",
    "temporal_psd",
]

ISO8608_N0_CYCLES_PER_M = 0.1
"""Reference spatial frequency n0 of ISO 8608 (cycles/m)."""
ISO8608_GD_N0_M3: dict[str, float] = {c: 16e-6 * 4.0**k for k, c in enumerate("ABCDEFGH")}
"""Geometric mean of G_d(n0) per class, m^3 (A: 16e-6 ... H: 262144e-6)."""
ISO8608_BAND_CYCLES_PER_M = (0.011, 2.83)
"""Spatial-frequency band of the ISO 8608 classification (wavelengths 90 m to 0.35 m)."""

PROFILE_COLUMNS = ("distance_m", "left_mm", "right_mm")
_TRACK_OF_CORNER = np.array([0, 1, 0, 1])  # FL, FR on left/right; RL, RR likewise
_REAR = np.array([0.0, 0.0, 1.0, 1.0])


class Coherence(enum.Enum):
    """Left-right coherence model of the two wheel tracks (module docstring)."""

    INDEPENDENT = "independent"
    COHERENT = "coherent"
    ISOTROPIC = "isotropic"

    @classmethod
    def parse(cls, text: str | Coherence) -> Coherence:
        if isinstance(text, Coherence):
            return text
        try:
            return cls(str(text).strip().lower())
        except ValueError:
            names = ", ".join(m.value for m in cls)
            raise InputError(f"--coherence: must be one of {names}, got {text!r}") from None


def road_class(name: str) -> float:
    """``G_d(n0)`` (m^3) of an ISO 8608 class ``"A"`` .. ``"H"``; InputError otherwise."""
    key = str(name).strip().upper()
    if key not in ISO8608_GD_N0_M3:
        raise InputError(f"--road: must be an ISO 8608 class A..H, got {name!r}")
    return ISO8608_GD_N0_M3[key]


def iso8608_psd(n: np.ndarray, gd_n0_m3: float, waviness: float = 2.0) -> np.ndarray:
    """One-sided displacement PSD ``G_d(n) = G_d(n0) (n/n0)^-w`` in m^3 (m^2 per cycle/m)."""
    n = np.asarray(n, dtype=float)
    return gd_n0_m3 * (n / ISO8608_N0_CYCLES_PER_M) ** (-waviness)


def temporal_psd(
    f_hz: np.ndarray, speed_mps: float | np.ndarray, gd_n0_m3: float, waviness: float = 2.0
) -> np.ndarray:
    """One-sided temporal PSD of one track at ``speed_mps``: ``G_d(f/v) / v`` in m^2/Hz."""
    v = np.asarray(speed_mps, dtype=float)
    return iso8608_psd(np.asarray(f_hz, dtype=float) / v, gd_n0_m3, waviness) / v


def coherence(
    n: np.ndarray, track_m: float, model: Coherence | str, waviness: float = 2.0
) -> np.ndarray:
    """Left-right coherence ``gamma(n)`` of the two tracks (module docstring), same shape as n."""
    model = Coherence.parse(model)
    n = np.asarray(n, dtype=float)
    if model is Coherence.INDEPENDENT:
        return np.zeros_like(n)
    if model is Coherence.COHERENT:
        return np.ones_like(n)
    nu = 0.5 * waviness
    x = 2.0 * math.pi * n * track_m
    with np.errstate(invalid="ignore", over="ignore"):
        g = 2.0 ** (1.0 - nu) / math.gamma(nu) * x**nu * sps.kv(nu, x)
    # x -> 0: x^nu K_nu(x) -> 2^(nu-1) Gamma(nu); large x: K_nu underflows to 0
    return np.where(x < 1e-300, 1.0, np.nan_to_num(g, nan=0.0))


def input_cross_spectrum(
    f_hz: np.ndarray,
    speed_mps: float,
    gd_n0_m3: float,
    wheelbase_m: float,
    track_m: float,
    model: Coherence | str,
    waviness: float = 2.0,
) -> np.ndarray:
    """One-sided cross-spectral matrix of the four wheel inputs, (len(f), 4, 4) m^2/Hz.

    ``S[k, i, j] = E[U_i U_j^*]`` per hertz (module docstring); Hermitian, real
    diagonal ``G_t(f)``.  Corner order FL, FR, RL, RR.
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    v = float(speed_mps)
    gt = temporal_psd(f, v, gd_n0_m3, waviness)
    gam = coherence(f / v, track_m, model, waviness)
    same = _TRACK_OF_CORNER[:, None] == _TRACK_OF_CORNER[None, :]
    Gam = np.where(same[None], 1.0, gam[:, None, None])
    tau = _REAR * wheelbase_m / v
    phase = np.exp(-2j * math.pi * f[:, None, None] * (tau[:, None] - tau[None, :])[None])
    return gt[:, None, None] * Gam * phase


# ----------------------------------------------------------------------------- profiles


@dataclass(frozen=True, eq=False)
class RoadProfile:
    """Heights of the left and right track (m) over distance (m), increasing."""

    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    source: str = ""

    @property
    def length_m(self) -> float:
        return float(self.distance_m[-1] - self.distance_m[0])


def read_profile(path: str | os.PathLike) -> RoadProfile:
    """Read a road-profile CSV (columns ``distance_m``, ``left_mm``, ``right_mm``).

    Raises:
        InputError: unreadable file, missing column, a value that is not a finite
            number (naming row and column), distance not increasing, fewer than 2 rows.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{name}: cannot read as UTF-8 text: {e}") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputError(f"{name}: empty file (expected a header {', '.join(PROFILE_COLUMNS)})")
    header = [h.strip() for h in rows[0]]
    for col in PROFILE_COLUMNS:
        if col not in header:
            raise InputError(
                f"{name}: missing column {col!r} (expected {', '.join(PROFILE_COLUMNS)})"
            )
    idx = [header.index(c) for c in PROFILE_COLUMNS]
    data = np.empty((len(rows) - 1, 3))
    for r, row in enumerate(rows[1:], start=2):
        for j, (col, i) in enumerate(zip(PROFILE_COLUMNS, idx, strict=True)):
            try:
                x = float(row[i])
            except (IndexError, ValueError):
                x = math.nan
            if not math.isfinite(x):
                cell = row[i] if i < len(row) else ""
                raise InputError(f"{name}: row {r}, column {col}: not a finite number: {cell!r}")
            data[r - 2, j] = x
    if data.shape[0] < 2:
        raise InputError(f"{name}: needs at least 2 rows of data, got {data.shape[0]}")
    bad = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if bad.size:
        raise InputError(
            f"{name}: row {bad[0] + 3}, column distance_m: distance must increase "
            f"({data[bad[0] + 1, 0]} after {data[bad[0], 0]})"
        )
    return RoadProfile(data[:, 0], data[:, 1] * 1e-3, data[:, 2] * 1e-3, source=name)


def profile_inputs(
    profile: RoadProfile, speed_mps: float, wheelbase_m: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, u)``: the four wheel inputs (4, n) in m, sampled every ``dt_s`` from rest.

    The front axle is at the profile's first distance at ``t = 0``; the rear
    axle ``wheelbase_m`` behind it.  The car starts at rest on level ground at
    the first height of each track: heights are taken relative to it, and the
    road behind the start is level (so the rear wheels see 0 until they reach
    the start).  Linear interpolation between the profile's points.
    """
    d0 = profile.distance_m[0]
    t = np.arange(int(math.floor(profile.length_m / speed_mps / dt_s)) + 1) * dt_s
    x = d0 + speed_mps * t
    out = np.empty((4, t.size))
    for track, h in ((0, profile.left_m), (1, profile.right_m)):
        rel = h - h[0]
        out[track] = np.interp(x, profile.distance_m, rel)
        out[track + 2] = np.interp(x - wheelbase_m, profile.distance_m, rel, left=0.0)
    return t, out


def random_profile(
    gd_n0_m3: float,
    length_m: float,
    track_m: float,
    model: Coherence | str,
    rng: np.random.Generator,
    band_cycles_per_m: tuple[float, float] = ISO8608_BAND_CYCLES_PER_M,
    waviness: float = 2.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A periodic Gaussian random road with the ISO 8608 PSD inside ``band``: ``(n, c_L, c_R)``.

    Spectral synthesis on the lines ``n_k = k / length_m`` (cycles/m) inside the
    band: the profile of a track is ``h(x) = Re sum_k c_k exp(j 2 pi n_k x)``,
    with circular complex Gaussian ``c_k``, ``E|c_k|^2 = 2 G_d(n_k) dn``
    (``dn = 1 / length_m``), so ``var h = sum_k G_d(n_k) dn``; left and right
    have the correlation ``gamma(n_k)`` of ``model``.  The line form lets the
    caller shift a track by the wheelbase exactly (``c_k exp(-j 2 pi n_k L)``)
    and sample it anywhere.
    """
    k = np.arange(1, int(band_cycles_per_m[1] * length_m) + 1)
    n = k / length_m
    n = n[n >= band_cycles_per_m[0]]
    dn = 1.0 / length_m
    amp = np.sqrt(iso8608_psd(n, gd_n0_m3, waviness) * dn)
    g = coherence(n, track_m, model, waviness)

    def cgauss() -> np.ndarray:  # E|z|^2 = 1
        return (rng.standard_normal(n.size) + 1j * rng.standard_normal(n.size)) / math.sqrt(2)

    zl, zo = cgauss(), cgauss()
    zr = g * zl + np.sqrt(np.maximum(1.0 - g**2, 0.0)) * zo
    return n, math.sqrt(2.0) * amp * zl, math.sqrt(2.0) * amp * zr
