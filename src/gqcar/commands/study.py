"""``gqcar study``: a parametric study of G_ii (paper section 10.1, Figures 12-15).

    gqcar study MODEL.json CAR.toml --vary KEY=V1,V2,... [--vary KEY=...]
                [--order 6] [--wheel FL] [--reduce]
                [--road A..H [--speed 20[,V...]] [--coherence independent] [--points N]]
                -o DIR

KEY is a dotted key of the car TOML, e.g. suspension.stiffness_N_per_mm.front;
values are absolute and unsigned (29.5 or "29.5 N/mm", in the key's unit),
changes (+25%, -10%) or fractions of the baseline (75%); a signed number
without % (+25) is refused as ambiguous.  The baseline is always the first
variant; several --vary give the cartesian product of their values.  Writes
DIR/study.csv (one row per variant), DIR/study.json (the same rows and why a
column is empty), DIR/study.png (Bode |G_ii| absolute and phase, and the
unit-step response, overlaid; at most 12 variants drawn, evenly picked,
baseline included) and prints the table.  The reduced model's wheel hop
(hop_r) is computed for up to 256 variants, for all with --reduce.  Progress
(variants finished) goes to stderr.

With --road (an ISO 8608 class; the car TOML needs its [geometry] table) every
variant also drives over the road at each --speed (m/s, default 20), the four
wheels with the wheelbase delay and the --coherence model of the two tracks
(independent, coherent, isotropic; default independent), and the table, CSV
and JSON gain the ride columns per speed and corner, for the generalized model
and the classic quarter car: W_k-weighted body acceleration RMS, dynamic tyre
load RMS (N and / static load), suspension travel RMS (docs/formats.md); and
DIR/study_ride.png plots comfort (worst-corner a_w) against road holding
(worst-corner relative tyre load), one point per variant and speed, numbered
as the table's # column (up to 12 numbered).  Without --road
nothing of this is computed (it costs far more than the G_ii features), and
--speed, --coherence and --points are refused.
"""

from __future__ import annotations

import argparse
import sys

from gqcar.commands.road_options import (
    add_road_arguments,
    check_points,
    check_road,
    require_geometry,
)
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
        help="parameter and values (absolute 29.5, change +25%%, fraction 75%%); repeat for a "
        "cartesian product",
    )
    p.add_argument("--order", type=int, default=None, help="reduced order (default 6)")
    p.add_argument("--wheel", default=None, help="FL, FR, RL or RR (default FL)")
    p.add_argument(
        "--reduce",
        action="store_true",
        help="reduce every variant (default: only up to 256 variants; ~3 ms each)",
    )
    add_road_arguments(
        p,
        only_with_road=True,
        road_metavar="CLASS",
        road_help="ISO 8608 road class A..H: add the ride metrics (needs [geometry] in CAR.toml)",
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="DIR", help="output folder (created if missing)"
    )
    p.set_defaults(run=run, method=None, proper="keep")


def _progress(stream=None):
    stream = sys.stderr if stream is None else stream  # at call time: stderr may be replaced
    tty = stream.isatty()

    def report(done: int, total: int) -> None:
        end = "\r" if tty and done < total else "\n"
        print(
            f"gqcar study: {done}/{total} variants ({100 * done // max(total, 1)}%)",
            end=end,
            file=stream,
            flush=True,
        )

    return report


def _short_label(label: str) -> str:
    return label.replace("suspension.", "").replace("unsprung.", "").replace("test.", "test ")


def _ride_settings(args, car):
    """``(RoadSpec, speeds)`` from --road/--speed/--coherence/--points, or ``(None, None)``."""
    extra = [f for f in ("speed", "coherence", "points") if getattr(args, f) is not None]
    if args.road is None:
        if extra:
            raise InputError(
                f"--{extra[0]}: only with --road CLASS (the ride metrics are computed on an "
                "ISO 8608 road), e.g. --road C"
            )
        return None, None
    from gqcar.ride.metrics import RoadSpec

    coherence, speeds = check_road(args.road, args.coherence or "independent", args.speed or "20")
    check_points(args.points)
    require_geometry(car, args.car, "gqcar study --road")
    return RoadSpec(str(args.road).strip().upper(), coherence), speeds


