"""The command line's ``--data SOURCE``: the built-in data, recorded poses, or a user's dataset."""

from __future__ import annotations

from pathlib import Path

from gphdm.datasets.dataset import Dataset
from gphdm.datasets.fetch import fetch_grasp_poses
from gphdm.datasets.hand_grasps import hand_grasps
from gphdm.datasets.io import load
from gphdm.datasets.poses import from_grasp_poses
from gphdm.errors import GPHDMError


def resolve_source(spec) -> Dataset:
    """The CLI's ``--data SOURCE`` (the public surface in README.md): ``"builtin"`` -> :func:`hand_grasps`,
    ``"poses:NPZ,CSV"`` -> :func:`from_grasp_poses`, ``"poses"`` -> the same on the files of
    :func:`gphdm.datasets.fetch_grasp_poses` (downloaded once), otherwise :func:`load` of a folder or ``.npz``."""
    text = str(spec).strip()
    if text == "builtin":
        return hand_grasps()
    if text == "poses":
        return from_grasp_poses(*fetch_grasp_poses())
    if text.startswith("poses:"):
        parts = [p.strip() for p in text[len("poses:"):].split(",")]
        if len(parts) != 2 or not all(parts):
            raise GPHDMError(f"data source {text!r}: expected poses:NPZ,CSV (a pose .npz and a taxonomy .csv)")
        return from_grasp_poses(*parts)
    if not text or not Path(text).exists():
        raise GPHDMError(f"data source {text!r}: not 'builtin', not 'poses:NPZ,CSV' and no such dataset "
                         "folder or .npz file")
    return load(text)
