"""The latent trajectory of a new motion: MAP under the model, with a Laplace uncertainty.

For a new motion Y* [T, Dy] (its observed joints O), the latent points X* [T, A] maximize the model's own
MAP objective (Eq. (22), Sec. III-C) extended to the new samples with everything trained held fixed:

    beta1 log p(Y*_O | X*, X, Y) + beta2 log p(X* | X),

- log p(Y*_O | X*, X, Y) = sum_{j in O} log N(Y*_j; mu_j(X*), Sigma_Y(X*)): the mapping GP's joint
  predictive density of the observed columns (Sigma_Y the [T, T] predictive covariance, noise included;
  the GP posterior of Sec. II);
- log p(X* | X): with dynamics, the new trajectory's first point under N_H(x_1; mu0, I) and its T - 1
  local steps under the dynamics GP conditioned on the training latents (the second term of the
  conditional objective, Eq. (25), Sec. IV-A), with the noise of a motion the model has not seen
  (:func:`embedding_prior`): per latent dimension d, sigma*_d^2 = max(sigma_d^2, f v_d), v_d the variance
  of the training steps, f = ``EMBED_STEP_NOISE`` (1). The fitted sigma_d^2 is the training motions' own
  noise about their flows, which the fit drives to its floor; under it a new motion would have to follow
  one training flow exactly (see the constant for what that cost). Without dynamics, the i.i.d. prior
  N_H(x_t; mu0, I).

No stress term: a new motion has no anchored class. beta1 is the model's ``likelihood_weight``; beta2 is
the model's latent-prior weight without dynamics and ``EMBED_DYNAMICS_WEIGHT`` (1) with. GPy's
``infer_newX`` is the static analogue (no dynamics, no geometry).

Initialization: the best, by the objective, of several starts (:func:`initial_candidates`): the
back-constraint map at the new frames when the model has a data-kernel map and every joint is observed (at
a training motion it gives the fitted latents exactly); each frame's nearest training frame (Euclidean, on
the observed joints) and its fitted latent; and each training trajectory's latents at the frames that
dynamic time warping pairs with the new ones. The objective can have several local maxima, one near each
training motion's flow (many under the model's own, sharp dynamics noise); a start that follows one flow
measured better than the frame-wise nearest start on held-out motions. The optimizer is L-BFGS in each
point's local chart (:func:`gphdm.generation._path_optimizer.minimize_path`, the path optimizers' rule:
relative change below ``ftol`` over 10 iterations), preconditioned by a Gauss-Newton curvature
(:func:`embedding_curvature`, rebuilt every 10 iterations; ``precondition=False``: the scalar scaling).
The points stay within :func:`embedding_radius` of the origin (5 beyond the farthest training latent;
``info["radius_limit"]``): a trial step that leaves it is shortened like a non-finite one, counted in
``info["nonfinite_trials"]``. ``info["points_at_radius_limit"]`` counts the points that ended within 1 % of it:
for a motion unlike every training motion the objective can rise away from the training latents (there the
mapping and dynamics GPs' predictive variances are their priors', far less sharp than on the training
flows), and such an embedding is not a place in the model's latent space but the edge of its domain.

Uncertainty: the Laplace approximation of the objective above at the MAP, in each point's local chart
(u_t, with x_t = Exp_{x*_t}(V u_t)): covariance H^-1, H the Hessian by central differences of the exact
gradient (2 T D gradients). Eigenvalues of H that are not positive are raised to a floor, and
``info["hessian_clamped"]`` counts them.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field

import torch

from gphdm._validate import integer, number
from gphdm.distributions import standard_wrapped_log_prob
from gphdm.errors import GPHDMError, NumericalError
from gphdm.generation._path_optimizer import FTOL, minimize_path
from gphdm.generation.conditional import (FITTED_NOISE, conditional_dynamics_log_prob, dynamics_curvature_of_path,
                                         steps_noise_label, steps_noise_posterior)
from gphdm.generation.pullback import jacobian_mean
from gphdm.models.gp import cholesky_with_jitter, record_jitter
from gphdm.recognition.alignment import dtw
from gphdm.recognition.motion_input import motion_matrix

__all__ = ["Embedding", "EmbeddingPrior", "embed", "embedding_objective", "embedding_prior", "DEFAULT_ITERATIONS"]

#: The new motion's dynamics noise variance in each latent dimension, as a fraction of the variance of the
#: training steps in that dimension (never below the model's fitted noise). The fitted noise is the noise of
#: the training motions about their own flows, which the fit drives to its floor (1e-4 of the step variance:
#: the dynamics GP interpolates its steps; docs/training.md), so under it a new motion's steps must follow
#: some training flow almost exactly, and its MAP is pulled onto the wrong one. With the noise at the steps'
#: variance the prior says what a model can say of a motion it has not seen: steps near the dynamics' mean,
#: of the training steps' size. Chosen on benchmarks/recognition.py (flow rule, fits at fit()'s default cap,
#: 38 held-out motions, top-1 from 25 / 50 / 75 / 100 %): built-in data 0.03 / 0.76 / 0.95 / 0.87 with 1,
#: 0.00 / 0.82 / 0.95 / 0.74 with 0.1, 0.03 / 0.82 / 0.95 / 0.84 with 0.01, against the fitted noise with
#: the weight 0.1 of before (0.11 / 0.63 / 0.84 / 0.74); a DTW nearest neighbour 0.13 / 0.66 / 1.00 / 1.00. On
#: data the choice did not see: the built-in data drawn with seed 1 (fresh fold fits), 0.16 / 0.74 / 0.82 /
#: 0.74 with 1, 0.16 / 0.74 / 0.89 / 0.74 with 3, 0.11 / 0.58 / 0.95 / 0.74 with 0.1, against 0.03 / 0.45 /
#: 0.89 / 0.89 before (DTW 0.18 / 0.55 / 0.95 / 1.00); on the recorded-pose motions 1 was the best of the three
#: from half a motion by a wide margin and above DTW (the project keeps no figures of those data: the
#: recognition issue's closing notes have them). So a new motion's noise helps from half a motion on every
#: set; from the whole motion it was better on one draw of the built-in data (0.87 against 0.74) and worse on
#: the other (0.74 against 0.89). The fitted noise stays available (``dynamics_noise="model"``).
EMBED_STEP_NOISE = 1.0
#: beta2 of a new motion's dynamics prior (models with dynamics), under the noise above. The model's own beta2
#: (Dy/D = 12 on the hand data) balances the Dy joint columns of the likelihood against the D latent columns
#: of the training steps; a new motion's prior is a proper density of its steps, weighted 1 like its likelihood.
EMBED_DYNAMICS_WEIGHT = 1.0
#: How far beyond the training latents' largest distance from the origin an embedded point may go
#: (:func:`embedding_radius`).
EMBED_RADIUS_MARGIN = 5.0
#: A point within this fraction of the radius limit counts as at the limit (``info["points_at_radius_limit"]``).
RADIUS_LIMIT_TOL = 1e-2
#: The cap on L-BFGS iterations of an embedding.
DEFAULT_ITERATIONS = 500
#: Central-difference step of the Laplace Hessian, in chart units (latent distances are O(1)).
HESSIAN_STEP = 1e-5


@dataclass
class Embedding:
    """A new motion's latent trajectory.

    latent : [T, A] the MAP latent points
    std : [T, D] or None, the Laplace standard deviations in each point's local chart
    covariance : [T D, T D] or None, the joint Laplace covariance (point-major local charts)
    loglik : [T] log N(y*_t,O; mu_O(x_t), (s^2(x_t) + sigma_y^2) I), each frame's predictive log-density
    mean, var : [T, Dy], [T] the model's prediction at the latents (every joint, the unobserved predicted)
    observed : the observed joints' names
    info : iterations, converged, stop_reason, init, objective, seconds, ...
    """

    latent: torch.Tensor
    std: torch.Tensor | None
    covariance: torch.Tensor | None
    loglik: torch.Tensor
    mean: torch.Tensor
    var: torch.Tensor
    observed: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.latent.shape[0])

    def __repr__(self) -> str:
        state = "converged" if self.info.get("converged") else f"not converged ({self.info.get('stop_reason')})"
        return f"<Embedding: {len(self)} frames, {len(self.observed)} joints observed, {state}>"


@dataclass(frozen=True)
class EmbeddingPrior:
    """The terms' weights and the dynamics posterior of an embedding's objective (:func:`embedding_prior`).

    likelihood_weight, prior_weight : beta1 and beta2
    dynamics : the dynamics posterior a new motion's steps are conditioned on (None without dynamics)
    noise : [D] its noise variances (None without dynamics)
    noise_from : what they are ("the training steps' variance x f" or "the model's fitted noise")
    jitter : the largest Cholesky jitter its factorization needed (0.0 if none)
    fallback : why the noise asked for could not be used and the fitted one was (None if it could)
    """

    likelihood_weight: float
    prior_weight: float
    dynamics: object | None = None
    noise: torch.Tensor | None = None
    noise_from: str | None = None
    jitter: float = 0.0
    fallback: str | None = None


def embedding_prior(model, dynamics_weight=None, dynamics_noise=None) -> EmbeddingPrior:
    """The :class:`EmbeddingPrior` of an embedding: beta1 the model's likelihood weight; with dynamics, beta2 =
    ``dynamics_weight`` (None: EMBED_DYNAMICS_WEIGHT) and the dynamics posterior with the noise
    ``dynamics_noise``: a fraction of the training steps' variance per latent dimension (None:
    EMBED_STEP_NOISE; never below the model's noise) or "model" (the model's fitted noise); without dynamics,
    beta2 the model's latent-prior weight (the arguments must then be left None)."""
    beta1 = model.config["likelihood_weight"]
    if not model.dynamics:
        for value, name in ((dynamics_weight, "dynamics_weight"), (dynamics_noise, "dynamics_noise")):
            if value is not None:
                raise GPHDMError(f"{name} is for a model with a dynamics prior; {model.name} has none")
        return EmbeddingPrior(beta1, model.resolved_dynamics_weight)
    beta2 = EMBED_DYNAMICS_WEIGHT if dynamics_weight is None else number(dynamics_weight, "dynamics_weight", allow_zero=True)
    own = model.dynamics_posterior()
    if isinstance(dynamics_noise, str):
        if dynamics_noise != "model":
            raise GPHDMError(f'dynamics_noise must be a fraction of the training steps\' variance or "model", '
                             f"got {dynamics_noise!r}")
        return EmbeddingPrior(beta1, beta2, own, own.noise.detach(), FITTED_NOISE)
    fraction = EMBED_STEP_NOISE if dynamics_noise is None else number(dynamics_noise, "dynamics_noise")
    if own.targets.shape[0] < 2:  # one training step: no spread to take
        return EmbeddingPrior(beta1, beta2, own, own.noise.detach(), FITTED_NOISE,
                              fallback="the model has one training step: no steps' variance to take")
    post, noise, jitter = steps_noise_posterior(model, fraction, "a new motion's dynamics prior")
    return EmbeddingPrior(beta1, beta2, post, noise, steps_noise_label(fraction), jitter)


