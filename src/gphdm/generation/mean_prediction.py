"""Recursive mean prediction with the (hyperbolic) dynamics GP (paper Eq. (24), Sec. IV-A).

From x_1 = start, each next point is the maximizer of the wrapped conditional density of the next step,

    x_{t+1} = argmax  log N(V_{x_t}^T G Log_{x_t}(x_{t+1}); m~*, Sigma~*) + (D - 1) log(|u| / sinh |u|),

with m~*, Sigma~* (diagonal) the dynamics GP's conditional mean and variance of the local step at x_t
(:meth:`GPHDM.dynamics_step`) and u = Log_{x_t}(x_{t+1}). In the local step u~ = V^T G u (|u~| = |u|)
the negated objective

    f(u~) = 1/2 sum_d (u~_d - m~_d)^2 / s_d - (D - 1) log(|u~| / sinh |u~|)

is strictly convex (log(sinh r / r) is convex and increasing in r), so it has one minimizer, found
here by Newton's method with its exact gradient and Hessian (a backtracking step keeps f decreasing),
to a gradient (times the variances: a length) of 1e-12 of the step's scale: no GP evaluation inside, and the answer is
exact. On R^D (and for D = 1) the volume term vanishes and u~ = m~ in closed form.
"""

from __future__ import annotations

import math

import torch

from gphdm._validate import number
from gphdm.errors import GPHDMError
from gphdm.manifolds import Lorentz

__all__ = ["mean_prediction", "step_maximizer"]

#: Newton's stopping rule: |s * grad f| <= NEWTON_TOL * (|m~| + sqrt(mean s)) (a length, as u~), at most
#: NEWTON_STEPS steps.
NEWTON_TOL = 1e-12
NEWTON_STEPS = 50


def _volume_terms(r: float):
    """(h(r), h'(r) / r, h''(r)) of h(r) = log(r / sinh r), by series below r = 1e-3 (h'(r) / r -> -1/3)."""
    if r < 1e-3:
        r2 = r * r
        return -r2 / 6.0 + r2 * r2 / 180.0, -1.0 / 3.0 + r2 / 45.0, -1.0 / 3.0 + r2 / 15.0
    sh = math.sinh(r)
    return math.log(r / sh), (1.0 / r - 1.0 / math.tanh(r)) / r, -1.0 / (r * r) + 1.0 / (sh * sh)


#: step_maximizer's verdicts: the gradient reached Newton's tolerance; no decrease was found along Newton's
#: direction with the gradient within NEAR_FACTOR x the tolerance (the objective's rounding floor: counted and
#: reported, not called solved); neither.
SOLVED, NEAR, UNSOLVED = "solved", "near", "unsolved"
NEAR_FACTOR = 1e3


def step_maximizer(m: torch.Tensor, var: torch.Tensor, dim: int) -> tuple[torch.Tensor, int, str]:
    """The minimizer u~ [D] of f above (``dim`` = D; the volume weight is D - 1), the Newton steps taken,
    and the verdict: ``SOLVED``, ``NEAR`` or ``UNSOLVED`` (see there)."""
    m64 = m.detach().to(torch.float64)
    s = var.detach().to(torch.float64)
    c = float(dim - 1)
    u = m64.clone()
    if c == 0.0:
        return u, 0, SOLVED

    def value(u):
        r = float(u.norm())
        return 0.5 * float((((u - m64) ** 2) / s).sum()) - c * _volume_terms(r)[0]

    tol = NEWTON_TOL * (float(m64.norm()) + math.sqrt(float(s.mean())))
    f = value(u)
    for k in range(NEWTON_STEPS + 1):
        r = float(u.norm())
        _, h1r, h2 = _volume_terms(r)
        grad = (u - m64) / s - c * h1r * u
        if float((grad * s).norm()) <= tol:  # the gradient in length units (times the variances)
            return u, k, SOLVED
        if k == NEWTON_STEPS:
            break
        uu = torch.outer(u, u) / (r * r) if r > 0 else torch.zeros(dim, dim, dtype=torch.float64)
        # Hessian of -c h(|u|): -c [h'' uu^T/r^2 + (h'/r)(I - uu^T/r^2)]; positive definite
        H = torch.diag(1.0 / s) - c * (h2 * uu + h1r * (torch.eye(dim, dtype=torch.float64) - uu))
        step = torch.linalg.solve(H, grad)
        t = 1.0
        while True:  # backtracking: f is convex, the full step almost always decreases it
            trial = u - t * step
            ft = value(trial)
            if ft <= f + 1e-13 * abs(f):  # (near the minimum, f changes below its rounding)
                break
            t *= 0.5
            if t < 1e-8:  # no decrease along Newton's direction: keep u, say how near the minimum it is
                return u, k, NEAR if float((grad * s).norm()) <= NEAR_FACTOR * tol else UNSOLVED
        u, f = trial, ft
    return u, NEWTON_STEPS, UNSOLVED


