"""Latent initialization (paper Sec. V-A, docs/math.md Sec. 4).

1. Embed the anchored taxonomy nodes by minimizing their stress: classical MDS and a refinement
   in R^D (the Euclidean pre-fit, L-BFGS), then, for hyperbolic models, the hyperbolic stress fit
   started from Exp_mu0 of the Euclidean solution.
2. Each trajectory's start and end take their nodes' positions (plus a tiny seeded jitter that breaks
   ties between trajectories of the same class); its inner points are spaced evenly along the
   geodesic between its ends.
"""

from __future__ import annotations

import numpy as np
import torch

from gphdm.manifolds import Lorentz, Manifold
from gphdm.models.stress import stress


def _classical_mds(D: np.ndarray, dim: int) -> np.ndarray:
    n = D.shape[0]
    J = np.eye(n) - np.ones((n, n)) / n
    B = -0.5 * J @ (D**2) @ J
    w, V = np.linalg.eigh(B)
    order = np.argsort(w)[::-1][:dim]
    coords = V[:, order] * np.sqrt(np.clip(w[order], 1e-12, None))
    if coords.shape[1] < dim:
        coords = np.pad(coords, ((0, 0), (0, dim - coords.shape[1])))
    return coords


def _lbfgs(fn, v: torch.Tensor, iterations: int) -> torch.Tensor:
    v = torch.nn.Parameter(v.clone())
    opt = torch.optim.LBFGS([v], lr=1.0, max_iter=iterations, tolerance_grad=1e-10, tolerance_change=1e-14,
                            history_size=20, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = fn(v)
        loss.backward()
        v.grad = v.grad.contiguous()
        return loss

    opt.step(closure)
    return v.detach()


def embed_nodes(manifold: Manifold, graph_dist: np.ndarray, root_index: int | None = None, iterations: int = 200,
                generator: torch.Generator | None = None) -> torch.Tensor:
    """Positions [K, A] of K taxonomy nodes whose latent distances best match ``graph_dist`` [K, K].

    Both fits use L-BFGS; the hyperbolic one on the tangent coordinates v at the origin, x = Exp_mu0(v),
    which cover H^D, so it is an unconstrained problem.
    """
    from gphdm.manifolds import Euclidean

    Dg = torch.as_tensor(graph_dist, dtype=torch.float64)
    coords = torch.as_tensor(_classical_mds(graph_dist, manifold.dim), dtype=torch.float64)
    if root_index is not None:
        coords = coords - coords[root_index]
    coords = coords + 1e-3 * torch.randn(coords.shape, dtype=torch.float64, generator=generator)
    eucl = Euclidean(manifold.dim)
    v = _lbfgs(lambda c: stress(eucl, c, Dg), coords, iterations)
    if not isinstance(manifold, Lorentz):
        return v
    o = manifold.origin(v.shape[0])
    to_point = lambda c: manifold.exp(o, manifold.from_local(o, c))
    v = _lbfgs(lambda c: stress(manifold, to_point(c), Dg), v, iterations)
    return to_point(v)


def initial_latents(manifold: Manifold, node_positions: dict, lengths, start_nodes, end_nodes,
                    generator: torch.Generator | None = None, jitter: float = 1e-2) -> torch.Tensor:
    """Stacked initial latents [N, A]: ends at their nodes (plus jitter), inner points on geodesics."""
    out = []
    for T, s, e in zip(lengths, start_nodes, end_nodes):
        a, b = (manifold.exp(p, manifold.from_local(p, jitter * torch.randn(manifold.dim, dtype=torch.float64, generator=generator)))
                for p in (node_positions[s], node_positions[e]))
        out.append(a[None] if T == 1 else manifold.geodesic(a, b, T))
    return torch.cat(out, dim=0)
