"""Datasets from recorded grasp poses (docs/math.md Sec. 7 "Real poses", Sec. 8).

The pose file is an ``.npz`` with ``joint_data`` [P, Dy] (radians), ``grasp_names`` [P] and
``joint_names`` [Dy], as ``data/hand_grasps/grasp_dataset.npz`` (the GPHLVM paper's 94 poses). Grasp names
map to taxonomy leaves with :data:`~gphdm.datasets.hand_grasps.GRASP_CODES` (a name that already is a node
of the taxonomy is taken as it is).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gphdm.datasets.dataset import Dataset
from gphdm.datasets.hand_grasps import (GRASP_CODES, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, REST_POSE,
                                        check_count, check_seed, jitter_rest, joint_groups, make_motions)
from gphdm.datasets.io import float_matrix, read_npz, require_keys, string_array
from gphdm.datasets.preshaped import flexion_joints, preshaped_motions, preshaped_rest
from gphdm.errors import GPHDMError
from gphdm.taxonomy import Taxonomy

__all__ = ["from_grasp_poses", "preshaped_from_grasp_poses", "static_poses", "read_grasp_poses"]

_POSE_KEYS = ("joint_data", "grasp_names", "joint_names")


def read_grasp_poses(npz: str | Path, taxonomy: Taxonomy) -> tuple[np.ndarray, list[str], list[str]]:
    """``(poses [P, Dy] float64, taxonomy codes [P], joint names [Dy])`` from a pose file."""
    arrays = read_npz(npz)
    require_keys(arrays, _POSE_KEYS, npz)
    joints = string_array(arrays, "joint_names", npz)
    poses = float_matrix(arrays, "joint_data", npz, joints)
    names = string_array(arrays, "grasp_names", npz, length=len(poses))
    if not len(poses):
        raise GPHDMError(f"{npz}: key 'joint_data' has no poses")
    codes = [_grasp_code(name, taxonomy, f"{npz} key 'grasp_names' row {i}") for i, name in enumerate(names)]
    return poses, codes, joints


def _grasp_code(name: str, taxonomy: Taxonomy, where: str) -> str:
    return taxonomy.check_node(name if name in taxonomy else GRASP_CODES.get(name, name), where=where)


def _rest_pose(joints: list[str], poses: np.ndarray) -> np.ndarray:
    """The built-in resting pose for joints it knows (by name); the recorded median for the others."""
    table = dict(zip(JOINT_NAMES, REST_POSE))
    median = np.median(poses, axis=0)
    return np.array([table.get(j, median[i]) for i, j in enumerate(joints)], dtype=np.float64)


def _joint_limits(joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The built-in (lower, upper) joint limits for joints it knows (by name); infinite for the others."""
    table = {name: (lo, up) for name, lo, up in zip(JOINT_NAMES, JOINT_LOWER, JOINT_UPPER)}
    limits = np.array([table.get(j, (-np.inf, np.inf)) for j in joints], dtype=np.float64)
    return limits[:, 0], limits[:, 1]


def _pick_rows(codes: list[str], per_grasp: int, rng: np.random.Generator) -> list[int]:
    """``per_grasp`` recorded rows per grasp type (types in order of first appearance), drawn without
    replacement; a type with fewer rows reuses them (each motion still gets its own timing and rest)."""
    picked = []
    for code in dict.fromkeys(codes):
        rows = np.flatnonzero(np.asarray(codes) == code)
        order = np.concatenate([rng.permutation(rows) for _ in range(-(-per_grasp // len(rows)))])
        picked.extend(int(r) for r in order[:per_grasp])
    return picked


def _reaches_to_poses(npz, taxonomy_csv, per_grasp, seed, motions_for, label: str) -> Dataset:
    """Reaches to ``per_grasp`` recorded poses of each grasp type (the rows drawn with ``seed``):
    ``motions_for(rest, poses, rows, joints, rng)`` makes them from the built-in resting pose ``rest``.
    Start node: the taxonomy root; end node: the pose's grasp code; joint names from the file."""
    seed, per_grasp = check_seed(seed), check_count(per_grasp, "per_grasp")
    taxonomy = Taxonomy.from_csv(taxonomy_csv)
    poses, codes, joints = read_grasp_poses(npz, taxonomy)
    rng = np.random.default_rng(seed)
    rows = _pick_rows(codes, per_grasp, rng)
    motions = motions_for(_rest_pose(joints, poses), poses, rows, joints, rng)
    return Dataset(motions, [taxonomy.root] * len(rows), [codes[r] for r in rows], taxonomy, joints,
                   name=f"{label} {Path(npz).name} (seed={seed})",
                   sources=[f"{npz} pose {r} ({codes[r]})" for r in rows])


def from_grasp_poses(npz: str | Path, taxonomy_csv: str | Path, per_grasp: int = 2, seed: int = 0) -> Dataset:
    """Reach-to-grasp motions that end at recorded grasp poses (docs/math.md Sec. 7, paper Sec. V).

    ``per_grasp`` recorded poses of each grasp type are the goals of the built-in motion generator
    (:func:`~gphdm.datasets.hand_grasps.make_motions`, no clipping), from the built-in resting pose
    slightly changed per motion. With the paper's 94 poses: 19 types, 38 motions, about 1,300 points.
    Start node: the taxonomy root; end node: the pose's grasp code. Joint names come from the file.
    """
    def motions_for(rest, poses, rows, joints, rng):
        return make_motions([(jitter_rest(rest, rng), poses[r]) for r in rows], joint_groups(joints), rng)

    return _reaches_to_poses(npz, taxonomy_csv, per_grasp, seed, motions_for, "grasp poses")


def preshaped_from_grasp_poses(npz: str | Path, taxonomy_csv: str | Path, per_grasp: int = 2,
                               seed: int = 0) -> Dataset:
    """Preshaped reaches to recorded grasp poses: the goals of :func:`from_grasp_poses` (the same rows for
    the same ``seed``), motions by the second generator (:mod:`gphdm.datasets.preshaped`: skewed beta speed
    profiles, a grip-aperture preshape, resting poses around a partly closed hand, correlated noise, 25 to 50
    samples; a joint the built-in tables know rests and opens within its limits), so that a result measured on
    the first generator's motions can be checked on motions it did not make. Start node: the taxonomy root;
    end node: the pose's grasp code."""
    def motions_for(rest, poses, rows, joints, rng):
        lower, upper = _joint_limits(joints)
        pairs = [(preshaped_rest(rest, poses, rng, lower, upper), poses[r]) for r in rows]
        return preshaped_motions(pairs, joint_groups(joints), flexion_joints(joints), rng, lower)

    return _reaches_to_poses(npz, taxonomy_csv, per_grasp, seed, motions_for, "preshaped reaches to grasp poses")


def static_poses(npz: str | Path, taxonomy_csv: str | Path) -> Dataset:
    """Every recorded pose as a one-sample trajectory anchored at its class (start = end = its grasp
    code), for the GPHLVM experiment with dynamics off (the public surface in README.md); ``min_length=1``."""
    taxonomy = Taxonomy.from_csv(taxonomy_csv)
    poses, codes, joints = read_grasp_poses(npz, taxonomy)
    return Dataset([p[None, :] for p in poses], codes, codes, taxonomy, joints,
                   name=f"static poses {Path(npz).name}", min_length=1,
                   sources=[f"{npz} pose {i}" for i in range(len(poses))])
