"""Benchmark: chain H -> Hn -> G + 6th-order reduction of G_11, per parameter variant.

Three routes on the same fitted model of the reference vehicle (data/fox):

1. **gqcar** -- :func:`gqcar.chain.ground_to_body` (state-space interconnection,
   jax.numpy assembly) + :func:`gqcar.lti.reduction.balred` (scipy, MatchDC); the
   body block (receptance realisation) is built once, outside the loop, since it
   does not depend on the suspension/unsprung parameters.
2. **python-control** -- the same interconnection with ``control.interconnect``
   (body block with displacement and velocity outputs, one wheel block per
   corner, static suspension gains), then ``control.balred`` (MatchDC) when
   slycot is importable, else our balred on python-control's interconnected
   system (reported).
3. **the paper's symbolic route** -- a sympy transcription of the section 9
   Matlab code for a j = 3 fit (no constraints, as in the paper): H(s) from the
   exponentials, Hn = ((H^-1 - Do + Dn)^-1) Dn, G = (A - Hn^-1)^-1 B, numden of
   G_11; exact rational arithmetic (fraction field QQ(s), so common factors
   cancel, unlike Matlab's floating symbolic).  Reports the polynomial orders
   of Hn_11 and G_11 and the time (one variant; not repeated).

Usage: ``python benchmarks/bench_chain.py [--model MODEL.json] [--variants 20]``.
Prints a markdown table and writes ``benchmarks/results_chain.json``.
"""

from __future__ import annotations

import os

# Small dense matrices (48 states): multi-threaded BLAS only adds synchronisation
# (measured: a 48x6 lu_solve took 8 ms with OpenBLAS threads on a loaded 2-core
# machine, 20 us single-threaded).  Set before numpy is imported; override from
# the environment if you like.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent


def fitted_model(path: str | None, n_pairs, constraints: bool, relative_degree_two=False):
    """The model of the routes.  ``relative_degree_two``: x(0) = x'(0) = 0 (D = 0 and
    sum Re r = 0), so that the body's velocity output has no feedthrough: with one,
    the damper loop is algebraic, which ``control.interconnect`` refuses and our chain
    solves."""
    from gqcar.commands.demo import find_data, step_test_files
    from gqcar.identify import fit_step_tests
    from gqcar.io.steptest_csv import read_step_tests
    from gqcar.modal import ModalModel
    from gqcar.reference import fox_like

    if path:
        return ModalModel.from_dict(json.loads(Path(path).read_text()))
    d = find_data("fox")
    tests = read_step_tests(step_test_files(d)) if d else fox_like().step_tests()
    if relative_degree_two:
        kw = {"zero_initial_displacement": True, "zero_initial_velocity": True}
        return fit_step_tests(tests, n_pairs, **kw).model
    return fit_step_tests(tests, n_pairs, constraints=constraints).model


def variants(n: int):
    """Front stiffness x front damping grid around Table 2's new suspension."""
    from gqcar.io.car_toml import apply_override, default_car_path, get_value, read_car

    base = read_car(default_car_path())
    k0 = float(get_value(base, "suspension.stiffness_N_per_mm.front"))
    c0 = float(get_value(base, "suspension.damping_Ns_per_mm.front"))
    out = []
    for a in np.linspace(0.75, 1.5, n):
        car = apply_override(base, "suspension.stiffness_N_per_mm.front", round(k0 * a, 6))
        car = apply_override(car, "suspension.damping_Ns_per_mm.front", round(c0 * (2.5 - a), 6))
        out.append(car)
    return out


def _timeit(fn, cars, repeat: int = 3) -> tuple[float, list]:
    fn(cars[0])  # warm-up (jax tracing, imports)
    best = np.inf
    results = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        results = [fn(c) for c in cars]
        best = min(best, (time.perf_counter() - t0) / len(cars))
    return best, results


# ------------------------------------------------------------------ routes
def route_gqcar(model):
    from gqcar.chain import body_state_space, ground_to_body
    from gqcar.lti.reduction import balred

    body = body_state_space(model)

    def run(car):
        G11 = ground_to_body(body, car).subsystem(0, 0)
        return balred(G11, 6, method="matchdc")

    return run


