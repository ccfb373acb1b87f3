"""Errors of the generalized (and the classic) quarter car against a reference vehicle.

The reference vehicle (:mod:`gqcar.reference`) knows its exact full-car G(s)
(FE frame + rigid bodies + suspension + unsprung masses + tyres).  For a model
built from its step tests (:func:`gqcar.build.build`) this module measures, on
the G_ii of one wheel:

* ``max_rel_error``: ``max_f |G_model - G_exact| / max_f |G_exact|`` over
  :data:`BAND_HZ` (0.1-25 Hz) -- the issue's 3% criterion;
* ``dc_gain_rel_error``: ``|G_model(0) - G_exact(0)| / |G_exact(0)|``;
* ``wheel_hop_rel_error`` against :meth:`ReferenceVehicle.wheel_hop_hz`;
* ``body_band_error`` / ``hop_band_error``: the *local* relative error in
  0.5-4 Hz and 8-16 Hz, normalised by the band's own peak,
  ``max_band |G_model - G_exact| / max_band |G_exact|``; the pointwise
  ``max_band |G_model - G_exact| / |G_exact|`` is in ``*_pointwise`` (it is
  dominated by the antiresonance of G_11 near the wheel hop, where |G_exact|
  is nearly zero, so it is not a useful accuracy figure there).

:func:`compare_build` gives these for the reduced model, for the full-order G_ii
of the chain (what the fit alone achieves), and for the classic 2-DOF quarter
car (which cannot reach them: its DC gain is 1 and it has no other-wheel or frame
effects -- the point of the paper).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from gqcar.corners import corner_index

BAND_HZ = (0.1, 25.0)
BODY_BAND_HZ = (0.5, 4.0)
HOP_BAND_HZ = (8.0, 16.0)
N_FREQ = 1200


@dataclass(frozen=True)
class Errors:
    """Relative errors (fractions, not %) of one model's G_ii against the exact one."""

    max_rel_error: float
    dc_gain_rel_error: float
    wheel_hop_rel_error: float | None
    body_band_error: float
    hop_band_error: float
    body_band_pointwise: float
    hop_band_pointwise: float
    worst_frequency_hz: float
    dc_gain: float
    wheel_hop_hz: float | None

    def to_dict(self) -> dict:
        return asdict(self)

    def row(self) -> str:
        hop = (
            "   n/a "
            if self.wheel_hop_rel_error is None
            else f"{100 * self.wheel_hop_rel_error:6.2f}%"
        )
        return (
            f"{100 * self.max_rel_error:7.2f}% @{self.worst_frequency_hz:5.1f} Hz"
            f" {100 * self.dc_gain_rel_error:7.3f}% {hop}"
            f" {100 * self.body_band_error:7.2f}% {100 * self.hop_band_error:7.2f}%"
        )


HEADER = "model                  max|err|/max|G|     DC err   hop err    0.5-4 Hz  8-16 Hz"


def frequency_grid(band_hz=BAND_HZ, n: int = N_FREQ) -> np.ndarray:
    """Log-spaced frequencies in Hz over ``band_hz`` plus both band edges of the local bands."""
    f = np.geomspace(band_hz[0], band_hz[1], n)
    return np.unique(np.concatenate([f, BODY_BAND_HZ, HOP_BAND_HZ]))


def errors(
    f_hz: np.ndarray,
    G_model: np.ndarray,
    G_exact: np.ndarray,
    dc_model: float,
    dc_exact: float,
    hop_model_hz: float | None,
    hop_exact_hz: float,
    band_hz=BAND_HZ,
) -> Errors:
    """The error numbers from sampled responses (module docstring)."""
    f = np.asarray(f_hz, float)
    err = np.abs(np.asarray(G_model) - np.asarray(G_exact))
    mag = np.abs(G_exact)
    inb = (f >= band_hz[0]) & (f <= band_hz[1])
    k = int(np.argmax(np.where(inb, err, -1.0)))

    def local(b):
        m = (f >= b[0]) & (f <= b[1])
        return float(np.max(err[m]) / np.max(mag[m]))

    def pointwise(b):
        m = (f >= b[0]) & (f <= b[1])
        return float(np.max(err[m] / mag[m]))

    return Errors(
        max_rel_error=float(err[k] / np.max(mag[inb])),
        dc_gain_rel_error=float(abs(dc_model - dc_exact) / abs(dc_exact)),
        wheel_hop_rel_error=None
        if hop_model_hz is None
        else float(abs(hop_model_hz - hop_exact_hz) / hop_exact_hz),
        body_band_error=local(BODY_BAND_HZ),
        hop_band_error=local(HOP_BAND_HZ),
        body_band_pointwise=pointwise(BODY_BAND_HZ),
        hop_band_pointwise=pointwise(HOP_BAND_HZ),
        worst_frequency_hz=float(f[k]),
        dc_gain=float(dc_model),
        wheel_hop_hz=None if hop_model_hz is None else float(hop_model_hz),
    )


