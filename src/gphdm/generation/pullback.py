"""Pullback-metric geodesics (paper Eqs. (29)-(31), Sec. IV-B).

The GP f: latent -> R^Dy has a Gaussian Jacobian with independent rows, J_d ~ N(mu_J[d], Sigma_J), so
the pullback metric J^T J is non-central Wishart with mean

    E[G](x*) = mu_J^T mu_J + Dy Sigma_J            (D x D, local coordinates at x*)

    mu_J    = sum_n alpha_n J_k[n]^T               alpha = (K_Y + s^2 I)^-1 Y
    Sigma_J = -k'(0) I - J_k^T (K_Y + s^2 I)^-1 J_k

with J_k [N, D] the Jacobian of k(x*, x_n) in the local coordinates of x* (x* -> Exp_x*(V_x* t)):
J_k[n] = V_x*^T grad_x* k(x*, x_n) = k'(q_n) V_x*^T dq_n/dx*, where k is written as a function of
q = cosh(rho) - 1 = -1 - <x*, x_n>_L (dq/dx* = -G x_n) on H^D, q = |x* - x_n|^2 / 2 (dq/dx* = x* - x_n)
on R^D, and k'(q) comes from the kernel's 1-D profile (``value_and_dq``), so nothing is differentiated
through arccosh and coincident points are exact. -k'(0) I is d^2 k(x, x') / dx~ dx~' at x = x'.

The discrete curve energy of a path x_0..x_{M-1} is E = sum_i v~_i^T E[G](x_i) v~_i,
v~_i = V_{x_i}^T G Log_{x_i}(x_{i+1}); the spline energy E_spline = sum_i dist(x_i, mid(x_{i-1}, x_{i+1}))^2
keeps the points evenly spread. :func:`pullback_geodesic` minimizes E + lam E_spline over the interior
points with L-BFGS in the points' local charts, starting from the plain geodesic.
"""

from __future__ import annotations

import torch

from gphdm.generation._path_optimizer import REFRESH, difference_operators, minimize_path
from gphdm._validate import integer, number
from gphdm.errors import GPHDMError

__all__ = ["expected_metric", "jacobian_mean", "jacobian_moments", "curve_energy", "spline_energy", "path_curvature", "pullback_geodesic",
           "DEFAULT_LAM", "DEFAULT_ITERATIONS"]

#: Default spline weight, relative to the metric scale: lam = DEFAULT_LAM * s with s the mean of
#: trace(E[G]) / D over the initial (plain-geodesic) path, so that the default does not depend on the
#: units of the data. A kink of size e at one point costs ~2 s e^2 in E and ~1.5 e^2 in E_spline, so
#: with 1.0 both terms weigh alike. The left-point energy alone lets the points bunch where the metric
#: is small and jump over the rest. Measured on a built-in 2-D GPHDM (PE -> MW, 50 points), relative
#: weights 0.1 / 1 / 10 give a longest-to-shortest step ratio of 23 / 9 / 4.6 and an energy of 60 % /
#: 60 % / 73 % of the plain geodesic's; with 1.0 the test models' pullback energies are 36-63 % of it.
DEFAULT_LAM = 1.0
#: The cap on L-BFGS iterations over the interior points (see :mod:`gphdm.generation._path_optimizer`
#: for the stopping rule).
DEFAULT_ITERATIONS = 300


def _spline_coeffs(model, X: torch.Tensor, train: torch.Tensor):
    """The heat kernel's residual spline covering every distance between X and the training latents."""
    k = model.kernel_y
    if k.profile.closed_form:
        return None
    M = model.manifold
    with torch.no_grad():
        rx = M.origin_distance(X).max()
        rt = M.origin_distance(train).max()
        top = float(rx + rt) + 1.0
    with torch.no_grad():
        return k.spline(top).detach()


#: Below this q (distance ~4.5e-5) the kernel is continued linearly from q = _Q_MIN: its 1-D profile,
#: written through rho = arccosh(1 + q) (resp. sqrt(2 q)), has exact values at q = 0 but NaN
#: gradients there (d sqrt(q) / dq = inf), and a path point may coincide with a training latent (a
#: class point of a class with one anchored point is that point). The relative error is ~q_min.
_Q_MIN = 1e-9


def _kernel_value_and_dq(kernel, q: torch.Tensor, coeffs):
    """(k, dk/dq) at q, differentiable in q everywhere (including q = 0)."""
    qc = q.clamp_min(_Q_MIN)
    k, dk = kernel.value_and_dq(qc, coeffs)
    small = q < _Q_MIN
    if bool(small.any()):
        k = torch.where(small, k + dk * (q - qc), k)
    return k, dk


def _kernel_jacobian(model, X: torch.Tensor, coeffs=None):
    """(k(X, X_train) [M, N], J_k [M, N, D]) with J_k[m, n] the local-coordinate gradient of k(x_m, x_n)."""
    Xt = model.posterior().inputs
    M = model.manifold
    q = M.half_chordal_sq(X, Xt)  # [M, N]
    if coeffs is None and not model.kernel_y.profile.closed_form:
        coeffs = _spline_coeffs(model, X, Xt)
    k, dk = _kernel_value_and_dq(model.kernel_y, q, coeffs)
    V = M.basis(X)  # [M, A, D]
    B = torch.einsum("mna,mad->mnd", M.q_grad(X, Xt), V)  # J = V^T (dk * dq/dx*)
    return k, dk.unsqueeze(-1) * B


