"""``gqcar demo`` from a fresh process, with an empty and with a warm compilation cache.

Issue 14's target: ``gqcar demo -o DIR`` (the README's main job) in at most 20 s
with an empty JAX compilation cache.  Every run is a fresh process timed from
the parent: wall clock, the child's CPU time (user + system, the steadier figure
on a shared machine) and the load average before and after.  The cache states
alternate run by run so that the machine's load hits both alike:

* ``cold``: ``EXPFIT_COMPILE_CACHE`` pointing at a new empty directory
  (:mod:`expfit._numerics`: every XLA program compiled afresh);
* ``warm``: the directory an earlier run filled.

``--src DIR`` (repeatable) runs the demo of another source tree (put first on
``PYTHONPATH``), e.g. a checkout of the previous commit beside this one, so that
before and after are measured side by side; without it, the installed ``gqcar``.
The demo prints the wall seconds of its steps (read, fit, build, errors,
studies, figures, write) on its last line; they are collected per run.

    python benchmarks/bench_demo.py                  # about 2-4 min on 2 loaded cores
    python benchmarks/bench_demo.py --repeat 2 --src /tmp/old/src --src src

BLAS threads are left as the environment sets them (the demo a user runs);
``--blas-threads 1`` sets ``OPENBLAS_NUM_THREADS`` (and OMP, MKL) for the children.

Writes ``benchmarks/results_demo.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
STEPS = re.compile(r"^\s*steps \(s\): (.*)$", re.M)


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_demo(src: str | None, cache: Path, out: Path, env_extra: dict[str, str]) -> dict:
    """One ``gqcar demo -o out`` in a fresh process: wall, CPU, load, the demo's steps."""
    env = dict(os.environ, EXPFIT_COMPILE_CACHE=str(cache), **env_extra)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(Path(src).resolve()), env.get("PYTHONPATH", "")])
    load0 = os.getloadavg()[0]
    c0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "gqcar.cli", "demo", "-o", str(out)],
        env=env,
        capture_output=True,
        text=True,
        cwd=tempfile.gettempdir(),  # the tree on PYTHONPATH, not the working directory
        check=False,
    )
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"demo failed (rc {proc.returncode}):\n{proc.stderr[-2000:]}")
    m = STEPS.search(proc.stdout)
    steps = {}
    if m:
        for item in m.group(1).split(", "):
            name, value = item.rsplit(" ", 1)
            steps[name] = float(value)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "load_before": load0,
        "load_after": os.getloadavg()[0],
        "steps_s": steps,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="cold/warm pairs per tree")
    ap.add_argument("--src", action="append", default=None, help="source tree(s) to compare")
    ap.add_argument("--blas-threads", type=int, default=None, help="OPENBLAS_NUM_THREADS")
    ap.add_argument("--out", default=str(HERE / "results_demo.json"))
    args = ap.parse_args(argv)
    env_extra = {}
    if args.blas_threads is not None:
        n = str(args.blas_threads)
        env_extra = {"OPENBLAS_NUM_THREADS": n, "OMP_NUM_THREADS": n, "MKL_NUM_THREADS": n}
    trees = args.src or [None]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-demo-") as tmp:
        tmp = Path(tmp)
        warm = {t: tmp / f"warm{k}" for k, t in enumerate(trees)}
        for k, t in enumerate(trees):  # fill each tree's warm cache once (not timed)
            run_demo(t, warm[t], tmp / f"fill{k}", env_extra)
        for r in range(args.repeat):
            for k, t in enumerate(trees):
                for state in ("cold", "warm"):
                    cache = warm[t] if state == "warm" else tmp / f"cold{k}-{r}"
                    row = run_demo(t, cache, tmp / f"out{k}-{state}-{r}", env_extra)
                    row.update(src=t or "installed", cache=state, repeat=r)
                    rows.append(row)
                    steps = ", ".join(f"{n} {v:.1f}" for n, v in row["steps_s"].items())
                    print(
                        f"{row['src']:>24} {state:4}  wall {row['wall_s']:6.1f} s  "
                        f"cpu {row['cpu_s']:6.1f} s  load {row['load_before']:.1f}->"
                        f"{row['load_after']:.1f}  [{steps}]",
                        flush=True,
                    )
    doc = {
        "benchmark": "gqcar demo, fresh process, empty (cold) and warm compilation cache",
        "target": "cold wall <= 20 s (issue 14)",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "blas_threads": args.blas_threads,
        "runs": rows,
    }
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
