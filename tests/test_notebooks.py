"""Execute every notebook in notebooks/ (stored without outputs).

The notebooks check their own numbers with ``assert`` against independent
values (the reference vehicle, a grid search, finite differences): a failed
assertion is a failed cell, hence a failed test.  This test also requires that
each notebook asserts something.
"""

from __future__ import annotations

import time
from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3


@pytest.mark.timeout(1500)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") for c in code), f"{path.name} is stored with outputs"
    assert any("assert " in c.source for c in code), f"{path.name} asserts no number"
    monkeypatch.setenv("GQCAR_NB_OUT", str(tmp_path))
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on any error or failed assertion
    print(f"{path.name}: {time.perf_counter() - t0:.1f} s")
