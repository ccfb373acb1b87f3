"""Automatic choice of the number of pairs j (``n_pairs="auto"``).

Criterion, in this order:

1. Fit every order j = 1 .. ``max_pairs`` (each from its own Appendix B
   estimate); stop early when the estimate finds fewer than j pairs.
2. An order is *admissible* when its fit carries no disqualifying
   :class:`~expfit.FitFlag` (``FitResult.admissible``): not converged, a
   rank-deficient Jacobian, a parameter at a bound, a decay rate beyond what
   the sampling resolves, a pair with a standard error above half its value,
   or two coinciding pairs -- the doubts that mean "more pairs than the data
   support".  The decision reads the flags, never the warning texts.
3. Among admissible orders choose the smallest Bayesian information criterion

       BIC(j) = n ln(RSS_j / n) + k_j ln n,

   with n the number of samples and k_j the number of free parameters
   (2j nonlinear plus the free linear coefficients after constraints and
   ties).  BIC is consistent (it finds the true order of a sum of
   exponentials in noise as n grows) and penalises the linear coefficients,
   which dominate the parameter count for many channels.  The search stops
   at an order that fits to round-off (RSS below ``EXACT_RTOL`` of the data
   energy) and after two consecutive inadmissible orders.
5. Starts: order j starts from its own Appendix B estimate; when that finds
   fewer than j pairs (a weak mode under stronger ones or under noise), from
   the order j-1 optimum plus one pair estimated from the order j-1
   residuals ("greedy" continuation, recorded in the table's ``start``).
4. The table of candidates, with RSS, BIC, AIC, the largest channel NRMSE and
   how many of each order's pairs persist (within 5% in s) into the next
   order, is kept in ``FitResult.order_selection`` and printed by the report.

On noise-free data of a finite sum of modes the residual collapses at the
true order and the extra pairs of higher orders are not identifiable
(rank-deficient or poorly determined), so the true order is chosen.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from expfit.estimate import initial_estimate
from expfit.fixed_order import fit_blocks
from expfit.result import FitResult
from expfit.status import FitFlag

EXACT_RTOL = 1e-24
"""RSS below this fraction of the data energy is an exact fit: higher orders are not tried."""


def _disqualifying(result: FitResult) -> list[FitFlag]:
    return sorted((f for f in result.flags if f.disqualifying), key=lambda f: f.value)


def _verdict(result: FitResult) -> str:
    bad = _disqualifying(result)
    return "admissible" if not bad else "rejected: " + bad[0].summary


def _greedy_start(blocks, previous):
    """Previous optimum plus one pair estimated from its residuals, or None.

    Used when the Appendix B estimate of order j finds fewer than j pairs (a
    weak mode hidden under stronger ones or under noise): the residual of the
    order j-1 fit no longer contains the strong modes, so the estimate can
    see the next one.
    """
    res_blocks = [(t, R) for (t, _), R in zip(blocks, previous.residuals, strict=True)]
    try:
        est = initial_estimate(
            res_blocks if len(res_blocks) > 1 else res_blocks[0][0],
            None if len(res_blocks) > 1 else res_blocks[0][1],
            1,
        )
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


def select_order(blocks, *, max_pairs: int = 8, **options) -> FitResult:
    """Fit j = 1..max_pairs and return the BIC-best admissible fit (see module docstring)."""
    if not isinstance(max_pairs, int) or max_pairs < 1:
        raise ValueError(f"max_pairs must be a positive integer, got {max_pairs!r}")
    longest = min(t.size for t, _ in blocks)
    max_pairs = min(max_pairs, (longest - 2) // 2)

    results, rows = [], []
    energy = sum(float(np.sum(Y**2)) for _, Y in blocks)
    for j in range(1, max_pairs + 1):
        start, how, est = None, "Appendix B estimate", None
        if results:
            est = initial_estimate(
                blocks if len(blocks) > 1 else blocks[0][0],
                None if len(blocks) > 1 else blocks[0][1],
                j,
            )
            if est.sigma.size < j:
                start, how = _greedy_start(blocks, results[-1]), "previous order + residual pair"
                if start is None:
                    break  # neither the data nor the residual show another mode
        try:
            res = fit_blocks(blocks, j, initial=start, estimate=est, **options)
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
                )
            )
            break
        n = res.n_observations
        rss = 2.0 * res.cost
        k = res.n_parameters
        with np.errstate(divide="ignore"):
            loglik = n * np.log(max(rss, 1e-300) / n)
        rows.append(
            dict(
                n_pairs=j,
                rss=rss,
                bic=float(loglik + k * np.log(n)),
                aic=float(loglik + 2 * k),
                max_nrmse=float(np.max(res.nrmse)),
                verdict=_verdict(res),
                chosen=False,
                persistent=0,
                start=how,
                flags=sorted(f.value for f in res.flags),
                admissible=res.admissible,
            )
        )
        found = res.info.get("estimate_pairs_found", j)
        if found < j:  # only at j = 1: the estimate found no pair at all
            rows[-1]["verdict"] = f"rejected: the Appendix B estimate found only {found} pair(s)"
            rows[-1]["admissible"] = False
        results.append(res)
        if rss <= EXACT_RTOL * energy:
            break  # nothing left to explain: higher orders fit round-off
        if len(rows) >= 2 and not any(r.get("admissible", False) for r in rows[-2:]):
            break  # two orders in a row not supported by the data: stop searching
    for a in range(len(results) - 1):
        rows[a]["persistent"] = _persisting(results[a].poles, results[a + 1].poles)
    admissible = [i for i, r in enumerate(rows[: len(results)]) if r.get("admissible", False)]
    if admissible:
        best = min(admissible, key=lambda i: rows[i]["bic"])
        extra = []
    else:
        best = 0
        extra = ["no order was admissible; the order-1 fit is returned"]
    rows[best]["chosen"] = True
    chosen = results[best]
    note = (
        f"n_pairs='auto' chose j={chosen.n_pairs} by BIC among admissible orders "
        f"{[rows[i]['n_pairs'] for i in admissible]}"
    )
    return dataclasses.replace(
        chosen,
        order_selection=tuple(rows),
        warnings=tuple(extra) + chosen.warnings,
        info={**chosen.info, "order_selection": note},
    )
