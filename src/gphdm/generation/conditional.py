"""Conditional optimization of a whole latent path (paper Eq. (25), Sec. IV-A).

Given start, goal and optional intermediate points at chosen indices, the free points of X* [M, A]
maximize

    log p(Y* | X*, Y, X) + log p(X* | X),     Y* = k_Y(X*, X)(K_Y + s^2 I)^-1 Y (the posterior mean).

With Y* the posterior mean, the first term's quadratic part vanishes and what is left is
-Dy/2 log|Sigma_Y(X*)| (Sigma_Y(X*) = K_Y(X*, X*) + s^2 I - k_Y(X*, X)(K_Y + s^2 I)^-1 k_Y(X, X*), the
joint predictive covariance of the M outputs): it pulls the path towards the data. The conditional
dynamics prior is, for each latent dimension d, a Gaussian over the M - 1 local steps
X~*_d = (V_{x*_t}^T G Log_{x*_t}(x*_{t+1}))_d:

    N(X~*_d; L*_d X~_d, K_X(X*_{1:M-1}) - L*_d k_X(X_in, X*_{1:M-1}) + sigma_{x,d}^2 I),
    L*_d = k_X(X*_{1:M-1}, X_in)(K_X + sigma_{x,d}^2 I)^-1,

times the volume terms prod_t (|u_t| / sinh |u_t|)^(D-1). The path starts on geodesic segments
through the fixed points and is optimized with L-BFGS in the points' local charts.
"""

from __future__ import annotations

import contextlib
import math
import weakref

import torch

from gphdm.generation._path_optimizer import FTOL, WINDOW, chart_points, minimize_path
from gphdm._validate import integer, number
from gphdm.errors import GPHDMError
from gphdm.models.dynamics import local_steps
from gphdm.models.gp import cholesky_with_jitter, record_jitter
from gphdm.optim.driver import StoppingRule

__all__ = ["conditional_path", "conditional_objective", "conditional_dynamics_log_prob", "dynamics_posterior_with_noise",
           "training_steps_variance", "steps_noise_posterior", "steps_noise_label", "FITTED_NOISE", "initial_path", "off_data", "DEFAULT_ITERATIONS", "OFF_DATA_VARIANCE"]

#: The cap on L-BFGS iterations. Measured 2026-12-19 (40-point paths, far class pairs): on the generation
#: benchmark's 2-D model with reversed motions (1,338 points) 10 of 10 reach the rule in 108-187 iterations;
#: on the claims model of the tests (556 points) 4 of 5 in 259-647; on the benchmark's 3-D one 4 of 10 in
#: 346-729 (the others at the cap).
#: With the former cap of 200, most of these paths stopped far from it (an objective of 278 against 5,539).
DEFAULT_ITERATIONS = 1000
#: A path point is off the data where the dynamics GP's posterior variance there (noise excluded, the largest over
#: the latent dimensions) is above this share of its prior variance: the training latents explain less than half of it.
OFF_DATA_VARIANCE = 0.5
#: The preconditioner is rebuilt at the current path every this many iterations.
CONDITIONAL_REFRESH = 5
#: The observation term's curvature joins the preconditioner once the objective's relative change over
#: the last 10 iterations is at most this (the path has come onto the data; see :func:`conditional_path`).
OBSERVATION_CURVATURE_AFTER = 1e-3


def _gaussian_logpdf(y: torch.Tensor, mean: torch.Tensor, cov: torch.Tensor, what: str) -> torch.Tensor:
    L, _ = cholesky_with_jitter(cov, what)
    z = torch.linalg.solve_triangular(L, (y - mean)[:, None], upper=False)
    n = y.shape[0]
    return -0.5 * (z * z).sum() - torch.log(torch.diagonal(L)).sum() - 0.5 * n * math.log(2 * math.pi)


def _logdet(K: torch.Tensor, what: str) -> torch.Tensor:
    L, _ = cholesky_with_jitter(K, what)
    return 2.0 * torch.log(torch.diagonal(L)).sum()


