"""Stationary kernels k(x, z) = sigma^2 kappa(rho(x, z)) on a latent geometry (SPEC Sec. 3).

The Gram matrix costs one pairwise matrix q = (1/2)|x - z|_G^2 (cosh(rho) - 1 on H^D, rho^2 / 2 on
R^D), then one scalar function of it. Its backward pass is written by hand: dK/dq is kept from the
forward pass, and the gradient with respect to the points is a matrix product (dq/dx = -G z on H^D,
x - z on R^D), so no N x M x (D+1) tensor is ever formed and nothing passes through arccosh at
coincident points (the gradient is finite on the diagonal).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gphdm.errors import GPHDMError
from gphdm.kernels.profiles import HeatProfile, RBFProfile
from gphdm.manifolds import Euclidean, Lorentz, Manifold


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GPHDMError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise GPHDMError(f"{name} must be a positive finite number, got {value!r}")
    return v


def radial(manifold: Manifold, q: torch.Tensor):
    """(rho, dq/drho) from q (see :meth:`gphdm.manifolds.Manifold.radial`)."""
    return manifold.radial(q)


def log_kappa(kernel: "StationaryKernel", q: torch.Tensor, coeffs):
    """(log kappa, d log kappa / dq) at q, plain torch operations (differentiable in q and l)."""
    l = kernel.lengthscale
    rho, w = radial(kernel.manifold, q)
    r, dr = kernel.profile.residual(rho, w, l, coeffs)
    logk = r - rho * rho / (2.0 * l * l)
    pos = w > 0
    dlogk = torch.where(pos, (dr - rho / (l * l)) / torch.where(pos, w, torch.ones_like(w)), kernel.profile.dlogk_dq_at_zero(l))
    return logk, dlogk, rho


class _Gram(torch.autograd.Function):
    """K = sigma^2 exp(log kappa(q(X, Z))) with a hand-written, matrix-product backward."""

    @staticmethod
    def forward(ctx, X, Z, log_outputscale, lengthscale, coeffs, kernel):
        with torch.no_grad():
            q = kernel.manifold.half_chordal_sq(X, Z)
            logk, dlogk, rho = log_kappa(kernel, q, coeffs)
            K = torch.exp(logk + log_outputscale)
        ctx.kernel = kernel
        ctx.has_coeffs = coeffs is not None
        ctx.n_coeffs = 0 if coeffs is None else coeffs.shape[0]
        ctx.save_for_backward(X, Z, K, dlogk, rho, lengthscale)
        return K

    @staticmethod
    def backward(ctx, g):
        X, Z, K, dlogk, rho, l = ctx.saved_tensors
        kernel = ctx.kernel
        gK = g * K
        gq = gK * dlogk
        gX, gZ = kernel.manifold.half_chordal_sq_vjp(gq, X, Z)
        g_logsigma = gK.sum()
        g_l = (gK * rho * rho).sum() / l**3  # d/dl of -rho^2 / (2 l^2)
        g_coeffs = None
        if ctx.has_coeffs:
            n = ctx.n_coeffs
            h = kernel.profile.h
            x = (rho / h).reshape(-1)
            j = x.floor().clamp(0, n - 1)
            s = torch.minimum(x - j, torch.ones_like(x))
            w = gK.reshape(-1)
            jl = j.long()
            ncol = kernel.profile.n_coefficients
            g_coeffs = torch.zeros(n, ncol, dtype=K.dtype, device=K.device)
            p = torch.ones_like(s)
            for col in range(ncol):
                g_coeffs[:, col].index_add_(0, jl, w * p)
                p = p * s
        return gX, gZ, g_logsigma, g_l, g_coeffs, None


class StationaryKernel(nn.Module):
    """sigma^2 kappa(rho) with learnable, log-parametrized lengthscale l and outputscale sigma^2.

    Calling ``k(X, Z)`` returns the [N, M] Gram matrix (``Z`` defaults to ``X``); k(x, x) = sigma^2.
    """

    def __init__(self, manifold: Manifold, profile, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__()
        self.manifold = manifold
        self.profile = profile
        self.raw_lengthscale = nn.Parameter(torch.tensor(math.log(_positive(lengthscale, "lengthscale")), dtype=torch.float64))
        self.raw_outputscale = nn.Parameter(torch.tensor(math.log(_positive(outputscale, "outputscale")), dtype=torch.float64))
        self._last_coeff_count = 0

    @property
    def dim(self) -> int:
        return self.manifold.dim

    @property
    def lengthscale(self) -> torch.Tensor:
        return self.raw_lengthscale.exp()

    @lengthscale.setter
    def lengthscale(self, value) -> None:
        with torch.no_grad():
            self.raw_lengthscale.fill_(math.log(_positive(value, "lengthscale")))

    @property
    def outputscale(self) -> torch.Tensor:
        return self.raw_outputscale.exp()

    @outputscale.setter
    def outputscale(self, value) -> None:
        with torch.no_grad():
            self.raw_outputscale.fill_(math.log(_positive(value, "outputscale")))

    def spline(self, rho_max: float):
        """The residual's spline coefficients covering [0, rho_max] (None for closed forms)."""
        c = self.profile.coefficients(rho_max, self.lengthscale)
        self._last_coeff_count = 0 if c is None else c.shape[0]
        return c

    def _rho_max(self, X, Z) -> float:
        if self.profile.closed_form:
            return 0.0
        with torch.no_grad():  # an upper bound on the largest distance, by the triangle inequality
            d = self.manifold.pointwise_dist(X, self.manifold.origin(X.shape[0], dtype=X.dtype, device=X.device))
            e = self.manifold.pointwise_dist(Z, self.manifold.origin(Z.shape[0], dtype=Z.dtype, device=Z.device))
            return float(d.max() + e.max()) if d.numel() and e.numel() else 0.0

    # -- Gram matrices ------------------------------------------------------------------------
    def forward(self, X: torch.Tensor, Z: torch.Tensor | None = None) -> torch.Tensor:
        Z = X if Z is None else Z
        coeffs = self.spline(self._rho_max(X, Z))
        return _Gram.apply(X, Z, self.raw_outputscale, self.lengthscale, coeffs, self)

    def value_and_dq(self, q: torch.Tensor, coeffs=None):
        """(k, dk/dq) at a precomputed q, by plain (twice differentiable) torch operations.

        Used by the pullback metric, where the kernel's derivatives are themselves differentiated.
        """
        if coeffs is None and not self.profile.closed_form:
            rho, _ = radial(self.manifold, q.detach())
            coeffs = self.spline(float(rho.max()) if rho.numel() else 0.0)
        logk, dlogk, _ = log_kappa(self, q, coeffs)
        k = self.outputscale * torch.exp(logk)
        return k, k * dlogk

    def diag(self, X: torch.Tensor) -> torch.Tensor:
        """k(x, x) = sigma^2 for each row of X."""
        return self.outputscale.expand(X.shape[:-1])

    # -- the scalar profile, as a function of the distance ----------------------------------
    def k_rho(self, rho) -> torch.Tensor:
        """k as a function of the geodesic distance rho (k(0) = sigma^2)."""
        rho = torch.as_tensor(rho, dtype=torch.float64)
        return self.value_and_dq(self.manifold.q_of_dist(rho))[0]

    def dk_over_rho(self, rho) -> torch.Tensor:
        """k'(rho) / rho, finite at rho = 0 where it equals k''(0)."""
        rho = torch.as_tensor(rho, dtype=torch.float64)
        q = self.manifold.q_of_dist(rho)
        _, dk = self.value_and_dq(q)
        _, w = radial(self.manifold, q)
        # k'(rho) = dk/dq * dq/drho, dq/drho = w (sinh rho or rho)
        ratio = torch.where(rho > 0, w / torch.where(rho > 0, rho, torch.ones_like(rho)), torch.ones_like(rho))
        return dk * ratio

    def k2_at_zero(self) -> torch.Tensor:
        """k''(0), the curvature of the profile at the origin (the pullback metric's Sigma_J scale)."""
        return self.outputscale * self.profile.dlogk_dq_at_zero(self.lengthscale)

    def extra_repr(self) -> str:
        return f"dim={self.dim}, lengthscale={self.lengthscale.item():.4g}, outputscale={self.outputscale.item():.4g}"


