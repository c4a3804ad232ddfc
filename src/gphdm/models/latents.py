"""How a model's latent points are parametrized: freely, or as a kernel map of the data (back-constraints).

Both give the points as x = Exp_mu0(V_mu0 v) with v in R^D, the exponential chart at the origin (a
global diffeomorphism of H^D, the identity on R^D), so every parameter is unconstrained and plain
quasi-Newton optimizers apply:

- :class:`FreeLatents`: v is a parameter, one row per sample (``coords``);
- :class:`BackConstrainedLatents`: v = K_bc W, with K_bc the RBF kernel map of the data (back-constraints,
  paper Sec. III-C) and W the parameter (``weights``).
"""

from __future__ import annotations

import torch
from torch import nn

#: Ridge of the back-constraint weights' initial fit, relative to the scaled kernel map (row sums ~1).
BC_RIDGE = 1e-4


def chart_coords(manifold, X: torch.Tensor) -> torch.Tensor:
    """v with X = Exp_mu0(V_mu0 v), row by row."""
    o = manifold.origin(X.shape[0], dtype=X.dtype, device=X.device)
    return manifold.to_local(o, manifold.log(o, X))


def from_chart(manifold, v: torch.Tensor) -> torch.Tensor:
    o = manifold.origin(v.shape[0], dtype=v.dtype, device=v.device)
    return manifold.exp(o, manifold.from_local(o, v))


class FreeLatents(nn.Module):
    """One free point per sample, stored in the exponential chart at the origin."""

    def __init__(self, manifold, X0: torch.Tensor):
        super().__init__()
        self.manifold = manifold
        self.coords = nn.Parameter(chart_coords(manifold, X0).detach().clone())

    def forward(self) -> torch.Tensor:
        return from_chart(self.manifold, self.coords)


class BackConstrainedLatents(nn.Module):
    """x_t = Exp_mu0(V_mu0 sum_m w_m k(y_t, y_m)), the RBF kernel map of the (centered) data Y.

    The map is scaled by its mean row sum: the same family of maps (weights rescaled), but one optimizer
    step on the weights then moves a latent by about the step size, not by the step times the number
    of neighbours (with which training diverged within a few iterations). The initial weights are a
    ridge fit of the initial latents X0 (the RBF Gram of ~1,000 poses is numerically singular).
    ``lengthscale=None``: the median heuristic, sqrt(median |y - y'|^2 / 2).
    """

    def __init__(self, manifold, Y: torch.Tensor, X0: torch.Tensor, lengthscale: float | None = None):
        super().__init__()
        self.manifold = manifold
        with torch.no_grad():
            d2 = torch.cdist(Y, Y) ** 2
            if lengthscale is None:
                lengthscale = float(torch.sqrt(0.5 * d2[d2 > 0].median())) if (d2 > 0).any() else 1.0
            self.lengthscale = float(lengthscale)
            K = torch.exp(-d2 / (2 * self.lengthscale ** 2))
            K = K / K.sum(1).mean()
            eye = torch.eye(K.shape[0], dtype=K.dtype, device=K.device)
            W = torch.linalg.solve(K + BC_RIDGE * eye, chart_coords(manifold, X0))
        self.register_buffer("kernel", K)
        self.weights = nn.Parameter(W)

    def forward(self) -> torch.Tensor:
        return from_chart(self.manifold, self.kernel @ self.weights)
