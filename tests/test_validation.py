"""Section 7 of issue 4: the generalized quarter car against the reference vehicle.

Reference vehicle (:func:`gqcar.reference.fox_like`), noise-free ``data/fox``
(T = 0.02 s, 1.5 s, 1 kN; regenerated from the reference vehicle when the CSVs
are absent), the recommended fit (automatic order, x(0) = x'(0) = 0), order 6.

Finding (measured, see ``benchmarks/hop_band_study.py`` and the README): the
6th-order reduction misses the 3% band criterion *by construction*, not because
of the fit.  G_11 of the reference vehicle has four lightly damped pole pairs
in 0.1-25 Hz that matter (body ~2.1 and ~2.8 Hz, wheel hop 12.4 Hz, frame
torsion 18.4 Hz: eight Hankel singular values above 0.035, then 9e-4).  A
6th-order model has three pairs and drops the torsion mode: the error of the
order-6 balanced reduction of the reference vehicle's *exact* G_11 is 3.15%
at 18.4 Hz, of the fitted one 3.12%; the full-order chain from the fit is at
0.18%, order 8 at 0.2%.  The tests therefore assert: order 6 within 3% up to
15 Hz (below the torsion mode), the order-6 miss over 0.1-25 Hz equal to the
exact G_11's own order-6 miss (the reduction, not the fit), and the full
0.1-25 Hz criterion at order 8.

Each row of the README table "G_11 against the exact one" is asserted within
twice its documented figures (a "0.000 %" within 1e-5).  The fits are the
session fixtures of ``tests/conftest.py`` (shared with the other files that
need the same fits of ``data/fox``).
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar.build import build
from gqcar.corners import CORNERS
from gqcar.params import paper_baseline
from gqcar.validation import compare_build

# README "G_11 against the exact one": (max rel. error 0.1-25 Hz, DC gain, wheel hop,
# 0.5-4 Hz band, 8-16 Hz band) as fractions; None where the README shows "-".
DOC_RED6 = (0.0312, 0.0, 0.0121, 0.0103, 0.194)
DOC_FULL = (0.0018, 0.0, 0.0001, 0.0001, 0.0239)
DOC_J3_FREE = (0.0359, 0.00007, None, 0.0011, 0.39)
ZERO = 1e-5  # "0.000 %" is below 5e-6; twice that


def _within_twice(e, doc) -> None:
    got = (
        e.max_rel_error,
        e.dc_gain_rel_error,
        e.wheel_hop_rel_error,
        e.body_band_error,
        e.hop_band_error,
    )
    names = ("max", "dc", "hop", "body band", "hop band")
    for name, g, d in zip(names, got, doc, strict=True):
        if d is not None:
            assert g <= max(2 * d, ZERO), name


@pytest.fixture(scope="module")
def ref(fox_reference):
    return fox_reference


@pytest.fixture(scope="module")
def built(fox_recommended):
    # the README rows are the paper's plain balred (the default balances over 0.5-20 Hz:
    # on this car its hop is 2.1 % off against 1.2 %, docs/warnings.md has the sweep)
    return build(fox_recommended.model, paper_baseline(), order=6, wheel="FL", band_hz=None)


@pytest.fixture(scope="module")
def comparison(built, ref):
    return compare_build(built, ref)


def test_data_is_the_reference_vehicle(fox_tests, ref):
    assert fox_tests.excited == CORNERS
    t = fox_tests["FL"]
    assert t.dt_s == pytest.approx(0.02) and t.time_s[-1] == pytest.approx(1.5)
    exact = ref.step_response(t.time_s, corners=("FL",))[:, :, 0].T
    np.testing.assert_allclose(t.receptance_m_per_N, exact, atol=1e-6 * np.abs(exact).max())


def test_readme_rows_order6_and_full_order(comparison):
    """The G_red and full-order rows of the README table, within twice each figure."""
    _within_twice(comparison.reduced, DOC_RED6)
    _within_twice(comparison.full, DOC_FULL)
    # order 6 drops the frame torsion pair: the miss is real, near 18.4 Hz
    assert comparison.reduced.max_rel_error > 0.03
    # the hop band is where the step tests inform least: G_red is far off there, the
    # full-order chain is not (an error that swapped the two would fail here)
    assert comparison.reduced.hop_band_error > 5 * comparison.full.hop_band_error


def test_dc_gain_within_half_percent(comparison):
    assert comparison.reduced.dc_gain_rel_error <= 0.005
    assert comparison.full.dc_gain_rel_error <= 0.005


def test_wheel_hop_within_two_percent(comparison):
    assert comparison.reduced.wheel_hop_rel_error <= 0.02


def test_order6_within_three_percent_below_the_frame_mode(built, ref):
    """Up to 15 Hz (body modes and wheel hop, below the 18.4 Hz frame torsion) order 6 holds."""
    f = np.geomspace(0.1, 15.0, 800)
    s = 2j * np.pi * f
    exact = ref.ground_to_body(s, built.car)[:, 0, 0]
    red = built.reduced.frequency_response(s)[:, 0, 0]
    assert np.max(np.abs(red - exact)) / np.max(np.abs(exact)) <= 0.03


def test_order6_miss_is_the_reduction_not_the_fit(comparison, built, ref):
    from gqcar.lti.reduction import balred
    from gqcar.validation import frequency_grid

    # the fit's own full-order G_11 is far inside the criterion
    assert comparison.full.max_rel_error <= 0.01
    # and the exact G_11 reduced to order 6 misses it by as much as the fitted one
    f = frequency_grid()
    s = 2j * np.pi * f
    exact = ref.ground_to_body(s, built.car)[:, 0, 0]
    g_ex = ref.ground_to_body_state_space(built.car).subsystem(0, 0)
    red = balred(g_ex, 6).reduced.frequency_response(s)[:, 0, 0]
    e_exact6 = np.max(np.abs(red - exact)) / np.max(np.abs(exact))
    assert e_exact6 > 0.03
    assert abs(comparison.reduced.max_rel_error - e_exact6) < 0.003
    assert 17.5 < comparison.reduced.worst_frequency_hz < 19.5


def test_order8_meets_all_targets(fox_recommended, ref):
    r8 = build(fox_recommended.model, paper_baseline(), order=8)
    c8 = compare_build(r8, ref)
    assert c8.reduced.max_rel_error <= 0.03
    assert c8.reduced.dc_gain_rel_error <= 0.005
    assert c8.reduced.wheel_hop_rel_error <= 0.02  # the hop pair, not the 18.4 Hz torsion


def test_quarter_car_and_paper_j3_rows(comparison, fox_j3_free, ref, capsys):
    """The classic quarter car and the paper's j = 3 rows of the README table."""
    from gqcar.build import frequency_domain_g_ii
    from gqcar.validation import errors, frequency_grid

    qc = comparison.quarter_car
    # the classic quarter car's DC gain is 1 (its static deflection cancels); the exact
    # G_11(0) is not (the other wheels carry part of the body): |1 - G(0)| / G(0)
    assert qc.dc_gain == pytest.approx(1.0)
    dc_ref = comparison.reference_dc_gain
    assert qc.dc_gain_rel_error == pytest.approx(abs(1.0 - dc_ref) / dc_ref, rel=1e-9)
    assert qc.max_rel_error > 0.1  # it cannot reach them: the point of the paper
    f = frequency_grid()
    car = paper_baseline()
    exact = ref.ground_to_body(2j * np.pi * f, car)[:, 0, 0]
    g3 = frequency_domain_g_ii(fox_j3_free.model, car, f)
    dc3 = float(np.real(frequency_domain_g_ii(fox_j3_free.model, car, [0.0])[0]))
    e3 = errors(f, g3, exact, dc3, dc_ref, None, comparison.reference_wheel_hop_hz)
    with capsys.disabled():
        print("\n" + comparison.table("auto"))
        print(f"{'j=3 unconstr., full G'.ljust(22)} {e3.row()}")
    _within_twice(e3, DOC_J3_FREE)
    # three pairs cannot carry the frame torsion either: a real miss, worse than auto's
    assert e3.max_rel_error > 0.5 * DOC_J3_FREE[0] > comparison.full.max_rel_error
