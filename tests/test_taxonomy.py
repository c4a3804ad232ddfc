"""Taxonomy: construction, validation, distances, CSV (SPEC Sec. 4 "Taxonomy", Sec. 7)."""

from pathlib import Path

import numpy as np
import pytest

from gphdm.datasets.hand_grasps import hand_grasp_taxonomy

from gphdm.errors import GPHDMError
from gphdm.taxonomy import Taxonomy


SMALL = [("r", "a"), ("r", "b"), ("a", "a1"), ("a", "a2"), ("b", "b1")]


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------- structure and distances
def test_small_tree_structure():
    tax = Taxonomy.from_edges(SMALL)
    assert tax.nodes == ["r", "a", "b", "a1", "a2", "b1"]
    assert tax.root == "r"
    assert tax.leaves == ["a1", "a2", "b1"]
    assert tax.edges == SMALL
    assert tax.parent("a1") == "a" and tax.parent("r") is None
    assert tax.children("a") == ["a1", "a2"]
    assert tax.path_from_root("a2") == ["r", "a", "a2"]
    assert len(tax) == 6 and "b1" in tax and "zz" not in tax


def test_laplacian_is_degree_minus_adjacency_whatever_the_edge_lengths():
    """nodes r, a, b, a1, a2, b1: degrees 2, 3, 2, 1, 1, 1; the edge lengths do not enter."""
    expected = np.array([[2, -1, -1, 0, 0, 0], [-1, 3, 0, -1, -1, 0], [-1, 0, 2, 0, 0, -1],
                         [0, -1, 0, 1, 0, 0], [0, -1, 0, 0, 1, 0], [0, 0, -1, 0, 0, 1]], dtype=float)
    np.testing.assert_array_equal(Taxonomy.from_edges(SMALL).laplacian(), expected)
    np.testing.assert_array_equal(Taxonomy(SMALL, weights=[2, 1, 3, 1, 5]).laplacian(), expected)


def test_small_tree_distances():
    tax = Taxonomy.from_edges(SMALL)
    assert tax.distance("a1", "a2") == 2.0
    assert tax.distance("a1", "b1") == 4.0
    assert tax.distance("r", "r") == 0.0
    assert tax.max_distance == 4.0
    d = tax.distances(["a1", "b1", "r"], ["a2", "b"])
    assert d.dtype == np.float64 and d.shape == (3, 2)
    np.testing.assert_array_equal(d, [[2, 3], [4, 1], [2, 1]])
    full = tax.distances(tax.nodes)
    np.testing.assert_array_equal(full, full.T)
    assert all(full[i, j] == tax.distance(a, b) for i, a in enumerate(tax.nodes) for j, b in enumerate(tax.nodes))


def test_weights_are_edge_lengths(tmp_path):
    tax = Taxonomy.from_edges([("r", "a", 2.5), ("r", "b", 1)])
    assert tax.distance("a", "b") == 3.5
    tax.to_csv(tmp_path / "t.csv")
    assert Taxonomy.from_csv(tmp_path / "t.csv") == tax
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "parent,child,weight"


def test_hand_grasp_tree():
    tax = hand_grasp_taxonomy()
    assert tax.root == "root"
    assert len(tax.leaves) == 20 and "TS" in tax.leaves
    assert len(tax.nodes) == len(tax.edges) + 1 == 39
    assert tax.distance("La", "ET") == 2 and tax.distance("La", "Qu") == 3
    assert tax.distance("root", "La") == 3 and tax.distance("PP", "TP") == 2
    assert tax.max_distance == tax.distances(tax.nodes).max()


def test_hand_grasp_table_is_the_closure_file(grasp_closure_csv):
    """The project's own edge table encodes the same tree as hand_grasps_closure.csv (id1,id2,weight)."""
    from_file = Taxonomy.from_csv(grasp_closure_csv)
    builtin = hand_grasp_taxonomy()
    assert from_file == builtin
    assert set(from_file.nodes) == set(builtin.nodes) and from_file.root == "root"
    np.testing.assert_array_equal(from_file.distances(builtin.nodes), builtin.distances(builtin.nodes))


