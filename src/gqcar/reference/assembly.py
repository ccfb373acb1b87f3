"""Assembly of the reference vehicle's frame: beam grillage, lumped bodies, modal damping.

The frame (:class:`gqcar.reference.design.FrameDesign`) is a beam grillage:
two longitudinal rails at ``y = +-b`` and a cross member at every rail station,
with the nodes (left rail, centre, right rail) at each station.  Every node
has three DOFs, ``(w, theta_x, theta_y)``: vertical displacement (m), rotation
about x and rotation about y (rad); DOF ``3*node + 0`` is ``w``.  Each grillage
element (:func:`beam_element`) combines Euler-Bernoulli bending (EI, cubic
Hermite shape functions) with St-Venant torsion (GJ, linear).  The masses are
consistent: translational ``mu*L/420 [...]``, and torsional
``mu*r_s**2*L/6 [[2,1],[1,2]]``, where ``r_s`` is a nominal section radius of
gyration.

Rigid motion is ``w = h + phi*y - theta*x`` with ``theta_x = phi`` and
``theta_y = theta`` (:func:`rigid_modes`); the free grillage has exactly these
three zero-energy modes.  Pitch ``theta`` is positive nose down.

*Rigid bodies.* Each body is lumped at one node (an RBE2 to a single node, with
no offset): its mass goes on ``w`` and ``m*r_g**2`` on both rotations.

*Frame damping.* Modal: every flexible free-free mode of the frame (with its
bodies) gets the damping ratio ``frame_damping_ratio``:
``C = M Phi diag(2 zeta omega) Phi^T M`` with mass-normalised flexible modes
``Phi``.  The rigid-body modes are undamped (``C r = 0``, enforced by a
projection that removes the roundoff).  This is Adams/Flex's kind of damping.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from gqcar.reference.design import FOX_DESIGN, FrameDesign

__all__ = [
    "DOF_PER_NODE",
    "FrameMatrices",
    "assemble",
    "beam_element",
    "mirror_index",
    "rigid_modes",
]

DOF_PER_NODE = 3  # (w, theta_x, theta_y)


class FrameMatrices(NamedTuple):
    """The free structure (frame and bodies, no suspension): :func:`assemble`.

    ``M``, ``C``, ``K`` (n, n); ``node_xy_m`` (n_nodes, 2), DOF ``3*i + j`` belongs to
    node ``i``; ``b_dofs`` the vertical DOF ``w`` of B1..B4 (FL, FR, RL, RR).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    node_xy_m: np.ndarray
    b_dofs: tuple[int, int, int, int]


def beam_element(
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


def rigid_modes(node_xy: np.ndarray) -> np.ndarray:
    """(n, 3) unit heave, roll and pitch (nose down) motions of the grillage DOFs."""
    R = np.zeros((DOF_PER_NODE * node_xy.shape[0], 3))
    x, y = node_xy[:, 0], node_xy[:, 1]
    w = slice(0, None, DOF_PER_NODE)
    R[w, 0] = 1.0
    R[w, 1] = y
    R[1::DOF_PER_NODE, 1] = 1.0
    R[w, 2] = -x
    R[2::DOF_PER_NODE, 2] = 1.0
    return R


def mirror_index(xy: np.ndarray) -> np.ndarray:
    """Index of the node mirrored about the centre line (y -> -y)."""
    d = np.linalg.norm(xy[:, None, :] - (xy * [1.0, -1.0])[None, :, :], axis=2)
    return np.argmin(d, axis=1)


def assemble(design: FrameDesign = FOX_DESIGN) -> FrameMatrices:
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
    n = DOF_PER_NODE * n_nodes
    K = np.zeros((n, n))
    M = np.zeros((n, n))

    def node(i_station: int, i_y: int) -> int:
        return 3 * i_station + i_y

    def add(n1: int, n2: int, EI: float, GJ: float, mu: float) -> None:
        d = node_xy[n2] - node_xy[n1]
        length = float(np.hypot(*d))
        ke, me = beam_element(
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
    R = rigid_modes(node_xy)
    Q = np.eye(n) - R @ np.linalg.solve(R.T @ M @ R, R.T @ M)
    C = Q.T @ C @ Q
    C = 0.5 * (C + C.T)

    i_front, i_rear = (
        int(np.argmin(np.abs(np.subtract(xs, L2)))),
        int(np.argmin(np.abs(np.subtract(xs, -L2)))),
    )
    b_nodes = (node(i_front, 0), node(i_front, 2), node(i_rear, 0), node(i_rear, 2))
    b_dofs = tuple(3 * k for k in b_nodes)
    return FrameMatrices(M, C, K, node_xy, b_dofs)  # type: ignore[arg-type]
