"""The built-in hand-grasp dataset: the project's own seeded reach-to-grasp motions (docs/math.md Sec. 7).

The tables below are facts the project states on its own: the edges of the hand-grasp taxonomy of
Stival et al. (2019) used in the paper (Sec. V), the grasp names' short codes, and the 24 degrees of
freedom of the KIT/MMM reference hand model (2 wrist joints, 22 finger joints; finger 1 is the thumb,
5 the little finger). The joint ranges and the resting pose are rough values of a human hand (radians),
chosen for this generator, not measured.

The motions (paper Sec. V: a reach from a resting pose to a grasp, 30 to 40 samples each) come from
:func:`reach_to_grasp`: a minimum-jerk time profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` per
finger, with per-finger delays and time warps so that fingers are not all in phase, plus a little noise.
:mod:`gphdm.datasets.poses` reuses the same generator with recorded grasp poses as goals.
"""

from __future__ import annotations

import re
from typing import Sequence

import numpy as np

from gphdm.datasets.dataset import Dataset
from gphdm._validate import integer
from gphdm.taxonomy import Taxonomy

__all__ = ["hand_grasps", "reach_to_grasp", "make_motions", "minimum_jerk", "leaf_poses", "joint_groups", "HAND_GRASP_EDGES",
           "GRASP_CODES", "JOINT_NAMES", "JOINT_LOWER", "JOINT_UPPER", "REST_POSE"]

#: The Stival et al. (2019) hand-grasp tree as (parent, child) edges; internal nodes start with ``p``
#: or join their children's codes, leaves are grasp codes.
HAND_GRASP_EDGES: tuple[tuple[str, str], ...] = (
    ("root", "pFG"), ("root", "pDCSRGE"),
    ("pFG", "LaET"), ("LaET", "La"), ("LaET", "ET"), ("pFG", "Qu"),
    ("pDCSRGE", "PE"), ("pDCSRGE", "pDCSRGIE"),
    ("pDCSRGIE", "IE"), ("pDCSRGIE", "pDCSRG"),
    ("pDCSRG", "pDCSG"), ("pDCSG", "pDG"),
    ("pDG", "StWTPF"), ("StWTPF", "St"), ("StWTPF", "WTPF"), ("WTPF", "WT"), ("WTPF", "PF"), ("pDG", "PD"),
    ("pDCSG", "pCSG"), ("pCSG", "pCG"),
    ("pCG", "LDMW"), ("LDMW", "LD"), ("LDMW", "MW"),
    ("pCG", "SDFH"), ("SDFH", "SD"), ("SDFH", "FH"),
    ("pCSG", "pSG"), ("pSG", "Tr"), ("pSG", "PSRS"), ("PSRS", "PS"), ("PSRS", "RS"),
    ("pDCSRG", "pRG"), ("pRG", "TSPPTP"), ("TSPPTP", "TS"), ("TSPPTP", "PPTP"),
    ("PPTP", "PP"), ("PPTP", "TP"), ("pRG", "Ri"),
)

#: Grasp name -> taxonomy leaf code.
GRASP_CODES: dict[str, str] = {
    "Lateral": "La", "ExtensionType": "ET", "Quadpod": "Qu", "ParallelExtension": "PE",
    "IndexFingerExtension": "IE", "Stick": "St", "WritingTripod": "WT", "PrismaticFourFingers": "PF",
    "PowerDisk": "PD", "LargeDiameter": "LD", "SmallDiameter": "SD", "FixedHook": "FH", "Tripod": "Tr",
    "PowerSphere": "PS", "PrecisionSphere": "RS", "ThreeFingersSphere": "TS", "PrismaticPinch": "PP",
    "TipPinch": "TP", "Ring": "Ri", "MediumWrap": "MW",
}

#: The leaf without recorded motions in the paper's data; the built-in set leaves it out (19 types).
_NO_DATA = ("TS",)

# name, lower, upper, rest (radians). Flexion joints (y) close the finger for positive angles.
_JOINT_TABLE: tuple[tuple[str, float, float, float], ...] = (
    ("RWx_joint", -0.6, 0.6, 0.0),
    ("RWy_joint", -0.8, 0.6, 0.0),
    ("RightFingerJoint11z_joint", 0.0, 1.4, 0.4),
    ("RightFingerJoint11y_joint", -0.4, 0.4, 0.0),
    ("RightFingerJoint12y_joint", 0.0, 1.57, 0.15),
    ("RightFingerJoint13y_joint", 0.0, 1.57, 0.15),
    ("RightFingerJoint21x_joint", -0.5, 0.4, 0.0),
    ("RightFingerJoint21y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint22y_joint", 0.0, 1.57, 0.25),
    ("RightFingerJoint23y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint31x_joint", -0.6, 0.3, 0.0),
    ("RightFingerJoint31y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint32y_joint", 0.0, 1.57, 0.25),
    ("RightFingerJoint33y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint40y_joint", 0.0, 0.2, 0.02),
    ("RightFingerJoint41x_joint", -0.7, 0.3, 0.0),
    ("RightFingerJoint41y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint42y_joint", 0.0, 1.57, 0.25),
    ("RightFingerJoint43y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint50y_joint", 0.0, 0.2, 0.02),
    ("RightFingerJoint51x_joint", -0.8, 0.5, 0.0),
    ("RightFingerJoint51y_joint", 0.0, 1.57, 0.2),
    ("RightFingerJoint52y_joint", 0.0, 1.57, 0.25),
    ("RightFingerJoint53y_joint", 0.0, 1.57, 0.2),
)

