"""Stationary kernels k(x, z) = sigma^2 kappa(rho(x, z)) on a latent geometry (docs/math.md Sec. 3).

The Gram matrix costs one pairwise matrix q = (1/2)|x - z|_G^2 (cosh(rho) - 1 on H^D, rho^2 / 2 on
R^D), then one scalar function of it. Its backward pass is written by hand: dK/dq is kept from the
forward pass, and the gradient with respect to the points is a matrix product (dq/dx = -G z on H^D,
x - z on R^D), so no N x M x (D+1) tensor is ever formed and nothing passes through arccosh at
coincident points (the gradient is finite on the diagonal).
"""

from __future__ import annotations

import contextlib
import math

import torch
from torch import nn

from gphdm._validate import number
from gphdm.errors import GPHDMError, NumericalError
from gphdm.kernels import _fused, priors
from gphdm.kernels.profiles import HeatProfile, RBFProfile
from gphdm.manifolds import Euclidean, Lorentz, Manifold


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
        ctx.kernel = kernel
        ctx.has_coeffs = coeffs is not None
        ctx.n_coeffs = 0 if coeffs is None else coeffs.shape[0]
        ctx.fused = use_fused(X, kernel.profile)
        ctx.symmetric = Z is X
        with torch.no_grad():
            if ctx.fused:
                K, dlogk, rho = _fused_forward(kernel, X, Z, log_outputscale, lengthscale, coeffs)
            else:
                q = kernel.manifold.half_chordal_sq(X, Z)
                logk, dlogk, rho = log_kappa(kernel, q, coeffs)
                K = torch.exp(logk + log_outputscale)
        ctx.save_for_backward(X, Z, K, dlogk, rho, lengthscale)
        return K

    @staticmethod
    def backward(ctx, g):
        X, Z, K, dlogk, rho, l = ctx.saved_tensors
        kernel = ctx.kernel
        g_coeffs = None
        if ctx.fused:
            if ctx.symmetric and not g.is_contiguous() and g.T.is_contiguous():
                # K(X, X) is symmetric: the loop on g^T yields gq^T, and the gradients with respect to
                # X and Z (the same tensor, summed by autograd) only swap
                g = g.T
            gq, g_logsigma, g_rho2, g_coeffs = _fused_backward(kernel, g, K, dlogk, rho, ctx.n_coeffs)
            g_l = g_rho2 / l**3
        else:
            gK = g * K
            gq = gK * dlogk
            g_logsigma = gK.sum()
            g_l = (gK * rho * rho).sum() / l**3  # d/dl of -rho^2 / (2 l^2)
            if kernel.profile.residual_uses_lengthscale:
                g_l = g_l + _residual_lengthscale_grad(kernel, gK, rho, l)
            if ctx.has_coeffs:
                g_coeffs = _spline_coefficient_grad(kernel.profile, gK, rho, ctx.n_coeffs)
        gX, gZ = kernel.manifold.half_chordal_sq_vjp(gq, X, Z)
        if not ctx.has_coeffs:
            g_coeffs = None
        return gX, gZ, g_logsigma, g_l, g_coeffs, None


def _residual_lengthscale_grad(kernel, gK, rho, l):
    """d/dl of sum(gK * r(rho; l)) for a residual that depends on l directly (by autograd, torch path)."""
    with torch.enable_grad():
        lg = l.detach().requires_grad_()
        _, w = radial(kernel.manifold, kernel.manifold.q_of_dist(rho))
        r, _ = kernel.profile.residual(rho, w, lg, None)
        (g,) = torch.autograd.grad((gK * r).sum(), lg)
    return g


