"""A linear flexible-frame full-car reference model (the stand-in for the paper's Adams model).

The paper (sections 3-8) identifies H(s) from step-force tests on an Adams model
of the FOX S2 racing car: a flexible chassis with rigid bodies for the
passengers, payload and battery, on four vertical spring-dashpots.
:class:`ReferenceVehicle` is a small linear model of the same kind: the frame
and bodies (:mod:`gqcar.reference.design`, assembled by
:mod:`gqcar.reference.assembly`) on a suspension.  It produces the step tests
(noise free, sampled exactly) and the exact answers H(s), H_n(s) and G(s) that
the identified models are checked against; its modes and their names are in
:mod:`gqcar.reference.modes`.  Measured properties and modes of the default
vehicle :func:`fox_like`: ``docs/reference-vehicle.md``.

*Suspension.* Four vertical spring-dashpots, from ``B_i`` to the ground (or,
in the full car, to the unsprung mass).  The suspension is not part of ``M``,
``C`` or ``K``; every method takes a :class:`~gqcar.params.Suspension`.  The
default is the paper's Table 2 baseline ``paper_baseline().test``: K_f 25 and
K_r 30 N/mm, C_f 0.50 and C_r 0.75 N s/mm.

*Unsprung masses and tyres* (``ground_to_body``): ``m_u`` per corner, joined to
``B_i`` by the (new) suspension and to the ground by the tyre ``k_t + c_t s``
(Table 3).

Exactness
---------
* :meth:`ReferenceVehicle.receptance` and :meth:`ReferenceVehicle.ground_to_body`
  solve ``(K + s C + s^2 M) X = RHS`` directly at each complex ``s``
  (:func:`gqcar.reference.secondorder.dynamic_solve`).
* :meth:`ReferenceVehicle.step_tests` is the exact zero-order-hold discretisation
  of a step (which is exactly constant). ``[[Phi, Gamma], [0, I]]`` is the
  ``expm`` of ``[[A, B], [0, 0]] dt``. The samples follow the recursion
  ``x_{k+1} = Phi x_k + Gamma f``, done for all excited corners at once. This
  is no ODE integrator: the samples are exact to rounding.
* The state-space forms (:func:`gqcar.reference.secondorder.second_order_state_space`)
  are exact and strictly proper: the dashpot at a moving ground is absorbed in
  the states, so ``C (sI - A)^-1 B`` is the exact ``G(s)`` with ``D = 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla

from gqcar.corners import CORNERS, corner_index
from gqcar.lti.statespace import StateSpace
from gqcar.params import CarParameters, Suspension, paper_baseline
from gqcar.reference.assembly import DOF_PER_NODE, assemble, rigid_modes
from gqcar.reference.design import FOX_DESIGN, FrameDesign
from gqcar.reference.force import ActuatorForce
from gqcar.reference.modes import (
    VehicleMode,
    classify_modes,
    label_wheel_hop,
    wheel_hop_frequencies_hz,
)
from gqcar.reference.secondorder import as_s, dynamic_solve, second_order_state_space
from gqcar.steptests import StepTest, StepTests

__all__ = ["ReferenceVehicle", "build_reference", "fox_like", "soft_frame_like"]


_HOP_MEMO_SIZE = 64
"""Cars whose wheel-hop frequencies a vehicle keeps (:meth:`ReferenceVehicle.wheel_hop_hz`)."""


_RESPONSE_MEMO_SIZE = 8
"""Car and grid pairs whose exact G a vehicle keeps (:meth:`ReferenceVehicle.ground_to_body`)."""


def _remember(memo: dict, key, value, size: int) -> None:
    if len(memo) >= size:
        memo.pop(next(iter(memo)))  # the oldest entry first
    memo[key] = value


def _unsprung_values(car: CarParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = car.unsprung
    return (
        u.mass_kg.per_corner(),
        u.tyre_stiffness_N_per_m.per_corner(),
        u.tyre_damping_Ns_per_m.per_corner(),
    )


def _corner_values(susp: Suspension) -> tuple[np.ndarray, np.ndarray]:
    return susp.stiffness_N_per_m.per_corner(), susp.damping_Ns_per_m.per_corner()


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
    _hop_memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """Full-car wheel-hop frequencies per car (:meth:`wheel_hop_hz`): the vehicle is
    immutable, so a car's answer never changes; ``replace`` starts an empty memo."""
    _response_memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """:meth:`ground_to_body` per car and grid (the same reasoning)."""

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
        return self.node_xy_m[[d // DOF_PER_NODE for d in self.b_dofs]]

    def rigid_modes(self) -> np.ndarray:
        """(n, 3) rigid-body motions: unit heave, roll (about x), pitch (about y, nose down).

        ``w = h + phi*y - theta*x``, ``theta_x = phi``, ``theta_y = theta``.
        """
        return rigid_modes(self.node_xy_m)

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
        :func:`~gqcar.reference.secondorder.second_order_state_space`); D = 0.
        """
        Kt, Ct = self._with_suspension(suspension)
        P = self.P
        return second_order_state_space(self.M, Ct, Kt, P, None, P.T)

    def receptance(self, s, suspension: Suspension | None = None) -> np.ndarray:
        """Exact H(s) = P^T (K_t + s C_t + s^2 M)^-1 P, shape (len(s), 4, 4), m/N.

        ``K_t, C_t`` include the suspension (default: the test suspension).
        """
        s = as_s(s)
        Kt, Ct = self._with_suspension(suspension)
        P = self.P
        return P.T @ dynamic_solve(self.M, Ct, Kt, s, P)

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
        s = as_s(s)
        # kept per car and grid: a comparison, its figure and the caller ask for the
        # same exact G on the same grid (one complex solve per frequency each time)
        key = (s.tobytes(), bool(unsprung), self._car_key(car))
        G = self._response_memo.get(key)
        if G is None:
            G = self._ground_to_body(s, car, unsprung)
            _remember(self._response_memo, key, G, _RESPONSE_MEMO_SIZE)
        return G.copy()

    def _ground_to_body(self, s: np.ndarray, car: CarParameters, unsprung: bool) -> np.ndarray:
        if not unsprung:
            Kt, Ct = self._with_suspension(car.suspension)
            kn, cn = _corner_values(car.suspension)
            P = self.P
            X = dynamic_solve(self.M, Ct, Kt, s, P)  # (k, n, 4)
            return (P.T @ X) * (kn + s[:, None] * cn)[:, None, :]
        Mf, Cf, Kf = self._full_car(car)
        n = self.n_dofs
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        E = np.zeros((n + 4, 4))
        E[n + np.arange(4), range(4)] = 1.0
        X = dynamic_solve(Mf, Cf, Kf, s, E)  # unit force on each unsprung mass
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
            return second_order_state_space(self.M, Ct, Kt, P * kn, P * cn, P.T)
        Mf, Cf, Kf = self._full_car(car)
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ct = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        E = np.zeros((n + 4, 4))
        E[n + np.arange(4), range(4)] = 1.0
        out = np.zeros((4, n + 4))
        out[range(4), list(self.b_dofs)] = 1.0
        return second_order_state_space(Mf, Cf, Kf, E * kt, E * ct, out)

    # ---- modes (gqcar.reference.modes)

    def modes(
        self, suspension: Suspension | None = None, max_frequency_hz: float | None = None
    ) -> list[VehicleMode]:
        """Modes of the vehicle on its suspension (to a fixed ground), sorted by frequency.

        Only oscillatory modes (complex pairs) are listed. With the modal frame
        damping and the default vehicle, every mode is oscillatory.
        """
        Kt, Ct = self._with_suspension(suspension)
        return classify_modes(self.M, Ct, Kt, self.K, self.b_dofs, self.node_xy_m, max_frequency_hz)

    def _full_car_all_modes(self, car: CarParameters, max_frequency_hz: float | None):
        Mf, Cf, Kf = self._full_car(car)
        Kframe = sla.block_diag(self.K, np.zeros((4, 4)))
        modes = classify_modes(Mf, Cf, Kf, Kframe, self.b_dofs, self.node_xy_m, max_frequency_hz)
        return modes, Mf

    def full_car_modes(
        self, car: CarParameters, max_frequency_hz: float | None = None
    ) -> list[VehicleMode]:
        """Modes of the full car (``car.suspension``, unsprung masses, tyres to a fixed ground).

        A mode is called ``"wheel hop"`` when more than half of its kinetic energy
        is in the unsprung masses (:func:`gqcar.reference.modes.label_wheel_hop`).
        """
        modes, Mf = self._full_car_all_modes(car, max_frequency_hz)
        return label_wheel_hop(modes, Mf, car.unsprung.mass_kg.per_corner())

    def wheel_hop_hz(self, car: CarParameters, corner: str = "FL") -> float:
        """Exact wheel-hop frequency (Hz) of ``corner`` in the full car.

        Returns the *undamped natural* frequency ``|lambda| / 2 pi`` of the full-car
        mode (``car.suspension``, unsprung masses and tyres) with the largest share
        of its kinetic energy in that corner's unsprung mass
        (:func:`gqcar.reference.modes.wheel_hop_frequencies_hz`, the definition of
        :func:`gqcar.reference.modes.wheel_hop_mode_of`).  One eigen-decomposition
        gives all four corners; they are kept per car (suspension, unsprung masses,
        tyres), so asking again for the same car costs nothing.
        """
        i = corner_index(corner)
        key = self._car_key(car)
        hz = self._hop_memo.get(key)
        if hz is None:
            Mf, Cf, Kf = self._full_car(car)
            hz = wheel_hop_frequencies_hz(Mf, Cf, Kf, car.unsprung.mass_kg.per_corner())
            _remember(self._hop_memo, key, hz, _HOP_MEMO_SIZE)
        return float(hz[i])

    @staticmethod
    def _car_key(car: CarParameters) -> tuple[bytes, ...]:
        """What the full car takes from ``car``: new suspension, unsprung masses, tyres."""
        return tuple(a.tobytes() for a in (*_corner_values(car.suspension), *_unsprung_values(car)))


def build_reference(
    design: FrameDesign = FOX_DESIGN, test_suspension: Suspension | None = None
) -> ReferenceVehicle:
    """Assemble the grillage, attach the bodies, and add modal frame damping.

    :func:`gqcar.reference.assembly.assemble`; ``test_suspension`` defaults to
    the paper's Table 2 baseline ``paper_baseline().test``.
    """
    fm = assemble(design)
    return ReferenceVehicle(
        M=fm.M,
        C=fm.C,
        K=fm.K,
        b_dofs=fm.b_dofs,
        node_xy_m=fm.node_xy_m,
        test_suspension=paper_baseline().test if test_suspension is None else test_suspension,
        design=design,
    )


def fox_like() -> ReferenceVehicle:
    """The default "FOX-like" reference vehicle (:data:`gqcar.reference.design.FOX_DESIGN`)."""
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
