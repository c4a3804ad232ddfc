"""gphdm: Gaussian Process Hyperbolic Dynamical Models for taxonomy-aware motion generation.

Subpackages, one job each:

- :mod:`gphdm.manifolds`: Lorentz (hyperbolic) and Euclidean latent geometries, one interface.
- :mod:`gphdm.distributions`: wrapped Gaussians on both geometries.
- :mod:`gphdm.kernels`: exact hyperbolic heat (squared-exponential) kernels in any dimension, RBF.
- :mod:`gphdm.taxonomy`, :mod:`gphdm.datasets`: the taxonomy tree and labeled trajectories.
- :mod:`gphdm.models`: GPLVM, GPDM, GPHLVM and GPHDM behind one class, :class:`GPHDM`.
- :mod:`gphdm.training`: MAP fitting to convergence (L-BFGS), checkpoints.
- :mod:`gphdm.generation`: mean prediction, conditional optimization, pullback geodesics.
- :mod:`gphdm.metrics`: stress, mean squared jerk, reconstruction error.
- :mod:`gphdm.plotting`, :mod:`gphdm.cli`: figures and the ``gphdm`` command.
"""

from gphdm.errors import GPHDMError, ModelFileError, NumericalError

__version__ = "0.1.0"

__all__ = ["GPHDM", "Motion", "load", "GPHDMError", "ModelFileError", "NumericalError", "__version__"]


_SUBPACKAGES = ("manifolds", "distributions", "kernels", "taxonomy", "datasets", "models", "training", "generation",
                "metrics", "plotting", "cli")


def __getattr__(name):  # lazy, so that `import gphdm` stays light (no matplotlib, no geoopt)
    if name == "GPHDM":
        from gphdm.estimator import GPHDM

        return GPHDM
    if name == "load":
        from gphdm.estimator import load

        return load
    if name == "Motion":
        from gphdm.generation.motion import Motion

        return Motion
    if name in _SUBPACKAGES:  # `import gphdm` then `gphdm.metrics.evaluate(...)` works as in the README
        import importlib

        return importlib.import_module(f"gphdm.{name}")
    raise AttributeError(f"module 'gphdm' has no attribute {name!r}")
