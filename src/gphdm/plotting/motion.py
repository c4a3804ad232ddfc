"""Decoded-motion figures: one joint of a generated motion with its uncertainty (the paper's Figs. 3, 6 right).

Every function takes plain arrays (numpy or torch), never model objects. Time is normalized to [0, 1]
so that trajectories of different lengths (the generated motion and the training references) overlay.
"""

from __future__ import annotations

import math

import numpy as np

from gphdm.errors import GPHDMError
from gphdm.plotting.style import SMALL, TINY, as_numpy, new_figure

__all__ = ["plot_joint", "plot_joints_grid", "joint_index"]

# reference colors: tab10 without its gray (the band is gray, the mean black)
_REF_COLORS = ["#2ca02c", "#8c564b", "#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#e377c2", "#bcbd22",
               "#17becf"]


def joint_index(joint, joint_names) -> int:
    """The column of ``joint`` (an integer index or a joint name) in ``joint_names``.

    Names match exactly, or without the ``_joint`` suffix; a bad index or an unknown name raises
    :class:`~gphdm.errors.GPHDMError`.
    """
    names = [str(n) for n in joint_names]
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool):
        j = int(joint)
        if not -len(names) <= j < len(names):
            raise GPHDMError(f"joint: index {j} out of range for {len(names)} joints")
        return j % len(names)
    key = str(joint)
    for cand in (key, key + "_joint"):
        if cand in names:
            return names.index(cand)
    shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
    raise GPHDMError(f"joint: unknown joint {key!r} (joints: {shown})")


def _short(name: str) -> str:
    return name[:-6] if name.endswith("_joint") else name


def _motion_arrays(mean, var, joint_names):
    m = as_numpy(mean, "mean")
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2 or m.shape[0] == 0:
        raise GPHDMError(f"mean: expected an [M, Dy] array, got shape {tuple(m.shape)}")
    names = [str(n) for n in joint_names]
    if len(names) != m.shape[1]:
        raise GPHDMError(f"joint_names: {len(names)} names for {m.shape[1]} columns of mean")
    v = None
    if var is not None:
        v = as_numpy(var, "var")
        if v.ndim == 2 and v.shape[1] == 1:
            v = v[:, 0]
        if v.shape not in ((m.shape[0],), m.shape):
            raise GPHDMError(f"var: shape {tuple(v.shape)} fits neither [M] nor [M, Dy] with "
                             f"M, Dy = {m.shape[0]}, {m.shape[1]}")
        if np.any(v < 0):
            raise GPHDMError("var: contains negative variances")
    return m, v, names


def _refs(references, labels, ncols):
    if references is None:
        return [], []
    if hasattr(references, "ndim") and references.ndim == 2:
        references = [references]
    refs = []
    for i, r in enumerate(references):
        a = as_numpy(r, f"references[{i}]")
        if a.ndim != 2 or a.shape[1] != ncols:
            raise GPHDMError(f"references[{i}]: expected a [T, {ncols}] array, got shape {tuple(a.shape)}")
        refs.append(a)
    if labels is None:
        labels = [f"training {i + 1}" for i in range(len(refs))]
    labels = [str(s) for s in labels]
    if len(labels) != len(refs):
        raise GPHDMError(f"labels: {len(labels)} labels for {len(refs)} reference trajectories")
    return refs, labels


def _time(n: int) -> np.ndarray:
    return np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)