def embedding_objective(model, X: torch.Tensor, Yc: torch.Tensor, obs: list[int], dynamics_weight=None,
                        dynamics_noise=None, prior: EmbeddingPrior | None = None) -> torch.Tensor:
    """beta1 log p(Y*_O | X*, X, Y) + beta2 log p(X* | X) (the module's docstring) at latents X [T, A] for
    centered observed columns Yc [T, |O|]; the weights and the dynamics noise from ``prior`` or, without it,
    :func:`embedding_prior` of ``dynamics_weight`` and ``dynamics_noise``. Differentiable in X."""
    M = model.manifold
    prior = embedding_prior(model, dynamics_weight, dynamics_noise) if prior is None else prior
    post = model.posterior()
    T, n_obs = X.shape[0], len(obs)
    ks = post.cross(X)
    mean = post.mean(X, ks)[:, obs]
    S = post.covariance(X, model.kernel_y(X), ks)[0] + post.noise * torch.eye(T, dtype=X.dtype, device=X.device)
    L, _ = cholesky_with_jitter(0.5 * (S + S.T), "predictive covariance of the new motion")
    Z = torch.linalg.solve_triangular(L, Yc - mean, upper=False)
    loglik = (-0.5 * (Z * Z).sum() - n_obs * torch.log(torch.diagonal(L)).sum()
              - 0.5 * T * n_obs * math.log(2 * math.pi))
    beta1, beta2 = prior.likelihood_weight, prior.prior_weight
    if beta2 == 0:  # no latent prior: the maximum-likelihood embedding
        return beta1 * loglik
    if model.dynamics:
        latent_prior = standard_wrapped_log_prob(M, X[0])
        if T > 1:
            dyn, vol = conditional_dynamics_log_prob(model, X, posterior=prior.dynamics)
            latent_prior = latent_prior + dyn + vol
    else:
        latent_prior = standard_wrapped_log_prob(M, X).sum()
    return beta1 * loglik + beta2 * latent_prior


