"""Labeled trajectories: the input of every model (docs/math.md Sec. 4 "Taxonomy" and Sec. 7).

A :class:`Dataset` holds raw (not centered) joint trajectories, each anchored at a start node and an end
node of its :class:`~gphdm.taxonomy.Taxonomy`. The models center the data themselves (``.mean``,
``.centered()``, paper Sec. V preprocessing step 4).
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
import torch

from gphdm.errors import GPHDMError
from gphdm.taxonomy import Taxonomy

__all__ = ["Dataset", "ShortTrajectoryWarning", "JERK_MIN_LENGTH"]

#: Trajectories shorter than this have no mean squared jerk (docs/math.md Sec. 6); the constructor warns.
JERK_MIN_LENGTH = 5


class ShortTrajectoryWarning(UserWarning):
    """A trajectory with 2 to 4 samples: allowed, but its jerk (third differences) is undefined."""


class Dataset:
    """Trajectories ``[T_i, Dy]`` (torch float64) with their start and end taxonomy nodes.

    Arguments: ``trajectories`` (arrays or tensors, 2-D, real, finite), ``start_nodes`` (``None``: the
    taxonomy root for all) and ``end_nodes`` (one node each), ``taxonomy``, ``joint_names`` (``Dy``
    distinct strings), ``name``, ``min_length`` (fewest samples a trajectory may have, default 2; static
    poses need 1) and ``sources`` (one label per trajectory for error messages, e.g. its file).

    Raises :class:`GPHDMError` naming the trajectory (its source) and, for bad values, the row and the
    joint; warns (:class:`ShortTrajectoryWarning`) for trajectories of 2 to 4 samples.
    """

    def __init__(self, trajectories: Sequence, start_nodes: Sequence[str] | None, end_nodes: Sequence[str],
                 taxonomy: Taxonomy, joint_names: Sequence[str], name: str = "dataset", min_length: int = 2,
                 sources: Sequence[str] | None = None):
        if not isinstance(taxonomy, Taxonomy):
            raise GPHDMError(f"{name}: taxonomy must be a gphdm.taxonomy.Taxonomy, got {type(taxonomy).__name__}")
        if isinstance(min_length, bool) or not isinstance(min_length, (int, np.integer)) or min_length < 1:
            raise GPHDMError(f"{name}: min_length must be an integer >= 1, got {min_length!r}")
        trajectories = list(trajectories)
        if not trajectories:
            raise GPHDMError(f"{name}: the dataset has no trajectories")
        n = len(trajectories)
        self.sources = _labels(sources, n, "sources", name, default=[f"trajectory {i}" for i in range(n)])
        self.joint_names = _joint_names(joint_names, name)
        self.trajectories = [_as_trajectory(t, src, self.joint_names, int(min_length))
                             for t, src in zip(trajectories, self.sources)]
        self.taxonomy = taxonomy
        start_nodes = [taxonomy.root] * n if start_nodes is None else start_nodes
        self.start_nodes = _nodes(start_nodes, taxonomy, self.sources, "start_node", name)
        self.end_nodes = _nodes(end_nodes, taxonomy, self.sources, "end_node", name)
        self.name = str(name)
        self.min_length = int(min_length)
        _warn_short(self.lengths, self.sources)

    # ------------------------------------------------------------------ sizes
    @property
    def lengths(self) -> list[int]:
        """Number of samples ``T_i`` of each trajectory."""
        return [int(t.shape[0]) for t in self.trajectories]

    @property
    def n_points(self) -> int:
        """Total number of samples ``N``."""
        return sum(self.lengths)

    @property
    def dim(self) -> int:
        """Number of joints ``Dy``."""
        return len(self.joint_names)

    def __len__(self) -> int:
        return len(self.trajectories)

    # ------------------------------------------------------------------ data views
    def stacked(self) -> torch.Tensor:
        """All samples ``[N, Dy]``, trajectories concatenated in order."""
        return torch.cat(self.trajectories, dim=0)

    @property
    def mean(self) -> torch.Tensor:
        """Mean ``[Dy]`` of all samples (what the models subtract, paper Sec. V step 4)."""
        return self.stacked().mean(dim=0)

    def centered(self) -> list[torch.Tensor]:
        """The trajectories minus :attr:`mean`."""
        mean = self.mean
        return [t - mean for t in self.trajectories]

    # ------------------------------------------------------------------ derived datasets
    def with_reversed(self) -> "Dataset":
        """A new dataset with every motion followed by its reversed copy (end to start, start and end
        nodes swapped), as the paper's augmented training set (Sec. V-B)."""
        return self._derive(
            self.trajectories + [torch.flip(t, dims=[0]) for t in self.trajectories],
            self.start_nodes + self.end_nodes, self.end_nodes + self.start_nodes,
            self.sources + [f"{s} (reversed)" for s in self.sources], f"{self.name}+reversed")

    def subset(self, indices: Sequence[int]) -> "Dataset":
        """A new dataset with the trajectories at ``indices`` (in that order)."""
        picked = [self._check_index(i) for i in indices]
        if not picked:
            raise GPHDMError(f"{self.name}: subset() needs at least one index")
        return self._derive([self.trajectories[i] for i in picked], [self.start_nodes[i] for i in picked],
                            [self.end_nodes[i] for i in picked], [self.sources[i] for i in picked],
                            f"{self.name}[subset]")

    def _check_index(self, i) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not -len(self) <= i < len(self):
            raise GPHDMError(f"{self.name}: subset index {i!r} is not an integer in [0, {len(self)})")
        return int(i) % len(self)

    def _derive(self, trajectories, starts, ends, sources, name) -> "Dataset":
        with warnings.catch_warnings():  # the parent already warned about its short trajectories
            warnings.simplefilter("ignore", ShortTrajectoryWarning)
            return Dataset(trajectories, starts, ends, self.taxonomy, self.joint_names, name=name,
                           min_length=self.min_length, sources=sources)

    def __repr__(self) -> str:
        lengths = self.lengths
        return (f"Dataset({self.name!r}: {len(self)} trajectories, {self.n_points} points, Dy={self.dim}, "
                f"lengths {min(lengths)}..{max(lengths)}, {len(set(self.end_nodes))} end nodes, "
                f"taxonomy of {len(self.taxonomy)} nodes)")


