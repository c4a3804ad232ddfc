"""The latent-geometry interface shared by the Euclidean and the hyperbolic (Lorentz) models.

Every model in the package is written once against this interface (docs/math.md Sec. 1): points live in an
ambient space of size ``ambient_dim`` (D+1 for Lorentz, D for Euclidean), tangent vectors are ambient
vectors, and local coordinates ``u~ = V_x^T G u`` (paper Sec. III-A) give every tangent space the same
orthonormal D-dimensional parametrization.
"""

from __future__ import annotations

import abc
import math

import torch

from gphdm.errors import GPHDMError


class Manifold(abc.ABC):
    """A D-dimensional Riemannian latent space embedded in R^{ambient_dim}."""

    name: str = "manifold"
    #: The space in the paper's notation (L^D Lorentz, R^D Euclidean), for labels.
    symbol: str = "M"
    #: What :meth:`to_poincare`'s display coordinates are called in messages, and the ambient ones.
    display_chart: str = "display"
    ambient_chart: str = "ambient"
    #: The display coordinates fill the open ball of this radius (the Poincare ball: 1; R^D: infinite).
    display_radius: float = math.inf

    @property
    def bounded_display(self) -> bool:
        """Whether the display coordinates lie in a bounded ball (:attr:`display_radius`), as the Poincare
        ball's do: views are drawn to its boundary, and a point on it is infinitely far from the data."""
        return math.isfinite(self.display_radius)

    def __init__(self, dim: int):
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise GPHDMError(f"latent dimension must be an integer >= 1, got dim={dim!r}")
        self.dim = int(dim)

    # -- sizes and the metric ------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def ambient_dim(self) -> int:
        """Size of the ambient coordinates of a point."""

    @abc.abstractmethod
    def metric_diag(self, like: torch.Tensor) -> torch.Tensor:
        """Diagonal of the ambient metric G ([ambient_dim]), on ``like``'s dtype and device."""

    def inner(self, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """Ambient inner product <u, v>_G over the last axis (batched)."""
        return (u * v * self.metric_diag(u)).sum(-1)

    # -- points -------------------------------------------------------------------------------
    @abc.abstractmethod
    def origin(self, *batch, dtype=torch.float64, device=None) -> torch.Tensor:
        """The origin mu0 (repeated over ``batch``)."""

    @abc.abstractmethod
    def from_coordinates(self, v: torch.Tensor) -> torch.Tensor:
        """The point with free coordinates v in R^D (Lorentz: the spatial part; Euclidean: itself)."""

    @abc.abstractmethod
    def constraint_violation(self, x: torch.Tensor) -> torch.Tensor:
        """How far x is from the manifold (0 on it), relative to its size; one value per point."""

    @abc.abstractmethod
    def project_point(self, x: torch.Tensor) -> torch.Tensor:
        """The nearest point of the manifold (a retraction onto it)."""

    def random(self, n: int, scale: float = 1.0, generator=None, dtype=torch.float64, device=None):
        """n random points: Exp at the origin of Gaussian tangent vectors with std ``scale``."""
        u = torch.randn(n, self.dim, generator=generator, dtype=dtype, device=device) * scale
        o = self.origin(n, dtype=dtype, device=device)
        return self.exp(o, self.from_local(o, u))

    def check_points(self, x, name: str = "x", tol: float = 1e-6) -> torch.Tensor:
        """Validate user-given points: a float tensor [..., ambient_dim], finite, on the manifold.

        Points off the manifold by less than ``tol`` (relative) are projected back; beyond that a
        :class:`GPHDMError` names the argument and the first offending row.
        """
        x = torch.as_tensor(x)
        if not torch.is_floating_point(x):
            x = x.to(torch.float64)
        if x.dim() == 0 or x.shape[-1] != self.ambient_dim:
            raise GPHDMError(
                f"{name} must have shape [..., {self.ambient_dim}] for a {self.dim}-D {self.name} latent "
                f"space, got {tuple(x.shape)}"
            )
        if not torch.isfinite(x).all():
            bad = torch.nonzero(~torch.isfinite(x).reshape(-1, self.ambient_dim).all(-1))[0].item()
            raise GPHDMError(f"{name} has non-finite values (NaN or inf) in row {bad}")
        viol = self.constraint_violation(x).reshape(-1)
        if viol.numel() and viol.max() > tol:
            bad = int(torch.argmax(viol))
            raise GPHDMError(
                f"{name} row {bad} is off the {self.name} manifold (relative violation "
                f"{viol[bad].item():.3g} > tolerance {tol:g})"
            )
        return self.project_point(x)

    # -- distances ------------------------------------------------------------------------------
    @abc.abstractmethod
    def half_chordal_sq_pointwise(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """q = (1/2)|x - z|_G^2 between matching points (batched), accurate and differentiable."""

    @abc.abstractmethod
    def half_chordal_sq_fast(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Pairwise (1/2)|x - z|_G^2 [N, M] by one matrix product (may lose digits when x ~ z)."""

    @abc.abstractmethod
    def dist_from_half_chordal_sq(self, q: torch.Tensor) -> torch.Tensor:
        """Geodesic distance as a function of q = (1/2)|x - z|_G^2 (monotone, exact)."""

    def half_chordal_sq(self, x: torch.Tensor, z: torch.Tensor, refine: float = 1e-7) -> torch.Tensor:
        """Pairwise q_ij = (1/2)|x_i - z_j|_G^2 ([N, M]) to nearly full relative precision.

        Lorentz: q = cosh(d) - 1 = 2 sinh^2(d/2); Euclidean: q = |x - z|^2 / 2. It is computed by a
        matrix product, and the entries where that product loses more than ~7 digits (nearly
        coincident points, or points far from the origin) are recomputed from the differences.
        Differentiable everywhere, including at x = z (gradient 0 there), unlike the distance.
        """
        q = self.half_chordal_sq_fast(x, z)
        scale = self._magnitude(x)[:, None] * self._magnitude(z)[None, :]
        with torch.no_grad():
            idx = torch.nonzero(q.detach() < refine * scale, as_tuple=True)
        if idx[0].numel():
            q = q.index_put(idx, self.half_chordal_sq_pointwise(x[idx[0]], z[idx[1]]))
        return q.clamp_min(0.0)

    @abc.abstractmethod
    def half_chordal_sq_vjp(self, g: torch.Tensor, x: torch.Tensor, z: torch.Tensor):
        """Gradients (g-weighted) of the pairwise q(x, z) with respect to x and z, by matrix products."""

    @abc.abstractmethod
    def q_grad(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Ambient gradients d q(x_m, z_n) / d x_m, [M, N, A] (q as in :meth:`half_chordal_sq_fast`)."""

    @abc.abstractmethod
    def radial(self, q: torch.Tensor):
        """(rho, d q / d rho) as functions of q: the distance and the chain-rule factor of kernels."""

    @abc.abstractmethod
    def q_of_dist(self, rho: torch.Tensor) -> torch.Tensor:
        """q as a function of the geodesic distance (inverse of :meth:`dist_from_half_chordal_sq`)."""

    def _magnitude(self, x: torch.Tensor) -> torch.Tensor:
        return 1.0 + (x * x).sum(-1)

    def dist(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Pairwise geodesic distances [N, M] between the rows of x [N, A] and z [M, A]."""
        return self.dist_from_half_chordal_sq(self.half_chordal_sq(x, z))

    def pointwise_dist(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Geodesic distance between matching points (batched over leading axes)."""
        return self.dist_from_half_chordal_sq(self.half_chordal_sq_pointwise(x, z).clamp_min(0.0))

    def origin_distance(self, x: torch.Tensor) -> torch.Tensor:
        """Geodesic distance of each point from the origin mu0 (batched over leading axes)."""
        return self.pointwise_dist(x, self.origin(*x.shape[:-1], dtype=x.dtype, device=x.device))

    # -- maps ---------------------------------------------------------------------------------
    @abc.abstractmethod
    def exp(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Exponential map Exp_x(u)."""

    @abc.abstractmethod
    def log(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Logarithmic map Log_x(z), the tangent vector at x pointing to z with norm dist(x, z)."""

    @abc.abstractmethod
    def transport(self, x: torch.Tensor, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Parallel transport of u from T_x to T_z along the geodesic."""

    @abc.abstractmethod
    def proj(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """Projection of an ambient vector w onto the tangent space at x (paper Eq. (5), Sec. II)."""

    @abc.abstractmethod
    def basis(self, x: torch.Tensor) -> torch.Tensor:
        """Orthonormal tangent basis V_x [..., ambient_dim, D] (paper Sec. III-A)."""

    def to_local(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Local coordinates u~ = V_x^T G u of a tangent vector u at x ([..., D])."""
        return (self.basis(x) * (u * self.metric_diag(u)).unsqueeze(-1)).sum(-2)

    def from_local(self, x: torch.Tensor, ut: torch.Tensor) -> torch.Tensor:
        """The tangent vector u = V_x u~ at x with local coordinates u~."""
        return (self.basis(x) @ ut.unsqueeze(-1)).squeeze(-1)

    def norm(self, u: torch.Tensor, x: torch.Tensor | None = None) -> torch.Tensor:
        """Riemannian norm of tangent vectors u (at x, when given; batched)."""
        return self.inner(u, u).clamp_min(0.0).sqrt()

    def geodesic(self, x: torch.Tensor, z: torch.Tensor, steps: int) -> torch.Tensor:
        """``steps`` points evenly spaced along the geodesic from x to z, ends included ([steps, A])."""
        t = torch.linspace(0.0, 1.0, steps, dtype=x.dtype, device=x.device)[:, None]
        return self.exp(x.expand(steps, -1), t * self.log(x, z))

    def midpoint(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Geodesic midpoint Exp_x(Log_x(z) / 2)."""
        return self.exp(x, 0.5 * self.log(x, z))

    def volume_log_ratio(self, r: torch.Tensor) -> torch.Tensor:
        """(D-1) log(r / sinh r): the log change of volume of Exp at tangent norm r (0 if Euclidean)."""
        return torch.zeros_like(r)

    # -- Poincare ---------------------------------------------------------------------------------
    def to_poincare(self, x: torch.Tensor) -> torch.Tensor:
        """Coordinates for plotting (Poincare ball for Lorentz; identity for Euclidean)."""
        return x

    def from_poincare(self, p: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`to_poincare`."""
        return p

    def point_from_values(self, t: torch.Tensor, what: str) -> torch.Tensor:
        """A point from a user's coordinates ``t`` [n] (finite): ``dim`` display coordinates (inside
        :attr:`display_radius`) or ``ambient_dim`` ambient ones (on the manifold); a :class:`GPHDMError` naming
        ``what`` otherwise."""
        D, n = self.dim, int(t.numel())
        if n == D:
            if float(t.norm()) >= self.display_radius:
                raise GPHDMError(f"{what}: {D} numbers are read as {self.display_chart} coordinates, which need norm < "
                                 f"{self.display_radius:g} (got {float(t.norm()):.4g}); the x0..x{D} columns of a motion "
                                 f"file are {self.ambient_chart} coordinates: give all {self.ambient_dim}")
            return self.from_poincare(t)
        if n == self.ambient_dim:
            return self.check_points(t, what)
        want = f"{D}" if self.ambient_dim == D else f"{D} {self.display_chart} or {self.ambient_dim} {self.ambient_chart}"
        raise GPHDMError(f"{what}: a latent point here needs {want} coordinates, got {n}")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.dim})"