def frame_loglik(model, X: torch.Tensor, Yc: torch.Tensor, obs: list[int]) -> torch.Tensor:
    """[T] each frame's marginal predictive log-density of its observed joints."""
    post = model.posterior()
    ks = post.cross(X)
    mean = post.mean(X, ks)[:, obs]
    var = post.variance(X, ks)[:, 0] + post.noise
    r2 = ((Yc - mean) ** 2).sum(1)
    return -0.5 * r2 / var - 0.5 * len(obs) * torch.log(2 * math.pi * var)


def initial_candidates(model, Y: torch.Tensor, obs: list[int]) -> list[tuple[torch.Tensor, str]]:
    """Starting latents [T, A] with their names: the back-constraint map's values (a data-kernel map with
    every joint observed); each frame's nearest training frame's latent; and, per training trajectory,
    its latents at the frames that dynamic time warping (open end, on the observed joints) pairs with the
    new frames (a start that follows one training motion's flow)."""
    Yc = Y - model.y_mean
    X = model.latent
    out = []
    if (model.config["back_constraints"] and model.config["back_constraint_kernel"] == "data"
            and len(obs) == Y.shape[1]):
        out.append((model.latent_map.at(Yc, model.Y), "back-constraint map"))
    nearest = torch.cdist(Yc[:, obs], model.Y[:, obs]).argmin(1)
    out.append((X[nearest].clone(), "nearest training frames"))
    new = Yc[:, obs].cpu().numpy()
    for i, (Xi, Yi) in enumerate(zip(torch.split(X, model.lengths), torch.split(model.Y[:, obs], model.lengths))):
        _, match = dtw(new, Yi.cpu().numpy())
        out.append((Xi[torch.as_tensor(match, device=X.device)].clone(), f"training trajectory {i}, time-warped"))
    return out


