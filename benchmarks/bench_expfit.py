"""Benchmark: expfit's shared-pole fit (issue 2, item 9).

Three parts, all on synthetic step responses built like the paper's Table 1
(j = 3: sigma = 1.559, 3.079, 5.909 1/s; omega = 12.365, 17.257, 16.659 rad/s),
random coefficient rows (seeded) scaled to ~1e-5 m/N, plus white noise of
1e-3 times the data RMS:

1. **16 channels x 76 samples (T = 0.02 s), j = 3**, from the Appendix B start
   ``expfit.initial_estimate(t, Y, 3)``: compile time of ``expfit.fit(...,
   initial=(sigma0, omega0))`` (first call minus the steady-state median),
   time per fit after compilation (median over fresh noise draws, same shapes,
   so no recompile), iterations and residual / Jacobian evaluations
   (``FitResult.solver``).  Side by side, in the same run, from the same start
   on the same draws: ``scipy.optimize.minimize(method="Nelder-Mead")`` on the
   same jitted projected objective ``expfit.projection.cost(x, problem)`` in
   the same unconstrained parametrisation ``x = from_physical(sigma, omega)``.
   Then the whole call ``expfit.fit(t, Y, 3)`` (estimate included; issue 14,
   target 4: at most 2 ms) on 300 further fresh draws (100 with ``--quick``):
   median and best time per call, with the load average.

   Nelder-Mead tolerances: Matlab ``fminsearch`` defaults (the paper's
   recipe), ``xatol = 1e-4`` on x and ``fatol = 1e-4`` on the *scaled* cost
   (data divided by their RMS, so the cost is 0.5 * sum of squared residuals
   in units of the data RMS; at 1e-3 relative noise and 16 x 76 samples the
   optimum is ~6e-4 there), max 200 * 6 iterations / evaluations as in
   fminsearch.  Because fatol is absolute, it is loose compared with the
   optimum, so a second Nelder-Mead row ("tight", xatol = 1e-8, fatol = 1e-10 *
   the LM optimum, 20000 evaluations) shows what reaching the LM optimum costs.
   Both rows report their final cost relative to LM's on the same draw.

2. **Scaling**: channels x samples x pairs from (16, 76, 3) to (256, 10000, 10);
   each case runs in a fresh subprocess so that its compile time is not hidden
   by the jit cache.  Records longer than 76 samples keep the modes inside the
   band and visible: both the record length and the sample rate grow as
   sqrt(n / 76) (n = 10000: 17.2 s at T = 1.7 ms).  Pairs beyond Table 1's
   three are added at higher frequencies (25..88 rad/s).  Every case runs
   twice, by the default Kaufman route and by ``LevenbergMarquardt(jacobian=
   "full")`` (forward-mode Jacobian of the projected residual, the route before
   issue 14), each in its own process, and the table shows both times and their
   ratio.  ``--skip-largest`` skips the largest case.

3. **Batched refit throughput**: ``expfit.refit_batch(previous, t, Ys)`` with
   Ys (D, 16, 76), D = 10, 100 and 1000 (each dataset: poles moved by 1 % at random,
   fresh coefficients and noise); datasets per second of the second call (the
   first compiles), per wall and per CPU second.  Each D runs in a subprocess
   with a timeout, because D = 100 has been seen to hang; on a timeout it is
   retried in chunks of 25.

Usage: ``python benchmarks/bench_expfit.py [--quick] [--skip-largest] [--skip-refit]``;
``--only PART`` (paper, scaling, refit) with ``--cases MxNxJ,...`` or
``--datasets D,...`` reruns a part and updates its entries in the results file.
Prints markdown tables and writes ``benchmarks/results_expfit.json``.
"""

from __future__ import annotations

import os

# Small dense matrices: multi-threaded BLAS only adds synchronisation on a
# loaded 2-core machine.  Set before numpy / jax are imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent

SIGMA3 = [1.559, 3.079, 5.909]
OMEGA3 = [12.365, 17.257, 16.659]
EXTRA = [(2.5, 25.0), (4.0, 33.0), (3.0, 41.0), (5.0, 52.0), (6.0, 63.0), (4.5, 75.0), (7.0, 88.0)]
DATA_SCALE = 1e-5  # m/N
NOISE = 1e-3  # relative to the data RMS
T_PAPER = 0.02
N_PAPER = 76


def poles(j: int) -> tuple[np.ndarray, np.ndarray]:
    sig = SIGMA3 + [s for s, _ in EXTRA]
    om = OMEGA3 + [w for _, w in EXTRA]
    if j > len(sig):
        raise ValueError(f"at most {len(sig)} pairs")
    return np.array(sig[:j]), np.array(om[:j])


def grid(n: int) -> np.ndarray:
    step = T_PAPER * np.sqrt(N_PAPER / n) if n > N_PAPER else T_PAPER
    return np.arange(n) * step


def clean(t, sigma, omega, m, rng) -> np.ndarray:
    R = rng.normal(size=(m, 2 * sigma.size + 1))
    y = R[:, :1] * np.ones_like(t)
    for k, (s, w) in enumerate(zip(sigma, omega, strict=True)):
        e = np.exp(-s * t)
        y = y + e * (R[:, 1 + 2 * k, None] * np.sin(w * t) + R[:, 2 + 2 * k, None] * np.cos(w * t))
    return DATA_SCALE * y


def noisy(Y0, rng) -> np.ndarray:
    return Y0 + NOISE * np.sqrt(np.mean(Y0**2)) * rng.normal(size=Y0.shape)


def rel_err(sigma, omega, sigma_true, omega_true) -> float:
    o = np.argsort(omega_true)
    est = np.concatenate([np.asarray(sigma), np.asarray(omega)])
    true = np.concatenate([sigma_true[o], omega_true[o]])
    return float(np.max(np.abs(est - true) / true))


# ---------------------------------------------------------------------------
# 1. 16 x 76, j = 3: LM vs Nelder-Mead


