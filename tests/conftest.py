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

These are environment variables only; conftest imports no project code, so
a broken import surfaces in the test that needs it.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]


def _shared_cache_dir() -> str:
    key = hashlib.sha256(str(_ROOT).encode()).hexdigest()[:12]
    return str(Path(tempfile.gettempdir()) / f"gqcar-tests-jax-cache-{key}")


os.environ.setdefault("EXPFIT_COMPILE_CACHE", _shared_cache_dir())
if not os.environ.get("EXPFIT_KEEP_XLA_FLAGS"):
    os.environ.setdefault("PJRT_NPROC", "1")
