"""Latent geometries: :class:`Lorentz` (hyperbolic, curvature -1) and :class:`Euclidean`, one interface."""

from gphdm.manifolds.base import Manifold, make_manifold
from gphdm.manifolds.euclidean import Euclidean
from gphdm.manifolds.lorentz import Lorentz

__all__ = ["Manifold", "Lorentz", "Euclidean", "make_manifold"]
