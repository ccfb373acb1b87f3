"""``gqcar demo [-o DIR]``: the whole paper on the bundled ``data/fox`` step tests.

Steps (paper sections 4-10, Appendices C-D), with the Table 2/3 car values:

1. fit the step tests: the recommended setting (automatic order, x(0) = x'(0) = 0)
   and, beside it, the paper's j = 3 without constraints;
2. the chain H -> Hf -> Hn -> G (eq. 6-25) and the 6th-order balanced
   reduction of G_11 (section 8, Matlab's balred 'MatchDC');
3. wheel hop from the poles of G_red and from eq. (27); the classic quarter car;
4. the errors against the reference vehicle's exact G_11 (the data are its
   simulated step tests);
5. figures (5, 10, 11, 17), MODEL.json and RESULT.json into DIR.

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
    p.add_argument("-o", "--output", default="demo-output", help="output directory (demo-output)")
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
    from gqcar.io_csv import write_step_tests_dir
    from gqcar.reference import fox_like

    tests = fox_like().step_tests(dt_s=0.02, duration_s=1.5, force_N=1000.0)
    return write_step_tests_dir(tests, directory)


def run(args) -> int:
    import numpy as np

    from gqcar.build import build, frequency_domain_g_ii
    from gqcar.io_csv import atomic_write_text, read_step_tests
    from gqcar.io_toml import default_car_path, read_car
    from gqcar.reference import fox_like
    from gqcar.validation import compare_build, frequency_grid

    t_start = time.perf_counter()
    out = Path(args.output)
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

    print("\n== 1. fit (sections 4-5) ==")
    rec = fit_step_tests(tests, "auto", constraints=True)
    print("recommended: automatic order, x(0) = x'(0) = 0")
    print(rec.report())
    j3 = fit_step_tests(tests, 3, constraints=False)
    print("\nthe paper's setting: j = 3, no constraints")
    print(j3.report())

    print("\n== 2. chain H -> Hn -> G and reduction (sections 6-8, Appendix C) ==")
    res = build(rec.model, car, order=6, wheel="FL")
    print(res.summary())

    print("\n== 3. errors against the reference vehicle's exact G_11 ==")
    cmp = compare_build(res, ref)
    print(cmp.table("auto"))
    # why order 6 sits at ~3%: G_11 has four significant pole pairs in 0.1-25 Hz
    # (body, wheel hop, frame torsion); order 8 keeps the torsion pair too
    res8 = build(rec.model, car, order=8, wheel="FL")
    cmp8 = compare_build(res8, ref)
    print(f"{'auto G_red, order 8'.ljust(22)} {cmp8.reduced.row()}")
    hsv = res.hsv
    print(
        f"  Hankel singular values 7-9: {hsv[6]:.3g} {hsv[7]:.3g} {hsv[8]:.3g}: order 6 drops the "
        f"pair at {cmp.reduced.worst_frequency_hz:.1f} Hz (frame torsion of the reference vehicle)"
    )
    # the j = 3 unconstrained fit: the state-space chain is refused (improper H);
    # the frequency-domain chain still gives its full-order G_11
    f = frequency_grid()
    i = 0
    exact = ref.ground_to_body(2j * np.pi * f, car)[:, i, i]
    g3 = frequency_domain_g_ii(j3.model, car, f, "FL")
    dc3 = float(np.real(frequency_domain_g_ii(j3.model, car, [0.0], "FL")[0]))
    from gqcar.validation import errors

    e3 = errors(f, g3, exact, dc3, cmp.reference_dc_gain, None, cmp.reference_wheel_hop_hz)
    print(f"{'j=3 unconstr., full G'.ljust(22)} {e3.row()}   (frequency-domain chain)")
    try:
        build(j3.model, car)
        j3_note = "state-space chain accepted"
    except ValueError as err:
        j3_note = f"state-space chain refused: {str(err).splitlines()[0]}"
    print(f"  j = 3 unconstrained: {j3_note}")

    print("\n== 4. wheel hop (section 10.2, Table 4) ==")
    print(
        f"  G_red poles {res.wheel_hop_hz:.2f} Hz, eq. (27) {res.wheel_hop_eq27_hz:.2f} Hz, "
        f"reference vehicle (exact) {cmp.reference_wheel_hop_hz:.2f} Hz"
    )

    figures: list[str] = []
    if not args.no_plots:
        from gqcar.plots.response import plot_orders, plot_quarter_car, plot_reduction

        figures.append(str(plot_reduction(res, out / "figure11_reduction.png")))
        figures.append(str(plot_quarter_car(res, out / "figure17_quarter_car.png", reference=ref)))
        figures.append(str(plot_orders(res, out / "figure10_orders.png")))
        try:
            from gqcar.plots.fit import plot_fit
        except ImportError:  # pragma: no cover - the fit figures are a separate module
            plot_fit = None
        if plot_fit is not None:
            figures.append(str(plot_fit(rec, out / "figure05_fit.png")))
        print("\nfigures: " + ", ".join(figures))

    model_doc = rec.to_model_json()
    result = res.to_result_json()
    result["validation"] = cmp.to_dict()
    result["validation"]["reduced_order_8"] = cmp8.reduced.to_dict()
    result["paper_j3_unconstrained"] = {
        "n_pairs": 3,
        "frequency_domain_full_order": e3.to_dict(),
        "note": j3_note,
    }
    result["inputs"] = {"step_tests": [str(p) for p in files], "car": str(car_path)}
    atomic_write_text(out / "MODEL.json", json.dumps(model_doc, indent=2) + "\n")
    atomic_write_text(out / "RESULT.json", json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {out / 'MODEL.json'}, {out / 'RESULT.json'}")
    print(f"demo done in {time.perf_counter() - t_start:.1f} s")
    return 0
