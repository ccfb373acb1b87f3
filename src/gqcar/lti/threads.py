"""One BLAS thread for loops of small dense linear algebra (best effort, results unchanged).

The reductions, Lyapunov solves and eigen-decompositions of G_ii (a few dozen
states) are far too small for a multi-threaded BLAS: OpenBLAS's default of one
thread per core only adds synchronisation, and its idle threads spin, which on a
loaded machine costs CPU time the other processes need.  The finite differences
of :func:`gqcar.uncertainty.propagate` (a few hundred balanced reductions),
:func:`gqcar.build.order_advice` and the reductions of :func:`gqcar.study.run_study`
run under :func:`one_blas_thread` (``benchmarks/bench_demo.py`` measures the demo).

OpenBLAS splits a product over the rows and columns of its result, not within
the dot products of these sizes, so for these loops the thread count does not
change the numbers: the demo's RESULT.json is the same to the bit either way.
(Not so for the whole demo: with one thread throughout, its standard errors
change in the last bits.)  The limit is applied with
:mod:`threadpoolctl` when it is installed (it reaches the BLAS that numpy and
scipy loaded, whatever its name); without it nothing changes but the speed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with the loaded BLAS libraries limited to one thread (if possible)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # an optional speed-up: the results do not depend on it
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