def embedding_curvature(model, X: torch.Tensor, obs: list[int], prior: EmbeddingPrior) -> torch.Tensor:
    """A Gauss-Newton approximation [T D, T D] of the negated objective's Hessian in the points' local charts
    (point-major), L-BFGS's initial inverse Hessian: the likelihood's Fisher information of the mean,
    beta1 blockdiag(mu_J,O^T mu_J,O / v_t) (mu_J the mean's Jacobian, :func:`jacobian_mean`; v_t the
    frame's predictive variance), plus, with dynamics, beta2 times the dynamics' Gauss-Newton curvature
    (:func:`gphdm.generation.conditional.dynamics_curvature_of_path`) and beta2 I for the first point's N_H(mu0, I);
    without dynamics, beta2 I per point."""
    T, D = X.shape[0], model.latent_dim
    beta1, beta2 = prior.likelihood_weight, prior.prior_weight
    mu = jacobian_mean(model, X)
    v = model.predict(X, include_noise=True)[1]
    J = mu[:, obs, :]
    H = torch.block_diag(*(beta1 * torch.einsum("tjd,tje->tde", J, J) / v[:, None, None]))
    eye = torch.eye(D, dtype=X.dtype, device=X.device)
    if not model.dynamics:
        return H + beta2 * torch.eye(T * D, dtype=X.dtype, device=X.device)
    H[:D, :D] += beta2 * eye
    if T == 1 or beta2 == 0:
        return H
    return H + beta2 * dynamics_curvature_of_path(model, X, posterior=prior.dynamics)


