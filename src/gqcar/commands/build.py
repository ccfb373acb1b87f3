"""``gqcar build``: the chain H -> Hf -> Hn -> G and the reduced model of G_ii.

    gqcar build MODEL.json CAR.toml [--order 6] [--wheel FL] [--method matchdc|truncate]
                [--band LO_HZ HI_HZ | --plain] [--proper keep|drop] [--compare MODEL2.json]
                -o RESULT.json [--plot DIR]

Order, wheel and method default to the car TOML's optional [reduction]
table, else 6, FL, matchdc; flags override.  --proper keep (default) keeps
the feedthrough of the DC-matched reduced model; drop removes the s^n
numerator term as the paper did by hand (Appendix C).  The reduction balances
G_ii over 0.5-20 Hz (frequency-limited balanced reduction; --band LO_HZ HI_HZ
another band), which kept the wheel hop best on a sweep of random vehicles
(docs/warnings.md); --plain balances over all frequencies as the paper's
balred did.  G_red is checked against the full-order G_ii (the measured
error, its poles, its wheel hop); a warning names the order that passes.  --plot DIR writes
Figure 11 (G_red vs full G_ii) and Figure 17 (vs the classic quarter car)
into DIR, which is created if missing (a file of that name is an error).
With the fit's covariance the report gives standard errors, names the
frequency range the recording supports and warns when the wheel hop or a
pole of G_red lies outside it; --compare MODEL2.json (the same tests fitted
at order j+1) adds the model-form comparison of the two orders.

Before anything is computed: the inputs are read and checked (the car TOML
with its plausibility checks, the flags, MODEL.json, the output paths),
then the model is checked against the car (static deflection per newton
against the test springs, gqcar.io.model_json).  RESULT.json is written
last, atomically; on any failure no output file is left behind.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gqcar.corners import CORNERS
from gqcar.errors import InputError
from gqcar.io.car_toml import REDUCTION_METHODS
from gqcar.io.model_json import read_model, read_model_document, read_model_with_covariance

__all__ = [
    "METHODS",
    "check_output_dir",
    "check_output_file",
    "fit_context",
    "read_model",
    "reduction_band",
    "run",
    "settings",
]

METHODS = REDUCTION_METHODS
PROPER = ("keep", "drop")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "build",
        help="chain H -> Hn -> G and balanced reduction of G_ii",
        description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="MODEL.json from gqcar fit")
    p.add_argument("car", help="car parameters TOML (docs/formats.md)")
    p.add_argument("--order", type=int, default=None, help="reduced order (default 6)")
    p.add_argument("--wheel", default=None, help="FL, FR, RL or RR (default FL)")
    p.add_argument("--method", default=None, help="matchdc (default) or truncate")
    p.add_argument("--proper", default="keep", help="keep (default) or drop the s^n term")
    band = p.add_mutually_exclusive_group()
    band.add_argument(
        "--band",
        nargs=2,
        type=float,
        default=None,
        metavar=("LO_HZ", "HI_HZ"),
        help="balance G_ii over this band (default 0.5 20)",
    )
    band.add_argument(
        "--plain",
        action="store_true",
        help="plain balanced reduction over all frequencies (the paper's balred)",
    )
    p.add_argument("-o", "--output", required=True, help="RESULT.json to write")
    p.add_argument(
        "--plot", default=None, metavar="DIR", help="write Figures 11 and 17 into DIR (created)"
    )
    p.add_argument(
        "--compare",
        default=None,
        metavar="MODEL2.json",
        help="the same tests fitted at order j+1: compare the model forms (j vs j+1)",
    )
    p.set_defaults(run=run)


def check_output_file(path: str, what: str = "-o") -> Path:
    """An output file path whose folder exists; :class:`InputError` otherwise (nothing written)."""
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{out}: is a directory; {what} needs a file name")
    parent = out.parent
    if not parent.exists():
        raise InputError(f"{out}: folder {parent} does not exist (create it first)")
    if not parent.is_dir():
        raise InputError(f"{out}: {parent} is a file, not a folder")
    return out


def check_output_dir(path: str, what: str = "--plot") -> Path:
    """An output folder: existing, or creatable (its nearest existing ancestor is a folder)."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"{d}: exists and is a file; {what} needs a folder")
    for parent in d.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{d}: {parent} is a file, not a folder")
            break
    return d


def _order_limit_message(order, limit: int) -> str:
    return f"--order: must be an integer from 1 to {limit} for this model and car, got {order}"


def settings(args, car) -> tuple[int, str, str]:
    """Order, wheel, method: flag, else the TOML's [reduction], else 6 / FL / matchdc.

    The order's upper limit needs the model; :func:`run` checks it (same wording as here).
    """
    red = car.extra.get("reduction", {}) if car.extra else {}
    order = args.order if args.order is not None else red.get("order", 6)
    wheel = args.wheel if args.wheel is not None else red.get("wheel", "FL")
    method = args.method if args.method is not None else red.get("method", "matchdc")
    wheel = str(wheel).upper()
    if wheel not in CORNERS:
        raise InputError(f"--wheel: must be one of {', '.join(CORNERS)}, got {wheel!r}")
    if method not in METHODS:
        raise InputError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if getattr(args, "proper", "keep") not in PROPER:
        raise InputError(f"--proper: must be one of {', '.join(PROPER)}, got {args.proper!r}")
    return int(order), wheel, method


