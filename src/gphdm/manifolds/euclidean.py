"""Euclidean latent space R^D behind the same interface as :class:`~gphdm.manifolds.Lorentz`.

dist = |x - z|, Exp_x(u) = x + u, Log_x(z) = z - x, transport = identity, V_x = I; so GPLVM and GPDM
are the same code as GPHLVM and GPHDM with this geometry plugged in.
"""

from __future__ import annotations

import torch

from gphdm.manifolds._safe import safe_sqrt
from gphdm.manifolds.base import Manifold


class Euclidean(Manifold):
    """R^dim with the standard metric."""

    name = "euclidean"
    symbol = "R"
    display_chart = "Euclidean"
    ambient_chart = "Euclidean"

    @property
    def ambient_dim(self) -> int:
        return self.dim

    def metric_diag(self, like: torch.Tensor) -> torch.Tensor:
        return torch.ones(self.ambient_dim, dtype=like.dtype, device=like.device)

    def origin(self, *batch, dtype=torch.float64, device=None) -> torch.Tensor:
        return torch.zeros(*batch, self.ambient_dim, dtype=dtype, device=device)

    def from_coordinates(self, v: torch.Tensor) -> torch.Tensor:
        return v

    def constraint_violation(self, x: torch.Tensor) -> torch.Tensor:
        return torch.zeros(x.shape[:-1], dtype=x.dtype, device=x.device)

    def project_point(self, x: torch.Tensor) -> torch.Tensor:
        return x

    def half_chordal_sq_pointwise(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        d = z - x
        return 0.5 * (d * d).sum(-1)

    def half_chordal_sq_fast(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return 0.5 * (x * x).sum(-1)[:, None] + 0.5 * (z * z).sum(-1)[None, :] - x @ z.T

    def half_chordal_sq_vjp(self, g, x, z):
        """q = |x - z|^2 / 2: dq/dx = x - z, dq/dz = z - x."""
        return g.sum(1, keepdim=True) * x - g @ z, g.sum(0)[:, None] * z - g.T @ x

    def q_grad(self, x, z):
        """q = |x - z|^2 / 2: dq/dx = x - z."""
        return x.unsqueeze(1) - z.unsqueeze(0)

    def radial(self, q):
        """rho = sqrt(2 q), dq/drho = rho."""
        rho = torch.sqrt(2.0 * q)
        return rho, rho

    def q_of_dist(self, rho: torch.Tensor) -> torch.Tensor:
        return 0.5 * rho * rho

    def dist_from_half_chordal_sq(self, q: torch.Tensor) -> torch.Tensor:
        return safe_sqrt(2.0 * q)

    def exp(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return x + u

    def log(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return z - x

    def transport(self, x: torch.Tensor, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return u.expand(torch.broadcast_shapes(x.shape, z.shape, u.shape)).clone()

    def proj(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return w.expand(torch.broadcast_shapes(x.shape, w.shape)).clone()

    def basis(self, x: torch.Tensor) -> torch.Tensor:
        eye = torch.eye(self.dim, dtype=x.dtype, device=x.device)
        return eye.expand(*x.shape[:-1], self.dim, self.dim).clone()

    def to_local(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return u.expand(torch.broadcast_shapes(x.shape, u.shape))

    def from_local(self, x: torch.Tensor, ut: torch.Tensor) -> torch.Tensor:
        return ut.expand(torch.broadcast_shapes(x.shape, ut.shape))