# ---------------------------------------------------------------------- check_node
def test_check_node_names_culprit_and_close_names():
    tax = hand_grasp_taxonomy()
    assert tax.check_node("La") == "La"
    with pytest.raises(GPHDMError, match=r"labels\.csv row 7.*'Lx'.*close names.*La"):
        tax.check_node("Lx", where="labels.csv row 7")
    with pytest.raises(GPHDMError, match="'nope'"):
        tax.distance("La", "nope")
    with pytest.raises(GPHDMError, match="'bad'"):
        tax.distances(["La", "bad"])
    with pytest.raises(GPHDMError, match="'x'"):
        tax.parent("x")


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize("edges, culprit", [
    ([], "no edges"),
    ([("r", "a"), ("a", "a")], r"self loop on node 'a'"),
    ([("r", "a"), ("r", "b"), ("b", "a")], r"node 'a' has two parents"),
    ([("r", "a"), ("a", "b"), ("b", "c"), ("c", "a")], r"edge 3: node 'a' has two parents, 'r' and 'c'"),
    ([("a", "b"), ("b", "c"), ("c", "a")], r"cycle through nodes"),
    ([("a", "b"), ("b", "a")], r"cycle through nodes"),
    ([("r", "a"), ("x", "y")], r"disconnected.*'x'"),
    ([("r", "a"), ("r", "a")], r"edge \('r', 'a'\) is listed twice"),
    ([("r", "")], "non-empty strings"),
    ([("r", 3)], "non-empty strings"),
    ([("r",)], "expected"),
    (["ra"], "expected"),
    ([("r", "a", "heavy")], "'heavy' is not a number"),
    ([("r", "a", -1.0)], "positive"),
    ([("r", "a", float("nan"))], "positive"),
])
def test_bad_edges_raise_naming_culprit(edges, culprit):
    with pytest.raises(GPHDMError, match=culprit):
        Taxonomy.from_edges(edges)


def test_cycle_message_names_cycle_nodes():
    with pytest.raises(GPHDMError) as info:
        Taxonomy.from_edges([("r", "a"), ("x", "y"), ("y", "z"), ("z", "x")])
    msg = str(info.value)
    assert "cycle" in msg and all(n in msg for n in ("x", "y", "z"))


# ---------------------------------------------------------------------- CSV
def test_csv_parent_child_roundtrip(tmp_path):
    path = write(tmp_path / "tax.csv", "parent,child\nr,a\nr,b\n\na,a1\n")
    tax = Taxonomy.from_csv(path)
    assert tax.edges == [("r", "a"), ("r", "b"), ("a", "a1")]
    tax.to_csv(tmp_path / "out.csv")
    assert (tmp_path / "out.csv").read_text().splitlines() == ["parent,child", "r,a", "r,b", "a,a1"]
    assert Taxonomy.from_csv(tmp_path / "out.csv") == tax


def test_csv_column_order_and_bom(tmp_path):
    path = tmp_path / "tax.csv"
    path.write_bytes("\ufeffchild,parent\na,r\n".encode("utf-8"))
    assert Taxonomy.from_csv(path).edges == [("r", "a")]


@pytest.mark.parametrize("text, culprit", [
    ("", "empty taxonomy file"),
    ("from,to\nr,a\n", r"row 1: missing columns.*found from,to"),
    ("parent,child\nr,a\nr\n", r"row 3: 1 cells"),
    ("parent,child\nr,a\n,b\n", r"row 3 column parent: empty node name"),
    ("parent,child\nr,a\na,a\n", r"row 3: edge \('a', 'a'\) is a self loop"),
    ("parent,child\nr,a\nr,b\nb,a\n", r"row 4: node 'a' has two parents"),
    ("id1,id2,weight\nr,a,1\nr,b,x\n", r"row 3 column weight: edge weight 'x'"),
    ("id1,id2,weight\nr,a,0\n", r"row 2: edge weight 0.0 must be a positive"),
    ("parent,child\nr,a\nx,y\n", r"disconnected"),
])
def test_bad_csv_raises_naming_file_and_row(tmp_path, text, culprit):
    path = write(tmp_path / "bad_tax.csv", text)
    with pytest.raises(GPHDMError, match=culprit) as info:
        Taxonomy.from_csv(path)
    assert "bad_tax.csv" in str(info.value)


def test_missing_csv_and_folder(tmp_path):
    with pytest.raises(GPHDMError, match=r"nothere\.csv: no such file"):
        Taxonomy.from_csv(tmp_path / "nothere.csv")
    with pytest.raises(GPHDMError, match="is a folder"):
        Taxonomy.from_csv(tmp_path)


def test_non_utf8_csv(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes(b"parent,child\nr,\xe9\n")
    with pytest.raises(GPHDMError, match=r"latin\.csv: not UTF-8"):
        Taxonomy.from_csv(path)
