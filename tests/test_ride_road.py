"""Road input (gqcar.ride.road): ISO 8608 classes, temporal PSD, coherence, profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate as si

from gqcar.errors import InputError
from gqcar.ride.road import (
    ISO8608_GD_N0_M3,
    Coherence,
    RoadProfile,
    coherence,
    input_cross_spectrum,
    iso8608_psd,
    profile_inputs,
    read_profile,
    road_class,
    temporal_psd,
)


def test_class_values_are_iso8608():
    # ISO 8608 geometric means, 1e-6 m^3 (the list)
    expected = [16, 64, 256, 1024, 4096, 16384, 65536, 262144]
    assert [ISO8608_GD_N0_M3[c] / 1e-6 for c in "ABCDEFGH"] == pytest.approx(expected, rel=1e-15)
    assert road_class("c") == ISO8608_GD_N0_M3["C"]
    with pytest.raises(InputError, match=r"--road: must be an ISO 8608 class A\.\.H, got 'K'"):
        road_class("K")


def test_temporal_psd_preserves_variance():
    """int G_t(f) df over [v n1, v n2] = int G_d(n) dn = G_d(n0) n0^2 (1/n1 - 1/n2) for w = 2."""
    gd0, v, n1, n2 = 256e-6, 23.0, 0.05, 1.5
    f = np.linspace(v * n1, v * n2, 200001)
    got = si.trapezoid(temporal_psd(f, v, gd0), f)
    assert got == pytest.approx(gd0 * 0.01 * (1 / n1 - 1 / n2), rel=1e-8)
    assert iso8608_psd(0.1, gd0) == gd0


@pytest.mark.parametrize("w", [2.0, 2.5, 1.8])
@pytest.mark.parametrize("n", [0.02, 0.1, 0.3, 1.0])
def test_isotropic_coherence_by_quadrature(w, n):
    """gamma = int S2 cos(2 pi m B) dm / int S2 dm, S2 = (n^2 + m^2)^(-(w+1)/2), numerically."""
    B = 0.9
    s2 = lambda m: (n * n + m * m) ** (-(w + 1) / 2)  # noqa: E731
    cross = si.quad(s2, 0, np.inf, weight="cos", wvar=2 * math.pi * B, limlst=200)[0]
    auto = si.quad(s2, 0, np.inf)[0]
    assert coherence(np.array([n]), B, "isotropic", w)[0] == pytest.approx(cross / auto, rel=1e-7)


def test_cross_spectrum_structure():
    f = np.geomspace(0.5, 50, 40)
    v, L, B = 20.0, 2.2, 0.9
    S = input_cross_spectrum(f, v, 256e-6, L, B, "isotropic")
    np.testing.assert_allclose(S, np.conj(np.swapaxes(S, 1, 2)), atol=0)
    assert np.all(np.linalg.eigvalsh(S) > -1e-12 * S[:, 0, 0, None].real)
    gt = temporal_psd(f, v, 256e-6)
    np.testing.assert_allclose(np.diagonal(S, axis1=1, axis2=2).real, gt[:, None] * np.ones(4))
    # rear = front delayed by L / v: S_FL,RL = E[U_FL U_RL^*] = G_t e^{+j w L / v}
    np.testing.assert_allclose(S[:, 0, 2], gt * np.exp(2j * np.pi * f * L / v), rtol=1e-13)
    assert np.all(input_cross_spectrum(f, v, 1e-6, L, B, "independent")[:, 0, 1] == 0)
    np.testing.assert_allclose(
        input_cross_spectrum(f, v, 1e-6, L, B, "coherent")[:, 0, 1], 1e-6 * gt / 256e-6
    )
    with pytest.raises(InputError, match="--coherence: must be one of independent, coherent"):
        Coherence.parse("partial")


def test_profile_csv_and_inputs(tmp_path):
    p = tmp_path / "road.csv"
    p.write_text("distance_m,left_mm,right_mm,note\n0,1,2,a\n1,3,2,b\n2,5,0,c\n3,5,0,d\n")
    prof = read_profile(p)
    assert isinstance(prof, RoadProfile) and prof.length_m == 3.0
    t, u = profile_inputs(prof, speed_mps=2.0, wheelbase_m=1.0, dt_s=0.25)
    assert t[-1] == 1.5
    # at t = 0.5 s the front is at 1 m, the rear at 0 m (the start: relative height 0)
    k = 2
    assert u[:, k] == pytest.approx([2e-3, 0.0, 0.0, 0.0])
    # at t = 1 s: front at 2 m (left 5-1 mm, right 0-2 mm), rear at 1 m
    assert u[:, 4] == pytest.approx([4e-3, -2e-3, 2e-3, 0.0])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("distance_m,left_mm\n0,1\n1,2\n", r"road\.csv: missing column 'right_mm'"),
        ("distance_m,left_mm,right_mm\n0,1,2\n1,nan,2\n", r"row 3, column left_mm: not a finite"),
        ("distance_m,left_mm,right_mm\n0,1,2\n0,1,2\n", r"row 3, column distance_m: distance must"),
        ("distance_m,left_mm,right_mm\n0,1,2\n", "needs at least 2 rows"),
    ],
)
def test_profile_errors(tmp_path, text, match):
    p = tmp_path / "road.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_profile(p)
