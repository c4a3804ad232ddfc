"""The dynamics prior's curvature in the latent parameters: a preconditioner for training (docs/training.md).

The dynamics prior (Eq. (17), Sec. III-B) holds, per latent dimension d, the Gaussian term
log N(X~_d; 0, A_d^-1) of the local steps, A_d = (K_X + sigma_{x,d}^2 I)^-1. With the steps approximated by the
differences of the chart coordinates, X~_d ~ B v_d (exact on R^D; B the within-trajectory difference
operator), and K_X held fixed, its Hessian in v_d is B' A_d B. Once the dynamics noise is small its
eigenvalues reach 1 / sigma_{x,d}^2 along rough trajectories: those are the objective's stiffest
directions, and a scalar L-BFGS scaling must take steps short enough for them in every direction.
Used as the optimizer's initial inverse Hessian (the likelihood, stress and hyperparameters left to its
curvature pairs), it changes the path to the optimum, not the optimum.

For back-constrained latents, v = U c (:class:`gphdm.models.latents.BackConstrainedLatents`), the matrix
in c is U' B' A_d B U. A small multiple of the identity (``SHIFT`` times the mean diagonal) makes it
definite: B has a null space (each trajectory moved as a whole).

That null space is where this curvature says least: a trajectory translated (or stretched linearly
between its ends) costs the dynamics prior nothing and the ``SHIFT`` an arbitrary amount, while the stress
of its anchored ends and the likelihood hold it. :func:`trajectory_modes` spans those moves, so that the
optimizer can scale them apart from the rest (:class:`gphdm.optim.CoarseSplit`; docs/training.md,
"Where the fit goes").
"""

from __future__ import annotations

import torch

from gphdm.models.gp import cholesky_with_jitter, with_noise

#: Per-trajectory time profiles of the coarse moves: 1 (a translation) and the normalized time s in [0, 1]
#: (the end moved against the start). Measured on hand_grasps(per_grasp=1), 2-D GPHDM, objective after
#: 500 iterations: 206.30 without the split, 208.68 with these two profiles, 208.89 with sin(pi s) and
#: sin(2 pi s) added, 207.26 with four more sine modes (docs/training.md).
MODE_PROFILES = 2

#: The identity's share in the preconditioner, relative to the mean diagonal of B' A B. Measured on
#: hand_grasps(per_grasp=1), 2-D GPHDM, objective after 200 iterations: 1e-2: 184.5, 1e-3: 193.1, 1e-4:
#: 202.4, 1e-5: 200.9, 1e-6: 197.7, 1e-8: 184.7 (without the preconditioner: 154.5).
SHIFT = 1e-4


def dynamics_curvature(model) -> list[torch.Tensor] | None:
    """Lower Cholesky factors, one per latent dimension, of the dynamics prior's Hessian in the model's
    latent parameters (scaled as ``model.loss()``, i.e. / N) plus ``SHIFT`` times its mean diagonal; None
    for a model without dynamics. Raises :class:`gphdm.errors.NumericalError` if a factorization fails."""
    if not model.dynamics:
        return None
    N = model.n_points
    src, dst = model.step_src, model.step_dst
    basis = getattr(model.latent_map, "basis", None)
    with torch.no_grad():
        X = model.latent_matrix().detach()
        K = model.kernel_x(X[src])
        weight = model.resolved_dynamics_weight / N
        factors = []
        for noise in model.noise_x.detach():
            L, _ = cholesky_with_jitter(with_noise(K, noise), "dynamics kernel matrix (preconditioner)")
            A = torch.cholesky_inverse(L)
            BtA = torch.zeros(N, A.shape[1], dtype=A.dtype, device=A.device).index_add_(0, dst, A).index_add_(0, src, -A)
            P = torch.zeros(N, N, dtype=A.dtype, device=A.device).index_add_(1, dst, BtA).index_add_(1, src, -BtA)
            if basis is not None:
                P = basis.T @ P @ basis
            P = weight * 0.5 * (P + P.T)
            P.diagonal().add_(SHIFT * float(P.diagonal().mean()))
            factors.append(cholesky_with_jitter(P, "dynamics curvature (preconditioner)")[0])
    return factors


