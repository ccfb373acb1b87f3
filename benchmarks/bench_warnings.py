"""Do the build's warnings discriminate?  A sweep over random vehicles.

Each vehicle is the FOX-like reference vehicle (:mod:`gqcar.reference`) with
random body masses (x 0.7-1.4 per body), frame stiffness (x 0.3-3, log-uniform;
:meth:`ReferenceVehicle.with_frame_stiffness_scale` keeps the modal damping),
geometry (x 0.85-1.15 in length and in width), unsprung masses (x 0.75-1.25 per
axle) and new suspension (stiffness and damping x 0.7-1.4 per axle).  The build
starts from the *exact* modal model of the vehicle's body (its modes below
30 Hz, :func:`gqcar.plan.reference_model`: what a perfect fit of the step tests
identifies), so every error measured is the reduction's, not the fit's -- the
cheaper of the two honest set-ups; a fit adds its own error on top.

Per vehicle, against the reference vehicle's exact G_11 (its full-car state space):

* ``g11_error``: the largest |G_red - G_11| over 0.1-100 Hz relative to max |G_11|
  (:func:`gqcar.validation.errors` on 300 log-spaced frequencies);
* ``hop_error``: the wheel hop of G_red against the exact full-car hop (the exact
  full car's pole pair nearest eq. (27), :func:`gqcar.lti.modes.wheel_hop_mode`, the
  rule the build applies to G_red; the kinetic-energy classification of
  :meth:`ReferenceVehicle.wheel_hop_hz` costs ~10 s a vehicle);
* ``mode_error``: each pole pair of G_red other than the hop against the nearest
  exact mode of the full car (natural frequencies), the largest.

A case is *bad* when ``g11_error > 10 %``, ``mode_error > 2 %`` or
``hop_error > 10 %``.  For each warning the table gives the fraction of bad cases
it flags (recall) and of good cases it flags (false alarms).  The Hankel-value
warning is then calibrated: the threshold on ``hsv[n] / hsv[0]`` (n the order)
that flags at least 90 % of the cases with ``g11_error > 10 %`` with the fewest
false alarms, and the correlation of that ratio with ``g11_error``.

    python benchmarks/bench_warnings.py                 # 200 vehicles, ~10 min
    python benchmarks/bench_warnings.py --quick         # 8 vehicles, smoke test

Writes ``benchmarks/results_warnings.json`` and ``docs/warnings.md`` (``--quick``
writes neither unless ``-o`` / ``--doc`` are given).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
G11_BAD = 0.10
MODE_BAD = 0.02
HOP_BAD = 0.10
RECALL_TARGET = 0.90
FREQ_HZ = np.geomspace(0.1, 100.0, 300)
"""Where G_11 is compared (the band of Figure 11)."""


def random_vehicle(rng: np.random.Generator):
    """(ReferenceVehicle, CarParameters, the factors drawn) for one random vehicle."""
    from gqcar.io.car_toml import apply_override, get_value
    from gqcar.params import paper_baseline
    from gqcar.reference import FOX_DESIGN, build_reference

    sx, sy = rng.uniform(0.85, 1.15, 2)
    bodies = tuple(
        dataclasses.replace(
            b, mass_kg=b.mass_kg * rng.uniform(0.7, 1.4), x_m=b.x_m * sx, y_m=b.y_m * sy
        )
        for b in FOX_DESIGN.bodies
    )
    design = dataclasses.replace(
        FOX_DESIGN,
        wheelbase_m=FOX_DESIGN.wheelbase_m * sx,
        half_track_m=FOX_DESIGN.half_track_m * sy,
        stations_x_m=tuple(x * sx for x in FOX_DESIGN.stations_x_m),
        bodies=bodies,
    )
    frame = float(np.exp(rng.uniform(np.log(0.3), np.log(3.0))))
    veh = build_reference(design).with_frame_stiffness_scale(frame)
    car = paper_baseline()
    factors = {"frame_stiffness": frame, "length": float(sx), "width": float(sy)}
    for key, lo, hi in (
        ("unsprung.mass_kg.front", 0.75, 1.25),
        ("unsprung.mass_kg.rear", 0.75, 1.25),
        ("suspension.stiffness_N_per_mm.front", 0.7, 1.4),
        ("suspension.stiffness_N_per_mm.rear", 0.7, 1.4),
        ("suspension.damping_Ns_per_mm.front", 0.7, 1.4),
        ("suspension.damping_Ns_per_mm.rear", 0.7, 1.4),
    ):
        x = float(rng.uniform(lo, hi))
        car = apply_override(car, key, get_value(car, key) * x)
        factors[key] = x
    factors["body_mass_kg"] = float(sum(b.mass_kg for b in bodies))
    return veh, car, factors


METHODS = {"plain": None, "band": (0.5, 20.0)}
"""The two reductions compared: the paper's plain balanced one and the frequency-limited one."""