def paper_case(repeats: int, nm_repeats: int, whole_repeats: int = 300, seed: int = 0) -> dict:
    import jax
    import jax.numpy as jnp
    import scipy.optimize

    import expfit
    from expfit.problem import build_problem
    from expfit.projection import cost, from_physical, to_physical

    rng = np.random.default_rng(seed)
    t = grid(N_PAPER)
    s_true, w_true = poles(3)
    Y0 = clean(t, s_true, w_true, 16, rng)
    draws = [noisy(Y0, rng) for _ in range(repeats + 1)]

    # Appendix B start per draw (timed, not part of the fit time).
    starts, est_times = [], []
    for Y in draws:
        t0 = time.perf_counter()
        est = expfit.initial_estimate(t, Y, 3)
        est_times.append(time.perf_counter() - t0)
        starts.append((np.asarray(est.sigma), np.asarray(est.omega)))

    # LM: first call compiles, for each route.  The reference route (forward-mode
    # Jacobian of the projected residual, QR of the whole Jacobian) runs on the same
    # draws from the same starts, alternating with the default route call by call so
    # that a varying machine load affects both alike.
    full_solver = expfit.LevenbergMarquardt(jacobian="full")
    t0 = time.perf_counter()
    first = expfit.fit(t, draws[0], 3, initial=starts[0])
    first_s = time.perf_counter() - t0
    expfit.fit(t, draws[0], 3, initial=starts[0], solver=full_solver)  # compile
    lm_times, lm, full_times, route_diff = [], [], [], []
    for Y, st in zip(draws[1:], starts[1:], strict=True):
        t0 = time.perf_counter()
        f = expfit.fit(t, Y, 3, initial=st)
        lm_times.append(time.perf_counter() - t0)
        lm.append(f)
        t0 = time.perf_counter()
        g = expfit.fit(t, Y, 3, initial=st, solver=full_solver)
        full_times.append(time.perf_counter() - t0)
        route_diff.append(rel_err(f.sigma, f.omega, g.sigma, g.omega))
    lm_med = float(np.median(lm_times))
    full_med = float(np.median(full_times))

    # The whole call of issue 14's target 4, estimate included: expfit.fit(t, Y, 3) on
    # fresh draws (the estimate's factor cache, keyed by the data, never hits), from
    # its own generator so that the draws above are those of earlier versions.
    whole_rng = np.random.default_rng(seed + 1000)
    whole_draws = [noisy(Y0, whole_rng) for _ in range(whole_repeats + 1)]
    expfit.fit(t, whole_draws[0], 3)
    whole_times = []
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    for Y in whole_draws[1:]:
        t0 = time.perf_counter()
        expfit.fit(t, Y, 3)
        whole_times.append(time.perf_counter() - t0)

    nm_rows = {}
    with expfit.numerics():
        cost_jit = jax.jit(cost)
        # the model of expfit.fit(t, Y, 3): ideal step with a static term (eq. 1)
        problems = [build_problem([(t, Y)], 3, static_term=True) for Y in draws[1:]]
        x0s = [
            from_physical(jnp.asarray(s), jnp.asarray(w), p.omega_max, p.sigma_max * p.omega_max)
            for p, (s, w) in zip(problems, starts[1:], strict=True)
        ]
        float(cost_jit(x0s[0], problems[0]))  # compile
        # Cost per evaluation through scipy's call path (numpy in, float out).
        xs = np.asarray(x0s[0])
        n_eval = 2000
        t0 = time.perf_counter()
        for _ in range(n_eval):
            float(cost_jit(xs, problems[0]))
        eval_s = (time.perf_counter() - t0) / n_eval

        variants = {
            "fminsearch defaults": dict(xatol=1e-4, fatol=1e-4, maxiter=1200, maxfev=1200),
            "tight": None,  # set per draw from the LM optimum
        }
        for name, opts in variants.items():
            times, nfev, nit, ratio, err, hit_cap = [], [], [], [], [], []
            for i in range(nm_repeats):
                p, x0, f = problems[i], np.asarray(x0s[i]), lm[i]
                lm_scaled = f.cost / p.y_scale**2
                o = opts or dict(xatol=1e-8, fatol=1e-10 * lm_scaled, maxiter=20000, maxfev=20000)

                def fun(x, p=p):
                    return float(cost_jit(x, p))

                t0 = time.perf_counter()
                res = scipy.optimize.minimize(fun, x0, method="Nelder-Mead", options=o)
                times.append(time.perf_counter() - t0)
                nfev.append(int(res.nfev))
                nit.append(int(res.nit))
                hit_cap.append(not res.success)
                ratio.append(float(res.fun) / lm_scaled)
                s, w = (
                    np.asarray(a)
                    for a in to_physical(jnp.asarray(res.x), p.omega_max, p.sigma_max * p.omega_max)
                )
                o_ = np.argsort(w)
                ref = np.concatenate([f.sigma, f.omega])
                err.append(float(np.max(np.abs(np.concatenate([s[o_], w[o_]]) - ref) / ref)))
            nm_rows[name] = dict(
                options=o if opts is None else opts,
                repeats=nm_repeats,
                median_s=float(np.median(times)),
                nfev_median=float(np.median(nfev)),
                nit_median=float(np.median(nit)),
                not_converged=int(sum(hit_cap)),
                cost_over_lm_median=float(np.median(ratio)),
                cost_over_lm_max=float(np.max(ratio)),
                max_rel_param_diff_vs_lm_median=float(np.median(err)),
                speedup_lm=float(np.median(times)) / lm_med,
            )
        # LM solver alone (the jitted while loop, no validation / covariance /
        # statistics), the like-for-like counterpart of the Nelder-Mead rows.
        from expfit.fixed_order import solve

        lm_opts = expfit.LevenbergMarquardt()
        solve(x0s[0], problems[0], lm_opts).x.block_until_ready()
        solve_times = []
        for pr, x0 in zip(problems, x0s, strict=True):
            t0 = time.perf_counter()
            solve(x0, pr, lm_opts).x.block_until_ready()
            solve_times.append(time.perf_counter() - t0)
        solve_med = float(np.median(solve_times))
        for r in nm_rows.values():
            r["speedup_lm_solver_only"] = r["median_s"] / solve_med
        nm_rows["tight"]["options"] = "xatol=1e-8, fatol=1e-10*LM cost, maxiter=maxfev=20000"

    its = [f.solver["iterations"] for f in lm]
    nres = [f.solver["n_residual"] for f in lm]
    njac = [f.solver["n_jacobian"] for f in lm]
    return dict(
        channels=16,
        samples=N_PAPER,
        pairs=3,
        repeats=repeats,
        estimate_median_s=float(np.median(est_times)),
        estimate_max_rel_err=float(np.median([rel_err(s, w, s_true, w_true) for s, w in starts])),
        lm_compile_s=first_s - lm_med,
        lm_first_call_s=first_s,
        lm_median_s=lm_med,
        lm_min_s=float(np.min(lm_times)),
        whole_call_repeats=whole_repeats,
        whole_call_median_s=float(np.median(whole_times)),
        whole_call_min_s=float(np.min(whole_times)),
        whole_call_load_1min=load,
        full_route_median_s=full_med,
        full_route_min_s=float(np.min(full_times)),
        full_over_kaufman_median=full_med / lm_med,
        route_max_rel_diff_sigma_omega=float(np.max(route_diff)),
        lm_iterations_median=float(np.median(its)),
        lm_iterations_max=int(np.max(its)),
        lm_n_residual_median=float(np.median(nres)),
        lm_n_residual_max=int(np.max(nres)),
        lm_n_jacobian_median=float(np.median(njac)),
        lm_n_jacobian_max=int(np.max(njac)),
        lm_objective_evals_max=int(np.max(np.add(nres, njac))),
        lm_converged=int(sum(f.converged for f in lm)),
        lm_status=sorted({f.solver["message"] for f in lm}),
        lm_max_rel_err_vs_truth_median=float(
            np.median([rel_err(f.sigma, f.omega, s_true, w_true) for f in lm])
        ),
        lm_solver_only_median_s=solve_med,
        cost_eval_s=eval_s,
        nelder_mead=nm_rows,
        first_fit_warnings=list(first.warnings),
    )