class CholeskyCurvature:
    """A curvature matrix P = L L' held by its lower Cholesky factor: ``solve(Q)`` = P^-1 Q, ``multiply(Q)`` = P Q."""

    def __init__(self, L: torch.Tensor):
        self.L = L

    def solve(self, Q: torch.Tensor) -> torch.Tensor:
        return torch.cholesky_solve(Q, self.L)

    def multiply(self, Q: torch.Tensor) -> torch.Tensor:
        return self.L @ (self.L.mT @ Q)


class BandedLowRankCurvature:
    """P = T - c V C^-1 V' with T tridiagonal SPD (held banded), V [N, M], C [M, M] SPD: the sparse GP's
    dynamics curvature (:func:`sparse_dynamics_curvature`). Solves by Woodbury,
    P^-1 = T^-1 + T^-1 V G^-1 V' T^-1 with G = C / c - V' T^-1 V, in O(N M^2)."""

    def __init__(self, T_banded, V: torch.Tensor, chol_C: torch.Tensor, c: float, what: str):
        from scipy.linalg import cholesky_banded

        self.T_banded = T_banded  # lower form: row 0 the diagonal, row 1 the sub-diagonal
        self.T_chol = cholesky_banded(T_banded, lower=True)
        self.V, self.chol_C, self.c = V, chol_C, float(c)
        TiV = self._solve_T(V)
        G = (chol_C @ chol_C.T) / self.c - V.T @ TiV
        self.chol_G, _ = cholesky_with_jitter(0.5 * (G + G.T), what)
        self.TiV = TiV

    def _solve_T(self, Q: torch.Tensor) -> torch.Tensor:
        from scipy.linalg import cho_solve_banded

        out = cho_solve_banded((self.T_chol, True), Q.detach().cpu().numpy())
        return torch.from_numpy(out).to(dtype=Q.dtype, device=Q.device)

    def _multiply_T(self, Q: torch.Tensor) -> torch.Tensor:
        d = torch.as_tensor(self.T_banded[0], dtype=Q.dtype, device=Q.device)
        e = torch.as_tensor(self.T_banded[1, :-1], dtype=Q.dtype, device=Q.device)
        out = d[:, None] * Q
        out[1:] += e[:, None] * Q[:-1]
        out[:-1] += e[:, None] * Q[1:]
        return out

    def solve(self, Q: torch.Tensor) -> torch.Tensor:
        TiQ = self._solve_T(Q)
        return TiQ + self.TiV @ torch.cholesky_solve(self.V.T @ TiQ, self.chol_G)

    def multiply(self, Q: torch.Tensor) -> torch.Tensor:
        return self._multiply_T(Q) - self.c * self.V @ torch.cholesky_solve(self.V.T @ Q, self.chol_C)


def curvature_operators(model) -> list | None:
    """The dynamics curvature of :func:`dynamics_curvature`, one operator (``solve``, ``multiply``) per latent
    dimension, for either GP: the exact GP's by Cholesky factors (O(N^3)), a sparse GP's by
    :func:`sparse_dynamics_curvature` (O(N M^2)). None for a model without dynamics."""
    if not model.dynamics:
        return None
    if model.gp_x.name == "sparse":
        return sparse_dynamics_curvature(model)
    return [CholeskyCurvature(L) for L in dynamics_curvature(model)]


