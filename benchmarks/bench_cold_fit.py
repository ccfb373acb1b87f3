"""A cold ``gqcar fit`` against the plain numpy/scipy script a user would write instead.

Every run is a fresh process, timed by wall clock from the parent, in one
run so that the machine's load hits all of them alike (the settings
alternate repetition by repetition).  Issue 14's targets are ratios:

* ``gqcar fit data/fox-rig/*.csv --pairs 3`` at most 3x the script's wall
  time with a warm persistent compilation cache (``$XDG_CACHE_HOME`` pointing
  at a directory an earlier run of the same shapes filled) and at most 6x
  with an empty one (a fresh temporary ``$XDG_CACHE_HOME``; see
  :func:`expfit.numerics`);
* ``--pairs auto`` at most 2x ``--pairs 3`` (same cache state);
* ``gqcar --help``, every subcommand's ``--help`` and a bad-input error at
  most 1 s each, without importing JAX (checked in a child that runs
  ``gqcar.cli.main`` and reports whether ``jax`` ended up in ``sys.modules``).

The script (``SCRIPT`` below) is the paper's recipe done the obvious way:
the step-test CSVs of ``docs/formats.md`` read with ``numpy.genfromtxt``,
samples from the step on (``time_s >= 0``), the four displacements of the
four tests as 16 channels sharing the poles, an Appendix B style start (ERA
on the increments, eq. 28-31, rank ``2 j``), then Nelder-Mead on the
projected objective (eq. 2-5: for given poles the coefficients are a linear
least-squares fit, and the cost is its residual) in ``(log sigma, log
omega)``.  It models the force as an ideal step, whereas ``gqcar fit``
defaults to the measured force history, reciprocity ties and ``x'(0) = 0``:
the answers printed side by side (the body modes, lowest ``omega``, first)
are therefore close, not equal.

    python benchmarks/bench_cold_fit.py              # about 5-10 min on 2 loaded cores
    python benchmarks/bench_cold_fit.py --repeat 3

Both sides run with one BLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set):
on a loaded 2-core machine OpenBLAS's default two spinning threads made the
scipy script alone 13x slower (59 s against 4.6 s, measured side by side),
which would swamp every ratio here.

Writes ``benchmarks/results_cold_fit.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # inherited by every child (see module docstring)

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "fox-rig"
GQCAR = [sys.executable, "-m", "gqcar.cli"]
CORNERS = ("FL", "FR", "RL", "RR")
TARGETS = {"cached": 3.0, "empty": 6.0, "auto_over_fixed": 2.0, "cli_s": 1.0}

SCRIPT = r"""
import json, sys, time
import numpy as np
import scipy.linalg
import scipy.optimize

j, files = int(sys.argv[1]), sys.argv[2:]
ys = []
for path in files:  # step-test CSV (docs/formats.md): time_s, force_N, <corner>_mm
    a = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    keep = a["time_s"] >= 0
    t = a["time_s"][keep] - a["time_s"][keep][0]
    ys.append(np.array([a[c + "_mm"][keep] for c in ("FL", "FR", "RL", "RR")]))
n = min(y.shape[1] for y in ys)
t, Y = t[:n], np.vstack([y[:, :n] for y in ys])
step = t[1] - t[0]
Y = Y / np.sqrt(np.mean(Y**2))

