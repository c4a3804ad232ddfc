"""A simple kinematic drawing of the 24-joint right hand of the KIT/MMM model (the paper's Fig. 6 bottom).

The hand frame (units: palm length, wrist at the origin): ``+y`` runs from the wrist to the fingers,
``+x`` toward the thumb side, ``+z`` is the palm normal (the palm faces ``+z``). The palm is a flat
plate; each finger is a chain of three segments with human-like relative lengths.

Joint conventions (the MMM names ``RightFingerJoint<finger><joint><axis>_joint``, finger 1 = thumb to
5 = little finger, and the wrist ``RWx_joint``, ``RWy_joint``):

- ``y`` joints are flexions: positive angles bend the segment toward the palm side (``+z``).
  ``40y`` and ``50y`` flex the ring and little metacarpals (the palm's arch).
- ``21x``/``31x``/``41x``/``51x`` are abductions about the palm normal (positive toward the thumb).
- ``11z`` opposes the thumb: it swings the thumb from the palm plane to in front of the palm.
- ``RWy`` flexes the wrist toward the palm, ``RWx`` deviates it sideways (toward the thumb).

Missing joints count as 0 (an all-zero pose is a flat, open hand) and unknown names are ignored. The
drawing is schematic: it shows which fingers flex, spread or oppose, not the MMM model's exact geometry.
"""

from __future__ import annotations

import math
import re

import numpy as np
from matplotlib.patches import Polygon

from gphdm.errors import GPHDMError
from gphdm.plotting.style import SMALL, TINY, as_numpy, new_figure

__all__ = ["JOINT_NAMES", "FINGERS", "HAND_GEOMETRY", "joint_roles", "hand_points", "palm_center", "draw_hand",
           "plot_filmstrip", "camera", "DEFAULT_VIEW"]

#: The 24 degrees of freedom of the MMM right hand, in the order of the KIT grasp recordings.
JOINT_NAMES = (
    "RWx_joint", "RWy_joint",
    "RightFingerJoint21x_joint", "RightFingerJoint21y_joint", "RightFingerJoint22y_joint",
    "RightFingerJoint23y_joint",
    "RightFingerJoint11z_joint", "RightFingerJoint11y_joint", "RightFingerJoint12y_joint",
    "RightFingerJoint13y_joint",
    "RightFingerJoint31x_joint", "RightFingerJoint31y_joint", "RightFingerJoint32y_joint",
    "RightFingerJoint33y_joint",
    "RightFingerJoint40y_joint", "RightFingerJoint41x_joint", "RightFingerJoint41y_joint",
    "RightFingerJoint42y_joint", "RightFingerJoint43y_joint",
    "RightFingerJoint50y_joint", "RightFingerJoint51x_joint", "RightFingerJoint51y_joint",
    "RightFingerJoint52y_joint", "RightFingerJoint53y_joint",
)

#: Finger keys of :func:`hand_points`, in MMM finger order 1..5.
FINGERS = ("thumb", "index", "middle", "ring", "little")

#: Default viewing direction (azimuth, elevation) in degrees: from the palm side, turned toward the
#: little finger and raised a little, so that flexion (toward +z) shows as a sideways curl.
DEFAULT_VIEW = (-35.0, 15.0)

_FINGER_RE = re.compile(r"^RightFingerJoint([1-5])([0-3])([xyz])(?:_joint)?$")
_WRIST_RE = re.compile(r"^RW([xy])(?:_joint)?$")

