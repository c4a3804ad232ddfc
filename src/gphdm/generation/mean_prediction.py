"""Recursive mean prediction with the (hyperbolic) dynamics GP (paper Eq. (24), Sec. IV-A).

From x_1 = start, each next point is the maximizer of the wrapped conditional density of the next step,

    x_{t+1} = argmax  log N(V_{x_t}^T G Log_{x_t}(x_{t+1}); m~*, Sigma~*) + (D - 1) log(|u| / sinh |u|),

with m~*, Sigma~* (diagonal) the dynamics GP's conditional mean and variance of the local step at x_t
(:meth:`GPHDM.dynamics_step`) and u = Log_{x_t}(x_{t+1}). It starts at Exp_{x_t}(V m~*), which maximizes
the Gaussian part (and is the exact answer on R^D, where the volume term vanishes), and is refined with
geoopt's Riemannian Adam.
"""

from __future__ import annotations

import math

import geoopt
import torch

from gphdm._validate import integer, number
from gphdm.errors import GPHDMError
from gphdm.manifolds import Lorentz

__all__ = ["mean_prediction", "step_objective"]


def step_objective(manifold, x: torch.Tensor, p: torch.Tensor, m: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """Negated log wrapped density (up to constants) of next points p [K, A] from x [A] (m, var [D])."""
    u = manifold.log(x.expand_as(p), p)
    ut = manifold.to_local(x.expand_as(p), u)
    r = ut.norm(dim=-1) if not isinstance(manifold, Lorentz) else torch.sqrt((ut * ut).sum(-1) + 1e-300)
    return 0.5 * (((ut - m) ** 2) / var).sum(-1) - manifold.volume_log_ratio(r)


def _next_point(model, x: torch.Tensor, iterations: int, lr_scale: float):
    M = model.manifold
    m, var = model.dynamics_step(x[None])
    m, var = m[0], var[0]
    with torch.no_grad():
        init = M.exp(x, M.from_local(x, m))
    if not isinstance(M, Lorentz) or M.dim == 1 or iterations == 0:
        return init  # the volume term is 0: the Gaussian's maximizer is exact
    scale = float(torch.sqrt((m * m).sum() + var.mean()))
    if scale <= 0 or not math.isfinite(scale):
        return init
    p = geoopt.ManifoldParameter(init[None].clone(), manifold=geoopt.Lorentz())
    opt = geoopt.optim.RiemannianAdam([p], lr=lr_scale * scale)
    best_val, best = math.inf, init
    for it in range(iterations + 1):
        f = step_objective(M, x, p, m, var).sum()
        val = float(f.detach())
        if math.isfinite(val) and val < best_val:
            best_val, best = val, p.detach()[0].clone()
        if it == iterations or not math.isfinite(val):
            break
        (g,) = torch.autograd.grad(f, [p])
        p.grad = g
        opt.step()
        opt.zero_grad(set_to_none=True)
    return M.project_point(best)


#: A rollout has come to rest when a step is shorter than this fraction of the median training step.
REST_FRACTION = 0.02


def mean_prediction(model, start: torch.Tensor, steps: int = 50, iterations: int = 30, lr: float = 0.05,
                    tol: float = 1e-6, goal: torch.Tensor | None = None, goal_tol: float | None = None,
                    return_info: bool = False) -> torch.Tensor:
    """A latent path [<= steps, A] from ``start`` by recursive mean prediction.

    ``iterations``: Riemannian Adam steps per point (learning rate ``lr`` times the size of the
    predicted step). Generation stops after ``steps`` points, or after the first step shorter than
    ``REST_FRACTION`` x the median training step (or ``tol``, if larger): the dynamics came to rest, and
    ``info["stop_reason"]`` says so. An optional ``goal`` is not enforced (mean prediction cannot
    aim): the path only stops early once it comes within ``goal_tol`` of it (default: the median
    training step length).
    """
    if not model.dynamics:
        raise GPHDMError(f"method 'mean' needs a model with a dynamics prior; {model.name} has none (train with dynamics=True)")
    iterations = integer(iterations, "iterations")
    lr, tol = number(lr, "lr"), number(tol, "tol")
    M = model.manifold
    median_step = float(model.dynamics_posterior().targets.norm(dim=-1).median())
    if goal is not None and goal_tol is None:
        goal_tol = median_step
    rest = max(float(tol), REST_FRACTION * median_step)
    path = [start.detach().clone()]
    stop = f"{int(steps)} points"
    for _ in range(int(steps) - 1):
        x = path[-1]
        nxt = _next_point(model, x, iterations, float(lr))
        step = float(M.pointwise_dist(x, nxt))
        path.append(nxt)
        if step < rest:
            stop = (f"the dynamics came to rest after {len(path)} points (step {step:.2g} < {REST_FRACTION:g} x the "
                    f"median training step {median_step:.2g}); start where the training motions move, e.g. "
                    "inside a trajectory rather than at its anchored end")
            break
        if goal is not None and float(M.pointwise_dist(nxt, goal)) <= goal_tol:
            stop = f"reached the goal's neighbourhood after {len(path)} points"
            break
    out = torch.stack(path)
    if return_info:
        # each point's MLE is a fixed number of Riemannian Adam steps: convergence is not assessed (None)
        return out, {"iterations": int(iterations) * (len(path) - 1), "converged": None, "stop_reason": stop,
                     "points": len(path)}
    return out
