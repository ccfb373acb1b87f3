"""Float64, CPU-pinned JAX execution, scoped to this package; XLA CPU threading; compile cache.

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

Process-wide settings made on import
------------------------------------
Importing expfit sets two environment variables that XLA's CPU backend reads
once, when it starts, and configures JAX's persistent compilation cache.
Nothing else global changes.

*One XLA CPU worker thread* (``PJRT_NPROC=1``, unless the variable is already
set).  XLA's CPU client runs a program's thunks, and the LAPACK custom calls
among them, on an "intra-op" thread pool sized to the number of usable cores.
In jaxlib 0.10 a batched LAPACK call (``geqrf``/``orgqr`` behind
``jnp.linalg.qr``, ``potrf``, ``syevd``, ...) whose batch is large enough
(about 2e5 flops in all) splits the batch into chunks, schedules them on that
same pool and blocks until they finish.  When every pool worker is itself
inside such a call -- two independent batched QRs of one jitted graph on a
2-core machine suffice; expfit's projection of several blocks of different
lengths is exactly that -- no worker is left to run the chunks and the
process waits forever with no CPU use (native stacks: every ``tf_XLAEigen``
worker in ``absl::BlockingCounter::Wait`` under ``jax::ParallelBatchMap``,
the Python thread in ``jax.device_get``).  With one worker the LAPACK kernels
run the whole batch inline (they only fan out when the pool has two or more
threads), so this deadlock cannot occur.  Any pool of two or more can
deadlock (it takes as many concurrent batched calls as workers), so no other
size is safe.  Little is given up: our matrices are a few hundred by a few
columns, too small for a split across threads to pay for its hand-offs
(``benchmarks/bench_threads.py`` times both side by side).  numpy/SciPy BLAS
and the process's CPU affinity are not touched.  Setting ``PJRT_NPROC``
yourself (or ``EXPFIT_KEEP_XLA_FLAGS=1``) keeps your value; a value above 1
brings the deadlock back on this jaxlib.

*Single-threaded Eigen* (``--xla_cpu_multi_thread_eigen=false`` appended to
``XLA_FLAGS`` unless the variable already mentions that flag): the earlier
workaround, after :func:`expfit.refit_batch` hung on the default pool without
it (most likely the same fan-out).  It keeps Eigen's contractions off the pool
for a user who raises ``PJRT_NPROC``, and costs nothing with one worker.

Both only take effect if JAX's CPU backend has not yet started when expfit is
imported (import expfit before running JAX computations); a warning says so
when it had.  ``EXPFIT_KEEP_XLA_FLAGS=1`` leaves both variables alone.

*Persistent compilation cache.*  A large part of a cold fit's time is XLA
compilation of a handful of small programs, the same for every run of the
same problem shape.  Unless JAX's cache directory is already configured (by
``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), expfit points it at
``$XDG_CACHE_HOME/gqcar-jax/jaxlib-<version>`` (``$XDG_CACHE_HOME`` defaults to
``~/.cache``; one subdirectory per jaxlib version, whose entries no other
version can use, so an old one may simply be deleted) and lowers the
thresholds so that kernels which compile in well under JAX's default one
second are kept too.  The environment variable ``EXPFIT_COMPILE_CACHE``
controls it: ``off`` (or ``0``, ``false``, ``no``) disables it, a directory
path relocates it.  Several processes may share the directory: entries are
keyed by a hash of the program, the compiler options and the jax/jaxlib
versions.  JAX writes an entry in place, not by rename: without a lock, a
process that reads an entry while another is still writing it gets a
truncated file, warns and compiles afresh.  So when the ``filelock`` package
is installed, expfit also caps the directory at 1 GiB, which makes JAX take
its lock file around every read and write (and evict least recently used
entries); two ``gqcar fit`` processes started together on an empty cache then
both succeed, agree, and warn of nothing.  JAX's capped mode expects every
entry to have its access-time file, which uncapped writers do not leave:
do not point an uncapped JAX process at the same directory.  An unwritable
directory disables the cache silently.
"""

from __future__ import annotations

import contextlib
import functools
import os
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import ParamSpec, TypeVar

THREADS_ENV = "PJRT_NPROC"
"""XLA's CPU client sizes its intra-op thread pool from this variable (then ``NPROC``)."""
KEEP_ENV = "EXPFIT_KEEP_XLA_FLAGS"
"""Set to a non-empty value to leave ``XLA_FLAGS`` and ``PJRT_NPROC`` alone."""
CACHE_ENV = "EXPFIT_COMPILE_CACHE"
"""``off``/``0``/``false``/``no``: no persistent compilation cache; a path: the cache directory."""
CACHE_MAX_BYTES = 1 << 30
"""Cap on the cache directory when JAX can lock it (``filelock`` installed)."""

_EIGEN_FLAG = "--xla_cpu_multi_thread_eigen=false"
_CACHE_OFF = frozenset({"off", "0", "false", "no", "none", "disable", "disabled"})

_keep = bool(os.environ.get(KEEP_ENV))
_threads_were_set = THREADS_ENV in os.environ
if not _keep:
    os.environ.setdefault(THREADS_ENV, "1")
    if "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _EIGEN_FLAG).strip()

import jax  # noqa: E402  (after the environment: the backend reads it when it starts)


def _warn_if_backend_started() -> None:
    """Say so when the settings above came too late to reach the running backend."""
    if _keep or _threads_were_set:
        return
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized()
    except Exception:  # private API: never let a probe break the import
        return
    affinity = getattr(os, "sched_getaffinity", None)  # Linux; elsewhere all cores
    cores = len(affinity(0)) if affinity else (os.cpu_count() or 1)
    if started and cores > 1:
        warnings.warn(
            "JAX's CPU backend was started before expfit was imported, so XLA's CPU "
            f"thread pool was not limited to one thread ({THREADS_ENV}=1); batched "
            "linear algebra can then deadlock on jaxlib 0.10. Import expfit (or gqcar) "
            f"before running JAX computations, or set {THREADS_ENV}=1 in the environment.",
            RuntimeWarning,
            stacklevel=3,
        )


def cache_directory() -> Path | None:
    """The persistent compilation cache directory expfit would use, or None when disabled."""
    value = os.environ.get(CACHE_ENV, "").strip()
    if value.lower() in _CACHE_OFF:
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
    # one subdirectory per jaxlib: entries of another version never hit, and a
    # directory is only ever written with one locking convention (see module doc)
    import jaxlib

    return root / "gqcar-jax" / f"jaxlib-{jaxlib.__version__}"


def _configure_compile_cache() -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_directory` (see module doc)."""
    cfg = jax.config
    if cfg.jax_compilation_cache_dir:  # the user's own choice wins
        return None
    path = cache_directory()
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not os.access(path, os.W_OK | os.X_OK):
            return None
    except OSError:
        return None
    cfg.update("jax_compilation_cache_dir", str(path))
    # Our kernels compile in 0.05-0.5 s: JAX's default 1 s threshold would cache none.
    cfg.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    if cfg.jax_persistent_cache_min_entry_size_bytes == 0:
        cfg.update("jax_persistent_cache_min_entry_size_bytes", -1)
    if cfg.jax_compilation_cache_max_size == -1:
        try:
            import filelock  # noqa: F401  (JAX locks the directory with it when capped)
        except ImportError:
            pass
        else:
            cfg.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
    return path


_warn_if_backend_started()
COMPILE_CACHE_DIR: Path | None = _configure_compile_cache()
"""Where this process caches compiled XLA programs (None: not configured by expfit)."""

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
