"""Where inside the first interval a rise that the samples do not resolve is placed.

    .venv/bin/python benchmarks/bench_first_interval.py [-o benchmarks/results_first_interval.json]

A force that passes from under 10 % to over 90 % of its step between the step instant
and the next sample (a 3-7 ms actuator at 100 Hz) is not timed by its samples: the
receptance errs by about ``omega d`` for a centroid error ``d`` (see
:data:`gqcar.steptests.FIRST_INTERVAL_RISE_FRACTION`).  This runs the default fit on the
100 Hz recording of :data:`gqcar.validation.RECORDINGS` (sag 5 %, force noise 0.3 %,
displacement noise 0.01 mm, seed 1) under second-order actuators of 3, 5 and 7 ms rise
and 0, 5 and 10 % overshoot, with the rise placed at the fraction ``c / dt`` given in
``--fractions`` (0.5 is the plain first-order hold), and prints the worst body-mode
error (sigma or omega, %) and the G_11 error (% of max|G|, 0.1-25 Hz, Table 2/3 car)
against the reference vehicle's exact values.  The fraction with the smallest worst
G_11 error over the grid is the default.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import gqcar.steptests as steptests
from gqcar.identify import fit_step_tests
from gqcar.params import paper_baseline
from gqcar.reference import fox_like
from gqcar.validation import RECORDINGS, body_mode_errors, g_ii_error

HERE = Path(__file__).resolve().parent
RISES_S = (0.003, 0.005, 0.007)
OVERSHOOTS = (0.0, 0.05, 0.10)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(HERE / "results_first_interval.json"))
    ap.add_argument("--fractions", default="0.5,0.25,0.3333333333333333,0.375")
    args = ap.parse_args(argv)
    fractions = [float(f) for f in args.fractions.split(",")]
    ref, car = fox_like(), paper_baseline()
    default = steptests.FIRST_INTERVAL_RISE_FRACTION
    rows = []
    t0 = time.perf_counter()
    try:
        for rise in RISES_S:
            for overshoot in OVERSHOOTS:
                rec = dataclasses.replace(RECORDINGS[0], rise_time_s=rise, overshoot=overshoot)
                tests = rec.tests(ref)
                assert all(t.rises_in_first_interval for t in tests), (rise, overshoot)
                row = {"rise_ms": 1e3 * rise, "overshoot_pct": 100 * overshoot, "by_fraction": {}}
                for frac in fractions:
                    steptests.FIRST_INTERVAL_RISE_FRACTION = frac
                    ident = fit_step_tests(tests)
                    body = float(np.max(np.abs(body_mode_errors(ident.fit.poles, ref))))
                    row["by_fraction"][f"{frac:.4g}"] = {
                        "body_pct": 100 * body,
                        "g11_pct": 100 * g_ii_error(ident.model, ref, car),
                        "n_pairs": ident.fit.n_pairs,
                    }
                rows.append(row)
                print(row, flush=True)
    finally:
        steptests.FIRST_INTERVAL_RISE_FRACTION = default
    worst = {k: max(r["by_fraction"][k]["g11_pct"] for r in rows) for k in rows[0]["by_fraction"]}
    out = {
        "command": "python benchmarks/bench_first_interval.py",
        "recording": RECORDINGS[0].name,
        "default_fraction": default,
        "rows": rows,
        "worst_g11_pct": worst,
        "wall_s": time.perf_counter() - t0,
    }
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    keys = list(worst)
    print("\n| rise ms | overshoot % | " + " | ".join(f"c = {k} dt" for k in keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for r in rows:
        cells = [
            f"{r['by_fraction'][k]['g11_pct']:.2f} ({r['by_fraction'][k]['body_pct']:.3f})"
            for k in keys
        ]
        print(f"| {r['rise_ms']:.0f} | {r['overshoot_pct']:.0f} | " + " | ".join(cells) + " |")
    print("| worst G_11 | | " + " | ".join(f"**{worst[k]:.2f}**" for k in keys) + " |")
    return out


if __name__ == "__main__":
    main()