def embedding_radius(model) -> float:
    """The embedding's domain: points at most this far from the origin, the training latents' largest
    distance plus ``EMBED_RADIUS_MARGIN``. Beyond a few of the mapping GP's lengthscales from every training
    latent the likelihood is flat and the prior pulls the points in, so no MAP lies outside; a trial step
    that leaves it is treated as a non-finite trial (shortened). On the hyperboloid it also keeps the
    Lorentz coordinates accurate: at distance r they are ~e^r / 2, so float64 resolves the manifold's
    constraint to ~1e-16 e^(2 r) (a 1e-8 error at r = 10, all digits lost by r ~ 18)."""
    return float(model.manifold.origin_distance(model.latent).max()) + EMBED_RADIUS_MARGIN


def _laplace(model, X: torch.Tensor, objective) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(covariance [T D, T D], std [T, D], eigenvalues raised) of the Laplace approximation at X."""
    M = model.manifold
    V = M.basis(X)  # [T, A, D]
    T, D = X.shape[0], V.shape[-1]

    def grad(u):
        u = u.clone().requires_grad_(True)
        with torch.enable_grad():
            f = objective(M.exp(X, torch.einsum("tad,td->ta", V, u.reshape(T, D))))
            (g,) = torch.autograd.grad(f, [u])
        return g

    n = T * D
    H = torch.empty(n, n, dtype=X.dtype, device=X.device)
    zero = torch.zeros(n, dtype=X.dtype, device=X.device)
    for k in range(n):
        e = zero.clone()
        e[k] = HESSIAN_STEP
        H[:, k] = (grad(e) - grad(-e)) / (2 * HESSIAN_STEP)
    H = 0.5 * (H + H.T)
    lam, U = torch.linalg.eigh(H)
    floor = 1e-10 * max(float(lam.abs().max()), 1e-300)
    raised = int((lam <= floor).sum())
    cov = (U / lam.clamp_min(floor)) @ U.T
    return cov, torch.sqrt(torch.diagonal(cov).clamp_min(0.0)).reshape(T, D), raised


def embed(model, motion, observed=None, iterations: int = DEFAULT_ITERATIONS, ftol: float = FTOL,
          uncertainty: bool = True, init=None, precondition: bool = True, dynamics_weight=None,
          dynamics_noise=None) -> Embedding:
    """The latent trajectory of a new motion [T, Dy] (raw joint angles, as the training data), see the module.

    ``motion``: a [T, Dy] array or tensor in the model's joint order, a [T, len(observed)] one in the
    observed joints' order, or a mapping joint name -> [T] values. ``observed``: the joints to condition
    on (names; default all); the others are predicted (``.mean``). ``uncertainty=False`` skips the
    Laplace covariance (2 T D gradient evaluations). ``init``: starting latents [T, A] instead of the
    automatic ones (``info["init"]`` says which were used). ``dynamics_weight``: beta2 of the new motion's
    dynamics prior (default EMBED_DYNAMICS_WEIGHT; ``model.resolved_dynamics_weight`` is the model's own);
    ``dynamics_noise``: its noise, a fraction of the training steps' variance (default EMBED_STEP_NOISE) or
    "model" (the model's fitted noise): :func:`embedding_prior`; ``info["dynamics_noise"]`` and
    ``info["dynamics_noise_from"]`` say which.
    Jitter added to a covariance while embedding is
    counted in ``info`` (``jitter_count``, ``max_jitter``).
    """
    iterations = integer(iterations, "iterations")
    ftol = number(ftol, "ftol")
    Y, obs = motion_matrix(model, motion, observed)
    names = list(model.dataset.joint_names)
    Yc = (Y - model.y_mean)[:, obs]
    t0 = time.perf_counter()

    limit = embedding_radius(model)
    prior = embedding_prior(model, dynamics_weight, dynamics_noise)

    def objective(X):
        with torch.no_grad():
            if float(model.manifold.origin_distance(X.detach()).max()) > limit:  # outside the domain: a non-finite trial
                return X.new_tensor(float("nan"))
        try:
            return -embedding_objective(model, X, Yc, obs, prior=prior)
        except NumericalError:  # a trial point so far off that a covariance is not finite: too long a step
            return X.new_tensor(float("nan"))

    with record_jitter() as jitter, contextlib.ExitStack() as fixed:
        for kernel in (model.kernel_y, getattr(model, "kernel_x", None)):
            if kernel is not None:
                fixed.enter_context(kernel.fixed_hyperparameters())
        if init is None:
            with torch.no_grad():
                starts = [(float(objective(X)), X, how) for X, how in initial_candidates(model, Y, obs)]
            finite = [s for s in starts if math.isfinite(s[0])]
            _, X0, how = min(finite or starts, key=lambda s: s[0])
            how = f"{how} (the best of {len(starts)} starts)"
        else:
            X0, how = model.check_latent_points(init, "init"), "given"
            if X0.dim() != 2 or X0.shape[0] != Y.shape[0]:
                raise GPHDMError(f"init must be [{Y.shape[0]}, {model.manifold.ambient_dim}] latent points (one per frame), "
                                 f"got shape {tuple(X0.shape)}")
        T = X0.shape[0]
        X, info = minimize_path(model.manifold, X0, torch.arange(T, device=X0.device), objective, iterations, ftol=ftol,
                                curvature=(lambda P, history: embedding_curvature(model, P, obs, prior)) if precondition else None)
        info.pop("history", None)
        cov = std = None
        if uncertainty:
            cov, std, raised = _laplace(model, X, objective)
            info["hessian_clamped"] = raised
        with torch.no_grad():
            value = float(embedding_objective(model, X, Yc, obs, prior=prior))
            loglik = frame_loglik(model, X, Yc, obs)
            mean, var = model.predict(X)
    info.update(init=how, objective=value, seconds=time.perf_counter() - t0, frames=T,
                dynamics_weight=prior.prior_weight, radius_limit=limit,
                points_at_radius_limit=int((model.manifold.origin_distance(X.detach()) > (1 - RADIUS_LIMIT_TOL) * limit).sum()))
    if prior.noise is not None:
        info.update(dynamics_noise=[float(v) for v in prior.noise], dynamics_noise_from=prior.noise_from)
    if prior.fallback:
        info["dynamics_noise_fallback"] = prior.fallback
    if prior.jitter:  # the new-motion dynamics posterior's factorization needed jitter
        info["dynamics_prior_jitter"] = prior.jitter
    if jitter.count:
        info.update(jitter_count=jitter.count, max_jitter=jitter.max)
    return Embedding(latent=X.detach(), std=std, covariance=cov, loglik=loglik, mean=mean, var=var,
                     observed=[names[j] for j in obs], info=info)
