"""Execute every notebook in notebooks/ (stored without outputs) and read its checks by tag.

A notebook states its numbers in cells tagged ``checks`` (cell metadata
``"tags": ["checks"]``): each such cell compares a result with an independent
value (the reference vehicle's exact modes, a grid search, finite differences,
a closed form) by ``assert``.  This test reads the tags, not the prose:

* every notebook has at least one ``checks`` cell, every ``checks`` cell
  asserts, and every cell that asserts is tagged (a check cannot hide in an
  untagged cell, nor a tag sit on a cell that checks nothing);
* after execution every ``checks`` cell has run (an execution count) and left
  no error output; a failed assertion fails the cell, hence this test;
* the notebooks read like a user's session: the public ``gqcar`` names for
  reading and fitting, figures shown inline (no backend forced, no image file
  written as a round trip).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
CHECK_TAG = "checks"
# private routes to what the public namespace offers (gqcar.read_step_tests, ...)
NOT_PUBLIC = re.compile(
    r"from gqcar\.(io\.steptest_csv|identify|reference) import|matplotlib\.use\(|\.savefig\("
)


def _code_cells(nb):
    return [c for c in nb.cells if c.cell_type == "code"]


def _is_check(cell) -> bool:
    return CHECK_TAG in cell.get("metadata", {}).get("tags", [])


def _asserts(cell) -> bool:
    return re.search(r"^\s*assert\b", cell.source, re.M) is not None


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_checks_are_tagged(path):
    """The structure the execution test relies on, without running anything."""
    nb = nbformat.read(path, as_version=4)
    code = _code_cells(nb)
    assert all(not c.get("outputs") for c in code), f"{path.name} is stored with outputs"
    checks = [k for k, c in enumerate(code) if _is_check(c)]
    assert checks, f"{path.name}: no cell tagged {CHECK_TAG!r}"
    untagged = [k for k, c in enumerate(code) if _asserts(c) and not _is_check(c)]
    assert untagged == [], f"{path.name}: code cells {untagged} assert but are not tagged"
    empty = [k for k in checks if not _asserts(code[k])]
    assert empty == [], (
        f"{path.name}: code cells {empty} are tagged {CHECK_TAG!r} but assert nothing"
    )
    private = [k for k, c in enumerate(code) if NOT_PUBLIC.search(c.source)]
    assert private == [], (
        f"{path.name}: code cells {private} bypass the public API or the inline display"
    )


@pytest.mark.timeout(900)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_and_its_checks_pass(path):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on any error or failed assertion
    print(f"{path.name}: {time.perf_counter() - t0:.1f} s")
    checks = [c for c in _code_cells(nb) if _is_check(c)]
    assert checks and all(c.execution_count is not None for c in checks)
    errors = [o for c in checks for o in c.outputs if o.output_type == "error"]
    assert errors == []
    # figures are displayed inline, as in a user's session
    images = [o for c in _code_cells(nb) for o in c.outputs if "image/png" in o.get("data", {})]
    assert images, f"{path.name} shows no figure"