#: The 24 joint names of the KIT/MMM hand model: wrist, then thumb (1) to little finger (5).
JOINT_NAMES: tuple[str, ...] = tuple(row[0] for row in _JOINT_TABLE)
#: Rough lower and upper joint limits of a human hand (radians), aligned with :data:`JOINT_NAMES`.
JOINT_LOWER = np.array([row[1] for row in _JOINT_TABLE], dtype=np.float64)
JOINT_UPPER = np.array([row[2] for row in _JOINT_TABLE], dtype=np.float64)
#: A relaxed, slightly flexed open hand (radians).
REST_POSE = np.array([row[3] for row in _JOINT_TABLE], dtype=np.float64)

# Generator settings (radians, or fractions of the motion's duration).
_EDGE_SCALE = 0.1        # std of each taxonomy edge's pose offset, as a fraction of the joint's range
_REST_JITTER = 0.03      # std of the per-motion change of the resting pose
_GOAL_JITTER = 0.03      # std of the per-motion change of the grasp pose (built-in data only)
_NOISE = 1e-3            # std of the per-sample measurement noise
_MAX_DELAY = 0.2         # largest start delay of a finger
_MIN_SPAN = 0.7          # shortest movement of a finger, as a fraction of what is left after its delay
_WARP = (0.8, 1.25)      # range of a finger's time-warp exponent
_SAMPLES = (30, 40)      # samples per motion (both included)

_FINGER = re.compile(r"^(?:Right|Left)?FingerJoint(\d)")