# ---------------------------------------------------------------------- validation helpers
def _labels(values, n: int, what: str, name: str, default: list[str]) -> list[str]:
    if values is None:
        return default
    values = list(values)
    if len(values) != n:
        raise GPHDMError(f"{name}: {len(values)} {what} for {n} trajectories")
    return [str(v) for v in values]


def _joint_names(joint_names, name: str) -> list[str]:
    names = list(joint_names)
    for i, joint in enumerate(names):
        if not isinstance(joint, str) or not joint.strip():
            raise GPHDMError(f"{name}: joint name {i} must be a non-empty string, got {joint!r}")
    duplicates = sorted({j for j in names if names.count(j) > 1})
    if duplicates:
        raise GPHDMError(f"{name}: duplicate joint names {', '.join(duplicates)}")
    if not names:
        raise GPHDMError(f"{name}: no joint names")
    return [str(j) for j in names]


def _as_trajectory(values, source: str, joint_names: list[str], min_length: int) -> torch.Tensor:
    """Check one trajectory and return it as a fresh float64 tensor."""
    try:
        array = values.detach().cpu().numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
    except (ValueError, TypeError) as exc:
        raise GPHDMError(f"{source}: not a rectangular array of numbers ({exc})") from None
    if array.dtype.kind not in "fiu":
        raise GPHDMError(f"{source}: values must be real numbers, got dtype {array.dtype}")
    if array.ndim != 2:
        raise GPHDMError(f"{source}: a trajectory is a 2-D array [samples, joints], got shape {array.shape}")
    if array.shape[1] != len(joint_names):
        raise GPHDMError(f"{source}: {array.shape[1]} columns but {len(joint_names)} joint names")
    if array.shape[0] < min_length:
        raise GPHDMError(f"{source}: {array.shape[0]} sample(s), at least {min_length} needed"
                         + (" (a motion needs 2; static poses use min_length=1)" if min_length > 1 else ""))
    array = array.astype(np.float64)
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        row, col = bad[0]
        raise GPHDMError(f"{source}: sample {row} joint {joint_names[col]!r} is not finite ({array[row, col]})")
    return torch.tensor(array, dtype=torch.float64)


def _nodes(nodes, taxonomy: Taxonomy, sources: list[str], what: str, name: str) -> list[str]:
    nodes = list(nodes)
    if len(nodes) != len(sources):
        raise GPHDMError(f"{name}: {len(nodes)} {what}s for {len(sources)} trajectories")
    return [taxonomy.check_node(node, where=f"{src} {what}") for node, src in zip(nodes, sources)]


def _warn_short(lengths: list[int], sources: list[str]) -> None:
    short = [f"{src} ({n})" for n, src in zip(lengths, sources) if 2 <= n < JERK_MIN_LENGTH]
    if short:
        warnings.warn(f"{len(short)} trajectories with fewer than {JERK_MIN_LENGTH} samples, whose jerk is "
                      f"undefined: {', '.join(short[:5])}{', ...' if len(short) > 5 else ''}",
                      ShortTrajectoryWarning, stacklevel=3)