def _gram_pair(kernel, X: torch.Tensor, Z: torch.Tensor):
    """(k(X, X), k(X, Z)) from one Gram call (one distance matrix, one spline, one backward)."""
    K = kernel(X, torch.cat([X, Z]))
    n = X.shape[0]
    Kxx = K[:, :n]
    return 0.5 * (Kxx + Kxx.T), K[:, n:]


def conditional_dynamics_log_prob(model, X: torch.Tensor, posterior=None):
    """(log N(X~*; conditional mean, covariance) summed over the latent dimensions, the volume terms) of the
    M - 1 local steps of a path X [M, A] under the dynamics prior conditioned on the training latents
    (the second term of Eq. (25), Sec. IV-A; the module's docstring). Differentiable in X. ``posterior``: the
    dynamics posterior to condition on (default the model's; :func:`conditional_path`'s continuation passes
    one with a larger noise)."""
    post_x = model.dynamics_posterior() if posterior is None else posterior
    M = model.manifold
    Xin = X[:-1]
    steps = local_steps(M, Xin, X[1:])
    Kss, kx = _gram_pair(model.kernel_x, Xin, post_x.inputs)  # [M-1, M-1], [M-1, S]
    means = post_x.mean(Xin, kx)
    eye = torch.eye(Xin.shape[0], dtype=X.dtype, device=X.device)
    dyn = X.new_zeros(())
    for d, cov in enumerate(post_x.covariance(Xin, Kss, kx)):
        cov = cov + post_x.noise[d] * eye
        dyn = dyn + _gaussian_logpdf(steps[:, d], means[:, d], 0.5 * (cov + cov.T), "conditional dynamics covariance")
    r = torch.sqrt((steps * steps).sum(-1) + 1e-300)
    return dyn, M.volume_log_ratio(r).sum()


def _step_residual_jacobian(model, X: torch.Tensor, post_x):
    """(J [T - 1, D, T D], k(X_in, X_in), k(X_in, inputs)) for a path X [T, A], X_in = X[:-1]: the Jacobian of
    the step residuals r_t = x~_{t+1} - m~(x_t) in the points' local charts (point-major), by autograd (r_t
    depends on points t and t + 1 only, so 2 D backward passes give it), and the Gram matrices at X_in
    (detached)."""
    M = model.manifold
    T, D = X.shape[0], model.latent_dim
    V = M.basis(X)
    u = torch.zeros(T, D, dtype=X.dtype, device=X.device, requires_grad=True)
    with torch.enable_grad():
        P = M.exp(X.detach(), torch.einsum("tad,td->ta", V.detach(), u))
        Kss, kx = _gram_pair(model.kernel_x, P[:-1], post_x.inputs)
        r = local_steps(M, P[:-1], P[1:]) - post_x.mean(P[:-1], kx)  # [T - 1, D]
        Jr = torch.zeros(T - 1, D, T, D, dtype=X.dtype, device=X.device)
        rows = torch.arange(T - 1, device=X.device)
        for d in range(D):
            for parity in (0, 1):
                sel = rows[rows % 2 == parity]
                if sel.numel() == 0:
                    continue
                (g,) = torch.autograd.grad(r[sel, d].sum(), [u], retain_graph=True)
                for t in sel.tolist():
                    Jr[t, d, t:t + 2] = g[t:t + 2]
    return Jr.reshape(T - 1, D, T * D), Kss.detach(), kx.detach()


def dynamics_curvature_of_path(model, X: torch.Tensor, posterior=None) -> torch.Tensor:
    """J_r' diag(1 / var) J_r [T D, T D] (point-major, the points' local charts): a Gauss-Newton
    approximation of the negated conditional dynamics density's Hessian, for the step residuals
    r_t = x~_{t+1} - m~(x_t) of a path X [T, A] (:func:`_step_residual_jacobian`), var the steps'
    predictive variances, noise included (each step on its own; :func:`dynamics_gauss_newton` keeps their
    joint covariance). ``posterior``: the dynamics posterior (default the model's)."""
    post_x = model.dynamics_posterior() if posterior is None else posterior
    J, _, kx = _step_residual_jacobian(model, X, post_x)
    var = post_x.variance(X[:-1].detach(), kx) + post_x.noise  # [T - 1, D]
    return torch.einsum("sdi,sd,sdj->ij", J, 1.0 / var, J)