def _spline_coefficient_grad(profile, gK, rho, n):
    """d/d coeffs of sum(gK * r(rho)): a weighted histogram of gK * s^c over the spline's intervals."""
    x = (rho / profile.h).reshape(-1)
    j = x.floor().clamp(0, n - 1)
    s = torch.minimum(x - j, torch.ones_like(x))
    w = gK.reshape(-1)
    jl = j.long()
    g_coeffs = torch.zeros(n, profile.n_coefficients, dtype=gK.dtype, device=gK.device)
    p = torch.ones_like(s)
    for col in range(profile.n_coefficients):
        g_coeffs[:, col].index_add_(0, jl, w * p)
        p = p * s
    return g_coeffs


#: Use the one-pass numba loops for Gram matrices on the CPU (False: the torch reference path everywhere).
FUSED = True


#: The residuals the fused loops compute (a profile's ``residual_kind``); any other runs through torch.
FUSED_RESIDUALS = ("zero", "h3", "spline")


def use_fused(X: torch.Tensor, profile=None) -> bool:
    """Whether the one-pass CPU path computes this Gram matrix (CPU float64 tensors, numba present, and a
    residual the loops know whose lengthscale dependence goes through its coefficients; ``profile`` None:
    any of them)."""
    known = profile is None or (getattr(profile, "residual_kind", None) in FUSED_RESIDUALS
                                and not getattr(profile, "residual_uses_lengthscale", False))
    return FUSED and _fused.AVAILABLE and known and X.device.type == "cpu" and X.dtype == torch.float64


def _residual_kind(profile) -> int:
    """The fused loops' code for the profile's residual (each profile declares ``residual_kind``)."""
    return {"zero": _fused.ZERO, "h3": _fused.H3, "spline": _fused.SPLINE}[profile.residual_kind]


def _fused_forward(kernel, X, Z, log_outputscale, lengthscale, coeffs):
    import numpy as np

    geometry = _fused.LORENTZ if isinstance(kernel.manifold, Lorentz) else _fused.EUCLIDEAN
    Xn = X.detach().contiguous().numpy()
    ZTn = np.ascontiguousarray(Z.detach().numpy().T)  # the loops run along Z's rows
    N, M = Xn.shape[0], ZTn.shape[1]
    K = torch.empty(N, M, dtype=torch.float64)
    dlogk = torch.empty(N, M, dtype=torch.float64)
    rho = torch.empty(N, M, dtype=torch.float64)
    l = float(lengthscale.detach())
    if not (0.0 < l * l < math.inf) or not math.isfinite(float(log_outputscale.detach())):
        # a trial step so long that exp(raw) under- or overflowed: non-finite, as the torch path's NaN would be
        raise NumericalError(f"kernel lengthscale {l:g} / log-outputscale {float(log_outputscale.detach()):g} out of "
                             "range (the parameters diverged)")
    C = np.zeros((1, 6)) if coeffs is None else coeffs.detach().contiguous().numpy()
    h = float(getattr(kernel.profile, "h", 1.0))
    dlogk0 = kernel.dlogk0(lengthscale)
    Kn, dn, rn = K.numpy(), dlogk.numpy(), rho.numpy()
    args = (geometry, _fused.REFINE, _residual_kind(kernel.profile), C, h, 1.0 / (l * l), float(log_outputscale.detach()), dlogk0)
    sym = Z is X
    _fused.in_row_blocks(N, lambda a, b: _fused.gram_forward(Xn, ZTn, a, sym, *args, Kn[a:b], dn[a:b], rn[a:b]), triangular=sym)
    if sym:
        for A in (Kn, dn, rn):
            _fused.mirror_upper(A)
    return K, dlogk, rho


def _fused_backward(kernel, g, K, dlogk, rho, n_coeffs):
    import numpy as np

    G = g.detach().contiguous()
    gq = torch.empty_like(K)
    kind = _residual_kind(kernel.profile)
    h = float(getattr(kernel.profile, "h", 1.0))
    Gn, Kn, dn, rn, gqn = G.numpy(), K.numpy(), dlogk.numpy(), rho.numpy(), gq.numpy()
    nc = max(n_coeffs, 1)

    def block(a, b):
        gC = np.zeros((nc, 6))
        sums = _fused.gram_backward(Gn[a:b], Kn[a:b], dn[a:b], rn[a:b], kind, nc, h, gqn[a:b], gC)
        return sums[0], sums[1], gC

    parts = _fused.in_row_blocks(K.shape[0], block)
    g_logsigma = torch.tensor(sum(p[0] for p in parts), dtype=torch.float64)
    g_rho2 = torch.tensor(sum(p[1] for p in parts), dtype=torch.float64)
    gC = torch.from_numpy(sum(p[2] for p in parts))
    return gq, g_logsigma, g_rho2, (gC[:n_coeffs] if n_coeffs else None)


