"""Test-session settings that must be in place before JAX's CPU backend starts.

* One XLA compilation cache for the whole session, shared by every xdist
  worker (``-n 2``): the workers compile the same small kernels, and JAX's
  persistent cache (see ``expfit._numerics``) lets the second one load what
  the first compiled.  The directory is keyed by the checkout, so runs of the
  same tree reuse it, and it lives in the temporary directory, not in the
  user's cache.  ``EXPFIT_COMPILE_CACHE`` set in the environment (a path, or
  ``off``) wins.
* ``PJRT_NPROC=1`` (one XLA CPU worker thread, the setting under which
  jaxlib's batched LAPACK calls cannot deadlock) is set here as well as by
  ``import expfit``, so that a test module that starts JAX before importing
  expfit still gets it.
* One BLAS thread per worker (``OPENBLAS_NUM_THREADS`` and its MKL/OpenMP
  siblings, unless set): two xdist workers on two cores with two BLAS threads
  each oversubscribe the machine, and the small numpy/scipy factorisations of
  the tests ran 10-18 times slower so (measured with the test_estimate.py file
  and the plain-scipy side of benchmarks/bench_cold_fit.py, side by side).

Under ``--dist loadscope`` the files that repeat the same fits of ``data/fox``
(``test_cli_demo.py`` runs ``gqcar demo``; ``test_validation.py`` and
``test_study.py`` use the same fits in-process) form one scope, so they run on
one worker, the demo first: the others reuse the programs JAX traced and
compiled for it, in memory (the persistent cache saves only XLA's compilation,
not the tracing, which is most of a warm fit's cost).  Files of independent,
seconds-long tests (notebooks, benchmark smoke runs, repetition loops) are
split into one scope per test, and the longest scopes are sent first, so that
neither worker idles at the end while the other runs a long module.

It also holds the session-scoped fixtures of the expensive fits that several
test files need (the bundled ``data/fox`` step tests, the recommended automatic
order fit, the paper's j = 3 without constraints).  With ``--dist loadscope``
each worker computes a fixture at most once, whichever files it runs.  Project
modules are imported inside the fixtures only, so a broken import surfaces in
the test that needs it.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[1]


def _shared_cache_dir() -> str:
    key = hashlib.sha256(str(_ROOT).encode()).hexdigest()[:12]
    return str(Path(tempfile.gettempdir()) / f"gqcar-tests-jax-cache-{key}")


os.environ.setdefault("EXPFIT_COMPILE_CACHE", _shared_cache_dir())
for _blas in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_blas, "1")
if not os.environ.get("EXPFIT_KEEP_XLA_FLAGS"):
    os.environ.setdefault("PJRT_NPROC", "1")


@pytest.fixture(scope="session")
def fox_reference():
    """The reference vehicle that ``data/fox`` was simulated on (its exact answers)."""
    from gqcar.reference import fox_like

    return fox_like()


@pytest.fixture(scope="session")
def fox_tests():
    """The bundled ``data/fox`` step tests (T = 0.02 s, 1.5 s, 1 kN); absent data fail."""
    from gqcar.commands.demo import find_data, step_test_files
    from gqcar.io.steptest_csv import read_step_tests

    d = find_data("fox")
    assert d is not None, "data/fox is missing from the checkout"
    return read_step_tests(step_test_files(d))


@pytest.fixture(scope="session")
def fox_recommended(fox_tests):
    """The recommended fit of ``data/fox``: automatic order, x(0) = x'(0) = 0."""
    from gqcar.identify import fit_step_tests

    return fit_step_tests(fox_tests, "auto", constraints=True)


@pytest.fixture(scope="session")
def fox_j3_free(fox_tests):
    """The paper's setting on ``data/fox``: j = 3, no initial-state constraints."""
    from gqcar.identify import fit_step_tests

    return fit_step_tests(fox_tests, 3, constraints=False)


# files that pay for the same fits: one loadscope scope (one worker, in file order).
# test_study.py needs the recommended fit too: after the demo it is a lookup of the
# programs the demo traced, on another worker it is a second automatic-order fit.
SHARED_SCOPES = {
    "tests/test_cli_demo.py": "data-fox-fits",
    "tests/test_validation.py": "data-fox-fits",
    "tests/test_study.py": "data-fox-fits",
}
# files whose tests share no module fixture and each cost seconds (a notebook kernel,
# a benchmark subprocess, a repetition loop): one scope per test, so that the two
# workers split them instead of one running the whole file at the end
PER_TEST_SCOPES = frozenset(
    {"tests/test_notebooks.py", "tests/test_benchmarks.py", "tests/test_stress.py"}
)
# Scopes that take longest go first (longest-processing-time-first scheduling): the
# worker that gets the last, short scopes then finishes near the other instead of
# idling while it runs a long module.  Rough seconds of one worker on the quiet 2-core
# machine, from ``--durations`` (only their order is used).
LONG_SCOPES_S = {
    "data-fox-fits": 60.0,
    "tests/test_recordings.py": 55.0,
    "tests/test_benchmarks.py": 25.0,
    "tests/test_notebooks.py": 15.0,
    "tests/test_uncertainty.py": 15.0,
    "tests/test_stress.py": 5.0,
}


def _file_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def _scope_of(nodeid: str) -> str | None:
    """The scope this file's tests share, or None for xdist's own (module or class)."""
    path = _file_of(nodeid)
    if path in PER_TEST_SCOPES:
        return nodeid
    return SHARED_SCOPES.get(path)


def pytest_collection_modifyitems(config, items):
    """Long scopes first (stable: the order inside a file and among the rest is kept)."""
    if config.getoption("dist", "no") != "loadscope":
        return

    def weight(item) -> float:
        path = _file_of(item.nodeid)
        return LONG_SCOPES_S.get(SHARED_SCOPES.get(path, path), 0.0)

    items.sort(key=lambda item: -weight(item))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadscope`` with the scopes above, in collection order; other modes unchanged."""
    if config.getoption("dist", None) != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    # xdist would reorder the scopes by their number of tests (many cheap tests
    # first, the long modules last): keep the order made above instead.
    config.option.loadscopereorder = False

    class SharedScopeScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _scope_of(nodeid) or super()._split_scope(nodeid)

    return SharedScopeScheduling(config, log)