def _truth(check) -> dict:
    """The errors that define a bad case, from a check against the exact G_11."""
    return {
        "g11_error": check.error_relative,
        "mode_error": check.mode_shift,
        "hop_error": check.hop_shift,
        "band_error": check.band_error_relative,
        "stable": check.stable,
        "wheel_hop_hz": check.hop_hz,
        "reference_hop_hz": check.full_hop_hz,
    }


def one_case(veh, car, order: int) -> dict:
    """Errors of the order-``order`` builds (both reductions) from the exact modal model,
    the measures their warnings rest on, and the order each recommends."""
    from gqcar.build import ModalSISO, build, check_reduction
    from gqcar.lti.modes import modes_of
    from gqcar.modal import ModalModel
    from gqcar.plan import reference_model

    pr = reference_model(veh)
    model = ModalModel(
        sigma=pr.sigma,
        omega=pr.omega,
        residues_m_per_N=pr.residues_m_per_N,
        static_compliance_m_per_N=np.zeros((4, 4)),
    )
    exact = ModalSISO(veh.ground_to_body_state_space(car).subsystem(0, 0))
    exact_hz = np.array([m.frequency_hz for m in modes_of(exact.poles)])
    out: dict = {}
    for name, band in METHODS.items():
        try:
            res = build(model, car, order=order, band_hz=band)
        except ValueError as e:  # a vehicle the chain or the reduction refuses
            out[name] = {"error": " ".join(str(e).split())}
            continue
        eq27 = res.wheel_hop_eq27_hz
        truth = check_reduction(exact, res.reduced, eq27)
        mode_all = 0.0  # the older definition: every pair but the hop, against any mode
        for m in res.modes:
            if m is not res.wheel_hop_mode:
                near = exact_hz[np.argmin(np.abs(exact_hz - m.frequency_hz))]
                mode_all = max(mode_all, abs(m.frequency_hz - near) / near)
        adv = res.order_advice
        rec = None
        if adv.recommended_order is not None:
            n, c, bound = next(r for r in adv.rows if r[0] == adv.recommended_order)
            rec_res = build(model, car, order=n, band_hz=band)
            rec = {
                "order": n,
                "error_bound_rel": bound,
                "measured": c.to_dict(),
                "truth": _truth(check_reduction(exact, rec_res.reduced, eq27)),
            }
        hsv = res.hsv
        out[name] = {
            "truth": {**_truth(truth), "mode_error_all_pairs": float(mode_all)},
            "measured": res.check.to_dict(),
            "flags": sorted(f.name for f in res.flags),
            "recommended": rec,
        }
        if band is None:
            out["hsv_ratio"] = float(hsv[order] / hsv[0]) if hsv.size > order else 0.0
            out["error_bound_rel"] = float(
                res.reduction.error_bound / np.max(np.abs(res.frequency_response(FREQ_HZ)["full"]))
            )
            out["full_order_g11_error"] = check_reduction(exact, res.G_ii, eq27).error_relative
            out["eq27_hz"] = eq27
    return out


def _case(args) -> dict:
    k, seed, order = args
    veh, car, factors = random_vehicle(np.random.default_rng([seed, k]))
    try:
        return {"vehicle": k, "factors": factors, **one_case(veh, car, order)}
    except ValueError as e:  # a vehicle the chain or the reduction refuses
        return {"vehicle": k, "factors": factors, "error": " ".join(str(e).split())}


