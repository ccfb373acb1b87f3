"""Corner naming shared by the whole package.

The body points B1..B4 of the paper are the suspension attachment points at
front left, front right, rear left and rear right; every 4-vector and 4x4
matrix in :mod:`gqcar` is ordered this way.
"""

from __future__ import annotations

CORNERS: tuple[str, str, str, str] = ("FL", "FR", "RL", "RR")
"""Corner order of every 4-vector (B1, B2, B3, B4 in the paper)."""

FRONT_REAR: tuple[str, str, str, str] = ("front", "front", "rear", "rear")
"""Axle of each corner, in :data:`CORNERS` order."""

CORNER_INDEX: dict[str, int] = {name: i for i, name in enumerate(CORNERS)}


def corner_index(name: str) -> int:
    """Index of a corner name (``"FL"`` -> 0); ``ValueError`` for an unknown one."""
    try:
        return CORNER_INDEX[name]
    except KeyError:
        raise ValueError(f"unknown corner {name!r}: expected one of {', '.join(CORNERS)}") from None
