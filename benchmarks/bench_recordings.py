"""Before/after table of the fit on rig-like recordings (data/README.md, "Rig recordings").

    .venv/bin/python benchmarks/bench_recordings.py [-o benchmarks/results_recordings.json]

Recordings: :data:`gqcar.validation.RECORDINGS` (the reference vehicle under a
non-ideal force: rise 5-30 ms, overshoot 0-10 %, sag 0-5 %, force noise 0.3 %,
displacement noise 0.01 mm, 100-500 Hz) and the ideal-step data/fox
setting.  Per recording, four fits:

* ``before``: the previous default -- every force taken as an ideal step of its
  nominal size, x(0) = x'(0) = 0, automatic order (``input="step",
  zero_initial_displacement=True, zero_initial_velocity=True``; the previous
  reader rejected most of these recordings outright, "force not constant");
* ``after``: today's default (measured force with the settled part's trend line,
  residual compliance, x'(0) free, residual pairs admitted by the automatic order);
* ``after, force samples``: the same with every recorded force sample fed to the
  fit (``settled_force="samples"``: the load cell's noise enters the regressor);
* ``after x'(0)=0``: today's default with x'(0) = 0 (the measured case for the
  default of ``zero_initial_velocity``);
* ``after FL+RL``: today's default on the FL and RL tests only (section 9).

Columns: worst relative error of sigma and of omega over the three body modes (%),
and ``G_11``: max |G_model - G_exact| / max |G_exact| over 0.1-25 Hz of the
full-order G_11 (Table 2/3 car) by the pointwise chain (%), and the order j.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gqcar.identify import fit_step_tests
from gqcar.params import paper_baseline
from gqcar.reference import fox_like
from gqcar.steptests import StepTests
from gqcar.validation import RECORDINGS, body_mode_errors, g_ii_error

HERE = Path(__file__).resolve().parent
SETTINGS = {
    "before": dict(input="step", zero_initial_displacement=True, zero_initial_velocity=True),
    "after": dict(),
    "after, force samples": dict(settled_force="samples"),
    "after x'(0)=0": dict(zero_initial_velocity=True),
    "after FL+RL": dict(),
}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default=str(HERE / "results_recordings.json"))
    ap.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated subset")
    ap.add_argument(
        "--only", type=int, default=None, help="one recording (0 = fox, 1.. = RECORDINGS)"
    )
    ap.add_argument(
        "--merge", action="store_true", help="keep the other recordings' rows of the output file"
    )
    args = ap.parse_args(argv)
    # "" runs nothing: with --merge, rewrites the table from the output file
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    ref = fox_like()
    car = paper_baseline()
    recs = {"fox T=0.02 ideal step": ref.step_tests(dt_s=0.02, duration_s=1.5)}
    for r in RECORDINGS:
        recs[r.name] = r.tests(ref)
    if args.only is not None:
        recs = dict([list(recs.items())[args.only]])
    rows = []
    for name, tests in recs.items():
        for setting in settings:
            data = StepTests((tests["FL"], tests["RL"])) if "FL+RL" in setting else tests
            t0 = time.perf_counter()
            ident = fit_step_tests(data, **SETTINGS[setting])
            wall = time.perf_counter() - t0
            e = np.abs(body_mode_errors(ident.fit.poles, ref))
            g = g_ii_error(ident.model, ref, car)
            rows.append(
                {
                    "recording": name,
                    "setting": setting,
                    "j": ident.fit.n_pairs,
                    "sigma_err": float(e[:, 0].max()),
                    "omega_err": float(e[:, 1].max()),
                    "g11_err": g,
                    "time_s": wall,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    out = Path(args.output)
    if args.merge and out.exists():
        done = {(r["recording"], r["setting"]) for r in rows}
        old = json.loads(out.read_text())["rows"]
        rows = [r for r in old if (r["recording"], r["setting"]) not in done] + rows
        names = ["fox T=0.02 ideal step", *(r.name for r in RECORDINGS)]
        rows.sort(key=lambda r: (names.index(r["recording"]), list(SETTINGS).index(r["setting"])))
    lines = [
        "| recording | setting | j | body sigma | body omega | G_11 (0.1-25 Hz) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['recording']} | {r['setting']} | {r['j']} | {100 * r['sigma_err']:.2g} % "
            f"| {100 * r['omega_err']:.2g} % | {100 * r['g11_err']:.3g} % |"
        )
    table = "\n".join(lines)
    print(table)
    out.write_text(json.dumps({"rows": rows, "table": table}, indent=1) + "\n")
    return {"rows": rows, "table": table}


if __name__ == "__main__":
    main()
