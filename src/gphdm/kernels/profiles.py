"""Radial profiles of the heat (squared-exponential) kernels, exact in every dimension.

A stationary kernel on H^D or R^D is a function of the distance alone. Everything here is written in
the variable q = cosh(rho) - 1 (hyperbolic; q = rho^2 / 2 in R^D), which is a smooth quadratic
function of the points: the Gram matrix and its gradients never go through arccosh, so they are
finite on the diagonal too.

Heat kernels on H^D (Grigor'yan and Noguchi 1998; paper Eqs. (18)-(19), Sec. III-B; docs/math.md Sec. 3).
With c = cosh(rho) and F(c) = exp(-arccosh(c)^2 / (2 l^2)), the recursion in dimension
k_{D+2} ~ -(1/sinh rho) d/drho k_D is k_{D+2} ~ -d/dc k_D, so that

    odd  D = 2m + 1:  k_D(c) ~ (-d/dc)^m F(c)                       (m = 0: H^1, m = 1: H^3)
    even D = 2m + 2:  k_D(c) ~ 2 int_0^inf (-d/dc)^(m+1) F(c + w^2) dw  (m = 0: H^2)

and each is normalized so that k(0) = 1. The derivatives (-d/dc)^j F = F (-1)^j j! e_j come from
Taylor jets: the Taylor coefficients a_n of arccosh(c)^2 at c (from its series at c = 1, or from the
ODE (c^2 - 1) y'' + c y' = 2 elsewhere), then e = exp-series of -a / (2 l^2) with F factored out, so
no power of 1/sinh(rho) ever cancels. The even-dimensional integral is computed with Gauss-Legendre
quadrature after the substitution s = rho + v^2 (smooth integrand, no singularity) on a small grid
of rho nodes, and the residual r(rho) = log k + rho^2 / (2 l^2) (smooth, slowly varying) is
interpolated by a quintic Hermite spline in rho with exact node values, slopes and curvatures.
Gradients with respect to the lengthscale flow through the node values; with respect to the points
through the spline.
"""

from __future__ import annotations

import abc
import math
from functools import lru_cache

import numpy as np
import torch

from gphdm.manifolds._safe import log_sinh

_SERIES_TERMS = 40  # terms of the series of arccosh(1 + x)^2, used for x <= cosh(1) - 1
_SERIES_RHO = 1.0


@lru_cache(maxsize=None)
def _acosh_sq_series() -> np.ndarray:
    """b_n of arccosh(1 + x)^2 = sum_{n >= 1} b_n x^n, b_n = 2 (-1)^(n-1) 2^n / (n^2 C(2n, n))."""
    b = np.zeros(_SERIES_TERMS + 1)
    for n in range(1, _SERIES_TERMS + 1):
        b[n] = 2.0 * (-1) ** (n - 1) * 2.0**n / (n * n * math.comb(2 * n, n))
    return b


@lru_cache(maxsize=None)
def _reexpansion(order: int) -> np.ndarray:
    """C[i, k] = b_{i+k} binom(i+k, k): a_k(x0) = sum_i C[i, k] x0^i (Taylor shift of the series)."""
    b = _acosh_sq_series()
    C = np.zeros((_SERIES_TERMS + 1, order + 1))
    for k in range(order + 1):
        for i in range(_SERIES_TERMS + 1 - k):
            C[i, k] = b[i + k] * math.comb(i + k, k)
    return C


