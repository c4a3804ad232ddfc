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
- :mod:`gphdm.recognition`: new motions: embed a recording, recognize its class from its first frames, complete it.
- :mod:`gphdm.experiments`: the paper's Table I by its protocol (:func:`gphdm.experiments.table_one`).
- :mod:`gphdm.plotting`, :mod:`gphdm.cli`: figures and the ``gphdm`` command.
"""

import os as _os
import sys as _sys

# Idle OpenMP threads sleep instead of spinning (set before torch starts its thread pool, unless the user
# chose a policy). Measured on 2 cores (benchmarks/concurrency.py, 2-D GPHDM on the built-in data, 30
# iterations, 2 threads): two fits at once took 4.6x the time of the two back to back with spinning
# threads and 0.71x with sleeping ones; one fit alone 18.2 s and 17.1 s. Without effect once torch has
# been imported before gphdm.
if "torch" not in _sys.modules:
    _os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from gphdm.errors import GPHDMError, ModelFileError, NumericalError  # noqa: E402

__version__ = "0.1.0"

__all__ = ["GPHDM", "Motion", "load", "GPHDMError", "ModelFileError", "NumericalError", "__version__"]


_SUBPACKAGES = ("manifolds", "distributions", "kernels", "taxonomy", "datasets", "models", "training", "generation",
                "metrics", "recognition", "plotting", "cli")


def __getattr__(name):  # lazy, so that `import gphdm` stays light (no matplotlib)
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
