"""The taxonomy: a rooted tree of named nodes and its graph distances (docs/math.md Sec. 4 and 7).

Every trajectory of a dataset starts at a node and ends at a node of the taxonomy; the stress loss of the
model (paper Sec. III-B, Eq. (23), Sec. III-D) compares latent distances with the graph distances computed here
(shortest path lengths in the undirected tree, all edges of weight 1 unless a weight is given).

Rows of CSV files are counted as in a spreadsheet: the header is row 1, the first edge row 2.
"""

from __future__ import annotations

import csv
import difflib
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from gphdm.errors import GPHDMError

__all__ = ["Taxonomy", "depth_first_order"]

_COLUMN_SETS = (("parent", "child"), ("id1", "id2"))


class Taxonomy:
    """A rooted tree of named nodes with precomputed all-pairs graph distances.

    Build it with :meth:`from_edges`, :meth:`from_csv` or :meth:`hand_grasps`. Edges go from a parent to
    a child; every node but the root has exactly one parent. Distances are shortest path lengths in the
    undirected tree (docs/math.md Sec. 4, "Taxonomy"), computed once with :mod:`scipy.sparse.csgraph`.
    """

    def __init__(self, edges: Sequence[tuple[str, str]], weights: Sequence[float] | None = None,
                 where: Sequence[str] | None = None, source: str = "taxonomy"):
        """Validate ``edges`` (parent, child pairs) and precompute the distances.

        ``weights`` (default all 1) are positive edge lengths; ``where`` names each edge's origin for
        error messages (e.g. ``"taxonomy.csv row 3"``); ``source`` names the whole edge list.
        Raises :class:`GPHDMError` naming the offending node or edge.
        """
        edges = list(edges)
        if not edges:
            raise GPHDMError(f"{source}: the taxonomy has no edges (at least one parent,child edge needed)")
        where = list(where) if where is not None else [f"{source} edge {i}" for i in range(len(edges))]
        if len(where) != len(edges) or (weights is not None and len(weights) != len(edges)):
            raise GPHDMError(f"{source}: {len(edges)} edges but {len(where)} locations and "
                             f"{len(edges) if weights is None else len(weights)} weights")
        weights = [1.0] * len(edges) if weights is None else [_parse_weight(w, loc) for w, loc in zip(weights, where)]
        self._edges = [_check_edge(edge, loc) for edge, loc in zip(edges, where)]
        self._weights = [_check_weight(w, loc) for w, loc in zip(weights, where)]
        self.source = source
        self._nodes = _ordered_nodes(self._edges)
        self._index = {name: i for i, name in enumerate(self._nodes)}
        self._parents = _single_parents(self._edges, where)
        graph = _adjacency(self._index, self._edges, self._weights)
        self._root = _check_tree(self._nodes, graph, self._parents, source)
        self._dist = shortest_path(graph, method="D", directed=False)  # all pairs, [n, n] float64
        self._dist.setflags(write=False)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_edges(cls, edges: Iterable[Sequence], source: str = "edges") -> "Taxonomy":
        """A taxonomy from ``[(parent, child), ...]`` or ``[(parent, child, weight), ...]`` (docs/math.md Sec. 7)."""
        pairs, weights = [], []
        for i, edge in enumerate(edges):
            edge = tuple(edge) if isinstance(edge, (tuple, list)) else (edge,)
            if len(edge) not in (2, 3):
                raise GPHDMError(f"edge {i}: expected (parent, child) or (parent, child, weight), "
                                 f"got {edge!r}")
            pairs.append(edge[:2])
            weights.append(_parse_weight(edge[2], f"edge {i}") if len(edge) == 3 else 1.0)
        return cls(pairs, weights, where=[f"edge {i}" for i in range(len(pairs))], source=source)

    @classmethod
    def from_csv(cls, path: str | Path) -> "Taxonomy":
        """Read an edge table: columns ``parent,child`` or ``id1,id2`` (``hand_grasps_closure.csv``), an
        optional ``weight`` column (positive, default 1). Errors name the file, the row and the column."""
        path = Path(path)
        rows = read_csv_rows(path)
        if not rows:
            raise GPHDMError(f"{path}: empty taxonomy file (expected a header parent,child and edge rows)")
        header = [cell.strip() for cell in rows[0][1]]
        cols = _edge_columns(header, path)
        pairs, weights, where = [], [], []
        for row_no, cells in rows[1:]:
            loc = f"{path} row {row_no}"
            if len(cells) != len(header):
                raise GPHDMError(f"{loc}: {len(cells)} cells, the header has {len(header)} ({','.join(header)})")
            parent, child = (cells[cols[0]].strip(), cells[cols[1]].strip())
            for name, col in ((parent, header[cols[0]]), (child, header[cols[1]])):
                if not name:
                    raise GPHDMError(f"{loc} column {col}: empty node name")
            pairs.append((parent, child))
            weights.append(_parse_weight(cells[cols[2]], f"{loc} column weight") if len(cols) == 3 else 1.0)
            where.append(loc)
        return cls(pairs, weights, where=where, source=str(path))

    def to_csv(self, path: str | Path) -> None:
        """Write the edges as ``parent,child`` (plus ``weight`` when any weight differs from 1)."""
        weighted = any(w != 1.0 for w in self._weights)
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(["parent", "child", "weight"] if weighted else ["parent", "child"])
            for (parent, child), w in zip(self._edges, self._weights):
                writer.writerow([parent, child, repr(w)] if weighted else [parent, child])

    # ------------------------------------------------------------------ structure
    @property
    def nodes(self) -> list[str]:
        """All node names, in order of first appearance in the edge list."""
        return list(self._nodes)

    @property
    def edges(self) -> list[tuple[str, str]]:
        """The (parent, child) edges, in input order."""
        return list(self._edges)

    @property
    def weights(self) -> list[float]:
        """The edge lengths, aligned with :attr:`edges`."""
        return list(self._weights)

    def laplacian(self) -> np.ndarray:
        """The [n, n] Laplacian D - A of the undirected tree, in :attr:`nodes` order, every edge of weight 1
        (the tree's shape; the edge lengths are distances, not connection strengths)."""
        n = len(self._nodes)
        A = np.zeros((n, n))
        for parent, child in self._edges:
            A[self._index[parent], self._index[child]] = A[self._index[child], self._index[parent]] = 1.0
        return np.diag(A.sum(1)) - A

    @property
    def root(self) -> str:
        """The only node without a parent."""
        return self._root

    @property
    def leaves(self) -> list[str]:
        """Nodes without children, in :attr:`nodes` order."""
        parents = set(self._parents.values())
        return [n for n in self._nodes if n not in parents]

    def parent(self, node: str) -> str | None:
        """The parent of ``node`` (``None`` for the root)."""
        return self._parents.get(self.check_node(node, where="parent()"))

    def children(self, node: str) -> list[str]:
        """The children of ``node``, in edge order."""
        node = self.check_node(node, where="children()")
        return [c for p, c in self._edges if p == node]

    def path_from_root(self, node: str) -> list[str]:
        """The nodes from the root down to ``node`` (both included)."""
        path = [self.check_node(node, where="path_from_root()")]
        while path[-1] != self._root:
            path.append(self._parents[path[-1]])
        return path[::-1]

    def index(self, node: str) -> int:
        """Position of ``node`` in :attr:`nodes`."""
        return self._index[self.check_node(node, where="index()")]

    def check_node(self, name, where: str = "taxonomy") -> str:
        """Return ``name`` if it is a node, else raise :class:`GPHDMError` naming it, ``where`` it was
        found and a few close node names."""
        if isinstance(name, str) and name in self._index:
            return name
        close = difflib.get_close_matches(str(name), self._nodes, n=4, cutoff=0.4)
        hint = f"; close names: {', '.join(close)}" if close else f"; nodes include {', '.join(self._nodes[:6])}, ..."
        raise GPHDMError(f"{where}: unknown taxonomy node {name!r}{hint}")

    # ------------------------------------------------------------------ distances
    @property
    def max_distance(self) -> float:
        """The largest graph distance between two nodes (the tree's diameter); the model rescales
        distances so that this equals its ``graph_radius`` (the public surface in README.md)."""
        return float(self._dist.max())

    def distance(self, a: str, b: str) -> float:
        """Shortest path length between nodes ``a`` and ``b``."""
        return float(self._dist[self.index(a), self.index(b)])

    def distances(self, nodes_a: Sequence[str], nodes_b: Sequence[str] | None = None) -> np.ndarray:
        """Graph distances ``[len(nodes_a), len(nodes_b)]`` (float64); ``nodes_b`` defaults to ``nodes_a``."""
        ia = self._indices(nodes_a, "distances() nodes_a")
        ib = ia if nodes_b is None else self._indices(nodes_b, "distances() nodes_b")
        return self._dist[np.ix_(ia, ib)].astype(np.float64)

    def _indices(self, nodes: Sequence[str], where: str) -> np.ndarray:
        return np.array([self._index[self.check_node(n, where=f"{where}[{i}]")] for i, n in enumerate(nodes)],
                        dtype=np.intp)

    # ------------------------------------------------------------------ dunder
    def __contains__(self, name) -> bool:
        return isinstance(name, str) and name in self._index

    def __len__(self) -> int:
        return len(self._nodes)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Taxonomy):
            return NotImplemented
        return dict(zip(self._edges, self._weights)) == dict(zip(other._edges, other._weights))

    __hash__ = None

    def __repr__(self) -> str:
        return (f"Taxonomy({len(self._nodes)} nodes, {len(self.leaves)} leaves, root={self._root!r}, "
                f"max_distance={self.max_distance:g})")


