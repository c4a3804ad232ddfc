"""Latent geometries: :class:`Lorentz` (hyperbolic, curvature -1) and :class:`Euclidean`, one interface."""

from gphdm.manifolds.base import Manifold
from gphdm.manifolds.euclidean import Euclidean
from gphdm.manifolds.lorentz import Lorentz
from gphdm.manifolds.select import make_manifold

__all__ = ["Manifold", "Lorentz", "Euclidean", "make_manifold"]