def rates(flagged: np.ndarray, bad: np.ndarray) -> dict:
    n_bad, n_good = int(bad.sum()), int((~bad).sum())
    return {
        "flagged": int(flagged.sum()),
        "recall": float(flagged[bad].mean()) if n_bad else None,
        "false_alarm_rate": float(flagged[~bad].mean()) if n_good else None,
        "true_alarms": int((flagged & bad).sum()),
        "false_alarms": int((flagged & ~bad).sum()),
        "missed": int((~flagged & bad).sum()),
    }


def calibrate(ratio: np.ndarray, bad: np.ndarray, target: float = RECALL_TARGET) -> dict:
    """Largest threshold on ``ratio`` that flags >= ``target`` of ``bad`` (fewest false alarms)."""
    if not bad.any():
        return {"threshold": None, "note": "no bad case in the sweep"}
    cands = np.sort(ratio[bad])[::-1]
    need = int(math.ceil(target * bad.sum()))
    thr = float(cands[need - 1]) * (1 - 1e-12)  # flags the `need` largest bad ratios
    out = {"threshold": thr, **rates(ratio > thr, bad)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", type=int, default=200)
    ap.add_argument("--order", type=int, default=6)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=1, help="processes (vehicles in parallel)")
    ap.add_argument("--first", type=int, default=0, help="index of the first vehicle")
    ap.add_argument("--cases-out", default=None, help="write the cases so far (JSON) as it goes")
    ap.add_argument(
        "--merge", nargs="+", default=None, metavar="CASES.json", help="tables from saved cases"
    )
    ap.add_argument("--quick", action="store_true", help="8 vehicles, no files unless named")
    ap.add_argument("-o", "--output", default=None, help="results JSON")
    ap.add_argument("--doc", default=None, help="Markdown table (docs/warnings.md)")
    args = ap.parse_args(argv)
    n = 8 if args.quick else args.vehicles
    out_json = args.output or (None if args.quick else ROOT / "benchmarks/results_warnings.json")
    out_doc = args.doc or (None if args.quick else ROOT / "docs/warnings.md")

    t0 = time.perf_counter()
    jobs = [(k, args.seed, args.order) for k in range(args.first, args.first + n)]
    if args.workers > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            cases = []
            for c in pool.imap(_case, jobs):
                cases.append(c)
                if len(cases) % 20 == 0:
                    print(
                        f"{len(cases)}/{n} vehicles, {time.perf_counter() - t0:.0f} s", flush=True
                    )
    elif args.merge:
        docs = [json.loads(Path(f).read_text()) for f in args.merge]
        cases = [c for d in docs for c in (d["cases"] if isinstance(d, dict) else d)]
        cases = sorted({c["vehicle"]: c for c in cases}.values(), key=lambda c: c["vehicle"])
        n = len(cases)
    else:
        cases = []
        for j in jobs:
            cases.append(_case(j))
            if args.cases_out:
                Path(args.cases_out).write_text(json.dumps(cases))
            if len(cases) % 10 == 0:
                print(f"{len(cases)}/{n} vehicles, {time.perf_counter() - t0:.0f} s", flush=True)
    result = analyse(cases, n, args.order, args.seed, time.perf_counter() - t0)
    if args.merge:
        result["chunks"] = [
            [min(c["vehicle"] for c in d), max(c["vehicle"] for c in d)]
            for d in (x["cases"] if isinstance(x, dict) else x for x in docs)
            if d
        ]
    given = sys.argv[1:] if argv is None else list(argv)
    command = " ".join(["python benchmarks/bench_warnings.py", *given])
    text = format_doc(result, command)
    print(text)
    if out_json is not None:
        Path(out_json).write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote {out_json}")
    if out_doc is not None:
        Path(out_doc).write_text(text)
        print(f"wrote {out_doc}")
    return 0


FLAG_MEASURES = (
    ("REDUCTION_ERROR", "error_relative", "REDUCTION_ERROR_LIMIT", "g11"),
    ("REDUCED_MODE_SHIFTED", "mode_shift", "MODE_SHIFT_LIMIT", "mode"),
    ("REDUCED_HOP_SHIFTED", "hop_shift", "HOP_SHIFT_LIMIT", "hop"),
)
"""(flag, the measure of :class:`gqcar.build.ReductionCheck` it rests on, its limit in
:mod:`gqcar.build`, the kind of bad case it is meant for)."""