class StationaryKernel(nn.Module):
    """sigma^2 kappa(rho) with learnable, log-parametrized lengthscale l and outputscale sigma^2.

    Calling ``k(X, Z)`` returns the [N, M] Gram matrix (``Z`` defaults to ``X``); k(x, x) = sigma^2.
    """

    def __init__(self, manifold: Manifold, profile, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__()
        if getattr(profile, "residual_uses_lengthscale", False) and not profile.closed_form:
            raise GPHDMError(f"{type(profile).__name__}: residual_uses_lengthscale is for closed-form residuals "
                             "(a spline's dependence on the lengthscale goes through its coefficients)")
        self.manifold = manifold
        self.profile = profile
        self.raw_lengthscale = nn.Parameter(torch.tensor(math.log(number(lengthscale, "lengthscale", allow_zero=False)), dtype=torch.float64))
        self.raw_outputscale = nn.Parameter(torch.tensor(math.log(number(outputscale, "outputscale", allow_zero=False)), dtype=torch.float64))
        self._last_coeff_count = 0
        #: Log-normal priors on log(lengthscale) and log(outputscale) (None: flat); a model sets the
        #: outputscale's from its data's scale. The outputscale prior's location and scale are buffers
        #: (saved with the kernel; nan: flat).
        self.lengthscale_prior = priors.LENGTHSCALE
        self.register_buffer("outputscale_prior_loc", torch.full((), math.nan, dtype=torch.float64))
        self.register_buffer("outputscale_prior_scale", torch.full((), math.nan, dtype=torch.float64))

    @property
    def outputscale_prior(self) -> priors.LogNormalPrior | None:
        loc, scale = float(self.outputscale_prior_loc), float(self.outputscale_prior_scale)
        return None if math.isnan(loc) else priors.LogNormalPrior(loc, scale)

    @outputscale_prior.setter
    def outputscale_prior(self, prior: priors.LogNormalPrior | None) -> None:
        with torch.no_grad():
            self.outputscale_prior_loc.fill_(math.nan if prior is None else prior.loc)
            self.outputscale_prior_scale.fill_(math.nan if prior is None else prior.scale)

    def log_prior(self) -> torch.Tensor:
        """log p(lengthscale) + log p(outputscale), in the log-parameters the optimizer sees."""
        lp = self.lengthscale_prior.log_prob(self.raw_lengthscale) if self.lengthscale_prior is not None \
            else self.raw_lengthscale.new_zeros(())
        if self.outputscale_prior is not None:
            lp = lp + self.outputscale_prior.log_prob(self.raw_outputscale)
        return lp

    @property
    def dim(self) -> int:
        return self.manifold.dim

    @property
    def lengthscale(self) -> torch.Tensor:
        return self.raw_lengthscale.exp()

    @lengthscale.setter
    def lengthscale(self, value) -> None:
        with torch.no_grad():
            self.raw_lengthscale.fill_(math.log(number(value, "lengthscale", allow_zero=False)))

    @property
    def outputscale(self) -> torch.Tensor:
        return self.raw_outputscale.exp()

    @outputscale.setter
    def outputscale(self, value) -> None:
        with torch.no_grad():
            self.raw_outputscale.fill_(math.log(number(value, "outputscale", allow_zero=False)))

    def spline(self, rho_max: float):
        """The residual's spline coefficients covering [0, rho_max] (None for closed forms); inside
        :meth:`fixed_hyperparameters`, computed once (over twice the range asked) and reused."""
        cache = getattr(self, "_spline_cache", None)
        if cache is not None and cache.get("lengthscale") == float(self.lengthscale.detach()) and rho_max <= cache["rho_max"]:
            c = cache["coeffs"]
        elif cache is not None:
            c = self.profile.coefficients(2.0 * rho_max, self.lengthscale)
            cache.update(lengthscale=float(self.lengthscale.detach()), rho_max=2.0 * rho_max, coeffs=c)
        else:
            c = self.profile.coefficients(rho_max, self.lengthscale)
        self._last_coeff_count = 0 if c is None else c.shape[0]
        return c

    def dlogk0(self, lengthscale: torch.Tensor) -> float:
        """d log k / dq at q = 0 for ``lengthscale`` (a float; cached inside :meth:`fixed_hyperparameters`)."""
        l = float(lengthscale.detach())
        cache = getattr(self, "_spline_cache", None)
        if cache is not None and cache.get("dlogk0_lengthscale") == l:
            return cache["dlogk0"]
        value = float(self.profile.dlogk_dq_at_zero(lengthscale.detach()).reshape(-1)[0])
        if cache is not None:
            cache.update(dlogk0_lengthscale=l, dlogk0=value)
        return value

    @contextlib.contextmanager
    def fixed_hyperparameters(self):
        """A block in which the kernel's hyperparameters do not change, for a caller that evaluates many
        Gram matrices with them (embedding a motion): the residual's spline is computed once per range and
        reused, where it would be rebuilt at every call (the same nodes and exact node values, so the same
        accuracy, ~1e-11). A changed lengthscale inside the block is noticed and rebuilds it."""
        self._spline_cache = {}
        try:
            yield self
        finally:
            self._spline_cache = None

    def _rho_max(self, X, Z) -> float:
        if self.profile.closed_form:
            return 0.0
        with torch.no_grad():  # an upper bound on the largest distance, by the triangle inequality
            d = self.manifold.origin_distance(X)
            e = self.manifold.origin_distance(Z)
            return float(d.max() + e.max()) if d.numel() and e.numel() else 0.0

    # -- Gram matrices ------------------------------------------------------------------------
    def forward(self, X: torch.Tensor, Z: torch.Tensor | None = None) -> torch.Tensor:
        Z = X if Z is None else Z
        return self._gram(X, Z, self.spline(self._rho_max(X, Z)))

    def row_blocks(self, X: torch.Tensor, Z: torch.Tensor, rows: int) -> list[torch.Tensor]:
        """[k(X[a:a + rows], Z) for a = 0, rows, ...]: the Gram matrix in blocks of at most ``rows`` rows of X,
        the residual's spline built once for all of them (for a caller that reduces a tall Gram matrix block
        by block: the sparse GP)."""
        coeffs = self.spline(self._rho_max(X, Z))
        return [self._gram(X[a:a + rows], Z, coeffs) for a in range(0, X.shape[0], rows)]

    def _gram(self, X, Z, coeffs):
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

    H^1: exp(-rho^2 / 2l^2); H^3: (rho / sinh rho) exp(-rho^2 / 2l^2) (paper Eq. (19));
    H^2: the integral of Eq. (18), computed deterministically to ~1e-11 (no Monte Carlo);
    higher dimensions by the recursion k_{D+2} ~ -(1/sinh rho) k_D'. See :mod:`gphdm.kernels.profiles`.
    """

    def __init__(self, dim: int, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__(Lorentz(dim), HeatProfile(dim), lengthscale, outputscale)


class RBFKernel(StationaryKernel):
    """The Euclidean squared-exponential kernel exp(-|x - z|^2 / 2l^2) on R^dim (GPLVM, GPDM)."""

    def __init__(self, dim: int, lengthscale: float = 1.0, outputscale: float = 1.0):
        super().__init__(Euclidean(dim), RBFProfile(dim), lengthscale, outputscale)
