"""gqcar: the generalized quarter-car model of the paper, numerically.

Data flow (one module per step)::

    CSV (io_csv) -> StepTests (steptests) -> shared-pole fit (identify, on expfit)
      -> ModalModel (modal) -> H(s) (receptance, eq. 6-11)
      -> Hf, Hn, G (chain, eq. 12-25) -> G_red (reduction, section 8)
      -> build / studies / wheel hop (build, study, wheelhop) -> figures (plots)

``reference`` is a flexible-frame full-car model that stands in for the
paper's Adams model: it produces the step tests and the exact G(s) every
result is checked against.  Units are SI inside; the TOML and CSV
boundaries (N/mm, N s/mm, mm) are converted in :mod:`gqcar.io`.
"""

import expfit._numerics  # noqa: F401  (float64 context + XLA workaround before any JAX use)
from gqcar.corners import CORNERS
from gqcar.modal import ModalModel
from gqcar.params import CarParameters, paper_baseline
from gqcar.steptests import StepTest, StepTests

__all__ = ["CORNERS", "CarParameters", "ModalModel", "StepTest", "StepTests", "paper_baseline"]
