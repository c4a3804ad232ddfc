"""Gaussian-process regression behind one interface: the training objective and the posterior.

A model holds two GPs over its latent points: the likelihood's (latents -> data, paper Eq. (8),
Sec. II) and, with dynamics, the dynamics prior's (x_t -> local step x~_{t+1}, Eqs. (12),
(14)-(15), (17), Sec. III-B). Both are used in two ways, which are the two methods of :class:`GaussianProcess`:

- ``log_marginal`` gives the term of the MAP objective (differentiable in inputs, targets,
  kernel and noise);
- ``posterior`` gives a :class:`Posterior`, the conditional of new outputs given the training ones
  (the GP posterior of Sec. II; the dynamics' next step as in Eq. (24), Sec. IV-A),
  which every prediction, metric and generation method reads.

:class:`ExactGP` is the exact implementation (one Cholesky factor per noise variance);
:class:`gphdm.models.sparse.SparseGP` the inducing-point one for tens of thousands of frames. Each is an
``nn.Module`` the model owns (one for the likelihood, one for the dynamics prior), so whatever it learns
(a sparse GP's inducing points) is trained and saved with the model. Callers see only the
:class:`Posterior` contract: means, variances, joint covariances of a few points, and the variance
reduction as a signed sum of squares (the pullback metric's ingredients). ``Posterior.inputs`` are the
points k(X, .) is taken against (the training inputs of the exact GP, the inducing points of a sparse
one): training latents come from the model (``model.latent``), never from a posterior. The explorer's
exact predictive std inlines the exact factor when there is one (and uses a grid otherwise).
"""

from __future__ import annotations

import abc

import torch
from torch import nn

from gphdm.errors import GPHDMError
from gphdm.models.gp import cholesky_with_jitter, gaussian_log_likelihood, note_clamped_variances, with_noise


class Posterior(abc.ABC):
    """The GP posterior of outputs at new inputs given training inputs and targets.

    ``groups`` are the target columns that share one noise variance (the likelihood: one group of all
    Dy columns; the dynamics prior: one group per latent dimension); variances and covariances are
    per group. All methods are differentiable in the new inputs (call them under ``torch.no_grad()``
    when no gradient is needed). Means are of the centered targets. The mean is linear in
    k(X, inputs) and the variance reduction a signed sum of squares of linear maps of it
    (:meth:`reduce`): an implementation gives ``inputs``, ``weights`` and :meth:`reduce`.
    """

    kernel: object  # the GP's kernel
    inputs: torch.Tensor  # [R, A]: the points cross() is taken against (training inputs or inducing points)
    targets: torch.Tensor  # the training targets [N, C]
    noise: torch.Tensor  # 0-d (one noise for all columns) or [C]
    weights: torch.Tensor  # [R, C]: the mean is cross(X) @ weights (the pullback metric's mu_J uses them)

    @property
    def n_groups(self) -> int:
        return 1 if self.noise.dim() == 0 else int(self.noise.shape[0])

    def cross(self, X: torch.Tensor) -> torch.Tensor:
        """k(X, inputs) [M, R]."""
        return self.kernel(X, self.inputs)

    def mean(self, X: torch.Tensor, cross: torch.Tensor | None = None) -> torch.Tensor:
        """Posterior mean [M, C] at X [M, A]; ``cross`` = k(X, inputs) when the caller has it."""
        ks = self.cross(X) if cross is None else cross
        return ks @ self.weights

    @abc.abstractmethod
    def reduce(self, cross: torch.Tensor, group: int = 0) -> list[tuple[float, torch.Tensor]]:
        """The variance reduction of group ``group`` for the rows of ``cross`` [M, R] as a signed sum of
        squares [(sign_i, W_i)]: Sigma_post = k(X, X) - sum_i sign_i W_i^T W_i, W_i [., M] (an exact GP:
        one term, L^-1 k(inputs, X); a sparse GP: two)."""

    def reduction(self, cross: torch.Tensor, group: int = 0) -> torch.Tensor:
        """sum_i sign_i W_i^T W_i [M, M] of :meth:`reduce` (the joint covariance is k(X, X) minus it)."""
        out = None
        for sign, W in self.reduce(cross, group):
            part = sign * (W.T @ W)
            out = part if out is None else out + part
        return out

    def reduction_diagonal(self, cross: torch.Tensor, group: int = 0) -> torch.Tensor:
        """The diagonal [M] of :meth:`reduction`."""
        out = None
        for sign, W in self.reduce(cross, group):
            part = sign * (W * W).sum(0)
            out = part if out is None else out + part
        return out

    def variance(self, X: torch.Tensor, cross: torch.Tensor | None = None) -> torch.Tensor:
        """Posterior variance of the latent function (no noise) [M, groups] at X [M, A] (rounding below 0
        clamped to 0, and counted in an open :func:`gphdm.models.gp.record_jitter` block)."""
        ks = self.cross(X) if cross is None else cross
        prior = self.kernel.diag(X)
        return note_clamped_variances(torch.stack([prior - self.reduction_diagonal(ks, g) for g in range(self.n_groups)], -1))

    def covariance(self, X: torch.Tensor, prior: torch.Tensor, cross: torch.Tensor) -> list[torch.Tensor]:
        """Joint posterior covariance [M, M] of the function at X, one per group, from the prior
        covariance ``prior`` = k(X, X) and ``cross`` = k(X, inputs)."""
        return [prior - self.reduction(cross, g) for g in range(self.n_groups)]