# ---------------------------------------------------------------------------
# 2. scaling (one case per subprocess)


def scaling_case(m: int, n: int, j: int, repeats: int, jacobian: str, seed: int = 1) -> dict:
    import expfit

    solver = expfit.LevenbergMarquardt(jacobian=jacobian)

    rng = np.random.default_rng(seed)
    t = grid(n)
    s_true, w_true = poles(j)
    Y0 = clean(t, s_true, w_true, m, rng)
    draws = [noisy(Y0, rng) for _ in range(repeats + 1)]
    t0 = time.perf_counter()
    est = expfit.initial_estimate(t, draws[0], j)
    est_s = time.perf_counter() - t0
    start = (np.asarray(est.sigma), np.asarray(est.omega))
    found = int(start[0].size)
    if found < j:
        # What expfit.fit does itself without initial=: pad with starts spread
        # over the band (reported in the table).
        from expfit.fixed_order import complete_start

        omega_max = np.pi / float(t[1] - t[0])
        *start, _ = complete_start(start[0], start[1], j, omega_max)
        start = tuple(start)
    t0 = time.perf_counter()
    expfit.fit(t, draws[0], j, initial=start, solver=solver)
    first_s = time.perf_counter() - t0
    times, fits = [], []
    for Y in draws[1:]:
        t0 = time.perf_counter()
        fits.append(expfit.fit(t, Y, j, initial=start, solver=solver))
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    f = fits[-1]
    return dict(
        channels=m,
        samples=n,
        pairs=j,
        step_s=float(t[1] - t[0]),
        repeats=repeats,
        estimate_s=est_s,
        estimate_pairs_found=found,
        compile_s=first_s - med,
        first_call_s=first_s,
        median_s=med,
        iterations=int(f.solver["iterations"]),
        n_residual=int(f.solver["n_residual"]),
        n_jacobian=int(f.solver["n_jacobian"]),
        converged=bool(all(x.converged for x in fits)),
        max_rel_err_vs_truth=rel_err(f.sigma, f.omega, s_true, w_true),
        estimate_max_rel_err=rel_err(*start, s_true, w_true),
        jacobian=jacobian,
        sigma=f.sigma.tolist(),
        omega=f.omega.tolist(),
        # the first timed draw: the same data for both routes whatever the repeats
        sigma_first=fits[0].sigma.tolist(),
        omega_first=fits[0].omega.tolist(),
    )


