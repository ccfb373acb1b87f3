"""Monte-Carlo check of the linearised standard errors of :mod:`gqcar.uncertainty`.

On the reference vehicle (:func:`gqcar.reference.fox_like`, its step tests with
white displacement noise) the fit + build is repeated over ``--draws`` noise
draws; the spread of |G_11| at the hop frequency (full order) and of the wheel
hop (from G_red and from the full-order G) is compared with the standard error
that :func:`gqcar.uncertainty.propagate` predicts from one fit (the median over
the draws of the per-draw prediction, as a user sees it).

Statistics: the standard deviation of N draws has a relative standard error of
about ``1/sqrt(2N)`` (5 % at N = 200), so a ratio predicted/MC within 0.75-1.25
is a test with a margin of five standard errors.

    python benchmarks/bench_uncertainty.py --draws 200 --pairs 4 --noise-mm 0.05
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--noise-mm", type=float, default=0.05)
    ap.add_argument("--dt", type=float, default=0.02)
    ap.add_argument("--duration", type=float, default=1.5)
    ap.add_argument("--half", action="store_true", help="FL and RL tests only")
    ap.add_argument("--predict-every", type=int, default=20)
    ap.add_argument(
        "--no-static", action="store_true", help="fit without the residual compliance (x(0) = 0)"
    )
    ap.add_argument("-o", "--output", default=None)
    args = ap.parse_args(argv)

    from gqcar import uncertainty as U
    from gqcar.build import build
    from gqcar.identify import fit_step_tests
    from gqcar.params import paper_baseline
    from gqcar.reference import fox_like, with_noise

    veh = fox_like()
    car = paper_baseline()
    corners = ("FL", "RL") if args.half else ("FL", "FR", "RL", "RR")
    clean = veh.step_tests(dt_s=args.dt, duration_s=args.duration, corners=corners)
    f_hop = veh.wheel_hop_hz(car, "FL")
    grid = np.array([f_hop])
    rows, preds, failures, flags = [], [], [], set()
    t0 = time.time()
    for d in range(args.draws):
        tests = with_noise(clean, displacement_noise_m=args.noise_mm * 1e-3, seed=1000 + d)
        try:
            opts = {"static_term": False} if args.no_static else {}
            idf = fit_step_tests(tests, args.pairs, **opts)
            r = build(idf.model, car)
        except ValueError as err:  # a fit whose G is unstable: counted, not used
            failures.append(f"draw {d}: {err}")
            continue
        u = None
        if d % args.predict_every == 0:
            mc = U.model_covariance(idf)
            u = U.propagate(idf.model, mc, car, "FL", grid, order=6)
            hop = u.wheel_hop.frequency_hz_std if u.wheel_hop is not None else np.nan
            preds.append([u.G_abs_std[0], hop, u.wheel_hop_full.frequency_hz_std])
            flags.update(f.name for f in u.flags)
        g = U.propagate(
            idf.model, np.zeros((U.ModelLayout(args.pairs).size,) * 2), car, "FL", grid, order=None
        )
        rows.append([g.G_abs[0], r.wheel_hop_hz, g.wheel_hop_full.frequency_hz])
        if d % 20 == 0:
            print(f"draw {d}: {time.time() - t0:.0f} s", flush=True)
    rows = np.array(rows)
    preds = np.array(preds)
    mc_std = rows.std(axis=0, ddof=1)
    pred = np.nanmedian(preds, axis=0)
    names = ["abs_G11_at_hop", "wheel_hop_red_hz", "wheel_hop_full_hz"]
    out = {
        "settings": vars(args),
        "hop_frequency_hz": f_hop,
        "n_draws": int(rows.shape[0]),
        "mean": dict(zip(names, rows.mean(axis=0).tolist(), strict=True)),
        "mc_std": dict(zip(names, mc_std.tolist(), strict=True)),
        "predicted_std_median": dict(zip(names, pred.tolist(), strict=True)),
        "ratio_predicted_over_mc": dict(zip(names, (pred / mc_std).tolist(), strict=True)),
        "relative_se_of_mc_std": 1.0 / np.sqrt(2 * rows.shape[0]),
        "failures": failures,
        "flags_raised": sorted(flags),
        "seconds": time.time() - t0,
    }
    print(json.dumps(out, indent=2))
    if args.output:
        Path(args.output).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
