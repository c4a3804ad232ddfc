"""Users' own datasets: a folder of CSV files or one ``.npz`` bundle (docs/math.md Sec. 7), and the CLI's sources.

Folder layout::

    taxonomy.csv      columns parent,child (optional weight): the tree's edges
    labels.csv        columns file,end_node and optionally start_node (default: the taxonomy root);
                      file is the trajectory's path relative to the folder
    <file>.csv        one per trajectory: a header of joint names, then one row per sample

Rows are counted as in a spreadsheet (header = row 1). Columns may come in any order in each trajectory
file; they are reordered to the first file's order.

``.npz`` bundle keys (always read with ``allow_pickle=False``; strings are unicode arrays):

============================ ===================================================================
``taxonomy_parent``, ``taxonomy_child``  [E] unicode: the edges
``taxonomy_weight``          [E] float64, optional (default 1)
``joint_names``              [Dy] unicode
``data``                     [N, Dy] float64: all samples, trajectories concatenated in order
``lengths``                  [M] int64: samples per trajectory (sum N)
``end_nodes``                [M] unicode
``start_nodes``              [M] unicode, optional (default: the taxonomy root)
``name``                     0-d unicode, optional
============================ ===================================================================

Every error is a :class:`GPHDMError` naming the file, and where it applies the row, the column or key.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from gphdm.datasets.dataset import Dataset
from gphdm.errors import GPHDMError
from gphdm.taxonomy import Taxonomy, read_csv_rows

__all__ = ["load", "save", "read_npz", "require_keys", "string_array", "float_matrix"]

TAXONOMY_FILE = "taxonomy.csv"
LABELS_FILE = "labels.csv"
_BUNDLE_KEYS = ("taxonomy_parent", "taxonomy_child", "joint_names", "data", "lengths", "end_nodes")


# ---------------------------------------------------------------------- public entry points
def load(path: str | Path) -> Dataset:
    """A dataset from a folder (``taxonomy.csv``, ``labels.csv``, one CSV per trajectory) or an ``.npz``
    bundle (keys in this module's docstring), docs/math.md Sec. 7. Raises :class:`GPHDMError` naming the file,
    the row and what is wrong."""
    path = Path(path)
    if path.is_dir():
        return _load_folder(path)
    if path.is_file():
        if path.suffix.lower() == ".csv":
            raise GPHDMError(f"{path}: a dataset is a folder (with {TAXONOMY_FILE} and {LABELS_FILE}) "
                             "or an .npz bundle, not a single CSV file")
        return _load_npz(path)
    raise GPHDMError(f"{path}: no such dataset folder or .npz file")


def save(dataset: Dataset, path: str | Path) -> Path:
    """Write ``dataset`` to ``path``: an ``.npz`` bundle when it ends in ``.npz``, else a folder (created
    if needed; files ``taxonomy.csv``, ``labels.csv``, ``trajectory_0000.csv``, ...). Values are written
    exactly (shortest round-trip decimal), so :func:`load` gives back identical data. Returns ``path``."""
    if not isinstance(dataset, Dataset):
        raise GPHDMError(f"save() needs a gphdm.datasets.Dataset, got {type(dataset).__name__}")
    path = Path(path)
    if path.suffix.lower() == ".npz":
        _save_npz(dataset, path)
    else:
        _save_folder(dataset, path)
    return path


# ---------------------------------------------------------------------- folder
def _load_folder(folder: Path) -> Dataset:
    if not any(folder.iterdir()):
        raise GPHDMError(f"{folder}: empty folder (a dataset folder holds {TAXONOMY_FILE}, {LABELS_FILE} "
                         "and one CSV per trajectory)")
    for name in (TAXONOMY_FILE, LABELS_FILE):
        if not (folder / name).is_file():
            raise GPHDMError(f"{folder / name}: missing (a dataset folder holds {TAXONOMY_FILE}, {LABELS_FILE} "
                             "and one CSV per trajectory)")
    taxonomy = Taxonomy.from_csv(folder / TAXONOMY_FILE)
    labels = _read_labels(folder / LABELS_FILE, taxonomy)
    joints, first, trajectories = None, None, []
    for row_no, file, _, _ in labels:
        path = folder / file
        if not path.is_file():
            raise GPHDMError(f"{path}: no such trajectory file (listed in {folder / LABELS_FILE} row {row_no})")
        names, values = read_trajectory(path)
        if joints is None:
            joints, first = names, path
        trajectories.append(_align_columns(names, values, joints, path, first))
    return Dataset(trajectories, [s for _, _, s, _ in labels], [e for _, _, _, e in labels], taxonomy, joints,
                   name=folder.name, sources=[str(folder / f) for _, f, _, _ in labels])


def _read_labels(path: Path, taxonomy: Taxonomy) -> list[tuple[int, str, str, str]]:
    """``(row, file, start_node, end_node)`` of each labels row, nodes checked against the taxonomy."""
    rows = read_csv_rows(path)
    if not rows:
        raise GPHDMError(f"{path}: empty file (expected a header file,end_node[,start_node] "
                         "and one row per trajectory)")
    header = [cell.strip().lower() for cell in rows[0][1]]
    missing = [c for c in ("file", "end_node") if c not in header]
    if missing:
        raise GPHDMError(f"{path} row 1: missing column(s) {', '.join(missing)} "
                         f"(found {','.join(header) or 'nothing'}; expected file,end_node[,start_node])")
    if len(rows) == 1:
        raise GPHDMError(f"{path}: no trajectories listed (only the header row)")
    col = {name: header.index(name) for name in ("file", "end_node", "start_node") if name in header}
    labels = []
    seen: dict[str, int] = {}
    for row_no, cells in rows[1:]:
        loc = f"{path} row {row_no}"
        if len(cells) != len(header):
            raise GPHDMError(f"{loc}: {len(cells)} cells, the header has {len(header)} ({','.join(header)})")
        file, end = cells[col["file"]].strip(), cells[col["end_node"]].strip()
        start = cells[col["start_node"]].strip() if "start_node" in col else ""
        if not file:
            raise GPHDMError(f"{loc} column file: empty file name")
        key = Path(file).as_posix()
        if key in seen:
            raise GPHDMError(f"{loc} column file: {file!r} is listed twice (rows {seen[key]} and {row_no}); each "
                             "trajectory file may appear once")
        seen[key] = row_no
        start = taxonomy.check_node(start, where=f"{loc} column start_node") if start else taxonomy.root
        labels.append((row_no, file, start, taxonomy.check_node(end, where=f"{loc} column end_node")))
    return labels


def read_trajectory(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Joint names and ``[T, Dy]`` float64 values of one trajectory CSV (a header of joint names, one row per
    sample); errors name row and column."""
    path = Path(path)
    rows = read_csv_rows(path)
    if not rows:
        raise GPHDMError(f"{path}: empty file (expected a header of joint names and one row per sample)")
    header = _joint_header(rows[0][1], path)
    values = np.empty((len(rows) - 1, len(header)), dtype=np.float64)
    for k, (row_no, cells) in enumerate(rows[1:]):
        if len(cells) != len(header):
            raise GPHDMError(f"{path} row {row_no}: {len(cells)} cells, the header has {len(header)} joints "
                             "(ragged row)")
        values[k] = [_parse_value(cell, f"{path} row {row_no} column {name}") for cell, name in zip(cells, header)]
    return header, values


def _joint_header(cells: list[str], path: Path) -> list[str]:
    header = [cell.strip() for cell in cells]
    if all(_is_number(cell) for cell in header):
        raise GPHDMError(f"{path} row 1: missing header (row 1 holds numbers; the first row must name the joints)")
    for j, name in enumerate(header, start=1):
        if not name:
            raise GPHDMError(f"{path} row 1 column {j}: empty joint name")
    duplicates = sorted({name for name in header if header.count(name) > 1})
    if duplicates:
        raise GPHDMError(f"{path} row 1: duplicate joint name(s) {', '.join(duplicates)}")
    return header


def _to_float(text: str) -> float:
    """A decimal number (as Python's float() reads it, without its digit separators '_')."""
    if "_" in text:
        raise ValueError(text)
    return float(text)


def _is_number(text: str) -> bool:
    try:
        _to_float(text)
    except ValueError:
        return False
    return True


def _parse_value(cell: str, where: str) -> float:
    text = cell.strip()
    if not text:
        raise GPHDMError(f"{where}: empty cell")
    try:
        value = _to_float(text)
    except ValueError:
        raise GPHDMError(f"{where}: {text[:40]!r} is not a number") from None
    if not np.isfinite(value):
        raise GPHDMError(f"{where}: value {text[:40]!r} is not finite (NaN or infinite)")
    return value


def _align_columns(names: list[str], values: np.ndarray, joints: list[str], path: Path, first: Path) -> np.ndarray:
    """``values`` with its columns in the order of ``joints`` (the first file's), or an error when the
    joint sets differ."""
    if names == joints:
        return values
    missing, extra = [j for j in joints if j not in names], [n for n in names if n not in joints]
    if missing or extra:
        raise GPHDMError(f"{path} row 1: the joints differ from those of {first}: "
                         f"missing {', '.join(missing) or 'none'}; extra {', '.join(extra) or 'none'}")
    return values[:, [names.index(j) for j in joints]]


def _save_folder(dataset: Dataset, folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise GPHDMError(f"{folder}: exists and is not a folder (a dataset is saved as a folder or a .npz file)")
    folder.mkdir(parents=True, exist_ok=True)
    dataset.taxonomy.to_csv(folder / TAXONOMY_FILE)
    files = [f"trajectory_{i:04d}.csv" for i in range(len(dataset))]
    _write_csv(folder / LABELS_FILE, ["file", "start_node", "end_node"],
               zip(files, dataset.start_nodes, dataset.end_nodes))
    for file, trajectory in zip(files, dataset.trajectories):
        _write_csv(folder / file, dataset.joint_names,
                   ([repr(v) for v in row] for row in trajectory.tolist()))


def _write_csv(path: Path, header, rows) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)


# ---------------------------------------------------------------------- npz
def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` file, read eagerly with ``allow_pickle=False``. Any unreadable,
    truncated or foreign file raises :class:`GPHDMError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise GPHDMError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    try:
        bundle = np.load(path, allow_pickle=False)
    except Exception as exc:  # not a zip or .npy, pickled data, bad header: numpy raises many types
        raise GPHDMError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") from None
    if not isinstance(bundle, np.lib.npyio.NpzFile):
        raise GPHDMError(f"{path}: a single .npy array, not an .npz bundle of named arrays")
    try:
        with bundle:
            return {key: np.asarray(bundle[key]) for key in bundle.files}
    except Exception as exc:  # truncated or corrupt member, object arrays: zipfile/zlib/numpy errors
        raise GPHDMError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") from None


def require_keys(arrays: dict, keys, path) -> None:
    """Raise naming ``path`` and the missing keys unless every key of ``keys`` is in ``arrays``."""
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise GPHDMError(f"{path}: missing key(s) {', '.join(missing)} (found {', '.join(sorted(arrays)) or 'none'})")


def string_array(arrays: dict, key: str, path, length: int | None = None) -> list[str]:
    """The 1-D unicode array ``arrays[key]`` as a list of str (its length checked when given)."""
    value = arrays[key]
    if value.dtype.kind != "U" or value.ndim != 1:
        raise GPHDMError(f"{path}: key {key!r} must be a 1-D unicode string array, got {value.dtype} {value.shape}")
    if length is not None and len(value) != length:
        raise GPHDMError(f"{path}: key {key!r} has {len(value)} entries, expected {length}")
    return [str(v) for v in value]


def float_matrix(arrays: dict, key: str, path, columns: list[str]) -> np.ndarray:
    """The 2-D real array ``arrays[key]`` as float64, one column per name of ``columns``, all values
    finite (errors name the row and the column)."""
    value = arrays[key]
    if value.dtype.kind not in "fiu" or value.ndim != 2:
        raise GPHDMError(f"{path}: key {key!r} must be a 2-D real array, got {value.dtype} {value.shape}")
    if value.shape[1] != len(columns):
        raise GPHDMError(f"{path}: key {key!r} has {value.shape[1]} columns but there are {len(columns)} joint names")
    value = value.astype(np.float64)
    bad = np.argwhere(~np.isfinite(value))
    if len(bad):
        row, col = bad[0]
        raise GPHDMError(f"{path}: key {key!r} row {row} column {columns[col]!r} is not finite ({value[row, col]})")
    return value


def _lengths(arrays: dict, path, n_trajectories: int, n_samples: int) -> list[int]:
    value = arrays["lengths"]
    if value.dtype.kind not in "iu" or value.ndim != 1 or len(value) != n_trajectories:
        raise GPHDMError(f"{path}: key 'lengths' must be {n_trajectories} integers (one per end node), "
                         f"got {value.dtype} {value.shape}")
    if (value < 0).any():
        raise GPHDMError(f"{path}: key 'lengths' entry {int(np.argmax(value < 0))} is negative")
    if int(value.sum()) != n_samples:
        raise GPHDMError(f"{path}: key 'lengths' sums to {int(value.sum())} but 'data' has {n_samples} rows")
    return [int(v) for v in value]


def _bundle_taxonomy(arrays: dict, path) -> Taxonomy:
    parents = string_array(arrays, "taxonomy_parent", path)
    children = string_array(arrays, "taxonomy_child", path, length=len(parents))
    weights = None
    if "taxonomy_weight" in arrays:
        weights = arrays["taxonomy_weight"]
        if weights.dtype.kind not in "fiu" or weights.shape != (len(parents),):
            raise GPHDMError(f"{path}: key 'taxonomy_weight' must be {len(parents)} numbers, "
                             f"got {weights.dtype} {weights.shape}")
        weights = weights.tolist()
    where = [f"{path} taxonomy edge {i}" for i in range(len(parents))]
    return Taxonomy(list(zip(parents, children)), weights, where=where, source=str(path))


def _bundle_nodes(arrays: dict, key: str, path, taxonomy: Taxonomy, length: int | None) -> list[str]:
    nodes = string_array(arrays, key, path, length=length)
    return [taxonomy.check_node(n, where=f"{path} key {key!r} entry {i}") for i, n in enumerate(nodes)]


def _load_npz(path: Path) -> Dataset:
    arrays = read_npz(path)
    require_keys(arrays, _BUNDLE_KEYS, path)
    taxonomy = _bundle_taxonomy(arrays, path)
    joints = string_array(arrays, "joint_names", path)
    data = float_matrix(arrays, "data", path, joints)
    ends = _bundle_nodes(arrays, "end_nodes", path, taxonomy, None)
    starts = (_bundle_nodes(arrays, "start_nodes", path, taxonomy, len(ends)) if "start_nodes" in arrays
              else [taxonomy.root] * len(ends))
    lengths = _lengths(arrays, path, len(ends), len(data))
    bounds = np.cumsum([0] + lengths)
    name = str(arrays["name"]) if "name" in arrays and arrays["name"].dtype.kind == "U" else path.stem
    return Dataset([data[a:b] for a, b in zip(bounds[:-1], bounds[1:])], starts, ends, taxonomy, joints,
                   name=name, sources=[f"{path} trajectory {i}" for i in range(len(ends))])


def _save_npz(dataset: Dataset, path: Path) -> None:
    taxonomy = dataset.taxonomy
    arrays = {
        "taxonomy_parent": np.array([p for p, _ in taxonomy.edges], dtype=str),
        "taxonomy_child": np.array([c for _, c in taxonomy.edges], dtype=str),
        "taxonomy_weight": np.array(taxonomy.weights, dtype=np.float64),
        "joint_names": np.array(dataset.joint_names, dtype=str),
        "data": dataset.stacked().numpy(),
        "lengths": np.array(dataset.lengths, dtype=np.int64),
        "start_nodes": np.array(dataset.start_nodes, dtype=str),
        "end_nodes": np.array(dataset.end_nodes, dtype=str),
        "name": np.array(dataset.name, dtype=str),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:  # an open file keeps numpy from appending a second .npz suffix
        np.savez(fh, **arrays)