@dataclass(frozen=True)
class Comparison:
    """Errors of the reduced model, the full-order chain, and the classic quarter car."""

    wheel: str
    reference_dc_gain: float
    reference_wheel_hop_hz: float
    reduced: Errors
    full: Errors
    quarter_car: Errors

    def to_dict(self) -> dict:
        return {
            "wheel": self.wheel,
            "band_hz": list(BAND_HZ),
            "body_band_hz": list(BODY_BAND_HZ),
            "hop_band_hz": list(HOP_BAND_HZ),
            "reference_dc_gain": self.reference_dc_gain,
            "reference_wheel_hop_hz": self.reference_wheel_hop_hz,
            "reduced": self.reduced.to_dict(),
            "full_order_chain": self.full.to_dict(),
            "quarter_car": self.quarter_car.to_dict(),
        }

    def table(self, label: str = "") -> str:
        pre = f"{label} " if label else ""
        return "\n".join(
            [
                HEADER,
                f"{(pre + 'G_red').ljust(22)} {self.reduced.row()}",
                f"{(pre + 'G full order').ljust(22)} {self.full.row()}",
                f"{'classic quarter car'.ljust(22)} {self.quarter_car.row()}",
                f"reference: DC gain {self.reference_dc_gain:.5f}, "
                f"wheel hop {self.reference_wheel_hop_hz:.3f} Hz",
            ]
        )


def compare_build(result, reference, f_hz: np.ndarray | None = None) -> Comparison:
    """Compare a :class:`gqcar.build.BuildResult` with the reference vehicle's exact G_ii.

    ``reference``: a :class:`gqcar.reference.ReferenceVehicle` (its test suspension
    must be ``result.car.test`` for the comparison to mean anything).
    """
    from gqcar.quarter_car import wheel_hop_from_poles

    f = frequency_grid() if f_hz is None else np.asarray(f_hz, float)
    i = corner_index(result.wheel)
    s = 2j * np.pi * f
    exact = reference.ground_to_body(s, result.car)[:, i, i]
    dc_exact = float(np.real(reference.ground_to_body(np.array([0.0]), result.car)[0, i, i]))
    hop_exact = float(reference.wheel_hop_hz(result.car, result.wheel))
    resp = result.frequency_response(f)
    qc = result.quarter_car_ss
    try:
        hop_full = None
        from gqcar.lti.modes import modes_of, wheel_hop_mode

        hop_full = wheel_hop_mode(modes_of(result.G_ii), result.wheel_hop_eq27_hz).frequency_hz
    except ValueError:
        pass
    return Comparison(
        wheel=result.wheel,
        reference_dc_gain=dc_exact,
        reference_wheel_hop_hz=hop_exact,
        reduced=errors(
            f,
            resp["reduced"],
            exact,
            result.dc_gain_reduced,
            dc_exact,
            result.wheel_hop_hz,
            hop_exact,
        ),
        full=errors(f, resp["full"], exact, result.dc_gain, dc_exact, hop_full, hop_exact),
        quarter_car=errors(
            f,
            resp["quarter_car"],
            exact,
            float(qc.dcgain()[0, 0]),
            dc_exact,
            wheel_hop_from_poles(qc),
            hop_exact,
        ),
    )


# --------------------------------------------------------------------------- rig recordings


