"""The latent geometry by name: ``make_manifold("hyperbolic" | "euclidean", dim)``."""

from __future__ import annotations

from gphdm.errors import GPHDMError
from gphdm.manifolds.base import Manifold
from gphdm.manifolds.euclidean import Euclidean
from gphdm.manifolds.lorentz import Lorentz


#: Accepted names of the two geometries (compared lower-case, stripped) and the canonical name of each.
GEOMETRY_NAMES = {"hyperbolic": "hyperbolic", "lorentz": "hyperbolic", "euclidean": "euclidean"}


def geometry_name(geometry) -> str:
    """The canonical name, "hyperbolic" or "euclidean", of a geometry given by any accepted name."""
    key = geometry.strip().lower() if isinstance(geometry, str) else None
    if key not in GEOMETRY_NAMES:
        raise GPHDMError(f"geometry must be 'hyperbolic' (or 'lorentz') or 'euclidean', got {geometry!r}")
    return GEOMETRY_NAMES[key]


def make_manifold(geometry: str, dim: int) -> Manifold:
    """``"hyperbolic"`` (or ``"lorentz"``) -> :class:`Lorentz`, ``"euclidean"`` -> :class:`Euclidean`."""
    return {"hyperbolic": Lorentz, "euclidean": Euclidean}[geometry_name(geometry)](dim)
