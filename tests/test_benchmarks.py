"""Smoke runs of the benchmarks: each runs end to end at its smallest setting.

A benchmark that nobody runs rots silently (an import of a renamed private
helper, a peer library refusing a model): these runs catch that.  Each runs
in a copy of ``benchmarks/`` inside a temporary tree (``data`` linked), so the
committed ``results_*.json`` and ``docs/`` are never rewritten, and checks
one number of its output that a broken route would get wrong.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(tmp_path: Path, script: str, *args: str, timeout: float = 600) -> str:
    shutil.copytree(ROOT / "benchmarks", tmp_path / "benchmarks")
    (tmp_path / "data").symlink_to(ROOT / "data")
    (tmp_path / "docs").mkdir()
    proc = subprocess.run(
        [sys.executable, str(tmp_path / "benchmarks" / script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return proc.stdout


@pytest.mark.timeout(900)
def test_bench_chain_routes_agree(tmp_path, fox_tests):
    # The benchmark's own model is the automatic-order fit (one compiled program per
    # order); its routes are what this smoke run is for, so it gets a fixed-order fit
    # with the same x(0) = x'(0) = 0 constraints (python-control's interconnect refuses
    # a velocity feedthrough) through its --model option.
    import json

    from gqcar.identify import fit_step_tests

    ident = fit_step_tests(fox_tests, 5, zero_initial_displacement=True, zero_initial_velocity=True)
    model = tmp_path / "MODEL.json"
    model.write_text(json.dumps(ident.to_model_json()))
    out = _run(
        tmp_path, "bench_chain.py", "--variants", "2", "--no-symbolic", "--model", str(model)
    )
    agreement = r"DC gain agreement gqcar vs python-control route: (\S+), vs jit route: (\S+)"
    m = re.search(agreement, out)
    assert m, out[-1500:]
    # two exact interconnections of the same state space: agreement to round-off
    assert float(m.group(1)) < 1e-9 and float(m.group(2)) < 1e-9


@pytest.mark.timeout(900)
def test_bench_warnings_quick(tmp_path):
    out = _run(tmp_path, "bench_warnings.py", "--quick")
    for flag in ("REDUCTION_ERROR", "REDUCED_MODE_SHIFTED", "REDUCED_HOP_SHIFTED", "NO_HOP_PAIR"):
        assert flag in out, flag
    assert not (tmp_path / "docs" / "warnings.md").exists()  # --quick writes no table


@pytest.mark.timeout(900)
def test_bench_uncertainty_small(tmp_path):
    out = _run(tmp_path, "bench_uncertainty.py", "--draws", "5")
    assert '"failures": []' in out
