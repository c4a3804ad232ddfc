"""L-BFGS over the free points of a latent path (the conditional path and the pullback geodesic).

Each free point is x_i = Exp_{b_i}(V_{b_i} u_i) in the local chart of its starting position b_i, so the
problem is unconstrained in u (F x D numbers) and :class:`gphdm.optim.LBFGS` applies; the fixed points
stay exactly where they are. The iterations and the stopping rule are the one driver of
:mod:`gphdm.optim.driver` (as training's): converged when the objective's relative change over the last
``window`` iterations is below ``ftol`` or the largest gradient entry below ``gtol``, or at the objective's
precision floor (a failed line search right after an iteration that changed it by at most FLOOR x ftol);
not converged when ``iterations`` were run or an iteration fails elsewhere; the point reached is kept and
the info says why. The path returned is the last accepted point, which is also the lowest: L-BFGS only
accepts points that decrease the objective.
"""

from __future__ import annotations

import math

import torch

from gphdm.errors import NumericalError
from gphdm.optim import LBFGS, BlockPreconditioner
from gphdm.optim.driver import StoppingRule, minimize

#: Relative change of the objective over WINDOW iterations below which a path has converged.
FTOL = 1e-6
WINDOW = 10
GTOL = 1e-9
#: A caller's curvature (the preconditioner) is rebuilt at the current path every this many iterations.
REFRESH = 10
#: A line search that finds no decrease right after an iteration that changed the objective by at most
#: this fraction of ftol (relative) stops at the objective's precision floor: converged, and said so.
FLOOR = 1e-3


def difference_operators(n_points: int, free_idx: torch.Tensor, D: int, dtype=torch.float64, device=None):
    """(first, second): the path's steps u_{i+1} - u_i [(n-1) D, F D] and second differences
    u_i - (u_{i-1} + u_{i+1}) / 2 [(n-2) D, F D] as linear maps of the free points' chart coordinates
    (flattened point-major), the fixed points held at zero."""
    F = free_idx.numel()
    col = torch.full((n_points,), -1, dtype=torch.long)
    col[free_idx.cpu()] = torch.arange(F)
    first = torch.zeros(n_points - 1, F, dtype=dtype)
    second = torch.zeros(max(n_points - 2, 0), F, dtype=dtype)
    for i in range(n_points - 1):
        if col[i + 1] >= 0:
            first[i, col[i + 1]] += 1.0
        if col[i] >= 0:
            first[i, col[i]] -= 1.0
    for i in range(1, n_points - 1):
        for j, w in ((i, 1.0), (i - 1, -0.5), (i + 1, -0.5)):
            if col[j] >= 0:
                second[i - 1, col[j]] += w
    eye = torch.eye(D, dtype=dtype)
    return torch.kron(first, eye).to(device), torch.kron(second, eye).to(device)


def _path_preconditioner(H: torch.Tensor) -> BlockPreconditioner | None:
    """H0 = (H + shift I)^-1 for an approximate Hessian H of the path objective in the chart coordinates
    (shift: 1e-6 of its mean diagonal); None where H is not finite or not positive definite."""
    H = 0.5 * (H + H.T)
    if not bool(torch.isfinite(H).all()):
        return None
    shift = 1e-6 * float(torch.diagonal(H).abs().mean()) + 1e-300
    L, info = torch.linalg.cholesky_ex(H + shift * torch.eye(H.shape[0], dtype=H.dtype, device=H.device))
    if int(info) != 0 or not bool(torch.isfinite(L).all()):
        return None
    return BlockPreconditioner([(H.shape[0], lambda q: torch.cholesky_solve(q[:, None], L)[:, 0])])


