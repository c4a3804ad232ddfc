"""Figures of gphdm: latent spaces, generated paths, decoded joints and hand poses.

Every function takes plain arrays (numpy arrays or torch tensors) and lists, never model objects, and
returns a :class:`matplotlib.figure.Figure` built on an Agg canvas: importing or using this package never
imports ``matplotlib.pyplot`` or touches a GUI backend. Save with :func:`save_figure` (PNG or PDF).

- :mod:`~gphdm.plotting.latent`: :func:`plot_latent`, :func:`plot_latent_grid`, :func:`plot_path`,
  :func:`plot_distance_error`.
- :mod:`~gphdm.plotting.motion`: :func:`plot_joint`, :func:`plot_joints_grid`.
- :mod:`~gphdm.plotting.hand`: :func:`hand_points`, :func:`draw_hand`, :func:`plot_filmstrip`.
- :mod:`~gphdm.plotting.style`: :func:`class_colors`, :func:`save_figure`, :func:`as_numpy`.
"""

from gphdm.plotting.hand import JOINT_NAMES, draw_hand, hand_points, palm_center, plot_filmstrip
from gphdm.plotting.latent import class_keys, plot_distance_error, plot_latent, plot_latent_grid, plot_path
from gphdm.plotting.motion import joint_index, plot_joint, plot_joints_grid
from gphdm.plotting.style import as_numpy, class_colors, class_markers, new_figure, save_figure

__all__ = [
    "JOINT_NAMES", "as_numpy", "class_colors", "class_keys", "class_markers", "draw_hand", "hand_points", "joint_index", "new_figure",
    "palm_center", "plot_distance_error", "plot_filmstrip", "plot_joint", "plot_joints_grid",
    "plot_latent", "plot_latent_grid", "plot_path", "save_figure",
]