def route_gqcar_jit(model):
    """jax.jit of the chain assembly + singular perturbation only (no separate HSV pass)."""
    import jax

    from expfit import numerics
    from gqcar.chain import body_state_space, chain_matrices
    from gqcar.lti.reduction import singular_perturbation
    from gqcar.lti.statespace import StateSpace

    body = tuple(body_state_space(model))
    jitted = jax.jit(chain_matrices)

    def run(car):
        with numerics():
            A, B, C, D = (np.asarray(x) for x in jitted(body, *car.corner_arrays()))
        G11 = StateSpace(A, B[:, :1], C[:1], D[:1, :1])
        return singular_perturbation(G11, 6)

    return run


def route_control(model):
    import control as ct

    from gqcar.lti.reduction import balred
    from gqcar.receptance import receptance_state_space

    try:
        import slycot  # noqa: F401

        have_slycot = True
    except ImportError:
        have_slycot = False
    rs = receptance_state_space(model, outputs="both")
    names_f = [f"f{i}" for i in range(4)]
    names_y = [f"x{i}" for i in range(4)] + [f"v{i}" for i in range(4)]
    body = ct.ss(rs.A, rs.B, rs.C, rs.D, inputs=names_f, outputs=names_y, name="body")

    def run(car):
        ko = car.test.stiffness_N_per_m.per_corner()
        co = car.test.damping_Ns_per_m.per_corner()
        kn = car.suspension.stiffness_N_per_m.per_corner()
        cn = car.suspension.damping_Ns_per_m.per_corner()
        mu = car.unsprung.mass_kg.per_corner()
        kt = car.unsprung.tyre_stiffness_N_per_m.per_corner()
        ctyre = car.unsprung.tyre_damping_Ns_per_m.per_corner()
        blocks = [body]
        for i in range(4):
            # wheel i: [x_i, v_i, u_g_i] -> [x_u, v_u] (eq. 19-22); states x_u and
            # w = v_u - g u_g (g = Ct/m_u) absorb the tyre dashpot's input derivative
            m, g = mu[i], ctyre[i] / mu[i]
            Aw = [[0.0, 1.0], [-(kn[i] + kt[i]) / m, -(cn[i] + ctyre[i]) / m]]
            Bw = [[0.0, 0.0, g], [kn[i] / m, cn[i] / m, (kt[i] - (cn[i] + ctyre[i]) * g) / m]]
            Cw = [[1.0, 0.0], [0.0, 1.0]]
            Dw = [[0.0, 0.0, 0.0], [0.0, 0.0, g]]
            blocks.append(
                ct.ss(
                    Aw,
                    Bw,
                    Cw,
                    Dw,
                    inputs=[f"x{i}", f"v{i}", f"ug{i}"],
                    outputs=[f"xu{i}", f"vu{i}"],
                    name=f"wheel{i}",
                )
            )
            # extra body force: f = Kn x_u + Cn v_u - dK x - dC v (H contains Do)
            blocks.append(
                ct.ss(
                    [],
                    [],
                    [],
                    [[kn[i], cn[i], -(kn[i] - ko[i]), -(cn[i] - co[i])]],
                    inputs=[f"xu{i}", f"vu{i}", f"x{i}", f"v{i}"],
                    outputs=[f"f{i}"],
                    name=f"susp{i}",
                )
            )
        G = ct.interconnect(
            blocks, inplist=[f"ug{i}" for i in range(4)], outlist=[f"x{i}" for i in range(4)]
        )
        G11 = ct.ss(G.A, G.B[:, :1], G.C[:1, :], G.D[:1, :1])
        if have_slycot:
            return ct.balred(G11, 6, method="matchdc")
        from gqcar.lti.statespace import StateSpace

        return balred(StateSpace(G11.A, G11.B, G11.C, G11.D), 6, method="matchdc")

    return run, (
        "interconnect + control.balred"
        if have_slycot
        else "control.interconnect + gqcar balred (slycot not installed)"
    )


