"""The plain geodesic of the latent geometry: hyperbolic on H^D, a straight line on R^D (paper Sec. V-B)."""

from __future__ import annotations

import torch

__all__ = ["geodesic_path"]


def geodesic_path(model, start: torch.Tensor, goal: torch.Tensor, steps: int = 50, return_info: bool = False):
    """``steps`` points [steps, A] evenly spaced on the geodesic from ``start`` to ``goal`` (both included).

    The end points are returned exactly as given. With ``return_info``, also the info of a closed form.
    """
    with torch.no_grad():
        path = model.manifold.geodesic(start, goal, int(steps)).clone()
        path[0], path[-1] = start, goal
    if return_info:
        return path, {"iterations": 0, "converged": True, "stop_reason": "closed form"}
    return path
