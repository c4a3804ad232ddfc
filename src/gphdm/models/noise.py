"""Gaussian noise of a GP's targets, sigma^2 = floor + exp(raw): the parameter with its floor and its prior.

The floor (``gphdm.models.gphdm.NOISE_FLOOR`` times the targets' variance, set when data are attached)
bounds the variance below; the prior is a weak log-normal on the raw parameter the optimizer sees, centred
where the fit starts (the '+ log-priors' of Eq. (22), Sec. III-C). Both are buffers of the module, so they
are saved and loaded with the parameter they constrain.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gphdm.kernels.priors import NOISE, LogNormalPrior


class GaussianNoise(nn.Module):
    """sigma^2 = floor + exp(raw), one variance or one per output group (``groups``: the dynamics prior's
    latent dimensions). Before :meth:`initialize` the floor is 0 and the prior flat."""

    def __init__(self, groups: int | None = None, dtype=torch.float64):
        super().__init__()
        shape = () if groups is None else (int(groups),)
        self.raw = nn.Parameter(torch.full(shape, math.log(1e-2), dtype=dtype))
        self.register_buffer("floor", torch.zeros((), dtype=dtype))
        self.register_buffer("prior_loc", torch.full((), math.nan, dtype=dtype))  # nan: no prior

    @property
    def variance(self) -> torch.Tensor:
        return self.floor + self.raw.exp()

    @property
    def prior(self) -> LogNormalPrior | None:
        loc = float(self.prior_loc)
        return None if math.isnan(loc) else LogNormalPrior(loc, NOISE.scale)

    def initialize(self, variance: float, floor: float) -> None:
        """Start at ``variance`` above the floor ``floor``, the prior centred there."""
        raw = math.log(variance - floor)
        with torch.no_grad():
            self.raw.fill_(raw)
            self.floor.fill_(floor)
            self.prior_loc.fill_(raw)

    def log_prior(self) -> torch.Tensor:
        prior = self.prior
        return self.raw.new_zeros(()) if prior is None else prior.log_prob(self.raw)

    def extra_repr(self) -> str:
        return f"floor={float(self.floor):.3g}, variance={self.variance.detach().tolist()}"