def route_symbolic(model, car):
    """The section 9 Matlab code in sympy; returns orders, seconds, and G_11(s) as (num, den).

    Same algebra as the Matlab code, written fraction-free so that sympy's exact
    arithmetic stays polynomial (Matlab's symbolic toolbox does the equivalent
    internally).  With the common denominator d(s) = prod_k ((s+sigma_k)^2+omega_k^2)
    of the fitted exponentials, H = N / d, and Delta = Dn - Do:

        Hn = ((H^-1 - Do + Dn)^-1) Dn = P^-1 N Dn,           P = d I + N Delta
        G  = (A - Hn^-1)^-1 B          = Cw Q^-1 R Cw^-1,     Q = N Dn^2 - P Cw,
                                                              R = -N Dn Dt
        Hn_11 = [adj(P) N Dn]_11 / det P,   G_11 = [adj(Q) R]_11 / det Q

    with Cw = M_u s^2 + Dn + Dt, A = Cw^-1 Dn, B = -Cw^-1 Dt (eq. 21-25).  Exact
    rational coefficients (the fit's floats converted exactly), polynomial ring QQ[s].
    """
    import sympy as sp
    from sympy.polys.matrices import DomainMatrix

    t0 = time.perf_counter()
    s = sp.symbols("s")
    ring = sp.QQ[s]

    def q(x):
        return sp.Rational(float(x))

    def poly(expr):
        return ring.from_sympy(sp.expand(expr))

    coef = model.coefficients_m_per_N
    sig, om = model.sigma, model.omega
    quad = [(s + q(sig[k])) ** 2 + q(om[k]) ** 2 for k in range(model.n_pairs)]
    d = sp.Mul(*quad)

    def n_entry(e, p):
        # N = d * H = d * s * X(s), X = L{R0 + sum e^{-sigma t}(a sin wt + b cos wt)}
        c = coef[e, p]
        expr = q(c[0]) * d
        for k in range(model.n_pairs):
            a, b, sk, wk = q(c[1 + 2 * k]), q(c[2 + 2 * k]), q(sig[k]), q(om[k])
            rest = sp.Mul(*(quad[:k] + quad[k + 1 :]))
            expr += s * (a * wk + b * (s + sk)) * rest
        return poly(expr)

    H1 = [n_entry(0, p) for p in range(4)]
    H3 = [n_entry(2, p) for p in range(4)]
    # H assembled from the FL and RL tests exactly as in the Matlab code
    Nm = [
        [H1[0], H1[1], H1[2], H1[3]],
        [H1[1], H1[0], H1[3], H1[2]],
        [H1[2], H1[3], H3[2], H3[3]],
        [H1[3], H1[2], H3[3], H3[2]],
    ]
    N = DomainMatrix(Nm, (4, 4), ring)

    def diag(vals):
        return DomainMatrix.diag(vals, ring, (4, 4))

    def dyn(k, c):
        return [poly(q(k[i]) + q(c[i]) * s) for i in range(4)]

    do = dyn(car.test.stiffness_N_per_m.per_corner(), car.test.damping_Ns_per_m.per_corner())
    dn = dyn(
        car.suspension.stiffness_N_per_m.per_corner(), car.suspension.damping_Ns_per_m.per_corner()
    )
    dt = dyn(
        car.unsprung.tyre_stiffness_N_per_m.per_corner(),
        car.unsprung.tyre_damping_Ns_per_m.per_corner(),
    )
    mu = car.unsprung.mass_kg.per_corner()
    cw = [poly(q(mu[i]) * s**2) + dn[i] + dt[i] for i in range(4)]
    dpoly = poly(d)
    P = diag([dpoly] * 4) + N * diag([dn[i] - do[i] for i in range(4)])
    adjP, detP = P.adj_det()
    hn11 = (adjP * N * diag(dn)).to_Matrix()[0, 0]
    Q = N * diag([dn[i] ** 2 for i in range(4)]) - P * diag(cw)
    R = -(N * diag([dn[i] * dt[i] for i in range(4)]))
    adjQ, detQ = Q.adj_det()
    g11 = (adjQ * R).to_Matrix()[0, 0]
    num = sp.Poly(g11, s)
    den = sp.Poly(ring.to_sympy(detQ), s)
    elapsed = time.perf_counter() - t0
    return {
        "seconds": elapsed,
        "Hn_11_orders": [sp.Poly(hn11, s).degree(), sp.Poly(ring.to_sympy(detP), s).degree()],
        "G_11_orders": [num.degree(), den.degree()],
        "paper_orders": {"Hn": 28, "G": "35/36"},
        "G_11_tf": (
            [float(c) for c in num.all_coeffs()],
            [float(c) for c in den.all_coeffs()],
        ),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", help="MODEL.json (default: fit data/fox, auto + constraints)")
    ap.add_argument("--variants", type=int, default=20)
    ap.add_argument("--no-symbolic", action="store_true")
    args = ap.parse_args(argv)

    model = fitted_model(args.model, "auto", True, relative_degree_two=True)
    cars = variants(args.variants)
    t_ours, r_ours = _timeit(route_gqcar(model), cars)
    t_jit, r_jit = _timeit(route_gqcar_jit(model), cars)
    dc_jit = np.array([r.dcgain()[0, 0] for r in r_jit])
    run_ct, ct_what = route_control(model)
    t_ct, r_ct = _timeit(run_ct, cars)
    # agreement of the two numeric routes (DC gain and HSV)
    dc_ours = np.array([r.dc_gain_reduced[0, 0] for r in r_ours])
    dc_ct = np.array(
        [(r.dc_gain_reduced[0, 0] if hasattr(r, "dc_gain_reduced") else r.dcgain()) for r in r_ct]
    )
    agree = float(np.max(np.abs(dc_ours - dc_ct) / np.abs(dc_ours)))
    agree_jit = float(np.max(np.abs(dc_ours - dc_jit) / np.abs(dc_ours)))

    sym = None
    if not args.no_symbolic:
        m3 = fitted_model(None, 3, False)
        sym = route_symbolic(m3, cars[0])
        # check: the symbolic G_11 equals the frequency-domain chain of the same j = 3 model
        from gqcar.chain import chain_frequency_response

        num, den = sym.pop("G_11_tf")
        sk = 2j * np.pi * np.array([0.5, 2.0, 12.0])
        g_sym = np.polyval(num, sk) / np.polyval(den, sk)
        g_fd = chain_frequency_response(m3, cars[0], sk)[:, 0, 0]
        sym["max_rel_diff_vs_frequency_chain"] = float(np.max(np.abs(g_sym / g_fd - 1)))

    rows = [
        ("gqcar: ground_to_body + balred(6, matchdc)", t_ours, 1.0),
        ("gqcar, jit chain_matrices + singular_perturbation(6)", t_jit, t_jit / t_ours),
        (f"python-control: {ct_what}", t_ct, t_ct / t_ours),
    ]
    if sym:
        rows.append(
            (
                "paper's symbolic route (sympy, j=3, one variant)",
                sym["seconds"],
                sym["seconds"] / t_ours,
            )
        )
    print(
        f"\nfull order of G: {r_ours[0].full_order}, model pairs j = {model.n_pairs}, "
        f"{len(cars)} variants, best of 3 after warm-up\n"
    )
    print("| route | time per variant | ratio to gqcar |")
    print("|---|---:|---:|")
    for name, t, ratio in rows:
        print(f"| {name} | {t * 1e3:.2f} ms | {ratio:.1f}x |")
    print(
        f"\nDC gain agreement gqcar vs python-control route: {agree:.1e}, "
        f"vs jit route: {agree_jit:.1e} (relative)"
    )
    if sym:
        print(
            f"symbolic route: Hn_11 num/den orders {sym['Hn_11_orders']}, "
            f"G_11 num/den orders {sym['G_11_orders']} (paper, Matlab: 28 and 36)"
        )
    out = {
        "python": sys.version.split()[0],
        "machine": platform.platform(),
        "variants": len(cars),
        "full_order": r_ours[0].full_order,
        "n_pairs": model.n_pairs,
        "gqcar_s_per_variant": t_ours,
        "gqcar_jit_s_per_variant": t_jit,
        "control_s_per_variant": t_ct,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "control_route": ct_what,
        "control_vs_gqcar_dc_rel_diff": agree,
        "symbolic": sym,
        "target_s_per_variant": 5e-3,
    }
    (HERE / "results_chain.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {HERE / 'results_chain.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
