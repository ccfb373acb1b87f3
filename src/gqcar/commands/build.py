"""``gqcar build``: the chain H -> Hf -> Hn -> G and the reduced model of G_ii.

    gqcar build MODEL.json CAR.toml [--order 6] [--wheel FL] [--method matchdc|truncate]
                [--proper keep|drop] -o RESULT.json [--plot DIR]

Order, wheel and method default to the car TOML's optional ``[reduction]``
table, else 6, FL, matchdc; flags override.  ``--proper keep`` (default) keeps
the feedthrough of the DC-matched reduced model; ``drop`` removes the s^n
numerator term as the paper did by hand (Appendix C).  ``--plot DIR`` writes
Figure 11 (G_red vs full G_ii) and Figure 17 (vs the classic quarter car).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gqcar.corners import CORNERS
from gqcar.errors import InputError

METHODS = ("matchdc", "truncate")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "build",
        help="chain H -> Hn -> G and balanced reduction of G_ii",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="MODEL.json from `gqcar fit`")
    p.add_argument("car", help="car parameters TOML (CONTRACT section 2)")
    p.add_argument("--order", type=int, default=None, help="reduced order (default 6)")
    p.add_argument("--wheel", default=None, help="FL, FR, RL or RR (default FL)")
    p.add_argument("--method", default=None, help="matchdc (default) or truncate")
    p.add_argument("--proper", default="keep", help="keep (default) or drop the s^n term")
    p.add_argument("-o", "--output", required=True, help="RESULT.json")
    p.add_argument("--plot", default=None, metavar="DIR", help="write Figures 11 and 17 here")
    p.set_defaults(run=run)


def read_model(path: str):
    """MODEL.json -> ModalModel; InputError naming the file on any problem."""
    from gqcar.modal import ModalModel

    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a MODEL.json") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: invalid JSON: {e.msg} (line {e.lineno})") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object (MODEL.json from `gqcar fit`)")
    try:
        return ModalModel.from_dict(doc, source=str(path))
    except ValueError as e:
        raise InputError(str(e).splitlines()[0]) from None


def settings(args, car) -> tuple[int, str, str]:
    """Order, wheel, method: flag, else the TOML's [reduction], else 6 / FL / matchdc."""
    red = car.extra.get("reduction", {}) if car.extra else {}
    order = args.order if args.order is not None else red.get("order", 6)
    wheel = args.wheel if args.wheel is not None else red.get("wheel", "FL")
    method = args.method if args.method is not None else red.get("method", "matchdc")
    wheel = str(wheel).upper()
    if wheel not in CORNERS:
        raise InputError(f"--wheel: must be one of {', '.join(CORNERS)}, got {wheel!r}")
    if method not in METHODS:
        raise InputError(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if order < 1:
        raise InputError(f"--order: must be >= 1, got {order}")
    if args.proper not in ("keep", "drop"):
        raise InputError(f"--proper: must be keep or drop, got {args.proper!r}")
    return int(order), wheel, method


def run(args) -> int:
    from gqcar.build import build
    from gqcar.io.car_toml import read_car
    from gqcar.io.steptest_csv import atomic_write_text

    model = read_model(args.model)
    car = read_car(args.car)
    order, wheel, method = settings(args, car)
    out = Path(args.output)
    if out.is_dir():
        raise InputError(f"{out}: is a directory; -o needs a file name")
    if not out.parent.exists():
        raise InputError(f"{out}: directory {out.parent} does not exist")
    try:
        result = build(model, car, order=order, wheel=wheel, method=method, proper=args.proper)
    except ValueError as e:  # unconstrained fit, order above the minimal order, ...
        msg = str(e).splitlines()[0]
        if "strictly proper" in msg:
            msg = (
                "fitted without the x(0) = x'(0) = 0 constraints, so the state-space chain "
                "would be improper; refit with `gqcar fit` without --no-constraints (the "
                "frequency-domain chain, gqcar.chain.chain_frequency_response, works for it)"
            )
        raise InputError(f"{args.model}: {msg}") from None
    doc = result.to_result_json()
    doc["inputs"] = {"model": str(args.model), "car": str(args.car)}
    print(result.summary())
    if args.plot:
        from gqcar.plots.response import plot_quarter_car, plot_reduction

        d = Path(args.plot)
        d.mkdir(parents=True, exist_ok=True)
        p11 = plot_reduction(result, d / "figure11_reduction.png")
        p17 = plot_quarter_car(result, d / "figure17_quarter_car.png")
        print(f"figures: {p11}, {p17}")
    atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0
