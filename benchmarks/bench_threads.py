"""XLA CPU threading and the persistent compilation cache, measured side by side.

Every run is a fresh process (what a user's ``gqcar fit`` costs), watched for
the silent hang of jaxlib 0.10's batched LAPACK calls: a child that uses no
CPU for ``--stall`` seconds is killed and counted as a hang.  Settings
alternate run by run (A B A B ...) so that a change in machine load hits all
of them alike.

Tables:

1. threads -- ``PJRT_NPROC=1`` (expfit's default, see :func:`expfit.numerics`)
   against one XLA worker per usable core, with the compilation cache off:
   cold ``gqcar fit`` on four tests of different time steps (``--pairs 4``),
   on ``data/fox-rig`` (``--pairs 3`` and ``auto``), and, in one process
   after compilation, ``expfit.fit`` per call and ``expfit.refit_batch``
   datasets per second.
2. cache -- ``gqcar fit data/fox-rig/*.csv --pairs 3`` with the cache off,
   with an empty cache directory, and warm; then two processes started
   together on an empty directory (both must succeed, agree, and print no
   cache warning).

    python benchmarks/bench_threads.py               # about 10 min on 2 cores
    python benchmarks/bench_threads.py --quick       # one repetition, smoke run
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "data" / "fox-rig"
MIXED_DT_S = (0.002, 0.004, 0.006, 0.010)
CORNERS = ("FL", "FR", "RL", "RR")
TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")

STEADY = r"""
import json, sys, time
import numpy as np
import expfit

t, Y = [], []
for path in sys.argv[1:]:  # the step-test CSV of docs/formats.md, read with numpy
    a = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    keep = a["time_s"] >= 0
    t.append(a["time_s"][keep])
    Y.append(1e-3 * np.array([a[c][keep] for c in ("FL_mm", "FR_mm", "RL_mm", "RR_mm")]))
fit = expfit.fit(t, Y, n_pairs=4)
times = []
for _ in range(7):
    t0 = time.perf_counter(); expfit.fit(t, Y, n_pairs=4); times.append(time.perf_counter() - t0)
rng = np.random.default_rng(0)
t1 = np.asarray(t[-1]); Y1 = np.asarray(Y[-1])
prev = expfit.fit(t1, Y1, n_pairs=3)
Ys = Y1[None] + 1e-6 * rng.standard_normal((200,) + Y1.shape)
expfit.refit_batch(prev, t1, Ys)
rates = []
for _ in range(3):
    t0 = time.perf_counter()
    expfit.refit_batch(prev, t1, Ys)
    rates.append(200 / (time.perf_counter() - t0))
print(json.dumps(dict(fit_ms=1e3 * float(np.median(times)), refit_per_s=float(np.median(rates)),
                      sigma=[float(v) for v in fit.sigma])))
"""


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process (all its threads), from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S


def run_watched(cmd, env, *, stall_s: float, limit_s: float) -> dict:
    """Run ``cmd``; kill it when it uses no CPU for ``stall_s`` (a hang) or exceeds ``limit_s``."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last_cpu, last_change, cpu = 0.0, t0, 0.0
    outcome = "ok"
    while p.poll() is None:
        time.sleep(0.25)
        now = time.perf_counter()
        try:
            cpu = cpu_seconds(p.pid)
        except (FileNotFoundError, ProcessLookupError):
            break
        if cpu > last_cpu + 0.02:
            last_cpu, last_change = cpu, now
        if now - last_change > stall_s:
            outcome = "HANG"
        elif now - t0 > limit_s:
            outcome = "timeout"
        if outcome != "ok":
            p.kill()
            break
    out, err = p.communicate()
    wall = time.perf_counter() - t0
    if outcome == "ok" and p.returncode != 0:
        outcome = f"exit {p.returncode}"
    return dict(outcome=outcome, wall_s=wall, cpu_s=cpu, stdout=out, stderr=err)


def environment(threads: int | None, cache: str) -> dict:
    env = dict(os.environ)
    env.pop("EXPFIT_KEEP_XLA_FLAGS", None)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    if threads is None:
        env.pop("PJRT_NPROC", None)
    else:
        env["PJRT_NPROC"] = str(threads)
    env["EXPFIT_COMPILE_CACHE"] = cache
    return env