def depth_first_order(taxonomy) -> list[str]:
    """The nodes in depth-first order from the root (siblings stay next to each other)."""
    out, stack = [], [taxonomy.root]
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(reversed(taxonomy.children(n)))
    return out


# ---------------------------------------------------------------------- validation helpers
def _check_edge(edge, where: str) -> tuple[str, str]:
    if not isinstance(edge, (tuple, list)) or len(edge) != 2:
        raise GPHDMError(f"{where}: an edge is a (parent, child) pair, got {edge!r}")
    parent, child = edge
    for name in (parent, child):
        if not isinstance(name, str) or not name.strip():
            raise GPHDMError(f"{where}: node names must be non-empty strings, got {name!r} in edge {edge!r}")
    parent, child = parent.strip(), child.strip()
    if parent == child:
        raise GPHDMError(f"{where}: edge ({parent!r}, {child!r}) is a self loop on node {parent!r}")
    return parent, child


def _parse_weight(value, where: str) -> float:
    try:
        return float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise GPHDMError(f"{where}: edge weight {value!r} is not a number") from None


def _check_weight(weight: float, where: str) -> float:
    if not (math.isfinite(weight) and weight > 0):
        raise GPHDMError(f"{where}: edge weight {weight!r} must be a positive finite number")
    return weight


