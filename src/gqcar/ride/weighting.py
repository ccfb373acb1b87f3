"""ISO 2631-1 frequency weighting W_k (vertical whole-body vibration, seated/standing).

ISO 2631-1:1997, Annex A: with ``p = j 2 pi f`` and ``w_i = 2 pi f_i``::

    band limiting   H_h(p) = 1 / (1 + sqrt(2) w1 / p + (w1 / p)^2)          (high pass, f1)
                    H_l(p) = 1 / (1 + sqrt(2) p / w2 + (p / w2)^2)          (low pass, f2)
    a-v transition  H_t(p) = (1 + p / w3) / (1 + p / (Q4 w4) + (p / w4)^2)
    upward step     H_s(p) = (1 + p / (Q5 w5) + (p / w5)^2) / (1 + p / (Q6 w6) + (p / w6)^2)
                             * (w5 / w6)^2
    W_k(p) = H_h H_l H_t H_s

W_k: f1 = 0.4 Hz, f2 = 100 Hz, f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz,
Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.  ``|W_k|`` is about 0.5 below 2 Hz, about 1
from 4 to 10 Hz and falls as 1/f above 12.5 Hz.  The weighted RMS is
``a_w = sqrt(int |W_k(f)|^2 S_a(f) df)`` for a one-sided acceleration PSD ``S_a``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["WK", "WeightingParameters", "weighting", "wk"]


class WeightingParameters(NamedTuple):
    """Corner frequencies (Hz) and quality factors of an ISO 2631-1 weighting."""

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float


WK = WeightingParameters(
    f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91
)
"""W_k of ISO 2631-1 (Table A.1)."""


def weighting(f_hz: np.ndarray, w: WeightingParameters) -> np.ndarray:
    """Complex ``W(j 2 pi f)`` of the ISO 2631-1 weighting ``w`` (module docstring)."""
    p = 2j * math.pi * np.asarray(f_hz, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * x for x in (w.f1, w.f2, w.f3, w.f4, w.f5, w.f6))
    with np.errstate(divide="ignore", invalid="ignore"):
        hh = np.where(p == 0, 0.0, 1.0 / (1.0 + math.sqrt(2.0) * w1 / p + (w1 / p) ** 2))
    hl = 1.0 / (1.0 + math.sqrt(2.0) * p / w2 + (p / w2) ** 2)
    ht = (1.0 + p / w3) / (1.0 + p / (w.q4 * w4) + (p / w4) ** 2)
    hs = (1.0 + p / (w.q5 * w5) + (p / w5) ** 2) / (1.0 + p / (w.q6 * w6) + (p / w6) ** 2)
    return hh * hl * ht * hs * (w5 / w6) ** 2


def wk(f_hz: np.ndarray) -> np.ndarray:
    """Complex W_k at ``f_hz`` (ISO 2631-1, vertical)."""
    return weighting(f_hz, WK)