def reduction_band(args) -> tuple[float, float] | None:
    """``--band LO HI`` (checked), None for ``--plain``, else the build's default band."""
    import math

    from gqcar.build import DEFAULT_REDUCTION_BAND_HZ

    if getattr(args, "plain", False):
        return None
    band = getattr(args, "band", None)
    if band is None:
        return DEFAULT_REDUCTION_BAND_HZ
    lo, hi = (float(x) for x in band)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
        raise InputError(
            f"--band: needs two frequencies 0 <= LO_HZ < HI_HZ, got {lo:g} {hi:g}; "
            "e.g. --band 0.5 20"
        )
    return (lo, hi)


def order_limit(model, car, wheel: str, band_hz: tuple[float, float] | None = None) -> int:
    """Largest reduced order of G_ii: its numerically minimal order (Hankel values > 1e-14 s1).

    The same with ``band_hz``: an order above the states the band gramians see is the
    plain reduction (:func:`gqcar.lti.reduction.balred`)."""
    import numpy as np

    from gqcar.chain import ground_to_body
    from gqcar.corners import corner_index
    from gqcar.lti.reduction import hankel_singular_values

    i = corner_index(wheel)
    g = ground_to_body(model, car).subsystem(i, i)
    hsv = hankel_singular_values(g)
    return int(np.sum(hsv > 1e-14 * hsv[0])) if hsv.size else 0


def check_order(
    model, car, order: int, wheel: str, source: str, band_hz: tuple[float, float] | None = None
) -> None:
    """``1 <= order <= order_limit``, one message for both ends."""
    try:
        limit = order_limit(model, car, wheel, band_hz)
    except ValueError as e:  # the chain itself cannot be built for this model
        raise InputError(f"{source}: {' '.join(str(e).split())}") from None
    if not 1 <= order <= limit:
        raise InputError(_order_limit_message(order, limit))


def fit_context(path, doc: dict | None = None):
    """``((dt_s, duration_s) | None, order-selection rows)`` from a MODEL.json already read.

    The sampling is the coarsest ``dt_s`` and the shortest ``duration_s`` of the
    file's ``tests`` (written by ``gqcar fit``), for :class:`gqcar.build.Sampling`;
    None when the file names none (a hand-made model).  A ``tests`` entry that is
    there but malformed is an :class:`InputError` naming the file and the key.
    No numerical code is loaded.
    """
    import math

    if doc is None:
        doc = read_model_document(path)
    tests = doc.get("tests")
    rows = doc.get("order_selection") or []
    rows = [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []
    if not isinstance(tests, dict) or not tests:
        return None, rows
    dts, durations = [], []
    for corner, t in tests.items():
        for key, into in (("dt_s", dts), ("duration_s", durations)):
            v = t.get(key) if isinstance(t, dict) else None
            number = isinstance(v, int | float) and not isinstance(v, bool)
            if not number or not math.isfinite(v) or v <= 0:
                raise InputError(
                    f"{path}: tests.{corner}.{key}: must be a positive number (s), got {v!r}; "
                    "refit with gqcar fit or remove the tests entry"
                )
            into.append(float(v))
    if min(durations) <= max(dts):
        raise InputError(
            f"{path}: tests: the shortest duration_s {min(durations):g} s is not longer than "
            f"the coarsest dt_s {max(dts):g} s; refit with gqcar fit"
        )
    return (max(dts), min(durations)), rows


def run(args) -> int:
    from gqcar.io.car_toml import read_car
    from gqcar.io.model_json import check_static_compliance

    car = read_car(args.car)  # first: it never needs the numerical code
    order, wheel, method = settings(args, car)
    doc = read_model_document(args.model)  # read once: the model and the fit's context
    model, covariance = read_model_with_covariance(args.model, doc)
    sampling, order_rows = fit_context(args.model, doc)
    other = None
    if args.compare is not None:
        other = read_model(args.compare)
        if other.n_pairs == model.n_pairs:
            raise InputError(
                f"{args.compare}: --compare: has {other.n_pairs} pairs like {args.model}; "
                f"give the fit of the same tests at order {model.n_pairs + 1}"
            )
    band_hz = reduction_band(args)
    out = check_output_file(args.output)
    plot_dir = None if args.plot is None else check_output_dir(args.plot)
    check_static_compliance(model, car, str(args.model))
    if order < 1:
        check_order(model, car, order, wheel, str(args.model), band_hz)

    from gqcar.build import Sampling, build
    from gqcar.io.atomic import atomic_write_text

    try:
        result = build(
            model,
            car,
            order=order,
            wheel=wheel,
            method=method,
            proper=args.proper,
            band_hz=band_hz,
            covariance=covariance,
            sampling=None if sampling is None else Sampling(*sampling),
            compare_with=other,
            order_selection=order_rows,
        )
    except InputError:
        raise
    except ValueError as e:  # the data cannot carry this chain / reduction
        check_order(model, car, order, wheel, str(args.model), band_hz)  # the limit, if that
        raise InputError(f"{args.model}: {' '.join(str(e).split())}") from None
    doc = result.to_result_json()
    doc["inputs"] = {"model": str(args.model), "car": str(args.car)}
    text = json.dumps(doc, indent=2) + "\n"
    print(result.summary())
    written: list[Path] = []
    try:
        if plot_dir is not None:
            from gqcar.plots.response import plot_quarter_car, plot_reduction

            plot_dir.mkdir(parents=True, exist_ok=True)
            written.append(plot_reduction(result, plot_dir / "figure11_reduction.png"))
            written.append(plot_quarter_car(result, plot_dir / "figure17_quarter_car.png"))
        atomic_write_text(out, text)
    except BaseException:
        for p in written:  # no partial output: the figures go with the RESULT.json
            p.unlink(missing_ok=True)
        raise
    if written:
        print(f"figures: {', '.join(map(str, written))}")
    print(f"wrote {out}")
    return 0
