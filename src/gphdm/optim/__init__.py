"""Optimizers on flat parameter vectors, used by training and by generation (a leaf: imports no
other part of gphdm)."""

from gphdm.optim.driver import Outcome, StoppingRule, minimize
from gphdm.optim.lbfgs import LBFGS, BlockPreconditioner, CoarseSplit, StepResult

__all__ = ["LBFGS", "BlockPreconditioner", "CoarseSplit", "StepResult", "StoppingRule", "minimize", "Outcome"]