def _draw_joint(ax, m, v, j, names, refs, labels, ref_colors, title, legend=True, ylabel=True):
    t = _time(len(m))
    # references: one color per distinct label, so e.g. two "Stick" trainings share a color
    color_of = {}
    for k, (r, lab) in enumerate(zip(refs, labels)):
        if lab not in color_of:
            if isinstance(ref_colors, dict) and lab in ref_colors:  # {label: color}: the caller's fixed colours
                color_of[lab] = ref_colors[lab]
            elif ref_colors and not isinstance(ref_colors, dict):
                color_of[lab] = ref_colors[len(color_of) % len(ref_colors)]
            else:
                color_of[lab] = _REF_COLORS[len(color_of) % len(_REF_COLORS)]
        first = sum(1 for q in labels[:k] if q == lab) == 0
        ax.plot(_time(len(r)), r[:, j], color=color_of[lab], lw=1.2, alpha=0.85, label=lab if first else None,
                zorder=2)
    if v is not None:
        s = np.sqrt(v if v.ndim == 1 else v[:, j])
        ax.fill_between(t, m[:, j] - 2 * s, m[:, j] + 2 * s, color="0.6", alpha=0.35, lw=0, zorder=1,
                        label="mean ± 2σ")
    ax.plot(t, m[:, j], color="k", lw=1.8, label="generated mean", zorder=3)
    ax.set_xlim(0, 1)
    ax.set_xlabel("normalized time", fontsize=SMALL)
    if ylabel:
        ax.set_ylabel(f"{_short(names[j])} [rad]", fontsize=SMALL)
    ax.tick_params(labelsize=TINY)
    ax.grid(True, color="0.92", lw=0.5)
    ax.set_axisbelow(True)
    ax.set_title(title if title is not None else _short(names[j]), fontsize=SMALL + 1)
    if legend:
        ax.legend(fontsize=TINY, frameon=True, framealpha=0.85, loc="best", handlelength=1.5)


def plot_joint(mean, var, joint, joint_names, references=None, labels=None, title=None, ax=None,
               colors=None):
    """Draw one decoded joint over normalized time with its two-sigma band; return the Figure.

    ``mean`` is the decoded motion [M, Dy] and ``var`` its predictive variance, [M] (one per latent
    point, as the GP predicts) or [M, Dy], or None for no band; the band is mean +- 2 sqrt(var).
    ``joint`` is a column index or a joint name from ``joint_names``. ``references`` are training
    trajectories [T, Dy] (e.g. those of the start and goal classes) drawn beside it, named by
    ``labels`` and colored by ``colors`` (a list used in order of the distinct labels, or a dict
    {label: color}; default a fixed palette, one color per distinct label).
    """
    m, v, names = _motion_arrays(mean, var, joint_names)
    j = joint_index(joint, names)
    refs, labels = _refs(references, labels, m.shape[1])
    if ax is None:
        fig = new_figure(5.0, 3.4, layout="constrained")
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    _draw_joint(ax, m, v, j, names, refs, labels, colors, title)
    return fig


def plot_joints_grid(mean, var, joints, joint_names, references=None, labels=None, ncols=3, title=None,
                     colors=None):
    """Draw several joints of one decoded motion in a grid (as :func:`plot_joint`); return the Figure.

    ``joints`` is a list of indices or names (``None``: all joints). One legend, below the grid.
    """
    m, v, names = _motion_arrays(mean, var, joint_names)
    if joints is None:
        joints = list(range(len(names)))
    idx = [joint_index(q, names) for q in joints]
    if not idx:
        raise GPHDMError("joints: empty list")
    refs, labels = _refs(references, labels, m.shape[1])
    try:
        ncols = int(ncols)
    except (TypeError, ValueError):
        raise GPHDMError(f"ncols: {ncols!r} is not an integer") from None
    if ncols < 1:
        raise GPHDMError(f"ncols: must be at least 1, got {ncols}")
    nc = min(ncols, len(idx))
    nr = math.ceil(len(idx) / nc)
    fig = new_figure(3.3 * nc, 2.5 * nr + (0.3 if title else 0), layout="constrained")
    for k, j in enumerate(idx):
        ax = fig.add_subplot(nr, nc, k + 1)
        _draw_joint(ax, m, v, j, names, refs, labels, colors, None, legend=False, ylabel=False)
        ax.set_ylabel("[rad]", fontsize=TINY)
        if k < len(idx) - nc:
            ax.set_xlabel("")
    handles, labs = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncols=len(handles), fontsize=TINY, frameon=False)
    if title:
        fig.suptitle(title, fontsize=SMALL + 2)
    return fig
