"""ISO 2631-1 W_k (gqcar.ride.weighting) against its definition worked by hand.

The expected magnitudes are written out here in real arithmetic from the
ISO 2631-1 Annex A factors (|H|^2 of each second-order section as a ratio of
polynomials in f), independently of the complex-valued implementation; and
against ISO 2631-1 Table 3 (W_k x 1000, rounded to integers there).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gqcar.ride.weighting import WK, wk

F = [0.5, 1.0, 2.0, 4.0, 8.0, 16.0]


def wk_by_hand(f: float) -> float:
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91
    hh2 = (f / f1) ** 4 / (1.0 + (f / f1) ** 4)  # 2nd-order Butterworth high pass
    hl2 = 1.0 / (1.0 + (f / f2) ** 4)  # 2nd-order Butterworth low pass
    ht2 = (1.0 + (f / f3) ** 2) / ((1.0 - (f / f4) ** 2) ** 2 + (f / (q4 * f4)) ** 2)
    num = (1.0 - (f / f5) ** 2) ** 2 + (f / (q5 * f5)) ** 2
    den = (1.0 - (f / f6) ** 2) ** 2 + (f / (q6 * f6)) ** 2
    hs2 = num / den * (f5 / f6) ** 4
    return math.sqrt(hh2 * hl2 * ht2 * hs2)


@pytest.mark.parametrize("f", F)
def test_wk_equals_hand_computation(f):
    # both are a handful of rational operations in double precision
    assert abs(wk(np.array([f]))[0]) == pytest.approx(wk_by_hand(f), rel=1e-13)


# ISO 2631-1:1997 Table 3, W_k x 1000 at these one-third-octave centre frequencies
ISO_TABLE = {0.5: 418, 1.0: 482, 2.0: 531, 4.0: 967, 8.0: 1036, 16.0: 768}


@pytest.mark.parametrize("f", F)
def test_wk_against_iso_table(f):
    # the table gives the same formula at the nominal band centres as integers (x 1000);
    # allow one unit of the last digit (rounded or truncated)
    assert 1000.0 * abs(wk(np.array([f]))[0]) == pytest.approx(ISO_TABLE[f], abs=1.0)


def test_parameters_are_wk():
    assert WK == (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91)
