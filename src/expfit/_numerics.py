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
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import ParamSpec, TypeVar

import jax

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
