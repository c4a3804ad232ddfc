"""The paper's Table I metrics (SPEC Sec. 6): stress, mean squared jerk (MSJ) and reconstruction MSE."""

from gphdm.metrics.core import evaluate, mean_squared_jerk, reconstruction_errors, stress_values

__all__ = ["evaluate", "mean_squared_jerk", "reconstruction_errors", "stress_values"]