def joint_groups(joint_names: Sequence[str]) -> np.ndarray:
    """Group label of each joint for the per-finger timing: ``0`` for the wrist (``RW*``), the finger
    number 1-5 for ``RightFingerJoint<finger>...``, and a group of its own for any other name."""
    labels, other = [], 6
    for name in joint_names:
        match = _FINGER.match(name)
        if match:
            labels.append(int(match.group(1)))
        elif name.startswith(("RW", "LW")):
            labels.append(0)
        else:
            labels.append(other)
            other += 1
    return np.asarray(labels, dtype=np.intp)


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` on ``tau`` in [0, 1]."""
    return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)


def _group_profiles(n_samples: int, n_groups: int, rng: np.random.Generator) -> np.ndarray:
    """``[n_samples, n_groups]`` progress from 0 to 1 of each group: a delayed, stretched and warped
    minimum-jerk profile, so that the wrist and the fingers are not all in phase."""
    tau = np.linspace(0.0, 1.0, n_samples)[:, None]
    delay = rng.uniform(0.0, _MAX_DELAY, n_groups)
    span = (1.0 - delay) * rng.uniform(_MIN_SPAN, 1.0, n_groups)
    warp = rng.uniform(*_WARP, n_groups)
    local = np.clip((tau - delay) / span, 0.0, 1.0) ** warp
    return minimum_jerk(local)


def reach_to_grasp(rest: np.ndarray, goal: np.ndarray, groups: np.ndarray, n_samples: int,
                   rng: np.random.Generator, noise: float = _NOISE) -> np.ndarray:
    """One motion ``[n_samples, Dy]`` from ``rest`` to ``goal`` (paper Sec. V: rest to grasp).

    Each joint group (see :func:`joint_groups`) follows its own minimum-jerk progress profile; Gaussian
    noise of std ``noise`` is added to every sample.
    """
    unique, group_index = np.unique(groups, return_inverse=True)
    progress = _group_profiles(n_samples, len(unique), rng)[:, group_index]
    motion = rest + progress * (goal - rest)
    return motion + noise * rng.standard_normal(motion.shape)


def make_motions(rests_goals: Sequence[tuple[np.ndarray, np.ndarray]], groups: np.ndarray,
                 rng: np.random.Generator, lower: np.ndarray | None = None,
                 upper: np.ndarray | None = None) -> list[np.ndarray]:
    """Motions for a list of (rest, goal) poses, 30 to 40 samples each, clipped to [lower, upper]
    when limits are given (docs/math.md Sec. 7)."""
    motions = []
    for rest, goal in rests_goals:
        n_samples = int(rng.integers(_SAMPLES[0], _SAMPLES[1] + 1))
        motion = reach_to_grasp(rest, goal, groups, n_samples, rng)
        motions.append(motion if lower is None else np.clip(motion, lower, upper))
    return motions


def jitter_rest(rest: np.ndarray, rng: np.random.Generator, lower=None, upper=None) -> np.ndarray:
    """The resting pose with a small per-motion change (std 0.03 rad), clipped when limits are given."""
    pose = rest + _REST_JITTER * rng.standard_normal(rest.shape)
    return pose if lower is None else np.clip(pose, lower, upper)


def _edge_offsets(taxonomy: Taxonomy, scale: np.ndarray, rng: np.random.Generator) -> dict[tuple[str, str], np.ndarray]:
    """A random pose offset per edge (per-joint std about ``scale``), orthogonal to the offsets of the
    edge's ancestors and of its earlier siblings (Gram-Schmidt by QR): without the cross terms of
    random directions, pose distances grow steadily with the number of edges between two leaves."""
    dim = len(scale)
    depth = {node: len(taxonomy.path_from_root(node)) for node in taxonomy.nodes}
    offsets: dict[tuple[str, str], np.ndarray] = {}
    for parent, child in sorted(taxonomy.edges, key=lambda edge: depth[edge[1]]):
        path = taxonomy.path_from_root(parent)
        others = [offsets[e] for e in zip(path[:-1], path[1:])]
        others += [offsets[(parent, c)] for c in taxonomy.children(parent) if (parent, c) in offsets]
        v = scale * rng.standard_normal(dim)
        if others:
            basis, _ = np.linalg.qr(np.array(others[-(dim - 1):]).T)
            v -= basis @ (basis.T @ v)
        offsets[parent, child] = v * (np.linalg.norm(scale) / np.linalg.norm(v))
    return offsets


def leaf_poses(taxonomy: Taxonomy, leaves: Sequence[str], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Grasp poses that reflect the tree: the middle of the joint ranges (a half-closed hand, the part
    all grasps share) plus the offsets (:func:`_edge_offsets`) of every edge on the root-to-leaf path,
    clipped to the joint limits. Leaves that share a long path share most offsets, so nearby leaves
    have nearby poses."""
    offsets = _edge_offsets(taxonomy, _EDGE_SCALE * (JOINT_UPPER - JOINT_LOWER), rng)
    poses = {}
    for leaf in leaves:
        path = taxonomy.path_from_root(leaf)
        total = sum(offsets[edge] for edge in zip(path[:-1], path[1:]))
        poses[leaf] = np.clip(0.5 * (JOINT_LOWER + JOINT_UPPER) + total, JOINT_LOWER, JOINT_UPPER)
    return poses


def check_count(value, name: str) -> int:
    """``value`` as an int (a positive integer), else :class:`GPHDMError` naming ``name``."""
    return integer(value, name, 1)


def check_seed(seed) -> int:
    """``seed`` as an int (a non-negative integer), else :class:`GPHDMError`."""
    return integer(seed, "seed")


def hand_grasp_taxonomy() -> Taxonomy:
    """The hand-grasp tree of Stival et al. (2019) used in the paper (Sec. V), root ``'root'``: the
    project's own edge table :data:`HAND_GRASP_EDGES`."""
    return Taxonomy(HAND_GRASP_EDGES, source="hand-grasp taxonomy")


def hand_grasps(seed: int = 0, reverse: bool = False, per_grasp: int = 2) -> Dataset:
    """The built-in dataset (docs/math.md Sec. 7, paper Sec. V): ``per_grasp`` reach-to-grasp motions for each
    of the 19 grasp types with data (all leaves of :func:`hand_grasp_taxonomy` but ``TS``), 30 to 40
    samples each (about 1,300 points for ``per_grasp=2``), 24 joints of the KIT/MMM hand, radians.

    Every motion starts at the taxonomy root (the resting pose) and ends at its grasp's leaf. The data
    are raw (not centered). ``reverse=True`` adds each motion reversed (grasp back to rest, Sec. V-B).
    Same ``seed``, same data (:class:`numpy.random.Generator`, no files).
    """
    seed, per_grasp = check_seed(seed), check_count(per_grasp, "per_grasp")
    rng = np.random.default_rng(seed)
    taxonomy = hand_grasp_taxonomy()
    grasps = [leaf for leaf in taxonomy.leaves if leaf not in _NO_DATA]
    poses = leaf_poses(taxonomy, grasps, rng)
    ends = [leaf for leaf in grasps for _ in range(per_grasp)]
    pairs = [(jitter_rest(REST_POSE, rng, JOINT_LOWER, JOINT_UPPER),
              poses[leaf] + _GOAL_JITTER * rng.standard_normal(len(JOINT_NAMES))) for leaf in ends]
    motions = make_motions(pairs, joint_groups(JOINT_NAMES), rng, JOINT_LOWER, JOINT_UPPER)
    dataset = Dataset(motions, [taxonomy.root] * len(ends), ends, taxonomy, list(JOINT_NAMES),
                      name=f"hand_grasps(seed={seed})", sources=[f"motion {i} ({e})" for i, e in enumerate(ends)])
    return dataset.with_reversed() if reverse else dataset
