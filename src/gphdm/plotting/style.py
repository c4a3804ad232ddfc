"""Shared style for the plots: class colors, figure creation, array conversion, saving.

Figures are made with :class:`matplotlib.figure.Figure` and an Agg canvas, never with ``pyplot``, so
that importing or using :mod:`gphdm.plotting` never selects or touches a GUI backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gphdm._files import atomic_open
from gphdm.errors import GPHDMError

__all__ = ["as_numpy", "class_colors", "class_markers", "cvd_distance", "new_figure", "save_figure", "SMALL", "TINY",
           "DPI"]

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


#: Kelly's 20 colours of maximum contrast (K. L. Kelly, "Twenty-two colors of maximum contrast", 1965),
#: without white and black, in his order: neighbours in the list differ most.
KELLY = ("#F3C300", "#875692", "#F38400", "#A1CAF1", "#BE0032", "#C2B280", "#848482", "#008856", "#E68FAC",
         "#0067A5", "#F99379", "#604E97", "#F6A600", "#B3446C", "#DCD300", "#882D17", "#8DB600", "#654522",
         "#E25822", "#2B3D26")
#: Marker shapes for the classes' anchored points: colour-blind readers tell classes apart by shape
#: where their colours merge.
MARKERS = ("o", "s", "^", "D", "v", "P")


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    h = hex_colour.lstrip("#")
    return tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))


def _palette() -> list[tuple[float, float, float]]:
    """Kelly's 20 colours, then tab20/tab20b hues for larger sets."""
    t20 = colormaps["tab20"].colors
    t20b = colormaps["tab20b"].colors
    seq = [_rgb(c) for c in KELLY]
    seq += [tuple(float(c) for c in rgb[:3]) for rgb in list(t20[1::2]) + list(t20b[0::4]) + list(t20b[2::4])]
    return seq


#: Machado, Oliveira and Fernandes (2009): deuteranopia and protanopia at full severity, on linear RGB.
_CVD = (np.array([[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.011820, 0.042940, 0.968881]]),
        np.array([[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216], [-0.003882, -0.048116, 1.051998]]))


def _linear(rgb):
    c = np.asarray(rgb, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def cvd_distance(a, b) -> float:
    """The smallest distance (linear RGB) between two colours as seen with normal vision, deuteranopia or
    protanopia."""
    la, lb = _linear(a), _linear(b)
    return float(min([np.linalg.norm(la - lb)] + [np.linalg.norm(M @ la - M @ lb) for M in _CVD]))


def class_colors(names) -> dict:
    """Map each distinct class name to an RGB tuple (floats in [0, 1]).

    The mapping depends only on the *set* of names (they are sorted as strings first), so the same
    classes get the same colors in every figure that is given the same set (the CLI gives every figure
    of a model all of its classes). Up to 20 classes get Kelly's colours of maximum contrast, up to 40
    distinct colours from tab20/tab20b; beyond that colors are spread over a hue wheel.
    """
    unique = sorted({str(n) for n in names})
    pal = _palette()
    if len(unique) > len(pal):
        hsv = colormaps["hsv"]
        pal = [tuple(float(c) for c in hsv(i / len(unique))[:3]) for i in range(len(unique))]
    return {n: pal[i] for i, n in enumerate(unique)}


def class_markers(names, threshold: float = 0.12) -> dict:
    """A marker shape per class such that two classes whose colours look alike (to normal vision, or with
    deuteranopia or protanopia: :func:`cvd_distance` below ``threshold``) get different shapes. Nineteen
    colours cannot all be told apart by colour alone (the closest pair of any 19-colour palette tried
    here, tab20's or Kelly's, is about 15 CIELAB units apart); the shapes carry the distinction."""
    colors = class_colors(names)
    out: dict = {}
    for n, c in colors.items():
        taken = {out[m] for m in out if cvd_distance(colors[m], c) < threshold}
        out[n] = next((mk for mk in MARKERS if mk not in taken), MARKERS[len(out) % len(MARKERS)])
    return out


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
