"""Float64, CPU-pinned JAX execution, scoped to this package.

JAX defaults to float32 and to the fastest device.  Identification of decay
rates from step responses needs float64 (the Jacobian of the projected
residual is ill-conditioned), and results must not depend on which
accelerator happens to be present.  Rather than flipping the global
``jax_enable_x64`` flag on import (which would silently change the dtype of
every array in an importing user's program), every public entry point of
``expfit`` and ``gqcar`` runs inside :func:`numerics`, a context manager that
enables x64 and pins the default device to the CPU only for its duration.

Users who call ``jax.grad`` / ``jax.jit`` on package functions themselves
should do so inside the same context::

    with expfit.numerics():
        g = jax.grad(loss)(params)

One process-wide setting is made on import, as a workaround for a known XLA
CPU bug: XLA's multi-threaded Eigen pool can wedge (a silent, permanent hang
while materialising a result) on vmapped graphs of small linear algebra such
as :func:`expfit.refit_batch` -- measured here: 5 of 5 runs of a 100-dataset
batch refit hung without the flag, 0 of 5 with it.  Importing expfit
therefore appends ``--xla_cpu_multi_thread_eigen=false`` to ``XLA_FLAGS``
unless the variable already mentions that flag (set it yourself to override),
or ``EXPFIT_KEEP_XLA_FLAGS=1`` is set.  The flag only takes effect if JAX's
CPU backend has not yet been initialised when expfit is imported; our
problems are small, so single-threaded Eigen costs nothing measurable.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable, Iterator
from typing import ParamSpec, TypeVar

_EIGEN_FLAG = "--xla_cpu_multi_thread_eigen=false"
if not os.environ.get(
    "EXPFIT_KEEP_XLA_FLAGS"
) and "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _EIGEN_FLAG).strip()

import jax  # noqa: E402  (after XLA_FLAGS: the backend reads it when it starts)

P = ParamSpec("P")
R = TypeVar("R")


@contextlib.contextmanager
def numerics() -> Iterator[None]:
    """Enable float64 and pin JAX to the CPU for the duration of the block."""
    with jax.enable_x64(True), jax.default_device(jax.devices("cpu")[0]):
        yield


def in_numerics(func: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run ``func`` inside :func:`numerics`."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with numerics():
            return func(*args, **kwargs)

    return wrapper
