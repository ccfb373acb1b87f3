"""``gqcar demo [-o DIR]``: the whole paper on the bundled ``data/fox`` step tests.

Steps (paper sections 4-10, Appendices C-D), with the Table 2/3 car values:

1. fit the step tests: the recommended setting (automatic order, x(0) = x'(0) = 0)
   and, beside it, the paper's j = 3 without constraints;
2. the chain H -> Hf -> Hn -> G (eq. 6-25) and the 6th-order balanced
   reduction of G_11 (section 8, Matlab's balred 'MatchDC');
3. wheel hop from the poles of G_red and from eq. (27); the classic quarter car;
4. the errors against the reference vehicle's exact G_11 (the data are its
   simulated step tests);
5. parametric studies on the recommended model (section 10.1, Figures 12-14):
   front stiffness +25/+50 %, front and rear damping +50/+100 %, and the
   unsprung mass 75/100/125 % with Table 4 (section 10.2, Figure 15);
6. figures (5 with j = 1, 2, 3; 10-15; 17), MODEL.json and RESULT.json into DIR.

If the bundled CSVs are not found (e.g. an installed wheel without the
repository), they are regenerated from the reference vehicle into DIR/data/fox.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

DATA_NAME = "fox"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="the whole paper on the bundled data (the main job)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-o", "--output", default="demo-out", help="output folder (default: demo-out)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.set_defaults(run=run)


def find_data(name: str = DATA_NAME) -> Path | None:
    """``data/<name>`` of the repository this package runs from (src layout), if present."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        d = parent / "data" / name
        if d.is_dir() and sorted(p.name for p in d.glob("step_*.csv")):
            return d
        if (parent / "pyproject.toml").exists():
            break
    return None


def step_test_files(directory: Path) -> list[Path]:
    return sorted(directory.glob("step_*.csv"))


def regenerate(directory: Path) -> list[Path]:
    """The bundled data set: reference vehicle, T = 0.02 s, 1.5 s, 1 kN, noise-free."""
    from gqcar.io.steptest_csv import write_step_tests_dir
    from gqcar.reference import fox_like

    tests = fox_like().step_tests(dt_s=0.02, duration_s=1.5, force_N=1000.0)
    return write_step_tests_dir(tests, directory)


STUDIES = (
    # (figure file, title, key, values): the paper's section 10.1 (Figures 12-14)
    # and 10.2 (Figure 15; its Table 4 is printed by wheel_hop_table)
    ("figure12_front_stiffness.png", "Figure 12: front suspension stiffness",
     "suspension.stiffness_N_per_mm.front", ("+25%", "+50%")),
    ("figure13_front_damping.png", "Figure 13: front suspension damping",
     "suspension.damping_Ns_per_mm.front", ("+50%", "+100%")),
    ("figure14_rear_damping.png", "Figure 14: rear suspension damping",
     "suspension.damping_Ns_per_mm.rear", ("+50%", "+100%")),
    # baseline (100 %) plus two values: the same batch shape as above, one compilation
    ("figure15_unsprung_mass.png", "Figure 15: front unsprung mass",
     "unsprung.mass_kg.front", ("75%", "125%")),
)  # fmt: skip

_UNITS = {"N_per_mm": "N/mm", "Ns_per_mm": "N s/mm", "kg": "kg"}


def _unit(key: str) -> str:
    name = key.split(".")[-2]
    return next((u for suffix, u in _UNITS.items() if name.endswith(suffix)), "")


def _variant_labels(study, key: str) -> list[str]:
    """``baseline (29.5 N/mm)``, ``+25% (36.9 N/mm)``, ``75% (31.5 kg)`` per variant."""
    vals = study.values[key]
    unit = _unit(key)
    out = []
    for v, x in enumerate(vals):
        if v == 0:
            out.append(f"baseline ({x:.4g} {unit})")
        elif key.startswith("unsprung.mass"):
            out.append(f"{100 * x / vals[0]:.0f}% ({x:.4g} {unit})")
        else:
            out.append(f"{100 * (x / vals[0] - 1):+.0f}% ({x:.4g} {unit})")
    return out


def _study_table(study, labels: list[str]) -> str:
    """Per variant: steady state (and its change), resonances/peaks, overshoot, wheel hop."""
    npk = study.resonance_hz.shape[1]
    w = max(len(lab) for lab in labels)
    head = (
        f"  {'variant':<{w}} {'y_ss m/m':>9} {'d y_ss':>7}"
        + "".join(f" {'f' + str(k + 1) + ' Hz':>7} {'|G|' + str(k + 1):>6}" for k in range(npk))
        + f" {'OS %':>6} {'Ts s':>6} {'hop Hz':>7} {'hop_r Hz':>8}"
    )
    lines = [head]
    y0 = study.dc_gain[0]
    for v, lab in enumerate(labels):
        s = f"  {lab:<{w}} {study.dc_gain[v]:9.4f} {100 * (study.dc_gain[v] / y0 - 1):+6.2f}%"
        for k in range(npk):
            s += f" {study.resonance_hz[v, k]:7.2f} {study.peak_magnitude[v, k]:6.3f}"
        s += (
            f" {study.overshoot_pct[v]:6.1f} {study.settling_time_s[v]:6.3f}"
            f" {study.wheel_hop_hz[v]:7.2f} {study.wheel_hop_reduced_hz[v]:8.2f}"
        )
        lines.append(s)
    return "\n".join(lines)