def acosh_sq_jet(rho: torch.Tensor, order: int) -> torch.Tensor:
    """Taylor coefficients a_0..a_order of A(c) = arccosh(c)^2 around c = cosh(rho): [..., order + 1].

    For rho < 1 the series at c = 1 is shifted to c (Horner; radius of convergence 2, no
    cancellation); beyond, the ODE (c^2 - 1) A'' + c A' = 2 gives
    a_{n+2} = (2 [n = 0] - c (n+1)(2n+1) a_{n+1} - n^2 a_n) / (sinh^2(rho) (n+2)(n+1)).
    """
    shape = rho.shape
    rho = rho.reshape(-1)
    out = torch.empty(rho.shape[0], order + 1, dtype=rho.dtype, device=rho.device)
    near = rho < _SERIES_RHO
    if near.any():
        rn = rho[near]
        x0 = (2.0 * torch.sinh(0.5 * rn) ** 2).unsqueeze(-1)
        C = torch.as_tensor(_reexpansion(order), dtype=rho.dtype, device=rho.device)
        acc = C[-1].expand(rn.shape[0], order + 1)
        for i in range(_SERIES_TERMS - 1, -1, -1):
            acc = acc * x0 + C[i]
        out[near] = acc
    far = ~near
    if far.any():
        rf = rho[far]
        c = torch.cosh(rf)
        s2 = torch.sinh(rf) ** 2
        ode = [rf * rf, 2.0 * rf / torch.sinh(rf)]
        for m in range(0, order - 1):
            rhs = -c * (m + 1) * (2 * m + 1) * ode[m + 1] - m * m * ode[m]
            if m == 0:
                rhs = rhs + 2.0
            ode.append(rhs / (s2 * (m + 2) * (m + 1)))
        out[far] = torch.stack(ode[: order + 1], dim=-1)
    return out.reshape(*shape, order + 1)


def exp_jet(a: torch.Tensor, lengthscale: torch.Tensor, order: int) -> torch.Tensor:
    """e_0..e_order with exp(-A(c0 + h) / (2 l^2)) = F(c0) sum_n e_n h^n (a: Taylor jet of A)."""
    u = -a[..., 1:] / (2.0 * lengthscale**2)  # u_1..u_J
    e = [torch.ones_like(a[..., 0])]
    for n in range(1, order + 1):
        acc = torch.zeros_like(e[0])
        for k in range(1, n + 1):
            acc = acc + k * u[..., k - 1] * e[n - k]
        e.append(acc / n)
    return torch.stack(e, dim=-1)


def heat_derivative_ratio(rho: torch.Tensor, lengthscale: torch.Tensor, j: int) -> torch.Tensor:
    """(-d/dc)^j F(c) / F(c) at c = cosh(rho), for j = 0..(last axis) — shape [..., j + 1]."""
    e = exp_jet(acosh_sq_jet(rho, j), lengthscale, j)
    signs = torch.as_tensor([(-1.0) ** i * math.factorial(i) for i in range(j + 1)], dtype=e.dtype, device=e.device)
    return e * signs


_GL_NODES = 48


@lru_cache(maxsize=None)
def _gauss_legendre01() -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(_GL_NODES)
    return 0.5 * (x + 1.0), 0.5 * w


class Profile(abc.ABC):
    """The contract of a stationary kernel's radial profile, log(k(rho) / k(0)) = r(rho) - rho^2 / (2 l^2):
    a Gaussian in the distance times exp of a smooth residual r. A new kernel is one subclass (and a
    :class:`gphdm.kernels.stationary.StationaryKernel` that holds it).

    ``closed_form``: r needs no coefficients (``coefficients`` returns None). ``residual_kind``: the name of r
    in the fused CPU loops ("zero", "h3", "spline"), or None for a residual they do not know, which then
    runs through torch (:func:`gphdm.kernels.stationary.use_fused`). ``residual_uses_lengthscale``: a
    closed-form r that depends on l directly (the heat kernels' residuals do not: theirs depends on l only
    through the spline's coefficients); the torch path then also differentiates r in l.
    """

    closed_form: bool = True
    residual_kind: str | None = None
    residual_uses_lengthscale: bool = False
    n_coefficients: int = 0

    @abc.abstractmethod
    def coefficients(self, rho_max: float, l: torch.Tensor) -> torch.Tensor | None:
        """The residual's coefficients covering distances up to ``rho_max`` (None for a closed form)."""

    @abc.abstractmethod
    def residual(self, rho: torch.Tensor, sinh_rho: torch.Tensor, l: torch.Tensor, coeffs):
        """(r(rho), dr/drho), plain torch operations (differentiable in rho and l)."""

    @abc.abstractmethod
    def dlogk_dq_at_zero(self, l: torch.Tensor) -> torch.Tensor:
        """d log k / dq at q = 0."""