def run(args) -> int:
    import numpy as np

    from gqcar.commands.build import check_order, check_output_dir, settings
    from gqcar.io.car_toml import read_car
    from gqcar.io.model_json import check_static_compliance, read_model_with_covariance

    car = read_car(args.car)  # first: it never needs the numerical code
    road, speeds = _ride_settings(args, car)
    order, wheel, _ = settings(args, car)
    out = check_output_dir(args.output, "-o")
    model, covariance = read_model_with_covariance(args.model)
    from gqcar.study import parse_vary, run_study, variant_cars

    vary = [parse_vary(v) for v in args.vary]
    variant_cars(car, vary)  # every value checked before anything is computed
    check_static_compliance(model, car, str(args.model))
    check_order(model, car, order, wheel, str(args.model))
    try:
        result = run_study(
            model,
            car,
            vary,
            order=order,
            wheel=wheel,
            progress=_progress(),
            reduce=True if args.reduce else "auto",
            road=road,
            speeds_mps=speeds,
            ride_points=args.points,
        )
    except InputError:
        raise
    except ValueError as e:  # the data cannot carry this chain
        raise InputError(f"{args.model}: {' '.join(str(e).split())}") from None

    import json

    from gqcar.io.atomic import atomic_write_text
    from gqcar.plots.response import plot_variants

    out.mkdir(parents=True, exist_ok=True)
    n = len(result)
    pick = np.unique(np.round(np.linspace(0, n - 1, min(n, MAX_DRAWN))).astype(int))
    labels = [_short_label(result.labels[k]) for k in pick]
    responses = {lab: result.response[k] for lab, k in zip(labels, pick, strict=True)}
    steps = {lab: result.step[k] for lab, k in zip(labels, pick, strict=True)}
    i = "FL FR RL RR".split().index(wheel) + 1
    title = f"G_{i}{i} ({wheel}): {n} variants" + (
        f" ({len(pick)} drawn, all in study.csv)" if len(pick) < n else ""
    )
    band = None
    if covariance is not None:
        # The data's own doubt, for scale: the 95 % band of the unvaried car's full-order
        # G_ii from the fit's covariance (the variants move G by design, not by noise).
        from gqcar.uncertainty import propagate

        unc = propagate(model, covariance, car, wheel, result.freq_hz, order=None)
        band = ("95 % band, baseline (fit)", unc.freq_hz, *unc.band())
    written = []
    try:
        atomic_write_text(out / "study.csv", result.to_csv())
        written.append(out / "study.csv")
        atomic_write_text(out / "study.json", json.dumps(result.to_dict(), indent=1) + "\n")
        written.append(out / "study.json")
        plot_variants(result.freq_hz, responses, result.t_s, steps, out / "study.png", title, band)
        if result.ride is not None:
            from gqcar.ride.study import plot_comfort_vs_road_holding

            written.append(out / "study.png")
            # the row number of study.csv / the table: full labels would cover the points
            plot_comfort_vs_road_holding(
                result.ride, [str(k) for k in range(n)], out / "study_ride.png"
            )
            written.append(out / "study_ride.png")
    except BaseException:
        for p in written:  # no partial set of outputs
            p.unlink(missing_ok=True)
        raise
    print(result.format_table())
    tm = result.timings_s
    ride_time = f", ride {tm['ride']:.2f} s" if "ride" in tm else ""
    files = [out / "study.csv", out / "study.json", out / "study.png"]
    if result.ride is not None:
        files.append(out / "study_ride.png")
    print(
        f"{n} variants in {tm['total']:.2f} s (batched kernel {tm['kernel']:.2f} s, "
        f"reductions {tm['reduce']:.2f} s{ride_time}); wrote "
        f"{', '.join(str(f) for f in files[:-1])} and {files[-1]}"
    )
    return 0
