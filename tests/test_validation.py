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
"""

from __future__ import annotations

import numpy as np
import pytest

from gqcar.build import build
from gqcar.commands.demo import find_data, step_test_files
from gqcar.corners import CORNERS
from gqcar.identify import fit_step_tests
from gqcar.io.steptest_csv import read_step_tests
from gqcar.params import paper_baseline
from gqcar.reference import fox_like
from gqcar.validation import compare_build


@pytest.fixture(scope="module")
def ref():
    return fox_like()


@pytest.fixture(scope="module")
def tests(ref):
    d = find_data("fox")
    if d is not None:
        return read_step_tests(step_test_files(d))
    return ref.step_tests(dt_s=0.02, duration_s=1.5, force_N=1000.0)


@pytest.fixture(scope="module")
def recommended(tests):
    return fit_step_tests(tests, "auto", constraints=True)


@pytest.fixture(scope="module")
def built(recommended):
    return build(recommended.model, paper_baseline(), order=6, wheel="FL")


@pytest.fixture(scope="module")
def comparison(built, ref):
    return compare_build(built, ref)


def test_data_is_the_reference_vehicle(tests, ref):
    assert tests.excited == CORNERS
    t = tests["FL"]
    assert t.dt_s == pytest.approx(0.02) and t.time_s[-1] == pytest.approx(1.5)
    exact = ref.step_response(t.time_s, corners=("FL",))[:, :, 0].T
    np.testing.assert_allclose(t.receptance_m_per_N, exact, atol=1e-6 * np.abs(exact).max())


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


def test_order8_meets_all_targets(recommended, ref):
    r8 = build(recommended.model, paper_baseline(), order=8)
    c8 = compare_build(r8, ref)
    assert c8.reduced.max_rel_error <= 0.03
    assert c8.reduced.dc_gain_rel_error <= 0.005
    assert c8.reduced.wheel_hop_rel_error <= 0.02  # the hop pair, not the 18.4 Hz torsion


def test_quarter_car_and_paper_j3_reported(comparison, tests, ref, capsys):
    from gqcar.build import frequency_domain_g_ii
    from gqcar.validation import errors, frequency_grid

    qc = comparison.quarter_car
    assert qc.dc_gain == pytest.approx(1.0)
    assert qc.max_rel_error > 0.1  # it cannot reach them: the point of the paper
    j3 = fit_step_tests(tests, 3, constraints=False)
    f = frequency_grid()
    car = paper_baseline()
    exact = ref.ground_to_body(2j * np.pi * f, car)[:, 0, 0]
    g3 = frequency_domain_g_ii(j3.model, car, f)
    dc3 = float(np.real(frequency_domain_g_ii(j3.model, car, [0.0])[0]))
    e3 = errors(f, g3, exact, dc3, comparison.reference_dc_gain, None, 1.0)
    with capsys.disabled():
        print("\n" + comparison.table("auto"))
        print(f"{'j=3 unconstr., full G'.ljust(22)} {e3.row()}")
    assert np.isfinite(e3.max_rel_error)
