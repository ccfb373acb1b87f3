"""gqcar: the generalized quarter-car model of the paper, numerically.

Data flow (one module per step)::

    CSV (io.steptest_csv) -> StepTests (steptests) -> shared-pole fit (identify, on expfit)
      -> ModalModel (modal) -> H(s) (receptance, eq. 6-11)
      -> Hf, Hn, G (chain, eq. 12-25) -> G_red (lti.reduction, section 8)
      -> build / studies / wheel hop / ride (build, study, wheelhop, ride) -> figures (plots)

``reference`` is a flexible-frame full-car model that stands in for the
paper's Adams model: it produces the step tests and the exact G(s) every
result is checked against.  Units are SI inside; the TOML and CSV
boundaries (N/mm, N s/mm, mm) are converted in :mod:`gqcar.io`.

The public names below are imported on first use (PEP 562), so that
``import gqcar`` -- and the command line's ``--help`` and bad-input paths --
do not start JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "CORNERS": "gqcar.corners",
    "CarParameters": "gqcar.params",
    "paper_baseline": "gqcar.params",
    "StepTest": "gqcar.steptests",
    "StepTests": "gqcar.steptests",
    "read_step_tests": "gqcar.io.steptest_csv",
    "write_step_tests": "gqcar.io.steptest_csv",
    "read_car": "gqcar.io.car_toml",
    "ModalModel": "gqcar.modal",
    "fit_step_tests": "gqcar.identify",
    "Identified": "gqcar.identify",
    "run_study": "gqcar.study",
    "fox_like": "gqcar.reference",
}

__all__ = [
    "CORNERS",
    "CarParameters",
    "Identified",
    "ModalModel",
    "StepTest",
    "StepTests",
    "fit_step_tests",
    "fox_like",
    "paper_baseline",
    "read_car",
    "read_step_tests",
    "run_study",
    "write_step_tests",
]

if TYPE_CHECKING:
    from gqcar.corners import CORNERS
    from gqcar.identify import Identified, fit_step_tests
    from gqcar.io.car_toml import read_car
    from gqcar.io.steptest_csv import read_step_tests, write_step_tests
    from gqcar.modal import ModalModel
    from gqcar.params import CarParameters, paper_baseline
    from gqcar.reference import fox_like
    from gqcar.steptests import StepTest, StepTests
    from gqcar.study import run_study


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gqcar' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


try:  # the installed distribution's version; a source tree without metadata says so
    from importlib.metadata import PackageNotFoundError, version

    __version__ = version("gqcar")
except PackageNotFoundError:  # pragma: no cover - only in an uninstalled checkout
    __version__ = "0+unknown"
