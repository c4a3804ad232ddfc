"""Shared style for the plots: class colors, figure creation, array conversion, saving.

Figures are made with :class:`matplotlib.figure.Figure` and an Agg canvas, never with ``pyplot``, so
that importing or using :mod:`gphdm.plotting` never selects or touches a GUI backend.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gphdm._files import atomic_open
from gphdm.errors import GPHDMError

__all__ = ["as_numpy", "class_colors", "new_figure", "save_figure", "SMALL", "TINY", "DPI"]

#: Font sizes used throughout the plots (points).
SMALL = 8
TINY = 6.5
#: Resolution of saved raster figures.
DPI = 150

_FORMATS = {".png": "png", ".pdf": "pdf"}


def as_numpy(x, name: str = "array") -> np.ndarray:
    """Return ``x`` (a torch tensor, numpy array or nested list) as a float64 numpy array.

    Torch tensors are detached and moved to the CPU first. ``name`` is used in the error message when
    ``x`` cannot be converted to numbers.
    """
    if hasattr(x, "detach") and hasattr(x, "cpu"):  # torch tensor, without importing torch
        x = x.detach().cpu().numpy()
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GPHDMError(f"{name}: cannot be read as an array of numbers ({exc})") from None


def _palette() -> list[tuple[float, float, float]]:
    """A fixed list of distinguishable colors: tab10's hues, their light variants, then tab20b."""
    t20 = colormaps["tab20"].colors
    t20b = colormaps["tab20b"].colors
    # tab20 pairs dark/light versions of one hue: take all dark ones first, then the light ones,
    # then tab20b in strides so that neighbours in the list differ in hue.
    seq = list(t20[0::2]) + list(t20[1::2]) + list(t20b[0::4]) + list(t20b[2::4]) + list(t20b[1::4])
    seq += list(t20b[3::4])
    return [tuple(float(c) for c in rgb[:3]) for rgb in seq]


def class_colors(names) -> dict:
    """Map each distinct class name to an RGB tuple (floats in [0, 1]).

    The mapping depends only on the *set* of names (they are sorted as strings first), so the same
    classes get the same colors in every figure, whatever the order of the trajectories. Up to 40
    classes get distinct colors from tab10/tab20/tab20b; beyond that colors are spread over a hue wheel.
    """
    unique = sorted({str(n) for n in names})
    pal = _palette()
    if len(unique) > len(pal):
        hsv = colormaps["hsv"]
        pal = [tuple(float(c) for c in hsv(i / len(unique))[:3]) for i in range(len(unique))]
    return {n: pal[i] for i, n in enumerate(unique)}


def new_figure(width: float, height: float, layout: str | None = None) -> Figure:
    """A new figure of ``width`` x ``height`` inches with an Agg canvas attached (no pyplot).

    ``layout`` is passed to :class:`~matplotlib.figure.Figure` (e.g. ``"constrained"``).
    """
    fig = Figure(figsize=(width, height), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` as PNG or PDF (chosen by the suffix, case-insensitive).

    The parent folder is created if needed, and the file is written atomically: to a temporary file
    in the same folder first, then moved over ``path`` with :func:`os.replace`, so a reader never sees a
    half-written figure. Any other suffix raises :class:`~gphdm.errors.GPHDMError`. Returns the path.
    """
    path = Path(path)
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise GPHDMError(
            f"{path}: unsupported figure suffix {path.suffix!r} (use .png or .pdf)"
        )
    if fig.canvas is None or not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GPHDMError(f"{path}: cannot create folder {path.parent} ({exc.strerror})") from None
    try:
        with atomic_open(path, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.05)
    except OSError as exc:
        raise GPHDMError(f"{path}: cannot write in {path.parent} ({exc.strerror})") from None
    return path