def _next_point(model, x: torch.Tensor):
    M = model.manifold
    m, var = model.dynamics_step(x[None])
    m, var = m[0], var[0]
    if not isinstance(M, Lorentz):
        u, k, verdict = m.detach(), 0, SOLVED  # the volume term is 0: the Gaussian's maximizer is exact
    else:
        u, k, verdict = step_maximizer(m, var, M.dim)
    with torch.no_grad():
        nxt = M.project_point(M.exp(x, M.from_local(x, u.to(x.dtype))))
    return nxt, k, verdict


#: A rollout has come to rest when a step is shorter than this fraction of the median training step.
REST_FRACTION = 0.02


def mean_prediction(model, start: torch.Tensor, steps: int = 50, tol: float = 1e-6, goal: torch.Tensor | None = None,
                    goal_tol: float | None = None, return_info: bool = False) -> torch.Tensor:
    """A latent path [<= steps, A] from ``start`` by recursive mean prediction.

    Each point is the exact maximizer of the step's wrapped density (Newton, see the module).
    Generation stops after ``steps`` points, or after the first step shorter than ``REST_FRACTION`` x the median training step (or ``tol``, if larger): the dynamics came to rest, and
    ``info["stop_reason"]`` says so; ``info["came_to_rest"]`` is then True, ``info["rest_point"]`` is where
    (the last point's coordinates) and ``info["rest_nearest_class"]`` / ``["rest_distance_to_class"]`` the
    nearest class with data and how far. An optional ``goal`` is not enforced (mean prediction cannot
    aim): the path only stops early once it comes within ``goal_tol`` of it (default: the median
    training step length).
    """
    if not model.dynamics:
        raise GPHDMError(f"method 'mean' needs a model with a dynamics prior; {model.name} has none (train with dynamics=True)")
    tol = number(tol, "tol")
    M = model.manifold
    median_step = float(model.dynamics_posterior().targets.norm(dim=-1).median())
    if goal is not None and goal_tol is None:
        goal_tol = median_step
    rest = max(float(tol), REST_FRACTION * median_step)
    path = [start.detach().clone()]
    stop = f"{int(steps)} points"
    newton, unsolved, near, at_rest = 0, 0, 0, False
    for _ in range(int(steps) - 1):
        x = path[-1]
        nxt, k, verdict = _next_point(model, x)
        newton += k
        unsolved += verdict == UNSOLVED
        near += verdict == NEAR
        step = float(M.pointwise_dist(x, nxt))
        path.append(nxt)
        if step < rest:
            stop = (f"the dynamics came to rest after {len(path)} points (step {step:.2g} < {REST_FRACTION:g} x the "
                    f"median training step {median_step:.2g}); start where the training motions move, e.g. "
                    "inside a trajectory rather than at its anchored end")
            at_rest = True
            break
        if goal is not None and float(M.pointwise_dist(nxt, goal)) <= goal_tol:
            stop = f"reached the goal's neighbourhood after {len(path)} points"
            break
    out = torch.stack(path)
    if return_info:
        # each point is the exact maximizer (Newton to a 1e-12 gradient): converged unless one was not reached;
        # steps stopped at the rounding floor within NEAR_FACTOR x the tolerance are counted and said
        info = {"iterations": newton, "converged": unsolved == 0, "stop_reason": stop, "points": len(path),
                "came_to_rest": at_rest, "steps_near_tolerance": near}
        if at_rest:  # where: the last point, and the nearest class with data (its Frechet-mean point)
            from gphdm.generation.endpoints import class_point, classes_with_data

            names = classes_with_data(model)
            d = [float(M.pointwise_dist(path[-1], class_point(model, c))) for c in names]
            near = min(range(len(names)), key=d.__getitem__) if names else None
            info["rest_point"] = [float(v) for v in path[-1]]
            if near is not None:
                info["rest_nearest_class"] = names[near]
                info["rest_distance_to_class"] = d[near]
        if unsolved:
            info["stop_reason"] += f"; {unsolved} step(s) did not reach Newton's tolerance in {NEWTON_STEPS} steps"
        if near:
            info["stop_reason"] += (f"; {near} step(s) stopped at the objective's rounding floor, within "
                                    f"{NEAR_FACTOR:g} x Newton's tolerance")
        return out, info
    return out
