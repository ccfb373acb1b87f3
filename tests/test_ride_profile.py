"""A measured road profile in time (gqcar.ride.profile) against scipy.signal.lsim.

The FFT convolution of the transfer matrices must equal a time-stepping
simulation of independent state spaces from rest: the classic quarter car's
(:meth:`gqcar.quarter_car.QuarterCar.state_space`) and the chain's
(:func:`gqcar.chain.ground_to_body`) over the same four wheel inputs.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from gqcar.chain import ground_to_body
from gqcar.params import CarParameters, Geometry, paper_baseline
from gqcar.quarter_car import QuarterCar
from gqcar.ride.profile import simulate
from gqcar.ride.road import RoadProfile

_spec = importlib.util.spec_from_file_location(
    "_synthetic_car", Path(__file__).with_name("test_receptance.py")
)
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

V, DT = 15.0, 5e-4
TOL = 1e-4
"""lsim's first-order hold and the FFT's band-limited interpolation of the samples differ by
O(dt^2), relative to each history's peak (max over corners) at dt = 1, 0.5, 0.25 ms:
quarter-car travel 1.8e-4, 4.4e-5, 1.1e-5; chain body 8.0e-5, 2.0e-5, 5.0e-6; chain travel
1.8e-4, 4.5e-5, 1.1e-5.  Twice the largest 0.5 ms figure."""


def _profile() -> RoadProfile:
    """Smooth: a 40 mm bump on the left, a dip on the right, a gentle wave (60 m)."""
    x = np.linspace(0.0, 60.0, 6001)
    left = 0.04 * np.exp(-(((x - 10.0) / 0.6) ** 2)) + 0.01 * np.sin(2 * math.pi * x / 7.0)
    right = -0.03 * np.exp(-(((x - 25.0) / 0.8) ** 2)) + 0.01 * np.sin(2 * math.pi * x / 5.0)
    # start level and smooth: a kink where a wheel enters the profile would be resolved
    # differently by lsim's linear interpolation and by the FFT's band-limited one (O(dt))
    ramp = np.where(x < 3.0, np.sin(np.pi * np.minimum(x, 3.0) / 6.0) ** 2, 1.0)
    return RoadProfile(x, left * ramp, right * ramp)


@pytest.fixture(scope="module")
def setup():
    _, model = syn.paper_body_model(seed=1)
    base = paper_baseline()
    car = CarParameters(base.test, base.suspension, base.unsprung, geometry=Geometry(2.2, 0.9))
    return model, car, simulate(model, car, _profile(), V, DT)


def test_quarter_car_against_lsim(setup):
    _, car, res = setup
    for i in range(4):
        q = QuarterCar.from_car(car, "FL FR RL RR".split()[i], res.sprung_mass_kg[i])
        ss = q.state_space()
        sys = scipy.signal.StateSpace(ss.A, ss.B, ss.C, ss.D)
        _, y, _ = scipy.signal.lsim(sys, res.inputs_m[i], res.t_s)
        for name, ref in (("body", y[:, 0]), ("travel", y[:, 0] - y[:, 1])):
            err = np.abs(res.series["quarter_car"][name][i] - ref).max()
            assert err < TOL * np.abs(ref).max(), (i, name)


def test_generalized_against_chain_lsim(setup):
    model, car, res = setup
    G = ground_to_body(model, car)
    nb = G.n_states - 8
    C_tr = G.C.copy()
    C_tr[:, nb : nb + 4] -= np.eye(4)
    sys = scipy.signal.StateSpace(G.A, G.B, np.vstack([G.C, C_tr]), np.zeros((8, 4)))
    _, y, _ = scipy.signal.lsim(sys, res.inputs_m.T, res.t_s)
    for name, rows in (("body", slice(0, 4)), ("travel", slice(4, 8))):
        ref = y[:, rows].T
        err = np.abs(res.series["generalized"][name] - ref).max()
        assert err < TOL * np.abs(ref).max(), name


def test_rms_and_static(setup):
    _, _, res = setup
    for tag in ("generalized", "quarter_car"):
        for k, v in res.series[tag].items():
            np.testing.assert_allclose(res.rms[tag][k], np.sqrt(np.mean(v**2, axis=1)))
    # the weighted acceleration is below the unweighted one here (|W_k| <= 1.06, ~0.5 below 2 Hz)
    assert np.all(res.rms["generalized"]["a_w"] < res.rms["generalized"]["a"])
    assert np.all(res.static_tyre_load_N > 0)
