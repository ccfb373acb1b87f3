"""Synthetic shared-pole step responses for the expfit tests (helpers + a self-check).

The paper's Table 1 (j = 3) poles, 16 channels, T = 0.02 s, N + 1 = 76 samples.
"""

from __future__ import annotations

import numpy as np

SIGMA = np.array([1.559, 5.909, 3.079])  # ordered by omega
OMEGA = np.array([12.365, 16.659, 17.257])
T = 0.02
N_SAMPLES = 76
N_CHANNELS = 16


def grid(n: int = N_SAMPLES, step: float = T) -> np.ndarray:
    return np.arange(n) * step


def coefficients(m: int, n_pairs: int, seed: int) -> np.ndarray:
    """(m, 2j+1) random coefficient rows [R0, sin_1, cos_1, ...]."""
    return np.random.default_rng(seed).normal(size=(m, 2 * n_pairs + 1))


def model(t: np.ndarray, R: np.ndarray, sigma: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Eq. (1) written out term by term (independent of expfit.basis)."""
    y = R[:, :1] * np.ones_like(t)
    for k, (s, w) in enumerate(zip(sigma, omega, strict=True)):
        e = np.exp(-s * t)
        sin_part = R[:, 1 + 2 * k, None] * e * np.sin(w * t)
        y = y + sin_part + R[:, 2 + 2 * k, None] * e * np.cos(w * t)
    return y


def synth(scale: float = 1.0, seed: int = 0, m: int = N_CHANNELS, n: int = N_SAMPLES):
    """(t, Y) noise-free with the Table 1 poles, Y scaled by ``scale``."""
    t = grid(n)
    return t, scale * model(t, coefficients(m, SIGMA.size, seed), SIGMA, OMEGA)


def test_model_matches_complex_form():
    # x = R0 + sum Im/Re of exp(p t) with p = -s + i w: the same curve by another route.
    t = grid()
    R = coefficients(2, 3, 1)
    p = -SIGMA + 1j * OMEGA
    z = np.exp(np.outer(t, p))  # (n, j)
    expected = R[:, :1] + R[:, 1::2] @ z.imag.T + R[:, 2::2] @ z.real.T
    np.testing.assert_allclose(model(t, R, SIGMA, OMEGA), expected, rtol=1e-13, atol=1e-13)