# --- geometry (units: palm length) --------------------------------------------------------------------
#: The one description of the drawn hand: joint positions, segment lengths and rest angles. The Python
#: drawing (:func:`hand_points`) and the interactive explorer's page (which receives it as JSON, with
#: :func:`joint_roles`) both draw from it; the explorer's tests compare the two drawings point by point.
HAND_GEOMETRY = {
    "fingers": {  # MMM finger number, knuckle (MCP) position, rest spread (rad), segment lengths
        "index": {"number": 2, "mcp": (0.36, 0.95), "splay": 0.10, "lengths": (0.45, 0.26, 0.19), "arch_base": None},
        "middle": {"number": 3, "mcp": (0.12, 1.00), "splay": 0.0, "lengths": (0.49, 0.30, 0.20), "arch_base": None},
        # the ring and little metacarpals flex about their carpal bases (the palm's arch)
        "ring": {"number": 4, "mcp": (-0.12, 0.96), "splay": -0.10, "lengths": (0.45, 0.29, 0.20),
                 "arch_base": (-0.08, 0.06)},
        "little": {"number": 5, "mcp": (-0.34, 0.86), "splay": -0.22, "lengths": (0.36, 0.21, 0.18),
                   "arch_base": (-0.20, 0.08)},
    },
    "thumb": {"number": 1, "cmc": (0.25, 0.13, 0.0), "lengths": (0.42, 0.33, 0.26),
              "rest": math.radians(42.0),  # angle of the thumb from the fingers' direction in the open hand
              "tilt": math.radians(35.0)},  # its flexion plane, tilted out of the palm plane toward +z
    "wrist_corners": ((-0.24, 0.0), (0.18, 0.0)),  # ulnar, radial
    "palm_offsets": {"little": (-0.08, -0.06), "index": (0.07, -0.10)},  # outline corners beside the knuckles
    "forearm": 0.75,
    "colors": {"skin": "#f3d3b8", "edge": "#7a4e3a", "palm": "#ecc6a6"},
}

_SKIN = HAND_GEOMETRY["colors"]["skin"]
_EDGE = HAND_GEOMETRY["colors"]["edge"]
_PALM = HAND_GEOMETRY["colors"]["palm"]


def joint_roles(joint_names) -> list:
    """What each named joint drives in the drawing: ``[finger number, joint, axis]`` for
    ``RightFingerJoint<f><j><axis>``, ``["wrist", axis]`` for ``RW<axis>``, None for a name the hand
    does not use (ignored)."""
    roles = []
    for n in joint_names:
        m = _FINGER_RE.match(str(n))
        if m:
            roles.append([int(m.group(1)), int(m.group(2)), m.group(3)])
            continue
        m = _WRIST_RE.match(str(n))
        roles.append(["wrist", m.group(1)] if m else None)
    return roles


def _read_angles(angles, joint_names) -> dict:
    a = as_numpy(angles, "angles").reshape(-1)
    names = [str(n) for n in joint_names]
    if len(names) != a.shape[0]:
        raise GPHDMError(f"joint_names: {len(names)} names for {a.shape[0]} angles")
    if not np.all(np.isfinite(a)):
        raise GPHDMError("angles: contains non-finite values")
    return {tuple(role): float(v) for role, v in zip(joint_roles(names), a) if role is not None}


def _bend(f: np.ndarray, b: np.ndarray, phi: float) -> np.ndarray:
    """Unit direction obtained by rotating f toward b (both unit, orthogonal) by phi."""
    return f * math.cos(phi) + b * math.sin(phi)


def _chain(base: np.ndarray, f: np.ndarray, b: np.ndarray, lengths, phis) -> np.ndarray:
    pts = [base]
    phi = 0.0
    for L, dphi in zip(lengths, phis):
        phi += dphi
        pts.append(pts[-1] + L * _bend(f, b, phi))
    return np.array(pts)