def dynamics_gauss_newton(model, X: torch.Tensor, posterior=None) -> torch.Tensor:
    """sum_d J_d' Sigma_d^-1 J_d [T D, T D] (point-major, the points' local charts): the Gauss-Newton
    approximation of the negated conditional dynamics density's Hessian at a path X [T, A] with the steps'
    joint conditional covariance Sigma_d (the covariance of :func:`conditional_dynamics_log_prob`, held
    fixed; J_d the step residuals' Jacobian of dimension d, :func:`_step_residual_jacobian`).

    Unlike the per-step variances of :func:`dynamics_curvature_of_path`, it keeps the correlation of
    neighbouring steps, which the kernel makes strong between nearby path points away from the data when the
    noise is small next to the kernel's outputscale (the steps' prior covariance is then most of Sigma_d). Measured on the
    generation benchmark's 3-D reversed model (noise at its floor, 10 far pairs, with the noise
    continuation of :func:`conditional_path`): its last stage took 29-486 iterations, against 105-637 with
    the per-step variances on the two pairs measured both ways."""
    post_x = model.dynamics_posterior() if posterior is None else posterior
    J, Kss, kx = _step_residual_jacobian(model, X, post_x)
    Xin = X[:-1].detach()
    eye = torch.eye(Xin.shape[0], dtype=X.dtype, device=X.device)
    H = X.new_zeros(J.shape[-1], J.shape[-1])
    for d, cov in enumerate(post_x.covariance(Xin, Kss, kx)):
        L, _ = cholesky_with_jitter(0.5 * (cov + cov.T) + post_x.noise[d] * eye, "conditional dynamics covariance")
        W = torch.linalg.solve_triangular(L, J[:, d], upper=False)
        H = H + W.T @ W
    return H


def off_data(model, X: torch.Tensor) -> dict:
    """Where a path X [M, A] leaves the training data: ``off_data_points``, how many of its points are off the data
    (the dynamics GP's posterior variance there above ``OFF_DATA_VARIANCE`` of its prior, the largest over the
    latent dimensions), and ``farthest_from_data``, the largest distance of a path point to its nearest training
    latent.

    The conditional objective (Eq. (25)) charges a step r^2 / sigma^2 near the data, sigma^2 the dynamics noise,
    and r^2 / k(x, x) where the dynamics GP is at its prior: with a small noise (one at its floor) its optimum
    may leave the data, as the paper observes for the reverse transitions (Sec. V-B), and far from it. Measured
    on the generation benchmark's 2-D model fitted to the training rule (noise 3.8e-7, 1e-4 of its steps'
    variance; 10 far pairs, 40 points): 9 of the 10 paths have 5-20 points off the data, up to 3.3-37.3 from it,
    where the geodesics stay within 0.38-0.64; that far out the float64 Lorentz coordinates (~e^r / 2) no longer
    give a gradient to trust (docs/math.md, "Conditional optimization")."""
    with torch.no_grad():
        post_x = model.dynamics_posterior()
        X = X.detach()
        var = post_x.variance(X)  # [M, D]
        prior = model.kernel_x.diag(X)[:, None]
        off = (var > OFF_DATA_VARIANCE * prior).any(-1)
        near = model.manifold.dist(X, model.latent.detach()).min(1).values
    return {"off_data_points": int(off.sum()), "farthest_from_data": float(near.max())}


def observation_log_prob(model, X: torch.Tensor) -> torch.Tensor:
    """The first term of Eq. (25) at Y* = the posterior mean: -Dy/2 log|Sigma_Y(X*)| for a path X [M, A]
    (Sigma_Y the joint predictive covariance of its M outputs, noise included). Differentiable in X."""
    post_y = model.posterior()
    Dy = model.Y.shape[1]
    Kyy, ks = _gram_pair(model.kernel_y, X, post_y.inputs)
    Sy = post_y.covariance(X, Kyy, ks)[0] + post_y.noise * torch.eye(X.shape[0], dtype=X.dtype, device=X.device)
    return -0.5 * Dy * _logdet(0.5 * (Sy + Sy.T), "predictive covariance of the path")