class HeatProfile(Profile):
    """log(k(rho) / k(0)) of the heat kernel on H^dim as a function of the distance rho.

    ``log_profile(rho, sinh_rho, l)`` returns (log k, d log k / d rho) — vectorized, built from plain
    torch operations (so differentiable in rho and l). H^1 and H^3 are closed forms; every other
    dimension is the Gaussian exp(-rho^2 / 2l^2) times exp(r(rho)) with the smooth residual r
    interpolated by a quintic Hermite spline in rho whose node values, slopes and curvatures are exact.
    """

    def __init__(self, dim: int, grid_step: float = 0.1):
        self.dim = int(dim)
        self.odd = bool(self.dim % 2)
        self.m = (self.dim - 1) // 2 if self.odd else (self.dim - 2) // 2
        self.h = float(grid_step)
        self.closed_form = self.dim in (1, 3)
        #: the residual r(rho): zero (H^1), log(rho / sinh rho) (H^3) or the spline (every other dimension)
        self.residual_kind = {1: "zero", 3: "h3"}.get(self.dim, "spline")
        self.n_coefficients = 6

    # -- exact node values ------------------------------------------------------------------
    def node_residual(self, rho: torch.Tensor, l: torch.Tensor):
        """r = log(k/k(0)) + rho^2/(2 l^2), dr/drho and d2r/drho2 at nodes rho (exact, differentiable in l).

        With g_j = (-d/dc)^j of the profile and R1 = g_{j+1}/g_j, R2 = g_{j+2}/g_j (c = cosh rho):
        (log k)' = -sinh(rho) R1 and (log k)'' = -cosh(rho) R1 + sinh^2(rho) (R2 - R1^2).
        """
        m = self.m
        if self.odd:
            g = heat_derivative_ratio(rho, l, m + 2)  # [..., m+3]
            g0 = heat_derivative_ratio(torch.zeros(1, dtype=rho.dtype, device=rho.device), l, m)[0, m]
            val, nxt, nxt2 = g[..., m], g[..., m + 1], g[..., m + 2]
            log_norm = torch.log(val / g0)
        else:
            val, nxt, nxt2, log_norm = self._even_integrals(rho, l)
        R1, R2 = nxt / val, nxt2 / val
        sh = torch.sinh(rho)
        d1 = -sh * R1 + rho / l**2
        d2 = -torch.cosh(rho) * R1 + sh * sh * (R2 - R1 * R1) + 1.0 / l**2
        return log_norm, d1, d2

    def _even_integrals(self, rho: torch.Tensor, l: torch.Tensor):
        """I_j(rho) / F(rho) for j = m, m + 1, m + 2 (value and c-derivatives) and log(I_m / I_m(0))."""
        m = self.m
        rho_all = torch.cat([torch.zeros(1, dtype=rho.dtype, device=rho.device), rho])
        t01, w01 = (torch.as_tensor(a, dtype=rho.dtype, device=rho.device) for a in _gauss_legendre01())
        with torch.no_grad():
            # upper limit: where (2 rho v^2 + v^4) / (2 l^2) + v^2 / 2 reaches 45 (integrand < e^-45)
            bcoef = rho_all / l.detach() ** 2 + 0.5
            vmax = torch.sqrt(90.0 / (bcoef + torch.sqrt(bcoef**2 + 90.0 / l.detach() ** 2)))
        v = vmax[:, None] * t01[None, :]  # [R, Q]
        wts = vmax[:, None] * w01[None, :]
        r = rho_all[:, None]
        v2 = v * v
        s = r + v2
        # 2 sinh(s) v / w, w = sqrt(2 sinh(rho + v^2/2) sinh(v^2/2)), in logs (no overflow)
        log_jac = (
            math.log(2.0)
            + log_sinh(s)
            + torch.log(v)
            - 0.5 * (math.log(2.0) + log_sinh(r + 0.5 * v2) + log_sinh(0.5 * v2))
        )
        log_gauss = -(2.0 * r * v2 + v2 * v2) / (2.0 * l**2)
        g = heat_derivative_ratio(s, l, m + 3)  # [R, Q, m+4]
        base = wts * torch.exp(log_gauss + log_jac)
        val = (base * g[..., m + 1]).sum(-1)
        nxt = (base * g[..., m + 2]).sum(-1)
        nxt2 = (base * g[..., m + 3]).sum(-1)
        return val[1:], nxt[1:], nxt2[1:], torch.log(val[1:] / val[0])

    # -- the spline -----------------------------------------------------------------------------
    def coefficients(self, rho_max: float, l: torch.Tensor) -> torch.Tensor | None:
        """Quintic Hermite coefficients [n, 6] of r on the intervals [j h, (j+1) h] covering [0, rho_max].

        Node values, slopes and curvatures are exact, so the interpolation error is O(h^6) (about 1e-11
        at the default h). None for the closed forms (H^1, H^3). Beyond rho = 40 l + 2 the kernel is
        below 1e-300 and the spline is held at its last value.
        """
        if self.closed_form:
            return None
        cap = float(l.detach().max()) * 40.0 + 2.0
        top = min(max(float(rho_max), self.h), cap)
        n = int(math.ceil(top / self.h)) + 1
        nodes = torch.arange(n + 1, dtype=l.dtype, device=l.device) * self.h
        r, d1, d2 = self.node_residual(nodes, l)
        v, a = d1 * self.h, d2 * self.h * self.h
        p0, p1, v0, v1, a0, a1 = r[:-1], r[1:], v[:-1], v[1:], a[:-1], a[1:]
        return torch.stack([
            p0, v0, 0.5 * a0,
            -10 * p0 - 6 * v0 - 1.5 * a0 + 0.5 * a1 - 4 * v1 + 10 * p1,
            15 * p0 + 8 * v0 + 1.5 * a0 - a1 + 7 * v1 - 15 * p1,
            -6 * p0 - 3 * v0 - 0.5 * a0 + 0.5 * a1 - 3 * v1 + 6 * p1,
        ], dim=-1)

    def residual(self, rho: torch.Tensor, sinh_rho: torch.Tensor, l: torch.Tensor, coeffs):
        """(r, dr/drho) at rho: closed form for H^1 / H^3, else the spline with ``coeffs``."""
        if self.dim == 1:
            z = torch.zeros_like(rho)
            return z, z
        if self.dim == 3:
            # r = log(rho / sinh rho), r' = 1/rho - coth(rho); both written to be exact at rho = 0
            tiny = 1e-300
            r = torch.log((rho + tiny) / (sinh_rho + tiny))
            c = torch.sqrt(1.0 + sinh_rho * sinh_rho)
            small = rho < 1e-3
            rs = torch.where(small, torch.ones_like(rho), rho)
            dr = torch.where(small, -rho / 3.0 + rho**3 / 45.0, 1.0 / rs - c / torch.where(small, torch.ones_like(rho), sinh_rho))
            return r, dr
        n = coeffs.shape[0]
        x = rho / self.h
        j = x.detach().floor().clamp(0, n - 1)
        sfrac = torch.minimum(x - j, torch.ones_like(x))
        jl = j.long()
        c = [coeffs[:, i][jl] for i in range(coeffs.shape[1])]
        r = c[-1]
        dr = c[-1] * (len(c) - 1)
        for i in range(len(c) - 2, -1, -1):
            r = r * sfrac + c[i]
            if i >= 1:
                dr = dr * sfrac + i * c[i]
        dr = torch.where(x - j <= 1.0, dr / self.h, torch.zeros_like(dr))
        return r, dr

    def dlogk_dq_at_zero(self, l: torch.Tensor) -> torch.Tensor:
        """lim_{rho -> 0} (d log k / d rho) / sinh(rho) = d log k / dc at c = 1, exactly."""
        zero = torch.zeros(1, dtype=l.dtype, device=l.device)
        if self.odd:
            g = heat_derivative_ratio(zero, l, self.m + 1)[0]
            return -g[self.m + 1] / g[self.m]
        val, nxt, _, _ = self._even_integrals(zero, l)
        return -nxt[0] / val[0]


class RBFProfile(Profile):
    """The Euclidean squared exponential exp(-rho^2 / (2 l^2)): zero residual, no spline."""

    closed_form = True
    residual_kind = "zero"

    def __init__(self, dim: int):
        self.dim = int(dim)

    def coefficients(self, rho_max, l):
        return None

    def residual(self, rho, sinh_rho, l, coeffs):
        z = torch.zeros_like(rho)
        return z, z

    def dlogk_dq_at_zero(self, l):
        """d log k / dq at q = 0 (q = rho^2 / 2)."""
        return -1.0 / l**2
