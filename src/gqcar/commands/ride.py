"""``gqcar ride``: ride comfort and road holding on an ISO 8608 road, four wheels.

    gqcar ride MODEL.json CAR.toml --road A..H --speed V[,V...]
               [--coherence independent|coherent|isotropic] [--points N] -o DIR
    gqcar ride MODEL.json CAR.toml --profile ROAD.csv --speed V[,V...] [--dt S] -o DIR

The car TOML needs the ``[geometry]`` table (``wheelbase_m``, ``track_m``): the
rear wheels see the road wheelbase/v later, the tracks are track_m apart.
Speeds in m/s.  Prints per speed and corner the ISO 2631-1 W_k-weighted body
acceleration RMS, the dynamic tyre load RMS (and relative to the static load)
and the suspension travel RMS, of the generalized model and of the classic
quarter car, and writes ``DIR/ride.json`` and the figures ``DIR/ride_psd.png``
(weighted acceleration PSD), ``DIR/ride_rms.png`` (RMS against speed) and
``DIR/ride_compare.png`` (generalized / quarter car).

``--profile ROAD.csv`` (columns ``distance_m``, ``left_mm``, ``right_mm``)
instead of ``--road``: the car drives over the measured profile from rest and
is simulated in time (:mod:`gqcar.ride.profile`); the RMS values are over the
profile, ``ride.json`` has the same fields, and ``DIR/ride_time.png`` shows the
weighted acceleration in time at the first speed.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from gqcar.commands.road_options import (
    add_road_arguments,
    check_points,
    check_road,
    require_geometry,
)
from gqcar.errors import InputError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "ride",
        help="ride and road-holding metrics on an ISO 8608 road (four wheels, W_k weighting)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="MODEL.json from `gqcar fit`")
    p.add_argument("car", help="car parameters TOML with a [geometry] table")
    p.add_argument(
        "--profile", default=None, metavar="CSV", help="measured road profile instead of --road"
    )
    p.add_argument("--dt", type=float, default=1e-3, help="time step with --profile (s)")
    add_road_arguments(p, only_with_road=False, road_help="ISO 8608 class A..H")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    p.set_defaults(run=run)


def format_table(result, variant: int = 0) -> str:
    """The printed table: per speed and corner, generalized and quarter car side by side."""
    from gqcar.corners import CORNERS

    g = result.rms["generalized"]
    q = result.rms["quarter_car"]
    rel_g = result.relative_tyre_load("generalized")[variant]
    rel_q = result.relative_tyre_load("quarter_car")[variant]
    r = result.road
    lines = [
        f"ISO 8608 class {r.road_class} (G_d(n0) = {r.gd_n0_m3:.4g} m^3, w = {r.waviness:g}), "
        f"{r.coherence.value} tracks; wheelbase {result.geometry.wheelbase_m:g} m, "
        f"track {result.geometry.track_m:g} m",
        f"static: sprung mass {result.mass.mass_kg:.1f} kg from the fit (centre of mass "
        f"x {result.mass.x_cg_m:+.3f} m, y {result.mass.y_cg_m:+.3f} m); static tyre loads "
        + ", ".join(
            f"{c} {result.static_tyre_load_N[variant, i]:.0f} N" for i, c in enumerate(CORNERS)
        ),
        "",
        f"{'v m/s':>6} {'corner':>6}   {'a_w m/s^2':>19}   {'tyre load RMS N':>19}   "
        f"{'rel. static':>15}   {'travel RMS mm':>17}",
        f"{'':>6} {'':>6}   {'gen':>9} {'quarter':>9}   {'gen':>9} {'quarter':>9}   "
        f"{'gen':>7} {'quarter':>7}   {'gen':>8} {'quarter':>8}",
    ]
    for k, v in enumerate(result.speeds_mps):
        for i, c in enumerate(CORNERS):
            lines.append(
                f"{v:6g} {c:>6}   {g['a_w_rms_mps2'][variant, k, i]:9.4f} "
                f"{q['a_w_rms_mps2'][variant, k, i]:9.4f}   "
                f"{g['tyre_load_rms_N'][variant, k, i]:9.1f} "
                f"{q['tyre_load_rms_N'][variant, k, i]:9.1f}   "
                f"{rel_g[k, i]:7.3f} {rel_q[k, i]:7.3f}   "
                f"{g['travel_rms_m'][variant, k, i] * 1e3:8.2f} "
                f"{q['travel_rms_m'][variant, k, i] * 1e3:8.2f}"
            )
    return "\n".join(lines)


def run(args) -> int:
    from gqcar.io.car_toml import read_car
    from gqcar.io.model_json import check_static_compliance, read_model

    model = read_model(args.model)
    car = read_car(args.car)
    check_static_compliance(model, car, str(args.model))  # the same plausibility as build
    require_geometry(car, args.car, "gqcar ride")
    if (args.road is None) == (args.profile is None):
        raise InputError("give either --road A..H (ISO 8608) or --profile ROAD.csv, not both")
    coherence, speeds = check_road(args.road, args.coherence, args.speed)
    if not (math.isfinite(args.dt) and 0 < args.dt <= 0.01):
        raise InputError(f"--dt: must be a time step in s, > 0 and <= 0.01, got {args.dt}")
    check_points(args.points)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    if not out.exists() and not out.parent.exists():
        raise InputError(f"{out}: directory {out.parent} does not exist")

    from gqcar.io.atomic import atomic_write_files
    from gqcar.plots import style
    from gqcar.ride.figures import plot_comparison, plot_psd, plot_rms_vs_speed
    from gqcar.ride.metrics import DEFAULT_N_POINTS, RoadSpec, ride

    if args.profile is not None:
        result, doc, figures = _profile_run(args, model, car, speeds)
    else:
        road = RoadSpec(str(args.road).strip().upper(), coherence)
        result = ride(model, car, speeds, road, n_points=args.points or DEFAULT_N_POINTS)
        doc = result.to_json()
        figures = {
            "ride_psd.png": plot_psd(result),
            "ride_rms.png": plot_rms_vs_speed(result),
            "ride_compare.png": plot_comparison(result),
        }
    doc["inputs"] = {"model": str(args.model), "car": str(args.car)}
    items = [(out / "ride.json", json.dumps(doc, indent=2) + "\n")]
    items += [(out / name, style.render(fig)) for name, fig in figures.items()]
    if args.profile is None:
        print(format_table(result))
    else:
        print(format_profile_table(result))
    out.mkdir(exist_ok=True)
    written = atomic_write_files(items)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


_PROFILE_METRICS = {
    "a_w": "a_w_rms_mps2",
    "a": "a_rms_mps2",
    "tyre_load": "tyre_load_rms_N",
    "travel": "travel_rms_m",
    "body": "body_rms_m",
}


def _profile_run(args, model, car, speeds):
    """Simulate the measured profile at every speed: (summary, ride.json dict, figures)."""
    from types import SimpleNamespace

    import numpy as np

    from gqcar.corners import CORNERS
    from gqcar.ride.figures import plot_comparison, plot_profile_time, plot_rms_vs_speed
    from gqcar.ride.profile import simulate
    from gqcar.ride.road import read_profile

    profile = read_profile(args.profile)
    runs = [simulate(model, car, profile, v, args.dt) for v in speeds]
    rms = {
        tag: {
            name: np.stack([r.rms[tag][k] for r in runs])[None]
            for k, name in _PROFILE_METRICS.items()
        }
        for tag in ("generalized", "quarter_car")
    }
    static = runs[0].static_tyre_load_N
    summary = SimpleNamespace(
        speeds_mps=np.asarray(speeds),
        rms=rms,
        static_tyre_load_N=static,
        road_label=f"profile {Path(args.profile).name}, {profile.length_m:g} m",
    )

    def corners(tag):
        d = {}
        for i, c in enumerate(CORNERS):
            d[c] = {m: rms[tag][m][0, :, i].tolist() for m in _PROFILE_METRICS.values()}
            d[c]["tyre_load_rel"] = (rms[tag]["tyre_load_rms_N"][0, :, i] / static[i]).tolist()
            d[c]["static_tyre_load_N"] = float(static[i])
        return d

    doc = {"format": "gqcar.ride/1", "speeds_mps": [float(v) for v in speeds]}
    doc.update(corners("generalized"))
    doc["quarter_car"] = corners("quarter_car")
    for i, c in enumerate(CORNERS):
        doc["quarter_car"][c]["sprung_mass_kg"] = float(runs[0].sprung_mass_kg[i])
    doc["road"] = {
        "profile": str(args.profile),
        "length_m": profile.length_m,
        "dt_s": args.dt,
        "rms_over": "the profile, from rest",
    }
    doc["geometry"] = {"wheelbase_m": car.geometry.wheelbase_m, "track_m": car.geometry.track_m}
    figures = {
        "ride_time.png": plot_profile_time(runs[0], speeds[0], label=Path(args.profile).name),
        "ride_rms.png": plot_rms_vs_speed(summary),
        "ride_compare.png": plot_comparison(summary),
    }
    return summary, doc, figures


def format_profile_table(summary) -> str:
    """The printed table for a measured profile (RMS over the profile)."""
    from gqcar.corners import CORNERS

    g, q = summary.rms["generalized"], summary.rms["quarter_car"]
    lines = [
        summary.road_label,
        f"{'v m/s':>6} {'corner':>6}   {'a_w gen':>9} {'quarter':>9}   "
        f"{'tyre N gen':>10} {'quarter':>9}   {'travel mm gen':>13} {'quarter':>8}",
    ]
    for k, v in enumerate(summary.speeds_mps):
        for i, c in enumerate(CORNERS):
            lines.append(
                f"{v:6g} {c:>6}   {g['a_w_rms_mps2'][0, k, i]:9.4f} "
                f"{q['a_w_rms_mps2'][0, k, i]:9.4f}   {g['tyre_load_rms_N'][0, k, i]:10.1f} "
                f"{q['tyre_load_rms_N'][0, k, i]:9.1f}   "
                f"{g['travel_rms_m'][0, k, i] * 1e3:13.2f} {q['travel_rms_m'][0, k, i] * 1e3:8.2f}"
            )
    return "\n".join(lines)
