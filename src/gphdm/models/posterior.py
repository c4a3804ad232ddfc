"""Gaussian-process regression behind one interface: the training objective and the posterior.

A model holds two GPs over its latent points: the likelihood's (latents -> data, paper Eq. (8),
Sec. II) and, with dynamics, the dynamics prior's (x_t -> local step x~_{t+1}, Eqs. (12),
(14)-(15), (17), Sec. III-B). Both are used in two ways, which are the two methods of :class:`GaussianProcess`:

- ``log_marginal`` gives the term of the MAP objective (differentiable in inputs, targets,
  kernel and noise);
- ``posterior`` gives a :class:`Posterior`, the conditional of new outputs given the training ones
  (the GP posterior of Sec. II; the dynamics' next step as in Eq. (24), Sec. IV-A),
  which every prediction, metric and generation method reads.

:class:`ExactGP` is the exact implementation (one Cholesky factor per noise variance). A sparse
(inducing-point) GP for tens of thousands of frames would be a second implementation of the same
two methods; nothing outside this module depends on the factorization, except the explorer's exact
predictive std, which inlines the exact factor when there is one (and uses a grid otherwise).
"""

from __future__ import annotations

import abc

import torch

from gphdm.errors import GPHDMError
from gphdm.models.gp import cholesky_with_jitter, gaussian_log_likelihood, with_noise


class Posterior(abc.ABC):
    """The GP posterior of outputs at new inputs given training inputs and targets.

    ``groups`` are the target columns that share one noise variance (the likelihood: one group of all
    Dy columns; the dynamics prior: one group per latent dimension); variances and covariances are
    per group. All methods are differentiable in the new inputs (call them under ``torch.no_grad()``
    when no gradient is needed). Means are of the centered targets.
    """

    inputs: torch.Tensor  # the training inputs [N, A]
    targets: torch.Tensor  # the training targets [N, C]
    noise: torch.Tensor  # 0-d (one noise for all columns) or [C]
    weights: torch.Tensor  # [N, C]: the mean is cross(X) @ weights (the pullback metric's mu_J uses them)

    @property
    def n_groups(self) -> int:
        return 1 if self.noise.dim() == 0 else int(self.noise.shape[0])

    @abc.abstractmethod
    def cross(self, X: torch.Tensor) -> torch.Tensor:
        """k(X, inputs) [M, N]."""

    @abc.abstractmethod
    def mean(self, X: torch.Tensor, cross: torch.Tensor | None = None) -> torch.Tensor:
        """Posterior mean [M, C] at X [M, A]; ``cross`` = k(X, inputs) when the caller has it."""

    @abc.abstractmethod
    def variance(self, X: torch.Tensor, cross: torch.Tensor | None = None) -> torch.Tensor:
        """Posterior variance of the latent function (no noise) [M, groups] at X [M, A]."""

    @abc.abstractmethod
    def covariance(self, X: torch.Tensor, prior: torch.Tensor, cross: torch.Tensor) -> list[torch.Tensor]:
        """Joint posterior covariance [M, M] of the function at X, one per group, from the prior
        covariance ``prior`` = k(X, X) and ``cross`` = k(X, inputs) (an implementation that needs more of
        X than these, a sparse one, has X)."""

    @abc.abstractmethod
    def reduce(self, cross: torch.Tensor, group: int = 0) -> torch.Tensor:
        """W with W^T W the variance reduction of group ``group`` for the rows of ``cross``
        [M, N]: Sigma_post = k(X, X) - W^T W, W [R, M] (for an exact GP, L^-1 k(inputs, X))."""


class ExactPosterior(Posterior):
    """The exact posterior: Cholesky factors L_g of K + sigma_g^2 I and weights alpha = (K + sigma^2 I)^-1 Y."""

    def __init__(self, kernel, inputs, targets, noise, factors, weights):
        self.kernel, self.inputs, self.targets, self.noise = kernel, inputs, targets, noise
        self.factors = factors  # one [N, N] lower factor per group
        self.weights = weights  # [N, C]

    def cross(self, X: torch.Tensor) -> torch.Tensor:
        """k(X, inputs) [M, N]."""
        return self.kernel(X, self.inputs)

    def mean(self, X, cross=None):
        ks = self.cross(X) if cross is None else cross
        return ks @ self.weights

    def reduce(self, cross, group=0):
        return torch.linalg.solve_triangular(self.factors[group], cross.T, upper=False)

    def variance(self, X, cross=None):
        ks = self.cross(X) if cross is None else cross
        prior = self.kernel.diag(X)
        out = []
        for g in range(self.n_groups):
            v = self.reduce(ks, g)
            out.append((prior - (v * v).sum(0)).clamp_min(0.0))
        return torch.stack(out, -1)

    def covariance(self, X, prior, cross):
        out = []
        for g in range(self.n_groups):
            w = self.reduce(cross, g)
            out.append(prior - w.T @ w)
        return out


class GaussianProcess(abc.ABC):
    """How a model's GPs are computed: the objective's term and the posterior (see the module)."""

    name: str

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


#: The GP implementations by name (the model's ``gp`` argument).
GAUSSIAN_PROCESSES = {"exact": ExactGP}


def make_gaussian_process(name: str) -> GaussianProcess:
    try:
        return GAUSSIAN_PROCESSES[str(name).strip().lower()]()
    except KeyError:
        raise GPHDMError(f"GPHDM(gp=...): unknown gp {name!r}; expected one of {sorted(GAUSSIAN_PROCESSES)}") from None
