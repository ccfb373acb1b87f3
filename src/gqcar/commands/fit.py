"""``gqcar fit``: step-test CSV files -> MODEL.json (CONTRACT section 3-4).

    gqcar fit CSV... [--pairs N|auto] [--no-constraints] [--max-pairs N] -o MODEL.json
              [--plot FILE.png]

Reads the step tests (CONTRACT section 1), fits the shared-pole exponential
model (eq. 1-5) with :func:`gqcar.identify.fit_step_tests`, prints the
readable table and writes MODEL.json (CONTRACT section 4) atomically, only on
success.  Default: automatic order with x(0) = 0, x'(0) = 0 and reciprocity
(lateral symmetry too for FL+RL only); see :mod:`gqcar.identify` for when to
use ``--no-constraints`` (a fixed low order such as the paper's j = 3).
"""

from __future__ import annotations

import json
from pathlib import Path

from gqcar.errors import InputError


def _pairs(text: str) -> int | str:
    if text.strip().lower() == "auto":
        return "auto"
    try:
        n = int(text)
    except ValueError:
        raise InputError(f"--pairs: expected a positive integer or 'auto', got {text!r}") from None
    if n < 1:
        raise InputError(f"--pairs: expected a positive integer or 'auto', got {text!r}")
    return n


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "fit",
        help="fit the shared-pole exponential model to step tests",
        description=__doc__.split("\n\n")[2],
    )
    p.add_argument("csv", nargs="+", help="step-test CSV files (or directories of *.csv)")
    p.add_argument("--pairs", default="auto", help="number of pairs j, or 'auto' (default)")
    p.add_argument(
        "--no-constraints",
        action="store_true",
        help="do not impose x(0)=0 and x'(0)=0 (reciprocity is kept)",
    )
    p.add_argument("--max-pairs", type=int, default=8, help="largest order tried by auto (8)")
    p.add_argument("-o", "--output", required=True, help="MODEL.json to write")
    p.add_argument("--plot", default=None, help="draw data and fit (Figure 5) to FILE.png")
    p.set_defaults(run=run)


def run(args) -> int:
    n_pairs = _pairs(args.pairs)
    if args.max_pairs < 1:
        raise InputError(f"--max-pairs: expected a positive integer, got {args.max_pairs}")
    out = Path(args.output)
    if out.is_dir():
        raise InputError(f"{out}: is a directory, expected the MODEL.json file to write")
    if not out.parent.exists():
        raise InputError(f"{out}: directory {out.parent} does not exist")
    if args.plot is not None and not Path(args.plot).parent.exists():
        raise InputError(f"{args.plot}: directory {Path(args.plot).parent} does not exist")

    from gqcar.identify import fit_step_tests
    from gqcar.io.steptest_csv import atomic_write_text, read_step_tests

    tests = read_step_tests(args.csv)
    try:
        ident = fit_step_tests(
            tests, n_pairs, constraints=not args.no_constraints, max_pairs=args.max_pairs
        )
    except InputError:
        raise
    except ValueError as err:  # the data cannot carry this fit (e.g. too many pairs)
        raise InputError(f"{', '.join(map(str, args.csv))}: {err}") from None
    print(ident.report())
    text = json.dumps(ident.to_model_json(), indent=1, allow_nan=False) + "\n"
    if args.plot is not None:
        from gqcar.plots.fit import plot_fit

        plot_fit(ident, args.plot)
    atomic_write_text(out, text)
    print(f"wrote {out}" + (f" and {args.plot}" if args.plot else ""))
    return 0
