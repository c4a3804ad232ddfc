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
