"""Bode and step-response figures of the generalized quarter car (paper Figures 10, 11, 17).

* :func:`plot_reduction` -- Figure 11: G_red against the full-order G_ii.
* :func:`plot_quarter_car` -- Figure 17: the generalized model against the
  classic quarter car (and, where known, the reference vehicle's exact G_ii).
* :func:`plot_orders` -- Figure 10: reduced orders against the full model, with
  the Hankel singular values.
* :func:`plot_variants` -- a generic overlay (Bode + step, one legend entry per
  variant) for parametric studies (Figures 12-15).

Magnitudes are absolute (m/m, log axis), as in the paper; phases in degrees;
frequency on a log axis in Hz, 0.1-100 Hz by default.  Every function writes its
figure atomically and returns the path, or returns the
:class:`~matplotlib.figure.Figure` when ``path`` is None (for a notebook).  No
pyplot: the caller's backend is left alone (:mod:`gqcar.plots.style`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gqcar.plots import style

F_HZ = np.geomspace(0.1, 100.0, 800)
"""Default Bode grid (Hz)."""
T_S = np.linspace(0.0, 2.0, 801)
"""Default step-response time grid (s), as the paper's ``step(..., 2)``."""


def _save(fig, path):
    """Write ``fig`` atomically and return the path; without a path return the figure."""
    if path is None:
        return fig
    return style.savefig(fig, path, dpi=130)


def _bode_step_axes(title: str):
    # constrained layout fits the labels inside the figure, so the image is drawn once
    # (a "tight" bounding box at save time would draw it twice)
    fig = style.figure(figsize=(11.0, 5.6), layout="constrained")
    fig.get_layout_engine().set(hspace=0.0, wspace=0.04)
    gs = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0))
    ax_mag = fig.add_subplot(gs[0, 0])
    ax_ph = fig.add_subplot(gs[1, 0], sharex=ax_mag)
    ax_step = fig.add_subplot(gs[:, 1])
    ax_mag.set_xscale("log")
    ax_mag.set_yscale("log")
    ax_mag.set_ylabel("|G| (absolute, m/m)")
    ax_ph.set_ylabel("phase (deg)")
    ax_ph.set_xlabel("frequency (Hz)")
    ax_step.set_xlabel("time (s)")
    ax_step.set_ylabel("displacement per unit ground step (m/m)")
    ax_mag.tick_params(labelbottom=False)
    for ax in (ax_mag, ax_ph, ax_step):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    return fig, ax_mag, ax_ph, ax_step


def _gname(result) -> str:
    from gqcar.corners import corner_index

    i = corner_index(result.wheel) + 1
    return f"G_{i}{i} ({result.wheel})"


def _phase_deg(G: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(G)))


def plot_variants(
    freq_hz,
    responses: dict[str, np.ndarray],
    t,
    steps: dict[str, np.ndarray],
    path,
    title: str,
    band=None,
) -> Path:
    """Overlay of variants: Bode (|G| absolute, phase) and step responses, one legend entry each.

    Args:
        freq_hz: (k,) frequencies in Hz (log axis).
        responses: label -> complex (k,) frequency response.
        t: (n,) times in s.
        steps: label -> (n,) step responses (labels may differ from ``responses``).
        path: output file (format from the suffix: .png, .pdf, .svg).
        title: figure title.
        band: optional ``(label, freq_hz, lower, upper)`` shaded on the magnitude plot
            (e.g. the 95 % band of the baseline from the fit's covariance).
    """
    with style.rc_context():
        fig = _variants_figure(freq_hz, responses, t, steps, title)
        if band is not None:
            _shade(fig.axes[0], *band)
        return _save(fig, path)


def _shade(ax_mag, label: str, freq_hz, lower, upper) -> None:
    ax_mag.fill_between(np.asarray(freq_hz, float), lower, upper, alpha=0.25, lw=0, label=label)
    ax_mag.legend(loc="lower left", fontsize="small")


def _variants_figure(freq_hz, responses, t, steps, title):
    f = np.asarray(freq_hz, float)
    fig, ax_mag, ax_ph, ax_step = _bode_step_axes(title)
    styles = ["-", "--", "-.", ":"]
    for k, (label, G) in enumerate(responses.items()):
        G = np.asarray(G)
        ls = styles[k % len(styles)]
        ax_mag.plot(f, np.abs(G), ls, label=label)
        ax_ph.plot(f, _phase_deg(G), ls, label=label)
    for k, (label, y) in enumerate(steps.items()):
        ax_step.plot(
            np.asarray(t, float), np.asarray(y, float), styles[k % len(styles)], label=label
        )
    ax_mag.set_xlim(f[0], f[-1])
    ax_mag.legend(loc="lower left", fontsize="small")
    ax_step.legend(loc="lower right", fontsize="small")
    return fig


