"""The Lorentz model of hyperbolic space, curvature -1 (paper Sec. II, docs/math.md Sec. 1).

H^D = {x in R^{D+1} : <x, x>_L = -1, x_0 > 0}, <x, y>_L = -x_0 y_0 + sum_i x_i y_i.
Distances go through q = (1/2)<x - z, x - z>_L = cosh(d) - 1 = 2 sinh^2(d/2), so that
d = 2 asinh(sqrt(q / 2)) keeps full precision for nearly coincident points (arccosh would lose half
the digits), and every map below is guarded at u = 0 / x = z.
"""

from __future__ import annotations

import torch

from gphdm.manifolds._safe import inv_sinhc, log_sinhc, safe_norm, safe_sqrt, sinhc
from gphdm.manifolds.base import Manifold


class Lorentz(Manifold):
    """Hyperbolic space H^dim in Lorentz (hyperboloid) coordinates, points of size dim + 1."""

    name = "hyperbolic"
    symbol = "L"
    display_chart = "Poincare-ball"
    ambient_chart = "Lorentz"
    display_radius = 1.0

    @property
    def ambient_dim(self) -> int:
        return self.dim + 1

    def metric_diag(self, like: torch.Tensor) -> torch.Tensor:
        g = torch.ones(self.ambient_dim, dtype=like.dtype, device=like.device)
        g[0] = -1.0
        return g

    # -- points ---------------------------------------------------------------------------------
    def origin(self, *batch, dtype=torch.float64, device=None) -> torch.Tensor:
        o = torch.zeros(*batch, self.ambient_dim, dtype=dtype, device=device)
        o[..., 0] = 1.0
        return o

    def from_coordinates(self, v: torch.Tensor) -> torch.Tensor:
        return torch.cat([torch.sqrt(1.0 + (v * v).sum(-1, keepdim=True)), v], dim=-1)

    def constraint_violation(self, x: torch.Tensor) -> torch.Tensor:
        x0 = x[..., 0]
        viol = (self.inner(x, x) + 1.0).abs() / (1.0 + x0 * x0)
        return torch.where(x0 > 0, viol, torch.full_like(viol, float("inf")))

    def project_point(self, x: torch.Tensor) -> torch.Tensor:
        return self.from_coordinates(x[..., 1:])

    def _magnitude(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., 0] * x[..., 0]

    # -- distances ------------------------------------------------------------------------------
    def half_chordal_sq_pointwise(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """q = cosh(d) - 1 between matching points, accurate to ~eps relative even far from the origin.

        The value comes from the polar form q = 2 sinh^2((a - b)/2) + |x_s| |z_s| |theta - phi|^2 / 2
        (a, b distances to the origin, theta, phi the unit directions of the spatial parts): a sum of
        non-negative terms, so no cancellation. The gradient is that of the smooth quadratic
        (1/2)<z - x, z - x>_L, which has the same value on the manifold.
        """
        d = z - x
        smooth = 0.5 * ((d[..., 1:] * d[..., 1:]).sum(-1) - d[..., 0] * d[..., 0])
        with torch.no_grad():
            nx, nz = x[..., 1:].norm(dim=-1), z[..., 1:].norm(dim=-1)
            tx = x[..., 1:] / torch.where(nx > 0, nx, torch.ones_like(nx)).unsqueeze(-1)
            tz = z[..., 1:] / torch.where(nz > 0, nz, torch.ones_like(nz)).unsqueeze(-1)
            half_gap = 0.5 * (torch.asinh(nx) - torch.asinh(nz))
            exact = 2.0 * torch.sinh(half_gap) ** 2 + 0.5 * nx * nz * ((tx - tz) ** 2).sum(-1)
        return smooth + (exact - smooth).detach()

    def half_chordal_sq_fast(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        # q = -1 - <x, z>_L, one matrix product
        return -((x * self.metric_diag(x)) @ z.T) - 1.0

    def half_chordal_sq_vjp(self, g, x, z):
        """q = -1 - <x, z>_L: dq/dx = -G z, dq/dz = -G x."""
        gdiag = self.metric_diag(x)
        return -(g @ z) * gdiag, -(g.T @ x) * gdiag

    def q_grad(self, x, z):
        """q = -1 - <x, z>_L: dq/dx = -G z, the same for every x."""
        return -(z * self.metric_diag(z)).unsqueeze(0).expand(x.shape[0], -1, -1)

    def radial(self, q):
        """rho = log(1 + q + sinh rho), dq/drho = sinh rho = sqrt(q (q + 2))."""
        w = torch.sqrt(q * (q + 2.0))
        return torch.log1p(q + w), w

    def q_of_dist(self, rho: torch.Tensor) -> torch.Tensor:
        return 2.0 * torch.sinh(0.5 * rho) ** 2

    def dist_from_half_chordal_sq(self, q: torch.Tensor) -> torch.Tensor:
        return 2.0 * torch.asinh(safe_sqrt(0.5 * q))

    # -- maps -----------------------------------------------------------------------------------
    def exp(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Exp_x(u) = cosh|u| x + sinh|u| u / |u| (exact at u = 0)."""
        n = safe_norm(self.to_local(x, u)).unsqueeze(-1)
        y = torch.cosh(n) * x + sinhc(n) * u
        return self.project_point(y)

    def log(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Log_x(z) = d / sinh(d) (z - cosh(d) x), written with z - x for accuracy (0 at z = x)."""
        q = self.half_chordal_sq_pointwise(x, z).clamp_min(0.0).unsqueeze(-1)
        d = self.dist_from_half_chordal_sq(q)
        # z + <x, z>_L x = (z - x) - q x is tangent at x by construction (no projection, which would
        # add rounding errors of size eps * x_0^2 along x)
        return inv_sinhc(d) * ((z - x) - q * x)

    def transport(self, x: torch.Tensor, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Gamma_{x->z}(u) = u + <z, u>_L / (1 - <x, z>_L) (x + z)."""
        q = self.half_chordal_sq_pointwise(x, z).clamp_min(0.0).unsqueeze(-1)
        return u + self.inner(z, u).unsqueeze(-1) / (2.0 + q) * (x + z)

    def proj(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """P_x w = w + <x, w>_L x (paper Eq. (5), Sec. II)."""
        return w + self.inner(x, w).unsqueeze(-1) * x

    def basis(self, x: torch.Tensor) -> torch.Tensor:
        """V_x: columns Gamma_{mu0->x}(e_{i+1}) = e_{i+1} + x_{i+1} / (1 + x_0) (mu0 + x)."""
        xs = x[..., 1:]
        eye = torch.eye(self.dim, dtype=x.dtype, device=x.device)
        lower = eye + xs.unsqueeze(-1) * xs.unsqueeze(-2) / (1.0 + x[..., :1]).unsqueeze(-1)
        return torch.cat([xs.unsqueeze(-2), lower], dim=-2)

    def to_local(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """u~ = V_x^T G u without forming V_x.

        For a tangent vector (u_0 = <x_{1:}, u_{1:}> / x_0) this equals u_{1:} - x_{1:} u_0 / (1 + x_0),
        the form used here: it has no cancellation beyond the last subtraction, so the tangent norm
        |u~| stays accurate (relative error ~eps * x_0) far from the origin, where <u, u>_L computed
        from the ambient coordinates loses ~eps * x_0^2.
        """
        return u[..., 1:] - x[..., 1:] * (u[..., :1] / (1.0 + x[..., :1]))

    def norm(self, u: torch.Tensor, x: torch.Tensor | None = None) -> torch.Tensor:
        """Riemannian norm of a tangent vector u (at x, if given: then computed in local coordinates)."""
        if x is None:
            return super().norm(u)
        return self.to_local(x, u).norm(dim=-1)

    def from_local(self, x: torch.Tensor, ut: torch.Tensor) -> torch.Tensor:
        """u = V_x u~ without forming V_x."""
        xs = x[..., 1:]
        s = (xs * ut).sum(-1, keepdim=True)
        return torch.cat([s, ut + xs * s / (1.0 + x[..., :1])], dim=-1)

    def volume_log_ratio(self, r: torch.Tensor) -> torch.Tensor:
        """(D-1) log(r / sinh r), the wrapped-Gaussian change of volume (paper Eq. (7), Sec. II)."""
        return -(self.dim - 1) * log_sinhc(r)

    # -- Poincare ---------------------------------------------------------------------------------
    def to_poincare(self, x: torch.Tensor) -> torch.Tensor:
        """p = x_{1:} / (1 + x_0), in the open unit ball."""
        return x[..., 1:] / (1.0 + x[..., :1])

    def from_poincare(self, p: torch.Tensor) -> torch.Tensor:
        """x = (1 + |p|^2, 2p) / (1 - |p|^2)."""
        n2 = (p * p).sum(-1, keepdim=True)
        return torch.cat([1.0 + n2, 2.0 * p], dim=-1) / (1.0 - n2)