# ---------------------------------------------------------------------------
# 3. batched refit (one D per subprocess)


def refit_case(D: int, chunk: int | None, lanes: int | None = None, seed: int = 2) -> dict:
    import importlib

    import expfit

    if lanes:  # the width of refit_batch's vmapped groups (a comparison of settings)
        importlib.import_module("expfit.refit").LM_LANES = lanes

    rng = np.random.default_rng(seed)
    t = grid(N_PAPER)
    s_true, w_true = poles(3)
    previous = expfit.fit(t, noisy(clean(t, s_true, w_true, 16, rng), rng), 3)
    Ys = np.stack(
        [
            noisy(
                clean(
                    t,
                    s_true * (1 + 0.01 * rng.normal(size=3)),
                    w_true * (1 + 0.01 * rng.normal(size=3)),
                    16,
                    rng,
                ),
                rng,
            )
            for _ in range(D)
        ]
    )
    size = chunk or D

    def run():
        out = [expfit.refit_batch(previous, t, Ys[a : a + size]) for a in range(0, D, size)]
        return (
            np.concatenate([b.steps for b in out]),
            np.concatenate([b.converged for b in out]),
        )

    t0 = time.perf_counter()
    run()
    first_s = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    steps, conv = run()
    second_s, second_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    return dict(
        datasets=D,
        chunk=size,
        lanes=expfit_refit_lanes(),
        first_call_s=first_s,
        compile_s=first_s - second_s,
        call_s=second_s,
        datasets_per_s=D / second_s,
        # CPU seconds of the process (one XLA thread): what a shared machine's load
        # does not inflate, unlike the wall time
        call_cpu_s=second_cpu_s,
        datasets_per_cpu_s=D / second_cpu_s,
        steps_median=float(np.median(steps)),
        steps_max=int(np.max(steps)),
        converged=int(conv.sum()),
    )


# ---------------------------------------------------------------------------
# subprocess plumbing


