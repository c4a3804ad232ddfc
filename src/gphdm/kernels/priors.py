"""Log-priors of hyperparameters (the '+ log-priors' of paper Eq. (22), Sec. III-C).

Weak log-normal priors, written in the log-parameter that the optimizer sees: they keep lengthscales,
signal and noise variances in a sensible range without fixing them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class LogNormalPrior:
    """log(theta) ~ N(loc, scale^2) (theta > 0), evaluated at raw = log(theta)."""

    loc: float
    scale: float

    def log_prob(self, raw: torch.Tensor) -> torch.Tensor:
        z = (raw - self.loc) / self.scale
        # density of theta: N(log theta) / theta -> in raw coordinates the Jacobian cancels the 1/theta
        return (-0.5 * z * z - math.log(self.scale) - 0.5 * math.log(2 * math.pi)).sum()


LENGTHSCALE = LogNormalPrior(loc=0.0, scale=1.0)  # around 1 latent unit
OUTPUTSCALE = LogNormalPrior(loc=0.0, scale=2.0)  # relative to the data variance (set at fit)
NOISE = LogNormalPrior(loc=math.log(1e-2), scale=2.0)  # relative to the signal variance
