"""Monte-Carlo check of the linearised standard errors of :mod:`gqcar.uncertainty`.

On the reference vehicle (:func:`gqcar.reference.fox_like`: its four step tests, 50 Hz,
1.5 s, every mode of the vehicle in the response) with white displacement noise, the
fit + build is repeated over ``--draws`` noise draws; the spread of |G_11| at the hop
(full order), of the full-order wheel hop and of the hop of G_red (the build's default
reduction) is compared with the standard errors that :func:`gqcar.uncertainty.propagate`
predicts from *one* noisy fit (draw 0: what a user has).

Each draw is refitted by the real fit: ``--refit start`` (default) runs the LM solve of
:func:`expfit.fit` with the user's fit's constraints and ties from the noise-free fit's
poles; ``--refit scratch`` runs :func:`gqcar.identify.fit_step_tests` from its own
Appendix-B start (slower; a draw that converges to another minimum shows as an outlier,
and the spread is then no longer the local one the linearisation describes).

Statistics: the standard deviation of N draws has a relative standard error of about
``1/sqrt(2N)`` (5 % at N = 200), so a ratio predicted/MC within 0.75-1.25 is a test with
a margin of five standard errors.  The robust spread (1.4826 x median absolute
deviation) is printed beside the standard deviation: the two differ when a few draws
land elsewhere.

    python benchmarks/bench_uncertainty.py --draws 200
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
    ap.add_argument("--refit", choices=("start", "scratch"), default="start")
    ap.add_argument("--plain", action="store_true", help="plain balanced reduction")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("-o", "--output", default=None)
    args = ap.parse_args(argv)

    import expfit
    from gqcar import uncertainty as U
    from gqcar.build import DEFAULT_REDUCTION_BAND_HZ, build
    from gqcar.chain import ground_to_body
    from gqcar.identify import fit_step_tests
    from gqcar.modal import ModalModel
    from gqcar.params import paper_baseline
    from gqcar.reference import fox_like, with_noise

    band = None if args.plain else DEFAULT_REDUCTION_BAND_HZ
    veh = fox_like()
    car = paper_baseline()
    clean = veh.step_tests(dt_s=args.dt, duration_s=args.duration)
    noise = args.noise_mm * 1e-3
    t0 = time.time()
    start = fit_step_tests(clean, args.pairs).fit
    user = fit_step_tests(with_noise(clean, displacement_noise_m=noise, seed=args.seed), args.pairs)
    # the user fit's model (ties, static term, residue model and its points) as expfit options
    c = user.fit.constraints
    keys = ("static_term", "zero_initial_velocity", "tie_groups", "residues", "points")
    opts = {k: c[k] for k in keys if k in c}
    f_hop = veh.wheel_hop_hz(car, "FL")
    grid = np.array([f_hop])
    cov = U.model_covariance(user)
    u = U.propagate(user.model, cov, car, "FL", grid, order=6, band_hz=band)
    pred = [
        float(u.G_abs_std[0]),
        float(u.wheel_hop_full.frequency_hz_std),
        float("nan") if u.wheel_hop is None else float(u.wheel_hop.frequency_hz_std),
    ]
    t = next(iter(clean)).time_s
    p_ref = 2 * np.pi * u.wheel_hop_full.frequency_hz
    rows, failures = [], []
    for d in range(1, args.draws + 1):
        tests = with_noise(clean, displacement_noise_m=noise, seed=args.seed + d)
        try:
            if args.refit == "scratch":
                model = fit_step_tests(tests, args.pairs).model
            else:
                Y = np.concatenate([np.asarray(g.receptance_m_per_N, float) for g in tests])
                fit = expfit.fit(
                    t,
                    Y,
                    n_pairs=args.pairs,
                    initial=(start.sigma, start.omega),
                    residual_pairs=expfit.ResidualPairs.ADMIT,
                    **opts,
                )
                model = ModalModel(
                    sigma=np.asarray(fit.sigma),
                    omega=np.asarray(fit.omega),
                    residues_m_per_N=np.asarray(fit.residues).reshape(4, 4, -1),
                    static_compliance_m_per_N=np.asarray(fit.static).reshape(4, 4),
                )
            r = build(model, car, band_hz=band)
        except ValueError as err:  # a fit whose G is unstable: counted, not used
            failures.append(f"draw {d}: {' '.join(str(err).split())}")
            continue
        G = ground_to_body(model, car)
        lam = np.linalg.eigvals(G.A)
        lam = lam[lam.imag > 0]
        hop_full = abs(lam[np.argmin(np.abs(np.abs(lam) - p_ref))]) / (2 * np.pi)
        g = abs(G.frequency_response(2j * np.pi * grid)[0, 0, 0])
        rows.append([g, hop_full, r.wheel_hop_hz])
        if d % 20 == 0:
            print(f"draw {d}: {time.time() - t0:.0f} s", flush=True)
    rows = np.array(rows)
    sd = rows.std(axis=0, ddof=1)
    mad = 1.4826 * np.median(np.abs(rows - np.median(rows, axis=0)), axis=0)
    names = ["abs_G11_at_hop", "wheel_hop_full_hz", "wheel_hop_red_hz"]

    def named(x):
        return dict(zip(names, [float(v) for v in x], strict=True))

    out = {
        "settings": vars(args),
        "band_hz": band,
        "hop_frequency_hz": f_hop,
        "n_draws": int(rows.shape[0]),
        "mean": named(rows.mean(axis=0)),
        "mc_std": named(sd),
        "mc_robust_std": named(mad),
        "predicted_std": named(pred),
        "ratio_predicted_over_mc": named(np.array(pred) / sd),
        "ratio_predicted_over_robust": named(np.array(pred) / mad),
        "relative_se_of_mc_std": 1.0 / np.sqrt(2 * rows.shape[0]),
        "uncertainty_flags": sorted(f.name for f in u.flags),
        "failures": failures,
        "seconds": time.time() - t0,
    }
    print(json.dumps(out, indent=2))
    if args.output:
        Path(args.output).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
