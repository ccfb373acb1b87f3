"""A linear flexible-frame full-car reference model (the stand-in for the paper's Adams model).

The paper (sections 3-8) identifies H(s) from step-force tests on an Adams model
of the FOX S2 racing car: a flexible chassis with rigid bodies for the
passengers, payload and battery, on four vertical spring-dashpots. This module
builds a small linear model of the same kind. It produces the step tests
(noise free, sampled exactly) and the exact answers H(s), H_n(s) and G(s) that
the identified models are checked against.

Model
-----
Axes are ISO: x forward, y to the left, z up. The origin is at the middle of
the wheelbase on the centre line. Body points B1..B4 (FL, FR, RL, RR) are at
``(+L/2, +b)``, ``(+L/2, -b)``, ``(-L/2, +b)``, ``(-L/2, -b)``.

*Frame.* A beam grillage (an "equivalent frame" standing in for the roll-cage
space frame): two longitudinal rails at ``y = +-b`` and a cross member at every
rail station. Each cross member has a node on the centre line, so the nodes are
(left rail, centre, right rail) at each station. Every node has three DOFs,
``(w, theta_x, theta_y)``: vertical displacement (m), rotation about x and
rotation about y (rad). DOF ``3*node + 0`` is ``w``. Each grillage element
combines Euler-Bernoulli bending (EI, cubic Hermite shape functions) with
St-Venant torsion (GJ, linear). The masses are consistent: translational
``mu*L/420 [...]``, and torsional ``mu*r_s**2*L/6 [[2,1],[1,2]]``, where ``r_s``
is a nominal section radius of gyration. Section stiffnesses are *equivalent*
values, chosen for the frame modes below. The frame's mass (48 kg) is set
directly and is not taken from a tube area.

Rigid motion is ``w = h + phi*y - theta*x`` with ``theta_x = phi`` and
``theta_y = theta``; the free grillage has exactly these three zero-energy
modes. Pitch ``theta`` is positive nose down.

*Rigid bodies.* Each body is lumped at one node (an RBE2 to a single node, with
no offset): its mass goes on ``w`` and ``m*r_g**2`` on both rotations. The
paper's three bodies are used: 300, 100 and 100 kg, with r_g 210, 150 and
125 mm. Each one is split into a left and a right half on the two rails, with
the same r_g: two seats, and battery and payload in side pods. With the bodies
on the centre line, the roll inertia (about 25 kg m^2) would put the body roll
mode near 5 Hz, far above the paper's 2-3 Hz band. It would also leave the
frame's twist mode with almost no inertia, over-damped by the suspension
dashpots.

*Frame damping.* Modal: every flexible free-free mode of the frame (with its
bodies) gets the damping ratio ``frame_damping_ratio``. The formula is
``C = M Phi diag(2 zeta omega) Phi^T M``, with mass-normalised flexible modes
``Phi``. The rigid-body modes are undamped (``C r = 0``). This is Adams/Flex's
kind of damping.

*Suspension.* Four vertical spring-dashpots, from ``B_i`` to the ground (or,
in the full car, to the unsprung mass). The suspension is not part of ``M``,
``C`` or ``K``; every method takes a :class:`~gqcar.params.Suspension`. The
default is the paper's Table 2 baseline ``paper_baseline().test``: K_f 25 and
K_r 30 N/mm, C_f 0.50 and C_r 0.75 N s/mm.

*Unsprung masses and tyres* (``ground_to_body``): ``m_u`` per corner, joined to
``B_i`` by the (new) suspension and to the ground by the tyre ``k_t + c_t s``
(Table 3).

Default vehicle :func:`fox_like`
--------------------------------
Geometry: wheelbase L = 2.2 m; half track of the rails and body points b = 0.45 m.
Rail stations at x = +-1.4 (overhang ends), +-1.1 (axles, the B points), +-0.55
and 0 m. That makes 7 stations, 21 nodes and 63 DOFs.

Frame: 48 kg in all. 60 % is in the rails (5.14 kg/m each, 2.8 m long) and 40 %
in the seven 0.9 m cross members (3.05 kg/m); nominal section r_s = 0.05 m.
Rails: EI = 3.0e6 N m^2 and GJ = 6.0e4 N m^2. Cross members: EI = 1.2e6 N m^2
and GJ = 1.5e5 N m^2. Modal damping ratio 0.03 on every flexible free-free mode.

Bodies (mass, r_g, node):

===============  =====  ======  ===================
body             kg     r_g m   node (x, y) m
===============  =====  ======  ===================
seat L / R       150    0.210   (0, +-0.45)
battery L / R    50     0.125   (+1.4, +-0.45)
payload L / R    50     0.150   (-1.4, +-0.45)
===============  =====  ======  ===================

Total mass 548 kg, with the centre of mass at x = y = 0. The front and rear body
points carry equal static loads (m g / 4 each). About the centre of mass,
I_xx = 125.5 and I_yy = 447.0 kg m^2 (these include the rotary inertias and the
frame).

Modes on the baseline suspension (:meth:`ReferenceVehicle.modes`; the shape
is at FL FR RL RR, |.| times sign(Re))::

    kind           f_n Hz  zeta    sigma 1/s  omega_d rad/s  shape
    roll            2.120  0.1511     2.013      13.165    +1.00 -1.00 +1.00 -1.00
    heave           2.230  0.1495     2.095      13.853    +1.00 +1.00 +0.56 +0.56
    pitch           2.765  0.2052     3.565      17.001    -0.67 -0.67 +1.00 +1.00
    frame torsion  18.516  0.0577     6.713     116.143    -1.00 +1.00 +0.99 -0.99
    frame bending  50.520  0.0323    10.261     317.260    +1.00 +1.00 +0.98 +0.98
    frame torsion  55.287  0.0324    11.272     347.197    -1.00 +1.00 -0.94 +0.94
    ... 57 more frame modes, up to 18 kHz

The frame's torsion (warp) mode lies below the 25 Hz Nyquist frequency of
T = 0.02 s. It is damped by the frame (0.03) and by the suspension dashpots,
which the warp moves. For comparison, the paper's Table 1 gives sigma 1.56,
3.08 and 5.91 1/s; omega 12.4, 17.3 and 16.7 rad/s.

Full car with the new suspension and Table 3 wheels (:meth:`full_car_modes`):
body modes at 2.08, 2.12 and 2.77 Hz; four wheel-hop modes at 12.36 and
12.47 Hz (front in/anti-phase) and 12.47 and 12.50 Hz (rear); torsion at
18.41 Hz. :meth:`wheel_hop_hz` gives FL/FR 12.361 Hz and RL/RR 12.472 Hz.
Eq. (27) gives 12.41 Hz front and 12.48 Hz rear.

Exactness
---------
* :meth:`ReferenceVehicle.receptance` and :meth:`ReferenceVehicle.ground_to_body`
  solve ``(K + s C + s^2 M) X = RHS`` directly at each complex ``s`` (batched
  LAPACK solves, no inverse).
* :meth:`ReferenceVehicle.step_tests` is the exact zero-order-hold discretisation
  of a step (which is exactly constant). ``[[Phi, Gamma], [0, I]]`` is the
  ``expm`` of ``[[A, B], [0, 0]] dt``. The samples follow the recursion
  ``x_{k+1} = Phi x_k + Gamma f``, done for all excited corners at once. This
  is no ODE integrator: the samples are exact to rounding.
* The state-space forms turn ``M q'' + C q' + K q = E0 u + E1 u'`` into a
  strictly proper realisation. They work in the undamped modal coordinates
  ``q = Phi eta`` of the *supported* structure, with states
  ``(Omega eta, eta' - Phi^T E1 u)``. This absorbs the tyre-dashpot (or
  suspension-dashpot) term in the ground velocity, so that
  ``C (sI - A)^-1 B`` is the exact ``G(s)`` and ``D = 0``. The states are
  *modal*, not physical DOFs. ``||A|| ~ omega_max`` (about 1.1e5 rad/s) and the
  eigenvectors of ``A`` are well conditioned (cond ~ 1.6). The modes come from
  the inverse problem ``eigh(M, K)``, which keeps the slow modes accurate to full
  relative precision.
* The accuracy floor is about 2e-11 relative, from cond(K + K_s) ~ 3e6 (soft
  suspension, stiff frame). Direct solves and the state space agree to ~1e-10;
  both match a 35-digit mpmath solve to ~2e-11.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla

from gqcar.corners import CORNERS, corner_index
from gqcar.lti.statespace import StateSpace
from gqcar.params import CarParameters, Suspension, paper_baseline
from gqcar.reference.force import ActuatorForce
from gqcar.steptests import StepTest, StepTests

__all__ = [
    "RigidBody",
    "FrameDesign",
    "Mode",
    "ReferenceVehicle",
    "FOX_DESIGN",
    "build_reference",
    "fox_like",
    "format_modes",
]

_DOF_PER_NODE = 3  # (w, theta_x, theta_y)

# Patterns of B1..B4 (FL, FR, RL, RR) used to name body modes.
_PATTERNS: dict[str, np.ndarray] = {
    "heave": np.array([1.0, 1.0, 1.0, 1.0]) / 2.0,
    "pitch": np.array([1.0, 1.0, -1.0, -1.0]) / 2.0,
    "roll": np.array([1.0, -1.0, 1.0, -1.0]) / 2.0,
    "warp": np.array([1.0, -1.0, -1.0, 1.0]) / 2.0,
}


# --------------------------------------------------------------------------- design


@dataclass(frozen=True)
class RigidBody:
    """A rigid body lumped at the frame node nearest to ``(x_m, y_m)``.

    Its mass goes on the node's ``w``; ``mass_kg * radius_of_gyration_m**2`` goes on
    both nodal rotations (a sphere-like body, as in the paper's Adams model).
    """

    name: str
    mass_kg: float
    radius_of_gyration_m: float
    x_m: float
    y_m: float

    @property
    def rotary_inertia_kgm2(self) -> float:
        return self.mass_kg * self.radius_of_gyration_m**2


@dataclass(frozen=True)
class FrameDesign:
    """Geometry, section properties, masses and damping of the grillage frame.

    Attributes:
        wheelbase_m: distance between the front and rear body points (B at x = +-L/2).
        half_track_m: |y| of the rails and of the body points.
        stations_x_m: x of the rail stations (front to rear), must contain +-L/2.
            A cross member with a centre node sits at every station.
        rail_EI_Nm2, rail_GJ_Nm2: bending / torsional stiffness of each rail.
        cross_EI_Nm2, cross_GJ_Nm2: same for each cross member.
        frame_mass_kg: total mass of the bare frame.
        rail_mass_fraction: share of ``frame_mass_kg`` in the two rails.
        section_radius_of_gyration_m: nominal r_s of the sections for their
            torsional (polar) mass ``mu * r_s**2`` per length.
        frame_damping_ratio: modal damping ratio of every flexible frame mode.
        bodies: rigid bodies attached at nodes.
    """

    wheelbase_m: float = 2.2
    half_track_m: float = 0.45
    stations_x_m: tuple[float, ...] = (1.4, 1.1, 0.55, 0.0, -0.55, -1.1, -1.4)
    rail_EI_Nm2: float = 3.0e6
    rail_GJ_Nm2: float = 6.0e4
    cross_EI_Nm2: float = 1.2e6
    cross_GJ_Nm2: float = 1.5e5
    frame_mass_kg: float = 48.0
    rail_mass_fraction: float = 0.6
    section_radius_of_gyration_m: float = 0.05
    frame_damping_ratio: float = 0.03
    bodies: tuple[RigidBody, ...] = (
        RigidBody("seat left", 150.0, 0.210, 0.0, 0.45),
        RigidBody("seat right", 150.0, 0.210, 0.0, -0.45),
        RigidBody("battery left", 50.0, 0.125, 1.4, 0.45),
        RigidBody("battery right", 50.0, 0.125, 1.4, -0.45),
        RigidBody("payload left", 50.0, 0.150, -1.4, 0.45),
        RigidBody("payload right", 50.0, 0.150, -1.4, -0.45),
    )

    @property
    def rail_length_m(self) -> float:
        return float(max(self.stations_x_m) - min(self.stations_x_m))

    @property
    def rail_mass_per_m(self) -> float:
        """Mass per length of one rail (kg/m)."""
        return self.frame_mass_kg * self.rail_mass_fraction / (2.0 * self.rail_length_m)

    @property
    def cross_mass_per_m(self) -> float:
        """Mass per length of a cross member (kg/m)."""
        total = len(self.stations_x_m) * 2.0 * self.half_track_m
        return self.frame_mass_kg * (1.0 - self.rail_mass_fraction) / total


FOX_DESIGN = FrameDesign()
"""The design of :func:`fox_like` (see the module docstring)."""


# --------------------------------------------------------------------------- modes


@dataclass(frozen=True, eq=False)
class Mode:
    """One vibration mode (a complex-conjugate eigenvalue pair, Im > 0 kept).

    Attributes:
        frequency_hz: undamped natural frequency ``|lambda| / 2 pi``.
        omega_rad_s: damped angular frequency ``Im lambda``.
        sigma_per_s: decay rate ``-Re lambda`` (the paper's sigma).
        damping_ratio: ``-Re lambda / |lambda|``.
        shape: (4,) complex displacement at B1..B4; the largest entry is 1.
        kind: ``"heave"``, ``"pitch"``, ``"roll"``, ``"warp"`` for body modes
            (most of the strain energy in the suspension springs), ``"frame torsion"``
            / ``"frame bending"`` for frame modes (antisymmetric / symmetric about
            the centre line), ``"wheel hop"`` for modes dominated by an unsprung mass.
        frame_energy_fraction: frame strain energy / total strain energy.
        eigenvalue: ``lambda`` (rad/s).
        dof_shape: the full complex mode shape over the model DOFs (same scaling).
    """

    frequency_hz: float
    omega_rad_s: float
    sigma_per_s: float
    damping_ratio: float
    shape: np.ndarray
    kind: str
    frame_energy_fraction: float
    eigenvalue: complex
    dof_shape: np.ndarray = field(repr=False)


def format_modes(modes: Sequence[Mode], max_frequency_hz: float | None = None) -> str:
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


# --------------------------------------------------------------------------- helpers


def _beam_element(
    length: float, EI: float, GJ: float, mu: float, r_s: float, cx: float, cy: float
) -> tuple[np.ndarray, np.ndarray]:
    """Global 6x6 stiffness and consistent mass of a grillage element.

    Global DOFs per node (w, theta_x, theta_y); local (w, slope, twist) with
    ``slope = dw/dxi = cy*theta_x - cx*theta_y`` and ``twist = cx*theta_x + cy*theta_y``
    for the unit direction ``(cx, cy)``.
    """
    L = length
    kb = (
        EI
        / L**3
        * np.array(
            [
                [12.0, 6 * L, -12.0, 6 * L],
                [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                [-12.0, -6 * L, 12.0, -6 * L],
                [6 * L, 2 * L**2, -6 * L, 4 * L**2],
            ]
        )
    )
    mb = (
        mu
        * L
        / 420.0
        * np.array(
            [
                [156.0, 22 * L, 54.0, -13 * L],
                [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                [54.0, 13 * L, 156.0, -22 * L],
                [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
            ]
        )
    )
    kt = GJ / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
    mt = mu * r_s**2 * L / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    # local order (w1, slope1, w2, slope2, twist1, twist2)
    k_loc = sla.block_diag(kb, kt)
    m_loc = sla.block_diag(mb, mt)
    T = np.zeros((6, 6))  # local = T @ global, global order (w1, tx1, ty1, w2, tx2, ty2)
    T[0, 0] = 1.0
    T[1, 1], T[1, 2] = cy, -cx
    T[2, 3] = 1.0
    T[3, 4], T[3, 5] = cy, -cx
    T[4, 1], T[4, 2] = cx, cy
    T[5, 4], T[5, 5] = cx, cy
    return T.T @ k_loc @ T, T.T @ m_loc @ T


def _corner_values(susp: Suspension) -> tuple[np.ndarray, np.ndarray]:
    return susp.stiffness_N_per_m.per_corner(), susp.damping_Ns_per_m.per_corner()


def _modal_realisation(
    M: np.ndarray, C: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A = [[0, Omega], [-Omega, -Phi^T C Phi]]``, with ``Phi`` and ``Omega`` (see below)."""
    # Solve the inverse problem M psi = mu K psi (mu = 1/omega^2). Its largest
    # eigenvalues (the slow, important modes) come out with full relative accuracy.
    # eigh(K, M) would give them only to ~eps * (omega_max/omega_min)^2.
    try:
        mu, Psi = sla.eigh(M, K)
    except np.linalg.LinAlgError:
        raise ValueError("stiffness matrix is not positive definite (free structure?)") from None
    mu, Psi = mu[::-1], Psi[:, ::-1]
    Om = 1.0 / np.sqrt(mu)
    Phi = Psi * Om  # mass-normalised: Phi^T M Phi = I
    D = Phi.T @ C @ Phi
    D = 0.5 * (D + D.T)
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.diag(Om)], [-np.diag(Om), -D]])
    return A, Phi, Om


