"""Force-driven basis: exact first-order-hold responses, fits to measured inputs.

References are independent of expfit: mpmath (phi functions), scipy.signal.lsim
with linear interpolation of the input (the exact first-order hold) on real
state-space models, and a scipy least_squares fit of the old step model.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal
from test_expfit_synth import OMEGA, SIGMA, coefficients, grid, model

import expfit
from expfit.basis import foh_response, phi_functions, step_response
from expfit.fixed_order import make_problem, start_vector
from expfit.projection import cost, residual


def _mp_phi(z: complex) -> tuple[complex, complex]:
    mpmath.mp.dps = 40
    zz = mpmath.mpc(z)
    e = mpmath.expm1(zz)
    return complex(e / zz), complex((e - zz) / zz**2)


@pytest.mark.parametrize(
    "z",
    [1e-12 + 1e-12j, -3e-7 + 2e-6j, 0.3 - 0.35j, -0.49 + 0.0j, 0.5 + 0.01j, -2 + 3j, -40 + 1j, 1j],
)
def test_phi_functions_against_mpmath(z):
    with expfit.numerics():
        p1, p2 = (complex(np.asarray(a)[0]) for a in phi_functions(jnp.asarray([z])))
    r1, r2 = _mp_phi(z)
    # float64 round-off; the large-|z| branch loses at most a few bits to e^z - 1 - z
    assert abs(p1 - r1) <= 4e-16 * abs(r1) + 1e-300
    assert abs(p2 - r2) <= 2e-15 * abs(r2) + 1e-300


def _real_first_order(sigma: float, omega: float):
    """x = [Re g, Im g] of g' = p g + u as a real state space (2 outputs)."""
    A = np.array([[-sigma, -omega], [omega, -sigma]])
    return A, np.array([[1.0], [0.0]]), np.eye(2), np.zeros((2, 1))


def _rig_force(t: np.ndarray, rise: float = 0.025, overshoot: float = 0.08, sag: float = 0.04):
    """A hydraulic-rig-like force history: smooth rise, overshoot, slow sag, 0 at t = 0."""
    shape = 1.0 - np.exp(-t / (rise / 2.2)) * (1.0 + overshoot * np.sin(2 * np.pi * t / (4 * rise)))
    shape = shape + overshoot * np.exp(-t / rise) * np.sin(np.pi * t / rise)
    return 1500.0 * shape * (1.0 - sag * t / t[-1])


