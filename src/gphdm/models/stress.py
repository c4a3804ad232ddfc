"""The taxonomy stress loss over the anchored start and end points (paper Eq. (23), Sec. III-D, docs/math.md Sec. 4).

stress(X) = mean over anchored pairs i < j of (d_G(c_i, c_j) - d(x_i, x_j))^2, with d_G the taxonomy's
shortest-path distances (optionally rescaled so that the largest equals ``graph_radius``).
"""

from __future__ import annotations

import numpy as np
import torch

from gphdm.manifolds import Euclidean, Lorentz, Manifold
from gphdm.models import _fused_stress

#: Use the one-pass numba loop for the stress on the CPU (False: the torch path, the reference, everywhere).
FUSED = True


def anchors(lengths: list[int], start_nodes: list[str], end_nodes: list[str]):
    """Indices (into the stacked latents) and nodes of each trajectory's start and end points.

    A one-sample trajectory (a static pose) contributes one anchored point, its only sample.
    """
    index, nodes = [], []
    offset = 0
    for T, s, e in zip(lengths, start_nodes, end_nodes):
        index.append(offset)
        nodes.append(s)
        if T > 1:
            index.append(offset + T - 1)
            nodes.append(e)
        offset += T
    return np.asarray(index, dtype=np.int64), nodes


def graph_distance_matrix(taxonomy, nodes: list[str], graph_radius: float | None) -> np.ndarray:
    """Taxonomy distances between the given nodes, rescaled so that the taxonomy's largest is graph_radius."""
    D = np.asarray(taxonomy.distances(nodes, nodes), dtype=np.float64)
    if graph_radius is not None:
        D = D * (float(graph_radius) / float(taxonomy.max_distance))
    return D


def stress_terms(manifold: Manifold, X: torch.Tensor, graph_dist: torch.Tensor) -> torch.Tensor:
    """(d_G - d_latent)^2 for every pair i < j of the rows of X [P, A] (a vector of P(P-1)/2 terms)."""
    d = manifold.dist(X, X)
    iu = torch.triu_indices(X.shape[0], X.shape[0], offset=1, device=X.device)
    return (graph_dist[iu[0], iu[1]] - d[iu[0], iu[1]]) ** 2


def stress(manifold: Manifold, X: torch.Tensor, graph_dist: torch.Tensor) -> torch.Tensor:
    """The mean stress of the anchored points X [P, A] (differentiable in X): on the CPU in float64 by one
    pass over the pairs (:mod:`gphdm.models._fused_stress`), elsewhere by :func:`stress_terms`."""
    if FUSED and _fused_stress.usable(X) and X.shape[0] > 1 and isinstance(manifold, (Lorentz, Euclidean)):
        return _fused_stress.FusedStress.apply(X, graph_dist.to(X), isinstance(manifold, Lorentz))
    return stress_terms(manifold, X, graph_dist).mean()
