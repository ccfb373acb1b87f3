"""The four-wheel PSD with the wheelbase delay against a time-domain simulation.

A periodic Gaussian random road with the ISO 8608 PSD and the isotropic
left-right coherence (:func:`gqcar.ride.road.random_profile`) is driven over at
20 m/s; the rear wheels get the same tracks shifted by the wheelbase.  The
car is the chain's own state space :func:`gqcar.chain.ground_to_body` (an
independent realisation of G, eq. 19-25), simulated with ``scipy.signal.lsim``
over two road periods; the second period is the periodic steady state.

* Ensemble: the simulated mean squares (body acceleration, body
  displacement, suspension travel at B1..B4) against :func:`gqcar.ride.ride`
  on the same band, within 4 standard deviations of the estimate: each line's
  contribution ``|Y_k|^2`` of a Gaussian road is exponentially distributed, so
  ``var(ms) = sum_k mu_k^2`` with ``mu_k`` the line's expected contribution.
* Same realisation: the simulated mean squares against the frequency-domain
  steady state of the same road lines, ``sum_k |T(j w_k) c_k|^2 / 2``.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from expfit._numerics import numerics
from gqcar.chain import ground_to_body
from gqcar.params import CarParameters, Geometry, paper_baseline
from gqcar.receptance import receptance_frequency_response
from gqcar.ride.metrics import RoadSpec, ride
from gqcar.ride.response import outputs_from_receptance
from gqcar.ride.road import ISO8608_GD_N0_M3, Coherence, input_cross_spectrum, random_profile

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

V, L, B = 20.0, 2.2, 0.9
PERIOD_M, DX_M = 1000.0, 0.02  # road period and sampling (dt = 1 ms at 20 m/s)
BAND = (0.05, 2.0)  # cycles/m: 1-40 Hz at 20 m/s


@pytest.fixture(scope="module")
def simulation():
    _, model = syn.paper_body_model(seed=1)
    base = paper_baseline()
    car = CarParameters(base.test, base.suspension, base.unsprung, geometry=Geometry(L, B))
    gd0 = ISO8608_GD_N0_M3["C"]
    rng = np.random.default_rng(20261217)
    n, cl, cr = random_profile(gd0, PERIOD_M, B, Coherence.ISOTROPIC, rng, band_cycles_per_m=BAND)
    N = int(round(PERIOD_M / DX_M))
    k = np.rint(n * PERIOD_M).astype(int)
    delay = np.exp(-2j * math.pi * n * L)
    lines = np.stack([cl, cr, cl * delay, cr * delay])  # (4 wheels, K): rear = front(x - L)
    spec = np.zeros((4, N), dtype=complex)
    spec[:, k] = lines
    u = np.real(np.fft.ifft(spec, axis=1) * N)  # h(x_m) = Re sum_k c_k e^{j 2 pi n_k x_m}
    dt = DX_M / V
    t = np.arange(2 * N) * dt
    U = np.tile(u, 2).T

    G = ground_to_body(model, car)
    nb = G.n_states - 8
    # relative degree >= 2 (C B = 0 up to rounding): a = C A^2 x + C A B u
    assert np.abs(G.C @ G.B).max() < 1e-12 * np.abs(G.C).max() * np.abs(G.B).max()
    C_acc = G.C @ G.A @ G.A
    D_acc = G.C @ G.A @ G.B
    C_tr = G.C.copy()
    C_tr[:, nb : nb + 4] -= np.eye(4)  # travel x - x_u; states [z, x_u, w]
    C = np.vstack([C_acc, G.C, C_tr])
    D = np.vstack([D_acc, np.zeros((8, 4))])
    sys = scipy.signal.StateSpace(G.A, G.B, C, D)
    _, y, _ = scipy.signal.lsim(sys, U, t, interp=True)
    y2 = y[N:]  # second period: periodic steady state
    ms = np.mean(y2**2, axis=0).reshape(3, 4)  # rows: acceleration, displacement, travel
    return model, car, n, lines, ms


def _line_transfers(model, car, n):
    s = 2j * math.pi * V * n
    with numerics():
        o = outputs_from_receptance(receptance_frequency_response(model, s), car.corner_arrays(), s)
        return [
            np.asarray(x) for x in (o.body_acceleration, o.body_displacement, o.suspension_travel)
        ]


def test_same_realisation(simulation):
    model, car, n, lines, ms = simulation
    for row, T in enumerate(_line_transfers(model, car, n)):
        Y = np.einsum("kpe,ek->kp", T, lines)
        expected = 0.5 * np.sum(np.abs(Y) ** 2, axis=0)
        # lsim's first-order hold at dt = 1 ms: a line at f has its amplitude off by
        # ~ (pi f dt)^2 / 6 (1e-3 at 40 Hz); the acceleration has most weight near 12 Hz
        np.testing.assert_allclose(ms[row], expected, rtol=1e-3)


def test_ensemble_within_statistical_error(simulation):
    model, car, n, lines, ms = simulation
    res = ride(model, car, [V], RoadSpec("C", Coherence.ISOTROPIC, band_cycles_per_m=BAND))
    pred = np.stack(
        [res.rms["generalized"][k][0, 0] ** 2 for k in ("a_rms_mps2", "body_rms_m", "travel_rms_m")]
    )
    f = V * n
    S = input_cross_spectrum(f, V, ISO8608_GD_N0_M3["C"], L, B, Coherence.ISOTROPIC)
    df = V / PERIOD_M
    for row, T in enumerate(_line_transfers(model, car, n)):
        mu = np.real(np.einsum("kpi,kij,kpj->kp", T, S, np.conj(T))) * df  # per line
        sigma = np.sqrt(np.sum(mu**2, axis=0))
        # the line sum approximates the integral (Riemann, dn = 1e-3 against widths
        # zeta n ~ 0.01): far inside the statistical error
        np.testing.assert_allclose(mu.sum(axis=0), pred[row], rtol=0.02)
        assert np.all(np.abs(ms[row] - pred[row]) < 4.0 * sigma), (row, ms[row], pred[row], sigma)
        assert np.all(sigma < 0.2 * pred[row])  # the check is not vacuous