def _second_order_state_space(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    E0: np.ndarray,
    E1: np.ndarray | None,
    out: np.ndarray,
) -> StateSpace:
    """Strictly proper, well-scaled realisation of ``M q'' + C q' + K q = E0 u + E1 u'``,
    ``y = out q``.

    ``K`` must be positive definite (a supported structure). The undamped modes give
    ``q = Phi eta`` with ``Phi^T M Phi = I`` and ``Phi^T K Phi = Omega^2``, so that
    ``eta'' + D eta' + Omega^2 eta = Phi^T E0 u + Phi^T E1 u'`` with ``D = Phi^T C Phi``.
    The states are ``z1 = Omega eta`` and ``z2 = eta' - Phi^T E1 u``:

        z1' = Omega z2 + Omega Phi^T E1 u
        z2' = -Omega z1 - D z2 + (Phi^T E0 - D Phi^T E1) u
        y   = out Phi Omega^-1 z1

    This is exact, and D = 0. ``A`` has norm ~ max(omega) rather than max(omega)^2,
    and its eigenvectors are well conditioned, which keeps ``expm`` and modal sums accurate.
    """
    A, Phi, Om = _modal_realisation(M, C, K)
    n = M.shape[0]
    D = -A[n:, n:]
    F0 = Phi.T @ E0
    F1 = np.zeros_like(F0) if E1 is None else Phi.T @ E1
    B = np.vstack([Om[:, None] * F1, F0 - D @ F1])
    Cout = np.hstack([(out @ Phi) / Om, np.zeros((out.shape[0], n))])
    return StateSpace(A, B, Cout, np.zeros((out.shape[0], E0.shape[1])))


