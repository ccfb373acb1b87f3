"""Automatic choice of the number of pairs j (``n_pairs="auto"``).

Criterion, in this order:

1. Fit every order j = 1 .. ``max_pairs``, each from its own Appendix B
   estimate (eq. 28-31).  Where the estimate finds fewer than j pairs (a weak
   mode under stronger ones or under noise), order j starts from the order
   j-1 optimum plus one pair estimated from the order j-1 residuals
   ("greedy" continuation, recorded in the table's ``start``); where the
   residual shows no pair either, the search stops.  At j = 1 an estimate
   that finds no pair makes the order inadmissible.
2. An order is *admissible* when its fit carries no disqualifying
   :class:`~expfit.FitFlag` (``FitResult.admissible``): not converged, a
   rank-deficient Jacobian, a parameter at a bound, a decay rate beyond what
   the sampling resolves, a pair with a standard error above half its value,
   or two coinciding pairs -- the doubts that mean "more pairs than the data
   support".  With ``residual_pairs=ResidualPairs.ADMIT`` the bound doubts of
   *residual pairs* are forgiven (:func:`admissible_with_residual_pairs`).
   The decision reads the flags and masks, never the warning texts.
3. Among admissible orders choose the smallest Bayesian information criterion

       BIC(j) = n ln(RSS_j / n) + k_j ln n,

   with n the number of samples and k_j the number of free parameters
   (2j nonlinear plus the free linear coefficients after constraints and
   ties).  BIC is consistent (it finds the true order of a sum of
   exponentials in noise as n grows) and penalises the linear coefficients,
   which dominate the parameter count for many channels.  The search stops
   at an order that fits to round-off (RSS below ``EXACT_RTOL`` of the data
   energy) and after two consecutive inadmissible orders.
4. The table of candidates, with RSS, BIC, AIC, the largest channel NRMSE,
   the number of residual pairs and how many of each order's pairs persist
   (within 5% in s) into the next order, is kept in
   ``FitResult.order_selection`` and printed by the report.

Compilation is most of the search's time (one XLA program per order): while
order j is fitted, the program of order j + 1 compiles in a background thread
(:func:`expfit.fixed_order.compile_ahead`; the same program, the same answer)
when the Appendix B estimate of order j + 1 finds its j + 1 pairs.

On noise-free data of a finite sum of modes the residual collapses at the
true order and the extra pairs of higher orders are not identifiable
(rank-deficient or poorly determined), so the true order is chosen.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from expfit import diagnostics
from expfit.estimate import InitialEstimate, initial_estimate
from expfit.fixed_order import compile_ahead, discard_ahead, fit_blocks
from expfit.result import FitResult
from expfit.status import FitFlag, ResidualPairs

EXACT_RTOL = 1e-24
"""RSS below this fraction of the data energy is an exact fit: higher orders are not tried."""

POORLY_DETERMINED_RATIO = 0.5
"""A standard error above this fraction of its value: poorly determined (as the flag)."""

_BOUND_FLAGS = frozenset(
    {
        FitFlag.OMEGA_AT_ZERO,
        FitFlag.OMEGA_AT_NYQUIST,
        FitFlag.DECAY_UNRESOLVED,
        FitFlag.POORLY_DETERMINED,
    }
)
"""Disqualifying flags that :func:`admissible_with_residual_pairs` re-checks pair by pair."""


def _first_disqualifying(flags, ignore=frozenset()) -> FitFlag | None:
    bad = sorted((f for f in flags if f.disqualifying and f not in ignore), key=lambda f: f.value)
    return bad[0] if bad else None


def admissible_with_residual_pairs(fit: FitResult) -> tuple[bool, FitFlag | None]:
    """(admissible, the flag that rejects it) of one order, residual pairs admitted.

    The plain rule (``FitResult.admissible``) rejects every pair at a bound of
    the band, because under noise such a pair is usually a spurious one.  On a
    record whose modes above the band alias into it, or leave a transient of a
    few samples, those pairs (:func:`expfit.diagnostics.residual_pairs`) are
    not spurious: they are well determined, lower the BIC by orders of
    magnitude, and rejecting them leaves their share in the in-band pairs.
    Here an order is admissible when it carries no disqualifying flag other
    than the bound doubts and every pair is determined: each in-band pair's
    sigma and omega, and each residual pair's sigma (its omega sits at a
    bound, where a relative standard error means nothing), have a standard
    error below half the value.  BIC still prices each extra pair, so
    noise-fitting pairs lose.
    """
    flag = _first_disqualifying(fit.flags, _BOUND_FLAGS)
    if flag is not None:
        return False, flag
    resid = diagnostics.residual_pairs(fit)
    sigma, omega = np.asarray(fit.sigma, float), np.asarray(fit.omega, float)
    loose = (np.asarray(fit.sigma_se) > POORLY_DETERMINED_RATIO * sigma) | (
        ~resid & (np.asarray(fit.omega_se) > POORLY_DETERMINED_RATIO * omega)
    )
    if np.any(loose):
        return False, FitFlag.POORLY_DETERMINED
    return True, None


def order_verdict(
    fit: FitResult, residual_pairs: ResidualPairs = ResidualPairs.REJECT
) -> tuple[bool, FitFlag | None]:
    """(admissible, the flag that rejects it or None) of one candidate order.

    ``ResidualPairs.REJECT``: no disqualifying flag (``FitResult.admissible``);
    ``ResidualPairs.ADMIT``: :func:`admissible_with_residual_pairs`.
    """
    if residual_pairs is ResidualPairs.ADMIT:
        return admissible_with_residual_pairs(fit)
    flag = _first_disqualifying(fit.flags)
    return flag is None, flag


def _estimate(blocks, j: int) -> InitialEstimate:
    single = len(blocks) == 1
    return initial_estimate(blocks[0][0] if single else blocks, blocks[0][1] if single else None, j)


def _greedy_start(blocks, previous: FitResult):
    """Previous optimum plus one pair estimated from its residuals, or None.

    Used when the Appendix B estimate of order j finds fewer than j pairs (a
    weak mode hidden under stronger ones or under noise): the residual of the
    order j-1 fit no longer contains the strong modes, so the estimate can
    see the next one.
    """
    try:
        est = _estimate([(t, R) for (t, _), R in zip(blocks, previous.residuals, strict=True)], 1)
    except ValueError:
        return None
    if est.sigma.size == 0:
        return None
    return (
        np.concatenate([previous.sigma, est.sigma[:1]]),
        np.concatenate([previous.omega, est.omega[:1]]),
    )


def _persisting(poles_a: np.ndarray, poles_b: np.ndarray, rtol: float = 0.05) -> int:
    return (
        int(sum(np.min(np.abs(poles_b - p) / abs(p)) < rtol for p in poles_a))
        if poles_b.size
        else 0
    )


def _row(j: int, res: FitResult, how: str, verdict: str, ok: bool, n_resid: int) -> dict:
    n = res.n_observations
    rss = 2.0 * res.cost
    k = res.n_parameters
    with np.errstate(divide="ignore"):
        loglik = n * np.log(max(rss, 1e-300) / n)
    return dict(
        n_pairs=j,
        rss=rss,
        bic=float(loglik + k * np.log(n)),
        aic=float(loglik + 2 * k),
        max_nrmse=float(np.max(res.nrmse)),
        verdict=verdict,
        chosen=False,
        persistent=0,
        start=how,
        flags=sorted(f.value for f in res.flags),
        admissible=ok,
        residual_pairs=n_resid,
    )


def select_order(
    blocks,
    *,
    max_pairs: int = 8,
    residual_pairs: ResidualPairs | str = ResidualPairs.REJECT,
    **options,
) -> FitResult:
    """Fit j = 1..max_pairs and return the BIC-best admissible fit (see module docstring).

    ``residual_pairs``: :class:`~expfit.ResidualPairs` (or its value),
    whether an order with residual pairs can be admissible.
    """
    mode = ResidualPairs.parse(residual_pairs)
    admit = mode is ResidualPairs.ADMIT
    if not isinstance(max_pairs, int) or max_pairs < 1:
        raise ValueError(f"max_pairs must be a positive integer, got {max_pairs!r}")
    max_pairs = min(max_pairs, (min(t.size for t, _ in blocks) - 2) // 2)

    results: list[FitResult] = []
    rows: list[dict] = []
    energy = sum(float(np.sum(Y**2)) for _, Y in blocks)
    est_next: InitialEstimate | ValueError = _estimate(blocks, 1)
    for j in range(1, max_pairs + 1):
        start, how = None, "Appendix B estimate"
        est = est_next
        if isinstance(est, ValueError):
            raise est  # where the estimate of this order failed (computed one order early)
        if est.sigma.size < j and results:
            start, how = _greedy_start(blocks, results[-1]), "previous order + residual pair"
            if start is None:
                break  # neither the data nor the residual show another mode
        if j < max_pairs:
            # The next order's program compiles while this order runs, when its own
            # estimate shows that it will be tried (a greedy start depends on this fit).
            try:
                est_next = _estimate(blocks, j + 1)
            except ValueError as err:  # raised only if the search reaches order j + 1
                est_next = err
            else:
                if est_next.sigma.size >= j + 1:
                    compile_ahead(blocks, j + 1, **options)
        try:
            res = fit_blocks(
                blocks, j, initial=start, estimate=est if start is None else None, **options
            )
        except ValueError as err:  # too many parameters for the record
            rows.append(
                dict(
                    n_pairs=j,
                    rss=np.nan,
                    bic=np.nan,
                    aic=np.nan,
                    max_nrmse=np.nan,
                    verdict=f"rejected: {err}",
                    chosen=False,
                    persistent=0,
                    flags=[],
                    admissible=False,
                )
            )
            break
        ok, flag = order_verdict(res, mode)
        n_resid = int(np.sum(diagnostics.residual_pairs(res)))
        verdict = (
            "admissible" + (f" ({n_resid} residual pair(s))" if admit and n_resid else "")
            if ok
            else "rejected: " + flag.summary
        )
        if start is None and est.sigma.size < j:  # only at j = 1: the estimate found no pair
            ok = False
            verdict = f"rejected: the Appendix B estimate found only {est.sigma.size} pair(s)"
        rows.append(_row(j, res, how, verdict, ok, n_resid))
        results.append(res)
        if rows[-1]["rss"] <= EXACT_RTOL * energy:
            break  # nothing left to explain: higher orders fit round-off
        if len(rows) >= 2 and not (rows[-1]["admissible"] or rows[-2]["admissible"]):
            break  # two orders in a row not supported by the data: stop searching
    discard_ahead()  # an order compiled ahead that the search did not reach
    for a in range(len(results) - 1):
        rows[a]["persistent"] = _persisting(results[a].poles, results[a + 1].poles)
    admissible = [i for i in range(len(results)) if rows[i]["admissible"]]
    if admissible:
        best = min(admissible, key=lambda i: rows[i]["bic"])
        extra: tuple[str, ...] = ()
    else:
        best = 0
        extra = ("no order was admissible; the order-1 fit is returned",)
    rows[best]["chosen"] = True
    chosen = results[best]
    note = (
        f"n_pairs='auto' chose j={chosen.n_pairs} by BIC among admissible orders "
        f"{[rows[i]['n_pairs'] for i in admissible]}"
        + (" (residual pairs allowed)" if admit else "")
    )
    return dataclasses.replace(
        chosen,
        order_selection=tuple(rows),
        warnings=extra + tuple(chosen.warnings),
        info={**chosen.info, "order_selection": note},
    )
