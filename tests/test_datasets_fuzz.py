"""Fuzzing gphdm.datasets.load: malformed CSV folders and malformed .npz bundles either load or raise
GPHDMError, never another exception (SPEC Sec. 7: errors name the file, the row and what is wrong)."""

import io
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gphdm.datasets import Dataset, load
from gphdm.errors import GPHDMError

# GPHDM_FUZZ_EXAMPLES raises the number of examples for a longer local run.
FUZZ = settings(max_examples=int(os.environ.get("GPHDM_FUZZ_EXAMPLES", "50")), deadline=None, suppress_health_check=[HealthCheck.too_slow])

TAXONOMY = "parent,child\nr,a\nr,b\n"
LABELS = "file,end_node\nw.csv,a\n"
CELLS = st.sampled_from(["0", "1.5", "-2e-3", "nan", "NaN", "", "abc", "inf", "-inf", "1e400", " 3 ", "1_0",
                         '"4"', "0x1", "\u00e9", "a,b"])
HEADERS = st.one_of(
    st.just(["j0", "j1", "j2"]),
    st.lists(st.sampled_from(["j0", "j1", "j2", "", "1", "nan", "j0 "]), min_size=0, max_size=4),
)


def csv_text(rows) -> str:
    return "".join(",".join(row) + "\n" for row in rows)


def load_checked(path: Path):
    """load(path) must give a Dataset or raise GPHDMError; anything else fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result = load(path)
        except GPHDMError as exc:
            assert str(exc), "empty error message"
            return None
    assert isinstance(result, Dataset)
    return result


def load_folder_with(files: dict[str, str]):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "data"
        root.mkdir()
        for name, text in {"taxonomy.csv": TAXONOMY, "labels.csv": LABELS, **files}.items():
            (root / name).write_text(text, encoding="utf-8")
        return load_checked(root)


@FUZZ
@given(header=HEADERS, rows=st.lists(st.lists(CELLS, min_size=0, max_size=5), min_size=0, max_size=8),
       drop_header=st.booleans())
def test_fuzz_trajectory_csv(header, rows, drop_header):
    ds = load_folder_with({"w.csv": csv_text(rows if drop_header else [header] + rows)})
    if ds is not None:
        assert np.isfinite(ds.stacked().numpy()).all() and ds.lengths[0] >= 2


@FUZZ
@given(labels=st.lists(st.lists(st.sampled_from(["file", "end_node", "start_node", "w.csv", "a", "b", "r", "zz",
                                                 "", "missing.csv", "."]), max_size=4), max_size=4),
       taxonomy=st.lists(st.lists(st.sampled_from(["parent", "child", "id1", "id2", "weight", "r", "a", "b",
                                                   "1", "-1", "x", ""]), max_size=4), max_size=5))
def test_fuzz_labels_and_taxonomy(labels, taxonomy):
    good = csv_text([["j0"], ["1"], ["2"], ["3"]])
    load_folder_with({"labels.csv": csv_text(labels), "w.csv": good})
    load_folder_with({"taxonomy.csv": csv_text(taxonomy), "w.csv": good})


@FUZZ
@given(text=st.text(max_size=200))
def test_fuzz_arbitrary_text(text):
    load_folder_with({"w.csv": text})
    load_folder_with({"labels.csv": text, "w.csv": "j\n1\n2\n"})


def valid_bundle() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, taxonomy_parent=np.array(["r", "r"]), taxonomy_child=np.array(["a", "b"]),
             joint_names=np.array(["j0", "j1"]), data=np.arange(12.0).reshape(6, 2), lengths=np.array([2, 4]),
             end_nodes=np.array(["a", "b"]))
    return buf.getvalue()


VALID = valid_bundle()


def mutate(data: bytes, cut: int, flips: list[tuple[int, int]], insert: bytes) -> bytes:
    out = bytearray(data[:cut])
    for pos, value in flips:
        if out:
            out[pos % len(out)] = value
    return bytes(out[: len(out) // 2]) + insert + bytes(out[len(out) // 2:])


def load_bytes(content: bytes):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bundle.npz"
        path.write_bytes(content)
        return load_checked(path)


@FUZZ
@given(cut=st.integers(0, len(VALID)), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
       insert=st.binary(max_size=16))
def test_fuzz_npz_bytes(cut, flips, insert):
    load_bytes(mutate(VALID, cut, flips, insert))


@FUZZ
@given(content=st.binary(max_size=300))
def test_fuzz_random_bytes(content):
    load_bytes(content)


def test_unmutated_bundle_loads():
    """The fuzzers start from a bundle that does load (so their mutations are what fails)."""
    ds = load_bytes(VALID)
    assert ds is not None and ds.lengths == [2, 4]
