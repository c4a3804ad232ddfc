"""Log-priors of the hyperparameters: the kernels own theirs (:mod:`gphdm.kernels.priors`); the noise
priors of the models use the same class."""

from gphdm.kernels.priors import LENGTHSCALE, NOISE, OUTPUTSCALE, LogNormalPrior

__all__ = ["LogNormalPrior", "LENGTHSCALE", "OUTPUTSCALE", "NOISE"]