#: Points perturbed together in :func:`observation_curvature_blocks` are this many apart along the path.
COLORS = 3


def observation_curvature_blocks(model, X: torch.Tensor, free_idx: torch.Tensor, colors: int = COLORS,
                                 h: float = 1e-6) -> torch.Tensor:
    """The D x D diagonal blocks [F, D, D] of the negated observation term's Hessian at the free points of a
    path X [M, A], in their local charts, each projected onto the positive semi-definite cone (eigenvalues
    below 0 set to 0).

    By forward differences of the term's gradient: the points ``colors`` apart along the path are moved
    together (one direction at a time), so 1 + colors x D gradients give every block; a block also picks
    up its coupling to the points ``colors``, 2 ``colors``, ... away, which the joint covariance makes
    small next to its own curvature. The term is what makes the path's Hessian stiff (a point moved off the
    data, or onto its neighbour, changes log|Sigma_Y| by orders of magnitude more than the dynamics term),
    and not a sum of per-point terms: the points' marginal variances miss it.
    """
    M = model.manifold
    F, D = free_idx.numel(), model.latent_dim
    B = X[free_idx].detach()
    V = M.basis(B)

    def gradient(delta):
        d = delta.detach().clone().requires_grad_(True)
        with torch.enable_grad():
            P = X.detach().index_put((free_idx,), chart_points(M, B, V, d))
            (g,) = torch.autograd.grad(-observation_log_prob(model, P), [d])
        return g

    zero = torch.zeros(F, D, dtype=X.dtype, device=X.device)
    g0 = gradient(zero)
    blocks = torch.zeros(F, D, D, dtype=X.dtype, device=X.device)
    for c in range(min(int(colors), F)):
        for d in range(D):
            step = zero.clone()
            step[c::colors, d] = h
            blocks[c::colors, :, d] = ((gradient(step) - g0) / h)[c::colors]
    blocks = 0.5 * (blocks + blocks.transpose(1, 2))
    w, Q = torch.linalg.eigh(blocks)
    return Q @ torch.diag_embed(w.clamp_min(0.0)) @ Q.transpose(1, 2)


def conditional_objective(model, X: torch.Tensor, parts: bool = False, dynamics_posterior=None):
    """log p(Y* | X*, Y, X) + log p(X* | X) (up to constants of X*) for a path X [M, A] (``dynamics_posterior``:
    as in :func:`conditional_dynamics_log_prob`)."""
    obs = observation_log_prob(model, X)
    dyn, vol = conditional_dynamics_log_prob(model, X, dynamics_posterior)
    total = obs + dyn + vol
    if parts:
        return total, {"observation": float(obs.detach()), "dynamics": float(dyn.detach()), "volume": float(vol.detach())}
    return total


def initial_path(model, fixed: dict, steps: int) -> torch.Tensor:
    """Geodesic segments [steps, A] through the fixed points {index: point}."""
    idx = sorted(fixed)
    pieces = []
    for i, j in zip(idx[:-1], idx[1:]):
        seg = model.manifold.geodesic(fixed[i], fixed[j], j - i + 1)
        seg[0], seg[-1] = fixed[i], fixed[j]
        pieces.append(seg if not pieces else seg[1:])
    return torch.cat(pieces).detach()


def _fixed_points(model, start, goal, steps: int, via) -> dict:
    from gphdm.generation.endpoints import resolve_point

    fixed = {0: start, steps - 1: goal}
    if via is None:
        return fixed
    items = via.items() if isinstance(via, dict) else via
    try:
        items = list(items)
    except TypeError:
        raise GPHDMError("via must be a dict {index: point} or a list of (index, point) pairs") from None
    for item in items:
        try:
            i, p = item
        except (TypeError, ValueError):
            raise GPHDMError("via must be a dict {index: point} or a list of (index, point) pairs") from None
        if isinstance(i, bool) or not isinstance(i, int) or not 0 < i < steps - 1:
            raise GPHDMError(f"via index {i!r} must be an integer between 1 and steps - 2 = {steps - 2}")
        if i in fixed:
            raise GPHDMError(f"via index {i} is given twice")
        fixed[i] = resolve_point(model, p, f"via point {i}")
    return fixed


