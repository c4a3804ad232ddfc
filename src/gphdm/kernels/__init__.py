"""Squared-exponential kernels: the exact hyperbolic heat kernel in any dimension, and the RBF."""

from gphdm.kernels.profiles import HeatProfile, RBFProfile
from gphdm.kernels.stationary import HeatKernel, RBFKernel, StationaryKernel, make_kernel

__all__ = ["HeatKernel", "RBFKernel", "StationaryKernel", "make_kernel", "HeatProfile", "RBFProfile"]