def chart_points(manifold, B: torch.Tensor, V: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Exp_{b_i}(V_{b_i} u_i) [F, A]: the points at chart coordinates u [F, D] about b_i = B [F, A] with
    bases V [F, A, D] (the optimizer's parametrization of the free points)."""
    return manifold.exp(B, torch.einsum("fad,fd->fa", V, u.reshape(B.shape[0], V.shape[-1])))


def chart_jacobians(manifold, B: torch.Tensor, V: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """J_i = d w_i / d u_i [F, D, D]: how the local coordinates w_i = V_{x_i}^T G Log_{x_i}(Exp_{b_i}(V_{b_i} u'_i))
    at the current points x_i = Exp_{b_i}(V_{b_i} u_i) move with the optimizer's coordinates u'_i near u_i (the
    identity at x_i = b_i). A curvature given in the points' own charts, H, is J^T H J in the optimizer's."""
    F, D = u.shape
    X = chart_points(manifold, B, V, u.detach()).detach()
    with torch.enable_grad():
        v = u.detach().clone().requires_grad_(True)
        w = manifold.to_local(X, manifold.log(X, chart_points(manifold, B, V, v)))
        rows = [torch.autograd.grad(w[:, d].sum(), [v], retain_graph=d < D - 1)[0] for d in range(D)]
    return torch.stack(rows, 1).detach()  # [F, D (w), D (u)]


def minimize_path(manifold, base: torch.Tensor, free_idx: torch.Tensor, objective, iterations: int,
                  ftol: float = FTOL, gtol: float = GTOL, window: int = WINDOW, prepare=None,
                  curvature=None, refresh: int = REFRESH):
    """Minimize ``objective(path) -> 0-d tensor`` over the points ``free_idx`` of ``base`` [M, A].

    ``prepare(path)`` (optional) is called with the detached path before each evaluation (e.g. to
    extend a spline that must cover it). ``curvature(path, history) -> [F D, F D]`` (optional; ``history``
    the objective after each iteration so far) is an SPD
    approximation of the objective's Hessian in the free points' local charts at ``path`` (point-major,
    V_x^T G Log_x); it is carried into the optimizer's coordinates (charts at the starting points,
    :func:`chart_jacobians`: J^T H J) and its inverse is L-BFGS's initial inverse Hessian, rebuilt every
    ``refresh`` iterations; a build that
    fails (not finite, not positive definite) falls back to the scalar scaling until the next and is
    counted. Returns (path, info) with info: iterations, evaluations, converged, stop_reason,
    returned_start, preconditioner_failures (with a curvature), nonfinite_trials (trial steps shortened because
    the objective was not finite there, or a covariance failed to factor), restarts and nondescent_restarts
    (the optimizer's curvature memory discarded), pairs_skipped (steps without positive curvature, their pair
    not kept), wolfe_curvature_unmet (steps accepted on sufficient decrease alone), history (the objective
    after each iteration).
    """
    B = base[free_idx].detach()
    V = manifold.basis(B)  # [F, A, D]
    F, D = B.shape[0], V.shape[-1]

    def assemble(u):
        return base.index_put((free_idx,), chart_points(manifold, B, V, u))

    def closure(flat):
        u = flat.detach().clone().requires_grad_(True)
        try:
            with torch.enable_grad():
                path = assemble(u)
                if prepare is not None:
                    prepare(path.detach())
                f = objective(path)
                if not torch.isfinite(f):
                    return float("nan"), None, None
                (g,) = torch.autograd.grad(f, [u])
        except NumericalError:  # a trial path where a covariance is not finite or not definite: a non-finite trial
            return float("nan"), None, None
        return float(f.detach()), g.detach(), None

    opt = LBFGS(history=20)
    x0 = torch.zeros(F * D, dtype=base.dtype, device=base.device)
    f0, g0, _ = closure(x0)
    history = [f0]
    info = {"iterations": 0, "evaluations": 1, "converged": False, "returned_start": True, "history": history}
    if not math.isfinite(f0) or g0 is None:
        info["stop_reason"] = "the objective is not finite at the starting path"
        return base.detach().clone(), info
    opt.initialize(x0, f0, g0)

    if curvature is not None:
        info["preconditioner_failures"] = 0

    def precondition():
        if curvature is None:
            return
        with torch.no_grad():
            try:
                u = opt.state["x"].reshape(F, D)
                J = torch.block_diag(*chart_jacobians(manifold, B, V, u))
                pre = _path_preconditioner(J.T @ curvature(assemble(opt.state["x"]).detach(), history) @ J)
            except (RuntimeError, ArithmeticError):  # a failed factorization inside the curvature
                pre = None
        opt.preconditioner = pre
        info["preconditioner_failures"] += pre is None

    precondition()
    rule = StoppingRule(ftol=ftol, gtol=gtol, window=window, scale=1e-300, floor=FLOOR)

    def before_step(done):
        if done > 0 and done % refresh == 0:
            precondition()

    def after_step(done):
        info["iterations"] = done

    outcome = minimize(opt, closure, rule, int(iterations), history, before_step=before_step, after_step=after_step)
    stop, info["converged"] = outcome.stop_reason, outcome.converged
    info["evaluations"] = opt.state["evaluations"]
    # the optimizer's events, where the motion's info shows them
    info["nonfinite_trials"] = int(opt.state["nonfinite_trials"])  # trial steps shortened: not finite there
    info["restarts"] = int(opt.state["restarts"])  # failed line searches restarted along the steepest descent
    info["nondescent_restarts"] = int(opt.state.get("nondescent_restarts", 0))
    info["pairs_skipped"] = int(opt.state.get("pairs_skipped", 0))
    info["wolfe_curvature_unmet"] = int(opt.state.get("wolfe_curvature_unmet", 0))
    info["stop_reason"] = stop
    info["returned_start"] = info["iterations"] == 0
    with torch.no_grad():
        path = assemble(opt.state["x"]).detach()
    return path, info
