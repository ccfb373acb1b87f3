"""A small mutation check: how many deliberately broken versions of a module the tests catch.

Usage (from the repository root; nothing in the tree is modified)::

    python benchmarks/mutation_check.py src/gqcar/chain.py tests/test_chain.py tests/test_build.py \
        --max 40 --seed 0 --json mutation-chain.json
    # re-run chosen sites (e.g. the survivors) against other tests; -k selects tests
    python benchmarks/mutation_check.py src/gqcar/chain.py tests/test_mutation_gaps.py \
        --sites 103,323 -k "not gradient"

The tree (``src``, ``tests``, ``data``, ``pyproject.toml``) is copied into a temporary
directory; each mutant rewrites the module there, the given test files run with ``-x``
against the copy (``PYTHONPATH`` first, so an editable install of the original tree is
not what they import) and the mutant is *killed* when pytest fails or times out,
*survived* when every selected test passes.  The unmutated module, written back through
the same ``ast.unparse`` round trip, runs first: it must pass, or the check stops.

Mutation operators (one change per mutant, on the module's AST):

* arithmetic swaps ``+ <-> -``, ``* <-> /``, ``** -> *``, ``@`` left alone;
* comparison flips ``< <-> >=``, ``> <-> <=``, ``== <-> !=``, ``is <-> is not``,
  ``in <-> not in``; ``and <-> or``; ``not x -> x``; unary minus dropped;
* numeric constants ``c -> c + 1`` (integers) or ``c -> 2 c`` (floats; ``0.0 -> 1.0``),
  ``True <-> False``;
* a statement (assignment, augmented assignment, bare call, return, raise) replaced by
  ``pass`` (a ``return x`` by ``return None``).

Docstrings, annotations and ``__all__`` are not mutated.  With ``--max N`` a random
sample of N sites (``--seed``) is run; the report lists every survivor with its line, so
that each can be judged an equivalent mutant or a test gap.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_BIN_SWAP = {
    ast.Add: ast.Sub,
    ast.Sub: ast.Add,
    ast.Mult: ast.Div,
    ast.Div: ast.Mult,
    ast.FloorDiv: ast.Mult,
    ast.Pow: ast.Mult,
}
_CMP_SWAP = {
    ast.Lt: ast.GtE,
    ast.GtE: ast.Lt,
    ast.Gt: ast.LtE,
    ast.LtE: ast.Gt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
    ast.Is: ast.IsNot,
    ast.IsNot: ast.Is,
    ast.In: ast.NotIn,
    ast.NotIn: ast.In,
}
_STMT_KINDS = (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Expr, ast.Return, ast.Raise)


@dataclass
class Site:
    index: int
    line: int
    kind: str
    description: str


def _skip_ids(tree: ast.AST) -> set[int]:
    """Nodes never mutated: docstrings, annotations, ``__all__``."""
    skip: set[int] = set()

    def mark(node: ast.AST | None) -> None:
        if node is not None:
            skip.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                if isinstance(body[0].value.value, str):
                    mark(body[0])
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            mark(node.returns)
            for a in [*node.args.args, *node.args.kwonlyargs, *node.args.posonlyargs]:
                mark(a.annotation)
            for a in (node.args.vararg, node.args.kwarg):
                if a is not None:
                    mark(a.annotation)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            mark(node)
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            mark(node)  # bare string literals (attribute docstrings)
    return skip


def _candidates(tree: ast.AST):
    """(node, kind, description, apply) per mutation site, in a deterministic order."""
    skip = _skip_ids(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN_SWAP:
            new = _BIN_SWAP[type(node.op)]
            out.append((line, "arith", f"{type(node.op).__name__} -> {new.__name__}", node, new))
        elif isinstance(node, ast.Compare):
            for k, op in enumerate(node.ops):
                if type(op) in _CMP_SWAP:
                    new = _CMP_SWAP[type(op)]
                    desc = f"{type(op).__name__} -> {new.__name__}"
                    out.append((line, "compare", desc, node, (k, new)))
        elif isinstance(node, ast.BoolOp):
            new = ast.Or if isinstance(node.op, ast.And) else ast.And
            out.append((line, "bool", f"{type(node.op).__name__} -> {new.__name__}", node, new))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not | ast.USub):
            out.append((line, "unary", f"drop {type(node.op).__name__}", node, None))
        elif isinstance(node, ast.Constant) and not isinstance(node.value, str | bytes):
            v = node.value
            if isinstance(v, bool):
                out.append((line, "const", f"{v} -> {not v}", node, not v))
            elif isinstance(v, int):
                out.append((line, "const", f"{v} -> {v + 1}", node, v + 1))
            elif isinstance(v, float):
                nv = 1.0 if v == 0.0 else 2.0 * v
                out.append((line, "const", f"{v!r} -> {nv!r}", node, nv))
        if isinstance(node, _STMT_KINDS) and id(node) not in skip:
            what = type(node).__name__
            if isinstance(node, ast.Return):
                if node.value is None:
                    continue
                desc = "return x -> return None"
            else:
                desc = f"delete {what}"
            out.append((line, "delete", desc, node, None))
    return out


def _apply(tree: ast.Module, index: int) -> ast.Module:
    """A copy of ``tree`` with mutation site ``index`` applied."""
    tree = copy.deepcopy(tree)
    line, kind, _desc, node, arg = _candidates(tree)[index]
    if kind == "arith":
        node.op = arg()
    elif kind == "compare":
        k, new = arg
        node.ops[k] = new()
    elif kind == "bool":
        node.op = arg()
    elif kind == "unary":
        _replace(tree, node, node.operand)
    elif kind == "const":
        node.value = arg
    elif kind == "delete":
        if isinstance(node, ast.Return):
            node.value = ast.Constant(value=None)
        else:
            _replace_stmt(tree, node)
    return ast.fix_missing_locations(tree)


def _replace(tree: ast.AST, old: ast.AST, new: ast.AST) -> None:
    for parent in ast.walk(tree):
        for field, value in ast.iter_fields(parent):
            if value is old:
                setattr(parent, field, new)
                return
            if isinstance(value, list):
                for i, item in enumerate(value):
                    if item is old:
                        value[i] = new
                        return
    raise RuntimeError("node not found")


def _replace_stmt(tree: ast.AST, old: ast.stmt) -> None:
    _replace(tree, old, ast.Pass())


def _run_tests(
    work: Path, tests: list[str], timeout_s: float, select: str | None = None
) -> tuple[str, float, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(work / "src") + os.pathsep + env.get("PYTHONPATH", "")
    # one compile cache for every mutant and every invocation (unchanged kernels load)
    env.setdefault("EXPFIT_COMPILE_CACHE", str(Path(tempfile.gettempdir()) / "mutation-jax-cache"))
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "-p",
        "no:xdist",
        "-o",
        "addopts=-m 'not stress and not validation'",
        *(["-k", select] if select else []),
        *tests,
    ]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(
            cmd, cwd=work, env=env, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    tail = (p.stdout + p.stderr).strip().splitlines()
    last = tail[-1] if tail else ""
    # 5: no tests collected (treated as a failure of the harness, not a kill)
    status = {0: "survived", 5: "error"}.get(p.returncode, "killed")
    return status, time.perf_counter() - t0, last


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "module", help="module to mutate, relative to the tree, e.g. src/gqcar/chain.py"
    )
    ap.add_argument("tests", nargs="+", help="test files to run against each mutant")
    ap.add_argument("--tree", default=str(ROOT), help="tree to copy (default: this checkout)")
    ap.add_argument("--max", type=int, default=0, help="run a random sample of this many sites")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per test run")
    ap.add_argument("--sites", help="comma-separated site indices to run (e.g. the survivors)")
    ap.add_argument("-k", dest="select", help="pytest -k expression to select tests")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--list", action="store_true", help="list the sites and stop")
    args = ap.parse_args(argv)

    tree_dir = Path(args.tree).resolve()
    source = (tree_dir / args.module).read_text()
    tree = ast.parse(source)
    cands = _candidates(tree)
    sites = [Site(i, c[0], c[1], c[2]) for i, c in enumerate(cands)]
    chosen = list(sites)
    if args.sites:
        wanted = {int(x) for x in args.sites.split(",")}
        chosen = [s for s in sites if s.index in wanted]
    if args.max and len(chosen) > args.max:
        chosen = sorted(random.Random(args.seed).sample(chosen, args.max), key=lambda s: s.index)
    print(f"{args.module}: {len(sites)} mutation sites, running {len(chosen)}", flush=True)
    if args.list:
        for s in chosen:
            print(f"  #{s.index:4d} line {s.line:4d} {s.kind:8s} {s.description}")
        return 0

    with tempfile.TemporaryDirectory(prefix="mutation-") as tmp:
        work = Path(tmp)
        for name in ("src", "tests", "data", "docs", "benchmarks", "notebooks"):
            if (tree_dir / name).exists():
                shutil.copytree(tree_dir / name, work / name, dirs_exist_ok=True)
        for name in ("pyproject.toml", "README.md"):
            if (tree_dir / name).exists():
                shutil.copy2(tree_dir / name, work / name)
        target = work / args.module
        target.write_text(ast.unparse(tree) + "\n")
        status, secs, last = _run_tests(work, args.tests, args.timeout, args.select)
        print(f"control (unmutated, unparsed): {status} in {secs:.0f} s  {last}", flush=True)
        if status != "survived":
            print("the unmutated module fails its tests: stopping", file=sys.stderr)
            return 1
        results = []
        for n, s in enumerate(chosen, 1):
            try:
                mutated = ast.unparse(_apply(tree, s.index))
            except Exception as err:  # noqa: BLE001 - a site that cannot be rewritten
                print(f"  #{s.index} not applicable: {err}")
                continue
            target.write_text(mutated + "\n")
            status, secs, last = _run_tests(work, args.tests, args.timeout, args.select)
            results.append({**asdict(s), "status": status, "seconds": round(secs, 1)})
            print(
                f"[{n}/{len(chosen)}] #{s.index:4d} line {s.line:4d} {s.kind:8s} "
                f"{s.description:28s} {status:8s} {secs:5.0f} s",
                flush=True,
            )
        target.write_text(ast.unparse(tree) + "\n")

    counts = {k: sum(r["status"] == k for r in results) for k in ("killed", "survived", "timeout")}
    counts["error"] = len(results) - sum(counts.values())
    print(f"\n{args.module}: {len(results)} mutants: {counts}")
    for r in results:
        if r["status"] == "survived":
            print(f"  SURVIVED #{r['index']} line {r['line']}: {r['kind']} {r['description']}")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"module": args.module, "tests": args.tests, "sites": len(sites),
                 "counts": counts, "results": results},
                indent=2,
            )
            + "\n"
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
