"""The wrapped Gaussian in local coordinates (paper Eq. (7), Sec. II, docs/math.md Sec. 2).

log N_H(x; mu, S~) = log N(u~; 0, S~) + (D - 1) log(|u| / sinh |u|),  u = Log_mu(x), u~ = V_mu^T G u.
Sampling: u~ ~ N(0, S~), x = Exp_mu(V_mu u~). On R^D the volume term vanishes and this is N(x; mu, S).
"""

from __future__ import annotations

import math

import torch

from gphdm.manifolds import Manifold


class WrappedNormal:
    """A wrapped Gaussian on ``manifold`` with mean point ``mean`` [A] and local covariance ``cov`` [D, D]."""

    def __init__(self, manifold: Manifold, mean: torch.Tensor, cov: torch.Tensor):
        self.manifold = manifold
        self.mean = mean
        self.cov = cov
        self._chol = torch.linalg.cholesky(cov)

    def log_prob(self, x: torch.Tensor) -> torch.Tensor:
        """Log-density with respect to the Riemannian volume, for points x [..., A]."""
        M = self.manifold
        mu = self.mean.expand_as(x)
        ut = M.to_local(mu, M.log(mu, x))
        return gaussian_log_prob(ut, self._chol) + M.volume_log_ratio(ut.norm(dim=-1))

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """n independent samples [n, A]."""
        z = torch.randn(n, self.manifold.dim, dtype=self.cov.dtype, device=self.cov.device, generator=generator)
        ut = z @ self._chol.T
        mu = self.mean.expand(n, -1)
        return self.manifold.exp(mu, self.manifold.from_local(mu, ut))


def gaussian_log_prob(u: torch.Tensor, chol: torch.Tensor) -> torch.Tensor:
    """log N(u; 0, L L^T) for rows u [..., D] given the Cholesky factor L [D, D]."""
    D = u.shape[-1]
    z = torch.linalg.solve_triangular(chol, u.reshape(-1, D).T, upper=False).T.reshape(u.shape)
    return -0.5 * (z * z).sum(-1) - torch.log(torch.diagonal(chol)).sum() - 0.5 * D * math.log(2 * math.pi)


def standard_wrapped_log_prob(manifold: Manifold, x: torch.Tensor) -> torch.Tensor:
    """log N_H(x; mu0, I): the isotropic wrapped Gaussian at the origin (the dynamics prior's p(x_1))."""
    o = manifold.origin(*x.shape[:-1], dtype=x.dtype, device=x.device)
    ut = manifold.to_local(o, manifold.log(o, x))
    r2 = (ut * ut).sum(-1)
    D = manifold.dim
    return -0.5 * r2 - 0.5 * D * math.log(2 * math.pi) + manifold.volume_log_ratio(r2.clamp_min(0).sqrt())