def test_recursion_equals_lsim_first_order_hold():
    t = np.arange(300) * 0.004
    u = _rig_force(t) + 30 * np.sin(37 * t)
    poles = np.array([-1.5 + 12.0j, -40.0 + 95.0j, -1e-5 + 1e-4j])
    with expfit.numerics():
        g = np.asarray(foh_response(jnp.asarray(t), jnp.asarray(u), jnp.asarray(poles)))
    for k, p in enumerate(poles):
        A, B, C, D = _real_first_order(-p.real, p.imag)
        _, y, _ = scipy.signal.lsim((A, B, C, D), u, t, interp=True)
        ref = y[:, 0] + 1j * y[:, 1]
        np.testing.assert_allclose(g[:, k], ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    # and against a direct convolution with the exact impulse response on a 50x finer grid
    fine = np.linspace(0, t[-1], 50 * (t.size - 1) + 1)
    uf = np.interp(fine, t, u)
    h = np.exp(poles[0] * fine)
    conv = scipy.signal.fftconvolve(uf, h)[: fine.size] * (fine[1] - fine[0])
    conv -= 0.5 * (fine[1] - fine[0]) * (uf * h[0] + uf[0] * h)  # trapezoid end correction
    np.testing.assert_allclose(g[:, 0], conv[::50], rtol=0, atol=1e-5 * np.max(np.abs(conv)))


def test_constant_input_recursion_equals_closed_form_step():
    tau = np.arange(200) * 0.37
    poles = np.array([-0.02 + 0.3j, -0.5 + 0.9j, -1e-9 + 2e-9j])
    with expfit.numerics():
        a = np.asarray(foh_response(jnp.asarray(tau), jnp.ones(200), jnp.asarray(poles)))
        b = np.asarray(step_response(jnp.asarray(tau), jnp.asarray(poles)))
    ref = np.expm1(np.outer(tau, poles)) / poles  # complex expm1: fine away from tiny |p t|
    ref[:, 2] = tau * (1 + 0.5 * poles[2] * tau)  # Taylor where expm1(z)/z would cancel
    np.testing.assert_allclose(a, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, ref, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- #
# the old step model as a special case


def _old_vp_fit(t, Y, x0):
    """Independent: scipy least_squares on the old model's projected residual (numpy)."""

    def basis(params):
        s, w = params[:3], params[3:]
        return np.column_stack(
            [np.ones_like(t)]
            + [
                f(wk * t) * np.exp(-sk * t)
                for sk, wk in zip(s, w, strict=True)
                for f in (np.sin, np.cos)
            ]
        )

    def res(params):
        Q = basis(params)
        R = np.linalg.lstsq(Q, Y.T, rcond=None)[0]
        return (Y.T - Q @ R).ravel()

    sol = scipy.optimize.least_squares(
        res, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac"
    )
    s, w = sol.x[:3], sol.x[3:]
    o = np.argsort(w)
    Q = basis(sol.x)
    R = np.linalg.lstsq(Q, Y.T, rcond=None)[0].T
    cols = np.concatenate([[0], np.ravel(np.stack([1 + 2 * o, 2 + 2 * o], 1))])
    return s[o], w[o], R[:, cols]


def test_constant_input_with_static_term_reproduces_the_step_model():
    t = grid(120)
    sig, om = np.array([1.5, 2.5, 4.0]), np.array([8.0, 15.0, 25.0])
    Y = model(t, coefficients(8, 3, 4), sig, om)
    Y = Y + 1e-3 * np.random.default_rng(4).normal(size=Y.shape)
    x0 = np.concatenate([sig * 1.01, om * 0.995])
    s_ref, w_ref, R_ref = _old_vp_fit(t, Y, x0)
    strict = expfit.LevenbergMarquardt(ftol=1e-15, xtol=1e-15, gtol=1e-15, max_iterations=200)
    for inputs in (None, np.full(t.size, 2.5)):
        f = expfit.fit(
            t, Y, 3, inputs=inputs, static_term=True, initial=(x0[:3], x0[3:]), solver=strict
        )
        np.testing.assert_allclose(f.sigma, s_ref, rtol=1e-9)
        np.testing.assert_allclose(f.omega, w_ref, rtol=1e-9)
        level = 1.0 if inputs is None else 2.5
        # coefficients are per unit input: the step of height 2.5 gives 2.5 x the unit response
        np.testing.assert_allclose(
            f.coefficients * level, R_ref, rtol=0, atol=1e-8 * np.max(np.abs(R_ref))
        )
        # the mapping itself, at the same poles: least squares on the old basis
        Q = np.column_stack(
            [np.ones_like(t)]
            + [
                fn(w * t) * np.exp(-s * t)
                for s, w in zip(f.sigma, f.omega, strict=True)
                for fn in (np.sin, np.cos)
            ]
        )
        R_same = np.linalg.lstsq(Q, Y.T, rcond=None)[0].T
        np.testing.assert_allclose(
            f.coefficients * level, R_same, rtol=0, atol=1e-11 * np.max(np.abs(R_same))
        )
        assert f.admissible and f.constraints["static_term"]


# --------------------------------------------------------------------------- #
# a known two-mode system driven by a non-ideal force


def _two_mode_system():
    """Symmetric 2-dof mass-spring-damper, force at dof 0 and 1; D added as a feedthrough."""
    M = np.diag([1.0, 0.6])
    K = np.array([[900.0, -300.0], [-300.0, 700.0]])
    Cd = np.array([[4.0, -1.0], [-1.0, 3.0]])
    Z, I2 = np.zeros((2, 2)), np.eye(2)
    Minv = np.linalg.inv(M)
    A = np.block([[Z, I2], [-Minv @ K, -Minv @ Cd]])
    B = np.vstack([Z, Minv])  # inputs: forces at dof 0, 1
    C = np.hstack([I2, Z])  # outputs: displacements
    D = np.array([[2e-4, 5e-5], [5e-5, 1e-4]])  # residual compliance, symmetric
    return A, B, C, D


def _poles_residues(A, B, C):
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    up = lam.imag > 0
    order = np.argsort(lam.imag[up])
    lam_up = lam[up][order]
    # residue of H_pe at lam_k: C[p] v_k w_k B[:, e]
    r = np.einsum("pk,ke->pek", C @ V[:, up][:, order], W[up][order] @ B)
    return lam_up, r


def test_non_ideal_force_recovers_exact_poles_residues_and_static_term():
    A, B, C, D = _two_mode_system()
    poles, r = _poles_residues(A, B, C)
    t = np.arange(400) * 0.005
    u = [_rig_force(t), 0.8 * _rig_force(t, rise=0.015, overshoot=0.03, sag=0.01)]
    blocks = []
    for e in range(2):  # one block per test, each with its own force history
        sys_e = scipy.signal.StateSpace(A, B[:, [e]], C, D[:, [e]])
        _, y, _ = scipy.signal.lsim(sys_e, u[e], t, interp=True)
        blocks.append(y.T)
    # reciprocity across blocks: channel 1 (response 1 to force 0) = channel 2 (0 to force 1)
    f = expfit.fit(
        [t, t],
        blocks,
        2,
        inputs=u,
        static_term=True,
        tie_groups=[(1, 2)],
        initial=(-poles.real * 1.1, poles.imag * 0.97),
    )
    np.testing.assert_allclose(f.poles, poles, rtol=1e-8)
    chans = [(0, 0), (0, 1), (1, 0), (1, 1)]  # (excited e, response p) per channel
    for c, (e, p) in enumerate(chans):
        np.testing.assert_allclose(f.residues[c], r[p, e], rtol=1e-6)
        assert f.static[c] == pytest.approx(D[p, e], rel=1e-6)
    assert f.admissible and f.inputs is not None
    np.testing.assert_allclose(
        f.fitted[1], blocks[1], rtol=0, atol=1e-10 * np.max(np.abs(blocks[1]))
    )
    # the step response of the fit is the system's
    step = scipy.signal.step(scipy.signal.StateSpace(A, B[:, [0]], C, D[:, [0]]), T=t)[1]
    np.testing.assert_allclose(
        f.step_response(t)[:2], step.T, rtol=0, atol=1e-8 * np.max(np.abs(step))
    )


def test_non_ideal_force_from_appendix_b_start_and_auto_order():
    A, B, C, D = _two_mode_system()
    poles, _ = _poles_residues(A, B, C)
    t = np.arange(400) * 0.005
    u = _rig_force(t)
    _, y, _ = scipy.signal.lsim(scipy.signal.StateSpace(A, B[:, [0]], C, D[:, [0]]), u, t)
    f = expfit.fit(t, y.T, "auto", inputs=u, static_term=True, max_pairs=4)
    assert f.n_pairs == 2, f.report()
    np.testing.assert_allclose(f.poles, poles, rtol=1e-7)


def test_gradients_of_the_input_driven_objective_match_finite_differences():
    t = np.arange(150) * 0.01
    rng = np.random.default_rng(0)
    u = [_rig_force(t), _rig_force(t, rise=0.04)]
    Ys = [rng.normal(size=(3, t.size)) for _ in u]
    sigma, omega = np.array([2.0, 5.0]), np.array([15.0, 40.0])
    for kw in (
        dict(static_term=True, zero_initial_velocity=False, tie_groups=()),
        dict(static_term=False, zero_initial_velocity=True, tie_groups=((0, 4),)),
    ):
        with expfit.numerics():
            p = make_problem(list(zip([t, t], Ys, strict=True)), 2, inputs=u, **kw)
            x = jnp.asarray(start_vector(sigma, omega, p.omega_max, p.sigma_max * p.omega_max))
            g = np.asarray(jax.jit(jax.grad(cost))(x, p))
            J = np.asarray(jax.jit(jax.jacfwd(residual))(x, p))
            f = jax.jit(cost)
            fr = jax.jit(residual)
            h = 1e-6
            for i in range(x.size):
                e = jnp.zeros_like(x).at[i].set(h)
                fd = (float(f(x + e, p)) - float(f(x - e, p))) / (2 * h)
                assert fd == pytest.approx(g[i], rel=1e-6, abs=1e-9 * np.max(np.abs(g)))
                Jfd = (np.asarray(fr(x + e, p)) - np.asarray(fr(x - e, p))) / (2 * h)
                np.testing.assert_allclose(J[:, i], Jfd, rtol=1e-5, atol=1e-7 * np.max(np.abs(J)))


def test_bad_inputs():
    t = grid()
    Y = model(t, coefficients(2, 3, 1), SIGMA, OMEGA)
    with pytest.raises(ValueError, match=r"the input must have shape \(76,\)"):
        expfit.fit(t, Y, 3, inputs=np.ones(75))
    bad = np.ones(76)
    bad[9] = np.nan
    with pytest.raises(ValueError, match=r"input\[9\] is nan"):
        expfit.fit(t, Y, 3, inputs=bad)
    with pytest.raises(ValueError, match="zero everywhere"):
        expfit.fit(t, Y, 3, inputs=np.zeros(76))
    with pytest.raises(ValueError, match="one 1-D array per block"):
        expfit.fit([t, t], [Y, Y], 3, inputs=[np.ones(76)])
    with pytest.raises(ValueError, match="contradicts zero_initial_displacement"):
        expfit.fit(t, Y, 3, static_term=True, zero_initial_displacement=True)


def test_scipy_linalg_is_the_reference_for_lsim():
    # Premise of the lsim references: interp=True is the first-order hold (exact for a
    # linear input): compare one step with the matrix-exponential formula (Van Loan).
    A, B, _, _ = _real_first_order(3.0, 20.0)
    h, u0, u1 = 0.01, 1.0, 3.0
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:3], M[2, 3] = A * h, B * h, 1.0
    E = scipy.linalg.expm(M)
    x1 = E[:2, 2] * u0 + E[:2, 3] * (u1 - u0)
    _, y, _ = scipy.signal.lsim((A, B, np.eye(2), np.zeros((2, 1))), [u0, u1], [0, h], interp=True)
    np.testing.assert_allclose(y[1], x1, rtol=1e-12)