def hand_points(angles, joint_names) -> dict:
    """3-D joint positions of the hand for one pose; returns a dict of [K, 3] arrays.

    ``angles`` is a [Dy] vector of joint angles (radians) named by ``joint_names``. The keys are the
    fingers of :data:`FINGERS`, each [4, 3] (its base joint, two inner joints, the tip, in that
    order), ``"palm"`` (the outline of the palm plate, [8, 3]) and ``"forearm"`` ([2, 3], ending at
    the wrist). Missing joints are taken as 0; unknown names are ignored.
    """
    q = _read_angles(angles, joint_names)
    g = lambda f, j, ax: q.get((f, j, ax), 0.0)  # noqa: E731
    n = np.array([0.0, 0.0, 1.0])
    out = {}
    mcp = {}

    for finger, spec in HAND_GEOMETRY["fingers"].items():
        k = spec["number"]
        x, y = spec["mcp"]
        p = np.array([x, y, 0.0])
        arch = g(k, 0, "y") if spec["arch_base"] is not None else 0.0
        if spec["arch_base"] is not None:  # the metacarpal flexes about its carpal base: the palm cups
            base = np.array([*spec["arch_base"], 0.0])
            v = p - base
            L = float(np.linalg.norm(v))
            p = base + L * _bend(v / L, n, arch)
        mcp[finger] = p
        a = spec["splay"] + g(k, 1, "x")
        f = np.array([math.sin(a), math.cos(a), 0.0])
        out[finger] = _chain(p, f, n, spec["lengths"], (arch + g(k, 1, "y"), g(k, 2, "y"), g(k, 3, "y")))

    # thumb: rest direction in the palm plane, flexion plane tilted toward the palm, opposition (11z)
    # swings both about the hand's long axis (+x toward +z)
    thumb = HAND_GEOMETRY["thumb"]
    rest, tilt, t = thumb["rest"], thumb["tilt"], thumb["number"]
    f0 = np.array([math.sin(rest), math.cos(rest), 0.0])
    b_in = np.array([-math.cos(rest), math.sin(rest), 0.0])
    b0 = b_in * math.cos(tilt) + n * math.sin(tilt)
    b0 = b0 - f0 * float(f0 @ b0)
    b0 /= np.linalg.norm(b0)
    th = g(t, 1, "z")
    rot = np.array([[math.cos(th), 0.0, -math.sin(th)], [0.0, 1.0, 0.0], [math.sin(th), 0.0, math.cos(th)]])
    f, b = rot @ f0, rot @ b0
    cmc = np.array(thumb["cmc"])
    out["thumb"] = _chain(cmc, f, b, thumb["lengths"], (g(t, 1, "y"), g(t, 2, "y"), g(t, 3, "y")))

    (ux, uy), (rx, ry) = HAND_GEOMETRY["wrist_corners"]
    off = HAND_GEOMETRY["palm_offsets"]
    out["palm"] = np.array([  # outline: ulnar wrist corner, up the little-finger edge, the knuckles, down
        [ux, uy, 0.0], mcp["little"] + [*off["little"], 0.0], mcp["little"], mcp["ring"], mcp["middle"],
        mcp["index"], mcp["index"] + [*off["index"], 0.0], [rx, ry, 0.0],
    ])

    # wrist: flexion RWy (fingers toward +z), deviation RWx (about the palm normal, toward the thumb)
    wf, wd = q.get(("wrist", "y"), 0.0), q.get(("wrist", "x"), 0.0)
    r_flex = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(wf), -math.sin(wf)], [0.0, math.sin(wf), math.cos(wf)]])
    r_dev = np.array([[math.cos(wd), math.sin(wd), 0.0], [-math.sin(wd), math.cos(wd), 0.0], [0.0, 0.0, 1.0]])
    R = r_dev @ r_flex
    out = {k: v @ R.T for k, v in out.items()}
    out["forearm"] = np.array([[0.0, -HAND_GEOMETRY["forearm"], 0.0], [0.0, 0.0, 0.0]])
    return out


def palm_center(points: dict) -> np.ndarray:
    """The center of the palm plate of a :func:`hand_points` result (mean of its outline)."""
    return points["palm"].mean(axis=0)


