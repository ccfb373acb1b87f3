"""Evaluation of a fitted model's response to an input (first-order hold), in JAX.

Used by :meth:`expfit.FitResult.evaluate` and ``FitResult.fitted`` for fits to
measured inputs; the ideal-step response is numpy (:mod:`expfit.stepbasis`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from expfit._numerics import numerics
from expfit.basis import foh_response


@jax.jit
def _response(t, u, poles, residues, static):
    g = foh_response(t - t[0], u, poles)  # (n, j)
    return jnp.real(2.0 * residues @ g.T) + static[:, None] * u[None, :]


def input_response(result, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(m, n) response of every channel of ``result`` to the input ``u`` sampled on ``t``."""
    if t.ndim != 1 or u.shape != t.shape:
        raise ValueError(f"inputs must have the shape of t {t.shape}, got {u.shape}")
    with numerics():
        y = _response(
            jnp.asarray(t),
            jnp.asarray(u),
            jnp.asarray(result.poles),
            jnp.asarray(result.residues),
            jnp.asarray(result.static),
        )
        return np.asarray(y)
