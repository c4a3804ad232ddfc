"""How a model's latent points are parametrized: freely, or as a kernel map of the data (back-constraints).

Both give the points as x = Exp_mu0(V_mu0 v) with v in R^D, the exponential chart at the origin (a
global diffeomorphism of H^D, the identity on R^D), so every parameter is unconstrained and plain
quasi-Newton optimizers apply:

- :class:`FreeLatents`: v is a parameter, one row per sample (``coords``);
- :class:`BackConstrainedLatents`: v = K_bc W, with K_bc the RBF kernel map of the data (back-constraints,
  paper Sec. III-C), parametrized by coefficients in an orthonormal basis of the map's range; optionally
  the RBF times a kernel of the samples' taxonomy classes (taxonomy-based back-constraints, the GPHLVM
  authors' variant; :func:`sample_classes`, :func:`gphdm.kernels.graph.graph_matern_kernel`).
"""

from __future__ import annotations

import torch
from torch import nn

#: Eigenvalues of the back-constraint kernel matrix below this fraction of the largest are left out of the
#: map's basis: moving a latent by one unit along such a direction needs weights of size 1/eigenvalue.
BC_RANK_TOL = 1e-8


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
    """x_t = Exp_mu0(V_mu0 sum_m w_m k(y_t, y_m)), the RBF kernel map of the (centered) data Y (paper Sec. III-C).

    At the training data the map's chart coordinates are v = K W, with K the RBF Gram matrix of the data.
    They are parametrized as v = U c, with U the orthonormal eigenvectors of K whose eigenvalues exceed
    ``BC_RANK_TOL`` times the largest (the map's numerical range) and c the parameter (``coefficients``);
    the paper's weights are W = U diag(1/lambda) c (``weights``). The same maps, reached differently:
    the objective's Hessian in W is K H_v K, whose conditioning is that of H_v times the square of K's
    (an RBF Gram matrix of ~1,000 poses is numerically singular), and L-BFGS on W crawled: on
    ``hand_grasps(per_grasp=1)`` a 2-D GPHDM reached objective 97.96 in 1,000 iterations on W (the map
    scaled by its mean row sum, ridge-initialized) and 126.25 on c. The initial coefficients are the
    projection of the initial latents X0 onto the basis (their nearest map values).
    ``lengthscale=None``: the median heuristic, sqrt(median |y - y'|^2 / 2).

    ``class_kernel`` [N, N] (None: none) multiplies the RBF entry by entry, K_bc = K_rbf * K_class: with
    the taxonomy's graph Matérn kernel of each sample's class (:func:`sample_classes`), the taxonomy-based
    back-constraints of the GPHLVM authors' code. Samples of distant classes are then mapped nearly
    independently, however alike their joint angles (the rest poses that all grasps start from), so the
    map has more directions (rank 660 of 669 against 354 on ``hand_grasps(per_grasp=1)``).
    """

    def __init__(self, manifold, Y: torch.Tensor, X0: torch.Tensor, lengthscale: float | None = None,
                 class_kernel: torch.Tensor | None = None):
        super().__init__()
        self.manifold = manifold
        with torch.no_grad():
            d2 = torch.cdist(Y, Y) ** 2
            if lengthscale is None:
                lengthscale = float(torch.sqrt(0.5 * d2[d2 > 0].median())) if (d2 > 0).any() else 1.0
            self.lengthscale = float(lengthscale)
            K = self.rbf(Y, Y)
            if class_kernel is not None:
                K = K * class_kernel.to(K)
            lam, U = torch.linalg.eigh(K)
            keep = lam > BC_RANK_TOL * lam.max()
            U, lam = U[:, keep].flip(1).contiguous(), lam[keep].flip(0).contiguous()  # largest first
        self.register_buffer("basis", U)
        self.register_buffer("eigenvalues", lam)
        self.coefficients = nn.Parameter(U.T @ chart_coords(manifold, X0).detach())

    @property
    def rank(self) -> int:
        """The number of basis directions (eigenvalues kept)."""
        return int(self.basis.shape[1])

    @property
    def weights(self) -> torch.Tensor:
        """The paper's weights W [N, D] of the kernel map, v = K W (detached). The extra directions that
        :meth:`match` may add for an older model file have no such weights and are left out."""
        c = self.coefficients.detach()
        return self.basis[:, : self.eigenvalues.numel()] @ (c[: self.eigenvalues.numel()] / self.eigenvalues[:, None])

    def match(self, v: torch.Tensor) -> None:
        """Set the coefficients so that the map's values are exactly ``v`` [N, D], adding the part of v
        outside the basis as up to D extra orthonormal directions (a model file of an older gphdm)."""
        with torch.no_grad():
            v = v.to(self.basis)
            resid = v - self.basis @ (self.basis.T @ v)
            resid = resid - self.basis @ (self.basis.T @ resid)  # twice: a small residual is mostly rounding
            extra = torch.zeros(self.basis.shape[0], 0, dtype=v.dtype, device=v.device)
            if float(resid.abs().max()) > 1e-12 * max(float(v.abs().max()), 1.0):
                q, r = torch.linalg.qr(resid)
                extra = q[:, r.diagonal().abs() > 1e-12 * float(r.diagonal().abs().max())]
            self.basis = torch.cat([self.basis, extra], dim=1).contiguous()
            self.coefficients = nn.Parameter(self.basis.T @ v)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # a saved map may have another rank (its eigenvalues computed elsewhere, or an older file matched)
        for name in ("basis", "eigenvalues", "coefficients"):
            saved = state_dict.get(prefix + name)
            if saved is not None and saved.shape != getattr(self, name).shape:
                empty = torch.empty_like(saved, dtype=torch.float64, device=self.basis.device)
                setattr(self, name, nn.Parameter(empty) if name == "coefficients" else empty)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self) -> torch.Tensor:
        return from_chart(self.manifold, self.basis @ self.coefficients)

    def rbf(self, Y: torch.Tensor, Y_train: torch.Tensor) -> torch.Tensor:
        """The map's RBF k(y, y_m) [M, N] between (centered) samples Y and the training data."""
        return torch.exp(-torch.cdist(Y, Y_train) ** 2 / (2 * self.lengthscale ** 2))

    def at(self, Y: torch.Tensor, Y_train: torch.Tensor) -> torch.Tensor:
        """The map's latent points [M, A] at new (centered) samples Y, x = Exp_mu0(V sum_m w_m k(y, y_m)),
        without a class kernel (a new sample has no class): for the data-kernel map only."""
        return from_chart(self.manifold, self.rbf(Y, Y_train) @ self.weights)


def sample_classes(lengths: list[int], start_nodes: list[str], end_nodes: list[str], root: str) -> list[str]:
    """Each sample's class for the taxonomy-based back-constraints: its trajectory's end node, or its start
    node where the trajectory ends at the root (a motion back to rest keeps its grasp's class)."""
    out = []
    for T, s, e in zip(lengths, start_nodes, end_nodes):
        out += [s if e == root else e] * int(T)
    return out