def sparse_dynamics_curvature(model) -> list:
    """The dynamics curvature of a model whose dynamics prior is the sparse GP (:mod:`gphdm.models.sparse`).

    The bound's Gaussian term has the covariance Q + s_d I, Q = A'A with A = L_uu^-1 K_uf, whose inverse is
    (I - A' C^-1 A) / s_d, C = s_d I + A A' (Woodbury). With the steps as chart differences B v, the Hessian
    (scaled as the loss: weight / N) is w/(N s_d) (B'B - V C^-1 V'), V = B' A' [N, M]; B'B is tridiagonal
    (each trajectory a path). Plus ``SHIFT`` times its mean diagonal, as the exact one. Free latents: a
    :class:`BandedLowRankCurvature` (O(N M^2)); back-constrained latents (v = U c): the dense R x R matrix
    U' P U by its Cholesky factor (the back-constraint map is dense already)."""
    import numpy as np

    N = model.n_points
    src, dst = model.step_src, model.step_dst
    basis = getattr(model.latent_map, "basis", None)
    gp = model.gp_x
    out = []
    with torch.no_grad():
        X = model.latent_matrix().detach()
        Z = gp.inducing_points().detach()
        _, At = gp.factor(model.kernel_x, Z, X[src], "dynamics kernel matrix (preconditioner)")
        A = At.T  # [M, S]
        AAt = A @ At
        V = torch.zeros(N, A.shape[0], dtype=A.dtype, device=A.device).index_add_(0, dst, A.T).index_add_(0, src, -A.T)
        deg = torch.zeros(N, dtype=A.dtype).index_add_(0, dst.cpu(), torch.ones(dst.shape[0], dtype=A.dtype))
        deg.index_add_(0, src.cpu(), torch.ones(src.shape[0], dtype=A.dtype))
        off = torch.zeros(N, dtype=A.dtype)
        off[src.cpu()] = -1.0  # B'B[t, t + 1] = -1 for each step t -> t + 1 (src = t, dst = t + 1)
        if not bool((dst.cpu() == src.cpu() + 1).all()):
            raise ValueError("steps must join consecutive samples")
        eye = torch.eye(A.shape[0], dtype=A.dtype, device=A.device)
        for s in model.noise_x.detach():
            c = model.resolved_dynamics_weight / (N * float(s))
            chol_C, _ = cholesky_with_jitter(float(s) * eye + AAt, "dynamics curvature (preconditioner)")
            W = torch.linalg.solve_triangular(chol_C, V.T, upper=False)  # [M, N]: V C^-1 V' = W'W
            if basis is not None:
                UV = basis.T @ W.T  # [R, M]
                TU = deg[:, None].to(basis) * basis
                TU[1:] += off[:-1, None].to(basis) * basis[:-1]
                TU[:-1] += off[:-1, None].to(basis) * basis[1:]
                P = c * (basis.T @ TU - UV @ UV.T)
                P = 0.5 * (P + P.T)
                P.diagonal().add_(SHIFT * float(P.diagonal().mean()))
                out.append(CholeskyCurvature(cholesky_with_jitter(P, "dynamics curvature (preconditioner)")[0]))
                continue
            diag_h = c * (deg.to(A) - (W * W).sum(0))
            shift = SHIFT * float(diag_h.mean())
            T = np.zeros((2, N))
            T[0] = (c * deg + shift).numpy()
            T[1] = (c * off).numpy()
            out.append(BandedLowRankCurvature(T, V, chol_C, c, "dynamics curvature (preconditioner)"))
    return out


def trajectory_modes(model, profiles: int = MODE_PROFILES) -> torch.Tensor:
    """[R, k] coarse moves of the latents in the model's latent parameters (R rows: samples for free
    latents, basis directions for back-constrained ones): per trajectory, its chart coordinates moved by
    the time profiles 1, s (s the normalized time in [0, 1]) and, for ``profiles`` > 2, sin(j pi s),
    j = 1 .. profiles - 2. One column per trajectory and profile; shared by the latent dimensions."""
    N, f64 = model.n_points, torch.float64
    cols, offset = [], 0
    for T in model.lengths:
        t = torch.linspace(0.0, 1.0, T, dtype=f64)
        shapes = [torch.ones_like(t), t] + [torch.sin(j * torch.pi * t) for j in range(1, profiles - 1)]
        for shape in shapes[:profiles]:
            c = torch.zeros(N, dtype=f64)
            c[offset : offset + T] = shape
            cols.append(c)
        offset += T
    V = torch.stack(cols, 1).to(model.Y.device)
    basis = getattr(model.latent_map, "basis", None)
    return V if basis is None else basis.T @ V
