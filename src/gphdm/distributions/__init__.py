"""Probability distributions on the latent geometries."""

from gphdm.distributions.wrapped_normal import WrappedNormal, gaussian_log_prob, standard_wrapped_log_prob

__all__ = ["WrappedNormal", "gaussian_log_prob", "standard_wrapped_log_prob"]