def plot_reduction(result, path, f_hz=F_HZ, t_s=T_S) -> Path:
    """Figure 11: G_red (solid) against the full-order G_ii (dashed), Bode and step.

    With :attr:`BuildResult.uncertainty` the magnitude plot carries the 95 % band
    of the full-order |G_ii| from the fit's covariance (on the uncertainty's grid).
    """
    fr = result.frequency_response(f_hz)
    st = result.step_response(t_s)
    red = f"G_red, order {result.order} ({result.reduction.method}, {result.reduction.proper})"
    full = f"{_gname(result)}, full order {result.full_order}"
    with style.rc_context():
        fig = _variants_figure(
            f_hz,
            {red: fr["reduced"], full: fr["full"]},
            t_s,
            {red: st["reduced"], full: st["full"]},
            f"Figure 11: reduced vs full {_gname(result)}",
        )
        unc = getattr(result, "uncertainty", None)
        if unc is not None:
            _shade(fig.axes[0], "95 % band (fit)", unc.freq_hz, *unc.band())
        return _save(fig, path)


def plot_quarter_car(result, path, reference=None, f_hz=F_HZ, t_s=T_S) -> Path:
    """Figure 17: generalized model (G_red) vs classic quarter car (vs exact reference G_ii)."""
    fr = result.frequency_response(f_hz)
    st = result.step_response(t_s)
    w = result.wheel
    resp = {
        "generalized quarter car (G_red)": fr["reduced"],
        "classic quarter car": fr["quarter_car"],
    }
    steps = {
        "generalized quarter car (G_red)": st["reduced"],
        "classic quarter car": st["quarter_car"],
    }
    if reference is not None:
        from gqcar.corners import corner_index

        i = corner_index(w)
        resp["reference vehicle, exact"] = reference.ground_to_body(
            2j * np.pi * np.asarray(f_hz, float), result.car
        )[:, i, i]
        ss = reference.ground_to_body_state_space(result.car).subsystem(i, i)
        steps["reference vehicle, exact"] = ss.step_response(np.asarray(t_s, float)).ravel()
    return plot_variants(f_hz, resp, t_s, steps, path, f"Figure 17: {w} wheel, ours vs quarter car")


def plot_orders(result, path, orders=range(2, 11), f_hz=F_HZ) -> Path:
    """Figure 10: Bode magnitude of reduced orders vs the full model; Hankel singular values."""
    with style.rc_context():
        return _save(_orders_figure(result, orders, f_hz), path)


def _orders_figure(result, orders, f_hz):
    from gqcar.lti.reduction import balred

    f = np.asarray(f_hz, float)
    s = 2j * np.pi * f
    fig = style.figure(figsize=(11.0, 4.6), layout="constrained")
    ax, ax_h = fig.subplots(1, 2, gridspec_kw={"width_ratios": (1.6, 1)})
    ax.loglog(
        f,
        np.abs(result.G_ii.frequency_response(s)[:, 0, 0]),
        "k--",
        lw=2.0,
        label=f"full, order {result.full_order}",
    )
    hsv = result.hsv
    for n in orders:
        if n >= hsv.size or hsv[n - 1] <= 1e-13 * hsv[0]:
            continue
        red = balred(
            result.G_ii,
            n,
            method=result.reduction.method,
            proper=result.reduction.proper,
            band_hz=result.reduction.band_hz,
        )
        ax.loglog(f, np.abs(red.reduced.frequency_response(s)[:, 0, 0]), lw=1.0, label=f"order {n}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"|{_gname(result)}| (absolute, m/m)")
    ax.set_xlim(f[0], f[-1])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2, loc="lower left")
    k = min(hsv.size, 20)
    ax_h.bar(np.arange(1, k + 1), hsv[:k], color="tab:blue")
    ax_h.set_yscale("log")
    ax_h.set_xlabel("state index")
    ax_h.set_ylabel("Hankel singular value (m/m)")
    ax_h.axvline(result.order + 0.5, color="tab:red", ls="--", lw=1, label=f"order {result.order}")
    ax_h.legend(fontsize="small")
    ax_h.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle(f"Figure 10: reduced orders of {_gname(result)} ({result.reduction.method})")
    return fig