#: The dynamics-noise continuation of :func:`conditional_path`: its first stage's noise is the variance of
#: the training steps (per latent dimension), each next stage's this factor smaller, down to the model's own.
CONTINUATION_FACTOR = 10.0
#: The objective-change rule of the continuation's earlier stages (relative, over WINDOW iterations); the last
#: stage, the model's own objective, has the caller's ``ftol``.
CONTINUATION_FTOL = 1e-4
#: The cap on each earlier stage's iterations (the last stage has the caller's ``iterations``): a stage that
#: reaches it hands its path on unconverged (its record says so). Measured on the benchmark's three 1,338-1,346
#: point models, the earlier stages took 20-260 iterations; on the 19,860-sample sparse model the fourth took
#: 641-656 of the 1,000 that the stages then shared, and the model's own stage never ran.
CONTINUATION_STAGE_ITERATIONS = 300


def training_steps_variance(posterior) -> torch.Tensor:
    """[D] the variance of the training steps (a dynamics posterior's targets) in each latent dimension; 0 when
    there is a single step (no spread to take)."""
    steps = posterior.targets.detach()
    return steps.var(0) if steps.shape[0] > 1 else torch.zeros_like(steps[0])


def continuation_noises(model, factor: float = CONTINUATION_FACTOR, noise: torch.Tensor | None = None) -> list[torch.Tensor]:
    """The dynamics noise variances [D] of the continuation's stages before the path's own (possibly none):
    per latent dimension d, max(sigma_d^2, v_d / factor^k) for k = 0, 1, ... (v_d the variance of dimension d of
    the training steps, sigma_d^2 the path's noise: ``noise``, default the model's), as long as some dimension is
    still above its noise by more than ``factor`` (default CONTINUATION_FACTOR, 10); the stage after the last is
    at that noise."""
    factor = number(factor, "continuation factor")
    if not factor > 1.0:
        raise GPHDMError(f"continuation factor must be above 1 (a factor by which the noise falls per stage), got {factor:g}")
    post_x = model.dynamics_posterior()
    noise = post_x.noise.detach() if noise is None else noise
    v = training_steps_variance(post_x)
    stages, level = [], v.clone()
    while bool((level > factor * noise).any()):
        stages.append(torch.maximum(level, noise))
        level = level / factor
    return stages


def dynamics_posterior_with_noise(model, own, noise: torch.Tensor, what: str = "continuation"):
    """(posterior, jitter): the dynamics prior's posterior given the training latents with the noise variances
    ``noise`` [D] in place of the model's (the same GP, kernel and training steps: ``own.targets``, of the model's
    posterior ``own``), and the largest Cholesky jitter its factorizations needed (0.0 if none). ``what`` names
    the use in an error message."""
    with torch.no_grad(), record_jitter() as jitter:
        X_in = model.latent[model.step_src]
        post = model.gp_x.posterior(model.kernel_x, X_in, own.targets, noise, f"dynamics kernel matrix ({what})")
    return post, jitter.max


#: What a path's or an embedding's dynamics noise is (``info["dynamics_noise_from"]``) when it is the model's.
FITTED_NOISE = "the model's fitted noise"


def steps_noise_label(fraction: float) -> str:
    """What the noise of :func:`steps_noise_posterior` is, for ``info["dynamics_noise_from"]``."""
    return f"the training steps' variance x {fraction:g}"