def run(args) -> int:
    import numpy as np

    from gqcar.build import build, frequency_domain_g_ii
    from gqcar.commands.build import check_output_dir
    from gqcar.io.atomic import atomic_write_text
    from gqcar.io.car_toml import default_car_path, read_car
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.reference import fox_like
    from gqcar.validation import compare_build, frequency_grid

    t_start = time.perf_counter()
    phases: dict[str, float] = {}  # wall seconds per step, printed at the end
    clock = [t_start]

    def lap(name: str) -> None:
        now = time.perf_counter()
        phases[name] = phases.get(name, 0.0) + now - clock[0]
        clock[0] = now

    out = check_output_dir(args.output, "-o")
    out.mkdir(parents=True, exist_ok=True)
    data = find_data()
    if data is None:
        data = out / "data" / DATA_NAME
        regenerate(data)
        print(
            f"bundled data/{DATA_NAME} not found: regenerated from the reference vehicle "
            f"into {data}"
        )
    files = step_test_files(data)
    print(f"step tests: {', '.join(str(f) for f in files)}")
    tests = read_step_tests(files)
    car_path = default_car_path()
    car = read_car(car_path)
    ref = fox_like()

    from gqcar.identify import fit_step_tests

    lap("read")
    print("\n== 1. fit (sections 4-5) ==")
    rec = fit_step_tests(tests, "auto", constraints=True)
    print("recommended: automatic order, x(0) = x'(0) = 0")
    print(rec.report())
    j3 = fit_step_tests(tests, 3, constraints=False)
    print("\nthe paper's setting: j = 3, no constraints")
    print(j3.report())

    lap("fit")
    print("\n== 2. chain H -> Hn -> G and reduction (sections 6-8, Appendix C) ==")
    # Built as `gqcar build` builds the MODEL.json written below: the model, the fit's
    # covariance (standard errors of G) and its sampling (the supported range), all
    # read back from the document itself.
    from gqcar.build import Sampling
    from gqcar.commands.build import fit_context
    from gqcar.io.model_json import read_model_with_covariance

    model_doc = rec.to_model_json()
    model, covariance = read_model_with_covariance("MODEL.json", model_doc)
    sampling, order_rows = fit_context("MODEL.json", model_doc)
    res = build(
        model,
        car,
        order=6,
        wheel="FL",
        covariance=covariance,
        sampling=None if sampling is None else Sampling(*sampling),
        order_selection=order_rows,
    )
    print(res.summary())
    lap("build")

    print("\n== 3. errors against the reference vehicle's exact G_11 ==")
    from gqcar.validation import errors

    # the exact G_11 on the validation grid, once: the order-6, order-8 and j = 3
    # comparisons below all use it (the reference's modal solve is the slow part)
    f = frequency_grid()
    i = 0
    exact = ref.ground_to_body(2j * np.pi * f, car)[:, i, i]
    cmp = compare_build(res, ref, f_hz=f)
    print(cmp.table("auto"))
    # why order 6 sits at ~3%: G_11 has four significant pole pairs in 0.1-25 Hz
    # (body, wheel hop, frame torsion); order 8 keeps the torsion pair too.  Same car,
    # so compare_build's reference DC gain and wheel hop are reused, not recomputed.
    res8 = build(rec.model, car, order=8, wheel="FL")
    red8 = errors(
        f,
        res8.reduced.frequency_response(2j * np.pi * f)[:, 0, 0],
        exact,
        res8.dc_gain_reduced,
        cmp.reference_dc_gain,
        res8.wheel_hop_hz,
        cmp.reference_wheel_hop_hz,
    )
    print(f"{'auto G_red, order 8'.ljust(22)} {red8.row()}")
    hsv = res.hsv
    print(
        f"  Hankel singular values 7-9: {hsv[6]:.3g} {hsv[7]:.3g} {hsv[8]:.3g}: order 6 drops the "
        f"pair at {cmp.reduced.worst_frequency_hz:.1f} Hz (frame torsion of the reference vehicle)"
    )
    # the j = 3 unconstrained fit: the state-space chain is refused (improper H);
    # the frequency-domain chain still gives its full-order G_11
    g3 = frequency_domain_g_ii(j3.model, car, f, "FL")
    dc3 = float(np.real(frequency_domain_g_ii(j3.model, car, [0.0], "FL")[0]))
    e3 = errors(f, g3, exact, dc3, cmp.reference_dc_gain, None, cmp.reference_wheel_hop_hz)
    print(f"{'j=3 unconstr., full G'.ljust(22)} {e3.row()}   (frequency-domain chain)")
    try:
        build(j3.model, car)
        j3_note = "state-space chain accepted"
    except ValueError as err:
        j3_note = f"state-space chain refused: {str(err).splitlines()[0]}"
    print(f"  j = 3 unconstrained: {j3_note}")

    lap("errors")
    print("\n== 4. wheel hop (section 10.2, Table 4) ==")
    print(
        f"  G_red poles {res.wheel_hop_hz:.2f} Hz, eq. (27) {res.wheel_hop_eq27_hz:.2f} Hz, "
        f"reference vehicle (exact) {cmp.reference_wheel_hop_hz:.2f} Hz"
    )

    print("\n== 5. parametric studies (section 10.1, Figures 12-15; Table 4) ==")
    from gqcar.study import run_study
    from gqcar.wheelhop import format_wheel_hop_table, wheel_hop_table

    print(
        "  G_11 (FL) of the recommended model, Table 2/3 car; full-order poles (hop) and "
        "G_red order 6 (hop_r);\n  |G| absolute m/m, OS = step overshoot, Ts = 2 % settling, "
        "d y_ss = steady-state change against the baseline"
    )
    studies = []
    for fname, title, key, values in STUDIES:
        st = run_study(rec.model, car, [(key, values)], order=6, wheel="FL")
        labels = _variant_labels(st, key)
        studies.append((fname, title, key, st, labels))
        print(f"\n{title} ({key})")
        print(_study_table(st, labels))
    dss = {
        key: float(np.max(np.abs(st.dc_gain / st.dc_gain[0] - 1.0)) * 100.0)
        for _, _, key, st, _ in studies
    }
    print(
        "\n  steady state: damping changes it by at most "
        f"{max(dss[k] for k in dss if 'damping' in k):.2g} % (paper 10.1c: unchanged), "
        f"front stiffness by {dss['suspension.stiffness_N_per_mm.front']:.2g} % "
        "(10.1a: slightly changed)"
    )
    print("\nTable 4: unsprung mass (unsprung.mass_kg.front), eq. (27), G_red poles, exact")
    # Table 4's full-order column from the Figure 15 study (same model, wheel and masses)
    hop_study = next(st for _, _, key, st, _ in studies if key == "unsprung.mass_kg.front")
    table4 = wheel_hop_table(rec.model, car, "FL", reference=ref, study=hop_study)
    print(format_wheel_hop_table(table4, "FL"))

    lap("studies")
    figures: list[str] = []
    if not args.no_plots:
        from gqcar.plots.response import (
            plot_orders,
            plot_quarter_car,
            plot_reduction,
            plot_variants,
        )

        for fname, title, key, st, labels in studies:
            # Figure 15 in mass order (75, 100, 125 %); the others baseline first
            idx = np.argsort(st.values[key]) if key.startswith("unsprung") else range(len(st))
            responses = {labels[k]: st.response[k] for k in idx}
            steps = {labels[k]: st.step[k] for k in idx}
            figures.append(
                str(
                    plot_variants(
                        st.freq_hz,
                        responses,
                        st.t_s,
                        steps,
                        out / fname,
                        f"{title}: G_11 (FL), recommended model",
                    )
                )
            )

        figures.append(str(plot_reduction(res, out / "figure11_reduction.png")))
        figures.append(str(plot_quarter_car(res, out / "figure17_quarter_car.png", reference=ref)))
        figures.append(str(plot_orders(res, out / "figure10_orders.png")))
        try:
            from gqcar.plots.fit import plot_fit
        except ImportError:  # pragma: no cover - the fit figures are a separate module
            plot_fit = None
        if plot_fit is not None:
            figures.append(str(plot_fit(rec, out / "figure05_fit.png")))
            from gqcar.plots.fit import plot_fit_orders

            # the paper's setting: j = 1, 2, 3 without constraints, the FL and RL tests
            figures.append(
                str(plot_fit_orders(tests, (1, 2, 3), out / "figure05_orders.png", fits={3: j3}))
            )
        print("\nfigures: " + ", ".join(figures))
        lap("figures")

    result = res.to_result_json()
    result["validation"] = cmp.to_dict()
    result["validation"]["reduced_order_8"] = red8.to_dict()
    result["paper_j3_unconstrained"] = {
        "n_pairs": 3,
        "frequency_domain_full_order": e3.to_dict(),
        "note": j3_note,
    }
    result["inputs"] = {"step_tests": [str(p) for p in files], "car": str(car_path)}
    atomic_write_text(out / "MODEL.json", json.dumps(model_doc, indent=2) + "\n")
    atomic_write_text(out / "RESULT.json", json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {out / 'MODEL.json'}, {out / 'RESULT.json'}")
    lap("write")
    print(f"demo done in {time.perf_counter() - t_start:.1f} s")
    print("  steps (s): " + ", ".join(f"{k} {v:.1f}" for k, v in phases.items()))
    return 0
