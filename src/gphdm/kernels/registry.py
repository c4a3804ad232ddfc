"""Kernels by name: the name a model stores (``GPHDM(kernel=...)``, saved in its file) and the function
that builds that kernel on a latent geometry.

A new kernel is one :class:`gphdm.kernels.profiles.Profile` subclass and one entry::

    register_kernel("rational-quadratic", lambda manifold, l, s: StationaryKernel(manifold, MyProfile(manifold.dim), l, s))
    gphdm.GPHDM(2, geometry="euclidean", kernel="rational-quadratic")

A profile the fused CPU loops do not know (``residual_kind`` None) runs through torch. A model file stores
the kernel's name: loading a model with a kernel registered by the user needs the same registration first.
"""

from __future__ import annotations

from typing import Callable

from gphdm.errors import GPHDMError
from gphdm.kernels.stationary import HeatKernel, RBFKernel, StationaryKernel
from gphdm.manifolds import Lorentz, Manifold

#: A kernel builder: (manifold, lengthscale, outputscale) -> a StationaryKernel on that manifold.
KernelBuilder = Callable[[Manifold, float, float], StationaryKernel]

#: The default kernel's name.
DEFAULT_KERNEL = "heat"


def _heat(manifold: Manifold, lengthscale: float, outputscale: float) -> StationaryKernel:
    """The squared-exponential kernel of the geometry: the heat kernel of H^D (exact in every dimension),
    the RBF on R^D (which is R^D's heat kernel)."""
    cls = HeatKernel if isinstance(manifold, Lorentz) else RBFKernel
    return cls(manifold.dim, lengthscale=lengthscale, outputscale=outputscale)


#: Registered kernels by name (add with :func:`register_kernel`).
KERNELS: dict[str, KernelBuilder] = {DEFAULT_KERNEL: _heat}


def register_kernel(name: str, build: KernelBuilder, replace: bool = False) -> None:
    """Make ``build`` the kernel called ``name`` (lower-case; ``replace=True`` to redefine a name)."""
    if not isinstance(name, str) or not name.strip():
        raise GPHDMError(f"a kernel's name must be a non-empty string, got {name!r}")
    if not callable(build):
        raise GPHDMError(f"kernel {name!r}: the builder must be callable (manifold, lengthscale, outputscale) -> kernel, got {build!r}")
    key = name.strip().lower()
    if key in KERNELS and not replace:
        raise GPHDMError(f"a kernel named {key!r} is already registered (pass replace=True to redefine it)")
    KERNELS[key] = build


def kernel_names() -> tuple[str, ...]:
    """The registered kernels' names, the default first."""
    return tuple(KERNELS)


def make_kernel(manifold: Manifold, name: str = DEFAULT_KERNEL, lengthscale: float = 1.0,
                outputscale: float = 1.0) -> StationaryKernel:
    """The kernel called ``name`` on ``manifold`` (default: the geometry's squared exponential, the heat
    kernel on H^D and the RBF on R^D)."""
    key = name.strip().lower() if isinstance(name, str) else name
    if key not in KERNELS:
        raise GPHDMError(f"kernel must be one of {', '.join(map(repr, KERNELS))}, got {name!r} (a kernel of "
                         "your own is registered with gphdm.kernels.register_kernel before a model uses or loads it)")
    kernel = KERNELS[key](manifold, lengthscale, outputscale)
    if not isinstance(kernel, StationaryKernel):
        raise GPHDMError(f"kernel {key!r}: its builder returned {type(kernel).__name__}, not a StationaryKernel")
    if type(kernel.manifold) is not type(manifold) or kernel.manifold.dim != manifold.dim:
        raise GPHDMError(f"kernel {key!r}: built on {kernel.manifold!r}, but the model's latent space is {manifold!r}")
    return kernel
