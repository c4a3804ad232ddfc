"""Tests of gphdm.plotting: every figure builds, saving writes valid files, the hand model bends right."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure
from matplotlib.image import imread

from gphdm.errors import GPHDMError
from gphdm.plotting import (
    JOINT_NAMES,
    class_colors,
    draw_hand,
    hand_points,
    palm_center,
    plot_distance_error,
    plot_filmstrip,
    plot_joint,
    plot_joints_grid,
    plot_latent,
    plot_latent_grid,
    plot_path,
    save_figure,
)
from gphdm.plotting.style import new_figure

CLASSES = ["La", "St", "PS", "Ri"]
FINGER_JOINTS = {  # flexion joints of each finger (MMM names)
    "thumb": ["RightFingerJoint12y_joint", "RightFingerJoint13y_joint"],
    "index": ["RightFingerJoint21y_joint", "RightFingerJoint22y_joint", "RightFingerJoint23y_joint"],
    "middle": ["RightFingerJoint31y_joint", "RightFingerJoint32y_joint", "RightFingerJoint33y_joint"],
    "ring": ["RightFingerJoint41y_joint", "RightFingerJoint42y_joint", "RightFingerJoint43y_joint"],
    "little": ["RightFingerJoint51y_joint", "RightFingerJoint52y_joint", "RightFingerJoint53y_joint"],
}


def lorentz(v):
    v = np.asarray(v, dtype=float)
    return np.concatenate([np.sqrt(1.0 + (v**2).sum(-1, keepdims=True)), v], axis=-1)


def make_latents(D, geometry, n=6, seed=0, torch_tensors=False):
    rng = np.random.default_rng(seed)
    lat = []
    for i in range(n):
        T = int(rng.integers(5, 12))
        v = np.cumsum(rng.normal(0, 0.3, (T, D)), axis=0)
        x = lorentz(v) if geometry == "hyperbolic" else v
        lat.append(torch.from_numpy(x) if torch_tensors else x)
    ends = [CLASSES[i % len(CLASSES)] for i in range(n)]
    starts = ["root"] * n
    return lat, ends, starts


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
@pytest.mark.parametrize("D", [2, 3])
def test_plot_latent_random(geometry, D, tmp_path):
    lat, ends, starts = make_latents(D, geometry, torch_tensors=(D == 3))
    fig = plot_latent(lat, geometry, ends, starts, title=f"{geometry} {D}")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert (getattr(ax, "name", "") == "3d") == (D == 3)
    save_figure(fig, tmp_path / "l.png")
    assert imread(str(tmp_path / "l.png")).ndim == 3


def test_plot_latent_high_dim_says_first_three():
    lat, ends, _ = make_latents(5, "hyperbolic")
    fig = plot_latent(lat, "hyperbolic", ends)
    assert "first 3 of 5" in fig.axes[0].get_title()


def test_plot_latent_poincare_points_inside_disk():
    # far-out Lorentz points must still land strictly inside the unit disk
    lat = [lorentz(np.array([[0.0, 0.0], [30.0, 0.0], [0.0, -50.0]]))]
    fig = plot_latent(lat, "hyperbolic", ["La"])
    offsets = np.concatenate([c.get_offsets() for c in fig.axes[0].collections])
    assert np.all(np.linalg.norm(offsets, axis=1) < 1.0)


def test_plot_latent_reversed_and_into_axes():
    lat, ends, starts = make_latents(2, "hyperbolic", n=4)
    lat = lat + [x[::-1] for x in lat]
    ends, starts = ends + ["root"] * 4, starts + ends
    fig = new_figure(5, 4)
    ax = fig.add_subplot(1, 1, 1)
    assert plot_latent(lat, "hyperbolic", ends, starts, ax=ax) is fig
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "reversed" in labels and "root" in labels


def test_plot_latent_bad_input():
    lat, ends, _ = make_latents(2, "hyperbolic")
    with pytest.raises(GPHDMError, match="geometry"):
        plot_latent(lat, "spherical", ends)
    with pytest.raises(GPHDMError, match="end_nodes"):
        plot_latent(lat, "hyperbolic", ends[:-1])
    with pytest.raises(GPHDMError, match="different latent dimensions"):
        plot_latent(lat + [lorentz(np.zeros((3, 3)))], "hyperbolic", ends + ["La"])
    bad = [-x for x in lat]
    with pytest.raises(GPHDMError, match="Lorentz"):
        plot_latent(bad, "hyperbolic", ends)


def test_plot_latent_grid_mixed_dims():
    panels = []
    for D in (2, 3):
        for g in ("euclidean", "hyperbolic"):
            lat, ends, starts = make_latents(D, g, n=4, seed=D)
            panels.append(dict(latents=lat, geometry=g, end_nodes=ends, start_nodes=starts, title=f"{g} {D}"))
    fig = plot_latent_grid(panels, ncols=2)
    assert isinstance(fig, Figure)
    assert sum(getattr(a, "name", "") == "3d" for a in fig.axes) == 2
    with pytest.raises(GPHDMError, match="unknown keys"):
        plot_latent_grid([dict(panels[0], colour="x")])


@pytest.mark.parametrize("D", [2, 3])
def test_plot_path(D):
    lat, ends, starts = make_latents(D, "hyperbolic")
    p1 = lorentz(np.linspace(np.zeros(D), np.ones(D), 10))
    p2 = lorentz(np.linspace(np.zeros(D), -np.ones(D), 7))
    fig = plot_path(lat, "hyperbolic", ends, [p1, p2], ["hyperbolic", "pullback"], title="path",
                    start_nodes=starts)
    assert isinstance(fig, Figure)
    assert isinstance(plot_path(lat, "hyperbolic", ends, torch.from_numpy(p1)), Figure)
    with pytest.raises(GPHDMError, match="path_labels"):
        plot_path(lat, "hyperbolic", ends, [p1, p2], ["one"])
    with pytest.raises(GPHDMError, match="latent dimension"):
        plot_path(lat, "hyperbolic", ends, lorentz(np.zeros((4, D + 1))))


def test_plot_distance_error():
    rng = np.random.default_rng(0)
    A = rng.uniform(0, 3, (5, 5))
    fig = plot_distance_error(A, A + 0.1, ["a", "b", "c", "d", "e"], title="err")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2  # image and colorbar
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["a", "b", "c", "d", "e"]
    with pytest.raises(GPHDMError, match="labels"):
        plot_distance_error(A, A, ["a"])
    with pytest.raises(GPHDMError, match="graph_dist"):
        plot_distance_error(A, A[:4, :4], list("abcde"))


def test_plot_joint_and_grid():
    rng = np.random.default_rng(0)
    M, Dy = 20, len(JOINT_NAMES)
    mean = rng.normal(size=(M, Dy))
    var = np.full(M, 0.04)
    refs = [rng.normal(size=(15, Dy)), rng.normal(size=(25, Dy))]
    fig = plot_joint(mean, var, "RightFingerJoint21y_joint", JOINT_NAMES, refs, ["La (reversed)", "St"])
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert all(ln.get_xdata().min() == 0.0 and ln.get_xdata().max() == 1.0 for ln in lines)
    # the two-sigma band: mean +- 2 sqrt(var) = mean +- 0.4
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx((mean[:, 3] + 0.4).max())
    assert band.min() == pytest.approx((mean[:, 3] - 0.4).min())
    assert isinstance(plot_joint(torch.from_numpy(mean), torch.from_numpy(var), 3, JOINT_NAMES), Figure)
    assert isinstance(plot_joint(mean, None, "RWx", JOINT_NAMES), Figure)
    fig = plot_joints_grid(mean, np.full((M, Dy), 0.01), [0, "RWy_joint", 5, 7], JOINT_NAMES, refs, ["a", "b"])
    assert len(fig.axes) == 4
    with pytest.raises(GPHDMError, match="unknown joint"):
        plot_joint(mean, var, "elbow", JOINT_NAMES)
    with pytest.raises(GPHDMError, match="out of range"):
        plot_joint(mean, var, 24, JOINT_NAMES)
    with pytest.raises(GPHDMError, match="var"):
        plot_joint(mean, var[:5], 0, JOINT_NAMES)


def tip_to_palm(angles, finger):
    pts = hand_points(angles, JOINT_NAMES)
    return float(np.linalg.norm(pts[finger][-1] - palm_center(pts)))


def test_hand_points_shapes_and_open_hand():
    pts = hand_points(np.zeros(len(JOINT_NAMES)), JOINT_NAMES)
    for f in FINGER_JOINTS:
        assert pts[f].shape == (4, 3)
    assert pts["palm"].shape[1] == 3
    # an all-zero pose is flat: every joint lies in the palm plane, fingers point away from the wrist
    for f in ("index", "middle", "ring", "little"):
        assert np.allclose(pts[f][:, 2], 0.0)
        assert np.all(np.diff(pts[f][:, 1]) > 0)
    assert np.allclose(pts["thumb"][:, 2], 0.0)


@pytest.mark.parametrize("finger", list(FINGER_JOINTS))
def test_flexion_moves_tip_toward_palm(finger):
    names = list(JOINT_NAMES)
    open_hand = np.zeros(len(names))
    d_prev = tip_to_palm(open_hand, finger)
    for angle in (0.5, 1.0, 1.5):
        pose = open_hand.copy()
        for j in FINGER_JOINTS[finger]:
            pose[names.index(j)] = angle
        d = tip_to_palm(pose, finger)
        assert d < d_prev - 0.05, (finger, angle, d, d_prev)
        d_prev = d
    # a full flexion (fist) brings the tip within a palm's width of the palm's center
    if finger != "thumb":
        assert d_prev < 0.6


def test_flexion_bends_toward_palm_side():
    pose = np.zeros(len(JOINT_NAMES))
    pose[list(JOINT_NAMES).index("RightFingerJoint21y_joint")] = 0.8
    assert hand_points(pose, JOINT_NAMES)["index"][-1, 2] > 0.3  # the palm faces +z


def test_hand_points_missing_and_unknown_joints():
    full = np.zeros(len(JOINT_NAMES))
    ref = hand_points(full, JOINT_NAMES)
    # only two joints given, plus a name that is not a hand joint: the rest count as 0
    pts = hand_points([0.0, 0.0, 7.0], ["RWx_joint", "RightFingerJoint21x_joint", "LeftElbow"])
    for k in ref:
        assert np.allclose(pts[k], ref[k])
    with pytest.raises(GPHDMError, match="joint_names"):
        hand_points(np.zeros(3), JOINT_NAMES)


def test_abduction_and_wrist_move_the_hand():
    names = list(JOINT_NAMES)
    ref = hand_points(np.zeros(len(names)), names)
    pose = np.zeros(len(names))
    pose[names.index("RightFingerJoint21x_joint")] = 0.4
    assert not np.allclose(hand_points(pose, names)["index"][-1], ref["index"][-1])
    pose = np.zeros(len(names))
    pose[names.index("RWy_joint")] = 0.5
    moved = hand_points(pose, names)
    assert moved["middle"][-1, 2] > 0.5  # wrist flexion tips the whole hand toward the palm side


def test_draw_hand_and_filmstrip(tmp_path):
    fig = new_figure(2, 2)
    ax = fig.add_subplot(1, 1, 1)
    pts = draw_hand(ax, np.zeros(len(JOINT_NAMES)), JOINT_NAMES)
    assert set(pts) >= {"thumb", "index", "middle", "ring", "little", "palm"}
    traj = np.linspace(np.zeros(len(JOINT_NAMES)), np.full(len(JOINT_NAMES), 1.2), 11)
    fig = plot_filmstrip(traj, JOINT_NAMES, n_frames=4, title="grasp")
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    fig = plot_filmstrip([traj, torch.from_numpy(traj[::-1].copy())], JOINT_NAMES, n_frames=3,
                         labels=["a", "b"])
    assert len(fig.axes) == 6
    save_figure(fig, tmp_path / "film.png")
    with pytest.raises(GPHDMError, match="labels"):
        plot_filmstrip([traj], JOINT_NAMES, labels=["a", "b"])


def test_save_figure_png_pdf(tmp_path):
    lat, ends, starts = make_latents(2, "hyperbolic", n=3)
    fig = plot_latent(lat, "hyperbolic", ends, starts)
    png = save_figure(fig, tmp_path / "sub" / "dir" / "latent.png")  # parents are created
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(str(png))
    assert img.shape[0] > 100 and img.shape[1] > 100
    pdf = save_figure(fig, tmp_path / "latent.PDF")
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 1000
    # overwriting works and leaves no temporary files behind
    save_figure(fig, png)
    assert sorted(p.name for p in (tmp_path / "sub" / "dir").iterdir()) == ["latent.png"]


def test_save_figure_bad_suffix(tmp_path):
    fig = new_figure(2, 2)
    with pytest.raises(GPHDMError, match=r"\.svg"):
        save_figure(fig, tmp_path / "x.svg")
    with pytest.raises(GPHDMError, match="suffix"):
        save_figure(fig, tmp_path / "noext")
    assert list(tmp_path.iterdir()) == []


def test_class_colors_stable_and_distinct():
    names = [f"c{i}" for i in range(25)]
    c1 = class_colors(names)
    c2 = class_colors(list(reversed(names)) + names[:3])
    assert c1 == c2
    assert len(set(c1.values())) == 25
    assert all(len(c) == 3 and all(0 <= x <= 1 for x in c) for c in c1.values())
    assert len(set(class_colors([f"k{i}" for i in range(60)]).values())) == 60


def test_import_does_not_load_pyplot():
    code = "import sys, gphdm.plotting; assert 'matplotlib.pyplot' not in sys.modules, 'pyplot loaded'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_distance_error_colour_scale_is_the_titles_off_diagonal_range():
    import numpy as np

    from gphdm.plotting import plot_distance_error

    A = np.array([[0.5, 1.0, 2.0], [1.0, 0.0, 1.5], [2.0, 1.5, 0.0]])
    B = np.array([[0.0, 1.2, 2.0], [1.2, 0.0, 1.0], [2.0, 1.0, 0.0]])
    fig = plot_distance_error(A, B, ["a", "b", "c"])
    im = fig.axes[0].images[0]
    assert im.get_clim()[1] == pytest.approx(0.5)
    assert "max 0.500" in fig.axes[0].get_title()
    A[0, 0] = 3.0
    fig = plot_distance_error(A, B, ["a", "b", "c"])
    assert fig.axes[0].images[0].get_clim()[1] == pytest.approx(0.5) and "max 0.500" in fig.axes[0].get_title()


def test_classes_whose_colours_merge_for_colour_blind_readers_differ_in_shape():
    import itertools

    from gphdm.datasets import hand_grasps
    from gphdm.plotting.style import class_markers, cvd_distance

    names = sorted(set(hand_grasps(per_grasp=1).end_nodes))
    colors, markers = class_colors(names), class_markers(names)
    assert len(set(colors.values())) == len(names)
    for a, b in itertools.combinations(names, 2):
        if cvd_distance(colors[a], colors[b]) < 0.12:
            assert markers[a] != markers[b], (a, b)
    assert len({(colors[n], markers[n]) for n in names}) == len(names)
