"""``gqcar tables [--data DIR] [--vehicle fox]``: the paper's Tables 1 and 6 for the reference car.

Table 1: the shared-pole fit for j = 1, 2, 3 without x(0)/x'(0) constraints
(the paper's setting; reciprocity ties on).  Table 6: the Appendix B initial
estimates (eq. 28-31) for j = 1, 2, 3, with ``method="paper"`` (the literal
j-time-step model) and expfit's default (Hankel DMD).  The reference
vehicle's modes are printed beside.  Without ``--data`` the paper's setting
is simulated (T = 0.02 s, 1.5 s, 1 kN, all four corners, noise-free), which
is what ``data/fox`` holds.
"""

from __future__ import annotations

from gqcar.errors import InputError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "tables", help="print the paper's Tables 1 and 6 for the reference vehicle"
    )
    p.add_argument("--data", default=None, help="step-test CSV directory (default: simulate)")
    p.add_argument("--vehicle", default="fox", help="reference vehicle (default: fox)")
    p.set_defaults(run=run)


def _rows(sigma, omega) -> list[str]:  # numpy arrays
    return [f"{s:10.3f} {w:10.3f}" for s, w in zip(sigma, omega, strict=True)]


def run(args) -> int:
    import numpy as np

    import expfit
    from gqcar.commands.simulate import reference_vehicle
    from gqcar.identify import fit_step_tests
    from gqcar.reference import format_modes

    vehicle = reference_vehicle(args.vehicle)
    if args.data is None:
        tests = vehicle.step_tests(0.02, 1.5, 1000.0)
        where = f"reference:{args.vehicle} simulated, T = 0.02 s, 1.5 s, 1 kN"
    else:
        from gqcar.io.steptest_csv import read_step_tests

        tests = read_step_tests(args.data)
        where = args.data
    modes = vehicle.modes(max_frequency_hz=30.0)
    ref = [f"{m.kind:<14}{m.sigma_per_s:8.3f} {m.omega_rad_s:9.3f}" for m in modes]

    print(f"Table 1 (reference vehicle): sigma [1/s] and omega [rad/s] for j pairs; data {where}")
    print("fit without x(0)/x'(0) constraints, reciprocity tied\n")
    print(f"{'j':>3} {'sigma':>10} {'omega':>10}   | reference mode  sigma     omega")
    for j in (1, 2, 3):
        ident = fit_step_tests(tests, j, constraints=False)
        rows = _rows(ident.fit.sigma, ident.fit.omega)
        for k, r in enumerate(rows):
            right = ref[k] if (j == 3 and k < len(ref)) else ""
            print(f"{j if k == 0 else '':>3} {r}   | {right}")
    if len(ref) > 3:
        print(f"{'':>25}| {ref[3]}")

    grids = {(t.dt_s, t.time_s.size) for t in tests}
    if len(grids) > 1:
        raise InputError(f"{where}: Table 6 needs all tests on one time grid, got {len(grids)}")
    t = tests.tests[0].time_s
    Y = np.concatenate([s.receptance_m_per_N for s in tests])
    print("\nTable 6 (reference vehicle): Appendix B initial estimates (eq. 28-31)\n")
    print(f"{'j':>3} {'paper sigma':>12} {'omega':>9} {'default sigma':>14} {'omega':>9}")
    for j in (1, 2, 3):
        paper = expfit.initial_estimate(t, Y, j, method="paper")
        default = expfit.initial_estimate(t, Y, j)
        for k in range(j):
            a = (
                f"{paper.sigma[k]:12.3f} {paper.omega[k]:9.3f}"
                if k < paper.sigma.size
                else f"{'-':>12} {'-':>9}"
            )
            b = (
                f"{default.sigma[k]:14.3f} {default.omega[k]:9.3f}"
                if k < default.sigma.size
                else f"{'-':>14} {'-':>9}"
            )
            print(f"{j if k == 0 else '':>3} {a} {b}")
    print("\nReference modes (baseline suspension, up to 30 Hz):")
    print(format_modes(modes))
    return 0
