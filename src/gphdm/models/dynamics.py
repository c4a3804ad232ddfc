"""The hyperbolic (or Euclidean) dynamics prior over several trajectories (paper Eqs. (12),
(14)-(15), (17), Sec. III-B, docs/math.md Sec. 4); its conditional for one next step is the dynamics GP's posterior
(:mod:`gphdm.models.posterior`).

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


def dynamics_log_prior(manifold: Manifold, gp, kernel, noise: torch.Tensor, X: torch.Tensor, src, dst, first) -> dict:
    """The terms of log p(X): 'first' (x_1 of each trajectory), 'gp' (the steps' GP, computed by
    ``gp``, a :class:`gphdm.models.posterior.GaussianProcess`), 'volume'."""
    X_in, X_out = X[src], X[dst]
    steps = local_steps(manifold, X_in, X_out)
    gp = gp.log_marginal(kernel, X_in, steps, noise, "dynamics kernel matrix")
    volume = manifold.volume_log_ratio(steps.norm(dim=-1)).sum()
    return {"first": standard_wrapped_log_prob(manifold, X[first]).sum(), "gp": gp, "volume": volume}
