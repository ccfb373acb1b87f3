"""Modes of the reference vehicle: complex eigenpairs, their names, and the wheel hop.

A :class:`VehicleMode` is a pole pair of the damped structure (a
:class:`gqcar.lti.modes.Mode`, ``Im lambda > 0`` kept) with its shape at B1..B4
and over every DOF and its name (:func:`classify_modes`, from
:func:`gqcar.reference.secondorder.modal_realisation`).

Names (:attr:`VehicleMode.kind`):

* a **body mode** has most (> 1/2) of its strain energy outside the frame, in
  the suspension springs; it is named after the pattern of B1..B4
  (:data:`PATTERNS`: heave, pitch, roll, warp) its shape projects onto most;
* a **frame mode** is symmetric (``"frame bending"``) or antisymmetric
  (``"frame torsion"``) about the centre line, by the norm of the vertical
  motion plus / minus its mirror image;
* in the full car, a **wheel hop** mode has more than half of its kinetic
  energy in the unsprung masses (:func:`label_wheel_hop`); the wheel hop of one
  corner is the mode with the largest share of its kinetic energy in that
  corner's unsprung mass (:func:`wheel_hop_mode_of`).  In a laterally
  symmetric car the left and right hop modes of an axle come in pairs (in phase
  and in antiphase) of nearly equal frequency; the member with less body
  participation wins.  The identified-model form of this definition is
  :mod:`gqcar.hop`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from gqcar.lti.modes import Mode
from gqcar.reference.assembly import DOF_PER_NODE, mirror_index
from gqcar.reference.secondorder import modal_realisation

__all__ = [
    "PATTERNS",
    "VehicleMode",
    "classify_modes",
    "format_modes",
    "kinetic_energy_fractions",
    "label_wheel_hop",
    "wheel_hop_frequencies_hz",
    "wheel_hop_mode_of",
]

# Patterns of B1..B4 (FL, FR, RL, RR) used to name body modes.
PATTERNS: dict[str, np.ndarray] = {
    "heave": np.array([1.0, 1.0, 1.0, 1.0]) / 2.0,
    "pitch": np.array([1.0, 1.0, -1.0, -1.0]) / 2.0,
    "roll": np.array([1.0, -1.0, 1.0, -1.0]) / 2.0,
    "warp": np.array([1.0, -1.0, -1.0, 1.0]) / 2.0,
}
"""Patterns of B1..B4 (FL, FR, RL, RR) that name the body modes."""


@dataclass(frozen=True, eq=False)
class VehicleMode:
    """One vibration mode of the reference vehicle: a pole pair with its shape and name.

    Attributes:
        pair: the pole pair (:class:`gqcar.lti.modes.Mode`: natural frequency,
            damping ratio, pole ``lambda`` with ``Im lambda > 0``).
        shape: (4,) complex displacement at B1..B4; the largest entry is 1.
        kind: ``"heave"``, ``"pitch"``, ``"roll"``, ``"warp"`` for body modes
            (most of the strain energy in the suspension springs), ``"frame torsion"``
            / ``"frame bending"`` for frame modes (antisymmetric / symmetric about
            the centre line), ``"wheel hop"`` for modes dominated by an unsprung mass.
        frame_energy_fraction: frame strain energy / total strain energy.
        dof_shape: the full complex mode shape over the model DOFs (same scaling).
    """

    pair: Mode
    shape: np.ndarray
    kind: str
    frame_energy_fraction: float
    dof_shape: np.ndarray = field(repr=False)

    @property
    def frequency_hz(self) -> float:
        """Undamped natural frequency ``|lambda| / 2 pi``."""
        return self.pair.frequency_hz

    @property
    def damping_ratio(self) -> float:
        """``-Re lambda / |lambda|``."""
        return self.pair.damping_ratio

    @property
    def sigma_per_s(self) -> float:
        """Decay rate ``-Re lambda`` (the paper's sigma)."""
        return self.pair.sigma_per_s

    @property
    def omega_rad_s(self) -> float:
        """Damped angular frequency ``Im lambda``."""
        return self.pair.omega_rad_s

    @property
    def eigenvalue(self) -> complex:
        """``lambda`` (rad/s), ``Im lambda > 0``."""
        return self.pair.pole


def format_modes(modes: Sequence[VehicleMode], max_frequency_hz: float | None = None) -> str:
    """A fixed-width table of modes (for reports and test output)."""
    lines = [
        f"{'kind':<14} {'f_n Hz':>8} {'zeta':>7} {'sigma 1/s':>10} {'omega rad/s':>12} "
        f"{'frame E':>8}   shape |.|*sign(Re) at FL FR RL RR"
    ]
    for m in modes:
        if max_frequency_hz is not None and m.frequency_hz > max_frequency_hz:
            continue
        sh = np.abs(m.shape) * np.sign(np.real(m.shape))
        lines.append(
            f"{m.kind:<14} {m.frequency_hz:8.3f} {m.damping_ratio:7.4f} {m.sigma_per_s:10.4f} "
            f"{m.omega_rad_s:12.4f} {m.frame_energy_fraction:8.3f}   "
            + " ".join(f"{v:+6.3f}" for v in sh)
        )
    return "\n".join(lines)


def _oscillatory_modes(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, max_frequency_hz: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """``(lam, V)``: the poles with ``Im lambda > 0`` sorted by ``|lambda|`` (at most
    ``max_frequency_hz``) and their (n, m) displacement shapes over the DOFs (unscaled)."""
    n = M.shape[0]
    A, Phi, Om = modal_realisation(M, C, K)
    lam, V = np.linalg.eig(A)
    keep = lam.imag > 1e-9 * np.maximum(np.abs(lam), 1.0)
    lam, V = lam[keep], V[:n, keep] / Om[:, None]
    order = np.argsort(np.abs(lam), kind="stable")
    if max_frequency_hz is not None:
        order = order[np.abs(lam[order]) / (2 * np.pi) <= max_frequency_hz]
    return lam[order], Phi @ V[:, order]


def _energies(S: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``Re(phi^H S phi)`` for every column ``phi`` of ``V`` (real ``S``).

    ``Re((a - ib)^T S (a + ib)) = a^T S a + b^T S b``: two real products instead of
    casting ``S`` to complex once per mode.
    """
    Vr, Vi = np.real(V), np.imag(V)
    return np.sum(Vr * (S @ Vr), axis=0) + np.sum(Vi * (S @ Vi), axis=0)


def _peak_entries(V: np.ndarray) -> np.ndarray:
    """The entry of largest modulus of each column of ``V``."""
    return V[np.argmax(np.abs(V), axis=0), np.arange(V.shape[1])]


def classify_modes(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    K_frame: np.ndarray,
    b_dofs: Sequence[int],
    node_xy_m: np.ndarray,
    max_frequency_hz: float | None = None,
) -> list[VehicleMode]:
    """The oscillatory modes of ``M q'' + C q' + K q = 0``, named, sorted by frequency.

    ``K_frame`` is the frame's share of ``K`` (its leading block; the rest, e.g. the
    suspension and tyres, is not frame); ``b_dofs`` the DOFs of B1..B4 (list);
    ``node_xy_m`` the frame nodes (the first ``3 * n_nodes`` DOFs).  Each shape is
    scaled so that its largest entry at B1..B4 is 1 (its largest vertical frame
    motion where the B points stand still).  All modes are scaled, measured and
    named together (array operations over the modes).
    """
    b_dofs = list(b_dofs)
    lam, V = _oscillatory_modes(M, C, K, max_frequency_hz)
    if lam.size == 0:
        return []
    n_frame = DOF_PER_NODE * node_xy_m.shape[0]
    w_idx = np.arange(0, n_frame, DOF_PER_NODE)
    Vb, Vw = V[b_dofs], V[w_idx]
    # scale by B1..B4 unless they stand still (a frame mode with nodes at the B points)
    use_b = np.max(np.abs(Vb), axis=0) > 1e-8 * np.max(np.abs(Vw), axis=0)
    V = V / np.where(use_b, _peak_entries(Vb), _peak_entries(Vw))
    Vb, Vw = V[b_dofs], V[w_idx]
    nf = K_frame.shape[0]
    e_total = _energies(K, V)
    e_frame = _energies(K_frame, V[:nf])
    frac = np.where(e_total > 0, e_frame / np.where(e_total > 0, e_total, 1.0), 0.0)
    names = list(PATTERNS)
    body_kind = np.argmax(np.abs(np.stack([PATTERNS[k] for k in names]) @ Vb), axis=0)
    mirror = mirror_index(node_xy_m)
    sym = np.linalg.norm(Vw + Vw[mirror], axis=0)
    anti = np.linalg.norm(Vw - Vw[mirror], axis=0)
    shapes = np.ascontiguousarray(V.T)  # one row per mode
    return [
        VehicleMode(
            pair=Mode.from_pole(complex(lam[j])),
            shape=Vb[:, j].copy(),
            kind=(
                names[body_kind[j]]
                if frac[j] < 0.5
                else ("frame bending" if sym[j] >= anti[j] else "frame torsion")
            ),
            frame_energy_fraction=float(frac[j]),
            dof_shape=shapes[j],
        )
        for j in range(lam.size)
    ]


def wheel_hop_frequencies_hz(M: np.ndarray, C: np.ndarray, K: np.ndarray, unsprung_mass_kg):
    """(k,) wheel-hop frequency (Hz) of each of the last ``k`` DOFs (point masses).

    The same definition as :func:`wheel_hop_mode_of` over :func:`classify_modes`'
    modes (the mode with the largest share of its kinetic energy in that mass), without
    naming every mode: the shares do not depend on the shapes' scaling.
    """
    mu = np.asarray(unsprung_mass_kg, dtype=float)
    lam, V = _oscillatory_modes(M, C, K, None)
    share = _kinetic_energy_shares(V, M, mu)  # (m, k)
    return np.abs(lam[np.argmax(share, axis=0)]) / (2 * np.pi)


def _kinetic_energy_shares(V: np.ndarray, M: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """(m, k): share of each column's kinetic energy in each of the last ``k`` DOFs."""
    k = len(masses)
    return (masses[:, None] * np.abs(V[-k:]) ** 2 / _energies(M, V)).T


def kinetic_energy_fractions(mode: VehicleMode, M: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Share of the mode's kinetic energy in each of the last ``len(masses)`` DOFs.

    Those DOFs are point masses ``masses`` (the full car's unsprung masses).
    """
    masses = np.asarray(masses, dtype=float)
    return _kinetic_energy_shares(mode.dof_shape[:, None], M, masses)[0]


def _shares_of(modes: Sequence[VehicleMode], M: np.ndarray, unsprung_mass_kg) -> np.ndarray:
    mu = np.asarray(unsprung_mass_kg, dtype=float)
    return _kinetic_energy_shares(np.stack([md.dof_shape for md in modes], axis=1), M, mu)


def label_wheel_hop(
    modes: Sequence[VehicleMode], M: np.ndarray, unsprung_mass_kg
) -> list[VehicleMode]:
    """``kind = "wheel hop"`` where more than half the kinetic energy is in the unsprung masses.

    ``M`` the full car's mass matrix with the four unsprung masses as its last DOFs.
    """
    if not modes:
        return []
    total = np.sum(_shares_of(modes, M, unsprung_mass_kg), axis=1)
    return [
        replace(md, kind="wheel hop") if t > 0.5 else md for md, t in zip(modes, total, strict=True)
    ]


def wheel_hop_mode_of(
    modes: Sequence[VehicleMode], M: np.ndarray, unsprung_mass_kg, corner_index: int
) -> VehicleMode:
    """The mode with the largest share of its kinetic energy in unsprung mass ``corner_index``."""
    if not modes:
        raise ValueError("no modes to pick the wheel hop from")
    return modes[int(np.argmax(_shares_of(modes, M, unsprung_mass_kg)[:, corner_index]))]
