"""L-BFGS over the free points of a latent path (the conditional path and the pullback geodesic).

Each free point is x_i = Exp_{b_i}(V_{b_i} u_i) in the local chart of its starting position b_i, so the
problem is unconstrained in u (F x D numbers) and :class:`gphdm.optim.LBFGS` applies; the fixed points
stay exactly where they are. It stops when the objective's relative change over the last ``window``
iterations is below ``ftol``, when the largest gradient entry is below ``gtol`` (both: converged), when
``iterations`` were run, or when an iteration fails (the line search found no decrease, also after a
restart along the steepest descent when there was curvature information; or the gradient is zero); the
point reached is kept and the info says why. The path returned is the last accepted point, which is also the lowest: L-BFGS only
accepts points that decrease the objective.
"""

from __future__ import annotations

import math

import torch

from gphdm.optim import LBFGS

#: Relative change of the objective over WINDOW iterations below which a path has converged.
FTOL = 1e-6
WINDOW = 10
GTOL = 1e-9


def minimize_path(manifold, base: torch.Tensor, free_idx: torch.Tensor, objective, iterations: int,
                  ftol: float = FTOL, gtol: float = GTOL, window: int = WINDOW, prepare=None):
    """Minimize ``objective(path) -> 0-d tensor`` over the points ``free_idx`` of ``base`` [M, A].

    ``prepare(path)`` (optional) is called with the detached path before each evaluation (e.g. to
    extend a spline that must cover it). Returns (path, info) with info: iterations, evaluations,
    converged, stop_reason, returned_start, history (the objective after each iteration).
    """
    B = base[free_idx].detach()
    V = manifold.basis(B)  # [F, A, D]
    F, D = B.shape[0], V.shape[-1]

    def assemble(u):
        pts = manifold.exp(B, torch.einsum("fad,fd->fa", V, u.reshape(F, D)))
        return base.index_put((free_idx,), pts)

    def closure(flat):
        u = flat.detach().clone().requires_grad_(True)
        with torch.enable_grad():
            path = assemble(u)
            if prepare is not None:
                prepare(path.detach())
            f = objective(path)
            if not torch.isfinite(f):
                return float("nan"), None, None
            (g,) = torch.autograd.grad(f, [u])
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
    stop = f"iterations {iterations} reached before convergence"
    for it in range(1, int(iterations) + 1):
        if float(opt.state["g"].abs().max()) <= gtol:
            stop, info["converged"] = f"converged: largest gradient entry <= {gtol:g}", True
            break
        result = opt.step(closure)
        if not result.ok:
            stop = f"stopped at iteration {it}: {result.message}"
            break
        history.append(opt.state["f"])
        info["iterations"] = it
        if it >= window:
            old = history[-1 - window]
            if abs(old - history[-1]) <= ftol * max(abs(history[-1]), 1e-300):
                stop, info["converged"] = (f"converged: less than {ftol:g} relative change in {window} iterations"), True
                break
    info["evaluations"] = opt.state["evaluations"]
    info["stop_reason"] = stop
    info["returned_start"] = info["iterations"] == 0
    with torch.no_grad():
        path = assemble(opt.state["x"]).detach()
    return path, info