def make_mixed(folder: Path) -> list[str]:
    """Four step tests, one per corner, sampled at 0.002, 0.004, 0.006 and 0.010 s."""
    files = []
    for dt, corner in zip(MIXED_DT_S, CORNERS, strict=True):
        out = folder / f"dt{dt:g}"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "gqcar.cli",
                "simulate",
                "--dt",
                str(dt),
                "--duration",
                "1.5",
                "--noise",
                "0.01",
                "--seed",
                "3",
                "-o",
                str(out),
            ],
            check=True,
            capture_output=True,
        )
        target = folder / f"step_{corner}.csv"
        shutil.copy(out / f"step_{corner}.csv", target)
        files.append(str(target))
    return files


def fit_cmd(files, pairs, out):
    return [sys.executable, "-m", "gqcar.cli", "fit", *files, "--pairs", pairs, "-o", str(out)]


def summarize(runs: list[dict]) -> tuple[str, float | None]:
    ok = [r["wall_s"] for r in runs if r["outcome"] == "ok"]
    cpu = [r["cpu_s"] for r in runs if r["outcome"] == "ok"]
    bad = [r["outcome"] for r in runs if r["outcome"] != "ok"]
    med = statistics.median(ok) if ok else None
    text = f"{med:6.1f} ({statistics.median(cpu):5.1f} cpu)" if med is not None else "     -"
    return text + (f"  ({len(bad)}/{len(runs)} {','.join(sorted(set(bad)))})" if bad else ""), med


def threads_table(args, tmp: Path) -> None:
    ncpu = len(os.sched_getaffinity(0))
    settings = [("PJRT_NPROC=1", 1), (f"PJRT_NPROC={ncpu}", ncpu)]
    if args.taskset and shutil.which("taskset"):
        settings.append(("taskset -c 0", None))
    mixed = make_mixed(tmp / "mixed")
    rig = sorted(str(p) for p in RIG.glob("*.csv"))
    cases = [
        ("gqcar fit, 4 time steps, --pairs 4", fit_cmd(mixed, "4", tmp / "m.json")),
        ("gqcar fit fox-rig --pairs 3", fit_cmd(rig, "3", tmp / "m.json")),
        ("gqcar fit fox-rig --pairs auto", fit_cmd(rig, "auto", tmp / "m.json")),
    ]
    print(
        f"\n## XLA CPU threads ({ncpu} usable cores; cache off; median wall s of "
        f"{args.repeats} fresh processes, (CPU s); ratio of wall to PJRT_NPROC=1)\n"
    )
    header = f"| {'case':38s} | " + " | ".join(f"{name:>28s}" for name, _ in settings) + " |"
    print(header + "\n|" + "---|" * (len(settings) + 1))
    for label, cmd in cases:
        runs = {name: [] for name, _ in settings}
        for _ in range(args.repeats):
            for name, threads in settings:
                env = environment(threads if threads else 1, "off")
                full = ["taskset", "-c", "0", *cmd] if threads is None else cmd
                runs[name].append(run_watched(full, env, stall_s=args.stall, limit_s=args.limit))
        cells, base = [], None
        for name, _ in settings:
            text, med = summarize(runs[name])
            base = med if base is None else base
            ratio = f" x{med / base:4.2f}" if med and base else ""
            cells.append(f"{text}{ratio:>6s}")
        print(f"| {label:38s} | " + " | ".join(f"{c:>28s}" for c in cells) + " |", flush=True)
    # one process, after compilation
    rows = {name: [] for name, _ in settings}
    for _ in range(max(1, args.repeats - 1)):
        for name, threads in settings:
            cmd = [sys.executable, "-c", STEADY, *mixed]
            full = ["taskset", "-c", "0", *cmd] if threads is None else cmd
            r = run_watched(
                full, environment(threads or 1, "off"), stall_s=args.stall, limit_s=args.limit
            )
            rows[name].append(
                json.loads(r["stdout"].splitlines()[-1]) if r["outcome"] == "ok" else r["outcome"]
            )
    for key, label in (
        ("fit_ms", "expfit.fit 4 blocks j=4, ms/call"),
        ("refit_per_s", "refit_batch 200 x (4 x 151), 1/s"),
    ):
        cells, base = [], None
        for name, _ in settings:
            vals = [r[key] for r in rows[name] if isinstance(r, dict)]
            med = statistics.median(vals) if vals else None
            base = med if base is None else base
            ratio = f" x{med / base:4.2f}" if med and base else ""
            hangs = sum(not isinstance(r, dict) for r in rows[name])
            text = (f"{med:8.2f}" if med else "       -") + (f" ({hangs} hung)" if hangs else "")
            cells.append(text + f"{ratio:>6s}")
        print(f"| {label:38s} | " + " | ".join(f"{c:>28s}" for c in cells) + " |", flush=True)
    sig = {name: rows[name][0]["sigma"] for name, _ in settings if isinstance(rows[name][0], dict)}
    same = len({json.dumps(v) for v in sig.values()}) <= 1
    print(f"\nsigma identical across settings: {same}")


