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
(``test_cli_demo.py`` runs ``gqcar demo``; ``test_validation.py`` checks the
same numbers in-process) form one scope, so they run on one worker, the demo
first: the second reuses the programs JAX traced and compiled for the first,
in memory (the persistent cache saves only XLA's compilation, not the tracing,
which is most of a warm fit's cost).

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


# files that pay for the same fits: one loadscope scope (one worker, in file order)
SHARED_SCOPES = {
    "tests/test_cli_demo.py": "data-fox-fits",
    "tests/test_validation.py": "data-fox-fits",
}


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadscope`` with :data:`SHARED_SCOPES` merged; other modes unchanged."""
    if config.getoption("dist", None) != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class SharedScopeScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return SHARED_SCOPES.get(nodeid.split("::", 1)[0]) or super()._split_scope(nodeid)

    return SharedScopeScheduling(config, log)
