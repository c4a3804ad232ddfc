"""Latent-space figures: embeddings (the paper's Fig. 4), generated paths (Figs. 3, 5, 6), distance errors.

Every function takes plain arrays (numpy or torch) and lists, never model objects. A hyperbolic latent
point is a Lorentz vector ``x`` in R^{D+1} (``x0 = sqrt(1 + |x_{1:}|^2)``) and is drawn in the Poincare
ball, ``p = x_{1:} / (1 + x0)``; a Euclidean latent point is a plain R^D vector drawn as it is. Latent
spaces of dimension 2 are drawn flat, of dimension 3 in a 3-D axes, of dimension 1 against normalized
time, and of dimension above 3 by their first three coordinates (the title says so).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

from gphdm.errors import GPHDMError
from gphdm.plotting.style import SMALL, TINY, as_numpy, class_colors, class_markers, new_figure

__all__ = ["plot_latent", "plot_latent_grid", "plot_path", "plot_distance_error", "to_plot_coordinates"]

_GEOMETRIES = ("hyperbolic", "euclidean")
_START_COLOR = (0.0, 0.0, 0.0)
_PATH_STYLES = ["-", "--", ":", "-."]


# ----------------------------------------------------------------------------------------------------
# coordinates and checks


def _check_geometry(geometry) -> str:
    g = str(geometry).strip().lower()
    if g not in _GEOMETRIES:
        raise GPHDMError(f"geometry: {geometry!r} is not one of 'hyperbolic', 'euclidean'")
    return g


def _points(x, geometry: str, name: str) -> np.ndarray:
    """One trajectory (or path) as plot coordinates [T, D] (Poincare coordinates if hyperbolic)."""
    a = as_numpy(x, name)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise GPHDMError(f"{name}: expected a [T, D] array of latent points, got shape {tuple(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise GPHDMError(f"{name}: contains non-finite values")
    if geometry == "hyperbolic":
        if a.shape[1] < 2:
            raise GPHDMError(f"{name}: hyperbolic points need at least 2 coordinates (x0, x1), got {a.shape[1]}")
        if np.any(a[:, 0] <= 0):
            raise GPHDMError(f"{name}: not Lorentz points (x0 must be positive on the upper sheet)")
        v = a[:, 1:]
        # p = v / (1 + x0) with x0 recomputed from v: robust, and always strictly inside the unit ball
        x0 = np.sqrt(1.0 + np.sum(v * v, axis=1, keepdims=True))
        return v / (1.0 + x0)
    return a


def to_plot_coordinates(latents, geometry, name: str = "latents") -> tuple[list[np.ndarray], int]:
    """Convert a list of latent trajectories to plot coordinates; return ``(coords, D)``.

    ``coords`` holds one [T_i, D] array per trajectory (Poincare coordinates for hyperbolic points,
    unchanged Euclidean ones) and ``D`` is the latent dimension (``D+1`` ambient coordinates for
    Lorentz points). All trajectories must share D, else :class:`~gphdm.errors.GPHDMError`.
    """
    geometry = _check_geometry(geometry)
    if hasattr(latents, "ndim") and getattr(latents, "ndim") == 2:  # a single trajectory
        latents = [latents]
    latents = list(latents)
    if not latents:
        raise GPHDMError(f"{name}: empty list of trajectories")
    coords = [_points(x, geometry, f"{name}[{i}]") for i, x in enumerate(latents)]
    dims = {c.shape[1] for c in coords}
    if len(dims) != 1:
        raise GPHDMError(f"{name}: trajectories have different latent dimensions {sorted(dims)}")
    return coords, dims.pop()


def _node_list(nodes, n: int, name: str) -> list[str]:
    nodes = [str(s) for s in nodes]
    if len(nodes) != n:
        raise GPHDMError(f"{name}: {len(nodes)} labels for {n} trajectories")
    return nodes


# ----------------------------------------------------------------------------------------------------
# drawing helpers


def _shown_dim(D: int) -> int:
    return min(D, 3)


def _add_axes(fig, D: int, *args):
    if _shown_dim(D) == 3:
        return fig.add_subplot(*args, projection="3d")
    return fig.add_subplot(*args)


def _is_3d(ax) -> bool:
    return getattr(ax, "name", "") == "3d"


def _xy(c: np.ndarray, D: int):
    """The columns to plot: (x, y) or (x, y, z); 1-D latents go against normalized time."""
    if D == 1:
        t = np.linspace(0.0, 1.0, len(c)) if len(c) > 1 else np.zeros(1)
        return (t, c[:, 0])
    return tuple(c[:, k] for k in range(_shown_dim(D)))


def _setup_axes(ax, D: int, geometry: str, title: str | None):
    """Background of a latent axes: Poincare disk / ball or Euclidean axes."""
    if D == 1:
        ax.set_xlabel("normalized time", fontsize=SMALL)
        ax.set_ylabel("Poincaré coordinate" if geometry == "hyperbolic" else "latent coordinate", fontsize=SMALL)
        ax.tick_params(labelsize=TINY)
        if geometry == "hyperbolic":
            ax.set_ylim(-1.02, 1.02)
    elif _shown_dim(D) == 2:
        ax.set_aspect("equal")
        if geometry == "hyperbolic":
            ax.add_patch(Circle((0, 0), 1.0, facecolor="0.975", edgecolor="0.25", lw=1.0, zorder=0))
            ax.set_xlim(-1.04, 1.04)
            ax.set_ylim(-1.04, 1.04)
            ax.set_axis_off()
        else:
            ax.tick_params(labelsize=TINY)
            ax.grid(True, color="0.9", lw=0.5)
            ax.set_axisbelow(True)
    else:
        if geometry == "hyperbolic":
            u = np.linspace(0, 2 * np.pi, 25)
            v = np.linspace(0, np.pi, 13)
            xs = np.outer(np.cos(u), np.sin(v))
            ys = np.outer(np.sin(u), np.sin(v))
            zs = np.outer(np.ones_like(u), np.cos(v))
            ax.plot_wireframe(xs, ys, zs, color="0.55", lw=0.3, alpha=0.25, rstride=1, cstride=1)
            for k in range(3):  # faint axes through the origin
                seg = np.zeros((3, 2))
                seg[k] = (-1, 1)
                ax.plot(*seg, color="0.75", lw=0.4)
            ax.set_xlim(-1, 1)
            ax.set_ylim(-1, 1)
            ax.set_zlim(-1, 1)
            ax.set_box_aspect((1, 1, 1), zoom=1.4)
            ax.set_axis_off()
        else:
            ax.tick_params(labelsize=TINY, pad=0)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.pane.set_alpha(0.3)
    if title:
        ax.set_title(title, fontsize=SMALL + 1)


def _equalize_3d(ax, coords: list[np.ndarray]):
    """Equal scale on the three axes of a Euclidean 3-D plot."""
    pts = np.concatenate([c[:, :3] for c in coords])
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-9) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _scatter(ax, cols, **kw):
    if _is_3d(ax):
        kw.setdefault("depthshade", False)
    return ax.scatter(*cols, **kw)


def class_keys(end_nodes, start_nodes):
    """Per trajectory: the class it is colored by and whether it is a reversed motion.

    A trajectory is colored by its end class, except a reversed motion (one that starts elsewhere and
    ends at the rest class, the most common start node), which is colored by its start class: the
    color always names the grasp. Returns ``(keys, reversed_flags)``.
    """
    if start_nodes is None:
        return list(end_nodes), [False] * len(end_nodes)
    names, counts = np.unique(np.asarray(start_nodes, dtype=object).astype(str), return_counts=True)
    rest = str(names[np.argmax(counts)])
    flags = [e == rest and s != rest for e, s in zip(end_nodes, start_nodes)]
    keys = [s if f else e for e, s, f in zip(end_nodes, start_nodes, flags)]
    return keys, flags


def _draw_trajectories(ax, coords, D, end_nodes, start_nodes, colors, alpha=1.0, marker_scale=1.0):
    """Lines, dots and markers of every trajectory, colored by its class (see :func:`class_keys`).

    The class point of a trajectory (its end, or its start for a reversed motion, drawn dashed) gets
    a large circle in the class color; its other end a small circle, black unless that node is
    itself a colored class. All dots and markers go into three scatter collections, which keeps
    figures with thousands of points fast to draw.
    """
    keys, flags = class_keys(end_nodes, start_nodes)
    dots, dot_cols, small, small_cols, big, big_cols = [], [], [], [], [], []
    for i, c in enumerate(coords):
        col = colors[keys[i]]
        cols = np.stack(_xy(c, D), axis=1)
        if len(c) > 1:
            ax.plot(*cols.T, "--" if flags[i] else "-", color=col, lw=0.8, alpha=0.85 * alpha, zorder=2)
            dots.append(cols[1:-1])  # the two ends get their own markers (not hidden under a dot in 3-D)
            dot_cols += [col] * (len(cols) - 2)
            other = end_nodes[i] if flags[i] else (start_nodes[i] if start_nodes is not None else None)
            small.append(cols[-1:] if flags[i] else cols[:1])
            small_cols.append(colors.get(other, _START_COLOR) if other is not None else _START_COLOR)
        big.append(cols[:1] if flags[i] else cols[-1:])
        big_cols.append(col)
    markers = class_markers(colors)
    big_marks = [markers.get(k, "o") for k in keys]
    if dot_cols:
        _scatter(ax, np.concatenate(dots).T, s=3 * marker_scale, c=dot_cols, alpha=alpha, linewidths=0, zorder=3)
    if small:
        _scatter(ax, np.concatenate(small).T, s=14 * marker_scale, marker="o", c=small_cols, edgecolors="k",
                 linewidths=0.5, alpha=alpha, zorder=4)
    for mk in dict.fromkeys(big_marks):  # one scatter per shape (the class's marker, see class_markers)
        sel = [i for i, m in enumerate(big_marks) if m == mk]
        _scatter(ax, np.concatenate([big[i] for i in sel]).T, s=38 * marker_scale, marker=mk,
                 c=[big_cols[i] for i in sel], edgecolors="k", linewidths=0.7, alpha=alpha, zorder=5)


def _class_handles(end_nodes, start_nodes, colors) -> list:
    """Legend entries: one per colored class, then the small (black) marker, then 'reversed'."""
    keys, flags = class_keys(end_nodes, start_nodes)
    markers = class_markers(colors)
    handles = [
        Line2D([], [], color=colors[n], lw=1.0, marker=markers.get(n, "o"), markersize=4.5, markeredgecolor="k",
               markeredgewidth=0.5, label=n)
        for n in sorted(set(keys))
    ]
    if start_nodes is None:
        black = "start"
    else:
        others = {e if f else s for e, s, f in zip(end_nodes, start_nodes, flags)}
        only = sorted(others - set(colors))
        black = None
        if only:
            black = ", ".join(only[:3]) + (", ..." if len(only) > 3 else "")
            if not any(flags):
                black = "start: " + black
    if black:
        handles.append(Line2D([], [], ls="none", marker="o", markersize=3.5, markerfacecolor=_START_COLOR,
                              markeredgecolor="k", markeredgewidth=0.5, label=black))
    if any(flags):
        handles.append(Line2D([], [], color="0.35", lw=1.0, ls="--", label="reversed"))
    return handles


def _legend_columns(n: int, height_in: float) -> int:
    rows_fit = max(int(height_in * 72 / (TINY * 1.9)), 6)
    return max(1, math.ceil(n / rows_fit))


def _outside_legend(fig, ax, handles, height_in: float, title: str | None = None):
    kw = dict(fontsize=TINY, frameon=False, handlelength=1.3, handletextpad=0.4, borderaxespad=0.3,
              labelspacing=0.35, columnspacing=0.8, ncols=_legend_columns(len(handles), height_in),
              title=title, title_fontsize=TINY)
    if ax is None:
        return fig.legend(handles=handles, loc="outside right upper", **kw)
    return ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), **kw)


def _dim_note(D: int) -> str:
    return f" (first 3 of {D} coordinates)" if D > 3 else ""


def _draw_latent_panel(ax, coords, D, geometry, end_nodes, start_nodes, colors, title):
    _setup_axes(ax, D, geometry, (title or "") + _dim_note(D) or None)
    _draw_trajectories(ax, coords, D, end_nodes, start_nodes, colors)
    if _shown_dim(D) == 3 and geometry == "euclidean":
        _equalize_3d(ax, coords)


# ----------------------------------------------------------------------------------------------------
# public figures


def plot_latent(latents, geometry, end_nodes, start_nodes=None, title=None, ax=None, colors=None):
    """Draw latent trajectories colored by their end class; return the Figure.

    ``latents`` is a list of [T_i, D+1] Lorentz (``geometry="hyperbolic"``) or [T_i, D] Euclidean
    arrays, one per trajectory; ``end_nodes`` (and optionally ``start_nodes``) name each trajectory's
    end (start) class. Each trajectory is a thin line with small dots in its end-class color, its
    start a small circle (black, or the start class's color when that class also ends trajectories)
    and its end a larger circle with a black edge. A reversed motion (from a grasp back to the rest
    class, the most common start node) is drawn dashed in its start class's color, so that the color
    and the large circle always mark the grasp. Hyperbolic latents are drawn in the Poincare disk
    (2-D) or ball (3-D, faint wireframe sphere). A legend of the classes sits outside the axes.
    ``ax`` draws into an existing axes (a 3-D one for 3-D latents); ``colors`` overrides
    :func:`~gphdm.plotting.style.class_colors`.
    """
    geometry = _check_geometry(geometry)
    coords, D = to_plot_coordinates(latents, geometry)
    end_nodes = _node_list(end_nodes, len(coords), "end_nodes")
    if start_nodes is not None:
        start_nodes = _node_list(start_nodes, len(coords), "start_nodes")
    colors = dict(colors) if colors is not None else class_colors(class_keys(end_nodes, start_nodes)[0])
    missing = sorted(set(class_keys(end_nodes, start_nodes)[0]) - set(colors))
    if missing:
        raise GPHDMError(f"colors: no color for classes {missing}")
    handles = _class_handles(end_nodes, start_nodes, colors)
    if ax is None:
        h = 5.0
        ncol = _legend_columns(len(handles), h)
        fig = new_figure(4.6 + 0.8 * ncol, h, layout="constrained")
        ax = _add_axes(fig, D, 1, 1, 1)
        _draw_latent_panel(ax, coords, D, geometry, end_nodes, start_nodes, colors, title)
        _outside_legend(fig, None, handles, h)
    else:
        if _is_3d(ax) != (_shown_dim(D) == 3):
            raise GPHDMError(f"ax: a {'3-D' if _shown_dim(D) == 3 else '2-D'} axes is needed for "
                             f"{D}-dimensional latents")
        fig = ax.figure
        _draw_latent_panel(ax, coords, D, geometry, end_nodes, start_nodes, colors, title)
        _outside_legend(fig, ax, handles, fig.get_figheight())
    return fig


_PANEL_KEYS = {"latents", "geometry", "end_nodes", "start_nodes", "title"}


def plot_latent_grid(panels, ncols=4, title=None, panel_size=3.0):
    """Draw several latent spaces side by side (the paper's Fig. 4); return the Figure.

    ``panels`` is a list of dicts with keys ``latents``, ``geometry``, ``end_nodes`` and optionally
    ``start_nodes`` and ``title`` (as for :func:`plot_latent`). Panels fill rows of ``ncols``; 2-D and
    3-D latent spaces may be mixed. All panels share one class-color mapping and one legend on the
    right, so a class has the same color everywhere.
    """
    panels = list(panels)
    if not panels:
        raise GPHDMError("panels: empty list")
    try:
        ncols = int(ncols)
    except (TypeError, ValueError):
        raise GPHDMError(f"ncols: {ncols!r} is not an integer") from None
    if ncols < 1:
        raise GPHDMError(f"ncols: must be at least 1, got {ncols}")
    prepared = []
    for i, p in enumerate(panels):
        if not isinstance(p, dict):
            raise GPHDMError(f"panels[{i}]: expected a dict, got {type(p).__name__}")
        unknown = sorted(set(p) - _PANEL_KEYS)
        need = sorted({"latents", "geometry", "end_nodes"} - set(p))
        if unknown or need:
            raise GPHDMError(f"panels[{i}]: " + "; ".join(
                ([f"unknown keys {unknown}"] if unknown else []) + ([f"missing keys {need}"] if need else [])))
        geometry = _check_geometry(p["geometry"])
        coords, D = to_plot_coordinates(p["latents"], geometry, f"panels[{i}].latents")
        ends = _node_list(p["end_nodes"], len(coords), f"panels[{i}].end_nodes")
        starts = p.get("start_nodes")
        if starts is not None:
            starts = _node_list(starts, len(coords), f"panels[{i}].start_nodes")
        prepared.append((coords, D, geometry, ends, starts, p.get("title")))
    all_ends = [n for q in prepared for n in q[3]]
    colors = class_colors([k for q in prepared for k in class_keys(q[3], q[4])[0]])
    any_starts = [q[4] for q in prepared if q[4] is not None]
    starts_for_legend = [n for s in any_starts for n in s] if len(any_starts) == len(prepared) else None
    handles = _class_handles(all_ends, starts_for_legend, colors)

    n = len(prepared)
    nc = min(ncols, n)
    nr = math.ceil(n / nc)
    h = panel_size * nr + (0.4 if title else 0.0)
    ncol_leg = _legend_columns(len(handles), h)
    fig = new_figure(panel_size * nc + 0.9 * ncol_leg + 0.3, h, layout="constrained")
    for i, (coords, D, geometry, ends, starts, ptitle) in enumerate(prepared):
        ax = _add_axes(fig, D, nr, nc, i + 1)
        _draw_latent_panel(ax, coords, D, geometry, ends, starts, colors, ptitle)
    _outside_legend(fig, None, handles, h)
    if title:
        fig.suptitle(title, fontsize=SMALL + 2)
    return fig


def plot_path(latents, geometry, end_nodes, paths, path_labels=None, title=None, start_nodes=None,
              ax=None, colors=None):
    """Draw generated latent paths over the (faint) training latents; return the Figure.

    ``latents``/``end_nodes``/``start_nodes`` are the training trajectories as for
    :func:`plot_latent`; ``paths`` is one [M, D+1] (or [M, D]) array or a list of them (e.g. a
    hyperbolic geodesic and a pullback geodesic), each drawn bold in black with its own line style,
    its start as a large white circle and its goal as a black star. ``path_labels`` names the paths
    in the legend.
    """
    geometry = _check_geometry(geometry)
    coords, D = to_plot_coordinates(latents, geometry)
    end_nodes = _node_list(end_nodes, len(coords), "end_nodes")
    if start_nodes is not None:
        start_nodes = _node_list(start_nodes, len(coords), "start_nodes")
    if hasattr(paths, "ndim") and paths.ndim == 2:
        paths = [paths]
    pcoords, Dp = to_plot_coordinates(paths, geometry, "paths")
    if Dp != D:
        raise GPHDMError(f"paths: latent dimension {Dp} differs from the training latents' {D}")
    if path_labels is None:
        path_labels = ["generated path"] if len(pcoords) == 1 else [f"path {i + 1}" for i in range(len(pcoords))]
    path_labels = [str(s) for s in path_labels]
    if len(path_labels) != len(pcoords):
        raise GPHDMError(f"path_labels: {len(path_labels)} labels for {len(pcoords)} paths")
    colors = dict(colors) if colors is not None else class_colors(class_keys(end_nodes, start_nodes)[0])
    missing = sorted(set(class_keys(end_nodes, start_nodes)[0]) - set(colors))
    if missing:
        raise GPHDMError(f"colors: no color for classes {missing}")

    path_handles = []
    for k, lab in enumerate(path_labels):
        path_handles.append(Line2D([], [], color="k", lw=2.0, ls=_PATH_STYLES[k % len(_PATH_STYLES)], label=lab))
    path_handles.append(Line2D([], [], ls="none", marker="o", markersize=7, markerfacecolor="w",
                               markeredgecolor="k", markeredgewidth=1.3, label="path start"))
    path_handles.append(Line2D([], [], ls="none", marker="*", markersize=10, markerfacecolor="k",
                               markeredgecolor="w", markeredgewidth=0.6, label="path goal"))
    handles = path_handles + _class_handles(end_nodes, start_nodes, colors)

    own = ax is None
    if own:
        h = 5.0
        fig = new_figure(4.6 + 1.0 * _legend_columns(len(handles), h), h, layout="constrained")
        ax = _add_axes(fig, D, 1, 1, 1)
    else:
        if _is_3d(ax) != (_shown_dim(D) == 3):
            raise GPHDMError(f"ax: a {'3-D' if _shown_dim(D) == 3 else '2-D'} axes is needed for "
                             f"{D}-dimensional latents")
        fig = ax.figure
    if _is_3d(ax):
        ax.computed_zorder = False  # the paths stay on top of the faint training data
    _setup_axes(ax, D, geometry, (title or "") + _dim_note(D) or None)
    _draw_trajectories(ax, coords, D, end_nodes, start_nodes, colors, alpha=0.3, marker_scale=0.8)
    for k, c in enumerate(pcoords):
        cols = _xy(c, D)
        ax.plot(*cols, color="k", lw=2.0, ls=_PATH_STYLES[k % len(_PATH_STYLES)], zorder=10)
        _scatter(ax, cols, s=6, color="k", linewidths=0, zorder=11)
        _scatter(ax, [x[:1] for x in cols], s=60, marker="o", facecolors="w", edgecolors="k",
                 linewidths=1.3, zorder=12)
        _scatter(ax, [x[-1:] for x in cols], s=140, marker="*", facecolors="k", edgecolors="w",
                 linewidths=0.6, zorder=12)
    if _shown_dim(D) == 3 and geometry == "euclidean":
        _equalize_3d(ax, coords + pcoords)
    _outside_legend(fig, None if own else ax, handles, fig.get_figheight())
    return fig


def plot_distance_error(latent_dist, graph_dist, labels, title=None):
    """Draw the matrix |d_latent - d_graph| as an image with a colorbar; return the Figure.

    ``latent_dist`` and ``graph_dist`` are [K, K] distance matrices over the same K anchored points
    (or classes), ``labels`` their K names, used as tick labels on both axes (thinned out when K is
    large). The title reports the mean and largest off-diagonal error.
    """
    A = as_numpy(latent_dist, "latent_dist")
    B = as_numpy(graph_dist, "graph_dist")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise GPHDMError(f"latent_dist: expected a square [K, K] matrix, got shape {tuple(A.shape)}")
    if B.shape != A.shape:
        raise GPHDMError(f"graph_dist: shape {tuple(B.shape)} differs from latent_dist's {tuple(A.shape)}")
    labels = [str(s) for s in labels]
    K = A.shape[0]
    if len(labels) != K:
        raise GPHDMError(f"labels: {len(labels)} labels for a {K} x {K} matrix")
    E = np.abs(A - B)
    off = E[~np.eye(K, dtype=bool)] if K > 1 else E.ravel()
    side = min(max(4.0, 0.14 * K + 2.2), 10.0)
    fig = new_figure(side + 1.0, side, layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    # the colour scale covers the off-diagonal entries the title reports (a diagonal entry above them,
    # the spread of a class's own anchored points, shows at the top colour)
    top = float(np.nanmax(off)) if off.size and np.isfinite(off).any() else None
    im = ax.imshow(E, cmap="viridis", interpolation="nearest", vmin=0.0, vmax=top if top and top > 0 else None)
    cb = fig.colorbar(im, ax=ax, shrink=0.8, pad=0.02)
    cb.set_label("|d_latent − d_graph|", fontsize=SMALL)
    cb.ax.tick_params(labelsize=TINY)
    fs = TINY if K <= 40 else 5.5
    step = max(1, math.ceil(K * fs * 1.3 / (side * 72 * 0.75)))  # labels no closer than their font
    ticks = np.arange(0, K, step)
    ax.set_xticks(ticks, [labels[t] for t in ticks], rotation=90, fontsize=fs)
    ax.set_yticks(ticks, [labels[t] for t in ticks], fontsize=fs)
    ax.tick_params(length=2, pad=1)
    if title is None:
        title = "Distance error |d_latent − d_graph|"
    ax.set_title(f"{title}\noff-diagonal: mean {np.nanmean(off):.3f}, max {np.nanmax(off):.3f}", fontsize=SMALL + 1)
    return fig
