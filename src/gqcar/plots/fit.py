"""The paper's Figure 5: step-test data (markers) and the fitted responses (lines).

Displacement per kN of step force in mm (``1e6 * m/N``), time in s; one panel
per test with its four channels FL, FR, RL, RR.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from gqcar.corners import CORNERS
from gqcar.plots.style import CORNER_COLOURS, savefig, subplots

MM_PER_KN = 1e6
"""m/N -> mm/kN."""
MAX_MARKERS = 80
"""Data markers per channel (denser records are thinned for legibility)."""


def _panel(ax, test, curves_t, curves, title: str) -> None:
    t = np.asarray(test.time_s)
    step = max(1, int(np.ceil(t.size / MAX_MARKERS)))
    data = np.asarray(test.receptance_m_per_N) * MM_PER_KN
    for k, p in enumerate(CORNERS):
        c = CORNER_COLOURS[p]
        ax.plot(t[::step], data[k, ::step], "o", color=c, mfc="none", label=f"{p} data")
        ax.plot(curves_t, curves[k] * MM_PER_KN, "-", color=c, label=f"{p} fit")
    ax.set_title(title)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("displacement [mm/kN]")


def plot_fit(identified, path: str | os.PathLike | None, tests: Sequence[str] | None = None):
    """Figure 5 for one fit: per test a panel of the 4 channels, data and fit.

    The fitted curves are the model's response to each test's recorded force
    history (first-order hold, :meth:`gqcar.modal.ModalModel.response`), per
    newton of the nominal step, so that a rig's rise and sag show in the fit as
    they do in the data; a test fitted as an ideal step (input model ``"step"``)
    is drawn as the model's step response, the curve it was fitted to.

    Args:
        identified: :class:`gqcar.identify.Identified`.
        path: image file (written atomically), or None to return the Figure
            (e.g. to show it in a notebook).
        tests: corners of the tests to draw (default: all fitted tests).
    """
    names = tuple(tests) if tests is not None else identified.tests.excited
    ncols = min(2, len(names))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = subplots(nrows, ncols)
    f = identified.fit
    for ax, e in zip(axes.flat, names, strict=False):
        test = identified.tests[e]
        tt = np.asarray(test.time_s, float)
        if identified.input_models.get(e) == "step":
            # fitted to the ideal step of its nominal force: that is the fit's curve
            # (closed form in numpy; no compiled first-order-hold recursion)
            curves = identified.model.step_response(tt)[CORNERS.index(e)]
        else:
            curves = identified.model.response(tt, test.force_N, e) / test.step_force_N
        _panel(ax, test, tt, curves, f"step force at {e} (j = {f.n_pairs})")
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(CORNERS) * 2, fontsize="small")
    fig.suptitle("step-test data (markers) and shared-pole fit (lines)")
    return fig if path is None else savefig(fig, path)


def plot_fit_orders(
    tests,
    orders: Sequence[int] = (1, 2, 3),
    path: str | os.PathLike | None = None,
    corners: Sequence[str] = ("FL", "RL"),
    constraints: bool = False,
    fits: Mapping[int, object] | None = None,
):
    """Figure 5 with j = 1, 2, 3: one row per order, one column per test (paper: two tests).

    The fits use the paper's setting (no x(0)/x'(0) constraints, reciprocity).
    ``fits`` maps an order to a fit of these tests already made
    (:class:`gqcar.identify.Identified`), which is drawn instead of fitting again.
    Without ``path`` the Figure is returned (e.g. to show it in a notebook).
    """
    from gqcar.identify import fit_step_tests

    fits = {} if fits is None else fits
    corners = [c for c in corners if c in tests.excited]
    fig, axes = subplots(len(orders), len(corners))
    for r, j in enumerate(orders):
        ident = fits.get(j) or fit_step_tests(tests, j, constraints=constraints)
        for c, e in enumerate(corners):
            test = tests[e]
            tt = np.linspace(0.0, float(test.time_s[-1]), 600)
            curves = ident.model.step_response(tt)[CORNERS.index(e)]
            _panel(axes[r, c], test, tt, curves, f"step force at {e}, j = {j}")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(CORNERS) * 2, fontsize="small")
    fig.suptitle("Figure 5: fitted displacement responses for j = " + ", ".join(map(str, orders)))
    return fig if path is None else savefig(fig, path)
