"""gqcar.identify on the reference vehicle (section 5; ideal-step data, see test_recordings).

Fits are module-scoped and reuse shapes: each new expfit problem shape costs a JIT compile.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gqcar.identify import _merge_groups, fit_step_tests
from gqcar.io.steptest_csv import read_step_tests
from gqcar.modal import ModalModel
from gqcar.reference import fox_like
from gqcar.steptests import StepTests

DATA = Path(__file__).resolve().parents[1] / "data"
AUTO_MAX = 6  # the rig fit: orders above 6 only cost compile time on 1000-sample tests


@pytest.fixture(scope="module")
def ref_modes():
    m = fox_like().modes()[:3]
    return np.array([x.sigma_per_s for x in m]), np.array([x.omega_rad_s for x in m])


@pytest.fixture(scope="module")
def fox():
    return read_step_tests(DATA / "fox")


@pytest.fixture(scope="module")
def rig():
    return read_step_tests(DATA / "fox-rig")


@pytest.fixture(scope="module")
def fox_j3(fox):
    return fit_step_tests(fox, 3, constraints=False)


@pytest.fixture(scope="module")
def fox_auto(fox):
    return fit_step_tests(fox)  # the defaults, max_pairs included


@pytest.fixture(scope="module")
def rig_j3(rig):
    return fit_step_tests(rig, 3, constraints=False)


@pytest.fixture(scope="module")
def rig_auto(rig):
    return fit_step_tests(rig, max_pairs=AUTO_MAX)


def _match(ident, ref_modes):
    """Fitted (sigma, omega, sigma_se, omega_se) of the pairs nearest the three body modes."""
    s, w = ref_modes
    f = ident.fit
    idx = [int(np.argmin(np.abs(f.poles - (-sk + 1j * wk)))) for sk, wk in zip(s, w, strict=True)]
    return f.sigma[idx], f.omega[idx], f.sigma_se[idx], f.omega_se[idx]


def _rel(ident, ref_modes):
    s, w, _, _ = _match(ident, ref_modes)
    return np.abs(s / ref_modes[0] - 1), np.abs(w / ref_modes[1] - 1)


def test_paper_setting_within_one_percent(fox_j3, ref_modes):
    es, ew = _rel(fox_j3, ref_modes)
    assert np.all(es < 0.01) and np.all(ew < 0.01), (es, ew)
    assert not any("imposed" in n for n in fox_j3.notes)


def test_default_auto_within_one_percent(fox, fox_auto, ref_modes):
    es, ew = _rel(fox_auto, ref_modes)
    assert np.all(es < 0.01) and np.all(ew < 0.01), (es, ew)
    assert fox_auto.fit.n_pairs >= 4  # the 18.5 Hz frame torsion mode is in the model
    assert np.any(np.abs(fox_auto.fit.omega - 116.14) < 1.0)
    c = fox_auto.constraints
    assert c["static_term"] and not c["zero_initial_velocity"] and c["reciprocity"]
    assert c["input"] == "measured" and fox_auto.input_models == dict.fromkeys(fox.excited, "step")
    # the residual compliance: symmetric (reciprocity ties it like the residues), and at
    # round-off here: with the aliased frame modes as pairs every mode of the reference
    # vehicle is in the model, and the reference has no feedthrough (ZERO_RTOL of H(0))
    D = fox_auto.model.static_compliance_m_per_N
    np.testing.assert_array_equal(D, D.T)
    assert not fox_auto.model.has_static_compliance
    # the residual pair at omega ~ 0 (info) is named in the report's notes
    assert fox_auto.model.info["residual_pairs"] == [0]
    assert any(n.startswith("pair(s) 1 (numbered by omega): residual") for n in fox_auto.notes)


def test_default_auto_beats_era_on_noise_free_data(fox_auto, ref_modes):
    """data/fox is noise-free and exactly a sum of modes (aliased above 25 Hz): ERA on
    the same data reaches 0.00023 % / 0.000013 % at j = 8 (0.022 % / 0.002 % at j = 5),
    the default (rank-one residues) 0.000018 % / 0.0000063 % (peer table,
    data/README.md; free residues 0.00018 % / 0.000029 %); held to twice that.
    It needs the aliased frame modes as residual pairs (0.176 % / 0.033 % without)."""
    from expfit import residual_pairs

    es, ew = _rel(fox_auto, ref_modes)
    assert np.all(es < 3.6e-7) and np.all(ew < 1.3e-7), (es, ew)
    assert fox_auto.constraints["residues"] == "rank_one"
    assert np.any(residual_pairs(fox_auto.fit))
    assert fox_auto.model.info["residual_pairs"]
    assert "residual pair" in fox_auto.report()


def test_rig_paper_setting_within_three_se(rig_j3, ref_modes):
    s, w, ss, ws = _match(rig_j3, ref_modes)
    assert np.all(np.abs(s - ref_modes[0]) < 3 * ss), (s - ref_modes[0]) / ss
    assert np.all(np.abs(w - ref_modes[1]) < 3 * ws), (w - ref_modes[1]) / ws


def test_rig_default_within_one_percent(rig_auto, ref_modes):
    es, ew = _rel(rig_auto, ref_modes)
    assert np.all(es < 0.01) and np.all(ew < 0.01), (es, ew)


def test_reciprocity_makes_model_symmetric(fox_j3):
    c = fox_j3.model.coefficients_m_per_N
    np.testing.assert_array_equal(c, np.transpose(c, (1, 0, 2)))
    assert len(fox_j3.constraints["tie_groups"]) == 6
    assert fox_j3.channel_labels[3] == "FL->RR"
    assert fox_j3.channel("RR", "FL") == 12


def test_half_equals_four_tests(fox, fox_j3, ref_modes):
    """FL+RL (section 9) against the four tests at j = 3.  Both are truncated models of
    data with more modes; with rank-one residues the half set's body modes are 0.25 % /
    0.009 % off the reference vehicle's (the free residues' 0.65 % / 0.07 %), the four
    tests' 0.04 % / 0.003 %: each is checked against the reference, at twice those."""
    half = StepTests((fox["FL"], fox["RL"]))
    h = fit_step_tests(half, 3, constraints=False)
    assert h.constraints["lateral_symmetry"] and h.constraints["residues"] == "rank_one"
    es, ew = _rel(h, ref_modes)
    assert np.all(es < 5e-3) and np.all(ew < 2e-4), (es, ew)
    es4, ew4 = _rel(fox_j3, ref_modes)
    assert np.all(es4 < 8e-4) and np.all(ew4 < 7e-5), (es4, ew4)
    t = np.linspace(0, 1.5, 151)
    a, b = h.model.step_response(t), fox_j3.model.step_response(t)
    assert np.max(np.abs(a - b)) < 5e-3 * np.max(np.abs(b))
    assert h.model.coefficients_m_per_N.shape == (4, 4, 7)


