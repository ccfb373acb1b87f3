"""``gqcar fit``: step-test CSV files -> MODEL.json (``docs/formats.md``).

    gqcar fit CSV... [--pairs N|auto] [--input measured|step] [--trigger auto|SECONDS]
              [--no-constraints] [--residues rank_one|free] [--max-pairs N]
              -o MODEL.json [--plot FILE.png]

Reads the step tests (step-test CSV format), fits the shared-pole model to the
recorded force histories with :func:`gqcar.identify.fit_step_tests`, prints the
reader's notes and the readable table, and writes MODEL.json atomically, only on
success.  Default: automatic order, the measured force as the input (an ideal
step where the force is one), a residual compliance for the modes above the
band, reciprocity (and lateral symmetry for FL+RL only), x'(0) free, and
rank-one residues (one complex mode shape per mode, ``--residues free`` for a
residue per channel; kept free where the data reject rank one).
``--input step`` takes every force as an ideal step of its nominal size (the
paper's eq. 1).  ``--no-constraints`` fits every recorded channel on its own
coefficients (no reciprocity ties, no x'(0) = 0; the poles stay shared): a
check of the data's reciprocity, not a better model.
"""

from __future__ import annotations

import json
from pathlib import Path

from gqcar.errors import InputError
from gqcar.io.atomic import check_target  # light: no JAX for --help
from gqcar.steptests import INPUT_MODELS  # light: no JAX for --help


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
        "--input",
        default="measured",
        help="measured (default: the recorded force history is the input) or step "
        "(every force an ideal step of its nominal size)",
    )
    p.add_argument(
        "--trigger",
        default=None,
        help="where the step is: auto (found from the force per test) or a time in s of "
        "the files' clock (default: time_s = 0)",
    )
    p.add_argument(
        "--no-constraints",
        action="store_true",
        help="no reciprocity ties and no x'(0)=0: every recorded channel on its own "
        "coefficients (poles shared; lateral symmetry kept for FL+RL)",
    )
    p.add_argument(
        "--residues",
        default=None,
        help="rank_one (default with reciprocity: one complex mode shape per mode, "
        "residues psi psi^T) or free (every channel its own residues)",
    )
    p.add_argument("--max-pairs", type=int, default=8, help="largest order tried by auto (8)")
    p.add_argument("-o", "--output", required=True, help="MODEL.json to write")
    p.add_argument("--plot", default=None, help="draw data and fit (Figure 5) to FILE.png")
    p.set_defaults(run=run)


def run(args) -> int:
    n_pairs = _pairs(args.pairs)
    if args.max_pairs < 1:
        raise InputError(f"--max-pairs: expected a positive integer, got {args.max_pairs}")
    input_model = args.input.strip().lower()
    if input_model not in INPUT_MODELS:
        raise InputError(f"--input: expected one of {', '.join(INPUT_MODELS)}, got {args.input!r}")
    residues = None if args.residues is None else args.residues.strip().lower()
    if residues is not None and residues not in ("rank_one", "free"):
        raise InputError(f"--residues: expected rank_one or free, got {args.residues!r}")
    if residues == "rank_one" and args.no_constraints:
        raise InputError(
            "--residues rank_one needs reciprocity, which --no-constraints drops; give one of them"
        )
    out = Path(args.output)
    if out.is_dir():
        raise InputError(f"{out}: is a directory, expected the MODEL.json file to write")
    if not out.parent.exists():
        raise InputError(f"{out}: directory {out.parent} does not exist")
    # every output path is checked here, before the fit: a bad one must not cost a fit
    if args.plot is not None:
        plot = Path(args.plot)
        if not plot.parent.exists():
            raise InputError(f"{plot}: directory {plot.parent} does not exist")
        check_target(plot)  # an existing folder, or a parent that is a file
        if plot.resolve() == out.resolve():
            raise InputError(f"{plot}: --plot names the MODEL.json of -o; give another file")

    from gqcar.io.steptest_csv import atomic_write_text, parse_trigger, read_step_tests

    trigger = None if args.trigger is None else parse_trigger(args.trigger)
    tests = read_step_tests(args.csv, trigger_s=trigger)  # bad input stops here, before JAX
    from gqcar.identify import fit_step_tests

    for note in getattr(tests, "notes", ()):
        print(f"note: {note}")
    try:
        ident = fit_step_tests(
            tests,
            n_pairs,
            input=input_model,
            constraints=not args.no_constraints,
            reciprocity=not args.no_constraints,
            max_pairs=args.max_pairs,
            residues=residues,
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
