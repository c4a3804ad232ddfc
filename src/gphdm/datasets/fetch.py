"""The 94 recorded grasp poses and the grasp taxonomy, fetched on the user's request and cached.

The two files come from the GPHLVM authors' public repository (NoemieJaquier/hyperbolic-gplvms on
GitHub, at a fixed commit). That repository has no license file, so gphdm does not redistribute
them: :func:`fetch_grasp_poses` downloads them once into the user's cache folder, checks their
SHA-256, and returns their paths. Offline, or on a checksum mismatch, it raises a
:class:`~gphdm.errors.GPHDMError` that says so in one line.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import urllib.error
import urllib.request
from pathlib import Path
from typing import NamedTuple

from gphdm.errors import GPHDMError

#: The authors' repository at the commit the project was checked against.
COMMIT = "a7cff564c2c868fecf1d90c089c609fd61e226c1"
BASE_URL = f"https://raw.githubusercontent.com/NoemieJaquier/hyperbolic-gplvms/{COMMIT}/data/hand_grasps/"
#: SHA-256 of the two files (byte-identical at that commit).
FILES = {
    "grasp_dataset.npz": "baac66ecbf826f4dc24898e9c078b018f0c46e9f42e0097669183200eb903933",
    "hand_grasps_closure.csv": "df133bf048590a11e5c25ccbc6c81db89efb7caea14318d6b3a51f232f5e90ce",
}


class GraspPoseFiles(NamedTuple):
    """Paths of the recorded poses (``.npz``) and of the taxonomy's edges (``.csv``)."""

    poses: Path
    taxonomy: Path


def cache_folder(data_home=None) -> Path:
    """The cache folder: ``data_home``, else $GPHDM_DATA, else $XDG_CACHE_HOME/gphdm, else ~/.cache/gphdm."""
    if data_home is not None:
        return Path(data_home).expanduser()
    if os.environ.get("GPHDM_DATA"):
        return Path(os.environ["GPHDM_DATA"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "gphdm"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _download(url: str, target: Path, sha: str, timeout: float) -> None:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:
            data = response.read()
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", None) or exc
        raise GPHDMError(f"could not download {url} ({reason}); the recorded grasp poses need a network connection "
                         "once (or pass the files yourself: --data poses:NPZ,CSV or preshaped:NPZ,CSV)") from None
    if hashlib.sha256(data).hexdigest() != sha:
        raise GPHDMError(f"{url}: the downloaded file's SHA-256 does not match the expected {sha[:12]}... "
                         "(the file changed upstream or the download was corrupted); nothing was cached")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".part", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def fetch_grasp_poses(data_home=None, *, base_url: str | None = None, timeout: float = 30.0) -> GraspPoseFiles:
    """The recorded grasp poses and the taxonomy, downloaded on first use and cached (SHA-256 checked).

    Returns :class:`GraspPoseFiles` (``poses``, ``taxonomy``): pass them to
    :func:`gphdm.datasets.from_grasp_poses` or :func:`gphdm.datasets.static_poses`. ``base_url`` replaces
    the authors' repository (a mirror, or a ``file://`` folder).
    """
    folder = cache_folder(data_home) / "hand_grasps"
    base = base_url if base_url is not None else os.environ.get("GPHDM_GRASP_POSES_URL", BASE_URL)
    if not base.endswith("/"):
        base += "/"
    paths = {}
    for name, sha in FILES.items():
        target = folder / name
        if not (target.is_file() and _sha256(target) == sha):
            _download(base + name, target, sha, timeout)
        paths[name] = target
    return GraspPoseFiles(paths["grasp_dataset.npz"], paths["hand_grasps_closure.csv"])
