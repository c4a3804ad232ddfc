"""Fitting the models: MAP to convergence with preconditioned L-BFGS, the training record, checkpoints and resume."""

from gphdm.training.fit import fit

__all__ = ["fit"]
