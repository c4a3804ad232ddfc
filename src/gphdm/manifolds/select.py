"""The latent geometry by name: ``make_manifold("hyperbolic" | "euclidean", dim)``."""

from __future__ import annotations

from gphdm.errors import GPHDMError
from gphdm.manifolds.base import Manifold
from gphdm.manifolds.euclidean import Euclidean
from gphdm.manifolds.lorentz import Lorentz


def make_manifold(geometry: str, dim: int) -> Manifold:
    """``"hyperbolic"`` -> :class:`Lorentz`, ``"euclidean"`` -> :class:`Euclidean`."""
    table = {"hyperbolic": Lorentz, "lorentz": Lorentz, "euclidean": Euclidean}
    if geometry not in table:
        raise GPHDMError(f"geometry must be 'hyperbolic' or 'euclidean', got {geometry!r}")
    return table[geometry](dim)
