"""fetch_grasp_poses against a local file:// mirror (no network in CI): download, checksum, cache, errors."""

import shutil

import pytest

from gphdm.datasets import fetch_grasp_poses, from_grasp_poses, resolve_source
from gphdm.datasets import fetch as fetch_module
from gphdm.errors import GPHDMError

@pytest.fixture
def mirror(tmp_path, grasp_poses_npz, grasp_closure_csv):
    """A file:// folder holding the two files (copied from ../shared at test time, never into the project;
    without them the tests that use it skip, naming what is missing: conftest's fixtures)."""
    folder = tmp_path / "mirror"
    folder.mkdir()
    for source in (grasp_poses_npz, grasp_closure_csv):
        shutil.copy(source, folder / source.name)
    assert sorted(p.name for p in folder.iterdir()) == sorted(fetch_module.FILES)
    return folder


def test_fetch_downloads_checks_and_caches(mirror, tmp_path):
    home = tmp_path / "cache"
    files = fetch_grasp_poses(home, base_url=mirror.as_uri())
    assert files.poses == home / "hand_grasps" / "grasp_dataset.npz" and files.poses.read_bytes() == (
        mirror / "grasp_dataset.npz").read_bytes()
    ds = from_grasp_poses(*files, per_grasp=1)
    assert len(ds) > 0 and ds.dim > 0
    # cached: a second call reads no URL at all
    again = fetch_grasp_poses(home, base_url=(tmp_path / "nowhere").as_uri())
    assert again == files


def test_fetch_refuses_a_file_with_the_wrong_checksum(mirror, tmp_path):
    (mirror / "hand_grasps_closure.csv").write_text("parent,child\nroot,La\n")
    with pytest.raises(GPHDMError, match="SHA-256 does not match"):
        fetch_grasp_poses(tmp_path / "cache", base_url=mirror.as_uri())
    assert not (tmp_path / "cache" / "hand_grasps" / "hand_grasps_closure.csv").exists()


def test_fetch_offline_is_one_clear_line(tmp_path):
    with pytest.raises(GPHDMError, match="could not download .* network connection") as info:
        fetch_grasp_poses(tmp_path / "cache", base_url=(tmp_path / "missing").as_uri())
    assert "\n" not in str(info.value)


def test_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("GPHDM_DATA", str(tmp_path / "d"))
    assert fetch_module.cache_folder() == tmp_path / "d"
    monkeypatch.delenv("GPHDM_DATA")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert fetch_module.cache_folder() == tmp_path / "x" / "gphdm"


def test_data_source_poses_uses_the_fetched_files(mirror, tmp_path, monkeypatch, grasp_poses_npz, grasp_closure_csv):
    monkeypatch.setenv("GPHDM_DATA", str(tmp_path / "cache"))
    monkeypatch.setenv("GPHDM_GRASP_POSES_URL", mirror.as_uri())
    ds = resolve_source("poses")
    assert len(ds) == len(from_grasp_poses(grasp_poses_npz, grasp_closure_csv))
