"""Aliased pairs: poles at the Nyquist bound enter the chain H -> G as their static share.

A residual pair at ``omega ~ pi/T`` (:func:`expfit.aliased_pairs`) is a negative real
z-plane pole ``z = e^{pT}``: the sampled trace of modes above the band whose decay
outlasts a sample.  Its ``sigma = -ln|z| / T`` is what the samples fix; its ``omega``
is not a frequency (``pi/T + 2 pi k/T`` give the same samples), so its continuous-time
receptance ``R/(s - p) + conj`` between the samples is an artefact: on an ideal-step
record of the reference vehicle at 200 Hz such a pair had residues a thousand times
those of the body modes and took G_11 137 % off, while the samples were fitted to
1e-6.  What the samples do fix is its share of the settled response, ``H(0)``.  So
for the chain (eq. 6-25) the pair is folded into the static compliance (the residual
compliance of the paper's upper modes), keeping ``H(0)`` exact::

    D' = D + sum_k -2 Re(R_k / p_k) = D + sum_k 2 (a_k sigma_k - b_k omega_k) / |p_k|^2,

with ``R_k = a_k + i b_k``, ``p_k = -sigma_k + i omega_k``; symmetric when the
``R_k`` are.  The fit and MODEL.json keep every pair as fitted; only the H handed to
the chain (:func:`gqcar.receptance.receptance_frequency_response`,
:func:`gqcar.receptance.receptance_state_space`) and the uncertainty propagation
(:func:`fold_theta`, the covariance mapped by the fold's Jacobian) see the fold.
Residual pairs at ``omega ~ 0`` (a positive real z-plane pole, a real continuous-time
pole) keep their dynamics.
"""

from __future__ import annotations

import numpy as np

from gqcar.modal import ModalModel

INFO_KEY = "aliased_pairs"
"""``ModalModel.info`` key: indices (pairs ordered by omega) of the aliased pairs."""


def aliased_pair_indices(model) -> np.ndarray:
    """Indices of ``model.info["aliased_pairs"]`` that exist (empty when not recorded)."""
    info = getattr(model, "info", None) or {}
    idx = np.unique(np.asarray(info.get(INFO_KEY, ()), int).ravel())
    n = int(np.asarray(model.sigma).size)
    return idx[(idx >= 0) & (idx < n)]


def static_share(sigma, omega, residues) -> np.ndarray:
    """``-2 Re(R_k / p_k)`` summed over the given pairs: (4, 4) m/N (their ``H(0)``)."""
    s = np.asarray(sigma, float)
    w = np.asarray(omega, float)
    r = np.asarray(residues, complex)
    m2 = s**2 + w**2
    return np.sum(2.0 * (r.real * s - r.imag * w) / m2, axis=-1)


def fold_aliased_pairs(model: ModalModel) -> ModalModel:
    """The model the chain sees: aliased pairs folded into the static compliance.

    Returns ``model`` itself when it has none.  The new model's ``info`` lists the
    folded poles under ``"folded_pairs"`` and re-indexes ``"residual_pairs"``.
    """
    idx = aliased_pair_indices(model)
    if idx.size == 0:
        return model
    keep = np.setdiff1d(np.arange(model.n_pairs), idx)
    r = np.asarray(model.residues_m_per_N, complex)
    D = np.asarray(model.static_compliance_m_per_N, float) + static_share(
        model.sigma[idx], model.omega[idx], r[:, :, idx]
    )
    info = dict(model.info)
    info[INFO_KEY] = []
    info["folded_pairs"] = [
        {"sigma": float(model.sigma[k]), "omega": float(model.omega[k])} for k in idx
    ]
    old = np.asarray(info.get("residual_pairs", ()), int).ravel()
    new_index = {int(k): i for i, k in enumerate(keep)}
    info["residual_pairs"] = [new_index[int(k)] for k in old if int(k) in new_index]
    return ModalModel(model.sigma[keep], model.omega[keep], r[:, :, keep], D, info)


def fold_theta(theta: np.ndarray, n_pairs: int, aliased) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fold_aliased_pairs` on the parameter vector of
    :class:`gqcar.uncertainty.ModelLayout`, with its Jacobian.

    Returns ``(theta', J)``: ``theta'`` in the layout of the ``j - len(aliased)`` kept
    pairs, ``J = d theta' / d theta`` (so a covariance maps as ``J C J^T``).
    """
    theta = np.asarray(theta, float)
    j = int(n_pairs)
    idx = np.unique(np.asarray(aliased, int).ravel())
    keep = np.setdiff1d(np.arange(j), idx)
    jk = keep.size
    size, size_k = 34 * j + 16, 34 * jk + 16
    sig, om = theta[:j], theta[j : 2 * j]
    re = theta[2 * j : 18 * j].reshape(16, j)
    im = theta[18 * j : 34 * j].reshape(16, j)
    J = np.zeros((size_k, size))
    rows = np.arange(size_k)
    # sigma, omega, Re r, Im r of the kept pairs: selections
    cols = np.concatenate(
        [
            keep,
            j + keep,
            (2 * j + np.arange(16)[:, None] * j + keep[None, :]).ravel(),
            (18 * j + np.arange(16)[:, None] * j + keep[None, :]).ravel(),
            34 * j + np.arange(16),
        ]
    )
    J[rows, cols] = 1.0
    s, w = sig[idx], om[idx]
    a, b = re[:, idx], im[:, idx]  # (16, n_aliased)
    m2 = s**2 + w**2
    share = 2.0 * (a * s - b * w) / m2  # (16, n_aliased)
    d0 = 34 * jk  # the static entries of theta'
    entry = np.arange(16)  # D'[e, p] depends on r[e, p, k] of the same entry only
    for c, k in enumerate(idx):
        J[d0 + entry, 2 * j + entry * j + k] = 2.0 * s[c] / m2[c]
        J[d0 + entry, 18 * j + entry * j + k] = -2.0 * w[c] / m2[c]
        J[d0 + entry, k] = 2.0 * a[:, c] / m2[c] - share[:, c] * 2.0 * s[c] / m2[c]
        J[d0 + entry, j + k] = -2.0 * b[:, c] / m2[c] - share[:, c] * 2.0 * w[c] / m2[c]
    out = J @ theta
    out[d0:] = theta[34 * j :] + share.sum(axis=1)  # exact, not the linearisation
    return out, J
