"""One report style for every gqcar figure: Agg backend, sizes, grid, colours, atomic save.

Units go in the axis labels (``"time [s]"``, ``"displacement [mm/kN]"``).
Corner colours are fixed across figures so FL is always the same colour.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib.pyplot as plt  # noqa: E402

from gqcar.corners import CORNERS  # noqa: E402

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
    "savefig.bbox": "tight",
}


def subplots(nrows: int = 1, ncols: int = 1, **kwargs):
    """``plt.subplots`` in the report style; the axes array is always 2-D."""
    with plt.rc_context(RC):
        fig, axes = plt.subplots(
            nrows,
            ncols,
            figsize=(PANEL_SIZE_IN[0] * ncols, PANEL_SIZE_IN[1] * nrows),
            squeeze=False,
            dpi=DPI,
            **{"layout": "constrained", **kwargs},
        )
    for ax in axes.flat:
        ax.grid(True, alpha=RC["grid.alpha"], linewidth=RC["grid.linewidth"])
    return fig, axes


def savefig(fig, path: str | os.PathLike) -> Path:
    """Render ``fig`` and write it to ``path`` atomically (temporary file, then rename).

    The format follows the suffix (png, pdf, svg).  The figure is closed.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    buf = io.BytesIO()
    try:
        with plt.rc_context(RC):
            fig.savefig(buf, format=fmt, dpi=DPI)
    finally:
        plt.close(fig)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return path