def test_model_json_round_trip(fox_auto):
    import json

    d = json.loads(json.dumps(fox_auto.to_model_json(), allow_nan=False))
    m = ModalModel.from_dict(d)
    np.testing.assert_array_equal(m.sigma, fox_auto.model.sigma)
    np.testing.assert_array_equal(m.coefficients_m_per_N, fox_auto.model.coefficients_m_per_N)
    assert np.all(np.diff(d["omega"]) > 0)
    assert d["force_N"] == {"FL": 1000.0, "FR": 1000.0, "RL": 1000.0, "RR": 1000.0}
    assert set(d["statistics"]["per_test"]["RL"]["nrmse"]) == {"FL", "FR", "RL", "RR"}
    assert d["order_selection"] and any(r["chosen"] for r in d["order_selection"])
    assert d["n_pairs"] == fox_auto.fit.n_pairs
    assert len(d["damping_ratio_se"]) == d["n_pairs"]


def test_report(fox_auto, rig_auto):
    text = fox_auto.report()
    assert "sigma" in text and "zeta" in text and "NRMSE" in text and "<- chosen" in text
    lines = text.splitlines()
    f = fox_auto.fit
    # one row per pair, carrying the fit's numbers (to the printed 4 decimals)
    head = next(i for i, ln in enumerate(lines) if "sigma [1/s]" in ln)
    for k, row in enumerate(lines[head + 1 : head + 1 + f.n_pairs]):
        assert row.split()[0] == str(k + 1)
        assert f"{f.sigma[k]:.4f}" in row and f"{f.frequency_hz[k]:.4f}" in row
    # the NRMSE grid: the RR row holds nrmse_grid()'s last row, in order
    grid = next(i for i, ln in enumerate(lines) if ln.startswith("    test "))
    rr = next(ln for ln in lines[grid:] if ln.startswith("    RR "))
    np.testing.assert_allclose(
        [float(v) for v in rr.split()[1:]], fox_auto.nrmse_grid()[3], rtol=5e-3
    )  # printed with 3 significant digits: half a unit in the last digit is <= 5e-3
    # the order table marks the chosen order, and only that one
    chosen = [ln for ln in lines if ln.endswith("<- chosen")]
    assert len(chosen) == 1 and int(chosen[0].split()[0]) == f.n_pairs
    solver = [ln for ln in lines if ln.startswith("  solver: ")]
    assert len(solver) == 1 and f"{f.solver['iterations']} iterations" in solver[0]
    assert sum(ln.startswith("  WARNING: ") for ln in lines) == len(f.warnings)
    assert rig_auto.tests["FL"].step_force_N == pytest.approx(985.0, abs=0.5)
    assert "input: measured" in rig_auto.report()