def _arrays(ok: list[dict], method: str) -> dict:
    t = [c[method]["truth"] for c in ok]
    m = [c[method]["measured"] for c in ok]
    g = np.array([x["g11_error"] for x in t])
    mode = np.array([x["mode_error"] for x in t])
    hop = np.array([x["hop_error"] for x in t])
    out = {
        "g11": g > G11_BAD,
        "mode": mode > MODE_BAD,
        "hop": hop > HOP_BAD,
        "g11_error": g,
        "mode_error": mode,
        "hop_error": hop,
        "mode_error_all_pairs": np.array([x["mode_error_all_pairs"] for x in t]),
        "unstable": np.array([not x["stable"] for x in t]),
    }
    out["any"] = out["g11"] | out["mode"] | out["hop"] | out["unstable"]
    for key in ("error_relative", "mode_shift", "hop_shift"):
        out[key] = np.array([x[key] for x in m])
    out["NO_HOP_PAIR"] = np.array(["NO_HOP_PAIR" in c[method]["flags"] for c in ok])
    return out


def _summary(x: np.ndarray) -> dict:
    return {"median": float(np.median(x)), "p90": float(np.quantile(x, 0.9)), "max": float(x.max())}


def analyse(cases: list[dict], n: int, order: int, seed: int, seconds: float) -> dict:
    """Warnings' recall and false alarms per reduction, calibrated limits, the comparison."""
    import gqcar.build as B

    result: dict = {
        "vehicles": n,
        "order": order,
        "seed": seed,
        "seconds": seconds,
        "bad_definition": {
            "g11_error": G11_BAD,
            "mode_error": MODE_BAD,
            "hop_error": HOP_BAD,
            "dominance": B.DOMINANCE,
        },
        "limits": {lim: getattr(B, lim) for _, _, lim, _ in FLAG_MEASURES},
        "methods": {},
    }
    for method, band in METHODS.items():
        ok = [c for c in cases if "error" not in c and "error" not in c.get(method, {"error": 1})]
        if not ok:
            continue
        a = _arrays(ok, method)
        flags = {name: a[key] > getattr(B, lim) for name, key, lim, _ in FLAG_MEASURES}
        flags["REDUCED_UNSTABLE"] = a["unstable"]
        flags["NO_HOP_PAIR"] = a["NO_HOP_PAIR"]
        if method == "plain":
            # the retired proxy: the first discarded Hankel value above 1 % of the largest
            flags["HANKEL_VALUE_DISCARDED"] = np.array([c["hsv_ratio"] for c in ok]) > 0.01
        new = ("REDUCTION_ERROR", "REDUCED_MODE_SHIFTED", "REDUCED_HOP_SHIFTED", "REDUCED_UNSTABLE")
        flags["any new flag"] = np.any([flags[k] for k in new], axis=0)
        table = {
            nm: {kind: rates(fl, a[kind]) for kind in ("any", "g11", "mode", "hop")}
            for nm, fl in flags.items()
        }
        calib = {}
        for name, key, lim, kind in FLAG_MEASURES:
            calib[name] = {
                "measure": key,
                "for": kind,
                "limit": getattr(B, lim),
                "at_limit": rates(a[key] > getattr(B, lim), a[kind]),
                "largest_for_90pc": calibrate(a[key], a[kind]),
            }
        recs = [c[method]["recommended"] for c in ok]
        rec_ok = [r for r in recs if r is not None]
        rec_bad = [
            r["truth"]["g11_error"] > G11_BAD
            or r["truth"]["mode_error"] > MODE_BAD
            or r["truth"]["hop_error"] > HOP_BAD
            or not r["truth"]["stable"]
            for r in rec_ok
        ]
        result["methods"][method] = {
            "band_hz": band,
            "built": len(ok),
            "failed": sum(1 for c in cases if "error" in c.get(method, {})),
            "bad_cases": {k: int(a[k].sum()) for k in ("any", "g11", "mode", "hop", "unstable")},
            "bad_cases_old_mode_definition": int(
                (a["g11"] | (a["mode_error_all_pairs"] > MODE_BAD) | a["hop"]).sum()
            ),
            "g11_error": _summary(a["g11_error"]),
            "hop_error": _summary(a["hop_error"]),
            "band_error": _summary(np.array([c[method]["truth"]["band_error"] for c in ok])),
            "warnings": table,
            "calibration": calib,
            "recommended_order": {
                "found": len(rec_ok),
                "of": len(recs),
                "orders": sorted({int(r["order"]) for r in rec_ok}),
                "median": float(np.median([r["order"] for r in rec_ok])) if rec_ok else None,
                "bad_at_recommended": int(sum(rec_bad)),
                "error_bound_rel_median": float(np.median([r["error_bound_rel"] for r in rec_ok]))
                if rec_ok
                else None,
            },
        }
    if {"plain", "band"} <= result["methods"].keys():
        ok = [
            c
            for c in cases
            if "error" not in c and all("error" not in c.get(m, {"error": 1}) for m in METHODS)
        ]
        p, b = _arrays(ok, "plain"), _arrays(ok, "band")
        result["paired"] = {
            "vehicles": len(ok),
            "band_better_g11": int(np.sum(b["g11_error"] < p["g11_error"])),
            "band_better_hop": int(np.sum(b["hop_error"] < p["hop_error"])),
            "bad_plain_only": int(np.sum(p["any"] & ~b["any"])),
            "bad_band_only": int(np.sum(b["any"] & ~p["any"])),
        }
    result["default_band_hz"] = B.DEFAULT_REDUCTION_BAND_HZ
    result["cases"] = cases
    return result


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def format_doc(r: dict, command: str) -> str:
    bd = r["bad_definition"]
    lines = [
        "# Do the build's warnings discriminate?  Which reduction serves best?",
        "",
        f"Produced by `{command}` (seed {r['seed']}, {r['vehicles']} random vehicles, order "
        f"{r['order']}"
        + (
            f", {r['seconds']:.0f} s)."
            if "chunks" not in r
            else "; merged from the cases of runs `--first K --vehicles N --cases-out F` for "
            "vehicles " + ", ".join(f"{a}-{b}" for a, b in r["chunks"]) + ")."
        ),
        "Each vehicle is the FOX-like reference vehicle with random body masses, frame",
        "stiffness (x 0.3-3), geometry, unsprung masses and suspension; the build starts",
        "from its exact modal model (modes below 30 Hz), so the errors are the reduction's.",
        "",
        "A case is *bad* when, against the exact full-car G_11: the order-"
        f"{r['order']} G_red's error",
        f"max |G_red - G_11| / max |G_11| over 0.1-100 Hz exceeds {100 * bd['g11_error']:g} %, "
        f"its wheel hop is off by more than {100 * bd['hop_error']:g} %,",
        f"a *dominant* pole pair of G_red (other than the hop) is more than "
        f"{100 * bd['mode_error']:g} % from the nearest",
        "dominant mode of the car, or G_red is unstable.  Dominant: the pair's own resonance",
        f"peak is at least {100 * bd['dominance']:g} % of max |G_11| (`gqcar.build.DOMINANCE`). "
        "A reduced",
        "model keeps a few poles that stand for several modes or for the residual above the",
        "band; their frequencies are no claim about a mode (a pair whose peak is below 5 % of",
        "max |G| cannot move |G| by a tenth of the peak), so only dominant pairs count, and",
        "they are matched with the car's dominant modes only (a match with an invisible mode",
        "would be false comfort).  The count with the older definition (every pair against",
        "every mode) is given for comparison.",
        "",
        "The warnings rest on the reduction's error *measured* at build time against the",
        "full-order G_ii (`gqcar.build.check_reduction`): REDUCTION_ERROR (the G error),",
        "REDUCED_MODE_SHIFTED (a dominant pair of G_red against the dominant modes of G_ii),",
        "REDUCED_HOP_SHIFTED (G_red's hop against G_ii's), REDUCED_UNSTABLE.  The retired",
        "HANKEL_VALUE_DISCARDED proxy (first discarded Hankel value above 1 % of the largest)",
        "and NO_HOP_PAIR (eq. (27)) are shown beside them.",
        "",
    ]
    for m in r["methods"].values():
        title = (
            "plain balanced reduction (the paper's balred, MatchDC)"
            if m["band_hz"] is None
            else f"frequency-limited balanced reduction over {m['band_hz'][0]:g}-"
            f"{m['band_hz'][1]:g} Hz (MatchDC)"
        )
        b = m["bad_cases"]
        lines += [
            f"## {title}",
            "",
            f"Built {m['built']} (failed {m['failed']}).  Bad cases: {b['any']} (G_11 {b['g11']}, "
            f"mode {b['mode']}, hop {b['hop']}, unstable {b['unstable']}; with the older mode "
            f"definition {m['bad_cases_old_mode_definition']}).",
            "",
            "| warning | flagged | bad flagged (any) | false alarms (of good) | G_11-bad flagged "
            "| mode-bad flagged | hop-bad flagged |",
            "|---|---|---|---|---|---|---|",
        ]
        for nm, t in m["warnings"].items():
            a = t["any"]
            lines.append(
                f"| {nm} | {a['flagged']} | {_pct(a['recall'])} ({a['true_alarms']}) | "
                f"{_pct(a['false_alarm_rate'])} ({a['false_alarms']}) | "
                f"{_pct(t['g11']['recall'])} | {_pct(t['mode']['recall'])} | "
                f"{_pct(t['hop']['recall'])} |"
            )
        lines += [
            "",
            "Calibration: each flag's measure against the bad cases of its kind (the limit in",
            "`gqcar.build`, and the largest limit that would flag 90 % of them).",
            "",
            "| flag | measure | for | limit | recall | false alarms | largest limit for 90 % | "
            "its false alarms |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for nm, c in m["calibration"].items():
            at, big = c["at_limit"], c["largest_for_90pc"]
            thr = "-" if big.get("threshold") is None else f"{big['threshold']:.3g}"
            fa = "-" if big.get("threshold") is None else _pct(big["false_alarm_rate"])
            lines.append(
                f"| {nm} | {c['measure']} | {c['for']} | {c['limit']:g} | {_pct(at['recall'])} | "
                f"{_pct(at['false_alarm_rate'])} ({at['false_alarms']}) | {thr} | {fa} |"
            )
        g, h, be, rc = m["g11_error"], m["hop_error"], m["band_error"], m["recommended_order"]
        lines += [
            "",
            f"G_11 error (0.1-100 Hz): median {_pct1(g['median'])}, 90th percentile "
            f"{_pct1(g['p90'])}, max {_pct1(g['max'])}; over 0.5-20 Hz: median "
            f"{_pct1(be['median'])}, max {_pct1(be['max'])}.  Hop error: median "
            f"{_pct1(h['median'])}, 90th percentile {_pct1(h['p90'])}, max {_pct1(h['max'])}.",
            "",
            f"Recommended order (`gqcar.build.order_advice`: the smallest order passing every "
            f"limit): found for {rc['found']} of {rc['of']} vehicles, orders {rc['orders']}, "
            f"median {rc['median']}; bad against the exact car at that order: "
            f"{rc['bad_at_recommended']}; median plain-balanced error bound there "
            f"{_pct1(rc['error_bound_rel_median'])} of max |G_11|.",
            "",
        ]
    if "paired" in r:
        pr = r["paired"]
        d = r.get("default_band_hz")
        lines += [
            "## Plain against frequency-limited, vehicle by vehicle",
            "",
            f"Of {pr['vehicles']} vehicles built both ways: the frequency-limited G_red has the "
            f"smaller G_11 error on {pr['band_better_g11']} and the smaller hop error on "
            f"{pr['band_better_hop']}; bad with plain only: {pr['bad_plain_only']}, with "
            f"frequency-limited only: {pr['bad_band_only']}.",
            "",
            "The build's default (`gqcar.build.DEFAULT_REDUCTION_BAND_HZ`): "
            + ("plain balanced reduction." if d is None else f"balanced over {d[0]:g}-{d[1]:g} Hz.")
            + "  `gqcar build --plain` gives the paper's reduction, `--band LO HI` another band;",
            "every build measures its G_red against G_ii and names the smallest order that",
            "passes (`order_advice` in RESULT.json).",
            "",
        ]
    return "\n".join(lines)


def _pct1(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


if __name__ == "__main__":
    raise SystemExit(main())
