"""Stationary kernels: the exact hyperbolic heat kernel in any dimension, the RBF, and kernels by name
(:mod:`gphdm.kernels.registry`)."""

from gphdm.kernels.profiles import HeatProfile, Profile, RBFProfile
from gphdm.kernels.registry import DEFAULT_KERNEL, kernel_names, make_kernel, register_kernel
from gphdm.kernels.stationary import HeatKernel, RBFKernel, StationaryKernel

__all__ = ["HeatKernel", "RBFKernel", "StationaryKernel", "make_kernel", "register_kernel", "kernel_names",
           "DEFAULT_KERNEL", "Profile", "HeatProfile", "RBFProfile"]
