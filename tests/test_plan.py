"""gqcar.plan and ``gqcar plan``: predicted standard errors of a test before it is run.

Independent expected values: the exact receptance of the reference vehicle
(its modal expansion must reproduce it), the exact scaling of a least-squares
covariance with noise / force (``cov = noise^2 (J^T J)^-1`` with J proportional
to the force), and the 1/sqrt(n) law for more samples of the same record.
The Fisher covariance itself is validated by Monte Carlo in ``test_uncertainty.py``.
"""

from __future__ import annotations

import argparse
import re

import numpy as np
import pytest

from gqcar.errors import InputError
from gqcar.params import paper_baseline
from gqcar.plan import PlanFlag, plan, reference_model


@pytest.fixture(scope="module")
def model():
    return reference_model()


def test_reference_model_is_the_modal_expansion():
    from gqcar.reference import fox_like

    veh = fox_like()
    full = reference_model(veh, max_mode_hz=np.inf)
    s = 2j * np.pi * np.array([0.0, 1.0, 2.2, 7.0, 12.0, 25.0])
    H = veh.receptance(s)  # [k, point, excited]
    p = -full.sigma + 1j * full.omega
    r = full.residues_m_per_N
    Hm = np.einsum("nk,epk->npe", 1 / (s[:, None] - p), r) + np.einsum(
        "nk,epk->npe", 1 / (s[:, None] - p.conj()), r.conj()
    )
    np.testing.assert_allclose(Hm, H, rtol=1e-7, atol=1e-9 * np.max(np.abs(H)))
    m = reference_model(veh)
    assert m.n_pairs == 4  # roll, heave, pitch and frame torsion below 30 Hz
    assert np.all(np.hypot(m.sigma, m.omega) / (2 * np.pi) < 30.0)


def test_scaling_with_noise_force_and_samples(model):
    car = paper_baseline()
    a = plan(model, car, [100.0], 1.5, 1000.0, 1e-5)[0]
    b = plan(model, car, [100.0], 1.5, 500.0, 2e-5)[0]  # 4x noise/force
    assert b.hop_hz_std == pytest.approx(4 * a.hop_hz_std, rel=1e-6)
    assert b.G_abs_std_at_hop == pytest.approx(4 * a.G_abs_std_at_hop, rel=1e-6)
    assert b.band_relative_std == pytest.approx(4 * a.band_relative_std, rel=1e-6)
    # 4x the rate over the same record: ~4x the samples, std ~ 1/2 (not exact: the
    # extra samples sit between the old ones, not independent repeats)
    c = plan(model, car, [400.0], 1.5, 1000.0, 1e-5)[0]
    assert 0.4 < c.band_relative_std / a.band_relative_std < 0.6
    assert a.hop_hz == pytest.approx(12.36, abs=0.05)
    slow = plan(model, car, [30.0], 1.5, 1000.0, 1e-5)[0]
    assert PlanFlag.ALIASED in slow.flags and PlanFlag.ALIASED not in a.flags


def test_bad_settings(model):
    car = paper_baseline()
    with pytest.raises(InputError, match="rate: must be a positive"):
        plan(model, car, [0.0], 1.5, 1000.0, 1e-5)
    with pytest.raises(InputError, match="noise: must be a positive"):
        plan(model, car, [100.0], 1.5, 1000.0, float("nan"))
    with pytest.raises(InputError, match="does not determine|no test records"):
        plan(model, car, [100.0], 1.5, 1000.0, 1e-5, tests=("FL",))


def _run(argv):
    from gqcar.commands import plan as cmd

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cmd.add_parser(sub)
    args = parser.parse_args(["plan", *argv])
    return args.run(args)


def test_command_prints_table(capsys, tmp_path):
    out = tmp_path / "plan.json"
    assert _run(["--rate", "100,200", "--noise-mm", "0.01", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rate [Hz]" in text and text.count("\n") >= 4
    import json

    rows = json.loads(out.read_text())["rows"]
    assert [r["rate_hz"] for r in rows] == [100.0, 200.0]
    assert rows[1]["hop_band_relative_std"] < rows[0]["hop_band_relative_std"]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--rate", "100,abc"], r"--rate: not a number: 'abc'"),
        (["--rate", "100,,200"], r"--rate: give comma-separated"),
        (["--duration", "-1"], r"--duration: must be a positive"),
        (["--tests", "FL,XX"], r"--tests: unknown corner 'XX'"),
        (["--tests", "FL,FR"], r"--tests: give all four corners or FL,RL"),
        (["missing.json"], r"missing.json"),
    ],
)
def test_command_bad_input_one_line(argv, match):
    with pytest.raises(InputError, match=match) as err:
        _run(argv)
    assert "\n" not in str(err.value)


def test_cli_exit_code_2(capsys):
    from gqcar import cli

    assert "plan" in cli.COMMANDS
    assert cli.main(["plan", "--rate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rate" in err[0]


def test_cli_unknown_option_names_plan_help(capsys):
    """An unknown option is reported by the subcommand, whose --help lists the options."""
    from gqcar import cli

    assert cli.main(["plan", "--rates=100"]) == 2
    assert capsys.readouterr().err == (
        "gqcar plan: error: unrecognized arguments: --rates=100 (see gqcar plan --help)\n"
    )


@pytest.mark.parametrize(
    ("output", "message"),
    [
        ("missing/p.json", "{o}: directory {t}/missing does not exist; create it first"),
        ("dir", "{o}: is a directory; give the name of the file to write"),
    ],
)
def test_bad_output_refused_before_planning(tmp_path, monkeypatch, output, message):
    """-o into a missing folder or onto a folder: refused (nothing created), before plan()."""
    import gqcar.plan

    def no_plan(*args, **kwargs):
        raise AssertionError("plan() ran before -o was checked")

    monkeypatch.setattr(gqcar.plan, "plan", no_plan)
    (tmp_path / "dir").mkdir()
    o = tmp_path / output
    with pytest.raises(InputError, match=re.escape(message.format(o=o, t=tmp_path))):
        _run(["--rate", "100", "-o", str(o)])
    assert sorted(x.name for x in tmp_path.iterdir()) == ["dir"]
