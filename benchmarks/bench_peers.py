"""Peer benchmark: the default ``gqcar fit`` against ERA, BOPDMD, LSCE and a scipy VarPro.

    .venv/bin/python benchmarks/bench_peers.py [--quick] [-o benchmarks/results_peers.json]
    .venv/bin/python benchmarks/bench_peers.py --mc 10 --only "fox 200 Hz noisy" --merge

``--mc N``: Monte Carlo over N noise seeds (0 .. N-1) of the noisy recordings (a single
draw cannot tell a method's bias from its luck): the gqcar fit at the fixed order
``--mc-order`` (default 4, the order the default chose on those recordings; rank-one
residues, the default) and with free residues, ERA at the same order, and an
independent scipy least-squares fit with rank-one residue matrices
(:func:`run_varpro_rank1`, started from the free fit's poles); signed relative errors
of each body mode, their mean (with its standard error), median and rms over the
seeds (``results_peers.json``, ``monte_carlo``).

Recordings of the reference vehicle (:mod:`gqcar.reference`, sampled exactly), all four
step tests of 1 kN:

* ``fox T=0.02``: the paper's setting (data/fox: T = 0.02 s, 1.5 s), noise-free;
* ``fox 200 Hz noisy``: 200 Hz, 2 s, white noise of 0.1 % of the peak displacement
  on every displacement sample;
* ``soft frame 200 Hz``: the frame softened until its torsion mode sits at 12 Hz, next
  to the wheel hop (:func:`gqcar.reference.soft_frame_like`), noise-free;
* ``soft frame noisy``: the same with 0.1 % noise;
* ``hydraulic 200 Hz``: fox with a rig's force (rise 20 ms, overshoot 5 %, sag 3 %,
  force noise 0.3 %, displacement noise 0.1 %), the data/fox-hydraulic setting.

Metric: relative error of the decay rate sigma and the damped frequency omega of the
three body modes (roll, heave, pitch), the worst of the three, in %.  Each method's
pole nearest (in the complex plane) to each reference body pole is used.  Wall time of
the identification call: for the peers the best of two runs; for gqcar one call,
which includes compiling its JAX functions for the problem's shapes (a second fit of
the same shapes is several times faster).

How each peer is fed (they need impulse-like data; none of them models a step input):

* the 16 step responses per newton of *nominal* step force ``y_k`` are differenced,
  ``h_k = y_{k+1} - y_k``.  For an ideal step this is exactly the impulse response
  (Markov parameters) of the zero-order-hold discretised system: the peers get
  exact, not approximated, impulse data.  For the hydraulic recording the
  differenced response is the response to the differenced force (a pulse of about
  the rise time), so it is given from ``t >= 5 x`` rise time on (free decay plus
  the small sag term);
* the model order is the same for everyone: 2 j with j the order the default gqcar
  fit chose on that recording (the peers are not asked to select an order);
* ERA (``control.eigensys_realization``, python-control 0.10): the 4x4 Markov
  parameters, a square block Hankel matrix as large as the record allows (the
  default, 2r x 2r blocks, uses only the first 4 r samples and is far worse);
* BOPDMD (``pydmd.BOPDMD``): the 16 differenced channels as snapshots on their
  time grid, ``svd_rank = 2 j``, conjugate-pair constraint, no bagging;
* LSCE (``sdypy.EMA``, method ``"lsce"``): the FRFs ``rfft(h)`` of the 16 channels
  (LSCE turns them back into the impulse response with ``irfft``, exactly),
  polynomial order 2 j, full band;
* VarPro (``scipy.optimize.least_squares``): the step responses themselves with the
  textbook model ``y_c = a_c0 + sum_k e^{-s_k t}(a_ck sin w_k t + b_ck cos w_k t)``
  (shared poles, the linear coefficients eliminated by a QR solve, no ties, no
  constraints, no input model), started from expfit's own initial estimate;
  this isolates what gqcar's model (input, ties, residual compliance) adds.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gqcar.corners import CORNERS
from gqcar.identify import fit_step_tests
from gqcar.reference import ActuatorForce, fox_like, soft_frame_like, with_noise

HERE = Path(__file__).resolve().parent


def _recording(vehicle, dt, duration, noise_rel=0.0, actuator=None, force_noise=0.0, seed=1):
    tests = vehicle.step_tests(dt_s=dt, duration_s=duration, force_N=1000.0, actuator=actuator)
    peak = max(float(np.max(np.abs(t.displacement_m))) for t in tests)
    if noise_rel > 0 or force_noise > 0:
        tests = with_noise(
            tests,
            displacement_noise_m=noise_rel * peak,
            force_noise_N=force_noise * 1000.0,
            seed=seed,
        )
    return tests


CASE_NAMES = (
    "fox T=0.02",
    "fox 200 Hz noisy",
    "soft frame 200 Hz",
    "soft frame noisy",
    "hydraulic 200 Hz",
)


def cases(quick: bool = False) -> dict:
    fox = fox_like()
    soft = soft_frame_like(12.0)
    hyd = ActuatorForce(rise_time_s=0.02, overshoot=0.05, sag=0.03)
    out = {
        "fox T=0.02": (fox, _recording(fox, 0.02, 1.5), 0.0),
        "fox 200 Hz noisy": (fox, _recording(fox, 0.005, 2.0, 1e-3, seed=2), 0.0),
        "soft frame 200 Hz": (soft, _recording(soft, 0.005, 2.0), 0.0),
        "soft frame noisy": (soft, _recording(soft, 0.005, 2.0, 1e-3, seed=3), 0.0),
        "hydraulic 200 Hz": (
            fox,
            _recording(fox, 0.005, 2.0, 1e-3, actuator=hyd, force_noise=3e-3, seed=4),
            5 * hyd.rise_time_s,
        ),
    }
    if quick:
        out = {k: out[k] for k in ("fox T=0.02", "fox 200 Hz noisy", "soft frame noisy")}
    return out


# --------------------------------------------------------------------------- data for peers


def _nominal_force(test) -> float:
    f = np.atleast_1d(np.asarray(test.force_N, float))
    if f.size == 1:
        return float(f[0])
    return float(getattr(test, "step_force_N", np.mean(f[f.size // 2 :])))


def step_per_newton(tests) -> tuple[np.ndarray, np.ndarray]:
    """(t, Y) with Y (4 excited, 4 points, n): displacement per newton of nominal force."""
    t = np.asarray(tests[CORNERS[0]].time_s, float)
    Y = np.stack([np.asarray(tests[e].displacement_m) / _nominal_force(tests[e]) for e in CORNERS])
    return t, Y


def markov(tests, t_start: float = 0.0) -> tuple[float, np.ndarray]:
    """(dt, h) with h (4 points, 4 excited, L): the differenced step responses from t_start."""
    t, Y = step_per_newton(tests)
    dt = float(t[1] - t[0])
    h = np.diff(Y, axis=2)  # (excited, point, n-1)
    k0 = int(np.ceil(t_start / dt - 1e-9))
    return dt, np.transpose(h[:, :, k0:], (1, 0, 2))


def _continuous(z: np.ndarray, dt: float) -> np.ndarray:
    z = np.asarray(z, complex)
    z = z[np.abs(z) > 0]
    return np.log(z) / dt


# --------------------------------------------------------------------------- methods


def run_gqcar(tests, j=None):
    ident = fit_step_tests(tests)
    return ident.fit.poles, ident.fit.n_pairs


def run_era(tests, j, t_start=0.0):
    import control

    dt, h = markov(tests, t_start)
    L = h.shape[2]
    blocks = (L - 1) // 2
    sysd, _ = control.eigensys_realization(h, 2 * j, m=blocks, n=blocks, dt=dt)
    return _continuous(np.linalg.eigvals(sysd.A), dt)


def run_bopdmd(tests, j, t_start=0.0):
    from pydmd import BOPDMD

    dt, h = markov(tests, t_start)
    X = h.reshape(16, -1)
    t = dt * np.arange(X.shape[1])
    dmd = BOPDMD(svd_rank=2 * j, num_trials=0, eig_constraints={"conjugate_pairs"})
    dmd.fit(X, t)
    return np.asarray(dmd.eigs, complex)


def run_lsce(tests, j, t_start=0.0):
    from sdypy import EMA

    dt, h = markov(tests, t_start)
    X = h.reshape(16, -1)
    if X.shape[1] % 2:
        X = X[:, :-1]
    frf = np.fft.rfft(X, axis=1)
    freq = np.fft.rfftfreq(X.shape[1], dt)
    model = EMA.Model(
        frf=frf, freq=freq, dt=dt, lower=0, upper=freq[-1], pol_order_high=j, frf_form="receptance"
    )
    model.get_poles(method="lsce", show_progress=False)
    return np.asarray(model.all_poles[-1], complex)


def _step_basis(t, sigma, omega):
    e = np.exp(-np.outer(t, sigma))
    return np.hstack(
        [np.ones((t.size, 1)), e * np.sin(np.outer(t, omega)), e * np.cos(np.outer(t, omega))]
    )


def run_varpro(tests, j, t_start=0.0):
    from scipy.optimize import least_squares

    from expfit.estimate import initial_estimate

    t, Y = step_per_newton(tests)
    Yc = Y.reshape(16, -1).T  # (n, 16)
    scale = np.max(np.abs(Yc))
    Yc = Yc / scale
    est = initial_estimate(t, Yc.T, j)
    s0, w0 = np.asarray(est.sigma, float), np.asarray(est.omega, float)
    if s0.size < j:  # the estimate found fewer pairs: pad with spread guesses
        extra = j - s0.size
        s0 = np.r_[s0, np.full(extra, 5.0)]
        w0 = np.r_[w0, np.linspace(30.0, 0.8 * np.pi / (t[1] - t[0]), extra)]

    def res(x):
        sig, om = np.exp(x[:j]), x[j:]
        Q, _ = np.linalg.qr(_step_basis(t, sig, om))
        return (Yc - Q @ (Q.T @ Yc)).ravel()

    sol = least_squares(res, np.r_[np.log(np.maximum(s0, 1e-3)), w0], method="lm", xtol=1e-12)
    sig, om = np.exp(sol.x[:j]), sol.x[j:]
    return -sig + 1j * np.abs(om)


def _takagi_rank1(C: np.ndarray) -> np.ndarray:
    """psi with psi psi^T the best rank-one symmetric approximation of the symmetric C."""
    C = 0.5 * (C + C.T)
    U, S, _ = np.linalg.svd(C)
    u = U[:, 0]
    c = np.conj(u) @ C @ np.conj(u)  # = S[0] e^{2 i theta} for psi = sqrt(S0) e^{i theta} u
    return np.sqrt(S[0]) * np.exp(0.5j * np.angle(c)) * u


def run_varpro_rank1(tests, j, t_start=0.0, start=None):
    """Shared poles with *rank-one* symmetric residue matrices (a diagnostic model).

    ``y_ep(t) = d_ep + sum_k Re(psi_ke psi_kp e^{p_k t})``: the step response of a
    reciprocal linear system with distinct poles, whose residue matrix of mode k is
    ``phi_k phi_k^T / a_k`` (rank one, symmetric; the complex scale is absorbed in psi).
    The textbook VarPro (and gqcar's fit) give every channel its own residue; ERA's
    minimal realisation imposes rank one.  Least squares over (sigma, omega, psi) with
    the constants d eliminated (their projection), started from the textbook VarPro's
    poles and the rank-one (Takagi) part of the residues fitted linearly at those poles.
    """
    from scipy.optimize import least_squares

    t, Y = step_per_newton(tests)
    scale = np.max(np.abs(Y))
    Y = Y / scale
    p0 = run_varpro(tests, j) if start is None else np.asarray(start, complex)
    p0 = p0[np.argsort(p0.imag)][:j]
    # linear fit of free complex coefficients at the start poles, channel by channel
    E = np.exp(np.outer(t, p0))
    A = np.hstack([np.ones((t.size, 1)), E.real, -E.imag])
    coef, *_ = np.linalg.lstsq(A, Y.reshape(16, -1).T, rcond=None)
    Cc = (coef[1 : 1 + j] + 1j * coef[1 + j :]).T.reshape(4, 4, j)
    psi0 = np.stack([_takagi_rank1(Cc[:, :, k]) for k in range(j)])  # (j, 4)
    x0 = np.r_[np.log(-p0.real), p0.imag, psi0.real.ravel(), psi0.imag.ravel()]
    Yc = Y - Y.mean(axis=2, keepdims=True)

    def res(x):
        p = -np.exp(x[:j]) + 1j * x[j : 2 * j]
        psi = (x[2 * j : 6 * j] + 1j * x[6 * j :]).reshape(j, 4)
        M = np.einsum("ke,kp->kep", psi, psi)
        model = np.einsum("kep,kt->ept", M, np.exp(np.outer(p, t))).real
        r = Yc - (model - model.mean(axis=2, keepdims=True))
        return r.ravel()

    sol = least_squares(res, x0, method="lm", xtol=1e-12, ftol=1e-14)
    return -np.exp(sol.x[:j]) + 1j * np.abs(sol.x[j : 2 * j])


METHODS = {
    "gqcar default": None,
    "ERA (python-control)": run_era,
    "BOPDMD (pydmd)": run_bopdmd,
    "LSCE (sdypy-EMA)": run_lsce,
    "VarPro (scipy)": run_varpro,
}


def body_errors(poles: np.ndarray, vehicle) -> tuple[float, float]:
    """Worst relative error (sigma, omega) over the three body modes, nearest-pole matched."""
    p = np.asarray(poles, complex)
    p = p[(p.imag > 0) & (p.real < 0) & np.isfinite(p)]
    es, ew = [], []
    for m in vehicle.modes()[:3]:
        ref = m.eigenvalue
        if p.size == 0:
            return float("inf"), float("inf")
        q = p[int(np.argmin(np.abs(p - ref)))]
        es.append(abs(-q.real / m.sigma_per_s - 1))
        ew.append(abs(q.imag / m.omega_rad_s - 1))
    return max(es), max(ew)


MC_CASES = {
    "fox 200 Hz noisy": lambda: fox_like(),
    "soft frame noisy": lambda: soft_frame_like(12.0),
}
MODE_NAMES = ("roll", "heave", "pitch")


def signed_body_errors(poles: np.ndarray, vehicle) -> np.ndarray:
    """(3, 2) signed relative errors (sigma, omega) of roll, heave, pitch, nearest-pole matched."""
    p = np.asarray(poles, complex)
    p = p[(p.imag > 0) & (p.real < 0) & np.isfinite(p)]
    out = np.full((3, 2), np.nan)
    for i, m in enumerate(vehicle.modes()[:3]):
        if p.size:
            q = p[int(np.argmin(np.abs(p - m.eigenvalue)))]
            out[i] = (-q.real / m.sigma_per_s - 1.0, q.imag / m.omega_rad_s - 1.0)
    return out


def _summary(e: np.ndarray) -> dict:
    """Statistics over seeds of (seeds, 3, 2) signed errors, in %."""
    e = 100.0 * np.asarray(e, float)
    worst = np.max(np.abs(e), axis=1)  # (seeds, 2): the table's metric per seed
    n = e.shape[0]
    return {
        "mean_pct": np.mean(e, axis=0).tolist(),
        "mean_se_pct": (np.std(e, axis=0, ddof=1) / np.sqrt(n)).tolist(),
        "rms_pct": np.sqrt(np.mean(e**2, axis=0)).tolist(),
        "median_abs_pct": np.median(np.abs(e), axis=0).tolist(),
        "worst_mean_pct": np.mean(worst, axis=0).tolist(),
        "worst_median_pct": np.median(worst, axis=0).tolist(),
        "per_seed_pct": e.tolist(),
    }


def monte_carlo(names, n_seeds: int, j: int) -> dict:
    """Signed body-mode errors of the gqcar fit at order j and of ERA over noise seeds."""
    out = {}
    for name in names:
        vehicle = MC_CASES[name]()
        errs = {
            "gqcar (j fixed)": [],
            "gqcar free residues": [],
            "ERA (python-control)": [],
            "VarPro rank-one": [],
        }
        times = {k: 0.0 for k in errs}
        for seed in range(n_seeds):
            tests = _recording(vehicle, 0.005, 2.0, 1e-3, seed=seed)
            t0 = time.perf_counter()
            poles = fit_step_tests(tests, j).fit.poles
            times["gqcar (j fixed)"] += time.perf_counter() - t0
            errs["gqcar (j fixed)"].append(signed_body_errors(poles, vehicle))
            t0 = time.perf_counter()
            free = fit_step_tests(tests, j, residues="free").fit.poles
            times["gqcar free residues"] += time.perf_counter() - t0
            errs["gqcar free residues"].append(signed_body_errors(free, vehicle))
            t0 = time.perf_counter()
            errs["ERA (python-control)"].append(signed_body_errors(run_era(tests, j), vehicle))
            times["ERA (python-control)"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            p1 = run_varpro_rank1(tests, j, start=free)
            times["VarPro rank-one"] += time.perf_counter() - t0
            errs["VarPro rank-one"].append(signed_body_errors(p1, vehicle))
            print(f"mc {name} seed {seed} done", flush=True)
        out[name] = {
            "j": j,
            "seeds": n_seeds,
            "methods": {k: {**_summary(v), "time_s_total": times[k]} for k, v in errs.items()},
        }
    return out


def mc_table(mc: dict) -> str:
    """Mean +- SE and median |e| per body mode (sigma / omega, %) for each method."""
    lines = []
    for name, case in mc.items():
        lines.append(f"{name}: {case['seeds']} seeds, j = {case['j']}")
        lines.append(
            f"{'method':<22} {'quantity':<12}"
            + "".join(f" | {m + ' sigma':>16} {m + ' omega':>16}" for m in MODE_NAMES)
            + " | worst sigma  worst omega"
        )
        for meth, r in case["methods"].items():
            mean, se = np.array(r["mean_pct"]), np.array(r["mean_se_pct"])
            med = np.array(r["median_abs_pct"])
            rms = np.array(r["rms_pct"])
            cells = "".join(
                f" | {mean[i, 0]:+7.3f}+-{se[i, 0]:6.3f} {mean[i, 1]:+7.3f}+-{se[i, 1]:6.3f}"
                for i in range(3)
            )
            wm = r["worst_mean_pct"]
            lines.append(f"{meth:<22} {'mean+-SE':<12}{cells} | {wm[0]:11.3f} {wm[1]:11.3f}")
            cells = "".join(f" | {med[i, 0]:16.3f} {med[i, 1]:16.3f}" for i in range(3))
            wd = r["worst_median_pct"]
            lines.append(f"{'':<22} {'median |e|':<12}{cells} | {wd[0]:11.3f} {wd[1]:11.3f}")
            cells = "".join(f" | {rms[i, 0]:16.3f} {rms[i, 1]:16.3f}" for i in range(3))
            lines.append(f"{'':<22} {'rms':<12}{cells} |")
    return "\n".join(lines)


def _timed(fn, *args, **kw):
    best, out = np.inf, None
    for _ in range(2):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        best = min(best, time.perf_counter() - t0)
    return out, best


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="three recordings only")
    ap.add_argument("--only", default=None, help="recordings by name, comma-separated")
    ap.add_argument(
        "--merge",
        action="store_true",
        help="add to the recordings already in the output file (runs in parallel processes)",
    )
    ap.add_argument(
        "--add", nargs="*", default=(), help="with --merge: also take the recordings of these files"
    )
    ap.add_argument("-o", "--output", default=str(HERE / "results_peers.json"))
    ap.add_argument("--mc", type=int, default=0, help="Monte Carlo over this many noise seeds")
    ap.add_argument("--mc-order", type=int, default=4, help="order j of the Monte Carlo fits")
    args = ap.parse_args(argv)
    if args.mc:
        names = list(MC_CASES) if args.only is None else [n.strip() for n in args.only.split(",")]
        mc = monte_carlo(names, args.mc, args.mc_order)
        out = Path(args.output)
        old = json.loads(out.read_text()) if out.exists() else {}
        if args.merge:
            mc = {**old.get("monte_carlo", {}), **mc}
        old["monte_carlo"] = mc
        old["monte_carlo_table"] = mc_table(mc)
        print(old["monte_carlo_table"])
        out.write_text(json.dumps(old, indent=1, default=float) + "\n")
        return old

    results: dict = {"cases": {}, "metric": "worst relative error over roll, heave, pitch"}
    todo = cases(args.quick)
    if args.only is not None:  # "" runs nothing: with --merge, rewrites the table
        todo = {n.strip(): todo[n.strip()] for n in args.only.split(",") if n.strip()}
    for name, (vehicle, tests, t_start) in todo.items():
        t0 = time.perf_counter()
        poles, j = run_gqcar(tests)  # one call: its wall time includes the JAX compile
        wall = time.perf_counter() - t0
        row = {"gqcar default": {"err": body_errors(poles, vehicle), "time_s": wall, "j": j}}
        for meth, fn in METHODS.items():
            if fn is None:
                continue
            try:
                p, wall = _timed(fn, tests, j, t_start=t_start)
                row[meth] = {"err": body_errors(p, vehicle), "time_s": wall, "j": j}
            except Exception as err:  # a peer failing is a result, not a crash
                row[meth] = {
                    "err": (float("nan"), float("nan")),
                    "time_s": float("nan"),
                    "j": j,
                    "failed": f"{type(err).__name__}: {err}",
                }
        results["cases"][name] = row
        print(f"done: {name} (j = {j})", flush=True)

    out = Path(args.output)
    if args.merge and out.exists():
        old = json.loads(out.read_text()).get("cases", {})
        for extra in args.add:
            old = {**old, **json.loads(Path(extra).read_text())["cases"]}
        results["cases"] = {**old, **results["cases"]}
    order = list(CASE_NAMES)
    names = sorted(results["cases"], key=lambda n: order.index(n) if n in order else len(order))
    head = f"{'method':<22}" + "".join(f" | {n:^27}" for n in names)
    sub = f"{'':<22}" + "".join(f" | {'sigma %':>8} {'omega %':>8} {'time s':>8}" for _ in names)
    lines = [head, sub, "-" * len(sub)]
    for meth in METHODS:
        cells = []
        for n in names:
            r = results["cases"][n][meth]
            es, ew = r["err"]
            cells.append(f" | {100 * es:8.2g} {100 * ew:8.2g} {r['time_s']:8.1f}")
        lines.append(f"{meth:<22}" + "".join(cells))
    lines.append(
        "order j per recording: "
        + ", ".join(f"{n}: {results['cases'][n]['gqcar default']['j']}" for n in names)
    )
    table = "\n".join(lines)
    print(table)
    results["table"] = table
    out.write_text(json.dumps(results, indent=1, default=float) + "\n")
    print(f"wrote {args.output}")
    return results


if __name__ == "__main__":
    main()
