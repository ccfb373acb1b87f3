"""Table 4: wheel hop against unsprung mass (eq. 27, reduced model, reference vehicle)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gqcar.identify import fit_step_tests
from gqcar.io.steptest_csv import read_step_tests
from gqcar.params import paper_baseline
from gqcar.reference import fox_like
from gqcar.wheelhop import format_wheel_hop_table, wheel_hop_table

DATA = Path(__file__).parents[1] / "data" / "fox"


@pytest.fixture(scope="module")
def rows():
    model = fit_step_tests(read_step_tests(DATA), n_pairs=3).model
    return wheel_hop_table(model, paper_baseline(), reference=fox_like())


def test_eq27_matches_table_4(rows):
    assert [round(r.eq27_hz, 1) for r in rows] == [14.3, 12.4, 11.1]
    assert [r.unsprung_mass_kg for r in rows] == pytest.approx([33.75, 45.0, 56.25])


def test_reduced_pole_matches_reference(rows):
    for r in rows:
        assert r.reduced_hz == pytest.approx(r.reference_hz, rel=0.02)
        assert r.full_order_hz == pytest.approx(r.reference_hz, rel=0.02)
    # heavier wheel, lower hop
    assert rows[0].reduced_hz > rows[1].reduced_hz > rows[2].reduced_hz


def test_format(rows):
    text = format_wheel_hop_table(rows)
    assert "eq.(27)" in text and "33.75" in text and len(text.splitlines()) == 5
