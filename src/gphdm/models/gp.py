"""Exact Gaussian-process marginal likelihoods with a hand-written backward pass (paper eq. GPLVM).

log N(Y; 0, K) = -1/2 [Dy log|K| + tr(K^-1 Y Y^T) + N Dy log 2 pi] over the Dy columns of Y.
The gradient dK = 1/2 (alpha alpha^T - Dy K^-1), alpha = K^-1 Y, comes from one Cholesky factor and
one Cholesky inverse: about three forward factorizations in all, where autograd through
``torch.linalg.cholesky`` costs about eight.
"""

from __future__ import annotations

import math

import torch

from gphdm.errors import NumericalError

JITTERS = (0.0, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2)


def cholesky_with_jitter(K: torch.Tensor, what: str = "kernel matrix"):
    """Lower Cholesky factor of K, adding escalating jitter (relative to the mean diagonal) on failure.

    Returns (L, jitter). Raises :class:`NumericalError` naming ``what`` if even 1e-2 fails or K has
    non-finite entries (never a silent NaN).
    """
    if not torch.isfinite(K).all():
        raise NumericalError(f"{what} has non-finite entries (NaN or inf): the parameters diverged")
    scale = K.detach().diagonal().mean().abs().clamp_min(1e-300)
    eye = torch.eye(K.shape[-1], dtype=K.dtype, device=K.device)
    for rel in JITTERS:
        jitter = rel * scale
        L, info = torch.linalg.cholesky_ex(K + jitter * eye if rel else K)
        if int(info) == 0:
            return L, float(jitter)
    raise NumericalError(f"Cholesky factorization of the {what} failed even with jitter {JITTERS[-1]:g} x mean diagonal")


class _GaussianLogLik(torch.autograd.Function):
    @staticmethod
    def forward(ctx, K, Y, what):
        L, _ = cholesky_with_jitter(K, what)
        alpha = torch.cholesky_solve(Y, L)
        N, D = Y.shape
        logdet = 2.0 * torch.log(torch.diagonal(L)).sum()
        value = -0.5 * (D * logdet + (Y * alpha).sum() + N * D * math.log(2.0 * math.pi))
        ctx.save_for_backward(L, alpha)
        ctx.D = D
        return value

    @staticmethod
    def backward(ctx, g):
        L, alpha = ctx.saved_tensors
        gK = gY = None
        if ctx.needs_input_grad[0]:
            Kinv = torch.cholesky_inverse(L)
            gK = (0.5 * g) * (alpha @ alpha.T - ctx.D * Kinv)
        if ctx.needs_input_grad[1]:
            gY = -g * alpha
        return gK, gY, None


def gaussian_log_likelihood(K: torch.Tensor, Y: torch.Tensor, what: str = "kernel matrix") -> torch.Tensor:
    """sum_d log N(Y[:, d]; 0, K) for K [N, N] (noise included) and Y [N, Dy]; differentiable in both."""
    return _GaussianLogLik.apply(K, Y, what)


def with_noise(K: torch.Tensor, variance: torch.Tensor) -> torch.Tensor:
    """K + variance * I."""
    return K + variance * torch.eye(K.shape[-1], dtype=K.dtype, device=K.device)
