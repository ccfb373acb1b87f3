"""Figures of ``gqcar ride``: acceleration PSD, RMS against speed, generalized vs classic.

Each function writes its figure atomically and returns the path, or returns
the :class:`~matplotlib.figure.Figure` when ``path`` is None.  No pyplot.
"""

from __future__ import annotations

import numpy as np

from gqcar.corners import CORNERS
from gqcar.plots import style


def _save(fig, path):
    return fig if path is None else style.savefig(fig, path)


def plot_psd(result, path=None, variant: int = 0):
    """W_k-weighted body acceleration PSD at B1..B4, generalized (solid) and classic (dashed).

    One panel per speed (at most 4 drawn: first, last and evenly between).
    """
    V = result.speeds_mps.size
    pick = np.unique(np.round(np.linspace(0, V - 1, min(V, 4))).astype(int))
    fig, axes = style.subplots(1, pick.size, sharey=True)
    for ax, k in zip(axes[0], pick, strict=True):
        f = result.freq_hz[k]
        for i, c in enumerate(CORNERS):
            col = style.CORNER_COLOURS[c]
            ax.loglog(f, result.psd["generalized"]["a_w"][variant, k, :, i], color=col, label=c)
            ax.loglog(
                f,
                result.psd["quarter_car"]["a_w"][variant, k, :, i],
                color=col,
                ls="--",
                lw=0.9,
                label=f"{c} quarter car" if i in (0, 2) else None,
            )
        ax.set_title(f"{result.speeds_mps[k]:g} m/s")
        ax.set_xlabel("frequency [Hz]")
        top = result.psd["generalized"]["a_w"][variant, k].max()
        ax.set_ylim(top * 1e-6, top * 3)
    axes[0, 0].set_ylabel("W_k-weighted acceleration PSD [(m/s^2)^2/Hz]")
    axes[0, -1].legend(loc="lower left", fontsize=7)
    fig.suptitle(_title(result, "body acceleration PSD (solid: generalized, dashed: quarter car)"))
    return _save(fig, path)


def _title(result, what: str) -> str:
    label = getattr(result, "road_label", None)
    if label:
        return f"{what}; {label}"
    r = result.road
    return f"{what}; ISO 8608 class {r.road_class}, {r.coherence.value} tracks"


def plot_profile_time(response, speed_mps: float, path=None, label: str = ""):
    """W_k-weighted body acceleration in time at B1..B4 over a measured profile.

    ``response``: a :class:`gqcar.ride.profile.ProfileResponse`; generalized
    (solid) and quarter car (dashed), one panel per corner.
    """
    fig, axes = style.subplots(2, 2, sharex=True, sharey=True)
    for ax, (i, c) in zip(axes.flat, enumerate(CORNERS), strict=True):
        col = style.CORNER_COLOURS[c]
        ax.plot(response.t_s, response.series["generalized"]["a_w"][i], color=col, label=c)
        ax.plot(
            response.t_s,
            response.series["quarter_car"]["a_w"][i],
            color="k",
            ls="--",
            lw=0.8,
            label="quarter car",
        )
        ax.set_title(c)
        ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("W_k-weighted acceleration [m/s^2]")
    fig.suptitle(f"measured profile {label} at {speed_mps:g} m/s")
    return _save(fig, path)


_PANELS = (
    ("a_w_rms_mps2", "a_w RMS (W_k) [m/s^2]", 1.0),
    ("tyre_load_rms_N", "dynamic tyre load RMS [N]", 1.0),
    ("travel_rms_m", "suspension travel RMS [mm]", 1e3),
)


def plot_rms_vs_speed(result, path=None, variant: int = 0):
    """The three metrics against speed per corner: generalized (solid) vs quarter car (dashed)."""
    fig, axes = style.subplots(1, 3)
    v = result.speeds_mps
    for ax, (key, label, scale) in zip(axes[0], _PANELS, strict=True):
        for i, c in enumerate(CORNERS):
            col = style.CORNER_COLOURS[c]
            g = result.rms["generalized"][key][variant, :, i] * scale
            q = result.rms["quarter_car"][key][variant, :, i] * scale
            ax.plot(v, g, "o-", color=col, label=c)
            ax.plot(v, q, "x--", color=col, lw=0.9)
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(_title(result, "RMS against speed (solid: generalized, dashed: quarter car)"))
    return _save(fig, path)


def plot_comparison(result, path=None, variant: int = 0):
    """Generalized / classic ratio of each metric per corner, against speed."""
    fig, axes = style.subplots(1, 3, sharey=True)
    v = result.speeds_mps
    for ax, (key, label, _) in zip(axes[0], _PANELS, strict=True):
        for i, c in enumerate(CORNERS):
            g = result.rms["generalized"][key][variant, :, i]
            q = result.rms["quarter_car"][key][variant, :, i]
            ax.plot(v, g / q, "o-", color=style.CORNER_COLOURS[c], label=c)
        ax.axhline(1.0, color="k", lw=0.7)
        ax.set_xlabel("speed [m/s]")
        ax.set_title(label.split(" [")[0], fontsize=9)
    axes[0, 0].set_ylabel("generalized / quarter car")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(_title(result, "what the frame and the other wheels change"))
    return _save(fig, path)
