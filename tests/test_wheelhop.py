"""Table 4: wheel hop against unsprung mass (eq. 27, reduced model, reference vehicle)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from gqcar.identify import fit_step_tests
from gqcar.io.steptest_csv import read_step_tests
from gqcar.params import paper_baseline
from gqcar.quarter_car import QuarterCar
from gqcar.reference import fox_like
from gqcar.wheelhop import format_wheel_hop_table, wheel_hop_table

DATA = Path(__file__).parents[1] / "data" / "fox"

_spec = importlib.util.spec_from_file_location(
    "_quarter_car_cases", Path(__file__).with_name("test_quarter_car.py")
)
qc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(qc)


@pytest.fixture(scope="module")
def rows():
    model = fit_step_tests(read_step_tests(DATA), n_pairs=3).model
    return wheel_hop_table(model, paper_baseline(), reference=fox_like())


def test_eq27_matches_table_4(rows):
    assert [round(r.eq27_hz, 1) for r in rows] == [14.3, 12.4, 11.1]
    assert [r.unsprung_mass_kg for r in rows] == pytest.approx([33.75, 45.0, 56.25])


def test_reduced_pole_matches_reference(rows):
    # README "Accuracy": the wheel hop within 2 % at order 6 (measured 1.22 % for the
    # recommended fit).  j = 3 here (a fast fit); the hop band is where the step tests carry
    # least information, so the full-order pole gets the same 2 % (measured 0.5 % at j = 3).
    for r in rows:
        assert r.reduced_hz == pytest.approx(r.reference_hz, rel=0.02)
        assert r.full_order_hz == pytest.approx(r.reference_hz, rel=0.02)
        assert r.notes == ()
    # heavier wheel, lower hop
    assert rows[0].reduced_hz > rows[1].reduced_hz > rows[2].reduced_hz


def test_format(rows):
    text = format_wheel_hop_table(rows)
    assert "eq.(27)" in text and "33.75" in text and len(text.splitlines()) == 5


@pytest.mark.parametrize("wheel", ["FL", "RR"])
def test_exact_hop_of_decoupled_body(wheel):
    """Separate sprung masses: G_ii is a classic quarter car whose hop pole is known exactly.

    Every column of the table (full-order poles, G_red of order 6, eq. 27) is checked
    against the eigenvalues of that quarter car's second-order system at each mass.
    """
    car = paper_baseline()
    m_s = 137.0
    rows = wheel_hop_table(qc.decoupled_body_model(car, m_s), car, wheel=wheel)
    axle = "front" if wheel == "FL" else "rear"
    base = getattr(car.unsprung.mass_kg, axle)
    assert [r.unsprung_mass_kg for r in rows] == pytest.approx([0.75 * base, base, 1.25 * base])
    for r in rows:
        q = QuarterCar.from_car(r.car, wheel, sprung_mass_kg=m_s)
        assert q.unsprung_mass_kg == pytest.approx(r.unsprung_mass_kg, rel=1e-15)
        hop_hz = abs(qc.exact_modes(q)[1]) / (2 * np.pi)
        # full order: eig of the chain's state matrix, round-off only
        assert r.full_order_hz == pytest.approx(hop_hz, rel=1e-9)
        # order 6 >= the 4 states observable and controllable from corner i: the balanced
        # truncation discards only zero Hankel values, so the hop pole is kept to round-off
        # (amplified by the Lyapunov solves' conditioning, ~1e-12 measured)
        assert r.reduced_hz == pytest.approx(hop_hz, rel=1e-8)
        kt = getattr(r.car.unsprung.tyre_stiffness_N_per_m, axle)
        ks = getattr(r.car.suspension.stiffness_N_per_m, axle)
        assert r.eq27_hz == pytest.approx(
            math.sqrt((kt + ks) / r.unsprung_mass_kg) / (2 * math.pi), rel=1e-12
        )
        assert r.notes == ()
        assert math.isnan(r.reference_hz)


def test_full_order_column_from_a_study_of_the_same_masses(monkeypatch):
    """With ``study=`` (the demo's Figure 15 study) the full-order column is read, not rerun.

    Its values are checked against a second method, :func:`gqcar.hop.full_order_wheel_hop_mode`
    (numpy eig of the chain's state matrix per car, not the study's batched kernel): round-off
    only, as in the decoupled case above (1e-9).
    """
    import gqcar.wheelhop as wh
    from gqcar.hop import full_order_wheel_hop_mode
    from gqcar.study import run_study

    car = paper_baseline()
    model = qc.decoupled_body_model(car, 137.0)
    study = run_study(model, car, [("unsprung.mass_kg.front", ("75%", "125%"))], reduce=False)

    def no_second_study(*args, **kwargs):
        raise AssertionError("wheel_hop_table ran a study although it was given one")

    monkeypatch.setattr(wh, "run_study", no_second_study)
    rows = wh.wheel_hop_table(model, car, "FL", study=study)
    for r in rows:
        second = full_order_wheel_hop_mode(model, r.car, "FL").frequency_hz
        assert r.full_order_hz == pytest.approx(second, rel=1e-9)
    # a study at another wheel holds none of these hops: the table must not take them
    other = run_study(model, car, [("unsprung.mass_kg.front", ("75%", "125%"))], wheel="RR")
    with pytest.raises(AssertionError, match="ran a study"):
        wh.wheel_hop_table(model, car, "FL", study=other)


def test_reference_hop_is_the_classified_modes_pick():
    """The reference vehicle's exact hop (one eigen-decomposition, kept per car) against the
    named full-car modes and :func:`gqcar.reference.modes.wheel_hop_mode_of` (the same
    definition, computed through the classification): the same pole, to round-off."""
    import scipy.linalg as sla

    from gqcar.io.car_toml import apply_override
    from gqcar.reference.modes import wheel_hop_mode_of

    ref = fox_like()
    for mass in (33.75, 56.25):
        c = apply_override(paper_baseline(), "unsprung.mass_kg.front", mass)
        mu = c.unsprung.mass_kg.per_corner()
        Mf = sla.block_diag(ref.M, np.diag(mu))  # the full car: frame, then the 4 wheels
        modes = ref.full_car_modes(c)
        for k, corner in enumerate(("FL", "FR", "RL", "RR")):
            want = wheel_hop_mode_of(modes, Mf, mu, k).frequency_hz
            assert ref.wheel_hop_hz(c, corner) == pytest.approx(want, rel=1e-12)
            assert ref.wheel_hop_hz(c, corner) == ref.wheel_hop_hz(c, corner)  # kept per car