#: model -> (the model's dynamics posterior, fraction, posterior with that noise, noise, jitter): one factorization
#: per model and fraction, rebuilt when the model's own posterior is (its parameters changed).
_STEPS_NOISE_POSTERIORS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def steps_noise_posterior(model, fraction: float, what: str):
    """(posterior, noise [D], jitter): the dynamics posterior with the noise max(sigma_d^2, fraction v_d) per latent
    dimension, v_d the variance of the training steps (:func:`training_steps_variance`), sigma_d^2 the model's
    noise: the noise of a motion the model has not seen (a generated path's with ``dynamics_noise``, a new motion's
    embedding). Cached per model and fraction. ``what`` names the use in an error message."""
    own = model.dynamics_posterior()
    hit = _STEPS_NOISE_POSTERIORS.get(model)
    if hit is not None and hit[0] is own and hit[1] == fraction:
        return hit[2:]
    noise = torch.maximum(own.noise.detach(), fraction * training_steps_variance(own))
    post, jitter = dynamics_posterior_with_noise(model, own, noise, what)
    _STEPS_NOISE_POSTERIORS[model] = (own, fraction, post, noise, jitter)
    return post, noise, jitter


def conditional_path(model, start: torch.Tensor, goal: torch.Tensor, steps: int = 50, via=None,
                     iterations: int = DEFAULT_ITERATIONS, ftol: float = FTOL, return_info: bool = False,
                     precondition: bool = True, continuation: bool | float = True, dynamics_noise="model"):
    """The conditionally optimized path [steps, A] from ``start`` to ``goal`` (both kept exactly).

    ``via``: intermediate points, a dict {index: point or class name} (or (index, point) pairs), also
    kept fixed. The indices are of this path; ``model.generate`` then retimes it (its default timing), after
    which a via point lies on the motion's path but not necessarily at its index (``motion.latent_raw`` keeps
    this path; ``timing="raw"`` keeps the indices). The free points start on the geodesics through the
    fixed ones and are optimized with L-BFGS in their local charts (:mod:`gphdm.generation._path_optimizer`):
    at most ``iterations`` iterations on the model's objective (and at most ``CONTINUATION_STAGE_ITERATIONS``
    (300), and ``iterations``, in each earlier stage of the continuation), converged once the model's objective
    changes by less than ``ftol`` (relative) over 10 iterations.

    ``continuation`` (default True): where the model's dynamics noise is small next to the variance of its
    training steps (a noise at its floor, sigma^2 = 1e-4 of the steps' variance, is common), the dynamics
    density is nearly a hard constraint off the data and the path creeps: the path is first optimized under
    the same dynamics prior with larger noises (:func:`continuation_noises`: from the steps' variance down by
    10 per stage, each stage to a relative change of ``CONTINUATION_FTOL`` (1e-4), started from the last),
    then under the model's own, which alone gives the result, its rule and ``converged``; a model whose
    noise is within 10x of the steps' variance has no earlier stage. Measured on the generation benchmark's
    3-D reversed model (noise 2.6e-7, 2,200-21,600x below the steps' variance; 10 far pairs, 40 points):
    without it 4 of 10 reached the rule within 1,000 iterations; with it (and :func:`dynamics_gauss_newton`)
    10 of 10, at higher objectives where both converged (e.g. LD -> ET 5,503 against 2,373 at the cap
    without). ``info["stages"]`` records each stage's noise, iterations and stop (and the jitter its posterior
    needed, where one did). A number instead of True is the
    factor between stages: on the 19,860-sample sparse model of ``benchmarks/sparse.py`` (3 far pairs) 3 brought
    3 of 3 to the rule (7.6-16.0 s) where 10 brought 1 of 3; on the built-in 2-D model it ended ET -> FH at -189,582
    (1,281 with 10) and Qu -> PF at -110,827 (its other eight pairs 2,349-3,523); on the 3-D reversed model 10 of
    10 with either.

    ``precondition`` (default True): L-BFGS's initial inverse Hessian is the inverse of a curvature of the
    objective on the free points, rebuilt every 5 iterations, in two stages. First the dynamics term's
    Gauss-Newton curvature (:func:`dynamics_gauss_newton`: its steps are the soft directions along
    the path, variance ~ the dynamics noise); once the objective's relative change over 10 iterations is
    at most ``OBSERVATION_CURVATURE_AFTER`` (1e-3), also the observation term's diagonal blocks
    (:func:`observation_curvature_blocks`), the stiff directions off the data and onto a neighbour, which
    the dynamics curvature lacks and L-BFGS's memory learns only slowly. Measured on the generation
    benchmark's 2-D reversed model (10 far pairs, 40 points): the dynamics curvature alone reached the rule
    on 0 of 10 pairs within 200 iterations (~450 on one pair that was let run); both from the start, on
    10 of 10 but at lower objectives (the points snap onto the data before the dynamics have ordered
    them: 5,490 on average against 5,604); in two stages, 10 of 10 at the higher ones. False: the scalar
    scaling. With ``return_info``, also a dict of the objective's terms, the iterations run (all stages),
    whether it converged and why it stopped, the preconditioner and the iteration (counted over all stages)
    from which the last stage had both terms (``observation_curvature_from``; None if never), how much of
    the path is off the data (:func:`off_data`: ``off_data_points``, ``farthest_from_data``) and the dynamics
    noise of the objective (``dynamics_noise``, ``dynamics_noise_from``).

    ``dynamics_noise``: the dynamics prior's noise in the objective: "model" (the default, the paper's Eq. (25):
    the model's fitted noise) or a fraction f > 0 of the training steps' variance, per latent dimension
    max(f v_d, sigma_d^2) (as the embeddings of new motions take it, :mod:`gphdm.recognition.embedding`: a
    generated motion is not a training one, and the fit drives the fitted noise to its floor). Measured on the
    generation benchmark's 2-D model fitted to the training rule (10 far pairs, 40 points, 2 threads): with the
    model's noise 0 of 10 reach the rule and 9 of 10 leave the data (:func:`off_data`); with f = 1, 10 of 10 in
    290-548 iterations (13.8-26.6 s), 9 of 10 with no point off the data (the tenth 5, within 1.28 of it); under
    the model's noise their dynamics log-density beats the geodesic's on 2 of 10 (docs/math.md).
    """
    if not model.dynamics:
        raise GPHDMError(
            f"method 'conditional' needs a model with a dynamics prior; {model.name} has none (train with dynamics=True)"
        )
    iterations = integer(iterations, "iterations")
    ftol = number(ftol, "ftol")
    steps = int(steps)
    fixed = _fixed_points(model, start, goal, steps, via)
    X0 = initial_path(model, fixed, steps)
    own, target_noise, noise_from, target_jitter = _path_dynamics(model, dynamics_noise)
    free = torch.ones(steps, dtype=torch.bool)
    free[sorted(fixed)] = False
    free_idx = torch.nonzero(free)[:, 0]
    noise_info = {"dynamics_noise": [float(v) for v in target_noise.reshape(-1)], "dynamics_noise_from": noise_from}
    if free_idx.numel() == 0 or iterations == 0:
        value, parts = conditional_objective(model, X0, parts=True, dynamics_posterior=own)
        info = {"objective": float(value.detach()), "iterations": 0, "converged": free_idx.numel() == 0,
                "returned_start": True, "stop_reason": "no free points" if free_idx.numel() == 0 else
                "iterations=0: the starting path", "stages": [], **parts, **off_data(model, X0), **noise_info}
        return (X0, info) if return_info else X0
    factor = CONTINUATION_FACTOR if continuation is True else continuation
    noises = continuation_noises(model, factor, target_noise) if continuation is not False else []
    plan = [(*dynamics_posterior_with_noise(model, own, n), n, CONTINUATION_FTOL) for n in noises]
    plan.append((own, target_jitter, target_noise, ftol))
    D = model.latent_dim
    cols = (free_idx[:, None] * D + torch.arange(D)[None, :]).reshape(-1)

    def run_stage(post_x, X_start, stage_ftol, budget):
        stage = {"from": None}
        settled = StoppingRule(ftol=OBSERVATION_CURVATURE_AFTER, gtol=0.0, window=WINDOW, scale=1e-300)

        def curvature(P, history):
            with torch.no_grad():
                H = dynamics_gauss_newton(model, P, post_x)[cols.to(P.device)][:, cols.to(P.device)]
            if stage["from"] is None and settled.converged(history, math.inf) is not None:
                stage["from"] = len(history) - 1
            if stage["from"] is None:
                return H
            return H + torch.block_diag(*observation_curvature_blocks(model, P, free_idx.to(P.device)))

        X, info = minimize_path(model.manifold, X_start, free_idx,
                                lambda P: -conditional_objective(model, P, dynamics_posterior=post_x), budget,
                                ftol=stage_ftol, curvature=curvature if precondition else None,
                                refresh=CONDITIONAL_REFRESH)
        info.pop("history")
        return X, info, stage["from"]

    X, used, records, events, observation_from = X0, 0, [], {}, None
    counted = ("evaluations", "nonfinite_trials", "restarts", "nondescent_restarts", "pairs_skipped",
               "wolfe_curvature_unmet", "preconditioner_failures")
    with contextlib.ExitStack() as frozen:  # the kernels' splines built once per call, not per evaluation
        for kernel in (model.kernel_y, model.kernel_x):
            frozen.enter_context(kernel.fixed_hyperparameters())
        for k, (post_x, jitter, noise, stage_ftol) in enumerate(plan):
            last = k == len(plan) - 1
            budget = iterations if last else min(iterations, CONTINUATION_STAGE_ITERATIONS)
            X, info, from_ = run_stage(post_x, X, stage_ftol, budget)
            records.append({"noise": [float(v) for v in noise.reshape(-1)], "iterations": info["iterations"],
                            "converged": info["converged"], "stop_reason": info["stop_reason"]})
            if jitter:  # the raised-noise posterior's factorization needed jitter (the model's own: prediction_jitter)
                records[-1]["jitter"] = jitter
            for key in counted:
                events[key] = events.get(key, 0) + int(info.get(key, 0))
            if last and from_ is not None:
                observation_from = used + from_
            used += info["iterations"]
    info.update(events)
    info["iterations"] = used
    info["returned_start"] = used == 0
    info["stages"] = records
    if noises:
        info["continuation"] = (f"{len(noises)} stage(s) with the dynamics noise raised (from the training steps' "
                                f"variance down by {factor:g} per stage, each to a relative change of "
                                f"{CONTINUATION_FTOL:g} or {CONTINUATION_STAGE_ITERATIONS} iterations), then the "
                                f"model's own noise")
    else:
        info["continuation"] = ("none (off)" if continuation is False else
                                f"none (the model's dynamics noise is within {factor:g}x of its steps' variance)")
    if precondition:
        info["preconditioner"] = (f"the dynamics' Gauss-Newton curvature (the steps' joint covariance), then also the "
                                  f"observation term's diagonal blocks (from a relative change of "
                                  f"{OBSERVATION_CURVATURE_AFTER:g} over {WINDOW} iterations), rebuilt every "
                                  f"{CONDITIONAL_REFRESH} iterations")
        info["observation_curvature_from"] = observation_from
    else:
        info.pop("preconditioner_failures", None)
        info["preconditioner"] = "none (scalar L-BFGS scaling)"
    if return_info:
        value, parts = conditional_objective(model, X, parts=True, dynamics_posterior=own)
        return X, {"objective": float(value.detach()), **info, **parts, **off_data(model, X), **noise_info}
    return X


def _path_dynamics(model, dynamics_noise):
    """(posterior, noise [D], what it is, jitter) of the dynamics prior in the path's objective
    (:func:`conditional_path`'s ``dynamics_noise``)."""
    own = model.dynamics_posterior()
    if isinstance(dynamics_noise, str):
        if dynamics_noise != "model":
            raise GPHDMError(f'dynamics_noise must be "model" or a fraction of the training steps\' variance, '
                             f"got {dynamics_noise!r}")
        return own, own.noise.detach(), FITTED_NOISE, 0.0
    fraction = number(dynamics_noise, "dynamics_noise", allow_zero=False)
    if own.targets.shape[0] < 2:
        raise GPHDMError("dynamics_noise as a fraction of the training steps' variance needs at least two training "
                         'steps; this model has one (use dynamics_noise="model")')
    post, noise, jitter = steps_noise_posterior(model, fraction, "the path's dynamics prior (dynamics_noise)")
    return post, noise, steps_noise_label(fraction), jitter
