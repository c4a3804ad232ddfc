"""The best-so-far / patience bookkeeping of the generation optimizers (pullback and conditional paths)."""

from __future__ import annotations

import math


class BestSoFar:
    """Track the best value (lowest) of an iterative minimization and decide when to stop.

    ``step(it, value, state)`` records iteration ``it`` and returns False when the loop must stop:
    the value is not finite, the best value improved by less than ``rtol`` (relative) over the last
    ``patience`` iterations (converged), or ``iterations`` were run. ``gradient_failed(it)`` records a
    non-finite gradient. ``stop_reason``, ``converged``, ``best_it`` say how it ended; ``best_state``
    is the state of the best value (the caller's, e.g. the free points).
    """

    def __init__(self, iterations: int, rtol: float, patience: int, what: str = "path"):
        self.iterations, self.rtol, self.patience, self.what = int(iterations), float(rtol), int(patience), what
        self.best, self.best_state, self.best_it = math.inf, None, 0
        self.mark, self.mark_it = math.inf, 0  # the best value at the last significant improvement, and when
        self.stop_reason, self.converged = "", False

    def step(self, it: int, value: float, state) -> bool:
        if math.isfinite(value) and value < self.best:
            self.best, self.best_state, self.best_it = value, state() if callable(state) else state, it
        if self.best < self.mark - self.rtol * abs(self.mark) or not math.isfinite(self.mark):
            self.mark, self.mark_it = self.best, it
        if not math.isfinite(value):
            self.stop_reason = f"non-finite objective at iteration {it}; returned the best {self.what} seen " \
                               f"(iteration {self.best_it})"
            return False
        if self.rtol > 0 and it - self.mark_it >= self.patience:
            self.stop_reason = f"converged: less than {self.rtol:g} relative improvement in {self.patience} iterations"
            self.converged = True
            return False
        if it == self.iterations:
            self.stop_reason = f"iterations {self.iterations} reached before convergence"
            return False
        return True

    def gradient_failed(self, it: int) -> None:
        self.stop_reason = f"non-finite gradient at iteration {it}; returned the best {self.what} seen " \
                           f"(iteration {self.best_it})"

    def info(self) -> dict:
        return {"converged": self.converged, "stop_reason": self.stop_reason, "returned_start": self.best_it == 0}
