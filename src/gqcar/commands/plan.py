"""``gqcar plan``: predicted standard errors of a step-test campaign before it is run.

    gqcar plan [MODEL.json] [--car CAR.toml] --rate 100,200,500 --duration 1.5
               --force 1000 --noise-mm 0.01 [--tests FL,RL] [--wheel FL] [-o PLAN.json]

Without MODEL.json the bundled reference vehicle (modes below 30 Hz) stands in
for the car; with one, the fitted model does.  For each sample rate the
table gives the wheel hop of the full-order G with its standard error, |G_ii|
at the hop with its relative standard error and the mean relative standard
error of |G_ii| over 8-16 Hz, from the Fisher information of the fit at those
settings (white displacement noise, ideal step force).  The car defaults to
the paper's baseline (Tables 2-3).
"""

from __future__ import annotations

import argparse
import json
import math

from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.io.atomic import atomic_write_text, check_target  # light: no JAX for --help

__all__ = ["add_parser", "parse_list", "run"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="predict the hop-band standard errors of a step test before running it",
        description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", nargs="?", default=None, help="MODEL.json (default: reference vehicle)")
    p.add_argument("--car", default=None, help="car parameters TOML (default: paper baseline)")
    p.add_argument("--rate", default="100,200,500", help="sample rates in Hz, comma separated")
    p.add_argument("--duration", default="1.5", help="recording length per test in s")
    p.add_argument("--force", default="1000", help="step force in N")
    p.add_argument("--noise-mm", default="0.01", help="displacement noise (std) in mm")
    p.add_argument("--tests", default=",".join(CORNERS), help="corners stepped (all four or FL,RL)")
    p.add_argument("--wheel", default="FL", help="corner i of G_ii (default FL)")
    p.add_argument("-o", "--output", default=None, help="also write the rows as JSON")
    p.set_defaults(run=run)


def _number(flag: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{flag}: not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{flag}: must be a positive finite number, got {text!r}")
    return v


def parse_list(flag: str, text: str) -> list[float]:
    """``"100,200,500"`` -> [100.0, 200.0, 500.0]; :class:`InputError` naming the bad item."""
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(s == "" for s in items):
        raise InputError(f"{flag}: give comma-separated positive numbers, got {text!r}")
    return [_number(flag, s) for s in items]


def run(args) -> int:
    rates = parse_list("--rate", args.rate)
    duration = _number("--duration", args.duration)
    force = _number("--force", args.force)
    noise_m = _number("--noise-mm", args.noise_mm) * 1e-3
    tests = tuple(s.strip() for s in str(args.tests).split(","))
    bad = [c for c in tests if c not in CORNERS]
    if bad:
        raise InputError(f"--tests: unknown corner {bad[0]!r}; use {', '.join(CORNERS)}")
    if set(tests) != set(CORNERS) and set(tests) != {"FL", "RL"}:
        raise InputError(f"--tests: give all four corners or FL,RL, got {args.tests!r}")
    if args.wheel not in CORNERS:
        raise InputError(f"--wheel: must be one of {', '.join(CORNERS)}, got {args.wheel!r}")
    # checked before the (costly) plan, and as gqcar fit does: a missing folder is
    # refused, never created
    out = None if args.output is None else check_target(args.output)
    if args.car is not None:
        from gqcar.io.car_toml import read_car

        car = read_car(args.car)
    else:
        from gqcar.params import paper_baseline

        car = paper_baseline()
    if args.model is not None:
        from gqcar.io.model_json import read_model

        model = read_model(args.model)
        source = args.model
    else:
        from gqcar.plan import reference_model

        model = reference_model()
        source = "reference vehicle (FOX-like), modes below 30 Hz"

    from gqcar.plan import format_table, plan

    rows = plan(model, car, rates, duration, force, noise_m, tests=tests, wheel=args.wheel)
    print(
        f"gqcar plan: {source}; {model.n_pairs} pairs; tests {', '.join(tests)}; "
        f"{duration:g} s, {force:g} N step, noise {noise_m * 1e3:g} mm"
    )
    print(format_table(rows, args.wheel))
    if out is not None:
        atomic_write_text(out, json.dumps({"rows": [r.to_dict() for r in rows]}, indent=2) + "\n")
    return 0