# Appendix B style start: ERA (Ho-Kalman) on the increments, rank 2j (eq. 28-31).
h = np.diff(Y, axis=1)
rows = min(40, (h.shape[1] - 1) // 2)
cols = h.shape[1] - rows
h0 = np.vstack([h[:, i : i + cols] for i in range(rows)])
h1 = np.vstack([h[:, i + 1 : i + 1 + cols] for i in range(rows)])
u, s, vt = np.linalg.svd(h0, full_matrices=False)
u, s, v = u[:, : 2 * j], s[: 2 * j], vt[: 2 * j].T
lam = np.linalg.eigvals((u.T @ h1 @ v) / s)
lam = lam[(lam.imag > 0) & (np.abs(lam) < 1)]
pole = np.log(lam) / step
sigma0, omega0 = -pole.real, pole.imag
while sigma0.size < j:  # too few complex pairs: spread the rest over the band
    sigma0, omega0 = np.append(sigma0, 1.0), np.append(omega0, 0.3 * np.pi / step)

def basis(x):
    sig, om = np.exp(x[:j]), np.exp(x[j:])
    e = np.exp(-np.outer(sig, t))
    return np.vstack([np.ones_like(t), e * np.sin(np.outer(om, t)), e * np.cos(np.outer(om, t))]).T

def cost(x):  # variable projection: coefficients by linear least squares
    q = basis(x)
    coef = np.linalg.lstsq(q, Y.T, rcond=None)[0]
    r = Y.T - q @ coef
    return 0.5 * float(np.sum(r * r))

x0 = np.log(np.concatenate([sigma0[:j], omega0[:j]]))
res = scipy.optimize.minimize(
    cost, x0, method="Nelder-Mead",
    options=dict(xatol=1e-8, fatol=1e-12 * cost(x0), maxiter=20000, maxfev=20000),
)
sig, om = np.exp(res.x[:j]), np.exp(res.x[j:])
o = np.argsort(om)
print(json.dumps(dict(sigma=sig[o].tolist(), omega=om[o].tolist(), evaluations=int(res.nfev))))
"""

JAX_PROBE = r"""
import sys
from gqcar.cli import main
code = main(sys.argv[1:])
print("JAX_IMPORTED=%d EXIT=%d" % ("jax" in sys.modules, code), file=sys.stderr)
"""


def _env(cache_home: Path | None) -> dict:
    env = dict(os.environ)
    env.pop("EXPFIT_COMPILE_CACHE", None)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    if cache_home is not None:
        env["XDG_CACHE_HOME"] = str(cache_home)
    return env


def _timed(cmd: list[str], env: dict, timeout: float = 900.0) -> tuple[float, object]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    return time.perf_counter() - t0, proc


def _model_poles(path: Path) -> dict:
    model = json.loads(path.read_text())
    sigma, omega = model["sigma"], model["omega"]
    return dict(sigma=sigma, omega=omega)


def run_script(files: list[str], pairs: int) -> dict:
    wall, proc = _timed([sys.executable, "-c", SCRIPT, str(pairs), *files], _env(None))
    if proc.returncode:
        raise RuntimeError(f"the scipy script failed:\n{proc.stderr}")
    return dict(wall_s=wall, **json.loads(proc.stdout.strip().splitlines()[-1]))


def run_gqcar(files: list[str], pairs: str, cache_home: Path, out: Path) -> dict:
    cmd = [*GQCAR, "fit", *files, "--pairs", pairs, "-o", str(out)]
    wall, proc = _timed(cmd, _env(cache_home))
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return dict(wall_s=wall, **_model_poles(out))


def cli_checks(tmp: Path) -> list[dict]:
    """gqcar --help, every subcommand's --help and bad inputs: time, exit code, JAX imported?"""
    listing = subprocess.run([*GQCAR, "--help"], capture_output=True, text=True, cwd=ROOT).stdout
    block = listing.split("COMMAND", 2)[-1]
    commands = re.findall(r"^    ([a-z][a-z-]*)\s", block, flags=re.M)
    bad_csv = tmp / "bad.csv"
    bad_csv.write_text("excited,time_s,force_N,FL_mm\nFL,0.0,1.0,oops\n")
    cases = [("gqcar --help", ["--help"])]
    cases += [(f"gqcar {c} --help", [c, "--help"]) for c in commands]
    cases += [
        ("fit, missing file", ["fit", str(tmp / "missing.csv"), "-o", str(tmp / "m.json")]),
        ("fit, malformed CSV", ["fit", str(bad_csv), "-o", str(tmp / "m.json")]),
        ("fit, bad --pairs", ["fit", str(RIG), "--pairs", "three", "-o", str(tmp / "m.json")]),
    ]
    rows = []
    for label, argv in cases:
        wall, proc = _timed([sys.executable, "-c", JAX_PROBE, *argv], _env(tmp / "cli-cache"))
        probe = re.search(r"JAX_IMPORTED=(\d) EXIT=(\d+)", proc.stderr)
        rows.append(
            dict(
                case=label,
                wall_s=wall,
                exit=int(probe.group(2)) if probe else proc.returncode,
                jax_imported=bool(int(probe.group(1))) if probe else None,
                message=(proc.stderr.strip().splitlines() or [""])[0][:160],
            )
        )
    return rows


def _med(rows: list[dict]) -> float:
    return statistics.median(r["wall_s"] for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="repetitions of each timing (median)")
    ap.add_argument("--no-auto", action="store_true", help="skip the --pairs auto runs")
    args = ap.parse_args()
    files = sorted(str(p) for p in RIG.glob("*.csv"))
    tmp = Path(tempfile.mkdtemp(prefix="bench-cold-fit-"))
    warm = tmp / "warm-cache"
    runs: dict[str, list[dict]] = {k: [] for k in ("script", "fixed_cached", "fixed_empty")}
    if not args.no_auto:
        runs |= {"auto_cached": [], "auto_empty": []}
    try:
        # Fill the warm cache with every shape the timed runs compile.
        run_gqcar(files, "3", warm, tmp / "warmup.json")
        if not args.no_auto:
            run_gqcar(files, "auto", warm, tmp / "warmup.json")
        for rep in range(args.repeat):
            for key in runs:
                if key == "script":
                    row = run_script(files, 3)
                else:
                    pairs = "3" if key.startswith("fixed") else "auto"
                    cache = warm if key.endswith("cached") else tmp / f"empty-{key}-{rep}"
                    row = run_gqcar(files, pairs, cache, tmp / f"{key}.json")
                    if key.endswith("empty"):
                        shutil.rmtree(cache, ignore_errors=True)
                runs[key].append(row)
                print(f"[{rep}] {key:13s} {row['wall_s']:7.2f} s", flush=True)
        cli = cli_checks(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    script_s = _med(runs["script"])
    ratios = {
        "fixed_cached_over_script": _med(runs["fixed_cached"]) / script_s,
        "fixed_empty_over_script": _med(runs["fixed_empty"]) / script_s,
    }
    if not args.no_auto:
        ratios["auto_over_fixed_cached"] = _med(runs["auto_cached"]) / _med(runs["fixed_cached"])
        ratios["auto_over_fixed_empty"] = _med(runs["auto_empty"]) / _med(runs["fixed_empty"])
    targets = {
        "fixed_cached_over_script": TARGETS["cached"],
        "fixed_empty_over_script": TARGETS["empty"],
        "auto_over_fixed_cached": TARGETS["auto_over_fixed"],
        "auto_over_fixed_empty": TARGETS["auto_over_fixed"],
    }

    print("\n## Cold fit, data/fox-rig, fresh processes (median wall time)\n")
    print("| run | wall s | body mode sigma 1/s | body mode omega rad/s |")
    print("|---|---:|---:|---:|")
    for key, rows in runs.items():
        last = rows[-1]
        sig, om = last["sigma"], last["omega"]
        print(f"| {key} | {_med(rows):.2f} | {sig[0]:.4f} | {om[0]:.4f} |")
    print("\n| ratio | measured | target | met |")
    print("|---|---:|---:|:-:|")
    for k, v in ratios.items():
        print(f"| {k} | {v:.2f} | <= {targets[k]:g} | {'yes' if v <= targets[k] else 'no'} |")
    print("\nAll poles (sigma, omega):")
    for key, rows in runs.items():
        poles = zip(rows[-1]["sigma"], rows[-1]["omega"], strict=True)
        pairs = ", ".join(f"({s:.4f}, {w:.4f})" for s, w in poles)
        print(f"  {key}: {pairs}")
    print("\n## CLI without a fit (target <= 1 s, no JAX import)\n")
    print("| case | wall s | exit | imports JAX | first stderr line |")
    print("|---|---:|---:|:-:|---|")
    for r in cli:
        print(
            f"| {r['case']} | {r['wall_s']:.2f} | {r['exit']} | {r['jax_imported']} | "
            f"{r['message'][:70]} |"
        )

    out = dict(
        python=platform.python_version(),
        machine=platform.machine(),
        cpu_count=os.cpu_count(),
        load_average=os.getloadavg(),
        repeat=args.repeat,
        files=[Path(f).name for f in files],
        runs=runs,
        ratios=ratios,
        targets=targets,
        cli=cli,
    )
    path = Path(__file__).with_name("results_cold_fit.json")
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nwrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