def _ordered_nodes(edges: list[tuple[str, str]]) -> list[str]:
    return list(dict.fromkeys(name for edge in edges for name in edge))


def _single_parents(edges: list[tuple[str, str]], where: list[str]) -> dict[str, str]:
    parents: dict[str, str] = {}
    seen: dict[tuple[str, str], str] = {}
    for (parent, child), loc in zip(edges, where):
        if (parent, child) in seen:
            raise GPHDMError(f"{loc}: edge ({parent!r}, {child!r}) is listed twice (also {seen[parent, child]})")
        seen[parent, child] = loc
        if child in parents:
            raise GPHDMError(f"{loc}: node {child!r} has two parents, {parents[child]!r} and {parent!r} "
                             "(a taxonomy is a tree)")
        parents[child] = parent
    return parents


def _adjacency(index: dict[str, int], edges: list[tuple[str, str]], weights: list[float]) -> csr_matrix:
    """The sparse [n, n] parent -> child matrix of edge lengths."""
    n = len(index)
    rows = [index[p] for p, _ in edges]
    cols = [index[c] for _, c in edges]
    return coo_matrix((weights, (rows, cols)), shape=(n, n)).tocsr()


def _check_tree(nodes: list[str], graph: csr_matrix, parents: dict[str, str], source: str) -> str:
    """Return the root; raise on cycles and on disconnected graphs, naming nodes."""
    n_comp, labels = connected_components(graph, directed=False)
    roots = [name for name in nodes if name not in parents]
    for comp in range(n_comp):
        members = [nodes[i] for i in np.flatnonzero(labels == comp)]
        if not any(name in members for name in roots):  # one parent each and no root: a cycle
            cycle = _cycle_through(members[0], parents)
            raise GPHDMError(f"{source}: the edges form a cycle through nodes {' -> '.join(cycle)}")
    if n_comp > 1:
        groups = [[nodes[i] for i in np.flatnonzero(labels == c)] for c in range(n_comp)]
        detail = "; ".join(f"{{{', '.join(g[:4])}{', ...' if len(g) > 4 else ''}}}" for g in groups)
        raise GPHDMError(f"{source}: the taxonomy is disconnected ({n_comp} parts with roots "
                         f"{', '.join(map(repr, roots))}): {detail}")
    return roots[0]


def _cycle_through(start: str, parents: dict[str, str]) -> list[str]:
    """Follow parent links from ``start`` until a node repeats; return the cycle (for error messages)."""
    order = [start]
    while parents[order[-1]] not in order:
        order.append(parents[order[-1]])
    first = order.index(parents[order[-1]])
    cycle = order[first:][::-1]
    return cycle + [cycle[0]]


def _edge_columns(header: list[str], path: Path) -> tuple[int, ...]:
    lower = [h.lower() for h in header]
    for names in _COLUMN_SETS:
        if all(name in lower for name in names):
            cols = tuple(lower.index(name) for name in names)
            return cols + ((lower.index("weight"),) if "weight" in lower else ())
    raise GPHDMError(f"{path} row 1: missing columns: expected parent,child (or id1,id2[,weight]), "
                     f"found {','.join(header) or 'nothing'}")


def read_csv_rows(path: Path) -> list[tuple[int, list[str]]]:
    """Read a CSV file as (row number, cells), skipping blank rows; rows are CSV records counted from 1
    (the header). Shared with :mod:`gphdm.datasets.io`. Errors name the file."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            return [(i, cells) for i, cells in enumerate(csv.reader(fh), start=1) if any(c.strip() for c in cells)]
    except FileNotFoundError:
        raise GPHDMError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise GPHDMError(f"{path}: is a folder, expected a CSV file") from None
    except UnicodeDecodeError as exc:
        raise GPHDMError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except (csv.Error, OSError) as exc:
        raise GPHDMError(f"{path}: cannot read CSV ({exc})") from None
