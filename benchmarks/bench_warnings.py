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


def one_case(veh, car, order: int) -> dict:
    """Errors of the order-``order`` build from the exact modal model, and its warnings."""
    from gqcar.build import build
    from gqcar.lti.modes import modes_of, wheel_hop_mode
    from gqcar.modal import ModalModel
    from gqcar.plan import reference_model
    from gqcar.validation import errors

    pr = reference_model(veh)
    model = ModalModel(
        sigma=pr.sigma,
        omega=pr.omega,
        residues_m_per_N=pr.residues_m_per_N,
        static_compliance_m_per_N=np.zeros((4, 4)),
    )
    res = build(model, car, order=order)
    exact_ss = veh.ground_to_body_state_space(car)
    G11 = exact_ss.subsystem(0, 0)
    f = FREQ_HZ
    s = 2j * np.pi * f
    exact = G11.frequency_response(s)[:, 0, 0]
    dc_exact = float(np.real(G11.dcgain()[0, 0]))
    exact_modes = modes_of(exact_ss.poles())
    hop_exact = wheel_hop_mode(exact_modes, res.wheel_hop_eq27_hz).frequency_hz
    red = errors(
        f,
        res.reduced.frequency_response(s)[:, 0, 0],
        exact,
        res.dc_gain_reduced,
        dc_exact,
        res.wheel_hop_hz,
        hop_exact,
        band_hz=(f[0], f[-1]),
    )
    full = errors(
        f,
        res.G_ii.frequency_response(s)[:, 0, 0],
        exact,
        res.dc_gain,
        dc_exact,
        None,
        hop_exact,
        band_hz=(f[0], f[-1]),
    )
    exact_hz = np.array([m.frequency_hz for m in exact_modes])
    mode_err = 0.0
    for m in res.modes:
        if m is res.wheel_hop_mode:
            continue
        near = exact_hz[np.argmin(np.abs(exact_hz - m.frequency_hz))]
        mode_err = max(mode_err, abs(m.frequency_hz - near) / near)
    hsv = res.hsv
    return {
        "g11_error": red.max_rel_error,
        "hop_error": red.wheel_hop_rel_error,
        "mode_error": float(mode_err),
        "full_order_g11_error": full.max_rel_error,
        "hsv_ratio": float(hsv[order] / hsv[0]) if hsv.size > order else 0.0,
        "error_bound_rel": float(res.reduction.error_bound / np.max(np.abs(exact))),
        "flags": sorted(f.name for f in res.flags),
        "wheel_hop_hz": res.wheel_hop_hz,
        "reference_hop_hz": float(hop_exact),
    }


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
    ok = [c for c in cases if "error" not in c]
    g = np.array([c["g11_error"] for c in ok])
    hop = np.array([np.inf if c["hop_error"] is None else c["hop_error"] for c in ok])
    mode = np.array([c["mode_error"] for c in ok])
    ratio = np.array([c["hsv_ratio"] for c in ok])
    bound = np.array([c["error_bound_rel"] for c in ok])
    bad_g, bad_m, bad_h = g > G11_BAD, mode > MODE_BAD, hop > HOP_BAD
    bad = bad_g | bad_m | bad_h
    names = ("HANKEL_VALUE_DISCARDED", "NO_HOP_PAIR")
    flag = {nm: np.array([nm in c["flags"] for c in ok]) for nm in names}
    table = {}
    for nm, fl in [*flag.items(), ("either", flag[names[0]] | flag[names[1]])]:
        table[nm] = {
            "any_bad": rates(fl, bad),
            "g11_bad": rates(fl, bad_g),
            "mode_bad": rates(fl, bad_m),
            "hop_bad": rates(fl, bad_h),
        }
    with np.errstate(invalid="ignore"):
        corr = float(np.corrcoef(ratio, g)[0, 1]) if len(ok) > 2 else float("nan")
        corr_log = (
            float(np.corrcoef(np.log(ratio), np.log(g))[0, 1])
            if len(ok) > 2 and np.all(ratio > 0)
            else float("nan")
        )
    result = {
        "vehicles": n,
        "built": len(ok),
        "order": args.order,
        "seed": args.seed,
        "seconds": time.perf_counter() - t0,
        "bad_definition": {"g11_error": G11_BAD, "mode_error": MODE_BAD, "hop_error": HOP_BAD},
        "bad_cases": {
            "any": int(bad.sum()),
            "g11": int(bad_g.sum()),
            "mode": int(bad_m.sum()),
            "hop": int(bad_h.sum()),
        },
        "warnings": table,
        "hsv_ratio_vs_g11_error": {"pearson": corr, "pearson_log_log": corr_log},
        "calibrated": {
            "hsv_ratio_for_g11": calibrate(ratio, bad_g),
            "hsv_ratio_for_any": calibrate(ratio, bad),
            "error_bound_rel_for_g11": calibrate(bound, bad_g),
        },
        "cases": cases,
    }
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


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def format_doc(r: dict, command: str) -> str:
    b = r["bad_cases"]
    lines = [
        "# Do the build's warnings discriminate?",
        "",
        f"Produced by `{command}` (seed {r['seed']}, {r['built']} of {r['vehicles']} random",
        f"vehicles built at order {r['order']}, {r['seconds']:.0f} s).  Each vehicle is the",
        "FOX-like reference vehicle with random body masses, frame stiffness (x 0.3-3),",
        "geometry, unsprung masses and suspension; the build starts from its exact modal",
        "model (modes below 30 Hz), so the errors are the reduction's.  A case is *bad*",
        f"when the order-{r['order']} G_11 error exceeds {100 * G11_BAD:g} %, a mode of G_red",
        f"is off by more than {100 * MODE_BAD:g} % or the wheel hop by more than "
        f"{100 * HOP_BAD:g} %.",
        "",
        f"Bad cases: {b['any']} of {r['built']} (G_11 {b['g11']}, mode {b['mode']}, "
        f"hop {b['hop']}).",
        "",
        "| warning | flagged | bad flagged (any) | false alarms (of good) | G_11-bad flagged "
        "| mode-bad flagged | hop-bad flagged |",
        "|---|---|---|---|---|---|---|",
    ]
    for nm, t in r["warnings"].items():
        a = t["any_bad"]
        lines.append(
            f"| {nm} | {a['flagged']} | {_pct(a['recall'])} ({a['true_alarms']}) | "
            f"{_pct(a['false_alarm_rate'])} ({a['false_alarms']}) | "
            f"{_pct(t['g11_bad']['recall'])} | {_pct(t['mode_bad']['recall'])} | "
            f"{_pct(t['hop_bad']['recall'])} |"
        )
    c = r["calibrated"]
    lines += ["", "Calibration (threshold that flags at least 90 % of the bad cases):", ""]
    lines += ["| indicator | for | threshold | recall | false alarms |", "|---|---|---|---|---|"]
    for key, what, target in (
        ("hsv_ratio_for_g11", "hsv[n] / hsv[0]", "G_11 error"),
        ("hsv_ratio_for_any", "hsv[n] / hsv[0]", "any bad"),
        ("error_bound_rel_for_g11", "2 sum(discarded hsv) / max abs G_11", "G_11 error"),
    ):
        x = c[key]
        if x.get("threshold") is None:
            lines.append(f"| {what} | {target} | - | - | - |")
            continue
        lines.append(
            f"| {what} | {target} | {x['threshold']:.3g} | {_pct(x['recall'])} | "
            f"{_pct(x['false_alarm_rate'])} ({x['false_alarms']}) |"
        )
    h = r["hsv_ratio_vs_g11_error"]
    lines += [
        "",
        f"Correlation of hsv[n] / hsv[0] with the G_11 error: {h['pearson']:.3f} "
        f"(log-log {h['pearson_log_log']:.3f}).",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