def _batched_solve(Z: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    return np.linalg.solve(Z, np.broadcast_to(rhs, (Z.shape[0], *rhs.shape)))


def _dynamic_solve(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, s: np.ndarray, rhs: np.ndarray, chunk: int = 256
) -> np.ndarray:
    """``(K + s C + s^2 M)^-1 rhs`` for every ``s``: (len(s), n, m) complex."""
    out = np.empty((s.size, M.shape[0], rhs.shape[1]), dtype=complex)
    for i0 in range(0, s.size, chunk):
        sc = s[i0 : i0 + chunk, None, None]
        out[i0 : i0 + chunk] = _batched_solve(K + sc * C + sc**2 * M, rhs)
    return out


def _as_s(s) -> np.ndarray:
    return np.atleast_1d(np.asarray(s, dtype=complex)).ravel()


# --------------------------------------------------------------------------- vehicle


@dataclass(frozen=True, eq=False)
class ReferenceVehicle:
    """Frame plus attached bodies, *without* suspensions, in SI units.

    Attributes:
        M, C, K: (n, n) mass, damping, stiffness of the frame and bodies (the
            free structure: ``K`` has the three rigid-body modes as null space).
        b_dofs: index of the vertical DOF ``w`` of B1..B4 (FL, FR, RL, RR).
        node_xy_m: (n_nodes, 2) node coordinates; DOF ``3*i + j`` belongs to node ``i``.
        test_suspension: suspension of the step tests / default of every method
            (the paper's baseline D_o).
        design: the frame design it was built from.
        frame_stiffness_scale: factor applied to the frame stiffness (1 = as designed).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    b_dofs: tuple[int, int, int, int]
    node_xy_m: np.ndarray
    test_suspension: Suspension
    design: FrameDesign
    frame_stiffness_scale: float = 1.0

    # ---- basic properties

    @property
    def n_dofs(self) -> int:
        return self.M.shape[0]

    @property
    def P(self) -> np.ndarray:
        """(n, 4) selection matrix of B1..B4 (force input / displacement output)."""
        P = np.zeros((self.n_dofs, 4))
        P[list(self.b_dofs), range(4)] = 1.0
        return P

    @property
    def b_xy_m(self) -> np.ndarray:
        """(4, 2) coordinates of B1..B4."""
        return self.node_xy_m[[d // _DOF_PER_NODE for d in self.b_dofs]]

    def rigid_modes(self) -> np.ndarray:
        """(n, 3) rigid-body motions: unit heave, roll (about x), pitch (about y, nose down).

        ``w = h + phi*y - theta*x``, ``theta_x = phi``, ``theta_y = theta``.
        """
        return _rigid_modes(self.node_xy_m)

    @property
    def total_mass_kg(self) -> float:
        """``r^T M r`` for the unit heave motion ``r``."""
        r = self.rigid_modes()[:, 0]
        return float(r @ self.M @ r)

    def with_frame_stiffness_scale(self, factor: float) -> ReferenceVehicle:
        """The same vehicle with the frame stiffness multiplied by ``factor``.

        The frame damping is scaled by ``sqrt(factor)``. This keeps the modal damping
        ratio of every frame mode, because the modes keep their shapes and their
        frequencies scale by ``sqrt(factor)``. A large factor gives the rigid-frame
        limit.
        """
        if factor <= 0:
            raise ValueError(f"frame stiffness scale must be positive, got {factor}")
        return replace(
            self,
            K=self.K * factor,
            C=self.C * np.sqrt(factor),
            frame_stiffness_scale=self.frame_stiffness_scale * factor,
        )

    # ---- suspension helpers

    def _susp(self, suspension: Suspension | None) -> Suspension:
        return self.test_suspension if suspension is None else suspension

    def _with_suspension(self, suspension: Suspension | None) -> tuple[np.ndarray, np.ndarray]:
        """(K + Ks, C + Cs): the suspensions attached to a fixed ground."""
        k, c = _corner_values(self._susp(suspension))
        P = self.P
        return self.K + (P * k) @ P.T, self.C + (P * c) @ P.T

    def _full_car(self, car: CarParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, C, K of frame + 4 unsprung masses (last 4 DOFs), suspension ``car.suspension``,
        tyres to the ground (tyre terms included on the unsprung diagonal)."""
        n = self.n_dofs
        ks, cs = _corner_values(car.suspension)
        mu = car.unsprung.mass_kg.per_corner()
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        if np.any(mu <= 0):
            raise ValueError("unsprung masses must be positive")
        # coupling matrix: suspension stretch = w_B - z_u
        Lk = np.zeros((n + 4, 4))
        Lk[list(self.b_dofs), range(4)] = 1.0
        Lk[n + np.arange(4), range(4)] = -1.0
        Mf = sla.block_diag(self.M, np.diag(mu))
        Kf = sla.block_diag(self.K, np.diag(kt)) + (Lk * ks) @ Lk.T
        Cf = sla.block_diag(self.C, np.diag(ct)) + (Lk * cs) @ Lk.T
        return Mf, Cf, Kf

    # ---- forces at B -> displacements at B

    def body_state_space(self, suspension: Suspension | None = None) -> StateSpace:
        """State space of H(s): inputs 4 forces at B1..B4 (N), outputs 4 displacements (m).

        2n modal states ``(Omega eta, eta')`` of the supported structure (see
        :func:`_second_order_state_space`); D = 0.
        """
        Kt, Ct = self._with_suspension(suspension)
        P = self.P
        return _second_order_state_space(self.M, Ct, Kt, P, None, P.T)

    def receptance(self, s, suspension: Suspension | None = None) -> np.ndarray:
        """Exact H(s) = P^T (K_t + s C_t + s^2 M)^-1 P, shape (len(s), 4, 4), m/N.

        ``K_t, C_t`` include the suspension (default: the test suspension).
        """
        s = _as_s(s)
        Kt, Ct = self._with_suspension(suspension)
        P = self.P
        return P.T @ _dynamic_solve(self.M, Ct, Kt, s, P)

    def static_compliance(self, suspension: Suspension | None = None) -> np.ndarray:
        """H(0), (4, 4) m/N."""
        Kt, _ = self._with_suspension(suspension)
        P = self.P
        return P.T @ np.linalg.solve(Kt, P)

    def step_tests(
        self,
        dt_s: float = 0.02,
        duration_s: float = 1.5,
        force_N: float = 1000.0,
        corners: Sequence[str] = CORNERS,
        suspension: Suspension | None = None,
        source: str = "reference:fox",
        actuator: ActuatorForce | None = None,
    ) -> StepTests:
        """Noise-free step-force tests, sampled exactly (zero initial state, force from t=0).

        ``n = round(duration_s / dt_s) + 1`` samples at ``k * dt_s`` (1.5 s at 0.02 s gives
        76 samples, N = 75 as in the paper).  Each test carries its force history
        ``force_N`` (n,) as a load cell would record it without noise.

        Ideal step (``actuator`` None or ideal): exact discretisation
        ``Phi = e^{A dt}`` and ``Gamma = int_0^dt e^{A tau} d tau B`` from one ``expm``
        of the augmented matrix, then ``x_{k+1} = Phi x_k + Gamma f``; the recorded
        force is ``force_N`` at every sample.

        Non-ideal force (:class:`~gqcar.reference.force.ActuatorForce`: rise time,
        overshoot, sag): the force is appended to the state space as autonomous
        states (:meth:`ActuatorForce.augment`), and ``z_{k+1} = e^{A_aug dt} z_k`` is
        exact for the true continuous force -- no hold of the force is assumed.
        Noise: :func:`gqcar.reference.force.with_noise`.
        """
        if dt_s <= 0 or duration_s <= 0:
            raise ValueError("dt_s and duration_s must be positive")
        corners = tuple(corners)
        idx = [corner_index(c) for c in corners]
        n_samples = int(round(duration_s / dt_s)) + 1
        t = np.arange(n_samples) * dt_s
        if actuator is None or actuator.is_ideal:
            Y = self._step_samples(dt_s, n_samples, idx, suspension)  # (n_samples, 4, m) per N
            F = np.ones((n_samples, len(idx)))
        else:
            Y, F = self._actuator_samples(dt_s, n_samples, idx, suspension, actuator, t[-1])
        tests = tuple(
            StepTest(
                excited=c,
                time_s=t,
                displacement_m=np.ascontiguousarray(Y[:, :, j].T * force_N),
                force_N=np.ascontiguousarray(F[:, j] * force_N),
                source=source,
            )
            for j, c in enumerate(corners)
        )
        return StepTests(tests)

    def _actuator_samples(
        self,
        dt: float,
        n_samples: int,
        idx: Sequence[int],
        suspension: Suspension | None,
        actuator: ActuatorForce,
        duration_s: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact samples of the responses to the actuator force (per N of nominal force).

        Returns ``Y`` (n_samples, 4, m) and the unit force ``F`` (n_samples, m).
        """
        ss = self.body_state_space(suspension)
        n = ss.n_states
        Y = np.empty((n_samples, ss.n_outputs, len(idx)))
        F = np.empty((n_samples, len(idx)))
        for j, i in enumerate(idx):
            Aa, z0, cf = actuator.augment(ss.A, ss.B[:, i], duration_s)
            E = sla.expm(Aa * dt)
            Z = np.empty((n_samples, z0.size))
            Z[0] = z0
            for k in range(1, n_samples):
                Z[k] = E @ Z[k - 1]
            Y[:, :, j] = Z[:, :n] @ ss.C.T
            F[:, j] = Z @ cf
        return Y, F

    def step_response(
        self, t_s, suspension: Suspension | None = None, corners: Sequence[str] = CORNERS
    ) -> np.ndarray:
        """Exact unit-step (1 N) responses at *uniform* times ``t_s`` starting at 0.

        Returns (len(t), 4 outputs, len(corners)) in m/N.
        """
        t = np.asarray(t_s, dtype=float)
        if t.size < 2 or t[0] != 0.0 or not np.allclose(np.diff(t), t[1] - t[0], rtol=1e-12):
            raise ValueError("t_s must be uniform and start at 0")
        return self._step_samples(
            float(t[1] - t[0]), t.size, [corner_index(c) for c in corners], suspension
        )

    def _step_samples(
        self, dt: float, n_samples: int, idx: Sequence[int], suspension: Suspension | None
    ) -> np.ndarray:
        ss = self.body_state_space(suspension)
        n, m = ss.n_states, len(idx)
        B = ss.B[:, list(idx)]
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = ss.A * dt
        aug[:n, n:] = B * dt
        E = sla.expm(aug)
        Phi, Gam = E[:n, :n], E[:n, n:]
        X = np.zeros((n, m))
        Y = np.empty((n_samples, ss.n_outputs, m))
        Y[0] = 0.0
        for k in range(1, n_samples):
            X = Phi @ X + Gam
            Y[k] = ss.C @ X
        return Y

    # ---- ground -> body

    def ground_to_body(self, s, car: CarParameters, unsprung: bool = True) -> np.ndarray:
        """Exact ground-to-body transfer matrix, (len(s), 4, 4), m/m.

        ``unsprung=True``: G(s), from the ground displacement under the four tyres to
        the displacement of B1..B4. The car has ``car.suspension`` (D_n),
        ``car.unsprung`` masses and tyres (eq. 25).
        ``unsprung=False``: H_n(s) (eq. 18). The ground displacement acts directly at
        the suspension base, with suspension ``car.suspension``.
        """
        s = _as_s(s)
        if not unsprung:
            Kt, Ct = self._with_suspension(car.suspension)
            kn, cn = _corner_values(car.suspension)
            P = self.P
            X = _dynamic_solve(self.M, Ct, Kt, s, P)  # (k, n, 4)
            return (P.T @ X) * (kn + s[:, None] * cn)[:, None, :]
        Mf, Cf, Kf = self._full_car(car)
        n = self.n_dofs
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        E = np.zeros((n + 4, 4))
        E[n + np.arange(4), range(4)] = 1.0
        X = _dynamic_solve(Mf, Cf, Kf, s, E)  # unit force on each unsprung mass
        H = X[:, list(self.b_dofs), :]
        return H * (kt + s[:, None] * ct)[:, None, :]

    def ground_to_body_state_space(self, car: CarParameters, unsprung: bool = True) -> StateSpace:
        """Strictly proper state space of :meth:`ground_to_body` (inputs ground displacement, m).

        The dashpot at the ground (tyre, or suspension when ``unsprung=False``) needs the
        ground velocity. The realisation absorbs it with ``v = q' - M^-1 E1 u``, which
        is exact, so ``D = 0``. The state dimension is ``2 * (n + 4)``, or ``2 * n``
        without unsprung masses.
        """
        n = self.n_dofs
        if not unsprung:
            Kt, Ct = self._with_suspension(car.suspension)
            kn, cn = _corner_values(car.suspension)
            P = self.P
            return _second_order_state_space(self.M, Ct, Kt, P * kn, P * cn, P.T)
        Mf, Cf, Kf = self._full_car(car)
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        E = np.zeros((n + 4, 4))
        E[n + np.arange(4), range(4)] = 1.0
        out = np.zeros((4, n + 4))
        out[range(4), list(self.b_dofs)] = 1.0
        return _second_order_state_space(Mf, Cf, Kf, E * kt, E * ct, out)

    # ---- modes

    def modes(
        self, suspension: Suspension | None = None, max_frequency_hz: float | None = None
    ) -> list[Mode]:
        """Modes of the vehicle on its suspension (to a fixed ground), sorted by frequency.

        Only oscillatory modes (complex pairs) are listed. With the modal frame
        damping and the default vehicle, every mode is oscillatory.
        """
        Kt, Ct = self._with_suspension(suspension)
        k, _ = _corner_values(self._susp(suspension))
        return self._modes(self.M, Ct, Kt, self.K, list(self.b_dofs), k, max_frequency_hz)

    def full_car_modes(
        self, car: CarParameters, max_frequency_hz: float | None = None
    ) -> list[Mode]:
        """Modes of the full car (``car.suspension``, unsprung masses, tyres to a fixed ground).

        A mode is called ``"wheel hop"`` when more than half of its kinetic energy
        is in the unsprung masses.
        """
        Mf, Cf, Kf = self._full_car(car)
        Kframe = sla.block_diag(self.K, np.zeros((4, 4)))
        ks, _ = _corner_values(car.suspension)
        modes = self._modes(Mf, Cf, Kf, Kframe, list(self.b_dofs), None, max_frequency_hz)
        n = self.n_dofs
        mu = car.unsprung.mass_kg.per_corner()
        out = []
        for md in modes:
            phi = md.dof_shape
            ke_u = np.sum(mu * np.abs(phi[n:]) ** 2)
            ke = float(np.real(np.conj(phi) @ Mf @ phi))
            if ke_u > 0.5 * ke:
                md = replace(md, kind="wheel hop")
            out.append(md)
        return out

    def wheel_hop_hz(self, car: CarParameters, corner: str = "FL") -> float:
        """Exact wheel-hop frequency (Hz) of ``corner`` in the full car.

        Returns the *undamped natural* frequency ``|lambda| / 2 pi`` of the full-car
        mode (``car.suspension``, unsprung masses and tyres) with the largest share
        of its kinetic energy in that corner's unsprung mass. In a laterally
        symmetric car, the left and right hop modes of an axle come in pairs
        (in phase and in antiphase) of nearly equal frequency. The pair member with
        less body participation wins.
        """
        i = corner_index(corner)
        Mf, Cf, Kf = self._full_car(car)
        n = self.n_dofs
        mu = car.unsprung.mass_kg.per_corner()
        best, best_frac = None, -1.0
        for md in self._modes(
            Mf, Cf, Kf, sla.block_diag(self.K, np.zeros((4, 4))), list(self.b_dofs), None, None
        ):
            phi = md.dof_shape
            frac = mu[i] * abs(phi[n + i]) ** 2 / float(np.real(np.conj(phi) @ Mf @ phi))
            if frac > best_frac:
                best, best_frac = md, frac
        assert best is not None
        return best.frequency_hz

    def _modes(
        self,
        M: np.ndarray,
        C: np.ndarray,
        K: np.ndarray,
        K_frame: np.ndarray,
        b_dofs: list[int],
        k_susp: np.ndarray | None,
        max_frequency_hz: float | None,
    ) -> list[Mode]:
        n = M.shape[0]
        A, Phi, Om = _modal_realisation(M, C, K)
        lam, V = np.linalg.eig(A)
        keep = lam.imag > 1e-9 * np.maximum(np.abs(lam), 1.0)
        lam, V = lam[keep], Phi @ (V[:n, keep] / Om[:, None])
        order = np.argsort(np.abs(lam))
        Kfr = np.zeros((n, n))
        Kfr[: K_frame.shape[0], : K_frame.shape[1]] = K_frame
        xy = self.node_xy_m
        n_frame = self.n_dofs
        w_idx = np.arange(0, n_frame, _DOF_PER_NODE)
        mirror = _mirror_index(xy)
        modes: list[Mode] = []
        for j in order:
            lj = complex(lam[j])
            f = abs(lj) / (2 * np.pi)
            if max_frequency_hz is not None and f > max_frequency_hz:
                continue
            phi = V[:, j]
            b = phi[b_dofs]
            scale_src = b if np.max(np.abs(b)) > 1e-8 * np.max(np.abs(phi[w_idx])) else phi[w_idx]
            pk = scale_src[np.argmax(np.abs(scale_src))]
            phi = phi / pk
            b = phi[b_dofs]
            e_total = float(np.real(np.conj(phi) @ K @ phi))
            e_frame = float(np.real(np.conj(phi) @ Kfr @ phi))
            frac = e_frame / e_total if e_total > 0 else 0.0
            if frac < 0.5:
                proj = {name: abs(p @ b) for name, p in _PATTERNS.items()}
                kind = max(proj, key=proj.get)
            else:
                w = phi[w_idx]
                sym = np.linalg.norm(w + w[mirror])
                anti = np.linalg.norm(w - w[mirror])
                kind = "frame bending" if sym >= anti else "frame torsion"
            modes.append(
                Mode(
                    frequency_hz=f,
                    omega_rad_s=lj.imag,
                    sigma_per_s=-lj.real,
                    damping_ratio=-lj.real / abs(lj),
                    shape=b.copy(),
                    kind=kind,
                    frame_energy_fraction=frac,
                    eigenvalue=lj,
                    dof_shape=phi,
                )
            )
        return modes


def _rigid_modes(node_xy: np.ndarray) -> np.ndarray:
    """(n, 3) unit heave, roll and pitch (nose down) motions of the grillage DOFs."""
    R = np.zeros((_DOF_PER_NODE * node_xy.shape[0], 3))
    x, y = node_xy[:, 0], node_xy[:, 1]
    w = slice(0, None, _DOF_PER_NODE)
    R[w, 0] = 1.0
    R[w, 1] = y
    R[1::_DOF_PER_NODE, 1] = 1.0
    R[w, 2] = -x
    R[2::_DOF_PER_NODE, 2] = 1.0
    return R


def _mirror_index(xy: np.ndarray) -> np.ndarray:
    """Index of the node mirrored about the centre line (y -> -y)."""
    d = np.linalg.norm(xy[:, None, :] - (xy * [1.0, -1.0])[None, :, :], axis=2)
    return np.argmin(d, axis=1)


# --------------------------------------------------------------------------- build


def build_reference(
    design: FrameDesign = FOX_DESIGN, test_suspension: Suspension | None = None
) -> ReferenceVehicle:
    """Assemble the grillage, attach the bodies, and add modal frame damping."""
    L2, b = design.wheelbase_m / 2.0, design.half_track_m
    xs = tuple(float(x) for x in design.stations_x_m)
    if any(x2 >= x1 for x1, x2 in zip(xs, xs[1:], strict=False)):
        raise ValueError("stations_x_m must be strictly decreasing (front to rear)")
    for target in (L2, -L2):
        if not np.any(np.isclose(xs, target)):
            raise ValueError(f"stations_x_m must contain x = {target} (body points)")
    ys = (b, 0.0, -b)  # left rail, centre, right rail
    node_xy = np.array([(x, y) for x in xs for y in ys])
    n_nodes = node_xy.shape[0]
    n = _DOF_PER_NODE * n_nodes
    K = np.zeros((n, n))
    M = np.zeros((n, n))

    def node(i_station: int, i_y: int) -> int:
        return 3 * i_station + i_y

    def add(n1: int, n2: int, EI: float, GJ: float, mu: float) -> None:
        d = node_xy[n2] - node_xy[n1]
        length = float(np.hypot(*d))
        ke, me = _beam_element(
            length, EI, GJ, mu, design.section_radius_of_gyration_m, d[0] / length, d[1] / length
        )
        dofs = np.r_[3 * n1 : 3 * n1 + 3, 3 * n2 : 3 * n2 + 3]
        K[np.ix_(dofs, dofs)] += ke
        M[np.ix_(dofs, dofs)] += me

    mu_r, mu_c = design.rail_mass_per_m, design.cross_mass_per_m
    for i in range(len(xs) - 1):  # rails
        for iy in (0, 2):
            add(node(i, iy), node(i + 1, iy), design.rail_EI_Nm2, design.rail_GJ_Nm2, mu_r)
    for i in range(len(xs)):  # cross members: left -> centre -> right
        add(node(i, 0), node(i, 1), design.cross_EI_Nm2, design.cross_GJ_Nm2, mu_c)
        add(node(i, 1), node(i, 2), design.cross_EI_Nm2, design.cross_GJ_Nm2, mu_c)

    for body in design.bodies:
        d = np.hypot(node_xy[:, 0] - body.x_m, node_xy[:, 1] - body.y_m)
        k = int(np.argmin(d))
        if d[k] > 1e-9:
            raise ValueError(f"body {body.name!r} at ({body.x_m}, {body.y_m}) is not on a node")
        M[3 * k, 3 * k] += body.mass_kg
        M[3 * k + 1, 3 * k + 1] += body.rotary_inertia_kgm2
        M[3 * k + 2, 3 * k + 2] += body.rotary_inertia_kgm2
    M = 0.5 * (M + M.T)
    K = 0.5 * (K + K.T)

    # modal damping of the flexible frame modes
    w2, Phi = sla.eigh(K, M)
    flex = w2 > 1e-8 * w2.max()
    if np.count_nonzero(~flex) != 3:
        raise ValueError("the frame must have exactly three rigid-body modes (is it connected?)")
    Pf = Phi[:, flex]
    MPf = M @ Pf
    C = MPf @ np.diag(2.0 * design.frame_damping_ratio * np.sqrt(w2[flex])) @ MPf.T
    # remove the roundoff that leaks into the rigid-body motions: C R = 0 exactly
    R = _rigid_modes(node_xy)
    Q = np.eye(n) - R @ np.linalg.solve(R.T @ M @ R, R.T @ M)
    C = Q.T @ C @ Q
    C = 0.5 * (C + C.T)

    i_front, i_rear = (
        int(np.argmin(np.abs(np.subtract(xs, L2)))),
        int(np.argmin(np.abs(np.subtract(xs, -L2)))),
    )
    b_nodes = (node(i_front, 0), node(i_front, 2), node(i_rear, 0), node(i_rear, 2))
    b_dofs = tuple(3 * k for k in b_nodes)
    return ReferenceVehicle(
        M=M,
        C=C,
        K=K,
        b_dofs=b_dofs,  # type: ignore[arg-type]
        node_xy_m=node_xy,
        test_suspension=paper_baseline().test if test_suspension is None else test_suspension,
        design=design,
    )


def fox_like() -> ReferenceVehicle:
    """The default "FOX-like" reference vehicle (parameters and modes in the module docstring)."""
    return build_reference(FOX_DESIGN)


def soft_frame_like(
    torsion_hz: float = 12.0, base: ReferenceVehicle | None = None
) -> ReferenceVehicle:
    """The FOX-like vehicle with its frame softened until the first frame torsion mode
    (on the test suspension) sits at ``torsion_hz``, e.g. next to the 12.4 Hz wheel hop.

    The frame stiffness is scaled by one factor
    (:meth:`~ReferenceVehicle.with_frame_stiffness_scale`,
    modal damping ratios kept), found by a fixed-point iteration on the undamped natural
    frequency to 1e-7 relative.  Used by the peer benchmark: a frame mode inside the band of
    the body and wheel-hop modes.
    """
    veh = fox_like() if base is None else base

    def torsion(v: ReferenceVehicle) -> float:
        return next(m.frequency_hz for m in v.modes() if m.kind == "frame torsion")

    f0 = torsion(veh)
    # A frame mode's frequency goes nearly as sqrt(stiffness factor) (the suspension adds a
    # little): the fixed-point step factor *= (target / f)^2 converges in a few steps.
    factor, f = 1.0, f0
    for _ in range(20):
        factor *= (torsion_hz / f) ** 2
        soft = veh.with_frame_stiffness_scale(factor)
        f = torsion(soft)
        if abs(f / torsion_hz - 1) < 1e-7:
            break
    if not abs(f / torsion_hz - 1) < 1e-6:
        raise ValueError(f"cannot move the frame torsion mode from {f0:.2f} to {torsion_hz} Hz")
    return soft
