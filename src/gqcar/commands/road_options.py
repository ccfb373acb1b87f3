"""The road options shared by ``gqcar ride`` and ``gqcar study --road``: one parser, one check.

``--road`` (ISO 8608 class A..H), ``--speed`` (m/s, comma separated),
``--coherence`` (left-right coherence of the two tracks) and ``--points`` (the
frequency grid of :mod:`gqcar.ride.metrics`).  ``gqcar ride`` always drives on a
road (``--speed`` required); ``gqcar study`` only with ``--road``, and refuses the
other three without it.  Imports nothing numerical until the options are checked.
"""

from __future__ import annotations

import math

from gqcar.errors import InputError

__all__ = [
    "COHERENCES",
    "add_road_arguments",
    "check_points",
    "check_road",
    "parse_speeds",
    "require_geometry",
]

COHERENCES = ("independent", "coherent", "isotropic")
"""``--coherence`` values (:class:`gqcar.ride.road.Coherence`)."""


def add_road_arguments(p, *, only_with_road: bool, road_help: str, road_metavar=None) -> None:
    """``--road``, ``--speed``, ``--coherence``, ``--points`` on the subparser ``p``.

    ``only_with_road``: the study's form (every option defaults to None and says
    "with --road"); else the ride's (``--speed`` required, coherence independent).
    """
    with_road = "with --road: " if only_with_road else ""
    p.add_argument("--road", default=None, metavar=road_metavar, help=road_help)
    if only_with_road:
        p.add_argument(
            "--speed",
            default=None,
            help="with --road: speed(s) in m/s, comma separated (default 20)",
        )
    else:
        p.add_argument("--speed", required=True, help="speed(s) in m/s, comma separated")
    p.add_argument(
        "--coherence",
        default=None if only_with_road else "independent",
        help=f"{with_road}left-right coherence{' ' if only_with_road else ': '}independent "
        "(default), coherent or isotropic",
    )
    p.add_argument(
        "--points",
        type=int,
        default=None,
        help=f"{with_road}frequency grid points (default 2001)",
    )


def parse_speeds(text: str) -> list[float]:
    """``"10,20,30"`` -> [10.0, 20.0, 30.0]; InputError for anything but positive numbers."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            v = float(part)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or v <= 0:
            raise InputError(
                f"--speed: {part!r} is not a positive speed in m/s (e.g. --speed 10,20,30)"
            )
        out.append(v)
    return out


def check_road(road: str | None, coherence: str, speed: str):
    """``(Coherence, speeds)`` from the options; InputError naming the bad one.

    ``road`` None: no class to check (``gqcar ride --profile``).
    """
    from gqcar.ride.road import Coherence, road_class

    if road is not None:
        road_class(road)  # InputError for anything but A..H
    return Coherence.parse(coherence), parse_speeds(speed)


def check_points(points: int | None) -> None:
    """``--points``: None (the default grid) or an integer >= 3."""
    if points is not None and points < 3:
        raise InputError(f"--points: must be an integer >= 3, got {points}")


def require_geometry(car, car_path, needed_by: str) -> None:
    """InputError naming the car file when it has no ``[geometry]`` table."""
    if car.geometry is None:
        raise InputError(
            f"{car_path}: geometry: missing table [geometry] with wheelbase_m and track_m "
            f"(metres), needed by `{needed_by}`"
        )