def in_subprocess(args: list[str], timeout: float) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *args]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return dict(timed_out=True, timeout_s=timeout)
    if p.returncode != 0:
        tail = p.stderr.strip().splitlines()
        return dict(error=tail[-1] if tail else f"rc {p.returncode}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["subprocess_wall_s"] = time.perf_counter() - t0
    return out


def worker(argv: list[str]) -> None:
    kind, *rest = argv
    if kind == "scaling":
        m, n, j, rep = map(int, rest[:4])
        out = scaling_case(m, n, j, rep, rest[4])
    elif kind == "refit":
        D, chunk, *lanes = map(int, rest)
        out = refit_case(D, chunk or None, *lanes)
    else:
        raise SystemExit(f"unknown worker {kind}")
    print(json.dumps(out))


def ms(x: float) -> str:
    return f"{1e3 * x:.3g}"


PARTS = ("paper", "scaling", "refit")
OLD_LM_LANES = 256
"""refit_batch's group width before it was measured (compared in the refit part)."""


def expfit_refit_lanes() -> int:
    import importlib

    return importlib.import_module("expfit.refit").LM_LANES


def _merge_scaling(old: list, new: list) -> list:
    """``old`` scaling rows with those of the cases in ``new`` replaced (others kept)."""

    def key(row):
        r = row.get("kaufman", row)
        return (r.get("channels"), r.get("samples"), r.get("pairs"))

    fresh = {key(r): r for r in new}
    out = [fresh.pop(key(r), r) for r in old]
    return out + list(fresh.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--skip-largest", action="store_true", help="skip 256 x 10000 x 10")
    ap.add_argument("--skip-refit", action="store_true", help="skip the batched refit part")
    ap.add_argument(
        "--only",
        choices=PARTS,
        action="append",
        help="run only this part (repeatable) and update its entries in an existing results file",
    )
    ap.add_argument("--only-paper", action="store_true", help="same as --only paper")
    ap.add_argument(
        "--cases",
        help="scaling cases to run, e.g. 256x2000x10,256x10000x10 (their rows are replaced)",
    )
    ap.add_argument(
        "--datasets",
        default="10,100,1000",
        help="batch sizes D of the refit part (comma-separated; default 10,100,1000)",
    )
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=str(HERE / "results_expfit.json"))
    ap.add_argument("--refit-timeout", type=float, default=120.0)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker)
        return
    parts = set(args.only or ()) | ({"paper"} if args.only_paper else set()) or set(PARTS)
    cases_filter = None
    if args.cases:
        cases_filter = {tuple(int(v) for v in c.split("x")) for c in args.cases.split(",")}

    import jax

    import expfit

    results: dict = dict(
        python=platform.python_version(),
        machine=platform.platform(),
        cpu_count=os.cpu_count(),
        jax=jax.__version__,
        blas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
        quick=args.quick,
        data=dict(scale_m_per_N=DATA_SCALE, noise_rel_rms=NOISE, sigma3=SIGMA3, omega3=OMEGA3),
    )
    del expfit

    # 1 -------------------------------------------------------------------
    if "paper" in parts:
        repeats = 20 if args.quick else 50
        nm_repeats = 5 if args.quick else 20
        p = paper_case(repeats, nm_repeats, whole_repeats=100 if args.quick else 300)
        results["paper_case"] = p
        print("## 16 channels x 76 samples, j = 3, from the Appendix B estimate\n")
        print(
            f"LM ({p['repeats']} fresh noise draws; compile {p['lm_compile_s']:.2f} s, first call "
            f"{p['lm_first_call_s']:.2f} s; Appendix B estimate {ms(p['estimate_median_s'])} ms, "
            f"not included; one jitted cost evaluation via scipy's call path "
            f"{1e6 * p['cost_eval_s']:.0f} us)\n"
        )
        print(
            "| method | time per fit (ms, median) | iterations | residual evals | Jacobian evals "
            "| final cost / LM cost | max rel. diff of sigma, omega vs LM "
            "| LM speed-up: fit / solver only |"
        )
        print("|---|---|---|---|---|---|---|---|")
        print(
            f"| expfit.fit (LM) | {ms(p['lm_median_s'])} | {p['lm_iterations_median']:g} "
            f"(max {p['lm_iterations_max']}) | {p['lm_n_residual_median']:g} (max "
            f"{p['lm_n_residual_max']}) | {p['lm_n_jacobian_median']:g} (max "
            f"{p['lm_n_jacobian_max']}) | 1 | 0 | 1 |"
        )
        print(
            f"| LM solver only (jitted loop, no statistics) | {ms(p['lm_solver_only_median_s'])} "
            f"| same | same | same | 1 | 0 | 1 |"
        )
        for name, r in p["nelder_mead"].items():
            print(
                f"| Nelder-Mead, {name} ({r['repeats']} draws) | {ms(r['median_s'])} | "
                f"{r['nit_median']:g} | {r['nfev_median']:g} | - | {r['cost_over_lm_median']:.6g} "
                f"(max {r['cost_over_lm_max']:.6g}) | {r['max_rel_param_diff_vs_lm_median']:.2g} "
                f"| {r['speedup_lm']:.0f}x / {r['speedup_lm_solver_only']:.0f}x |"
            )
        print(
            f'| expfit.fit, full-Jacobian route (`jacobian="full"`) | '
            f"{ms(p['full_route_median_s'])} (min {ms(p['full_route_min_s'])}) | | | | | "
            f"{p['route_max_rel_diff_sigma_omega']:.2g} (vs the Kaufman route, default tolerances) "
            f"| |"
        )
        print(
            f"\nexpfit.fit per call after compilation: Kaufman route {ms(p['lm_median_s'])} ms "
            f"median (min {ms(p['lm_min_s'])}), full-Jacobian route {ms(p['full_route_median_s'])} "
            f"ms: full / Kaufman = {p['full_over_kaufman_median']:.2f}x (with initial= given)."
        )
        print(
            f"\nexpfit.fit(t, Y, 3), the whole call (Appendix B estimate included), "
            f"{p['whole_call_repeats']} fresh draws: {ms(p['whole_call_median_s'])} ms median, "
            f"{ms(p['whole_call_min_s'])} ms at best (1-minute load average "
            f"{p['whole_call_load_1min']:.2f} at the start). Target (issue 14): <= 2 ms -> "
            f"{'met' if p['whole_call_median_s'] <= 2e-3 else 'NOT met'} (median), "
            f"{'met' if p['whole_call_min_s'] <= 2e-3 else 'NOT met'} (best)."
        )
        nm0 = p["nelder_mead"]["fminsearch defaults"]
        status = "; ".join(p["lm_status"])
        print(
            f"\nLM converged on {p['lm_converged']}/{p['repeats']} draws ({status}); median max "
            f"relative error of sigma, omega vs truth {p['lm_max_rel_err_vs_truth_median']:.2g} "
            f"(Appendix B start: {p['estimate_max_rel_err']:.2g})."
        )
        nmt = p["nelder_mead"]["tight"]
        print(
            f"Targets: >= 50x faster than Nelder-Mead per fit (expfit.fit / solver only): "
            f"{nm0['speedup_lm']:.0f}x / {nm0['speedup_lm_solver_only']:.0f}x (fminsearch "
            f"defaults), {nmt['speedup_lm']:.0f}x / {nmt['speedup_lm_solver_only']:.0f}x "
            "(tight) -> "
            f"{'met' if nm0['speedup_lm'] >= 50 else 'NOT met'} for expfit.fit; "
            f"<= 20 objective evaluations "
            f"(residual + Jacobian, worst draw): {p['lm_objective_evals_max']} -> "
            f"{'met' if p['lm_objective_evals_max'] <= 20 else 'NOT met'}."
        )
        print(
            f"Nelder-Mead not converged (hit its evaluation cap): defaults "
            f"{nm0['not_converged']}/{nm0['repeats']}, tight "
            f"{p['nelder_mead']['tight']['not_converged']}/{p['nelder_mead']['tight']['repeats']}.\n"
        )

    # 2 -------------------------------------------------------------------
    if "scaling" in parts:
        cases = [(16, 76, 3), (16, 1000, 3), (64, 1000, 5), (256, 2000, 10), (256, 10000, 10)]
        rows = []
        print("## Scaling (each case and route in a fresh process)\n")
        print(
            "Kaufman: the default route (`LevenbergMarquardt()`); full: "
            '`LevenbergMarquardt(jacobian="full")`, the forward-mode Jacobian of the '
            "projected residual (the route before issue 14). Same data, same start.\n"
        )
        print(
            "| channels | samples | pairs | T (ms) | compile (s) | time per fit (ms), Kaufman "
            "| full (ms) | full / Kaufman | iterations Kaufman / full | residual / Jacobian evals "
            "| converged | max rel. diff sigma, omega between routes | max rel. err vs truth "
            "| Appendix B (s) |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for m, n, j in cases:
            if cases_filter is not None and (m, n, j) not in cases_filter:
                continue
            if args.skip_largest and (m, n, j) == cases[-1]:
                rows.append(dict(channels=m, samples=n, pairs=j, skipped="--skip-largest"))
                print(f"| {m} | {n} | {j} | skipped (--skip-largest) | | | | | | | | | | |")
                continue
            size = m * n
            rep = 2 if size >= 2_000_000 else 3 if size >= 500_000 else 5 if args.quick else 20
            r = in_subprocess(["scaling", str(m), str(n), str(j), str(rep), "kaufman"], timeout=600)
            # the reference route is slow on the large cases: one timed fit there
            rep_full = 1 if size >= 500_000 else rep
            rf = in_subprocess(
                ["scaling", str(m), str(n), str(j), str(rep_full), "full"], timeout=900
            )
            rows.append(dict(kaufman=r, full=rf))
            if "median_s" not in r:
                print(f"| {m} | {n} | {j} | {r} | | | | | | | | | | |")
                continue
            found = r["estimate_pairs_found"]
            pad = (
                "" if found == j else f" (found {found}/{j} pairs, rest padded as expfit.fit does)"
            )
            if "median_s" in rf:
                full_ms = ms(rf["median_s"])
                ratio = f"{rf['median_s'] / r['median_s']:.1f}x"
                its = f"{r['iterations']} / {rf['iterations']}"
                d = rel_err(
                    r["sigma_first"],
                    r["omega_first"],
                    np.array(rf["sigma_first"]),
                    np.array(rf["omega_first"]),
                )
                diff = f"{d:.2g}"
            else:
                full_ms, ratio, its, diff = str(rf), "", str(r["iterations"]), ""
            print(
                f"| {m} | {n} | {j} | {1e3 * r['step_s']:.3g} | {r['compile_s']:.2f} | "
                f"{ms(r['median_s'])} | {full_ms} | {ratio} | {its} "
                f"| {r['n_residual']} / {r['n_jacobian']} | {r['converged']} | {diff} "
                f"| {r['max_rel_err_vs_truth']:.2g} | {r['estimate_s']:.2f}{pad} |",
                flush=True,
            )
        results["scaling"] = rows

    # 3 -------------------------------------------------------------------
    if "refit" in parts and not args.skip_refit:
        print(
            "\n## Batched refit (expfit.refit_batch, 16 x 76, j = 3, Levenberg-Marquardt; "
            f"{expfit_refit_lanes()} datasets per vmapped group)\n"
        )
        print(
            "| datasets | chunk | compile (s) | call after compile (s) | datasets / s "
            "| datasets / CPU s | steps median (max) | converged |"
        )
        print("|---|---|---|---|---|---|---|---|")
        refits = []
        datasets = [int(v) for v in args.datasets.split(",")]
        for D in datasets:
            r = in_subprocess(["refit", str(D), "0"], timeout=args.refit_timeout)
            attempts = [r]
            if r.get("timed_out") and D > 25:
                r = in_subprocess(["refit", str(D), "25"], timeout=args.refit_timeout)
                attempts.append(r)
            if D == max(datasets) and expfit_refit_lanes() != OLD_LM_LANES:
                # side by side, same data: the group width before issue 14's change
                attempts.append(
                    in_subprocess(
                        ["refit", str(D), "0", str(OLD_LM_LANES)], timeout=args.refit_timeout
                    )
                )
            refits.append(dict(datasets=D, attempts=attempts))
            for a in attempts:
                if "datasets_per_s" in a:
                    print(
                        f"| {D} | {a['chunk']} ({a['lanes']} lanes) | {a['compile_s']:.2f} | "
                        f"{a['call_s']:.3g} | "
                        f"{a['datasets_per_s']:.0f} | {a['datasets_per_cpu_s']:.0f} | "
                        f"{a['steps_median']:g} ({a['steps_max']}) | "
                        f"{a['converged']}/{D} |",
                        flush=True,
                    )
                elif a.get("timed_out"):
                    print(
                        f"| {D} | {'25' if a is not attempts[0] else D} | timed out after "
                        f"{a['timeout_s']:.0f} s | | | | |",
                        flush=True,
                    )
                else:
                    print(f"| {D} | | error: {a.get('error')} | | | | |", flush=True)
        results["refit_batch"] = refits

    out = Path(args.out)
    if parts != set(PARTS):
        # a partial run updates its entries of an existing results file
        merged = json.loads(out.read_text()) if out.exists() else {}
        old_rows = merged.get("scaling", [])
        merged.update(results)
        if "scaling" in parts and cases_filter is not None:
            merged["scaling"] = _merge_scaling(old_rows, results["scaling"])
        results = merged
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {out} ({', '.join(sorted(parts))})")


if __name__ == "__main__":
    main()
