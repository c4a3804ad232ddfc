"""Datasets: the Dataset class, the built-in motions, motions from real poses, load/save (SPEC Sec. 7, 8)."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from gphdm.datasets.hand_grasps import hand_grasp_taxonomy
import torch
from scipy.stats import spearmanr

from gphdm.datasets import (Dataset, ShortTrajectoryWarning, from_grasp_poses, hand_grasps, load,
                            preshaped_from_grasp_poses, resolve_source, save, static_poses)
from gphdm.datasets import preshaped
from gphdm.datasets.hand_grasps import GRASP_CODES, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, REST_POSE
from gphdm.errors import GPHDMError
from gphdm.taxonomy import Taxonomy


TAX = Taxonomy.from_edges([("r", "a"), ("r", "b"), ("a", "a1")])
JOINTS = ["j0", "j1", "j2"]


def small_dataset(lengths=(6, 7), **kw):
    rng = np.random.default_rng(0)
    trajs = [rng.standard_normal((n, 3)) for n in lengths]
    ends = (["a1", "b"] * len(lengths))[:len(lengths)]
    return Dataset(trajs, None, ends, TAX, JOINTS, name="small", **kw)


def jerk(y: np.ndarray) -> float:
    """Mean squared third difference of a [T, Dy] trajectory."""
    return float((np.diff(y, n=3, axis=0) ** 2).mean())


def assert_same(a: Dataset, b: Dataset):
    assert len(a) == len(b)
    for x, y in zip(a.trajectories, b.trajectories):
        assert x.dtype == y.dtype == torch.float64
        assert torch.equal(x, y)
    assert a.start_nodes == b.start_nodes and a.end_nodes == b.end_nodes
    assert a.joint_names == b.joint_names
    assert a.taxonomy == b.taxonomy and a.taxonomy.root == b.taxonomy.root


# ---------------------------------------------------------------------- Dataset
def test_dataset_properties():
    ds = small_dataset()
    assert len(ds) == 2 and ds.lengths == [6, 7] and ds.n_points == 13 and ds.dim == 3
    assert ds.start_nodes == ["r", "r"] and ds.end_nodes == ["a1", "b"]
    assert all(t.dtype == torch.float64 for t in ds.trajectories)
    stacked = ds.stacked()
    assert stacked.shape == (13, 3) and torch.equal(stacked[:6], ds.trajectories[0])
    torch.testing.assert_close(ds.mean, stacked.mean(0))
    centered = torch.cat(ds.centered())
    torch.testing.assert_close(centered.mean(0), torch.zeros(3, dtype=torch.float64), atol=1e-12, rtol=0)
    assert "small" in repr(ds) and "2 trajectories" in repr(ds) and "13 points" in repr(ds)


def test_dataset_copies_input():
    arr = np.zeros((5, 3))
    ds = Dataset([arr], None, ["b"], TAX, JOINTS)
    arr[0, 0] = 7.0
    assert ds.trajectories[0][0, 0] == 0.0


def test_with_reversed_and_subset():
    ds = small_dataset()
    rev = ds.with_reversed()
    assert len(rev) == 4
    assert torch.equal(rev.trajectories[2], torch.flip(ds.trajectories[0], [0]))
    assert rev.start_nodes == ["r", "r", "a1", "b"] and rev.end_nodes == ["a1", "b", "r", "r"]
    sub = ds.subset([1])
    assert len(sub) == 1 and torch.equal(sub.trajectories[0], ds.trajectories[1]) and sub.end_nodes == ["b"]
    with pytest.raises(GPHDMError, match="subset index 5"):
        ds.subset([5])
    with pytest.raises(GPHDMError, match="at least one index"):
        ds.subset([])


@pytest.mark.parametrize("make, culprit", [
    (lambda: Dataset([], None, [], TAX, JOINTS), "no trajectories"),
    (lambda: Dataset([np.full((5, 3), np.nan)], None, ["b"], TAX, JOINTS), r"trajectory 0: sample 0 joint 'j0' is not finite"),
    (lambda: Dataset([np.zeros((5, 3)), np.r_[np.zeros((4, 3)), [[0, 0, np.inf]]]], None, ["b", "b"], TAX, JOINTS),
     r"trajectory 1: sample 4 joint 'j2' is not finite \(inf\)"),
    (lambda: Dataset([np.zeros((5, 3, 1))], None, ["b"], TAX, JOINTS), r"trajectory 0: a trajectory is a 2-D array"),
    (lambda: Dataset([np.zeros(5)], None, ["b"], TAX, JOINTS), r"2-D array"),
    (lambda: Dataset([np.zeros((5, 3)), np.zeros((5, 2))], None, ["b", "b"], TAX, JOINTS),
     r"trajectory 1: 2 columns but 3 joint names"),
    (lambda: Dataset([np.array([["a", "b", "c"]] * 5)], None, ["b"], TAX, JOINTS), "real numbers"),
    (lambda: Dataset([[[1, 2, 3], [4, 5]]], None, ["b"], TAX, JOINTS), "rectangular"),
    (lambda: Dataset([np.zeros((1, 3))], None, ["b"], TAX, JOINTS), r"trajectory 0: 1 sample\(s\), at least 2"),
    (lambda: Dataset([np.zeros((0, 3))], None, ["b"], TAX, JOINTS, min_length=1), r"0 sample\(s\), at least 1"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["zz"], TAX, JOINTS), r"trajectory 0 end_node: unknown taxonomy node 'zz'"),
    (lambda: Dataset([np.zeros((5, 3))], ["q"], ["b"], TAX, JOINTS), r"start_node: unknown taxonomy node 'q'"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["b", "a"], TAX, JOINTS), "2 end_nodes for 1 trajectories"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["b"], TAX, ["j0", "j0", "j1"]), "duplicate joint names j0"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["b"], TAX, ["j0", "", "j1"]), "joint name 1"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["b"], "tax", JOINTS), "Taxonomy"),
    (lambda: Dataset([np.zeros((5, 3))], None, ["b"], TAX, JOINTS, min_length=0), "min_length"),
    (lambda: Dataset([np.zeros((1, 3))], None, ["b"], TAX, JOINTS, sources=["walk.csv"]), r"walk\.csv: 1 sample"),
])
def test_dataset_validation(make, culprit):
    with pytest.raises(GPHDMError, match=culprit):
        make()


def test_short_trajectories_warn_and_static_poses_do_not():
    with pytest.warns(ShortTrajectoryWarning, match=r"trajectory 1 \(3\)"):
        small_dataset(lengths=(6, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = Dataset([np.zeros((1, 3))], ["b"], ["b"], TAX, JOINTS, min_length=1)
        assert ds.lengths == [1]
        small_dataset(lengths=(5, 5))


# ---------------------------------------------------------------------- built-in data
@pytest.fixture(scope="module")
def builtin():
    return hand_grasps()


def test_builtin_shape(builtin):
    tax = hand_grasp_taxonomy()
    grasps = [leaf for leaf in tax.leaves if leaf != "TS"]
    assert len(builtin) == 38 and sorted(set(builtin.end_nodes)) == sorted(grasps)
    assert all(builtin.end_nodes.count(g) == 2 for g in grasps)
    assert builtin.start_nodes == ["root"] * 38
    assert all(30 <= n <= 40 for n in builtin.lengths)
    assert 1200 <= builtin.n_points <= 1400
    assert builtin.dim == 24 and builtin.joint_names == list(JOINT_NAMES)
    assert all(re.fullmatch(r"RW[xy]_joint|RightFingerJoint[1-5][0-3][xyz]_joint", j) for j in builtin.joint_names)
    assert builtin.taxonomy == tax
    assert builtin.mean.abs().max() > 0.1  # raw, not centered
    y = builtin.stacked().numpy()
    assert (y >= JOINT_LOWER).all() and (y <= JOINT_UPPER).all()
    assert (JOINT_LOWER < JOINT_UPPER).all() and JOINT_UPPER.max() <= np.pi


def test_builtin_motions_go_from_rest_to_grasp(builtin):
    first = torch.stack([t[0] for t in builtin.trajectories])
    last = torch.stack([t[-1] for t in builtin.trajectories])
    assert first.std(0).max() < 0.1  # all start near the resting pose
    assert (last - first).norm(dim=1).min() > 0.5  # and move to a grasp


def grasp_end_poses(ds: Dataset) -> tuple[list[str], np.ndarray]:
    codes = list(dict.fromkeys(ds.end_nodes))
    ends = np.array([np.mean([t[-1].numpy() for t, e in zip(ds.trajectories, ds.end_nodes) if e == c], axis=0)
                     for c in codes])
    return codes, ends


def test_builtin_poses_reflect_the_tree(builtin):
    codes, ends = grasp_end_poses(builtin)
    assert len(codes) == 19
    graph = builtin.taxonomy.distances(codes)
    pose = np.linalg.norm(ends[:, None] - ends[None], axis=-1)
    pairs = np.triu_indices(len(codes), k=1)
    rho = spearmanr(graph[pairs], pose[pairs])[0]
    assert rho > 0.5, rho
    # the check can fail: with the grasp labels shuffled the correlation is gone
    shuffled = np.random.default_rng(0).permutation(len(codes))
    rho_shuffled = spearmanr(graph[pairs], pose[shuffled][:, shuffled][pairs])[0]
    assert rho_shuffled < 0.3, rho_shuffled


def test_builtin_is_smooth(builtin):
    rng = np.random.default_rng(0)
    smooth = np.mean([jerk(t.numpy()) for t in builtin.trajectories])
    shuffled = np.mean([jerk(t.numpy()[rng.permutation(len(t))]) for t in builtin.trajectories])
    assert shuffled > 10 * smooth, (smooth, shuffled)


def test_builtin_fingers_not_in_phase(builtin):
    """Per-finger timing: the progress of thumb and index joints differs within a motion."""
    t = builtin.trajectories[0].numpy()
    progress = (t - t[0]) / np.where(np.abs(t[-1] - t[0]) > 0.2, t[-1] - t[0], np.inf)
    moving = np.flatnonzero(np.abs(t[-1] - t[0]) > 0.2)
    assert np.abs(progress[:, moving[:, None]] - progress[:, moving[None, :]]).max() > 0.05


def test_builtin_determinism_and_reverse(builtin):
    assert_same(hand_grasps(seed=0), builtin)
    other = hand_grasps(seed=1)
    assert other.lengths != builtin.lengths or not torch.equal(other.stacked(), builtin.stacked())
    rev = hand_grasps(reverse=True)
    assert len(rev) == 76 and rev.end_nodes[38:] == ["root"] * 38 and rev.start_nodes[38:] == builtin.end_nodes
    three = hand_grasps(per_grasp=3)
    assert len(three) == 57


@pytest.mark.parametrize("kw, culprit", [({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
                                          ({"per_grasp": 0}, "per_grasp"), ({"per_grasp": True}, "per_grasp")])
def test_builtin_bad_arguments(kw, culprit):
    with pytest.raises(GPHDMError, match=culprit):
        hand_grasps(**kw)


# ---------------------------------------------------------------------- real poses
def test_from_grasp_poses(grasp_poses_npz, grasp_closure_csv):
    ds = from_grasp_poses(grasp_poses_npz, grasp_closure_csv)
    with np.load(grasp_poses_npz, allow_pickle=False) as f:
        recorded, names, joints = f["joint_data"], list(f["grasp_names"]), list(f["joint_names"])
    assert len(ds) == 38 and 1200 <= ds.n_points <= 1400
    assert ds.joint_names == joints
    assert sorted(set(ds.end_nodes)) == sorted({GRASP_CODES[n] for n in names})
    assert all(ds.end_nodes.count(c) == 2 for c in set(ds.end_nodes)) and ds.start_nodes == ["root"] * 38
    for t, code in zip(ds.trajectories, ds.end_nodes):  # every motion ends at a recorded pose of its grasp
        rows = recorded[[GRASP_CODES[n] == code for n in names]]
        assert np.abs(rows - t[-1].numpy()).max(axis=1).min() < 0.01
    assert_same(from_grasp_poses(grasp_poses_npz, grasp_closure_csv), ds)
    assert len(from_grasp_poses(grasp_poses_npz, grasp_closure_csv, per_grasp=5, seed=3)) == 95


def test_preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv):
    """The second generator's dataset: the first's goals (the same recorded rows for a seed), its own motions."""
    ds = preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv)
    first = from_grasp_poses(grasp_poses_npz, grasp_closure_csv)
    assert len(ds) == 38 and ds.end_nodes == first.end_nodes and ds.start_nodes == ["root"] * 38
    assert ds.joint_names == first.joint_names and ds.sources == first.sources
    assert all(25 <= n <= 50 for n in ds.lengths) and ds.lengths != first.lengths
    for t, u in zip(ds.trajectories, first.trajectories):  # the same recorded pose at the end, up to the noise
        assert (t[-1] - u[-1]).abs().max() < 0.02
    assert_same(preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv), ds)
    assert len(preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv, per_grasp=3, seed=2)) == 57


def test_preshaped_motions_open_the_hand_before_the_grasp(grasp_poses_npz, grasp_closure_csv):
    """The preshape: the flexion joints, on average over them, go below both their start and their end on
    the way (by the 0.1-0.3 rad opening, less the progress towards a closing grasp by then), which the first
    generator's monotone profiles do not (only by its 1e-3 noise; measured: at most 0.0017 rad, the second's
    at least 0.0099 per motion, median 0.03); and every joint stays within the built-in limits up to the noise (an
    unclipped opening took the flexion joints 0.25 rad below theirs)."""
    def dip(ds):
        flex = preshaped.flexion_joints(ds.joint_names)
        out = []
        for t in ds.trajectories:
            y = t.numpy()[:, flex]
            out.append(float((np.minimum(y[0], y[-1]) - y.min(axis=0)).mean()))
        return np.array(out)
    second = dip(preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv))
    first = dip(from_grasp_poses(grasp_poses_npz, grasp_closure_csv))
    assert second.min() > 0.005 and np.median(second) > 0.03 and first.max() < 0.003, (second, first.max())
    ds = preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv)
    limits = {n: (lo, up) for n, lo, up in zip(JOINT_NAMES, JOINT_LOWER, JOINT_UPPER)}
    lower, upper = np.array([limits[n] for n in ds.joint_names]).T
    y = ds.stacked().numpy()
    assert (y > lower - 0.01).all() and (y < upper + 0.01).all(), ((lower - y).max(), (y - upper).max())


def test_preshaped_motions_start_around_a_partly_closed_hand(grasp_poses_npz, grasp_closure_csv):
    """The second generator's starts: on average a third of the way from the built-in rest to the recorded
    poses' median (measured: within 0.021 rad on every joint over 38 motions), where the first generator's
    starts are at the built-in rest (0.21 away)."""
    with np.load(grasp_poses_npz, allow_pickle=False) as f:
        median = np.median(f["joint_data"], axis=0)
    ds = preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv)
    built_in = np.array([dict(zip(JOINT_NAMES, REST_POSE))[n] for n in ds.joint_names])  # the file's joint order
    rest = built_in + (median - built_in) / 3
    for make, near in ((preshaped_from_grasp_poses, True), (from_grasp_poses, False)):
        starts = np.array([t[0].numpy() for t in make(grasp_poses_npz, grasp_closure_csv).trajectories])
        off = np.abs(starts.mean(axis=0) - rest).max()
        assert (off < 0.04) if near else (off > 0.1), (make.__name__, off)


def test_preshaped_reach_profiles():
    """Progress (a joint moved 10 rad, so the 2e-3 noise is 2e-4 of it) rises monotonically from 0 to 1 with
    its speed peak at 0.21-0.52 of the motion (and a few samples' noise) and mostly before 0.45 (a beta profile with a < b after a
    delay of at most 0.1; the first generator's minimum-jerk bells are symmetric); the preshape alone
    (goal = rest) dips by the drawn opening at 55-70 % of the motion, and no lower than a joint's limit."""
    rng = np.random.default_rng(0)
    groups = np.array([0])
    peaks = []
    for _ in range(50):
        m = preshaped.preshaped_reach(np.zeros(1), np.full(1, 10.0), groups, np.zeros(1, bool), 200, rng)[:, 0] / 10
        assert abs(m[0]) < 2e-3 and abs(m[-1] - 1) < 2e-3 and (np.diff(m) > -1e-3).all()
        peaks.append(np.argmax(np.diff(m)) / 199)
    assert 0.2 < min(peaks) and max(peaks) < 0.56 and np.median(peaks) < 0.45, (min(peaks), max(peaks))
    for _ in range(20):
        m = preshaped.preshaped_reach(np.zeros(2), np.zeros(2), np.array([1, 1]), np.array([True, False]), 200, rng)
        assert 0.09 < -m[:, 0].min() < 0.31 and 0.55 - 0.02 < np.argmin(m[:, 0]) / 199 < 0.7 + 0.02
        assert np.abs(m[:, 1]).max() < 0.01  # a joint that is not a flexion joint is not opened
        m = preshaped.preshaped_reach(np.full(1, 0.05), np.full(1, 0.05), np.array([1]), np.array([True]), 200, rng,
                                      lower=np.zeros(1))
        assert m.min() > -0.01 and m.min() < 0.01  # opened as far as its limit, not beyond


def test_preshaped_noise_is_correlated():
    """The second generator's noise: std 2e-3 and lag-one autocorrelation 0.9 (the first's: white, 1e-3)."""
    e = preshaped._correlated_noise(40000, 2, np.random.default_rng(1))
    assert abs(e.std() / 2e-3 - 1) < 0.05
    r = np.mean([np.corrcoef(e[:-1, j], e[1:, j])[0, 1] for j in range(2)])
    assert abs(r - 0.9) < 0.01, r


def test_static_poses(grasp_poses_npz, grasp_closure_csv):
    ds = static_poses(grasp_poses_npz, grasp_closure_csv)
    with np.load(grasp_poses_npz, allow_pickle=False) as f:
        recorded, names = f["joint_data"], list(f["grasp_names"])
    assert len(ds) == 94 and ds.lengths == [1] * 94 and ds.min_length == 1
    assert ds.start_nodes == ds.end_nodes == [GRASP_CODES[n] for n in names]
    np.testing.assert_array_equal(ds.stacked().numpy(), recorded)


def write_pose_npz(path, **arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("change, culprit", [
    ({"joint_data": None}, r"missing key\(s\) joint_data"),
    ({"grasp_names": np.array(["Lateral", "Nope"])}, r"key 'grasp_names' row 1: unknown taxonomy node 'Nope'"),
    ({"joint_data": np.array([[np.nan, 0.0], [0.0, 0.0]])}, r"key 'joint_data' row 0 column 'RWx_joint' is not finite"),
    ({"joint_data": np.zeros((2, 3))}, "3 columns but there are 2 joint names"),
    ({"grasp_names": np.array([1, 2])}, "key 'grasp_names' must be a 1-D unicode"),
    ({"grasp_names": np.array(["Lateral"])}, "key 'grasp_names' has 1 entries, expected 2"),
])
def test_pose_file_errors(tmp_path, change, culprit, grasp_closure_csv):
    arrays = {"joint_data": np.zeros((2, 2)), "grasp_names": np.array(["Lateral", "Ring"]),
              "joint_names": np.array(["RWx_joint", "RWy_joint"])}
    arrays.update(change)
    path = write_pose_npz(tmp_path / "poses.npz", **{k: v for k, v in arrays.items() if v is not None})
    with pytest.raises(GPHDMError, match=culprit) as info:
        from_grasp_poses(path, grasp_closure_csv)
    assert "poses.npz" in str(info.value)


def test_pose_file_small_and_missing(tmp_path, grasp_closure_csv):
    path = write_pose_npz(tmp_path / "p.npz", joint_data=np.array([[0.1, 0.5], [0.2, 0.9]]),
                          grasp_names=np.array(["Lateral", "Ri"]), joint_names=np.array(["RWx_joint", "other"]))
    ds = from_grasp_poses(path, grasp_closure_csv, per_grasp=3)
    assert ds.end_nodes == ["La"] * 3 + ["Ri"] * 3 and ds.joint_names == ["RWx_joint", "other"]
    with pytest.raises(GPHDMError, match=r"missing\.npz: no such file"):
        from_grasp_poses(tmp_path / "missing.npz", grasp_closure_csv)
    with pytest.raises(GPHDMError, match=r"nope\.csv: no such file"):
        static_poses(path, tmp_path / "nope.csv")


# ---------------------------------------------------------------------- folders
def make_folder(root: Path, labels="file,end_node\nw0.csv,a1\nw1.csv,b\n", files=None, taxonomy="parent,child\nr,a\nr,b\na,a1\n"):
    root.mkdir(parents=True, exist_ok=True)
    if taxonomy is not None:
        (root / "taxonomy.csv").write_text(taxonomy)
    if labels is not None:
        (root / "labels.csv").write_text(labels)
    body = "".join(f"{i * 0.1},{i * 0.2},{-i * 0.3}\n" for i in range(6))
    files = {"w0.csv": "j0,j1,j2\n" + body, "w1.csv": "j0,j1,j2\n" + body} if files is None else files
    for name, text in files.items():
        (root / name).write_text(text)
    return root


def test_load_folder(tmp_path):
    ds = load(make_folder(tmp_path / "mine"))
    assert ds.name == "mine" and len(ds) == 2 and ds.lengths == [6, 6]
    assert ds.start_nodes == ["r", "r"] and ds.end_nodes == ["a1", "b"] and ds.joint_names == JOINTS
    assert ds.trajectories[0][2].tolist() == [0.2, 0.4, -0.6]


def test_load_folder_start_nodes_subfolders_and_column_order(tmp_path):
    files = {"sub/w0.csv": "j0,j1,j2\n" + "1,2,3\n" * 5, "w1.csv": "j2,j0,j1\n" + "3,1,2\n" * 5}
    (tmp_path / "d" / "sub").mkdir(parents=True)
    ds = load(make_folder(tmp_path / "d", labels="end_node,file,start_node\nb,sub/w0.csv,a\na1,w1.csv,\n", files=files))
    assert ds.start_nodes == ["a", "r"] and ds.end_nodes == ["b", "a1"]
    assert torch.equal(ds.trajectories[0], ds.trajectories[1]) and ds.joint_names == JOINTS


BAD_FOLDERS = [
    # (what to change, culprit regex)
    ({"taxonomy": None}, r"taxonomy\.csv: missing"),
    ({"labels": None}, r"labels\.csv: missing"),
    ({"labels": ""}, r"labels\.csv: empty file"),
    ({"labels": "file,end_node\n"}, r"labels\.csv: no trajectories listed"),
    ({"labels": "file,end_node\nw0.csv,a1\nw1.csv,b\nw0.csv,b\n"}, r"labels\.csv row 4 column file: 'w0\.csv' is listed twice \(rows 2 and 4\)"),
    ({"labels": "file,node\nw0.csv,a1\n"}, r"labels\.csv row 1: missing column\(s\) end_node"),
    ({"labels": "file,end_node\nw0.csv,a1\nw1.csv\n"}, r"labels\.csv row 3: 1 cells"),
    ({"labels": "file,end_node\nw0.csv,a1\n,b\n"}, r"labels\.csv row 3 column file: empty file name"),
    ({"labels": "file,end_node\nw0.csv,a1\nw1.csv,bb\n"}, r"labels\.csv row 3 column end_node: unknown taxonomy node 'bb'.*b"),
    ({"labels": "file,end_node,start_node\nw0.csv,a1,x\n"}, r"labels\.csv row 2 column start_node: unknown taxonomy node 'x'"),
    ({"labels": "file,end_node\nw0.csv,a1\ngone.csv,b\n"}, r"gone\.csv: no such trajectory file \(listed in .*labels\.csv row 3\)"),
    ({"taxonomy": "parent,child\nr,a\na,r\n"}, r"taxonomy\.csv row 3: node 'r' has two parents|cycle"),
    ({"taxonomy": "a,b\nr,a\n"}, r"taxonomy\.csv row 1: missing columns"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,nan,3\n1,2,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3 column j1: value 'nan' is not finite"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,2,-inf\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3 column j2: value '-inf' is not finite"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,2\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3: 2 cells, the header has 3 joints \(ragged row\)"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,abc,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3 column j1: 'abc' is not a number"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,2,1_0\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3 column j2: '1_0' is not a number"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}},
     r"w0\.csv row 3 column j1: empty cell"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,2,3\n", "w1.csv": "j0,j1,jX\n1,2,3\n1,2,3\n"}},
     r"w1\.csv row 1: the joints differ from those of .*w0\.csv: missing j2; extra jX"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n1,2,3\n", "w1.csv": "j0,j1\n1,2\n1,2\n"}}, r"w1\.csv row 1: the joints differ"),
    ({"files": {"w0.csv": "1,2,3\n1,2,3\n1,2,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv row 1: missing header"),
    ({"files": {"w0.csv": "j0,,j2\n1,2,3\n1,2,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv row 1 column 2: empty joint name"),
    ({"files": {"w0.csv": "j0,j0,j2\n1,2,3\n1,2,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv row 1: duplicate joint"),
    ({"files": {"w0.csv": "", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv: empty file"),
    ({"files": {"w0.csv": "j0,j1,j2\n1,2,3\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv: 1 sample\(s\), at least 2"),
    ({"files": {"w0.csv": "j0,j1,j2\n", "w1.csv": "j0,j1,j2\n1,2,3\n1,2,3\n"}}, r"w0\.csv: 0 sample\(s\)"),
]


@pytest.mark.parametrize("change, culprit", BAD_FOLDERS)
def test_load_folder_errors(tmp_path, change, culprit):
    folder = make_folder(tmp_path / "bad", **change)
    with pytest.raises(GPHDMError, match=culprit):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ShortTrajectoryWarning)
            load(folder)


def test_load_folder_warns_below_five_samples(tmp_path):
    files = {"w0.csv": "j0,j1,j2\n" + "1,2,3\n" * 3, "w1.csv": "j0,j1,j2\n" + "1,2,3\n" * 5}
    with pytest.warns(ShortTrajectoryWarning, match=r"w0\.csv \(3\)"):
        load(make_folder(tmp_path / "short", files=files))


def test_load_missing_and_empty(tmp_path):
    with pytest.raises(GPHDMError, match=r"nothing: no such dataset"):
        load(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(GPHDMError, match=r"empty: empty folder"):
        load(tmp_path / "empty")
    (tmp_path / "one.csv").write_text("j0\n1\n")
    with pytest.raises(GPHDMError, match=r"one\.csv: a dataset is a folder"):
        load(tmp_path / "one.csv")


# ---------------------------------------------------------------------- round trips and bundles
@pytest.mark.parametrize("target", ["folder", "bundle.npz"])
def test_round_trip_builtin(tmp_path, builtin, target):
    ds = builtin.with_reversed().subset(range(0, 76, 3))
    assert len(set(ds.start_nodes)) > 1  # start nodes other than the root travel too
    path = save(ds, tmp_path / target)
    back = load(path)
    assert_same(ds, back)


@pytest.mark.filterwarnings("ignore::gphdm.datasets.ShortTrajectoryWarning")
def test_round_trip_weighted_taxonomy_and_odd_names(tmp_path):
    tax = Taxonomy.from_edges([("top", "left, part", 2.0), ("top", 'quote"d', 0.5)])
    ds = Dataset([np.array([[1e-300, -0.1], [np.pi, 1 / 3]]), np.ones((3, 2))], None, ["left, part", 'quote"d'],
                 tax, ["x,1", "y"], name="odd")
    for target in ("f", "b.npz"):
        back = load(save(ds, tmp_path / target))
        assert_same(ds, back)
        assert back.taxonomy.distance("left, part", 'quote"d') == 2.5
    assert load(tmp_path / "b.npz").name == "odd"


def test_save_errors(tmp_path, builtin):
    (tmp_path / "file").write_text("x")
    with pytest.raises(GPHDMError, match="exists and is not a folder"):
        save(builtin, tmp_path / "file")
    with pytest.raises(GPHDMError, match="needs a gphdm.datasets.Dataset"):
        save([1, 2], tmp_path / "x")


def bundle(**change):
    arrays = {"taxonomy_parent": np.array(["r", "r"]), "taxonomy_child": np.array(["a", "b"]),
              "joint_names": np.array(["j0", "j1"]), "data": np.arange(12.0).reshape(6, 2),
              "lengths": np.array([2, 4]), "end_nodes": np.array(["a", "b"])}
    arrays.update(change)
    return {k: v for k, v in arrays.items() if v is not None}


@pytest.mark.filterwarnings("ignore::gphdm.datasets.ShortTrajectoryWarning")
def test_load_minimal_bundle(tmp_path):
    np.savez(tmp_path / "d.npz", **bundle())
    ds = load(tmp_path / "d.npz")
    assert ds.lengths == [2, 4] and ds.start_nodes == ["r", "r"] and ds.name == "d"
    assert ds.trajectories[1][0].tolist() == [4.0, 5.0]


@pytest.mark.parametrize("change, culprit", [
    ({"data": None}, r"missing key\(s\) data"),
    ({"data": np.array([[0.0, 1], [2, 3], [4, np.nan], [0, 0], [0, 0], [0, 0]])}, r"key 'data' row 2 column 'j1' is not finite"),
    ({"data": np.zeros(12)}, "key 'data' must be a 2-D real array"),
    ({"data": np.zeros((6, 3))}, "3 columns but there are 2 joint names"),
    ({"lengths": np.array([2, 3])}, "key 'lengths' sums to 5 but 'data' has 6 rows"),
    ({"lengths": np.array([2.0, 4.0])}, "key 'lengths' must be 2 integers"),
    ({"lengths": np.array([7, -1])}, "key 'lengths' entry 1 is negative"),
    ({"lengths": np.array([1, 5])}, r"trajectory 0: 1 sample\(s\)"),
    ({"end_nodes": np.array(["a", "zz"])}, r"key 'end_nodes' entry 1: unknown taxonomy node 'zz'"),
    ({"start_nodes": np.array(["a"])}, r"key 'start_nodes' has 1 entries, expected 2"),
    ({"end_nodes": np.array([b"a", b"b"])}, "key 'end_nodes' must be a 1-D unicode"),
    ({"taxonomy_child": np.array(["a", "a"])}, r"taxonomy edge 1: edge \('r', 'a'\) is listed twice"),
    ({"taxonomy_weight": np.array([1.0])}, "key 'taxonomy_weight' must be 2 numbers"),
    ({"taxonomy_parent": np.array([], dtype=str), "taxonomy_child": np.array([], dtype=str)}, "no edges"),
])
def test_load_bundle_errors(tmp_path, change, culprit):
    np.savez(tmp_path / "bad.npz", **bundle(**change))
    with pytest.raises(GPHDMError, match=culprit) as info:
        load(tmp_path / "bad.npz")
    assert "bad.npz" in str(info.value)


def test_load_unreadable_bundles(tmp_path, builtin):
    good = save(builtin, tmp_path / "good.npz").read_bytes()
    cases = {"truncated.npz": good[: len(good) // 2], "garbage.npz": b"not a zip at all",
             "empty.npz": b"", "flipped.npz": good[:200] + bytes(b ^ 0xFF for b in good[200:400]) + good[400:]}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(GPHDMError, match=re.escape(name)):
            load(tmp_path / name)
    np.save(tmp_path / "single.npy", np.zeros(3))
    with pytest.raises(GPHDMError, match="single .npy array"):
        load(tmp_path / "single.npy")
    np.savez(tmp_path / "objects.npz", **bundle(end_nodes=np.array(["a", None], dtype=object)))
    with pytest.raises(GPHDMError, match=r"objects\.npz: not a readable"):
        load(tmp_path / "objects.npz")


# ---------------------------------------------------------------------- resolve_source
def test_resolve_source(tmp_path, builtin):
    assert_same(resolve_source("builtin"), builtin)
    folder = make_folder(tmp_path / "src")
    assert len(resolve_source(str(folder))) == 2
    assert len(resolve_source(folder)) == 2
    for bad, culprit in [("nowhere", "'nowhere': not 'builtin'"), ("", "not 'builtin'"),
                         ("poses:only_one", "expected poses:NPZ,CSV"), ("poses:a,b,c", "expected poses:NPZ,CSV"),
                         (f"poses:{tmp_path}/x.npz,{tmp_path}/y.csv", r"y\.csv: no such file")]:
        with pytest.raises(GPHDMError, match=culprit):
            resolve_source(bad)


def test_resolve_source_poses(grasp_poses_npz, grasp_closure_csv):
    ds = resolve_source(f"poses:{grasp_poses_npz},{grasp_closure_csv}")
    assert len(ds) == 38 and ds.joint_names[0] == "RWx_joint"
    pre = resolve_source(f"preshaped:{grasp_poses_npz},{grasp_closure_csv}")
    assert_same(pre, preshaped_from_grasp_poses(grasp_poses_npz, grasp_closure_csv))
    for bad in ("preshaped:only_one", "preshaped:a,b,c"):
        with pytest.raises(GPHDMError, match="expected preshaped:NPZ,CSV"):
            resolve_source(bad)
