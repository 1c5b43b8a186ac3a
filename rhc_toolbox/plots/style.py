"""What every figure shares: a display-free :class:`~matplotlib.figure.Figure` and
colours that stay distinct for many vehicles or series.

Figures are built on the Agg canvas, never through pyplot, so nothing here needs a
display, touches pyplot's global state or calls ``show()``; a notebook displays a
returned Figure as it is (its ``_repr_png_``), a script saves it.
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rhc_toolbox.files import atomic_write

Color = tuple[float, float, float, float]

CORNERS = (40.0, 80.0, 120.0)
"""Corner times (s) of the paper's square (DESIGN.md §4), marked on time axes."""


def new_figure(width: float = 7.0, height: float = 5.0) -> Figure:
    """A constrained-layout Figure on its own Agg canvas (no pyplot, no display)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """The Figure rendered as PNG bytes (for ``IPython.display.Image`` or a file)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def save_png(fig: Figure, path: Path, dpi: int = 100) -> None:
    """Write the Figure as a PNG file atomically (a reader never sees half a file)."""
    data = png_bytes(fig, dpi)
    atomic_write(path, lambda f: f.write(data))


def distinct_colors(n: int) -> list[Color]:
    """``n`` pairwise distinct colours from qualitative maps.

    ``tab10`` for up to 10, ``tab20`` (its dark/light pairs interleaved so that
    neighbours differ in hue first) for up to 20, and evenly spaced hues of ``hsv``
    beyond (every colour still distinct).
    """
    if n <= 0:
        return []
    if n <= 10:
        cmap = mpl.colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    if n <= 20:
        cmap = mpl.colormaps["tab20"]
        order = [*range(0, 20, 2), *range(1, 20, 2)]
        return [cmap(i) for i in order[:n]]
    cmap = mpl.colormaps["hsv"]
    return [cmap(float(x)) for x in np.linspace(0.0, 1.0, n, endpoint=False)]


def vehicle_colors(n: int) -> list[Color]:
    """One distinct colour per vehicle (USV j gets ``vehicle_colors(N)[j]``)."""
    return distinct_colors(n)


def mark_times(ax: Axes, times: Iterable[float] = CORNERS) -> None:
    """Dotted vertical lines at ``times`` (the corners by default)."""
    for t in times:
        ax.axvline(t, color="0.7", lw=0.8, ls=":")


def mark_titles(fig: Figure, suffix: str) -> Figure:
    """Append ``suffix`` to the title of every axes of ``fig`` (it becomes the title of
    an axes without one), e.g. ``" (quick)"`` on the figures of a ``--quick`` study."""
    for ax in fig.axes:
        ax.set_title(f"{ax.get_title()}{suffix}" if ax.get_title() else suffix.strip())
    return fig