@dataclass(frozen=True)
class RigRecording:
    """A rig-like recording of the reference vehicle's four step tests (issue: real rigs).

    Attributes:
        name: label for tables.
        rate_hz: sampling rate.
        duration_s: record after the step.
        rise_time_s, overshoot, sag: the actuator force
            (:class:`gqcar.reference.ActuatorForce`; fractions).
        force_noise: load-cell noise std, fraction of the nominal force.
        displacement_noise: displacement noise std, fraction of the peak displacement.
        seed: noise seed.
        force_N: nominal step force.
        displacement_noise_m: displacement noise std in m; used instead of
            ``displacement_noise`` when > 0.
    """

    name: str
    rate_hz: float
    duration_s: float = 2.0
    rise_time_s: float = 0.0
    overshoot: float = 0.0
    sag: float = 0.0
    force_noise: float = 0.0
    displacement_noise: float = 0.0
    seed: int = 0
    force_N: float = 1000.0
    displacement_noise_m: float = 0.0

    def tests(self, reference, corners=("FL", "FR", "RL", "RR")):
        """The recording: exact samples under the actuator force, then the noise."""
        from gqcar.reference import ActuatorForce, with_noise

        act = ActuatorForce(self.rise_time_s, self.overshoot, self.sag)
        clean = reference.step_tests(
            dt_s=1.0 / self.rate_hz,
            duration_s=self.duration_s,
            force_N=self.force_N,
            corners=corners,
            actuator=act,
            source=f"reference:{self.name}",
        )
        if self.force_noise == 0 and self.displacement_noise == 0 and not self.displacement_noise_m:
            return clean
        peak = max(float(np.max(np.abs(t.displacement_m))) for t in clean)
        return with_noise(
            clean,
            displacement_noise_m=self.displacement_noise_m or self.displacement_noise * peak,
            force_noise_N=self.force_noise * abs(self.force_N),
            seed=self.seed,
        )


RECORDINGS = (
    RigRecording(
        "100 Hz, rise 5 ms, sag 5 %",
        100.0,
        2.0,
        0.005,
        0.0,
        0.05,
        3e-3,
        0.0,
        1,
        displacement_noise_m=1e-5,
    ),
    RigRecording(
        "200 Hz, rise 20 ms, 5 % overshoot, sag 3 %",
        200.0,
        2.0,
        0.02,
        0.05,
        0.03,
        3e-3,
        0.0,
        2,
        displacement_noise_m=1e-5,
    ),
    RigRecording(
        "500 Hz, rise 30 ms, 10 % overshoot",
        500.0,
        1.5,
        0.03,
        0.10,
        0.0,
        3e-3,
        0.0,
        3,
        displacement_noise_m=1e-5,
    ),
)
"""The validation recordings: rise 5-30 ms, overshoot 0-10 %, sag 0-5 %, force noise
0.3 % of the step, displacement noise 0.01 mm rms (0.03-0.05 % of the peak displacement),
100-500 Hz.  At 0.1 % of the peak the roll/heave pair (2.12 / 2.23 Hz) is noise-limited:
see data/README.md."""


def body_mode_errors(poles, reference) -> np.ndarray:
    """(3, 2) relative errors (sigma, omega) of the three body modes of ``reference``
    (its :meth:`~gqcar.reference.ReferenceVehicle.modes` on the test suspension), each
    against the fitted pole nearest to it in the complex plane."""
    p = np.asarray(poles, complex)
    out = np.empty((3, 2))
    for i, m in enumerate(reference.modes()[:3]):
        q = p[int(np.argmin(np.abs(p - m.eigenvalue)))]
        out[i] = (-q.real / m.sigma_per_s - 1.0, q.imag / m.omega_rad_s - 1.0)
    return out


def g_ii_error(model, reference, car, wheel: str = "FL", f_hz=None) -> float:
    """``max_f |G_model - G_exact| / max_f |G_exact|`` of the full-order G_ii over
    :data:`BAND_HZ`, by the pointwise frequency-domain chain (any fitted model)."""
    from gqcar.build import frequency_domain_g_ii

    f = frequency_grid() if f_hz is None else np.asarray(f_hz, float)
    i = corner_index(wheel)
    exact = reference.ground_to_body(2j * np.pi * f, car)[:, i, i]
    g = frequency_domain_g_ii(model, car, f, wheel)
    inb = (f >= BAND_HZ[0]) & (f <= BAND_HZ[1])
    return float(np.max(np.abs(g - exact)[inb]) / np.max(np.abs(exact)[inb]))
