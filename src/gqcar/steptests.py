"""Step-test container: the 16 (or 8) recorded step-force responses.

A :class:`StepTest` is one test: a step force at one body point (``excited``)
and the vertical displacement of all four body points B1..B4, offset removed,
in SI units.  :class:`StepTests` is the set of tests of one vehicle, each on
its own uniform time grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gqcar.corners import CORNERS


@dataclass(frozen=True, eq=False)
class StepTest:
    """One step-force test.

    Attributes:
        excited: corner where the step force acts (``"FL"``, ``"FR"``, ``"RL"``, ``"RR"``).
        time_s: (n,) sample times, uniform, ``time_s[0] == 0`` (the step instant).
        displacement_m: (4, n) displacement of FL, FR, RL, RR in metres, static
            offset removed.
        force_N: the step magnitude in newtons.
        source: where the data came from (file name, or a description).
    """

    excited: str
    time_s: np.ndarray
    displacement_m: np.ndarray
    force_N: float
    source: str = ""

    @property
    def receptance_m_per_N(self) -> np.ndarray:
        """(4, n) displacement per newton of step force."""
        return self.displacement_m / self.force_N

    @property
    def dt_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0])


@dataclass(frozen=True, eq=False)
class StepTests:
    """The step tests of one vehicle: all four corners, or FL and RL only."""

    tests: tuple[StepTest, ...]

    def __post_init__(self) -> None:
        names = [t.excited for t in self.tests]
        if len(set(names)) != len(names):
            raise ValueError(f"a test is given twice: {names}")
        order = sorted(self.tests, key=lambda t: CORNERS.index(t.excited))
        object.__setattr__(self, "tests", tuple(order))

    @property
    def excited(self) -> tuple[str, ...]:
        return tuple(t.excited for t in self.tests)

    @property
    def is_half(self) -> bool:
        """True when only FL and RL are given (the paper's section 9)."""
        return self.excited == ("FL", "RL")

    def __getitem__(self, corner: str) -> StepTest:
        for t in self.tests:
            if t.excited == corner:
                return t
        raise KeyError(corner)

    def __iter__(self):
        return iter(self.tests)

    def __len__(self) -> int:
        return len(self.tests)