def cache_table(args, tmp: Path) -> None:
    rig = sorted(str(p) for p in RIG.glob("*.csv"))
    cmd = fit_cmd(rig, "3", tmp / "c.json")
    print(
        "\n## Persistent compilation cache (gqcar fit data/fox-rig/*.csv --pairs 3, "
        f"fresh processes, median wall s of {args.repeats})\n"
    )
    print("| cache | wall s | ratio to off |\n|---|---|---|")
    off, cold, warm = [], [], []
    for k in range(args.repeats):
        d = tmp / f"cache{k}"
        off.append(
            run_watched(cmd, environment(None, "off"), stall_s=args.stall, limit_s=args.limit)
        )
        cold.append(
            run_watched(cmd, environment(None, str(d)), stall_s=args.stall, limit_s=args.limit)
        )
        warm.append(
            run_watched(cmd, environment(None, str(d)), stall_s=args.stall, limit_s=args.limit)
        )
    base = None
    for label, runs in (("off", off), ("empty directory (cold)", cold), ("warm", warm)):
        text, med = summarize(runs)
        base = med if base is None else base
        print(
            f"| {label} | {text} | x{med / base:4.2f} |"
            if med and base
            else f"| {label} | {text} | |"
        )
    n_files = len(list((tmp / "cache0").glob("*-cache")))
    size = sum(p.stat().st_size for p in (tmp / "cache0").iterdir()) / 1e6
    print(f"\ncache entries after one fit: {n_files} ({size:.1f} MB)")
    # two processes at once on an empty directory
    shared = tmp / "shared"
    env = environment(None, str(shared))
    outs = [tmp / "p0.json", tmp / "p1.json"]
    procs = [
        subprocess.Popen(
            fit_cmd(rig, "3", o), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for o in outs
    ]
    results = [p.communicate(timeout=args.limit) + (p.returncode,) for p in procs]
    models = [json.loads(o.read_text()) if o.exists() else None for o in outs]
    same = models[0] is not None and models[0] == models[1]
    warned = [("cache" in err.lower()) for _, err, _ in results]
    print(
        f"two concurrent processes on an empty cache: exit {[r[2] for r in results]}, "
        f"identical MODEL.json: {same}, cache warnings: {warned}"
    )
    again = run_watched(
        fit_cmd(rig, "3", tmp / "p2.json"), env, stall_s=args.stall, limit_s=args.limit
    )
    print(
        f"third process on that directory: {again['outcome']}, {again['wall_s']:.2f} s, "
        f"identical: {json.loads((tmp / 'p2.json').read_text()) == models[0]}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one repetition (smoke run)")
    ap.add_argument("--stall", type=float, default=20.0, help="seconds without CPU = hang")
    ap.add_argument("--limit", type=float, default=300.0, help="seconds per run")
    ap.add_argument("--taskset", action="store_true", help="also run pinned to core 0")
    ap.add_argument("--only", choices=("threads", "cache"), default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats = 1
    import jax
    import jaxlib

    print(
        f"jax {jax.__version__}, jaxlib {jaxlib.__version__}, "
        f"{len(os.sched_getaffinity(0))} usable cores, load average "
        f"{os.getloadavg()[0]:.1f}"
    )
    with tempfile.TemporaryDirectory(prefix="bench-threads-") as tmp:
        if args.only in (None, "threads"):
            threads_table(args, Path(tmp))
        if args.only in (None, "cache"):
            cache_table(args, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