def camera(view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal (right, up, toward-viewer) axes for a view (azimuth, elevation) in degrees."""
    try:
        az, el = (float(v) for v in view)
    except (TypeError, ValueError):
        raise GPHDMError(f"view: expected (azimuth, elevation) in degrees, got {view!r}") from None
    el = max(min(el, 80.0), -80.0)
    az, el = math.radians(az), math.radians(el)
    c = np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
    up = np.array([0.0, 1.0, 0.0]) - math.sin(el) * c
    up /= np.linalg.norm(up)
    right = np.cross(up, c)
    return right, up, c


_LIMITS = ((-1.15, 1.15), (-0.55, 2.05))


def _projected_extent(angles, joint_names, view) -> np.ndarray:
    """[[xmin, ymin], [xmax, ymax]] of a pose's projected joints (forearm excluded)."""
    pts = hand_points(angles, joint_names)
    right, up, _ = camera(view)
    xy = np.concatenate([v for k, v in pts.items() if k != "forearm"]) @ np.stack([right, up], axis=1)
    return np.stack([xy.min(0), xy.max(0)])


def pose_limits(poses, joint_names, view):
    """Axis limits, the same for all poses: the default box, grown to hold every pose."""
    lo = np.array([_LIMITS[0][0], _LIMITS[1][0]])
    hi = np.array([_LIMITS[0][1], _LIMITS[1][1]])
    for a in poses:
        e = _projected_extent(a, joint_names, view)
        lo, hi = np.minimum(lo, e[0] - 0.12), np.maximum(hi, e[1] + 0.12)
    # keep the box centered on the wrist horizontally, so frames line up
    half = max(-lo[0], hi[0])
    return (-half, half), (lo[1], hi[1])


def draw_hand(ax, angles, joint_names, view=DEFAULT_VIEW, color=_SKIN, linewidth=None, limits=None):
    """Draw one hand pose into the 2-D axes ``ax`` (orthographic projection from ``view``).

    ``view`` is (azimuth, elevation) in degrees: (0, 0) looks straight at the palm; the default turns
    the view so that flexion is visible. Segments are drawn back to front. The axes get ``limits``
    (``((xmin, xmax), (ymin, ymax))`` in palm lengths; default a fixed box around the wrist, grown if
    this pose leaves it) and no frame. ``linewidth`` (points) defaults to a width proportional to the
    axes' size. Returns the dict of :func:`hand_points`.
    """
    pts = hand_points(angles, joint_names)
    right, up, c = camera(view)
    proj = lambda p: np.stack([p @ right, p @ up], axis=-1)  # noqa: E731
    depth = lambda p: float(np.mean(p @ c))  # noqa: E731
    if limits is None:
        limits = pose_limits([angles], joint_names, view)
    (x0, x1), (y0, y1) = limits
    if linewidth is None:
        pos = ax.get_position()
        w_in = pos.width * ax.figure.get_figwidth()
        h_in = pos.height * ax.figure.get_figheight()
        pts_per_unit = 72 * min(w_in / (x1 - x0), h_in / (y1 - y0))
        linewidth = max(1.5, 0.085 * pts_per_unit)
    lw = float(linewidth)

    items = []  # (depth, kind, data)
    items.append((depth(pts["forearm"]) - 1.0, "forearm", pts["forearm"]))
    items.append((depth(pts["palm"]), "palm", pts["palm"]))
    th, palm = pts["thumb"], pts["palm"]
    center = palm.mean(axis=0)
    mid = 0.5 * (th[1] + palm[6])
    web = mid + 0.3 * (center - mid)  # the thumb web, a concave edge from the thumb's MCP to the index
    thenar = np.array([palm[7], th[0], th[1], web, palm[6], center])
    items.append((depth(th[:2]) - 2e-3, "thenar", thenar))  # the flesh around the thumb's metacarpal
    for finger in FINGERS:
        chain = pts[finger]
        scale = 1.15 if finger == "thumb" else (0.85 if finger == "little" else 1.0)
        for s in range(len(chain) - 1):
            seg = chain[s:s + 2]
            w = scale * (1.0 - 0.08 * s) * (1.2 if (finger == "thumb" and s == 0) else 1.0)
            items.append((depth(seg) + 1e-3 * s, "seg", (seg, w)))
    items.sort(key=lambda it: it[0])

    for z, (d, kind, data) in enumerate(items):
        zo = 2 + z
        if kind == "forearm":
            xy = proj(data)
            ax.plot(xy[:, 0], xy[:, 1], color=_EDGE, lw=lw * 2.6, solid_capstyle="butt", zorder=zo, alpha=0.9)
            ax.plot(xy[:, 0], xy[:, 1], color=_PALM, lw=lw * 2.6 - 2.0, solid_capstyle="butt", zorder=zo)
        elif kind == "palm":
            ax.add_patch(Polygon(proj(data), closed=True, facecolor=_PALM, edgecolor=_EDGE, lw=1.0,
                                 joinstyle="round", zorder=zo))
        elif kind == "thenar":  # filled like the palm; only its free edge (the thumb web) is outlined
            xy = proj(data)
            ax.add_patch(Polygon(xy, closed=True, facecolor=_PALM, edgecolor="none", zorder=zo))
            ax.plot(xy[2:5, 0], xy[2:5, 1], color=_EDGE, lw=1.0, solid_capstyle="round", zorder=zo)
        else:
            seg, scale = data
            xy = proj(seg)
            w = lw * scale
            ax.plot(xy[:, 0], xy[:, 1], color=_EDGE, lw=w + 1.6, solid_capstyle="round", zorder=zo)
            ax.plot(xy[:, 0], xy[:, 1], color=color, lw=w, solid_capstyle="round", zorder=zo)
            ax.plot(xy[:1, 0], xy[:1, 1], "o", color=_EDGE, markersize=max(w * 0.28, 1.0), zorder=zo)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_axis_off()
    return pts


def plot_filmstrip(trajectory, joint_names, n_frames=6, title=None, labels=None, view=DEFAULT_VIEW,
                   frame_size=1.5):
    """Draw ``n_frames`` evenly spaced poses of a motion side by side; return the Figure.

    ``trajectory`` is one [M, Dy] joint-angle motion, or a list of them (one row of frames each, e.g.
    the decoded hyperbolic and pullback geodesics of the paper's Fig. 6, named by ``labels``). Frames
    are taken at evenly spaced times from the first to the last sample and titled by normalized time.
    """
    if hasattr(trajectory, "ndim") and trajectory.ndim == 2:
        trajectory = [trajectory]
    trajs = []
    for i, tr in enumerate(trajectory):
        a = as_numpy(tr, f"trajectory[{i}]")
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2 or a.shape[0] == 0:
            raise GPHDMError(f"trajectory[{i}]: expected an [M, Dy] array, got shape {tuple(a.shape)}")
        if a.shape[1] != len(joint_names):
            raise GPHDMError(f"joint_names: {len(joint_names)} names for {a.shape[1]} columns of trajectory[{i}]")
        trajs.append(a)
    if not trajs:
        raise GPHDMError("trajectory: empty list")
    try:
        n_frames = int(n_frames)
    except (TypeError, ValueError):
        raise GPHDMError(f"n_frames: {n_frames!r} is not an integer") from None
    if n_frames < 1:
        raise GPHDMError(f"n_frames: must be at least 1, got {n_frames}")
    if labels is not None:
        labels = [str(s) for s in labels]
        if len(labels) != len(trajs):
            raise GPHDMError(f"labels: {len(labels)} labels for {len(trajs)} trajectories")
    rows = len(trajs)
    frames = []
    for a in trajs:
        M = a.shape[0]
        frames.append(np.round(np.linspace(0, M - 1, n_frames)).astype(int) if M > 1 else np.zeros(n_frames, int))
    limits = pose_limits([a[i] for a, idx in zip(trajs, frames) for i in idx], joint_names, view)
    head = 0.35 if title else 0.0
    ratio = (limits[1][1] - limits[1][0]) / (limits[0][1] - limits[0][0])
    fig = new_figure(frame_size * n_frames + (0.35 if labels else 0.0), (frame_size * ratio + 0.2) * rows + head)
    left = 0.35 / fig.get_figwidth() if labels else 0.0
    top = 1.0 - head / fig.get_figheight()
    fig.subplots_adjust(left=left, right=1.0, bottom=0.0, top=top, wspace=0.0, hspace=0.12)
    for r, (a, idx) in enumerate(zip(trajs, frames)):
        M = a.shape[0]
        for k, i in enumerate(idx):
            ax = fig.add_subplot(rows, n_frames, r * n_frames + k + 1)
            draw_hand(ax, a[i], joint_names, view=view, limits=limits)
            t = i / (M - 1) if M > 1 else 0.0
            ax.set_title(f"t = {t:.2f}", fontsize=TINY, pad=1)
            if k == 0 and labels:
                ax.text(-0.04, 0.5, labels[r], transform=ax.transAxes, rotation=90, ha="right", va="center",
                        fontsize=SMALL)
    if title:
        fig.suptitle(title, fontsize=SMALL + 1, y=1.0 - 0.1 * head / fig.get_figheight())
    return fig