def jacobian_mean(model, X: torch.Tensor, coeffs=None, J: torch.Tensor | None = None) -> torch.Tensor:
    """mu_J [M, Dy, D], the posterior mean's Jacobian at points X [M, A] in local coordinates (``J``: the
    kernel's Jacobian from :func:`_kernel_jacobian`, when the caller has it)."""
    if J is None:
        _, J = _kernel_jacobian(model, X, coeffs)
    return torch.einsum("mnd,nj->mjd", J, model.posterior().weights)


def jacobian_moments(model, X: torch.Tensor, coeffs=None):
    """(mu_J [M, Dy, D], Sigma_J [M, D, D]) of the GP's Jacobian at points X [M, A], local coordinates."""
    post = model.posterior()
    _, J = _kernel_jacobian(model, X, coeffs)  # [M, N, D]
    Mn, N, D = J.shape
    mu = jacobian_mean(model, X, J=J)
    k2 = model.kernel_y.k2_at_zero()  # dk/dq at q = 0 (negative)
    eye = torch.eye(D, dtype=X.dtype, device=X.device)
    Sigma = -k2 * eye
    # the reduction of the Jacobian's covariance, a signed sum of squares (one term for the exact GP)
    for sign, W in post.reduce(J.permute(0, 2, 1).reshape(Mn * D, N)):  # W [R, M D]
        W = W.reshape(-1, Mn, D)
        Sigma = Sigma - sign * torch.einsum("nmd,nme->mde", W, W)
    return mu, Sigma


def expected_metric(model, X, coeffs=None, chunk: int = 256) -> torch.Tensor:
    """The expected pullback metric E[G] = mu_J^T mu_J + Dy Sigma_J at points X [M, A] -> [M, D, D].

    In the local coordinates of each point (orthonormal basis V_x), batched, any latent dimension and
    both geometries; differentiable in X when X requires grad (else computed without a graph). Large
    batches are processed ``chunk`` points at a time.
    """
    if not torch.is_tensor(X) or not X.requires_grad:
        with torch.no_grad():
            return _expected_metric(model, model.check_latent_points(X, "X"), coeffs, chunk)
    return _expected_metric(model, X, coeffs, chunk)


def _expected_metric(model, X: torch.Tensor, coeffs, chunk: int) -> torch.Tensor:
    squeeze = X.dim() == 1
    X = X.reshape(-1, X.shape[-1])
    if coeffs is None:
        coeffs = _spline_coeffs(model, X, model.posterior().inputs)
    Dy = model.Y.shape[1]
    out = []
    for s in range(0, X.shape[0], chunk):
        mu, Sigma = jacobian_moments(model, X[s:s + chunk], coeffs)
        out.append(torch.einsum("mjd,mje->mde", mu, mu) + Dy * Sigma)
    G = torch.cat(out) if out else X.new_zeros(0, model.latent_dim, model.latent_dim)
    return G[0] if squeeze else G


def _local_velocities(manifold, path: torch.Tensor) -> torch.Tensor:
    """v~_i = V_{x_i}^T G Log_{x_i}(x_{i+1}), i = 0..M-2 ([M-1, D])."""
    return manifold.to_local(path[:-1], manifold.log(path[:-1], path[1:]))


def curve_energy(model, path, coeffs=None, per_segment: bool = False) -> torch.Tensor:
    """Discrete curve energy E = sum_i v~_i^T E[G](x_i) v~_i of a path [M, A] (paper Eq. (30), Sec. IV-B)."""
    grad = torch.is_tensor(path) and path.requires_grad
    if not grad:
        path = model.check_latent_points(path, "path")
    if path.dim() != 2 or path.shape[0] < 2:
        raise GPHDMError(f"path must have shape [M >= 2, {model.manifold.ambient_dim}], got {tuple(path.shape)}")
    with torch.enable_grad() if grad else torch.no_grad():
        v = _local_velocities(model.manifold, path)
        G = expected_metric(model, path[:-1], coeffs)
        e = torch.einsum("md,mde,me->m", v, G, v)
    return e if per_segment else e.sum()


def spline_energy(manifold, path: torch.Tensor) -> torch.Tensor:
    """E_spline = sum_{i=1}^{M-2} dist(x_i, midpoint(x_{i-1}, x_{i+1}))^2 (squared via q, smooth at 0)."""
    if path.shape[0] < 3:
        return path.new_zeros(())
    mid = manifold.midpoint(path[:-2], path[2:])
    rho = manifold.pointwise_dist(path[1:-1], mid)
    return (rho * rho).sum()