class HeatKernel(StationaryKernel):
    """The hyperbolic squared-exponential (heat) kernel on H^dim, exact for every dim >= 1.

    H^1: exp(-rho^2 / 2l^2); H^3: (rho / sinh rho) exp(-rho^2 / 2l^2) (paper eq. hyp_heat3);
    H^2: the integral of eq. hyp_heat2, computed deterministically to ~1e-11 (no Monte Carlo);
    higher dimensions by the recursion k_{D+2} ~ -(1/sinh rho) k_D'. See :mod:`gphdm.kernels.profiles`.
    """

    def __init__(self, dim: int, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__(Lorentz(dim), HeatProfile(dim), lengthscale, outputscale)


class RBFKernel(StationaryKernel):
    """The Euclidean squared-exponential kernel exp(-|x - z|^2 / 2l^2) on R^dim (GPLVM, GPDM)."""

    def __init__(self, dim: int, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__(Euclidean(dim), RBFProfile(dim), lengthscale, outputscale)


def make_kernel(manifold: Manifold, lengthscale: float = 1.0, outputscale: float = 1.0) -> StationaryKernel:
    """The squared-exponential kernel of a geometry: heat kernel on H^D, RBF on R^D."""
    cls = HeatKernel if isinstance(manifold, Lorentz) else RBFKernel
    return cls(manifold.dim, lengthscale=lengthscale, outputscale=outputscale)
