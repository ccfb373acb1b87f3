"""Peer benchmark: the default ``gqcar fit`` against ERA, BOPDMD, LSCE and a scipy VarPro.

    .venv/bin/python benchmarks/bench_peers.py [--quick] [-o benchmarks/results_peers.json]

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
    args = ap.parse_args(argv)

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
