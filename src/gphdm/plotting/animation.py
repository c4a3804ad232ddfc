"""A generated motion as an animation: the decoded hand beside the path in the latent space.

Takes plain arrays, like the rest of :mod:`gphdm.plotting`. Saved as a GIF (matplotlib's animation with
Pillow, which matplotlib itself depends on) or, where ffmpeg is installed, as an MP4.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


from gphdm.errors import GPHDMError
from gphdm.plotting.hand import DEFAULT_VIEW, pose_limits, draw_hand
from gphdm.plotting.latent import _add_axes, _is_3d, _xy, plot_path, to_plot_coordinates
from gphdm.plotting.style import SMALL, as_numpy, new_figure

__all__ = ["animate_motion", "check_animation_path", "save_animation", "ANIMATION_SUFFIXES"]

ANIMATION_SUFFIXES = (".gif", ".mp4")


def animate_motion(angles, joint_names, path, latents, geometry, end_nodes, start_nodes=None, colors=None,
                   title=None, fps: int = 12, view=DEFAULT_VIEW):
    """A :class:`matplotlib.animation.FuncAnimation` of one motion: frame t shows the hand at
    ``angles[t]`` ([M, Dy] joint angles) and a marker at ``path[t]`` ([M, A] latent points) on the path,
    over the training ``latents`` (as for :func:`gphdm.plotting.plot_path`)."""
    from matplotlib.animation import FuncAnimation

    a = as_numpy(angles, "angles")
    if a.ndim != 2 or a.shape[0] < 1:
        raise GPHDMError(f"angles: expected an [M, Dy] array, got shape {tuple(a.shape)}")
    (pc,), D = to_plot_coordinates([path], geometry, "path")
    if pc.shape[0] != a.shape[0]:
        raise GPHDMError(f"path: {pc.shape[0]} points for {a.shape[0]} frames")
    fig = new_figure(9.0, 4.6)
    ax_path = _add_axes(fig, D, 1, 2, 1)
    plot_path(latents, geometry, end_nodes, [path], path_labels=["motion"], start_nodes=start_nodes,
              ax=ax_path, colors=colors)
    for legend in list(fig.legends):  # the class legend does not fit beside a hand: the colours are the plot's
        legend.remove()
    ax_hand = fig.add_subplot(1, 2, 2)
    limits = pose_limits(list(a), joint_names, view)
    cols = _xy(pc, D)
    (marker,) = ax_path.plot(*[c[:1] for c in cols], "o", color="#d00", markersize=9, zorder=20)
    if title:
        fig.suptitle(title, fontsize=SMALL + 2)

    def frame(t):
        if _is_3d(ax_path):
            marker.set_data_3d(*[c[t:t + 1] for c in cols])
        else:
            marker.set_data(*[c[t:t + 1] for c in cols])
        ax_hand.cla()
        draw_hand(ax_hand, a[t], joint_names, view=view, limits=limits)
        ax_hand.set_title(f"frame {t + 1} / {a.shape[0]}", fontsize=SMALL)
        return [marker]

    frame(0)
    return FuncAnimation(fig, frame, frames=a.shape[0], interval=1000.0 / fps, blit=False)


def check_animation_path(path) -> Path:
    """``path`` as a Path if an animation can be written there (.gif; .mp4 only with ffmpeg installed)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise GPHDMError(f"{path}: unsupported animation suffix {path.suffix or '(none)'!r} (use .gif or .mp4)")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise GPHDMError(f"{path}: an MP4 needs ffmpeg, which is not installed; write a .gif instead")
    return path


def save_animation(anim, path, fps: int = 12, dpi: int = 80) -> Path:
    """Write the animation to ``path`` (.gif with Pillow; .mp4 with ffmpeg, which must be installed),
    atomically (a temporary file in the same folder, then renamed)."""
    from matplotlib.animation import FFMpegWriter, PillowWriter

    path = check_animation_path(path)
    suffix = path.suffix.lower()
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        anim.save(tmp, writer=writer, dpi=dpi)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
