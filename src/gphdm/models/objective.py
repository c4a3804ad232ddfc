"""The MAP objective of the four models (paper Eq. (22), Sec. III-C, with the stress term of Eq. (23))

    beta1 log p(Y | X) + beta2 log p(X) - beta3 stress(X) + log-priors(theta),  divided by N.

Without dynamics, log p(X) is the wrapped-Gaussian prior N_H(x_n; mu0, I) of every point (paper Sec. II).
"""

from __future__ import annotations

import torch

from gphdm.distributions import standard_wrapped_log_prob
from gphdm.models.dynamics import dynamics_log_prior
from gphdm.models.stress import stress


def map_objective_terms(model, X: torch.Tensor) -> dict:
    """Every term of the objective at latent points X [N, A] (unweighted) and 'objective', the total / N."""
    N = X.shape[0]
    terms = {"loglik": model.gp_y.log_marginal(model.kernel_y, X, model.Y, model.noise_y, "likelihood kernel matrix")}
    if model.dynamics:
        dyn = dynamics_log_prior(model.manifold, model.gp_x, model.kernel_x, model.noise_x, X, model.step_src, model.step_dst,
                                 model.step_first)
        terms["log_prior_x"] = dyn["first"] + dyn["gp"] + dyn["volume"]
    else:
        terms["log_prior_x"] = standard_wrapped_log_prob(model.manifold, X).sum()
    terms["stress"] = stress(model.manifold, X[model.anchor_index], model.graph_dist)
    # the kernels and the noises own their priors
    lp = model.kernel_y.log_prior() + model.likelihood_noise.log_prior()
    if model.dynamics:
        lp = lp + model.kernel_x.log_prior() + model.dynamics_noise.log_prior()
    terms["log_prior_theta"] = lp
    total = (model.config["likelihood_weight"] * terms["loglik"] + model.resolved_dynamics_weight * terms["log_prior_x"]
             - model.stress_weight * terms["stress"] + lp)
    terms["objective"] = total / N
    return terms
