"""Fitting the models: MAP with Riemannian Adam, checkpoints and resume."""

from gphdm.training.fit import fit

__all__ = ["fit"]
