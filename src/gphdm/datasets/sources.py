"""The command line's ``--data SOURCE``: the built-in data, recorded poses, or a user's dataset."""

from __future__ import annotations

from pathlib import Path

from gphdm.datasets.dataset import Dataset
from gphdm.datasets.fetch import fetch_grasp_poses
from gphdm.datasets.hand_grasps import hand_grasps
from gphdm.datasets.io import load
from gphdm.datasets.poses import from_grasp_poses, preshaped_from_grasp_poses
from gphdm.errors import GPHDMError


def resolve_source(spec) -> Dataset:
    """The CLI's ``--data SOURCE`` (the public surface in README.md): ``"builtin"`` -> :func:`hand_grasps`,
    ``"poses:NPZ,CSV"`` -> :func:`from_grasp_poses`, ``"poses"`` -> the same on the files of
    :func:`gphdm.datasets.fetch_grasp_poses` (downloaded once), ``"preshaped:NPZ,CSV"`` and ``"preshaped"``
    -> :func:`preshaped_from_grasp_poses` the same way, otherwise :func:`load` of a folder or ``.npz``."""
    text = str(spec).strip()
    if text == "builtin":
        return hand_grasps()
    for kind, make in (("poses", from_grasp_poses), ("preshaped", preshaped_from_grasp_poses)):
        if text == kind:
            return make(*fetch_grasp_poses())
        if text.startswith(kind + ":"):
            parts = [p.strip() for p in text[len(kind) + 1:].split(",")]
            if len(parts) != 2 or not all(parts):
                raise GPHDMError(f"data source {text!r}: expected {kind}:NPZ,CSV (a pose .npz and a taxonomy .csv)")
            return make(*parts)
    if not text or not Path(text).exists():
        raise GPHDMError(f"data source {text!r}: not 'builtin' nor any of 'poses', 'poses:NPZ,CSV', 'preshaped', "
                         "'preshaped:NPZ,CSV', and no such dataset folder or .npz file")
    return load(text)