class ExactPosterior(Posterior):
    """The exact posterior: Cholesky factors L_g of K + sigma_g^2 I and weights alpha = (K + sigma^2 I)^-1 Y."""

    def __init__(self, kernel, inputs, targets, noise, factors, weights):
        self.kernel, self.inputs, self.targets, self.noise = kernel, inputs, targets, noise
        self.factors = factors  # one [N, N] lower factor per group
        self.weights = weights  # [N, C]

    def reduce(self, cross, group=0):
        return [(1.0, torch.linalg.solve_triangular(self.factors[group], cross.T, upper=False))]


class GaussianProcess(nn.Module, abc.ABC):
    """How one of a model's GPs is computed: the objective's term and the posterior (see the module).

    A module of the model: its parameters (if any) are trained and saved with it. ``prepare(manifold, n)`` is
    called when data are attached (n training inputs: parameters get their shapes, so that a saved
    state loads), ``initialize(X0)`` at a fresh fit's initialization.
    """

    name: str

    def prepare(self, manifold, n_inputs: int, device=None) -> None:
        """Shape the parameters for ``n_inputs`` training inputs on ``manifold`` (none for the exact GP)."""

    def initialize(self, X0: torch.Tensor) -> None:
        """Initialize the parameters from the initial training inputs X0 (none for the exact GP)."""

    def describe(self) -> str:
        return self.name

    @abc.abstractmethod
    def log_marginal(self, kernel, X: torch.Tensor, Y: torch.Tensor, noise: torch.Tensor, what: str) -> torch.Tensor:
        """sum over columns c of log p(Y[:, c] | X) with noise variance ``noise`` (0-d or per column)."""

    @abc.abstractmethod
    def posterior(self, kernel, X: torch.Tensor, Y: torch.Tensor, noise: torch.Tensor, what: str) -> Posterior:
        """The posterior given training inputs X [N, A] and targets Y [N, C] (no gradient kept)."""


class ExactGP(GaussianProcess):
    """The exact GP: O(N^3) factorizations, one per distinct noise variance."""

    name = "exact"

    def log_marginal(self, kernel, X, Y, noise, what):
        return gaussian_log_likelihood(kernel(X), Y, what, noise=noise)

    def posterior(self, kernel, X, Y, noise, what):
        if noise.dim() == 1 and noise.shape[0] != Y.shape[1]:
            raise GPHDMError(f"{what}: {noise.shape[0]} noise variances for {Y.shape[1]} target columns")
        with torch.no_grad():
            X, Y, noise = X.detach(), Y.detach(), noise.detach()
            K = kernel(X)
            noises = [noise] if noise.dim() == 0 else list(noise)
            factors = [cholesky_with_jitter(with_noise(K, s), what)[0] for s in noises]
            if noise.dim() == 0:
                weights = torch.cholesky_solve(Y, factors[0])
            else:
                weights = torch.cat([torch.cholesky_solve(Y[:, g:g + 1], L) for g, L in enumerate(factors)], 1)
        return ExactPosterior(kernel, X, Y, noise, factors, weights)
