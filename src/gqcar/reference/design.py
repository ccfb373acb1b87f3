"""Design data of the flexible-frame reference vehicle: frame, sections, masses, bodies.

The paper (sections 3-8) identifies H(s) from step-force tests on an Adams model
of the FOX S2 racing car: a flexible chassis with rigid bodies for the
passengers, payload and battery, on four vertical spring-dashpots.  The
reference vehicle (:mod:`gqcar.reference.vehicle`) is a small linear model of
the same kind; this module holds what it is built from.

Axes are ISO: x forward, y to the left, z up.  The origin is at the middle of
the wheelbase on the centre line.  Body points B1..B4 (FL, FR, RL, RR) are at
``(+L/2, +b)``, ``(+L/2, -b)``, ``(-L/2, +b)``, ``(-L/2, -b)``.

*Frame.* A beam grillage (an "equivalent frame" standing in for the roll-cage
space frame): two longitudinal rails at ``y = +-b`` and a cross member at every
rail station, each with a node on the centre line (assembled by
:mod:`gqcar.reference.assembly`).  Section stiffnesses are *equivalent*
values, chosen for the frame modes; the frame's mass is set directly and is
not taken from a tube area.

*Rigid bodies.* The paper's three bodies, 300, 100 and 100 kg with r_g 210, 150
and 125 mm, each split into a left and a right half on the two rails, with the
same r_g: two seats, and battery and payload in side pods.  With the bodies on
the centre line, the roll inertia would put the body roll mode far above the
paper's 2-3 Hz band, and would leave the frame's twist mode with almost no
inertia, over-damped by the suspension dashpots.

Default design :data:`FOX_DESIGN` (:func:`gqcar.reference.fox_like`)
----------------------------------------------------------------------
Geometry: wheelbase L = 2.2 m; half track of the rails and body points b = 0.45 m.
Rail stations at x = +-1.4 (overhang ends), +-1.1 (axles, the B points), +-0.55
and 0 m: 7 stations, 21 nodes and 63 DOFs.

Frame: 48 kg in all, 60 % in the rails (2.8 m long) and 40 % in the seven 0.9 m
cross members; nominal section r_s = 0.05 m.  Rails: EI = 3.0e6 N m^2 and
GJ = 6.0e4 N m^2.  Cross members: EI = 1.2e6 N m^2 and GJ = 1.5e5 N m^2.  Modal
damping ratio 0.03 on every flexible free-free mode.

Bodies (mass, r_g, node):

===============  =====  ======  ===================
body             kg     r_g m   node (x, y) m
===============  =====  ======  ===================
seat L / R       150    0.210   (0, +-0.45)
battery L / R    50     0.125   (+1.4, +-0.45)
payload L / R    50     0.150   (-1.4, +-0.45)
===============  =====  ======  ===================

548 kg in all, symmetric about both axes (centre of mass at x = y = 0), so the
front and rear body points carry equal static loads.  The measured properties
and modes of the assembled vehicle are in ``docs/reference-vehicle.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FOX_DESIGN", "FrameDesign", "RigidBody"]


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
