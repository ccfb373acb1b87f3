"""How well do step-force tests determine G_11 in the wheel-hop band?

The step tests excite the *body* (force at B_i, wheels not attached: the
unsprung masses enter only later, through the chain of eq. 19-25).  Around the
wheel hop (8-16 Hz) the body's receptance is small, so whatever the fit gets
wrong there goes straight into G.  This script measures, on the reference
vehicle (:func:`gqcar.reference.fox_like`), the error of G_11 against the exact
full-car G_11 as a function of

* the number of pairs j (fixed, with x(0) = x'(0) = 0; and "auto"),
* the noise on the displacements (Gaussian, mm, at 1 kN),
* the sampling interval T,

plus the two bundled data sets ``data/fox`` and ``data/fox-rig``.

Errors (in %): ``band`` = max|G - G_exact| / max|G_exact| over 0.1-25 Hz;
``body`` / ``hop`` = the same normalised by the band's own peak in 0.5-4 Hz /
8-16 Hz (:mod:`gqcar.validation`).  ``full`` is the full-order chain (what the
fit gives), ``red6`` the 6th-order MatchDC reduction.

Usage: ``python benchmarks/hop_band_study.py [--quick]``; prints a markdown table
and writes ``benchmarks/results_hop_band.json``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent


def noisy(tests, noise_mm: float, seed: int = 0):
    from gqcar.steptests import StepTests

    if noise_mm == 0:
        return tests
    rng = np.random.default_rng(seed)
    out = []
    for t in tests:
        y = t.displacement_m + rng.normal(0.0, noise_mm * 1e-3, t.displacement_m.shape)
        y[:, 0] = t.displacement_m[:, 0]  # the t = 0 sample is the offset reference
        out.append(dataclasses.replace(t, displacement_m=y))
    return StepTests(tuple(out))


def evaluate(label, tests, n_pairs, ref, car, constraints=True):
    from gqcar.build import build, frequency_domain_g_ii
    from gqcar.identify import fit_step_tests
    from gqcar.validation import compare_build, errors, frequency_grid

    t0 = time.perf_counter()
    ident = fit_step_tests(tests, n_pairs, constraints=constraints)
    fit_s = time.perf_counter() - t0
    f = frequency_grid()
    exact = ref.ground_to_body(2j * np.pi * f, car)[:, 0, 0]
    dc_ex = float(np.real(ref.ground_to_body(np.array([0.0]), car)[0, 0, 0]))
    hop_ex = ref.wheel_hop_hz(car, "FL")
    row = {"setting": label, "n_pairs": ident.model.n_pairs, "fit_s": round(fit_s, 1)}
    g = frequency_domain_g_ii(ident.model, car, f)
    dc = float(np.real(frequency_domain_g_ii(ident.model, car, [0.0])[0]))
    e = errors(f, g, exact, dc, dc_ex, None, hop_ex)
    row.update(
        full_band=e.max_rel_error,
        full_body=e.body_band_error,
        full_hop=e.hop_band_error,
        full_dc=e.dc_gain_rel_error,
    )
    try:
        c = compare_build(build(ident.model, car, order=6), ref)
        row.update(
            red6_band=c.reduced.max_rel_error,
            red6_hop=c.reduced.hop_band_error,
            red6_hop_hz_err=c.reduced.wheel_hop_rel_error,
        )
    except ValueError as err:
        row.update(red6_band=None, red6_hop=None, red6_hop_hz_err=None, note=str(err)[:60])
    return row


def pct(x):
    return "-" if x is None else f"{100 * x:.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer settings")
    args = ap.parse_args(argv)

    from gqcar.commands.demo import find_data, step_test_files
    from gqcar.io.car_toml import default_car_path, read_car
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.reference import fox_like

    ref = fox_like()
    car = read_car(default_car_path())
    base = ref.step_tests(dt_s=0.02, duration_s=1.5, force_N=1000.0)
    rows = []

    def add(*a, **k):
        r = evaluate(*a, **k)
        rows.append(r)
        print(
            f"  {r['setting']}: j={r['n_pairs']} full hop {pct(r['full_hop'])}% ({r['fit_s']} s)",
            flush=True,
        )

    for name in ("fox", "fox-rig"):
        d = find_data(name)
        if d is not None:
            add(f"data/{name}, auto", read_step_tests(step_test_files(d)), "auto", ref, car)
    pairs = (3, 4, 5, 6) if args.quick else (3, 4, 5, 6, 7)
    for j in pairs:
        add(f"T=0.02, noise 0, j={j}", base, j, ref, car)
    add("T=0.02, noise 0, j=3, no constraints", base, 3, ref, car, constraints=False)
    for nz in (0.01,) if args.quick else (0.001, 0.01, 0.05):
        add(f"T=0.02, noise {nz} mm, j=5", noisy(base, nz), 5, ref, car)
    for T in (0.005,) if args.quick else (0.01, 0.005):
        add(f"T={T}, noise 0, j=5", ref.step_tests(dt_s=T, duration_s=1.5), 5, ref, car)
    add(
        "T=0.005, noise 0.01 mm, j=5",
        noisy(ref.step_tests(dt_s=0.005, duration_s=1.5), 0.01),
        5,
        ref,
        car,
    )

    print(
        "\n| setting | j | full: 0.1-25 Hz | full: 0.5-4 Hz | full: 8-16 Hz | full: DC "
        "| G_red(6): 0.1-25 Hz | G_red(6): 8-16 Hz | G_red(6): hop freq |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['setting']} | {r['n_pairs']} | {pct(r['full_band'])}% | "
            f"{pct(r['full_body'])}% | {pct(r['full_hop'])}% | {pct(r['full_dc'])}% | "
            f"{pct(r['red6_band'])}% | {pct(r['red6_hop'])}% | {pct(r['red6_hop_hz_err'])}% |"
        )
    (HERE / "results_hop_band.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {HERE / 'results_hop_band.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
