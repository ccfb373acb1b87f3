"""Rank-one against free residues on the bundled recordings (body-mode errors, G_11).

    .venv/bin/python benchmarks/bench_residues.py [-o benchmarks/results_residues.json]

For data/fox (the paper's setting, noise-free), data/fox-rig (500 Hz, noisy),
data/fox-hydraulic (a rig's force, noisy) and the FL+RL halves of each: the
default ``gqcar fit`` (automatic order, rank-one residues) against the same fit
with ``residues="free"``.  Metric: worst relative error of sigma and omega over
the three body modes against the reference vehicle (:mod:`gqcar.reference`), in
%, and the error of the full-order G_11 (the paper's Table 2/3 car) as % of max
|G_11| over the validation band (:func:`gqcar.validation.g_ii_error`).  Prints a table
and writes the JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import gqcar
from gqcar.identify import fit_step_tests
from gqcar.reference import fox_like
from gqcar.steptests import StepTests
from gqcar.validation import g_ii_error

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "data"


def body_errors(poles: np.ndarray, vehicle) -> tuple[float, float]:
    """Worst relative error (sigma, omega) over the three body modes, nearest pole."""
    p = np.asarray(poles, complex)
    p = p[(p.imag > 0) & (p.real < 0)]
    es, ew = [], []
    for m in vehicle.modes()[:3]:
        q = p[int(np.argmin(np.abs(p - m.eigenvalue)))]
        es.append(abs(-q.real / m.sigma_per_s - 1))
        ew.append(abs(q.imag / m.omega_rad_s - 1))
    return 100 * max(es), 100 * max(ew)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(HERE / "results_residues.json"))
    args = ap.parse_args()
    from gqcar.io.car_toml import read_car

    vehicle = fox_like()
    car = read_car(Path(gqcar.__file__).parent / "data" / "paper.toml")
    rows = []
    for name in ("fox", "fox-rig", "fox-hydraulic"):
        full = gqcar.read_step_tests([DATA / name])
        for subset, tests in (("4 tests", full), ("FL+RL", StepTests((full["FL"], full["RL"])))):
            for residues in ("rank_one", "free"):
                t0 = time.perf_counter()
                ident = fit_step_tests(tests, residues=residues)
                wall = time.perf_counter() - t0
                es, ew = body_errors(ident.fit.poles, vehicle)
                g = 100 * g_ii_error(ident.model, vehicle, car)
                rows.append(
                    dict(
                        data=name,
                        tests=subset,
                        asked=residues,
                        fitted=ident.constraints["residues"],
                        j=ident.fit.n_pairs,
                        sigma_pct=es,
                        omega_pct=ew,
                        g11_pct=g,
                        time_s=wall,
                    )
                )
                print(
                    f"{name:<14} {subset:<8} {residues:<9} -> {rows[-1]['fitted']:<9} "
                    f"j={ident.fit.n_pairs} sigma {es:.2g} % omega {ew:.2g} % "
                    f"G11 {g:.3g} % ({wall:.1f} s)",
                    flush=True,
                )
    Path(args.output).write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
