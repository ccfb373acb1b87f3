"""``gqcar study``: a parametric study of G_ii (paper section 10.1, Figures 12-15).

    gqcar study MODEL.json CAR.toml --vary KEY=V1,V2,... [--vary KEY=...]
                [--order 6] [--wheel FL] -o DIR

KEY is a dotted key of the car TOML, e.g. ``suspension.stiffness_N_per_mm.front``;
values are absolute (``29.5``, TOML units), changes (``+25%``, ``-10%``) or
fractions of the baseline (``75%``).  The baseline is always the first variant;
several ``--vary`` give the cartesian product of their values.  Writes
``DIR/study.csv`` (one row per variant), ``DIR/study.png`` (Bode |G_ii| absolute
and phase, and the unit-step response, overlaid; at most 12 variants drawn,
evenly picked, baseline included) and prints the table.  Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gqcar.errors import InputError

MAX_DRAWN = 12
"""Variants drawn in the overlay figure (all are in the CSV)."""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "study",
        help="parametric study: Bode/step overlays and a table per variant",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="MODEL.json from `gqcar fit`")
    p.add_argument("car", help="car parameters TOML (the baseline)")
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="parameter and values (absolute, +25%%, 75%%); repeat for a cartesian product",
    )
    p.add_argument("--order", type=int, default=None, help="reduced order (default 6)")
    p.add_argument("--wheel", default=None, help="FL, FR, RL or RR (default FL)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    p.set_defaults(run=run, method=None, proper="keep")


def _progress(stream=None):
    stream = sys.stderr if stream is None else stream  # at call time: stderr may be replaced
    tty = stream.isatty()

    def report(done: int, total: int) -> None:
        end = "\r" if tty and done < total else "\n"
        print(
            f"gqcar study: {done}/{total} ({100 * done // max(total, 1)}%)",
            end=end,
            file=stream,
            flush=True,
        )

    return report


def _short_label(label: str) -> str:
    return label.replace("suspension.", "").replace("unsprung.", "").replace("test.", "test ")


def run(args) -> int:
    from gqcar.commands.build import read_model, settings
    from gqcar.io.car_toml import read_car
    from gqcar.study import parse_vary, run_study

    model = read_model(args.model)
    car = read_car(args.car)
    order, wheel, _ = settings(args, car)
    vary = [parse_vary(v) for v in args.vary]
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    try:
        result = run_study(model, car, vary, order=order, wheel=wheel, progress=_progress())
    except InputError:
        raise
    except ValueError as e:  # e.g. a model fitted without constraints
        raise InputError(f"{args.model}: {str(e).splitlines()[0]}") from None

    from gqcar.io.steptest_csv import atomic_write_text
    from gqcar.plots.response import plot_variants

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "study.csv", result.to_csv())
    n = len(result)
    pick = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_DRAWN))).astype(int))
    labels = [_short_label(result.labels[k]) for k in pick]
    responses = {lab: result.response[k] for lab, k in zip(labels, pick, strict=True)}
    steps = {lab: result.step[k] for lab, k in zip(labels, pick, strict=True)}
    i = "FL FR RL RR".split().index(wheel) + 1
    title = f"G_{i}{i} ({wheel}): {n} variants" + (
        f" ({len(pick)} drawn, all in study.csv)" if len(pick) < n else ""
    )
    plot_variants(result.freq_hz, responses, result.t_s, steps, out / "study.png", title)
    print(result.format_table())
    tm = result.timings_s
    print(
        f"{n} variants in {tm['total']:.2f} s (batched kernel {tm['kernel']:.2f} s, "
        f"reductions {tm['reduce']:.2f} s); wrote {out / 'study.csv'} and {out / 'study.png'}"
    )
    return 0