def test_low_order_constrained_note(fox):
    ident = fit_step_tests(fox, 3, zero_initial_velocity=True)
    assert ident.notes and "x'(0)=0" in ident.notes[0]
    assert "NOTE" in ident.report()


def test_no_constraints_unties_channels(fox, fox_j3):
    free = fit_step_tests(fox, 3, constraints=False, reciprocity=False)
    assert not free.constraints["reciprocity"] and not free.constraints["tie_groups"]
    # the reference car is reciprocal: untied channels agree with the tied fit's poles
    np.testing.assert_allclose(free.fit.omega, fox_j3.fit.omega, rtol=2e-3)


def test_bad_input_model(fox):
    with pytest.raises(ValueError, match="input must be one of measured, step"):
        fit_step_tests(fox, 3, input="ideal")
    with pytest.raises(ValueError, match="settled_force must be one of trend, samples"):
        fit_step_tests(fox, 3, settled_force="smooth")
    with pytest.raises(ValueError, match="contradicts static_term"):
        fit_step_tests(fox, 3, zero_initial_displacement=True, static_term=True)


def test_bad_order(fox):
    with pytest.raises(ValueError, match="n_pairs"):
        fit_step_tests(fox, 0)
    with pytest.raises(ValueError, match="n_pairs"):
        fit_step_tests(fox, "three")


def test_merge_groups():
    assert _merge_groups([[1, 4], [4, 7], [2, 3]]) == [[1, 4, 7], [2, 3]]


def test_rise_inside_one_sample_is_reported():
    """A force that rises from 10 % to 90 % between two samples (5 ms rise at 100 Hz) cannot
    be timed from the samples: the fit records which tests and says how far |H| may be
    off -- omega dt / 3 for a rise inside the first interval (centred at dt / 3), omega
    dt / 2 for one two samples later (the hold's ramp, centred at dt / 2, is kept); a rise
    spanning samples (25 ms) says nothing."""
    import dataclasses

    from gqcar.steptests import StepTest
    from gqcar.validation import RECORDINGS

    ref = fox_like()
    rec = dataclasses.replace(RECORDINGS[0], duration_s=1.0)
    assert rec.rate_hz == 100.0 and rec.rise_time_s <= 0.5 / rec.rate_hz  # inside one sample
    tests = rec.tests(ref)
    fast = fit_step_tests(tests, 3)
    assert fast.model.info["rise_unresolved"] == ["FL", "FR", "RL", "RR"]
    assert fast.model.info["rise_in_first_interval"] == ["FL", "FR", "RL", "RR"]
    (note,) = [n for n in fast.notes if "between two samples" in n]
    in_band = fast.model.omega[~np.isin(np.arange(3), fast.model.info["residual_pairs"])]
    assert "centred at dt / 3" in note
    assert f"({100 * in_band.max() * 0.01 / 3:.2g} %" in note  # omega dt / 3

    def late(t):  # the same test, its force and response two samples later
        pad = lambda a: np.concatenate([np.zeros(a.shape[:-1] + (2,)), a[..., :-2]], -1)  # noqa: E731
        return StepTest(t.excited, t.time_s, pad(t.displacement_m), pad(t.force_N))

    delayed = StepTests(tuple(late(t) if t.excited == "FL" else t for t in tests))
    assert not delayed["FL"].rise_resolved and not delayed["FL"].rises_in_first_interval
    mixed = fit_step_tests(delayed, 3)
    assert mixed.model.info["rise_unresolved"] == ["FL", "FR", "RL", "RR"]
    assert mixed.model.info["rise_in_first_interval"] == ["FR", "RL", "RR"]
    rises = [n for n in mixed.notes if "between two samples" in n]
    assert [n.split(" rises")[0] for n in rises] == [
        "the force of FR, RL, RR",
        "the force of FL",
    ]
    assert "centred at dt / 3" in rises[0] and "centred at dt / 2" in rises[1]
    slow = fit_step_tests(dataclasses.replace(rec, rise_time_s=0.025).tests(ref), 3)
    assert slow.model.info["rise_unresolved"] == []
    assert not any("between two samples" in n for n in slow.notes)
