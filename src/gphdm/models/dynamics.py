"""The hyperbolic (or Euclidean) dynamics prior over several trajectories (paper eq.
HyperbolicDynamicsPrior, docs/math.md Sec. 4), and its conditional for one next step.

Inputs: every x_t that has a successor in its own trajectory; targets: the local steps
x~_{t+1} = V_{x_t}^T G Log_{x_t}(x_{t+1}) (Euclidean: x_{t+1} - x_t). No step crosses two trajectories.
log p(X) = sum_traj log N_H(x_1; mu0, I) + sum_d log N(X~_{:, d}; 0, K_X + sigma_{x,d}^2 I)
           + sum_t (D - 1) log(|u_t| / sinh |u_t|).
"""

from __future__ import annotations

import numpy as np
import torch

from gphdm.distributions import standard_wrapped_log_prob
from gphdm.manifolds import Manifold
from gphdm.models.gp import gaussian_log_likelihood


def step_indices(lengths: list[int]):
    """(inputs, successors, firsts): indices of x_t with a successor, of x_{t+1}, and of each x_1."""
    src, dst, first = [], [], []
    offset = 0
    for T in lengths:
        first.append(offset)
        src.extend(range(offset, offset + T - 1))
        dst.extend(range(offset + 1, offset + T))
        offset += T
    as_t = lambda v: torch.as_tensor(np.asarray(v, dtype=np.int64))
    return as_t(src), as_t(dst), as_t(first)


def local_steps(manifold: Manifold, X_in: torch.Tensor, X_out: torch.Tensor) -> torch.Tensor:
    """x~_{t+1} = V_{x_t}^T G Log_{x_t}(x_{t+1}) for matching rows ([S, D])."""
    return manifold.to_local(X_in, manifold.log(X_in, X_out))


def dynamics_log_prior(manifold: Manifold, kernel, noise: torch.Tensor, X: torch.Tensor, src, dst, first) -> dict:
    """The terms of log p(X): 'first' (x_1 of each trajectory), 'gp' (the steps' GP), 'volume'."""
    X_in, X_out = X[src], X[dst]
    steps = local_steps(manifold, X_in, X_out)
    K = kernel(X_in)
    gp = gaussian_log_likelihood(K, steps, "dynamics kernel matrix", noise=noise)
    volume = manifold.volume_log_ratio(steps.norm(dim=-1)).sum()
    return {"first": standard_wrapped_log_prob(manifold, X[first]).sum(), "gp": gp, "volume": volume}


def dynamics_conditional(kernel, noise, X_in, factors, alphas, x_star: torch.Tensor):
    """Mean m~* [M, D] and variances [M, D] of the next local step at points x_star [M, A].

    ``factors`` are the Cholesky factors L_d of K_X + sigma_{x,d}^2 I and ``alphas`` the weights
    (K_X + sigma_{x,d}^2 I)^-1 X~_d, one per latent dimension (paper Eq. (24), Sec. IV-A:
    m~* = L* X~, Sigma~* = k** - L* k*).
    """
    ks = kernel(x_star, X_in)  # [M, S]
    means, variances = [], []
    for d, (L, alpha) in enumerate(zip(factors, alphas)):
        means.append((ks @ alpha)[:, 0])
        v = torch.linalg.solve_triangular(L, ks.T, upper=False)
        variances.append((kernel.diag(x_star) - (v * v).sum(0)).clamp_min(0.0) + noise[d])
    return torch.stack(means, -1), torch.stack(variances, -1)