def path_curvature(G: torch.Tensor, lam: float, first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """2 D' blockdiag(G_0..G_{M-2}) D + 2 lam S'S: the Hessian of E + lam E_spline in the free points'
    chart coordinates with the metric G [M-1, D, D] held, for the path's first differences D and second
    differences S (:func:`gphdm.generation._path_optimizer.difference_operators`). Exact on R^D, where
    the charts are x = b + u; on H^D it leaves out how the points' tangent bases turn from one point to
    the next (measured on a 5-iteration 2-D model, far from the origin: 28 % of the Hessian's largest
    entry with 15 points, 5 % with 120); an exact Gauss-Newton form (the residuals' Jacobians by autograd)
    took as many iterations on the demo's model and cost more per rebuild."""
    return 2.0 * first.T @ torch.block_diag(*G) @ first + 2.0 * lam * second.T @ second


def pullback_geodesic(model, start: torch.Tensor, goal: torch.Tensor, steps: int = 50, lam: float | None = None,
                      iterations: int = DEFAULT_ITERATIONS, init: torch.Tensor | None = None, ftol: float = 1e-4,
                      precondition: bool = True, return_info: bool = False):
    """A geodesic of the expected pullback metric from ``start`` to ``goal`` with ``steps`` points.

    Minimizes E + lam E_spline (paper Eq. (31), Sec. IV-B) over the interior points (the ends
    stay fixed) with L-BFGS, from the plain geodesic (or ``init`` [steps, A]). ``lam=None`` uses
    DEFAULT_LAM times the mean metric scale trace(E[G]) / D on the initial path. At most
    ``iterations`` iterations; converged once the objective changes by less than ``ftol``
    (relative) over 10 iterations (default 1e-4: on a 2-D GPHDM of the built-in data, 5 far pairs, the
    objective is then within 1e-4 of where ftol=1e-9 takes it). ``precondition`` (default): L-BFGS starts
    each direction from the inverse of the objective's curvature with the metric held
    (:func:`path_curvature`), rebuilt every 10 iterations; False: the scalar scaling, which on the same
    pairs needed 2-7x the iterations and reached a different local minimum on some (2-14 % higher on one
    model, 20 % lower on one pair of five on another; on the tests' claims model retrained 2026-12-20 the
    preconditioned run ended higher on three of five, by 0.4-24 %: tests/test_path_optimizer.py). Returns the path ([steps, A]); with ``return_info`` also a
    dict (energy, spline, lam, iterations, evaluations, converged, stop_reason, preconditioner,
    preconditioner_failures, history of the objective).
    """
    from gphdm.generation.geodesic import geodesic_path

    M = model.manifold
    steps = int(steps)
    iterations = integer(iterations, "iterations")
    ftol = number(ftol, "ftol")
    path0 = geodesic_path(model, start, goal, steps) if init is None else model.check_latent_points(init, "init")
    if path0.shape[0] != steps:
        raise GPHDMError(f"init has {path0.shape[0]} points, expected steps={steps}")
    path0 = path0.detach().clone()
    path0[0], path0[-1] = start, goal
    train = model.posterior().inputs
    coeffs = _spline_coeffs(model, path0, train)
    # radius that the spline covers (a path wandering further would need a new spline)
    with torch.no_grad():
        covered = float(M.origin_distance(train).max()) + 1.0
        if lam is None:
            G0 = expected_metric(model, path0[:-1], coeffs)
            scale = float(torch.diagonal(G0, dim1=-2, dim2=-1).sum(-1).mean()) / model.latent_dim
            lam = DEFAULT_LAM * scale
    lam = number(lam, "lam")
    if steps == 2 or iterations == 0:
        info = {"energy": float(curve_energy(model, path0, coeffs).detach()), "spline": 0.0, "lam": lam,
                "iterations": 0, "history": [], "converged": steps == 2, "returned_start": True,
                "stop_reason": "no free points" if steps == 2 else "iterations=0: the starting geodesic"}
        return (path0, info) if return_info else path0

    free_idx = torch.arange(1, steps)[:-1]
    state = {"coeffs": coeffs}

    def prepare(path):  # a path wandering beyond the spline's range gets a new spline
        c = state["coeffs"]
        if c is not None:
            with torch.no_grad():
                r = float(M.origin_distance(path).max())
            if r + covered > float(c.shape[0] * model.kernel_y.profile.h):
                state["coeffs"] = _spline_coeffs(model, path, train)

    def objective(path):
        return curve_energy(model, path, state["coeffs"]) + lam * spline_energy(M, path)

    first, second = difference_operators(steps, free_idx, model.latent_dim, path0.dtype, path0.device)

    def curvature(path, history):
        return path_curvature(expected_metric(model, path[:-1], state["coeffs"]), lam, first, second)

    path, info = minimize_path(M, path0, free_idx, objective, iterations, ftol=ftol, prepare=prepare,
                               curvature=curvature if precondition else None)
    info["preconditioner"] = (f"energy and spline curvature, rebuilt every {REFRESH} iterations" if precondition
                              else "none (scalar L-BFGS scaling)")
    with torch.no_grad():
        E = float(curve_energy(model, path, state["coeffs"]))
        S = float(spline_energy(M, path))
    if return_info:
        return path, {"energy": E, "spline": S, "lam": lam, **info}
    return path
