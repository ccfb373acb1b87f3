"""One report style for every gqcar figure: sizes, grid, colours, atomic save.

Figures are made with the object API (:class:`matplotlib.figure.Figure`,
rendered by :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` or the
vector backend of the file's suffix) and never through :mod:`matplotlib.pyplot`:
importing or calling :mod:`gqcar.plots` neither selects a backend nor registers
figures with pyplot, so a notebook user's backend and open figures are left
alone.  The returned :class:`~matplotlib.figure.Figure` displays inline in a
notebook like any other.

Units go in the axis labels (``"time [s]"``, ``"displacement [mm/kN]"``).
Corner colours are fixed across figures so FL is always the same colour.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

from gqcar.corners import CORNERS

CORNER_COLOURS: dict[str, str] = dict(
    zip(CORNERS, ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"), strict=True)
)
"""FL blue, FR red, RL green, RR orange."""
PANEL_SIZE_IN = (4.2, 3.0)
"""Width, height of one panel in inches."""
DPI = 120
RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "lines.markersize": 3.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
}
"""The report style.  No ``savefig.bbox = "tight"``: every figure has a constrained
layout, which keeps its labels inside, and a tight box would draw each image twice
(measured: a third of the demo's figure time)."""
FORMATS = ("png", "pdf", "svg")
"""Image formats written (from the file's suffix)."""


def rc_context():
    """The report style as a :func:`matplotlib.rc_context` (changes nothing outside it)."""
    import matplotlib

    return matplotlib.rc_context(RC)


def figure(**kwargs):
    """A new :class:`~matplotlib.figure.Figure` (not known to pyplot) with an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def subplots(nrows: int = 1, ncols: int = 1, **kwargs):
    """Like ``plt.subplots`` in the report style, without pyplot; the axes array is always 2-D."""
    with rc_context():
        fig = figure(
            figsize=(PANEL_SIZE_IN[0] * ncols, PANEL_SIZE_IN[1] * nrows),
            dpi=DPI,
            layout=kwargs.pop("layout", "constrained"),
        )
        axes = fig.subplots(nrows, ncols, squeeze=False, **kwargs)
    for ax in axes.flat:
        ax.grid(True, alpha=RC["grid.alpha"], linewidth=RC["grid.linewidth"])
    return fig, axes


def image_format(path: str | os.PathLike) -> str:
    """The format of an image file from its suffix; :class:`InputError` for an unknown one."""
    from gqcar.errors import InputError

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    if fmt not in FORMATS:
        raise InputError(f"{path}: unknown image format {fmt!r} (use .png, .pdf or .svg)")
    return fmt


def render(fig, fmt: str = "png", dpi: int = DPI) -> bytes:
    """The image bytes of ``fig`` in the report style."""
    buf = io.BytesIO()
    with rc_context():
        fig.savefig(buf, format=fmt, dpi=dpi)
    return buf.getvalue()


def savefig(fig, path: str | os.PathLike, dpi: int = DPI) -> Path:
    """Render ``fig`` and write it to ``path`` atomically (:mod:`gqcar.io.atomic`).

    The format follows the suffix (png, pdf, svg); the file gets the usual
    permissions (0644 under umask 022).  Nothing is written if rendering fails.
    """
    from gqcar.io.atomic import atomic_write_bytes, check_target

    path = check_target(path)
    data = render(fig, image_format(path), dpi)
    atomic_write_bytes(path, data)
    return path
