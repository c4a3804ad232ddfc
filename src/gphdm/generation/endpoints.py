"""End points of generated motions: a taxonomy class (its anchored points' Frechet mean) or a latent point."""

from __future__ import annotations

from contextlib import contextmanager

import torch

from gphdm.errors import GPHDMError
from gphdm.taxonomy import depth_first_order

__all__ = ["class_point", "class_points", "resolve_point", "point_label", "frechet_mean", "classes_with_data",
           "record_frechet_means"]

_RECORDS: list[dict] = []


@contextmanager
def record_frechet_means():
    """Collect the Frechet means computed inside the block that stopped at their iteration cap before their
    tolerance: ``{"unconverged": count, "last_step": the largest final step}`` (``generate`` puts them in
    ``motion.info``; nothing is silent)."""
    record = {"unconverged": 0, "last_step": 0.0}
    _RECORDS.append(record)
    try:
        yield record
    finally:
        _RECORDS.remove(record)


def frechet_mean(manifold, P: torch.Tensor, iterations: int = 100, tol: float = 1e-12) -> torch.Tensor:
    """The Frechet (Karcher) mean of the rows of P [K, A]: x <- Exp_x(mean_i Log_x(p_i)).

    Starts at the point of P with the smallest sum of squared distances to the others. On H^D (and R^D)
    the mean is unique and the iteration converges (in one step on R^D). A mean that reaches ``iterations``
    before its step falls below ``tol`` is counted in every active :func:`record_frechet_means` block.
    """
    P = P.detach()
    if P.shape[0] == 1:
        return P[0].clone()
    with torch.no_grad():
        d = manifold.dist(P, P)
        x = P[int(torch.argmin((d * d).sum(1)))].clone()
        for _ in range(iterations):
            v = manifold.log(x.expand_as(P), P).mean(0)
            x = manifold.exp(x, v)
            step = float(manifold.norm(v, x))
            if step < tol:
                break
        else:
            for record in _RECORDS:
                record["unconverged"] += 1
                record["last_step"] = max(record["last_step"], step)
    return x


def class_points(model, node: str) -> torch.Tensor:
    """The anchored training latents [K, A] of a taxonomy class (start or end points labeled ``node``)."""
    model._require_fitted()
    taxonomy = model.dataset.taxonomy
    with_data = sorted(set(model.anchor_nodes), key=model.anchor_nodes.index)
    if not isinstance(node, str) or node not in taxonomy:
        raise GPHDMError(
            f"unknown taxonomy class {node!r}; classes with data: {', '.join(with_data)} "
            f"(all classes: {', '.join(taxonomy.nodes)})"
        )
    idx = [i for i, n in zip(model.anchor_index.tolist(), model.anchor_nodes) if n == node]
    if not idx:
        raise GPHDMError(
            f"class {node} has no data: no training trajectory starts or ends at {node!r} "
            f"(classes with data: {', '.join(with_data)})"
        )
    X = model.latent_matrix().detach()
    return X[torch.as_tensor(idx, device=X.device)]


def class_point(model, node: str) -> torch.Tensor:
    """The Frechet mean [A] on the latent manifold of the anchored latent points of class ``node``.

    Raises :class:`GPHDMError` for a node that is not in the taxonomy (listing the classes) and for a
    class without anchored data ("class X has no data").
    """
    return frechet_mean(model.manifold, class_points(model, node))


def resolve_point(model, spec, name: str = "point") -> torch.Tensor:
    """A latent point [A] from a class name (its :func:`class_point`) or a point (tensor / array / list).

    Points are validated with :meth:`GPHDM.check_latent_points` (shape, finite, on the manifold).
    """
    if isinstance(spec, str):
        return class_point(model, spec)
    if spec is None:
        raise GPHDMError(f"{name} is missing: give a taxonomy class name or a latent point")
    try:
        x = torch.as_tensor(spec.detach() if torch.is_tensor(spec) else spec, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise GPHDMError(f"{name} must be a taxonomy class name or a latent point, got {type(spec).__name__}") from None
    if x.dim() == 2 and x.shape[0] == 1:
        x = x[0]
    if x.dim() != 1:
        raise GPHDMError(f"{name} must be one latent point of shape [{model.manifold.ambient_dim}], got shape {tuple(x.shape)}")
    return model.check_latent_points(x, name).detach()


def point_label(spec, point=None) -> str:
    """The label a motion file records for an end point: the class name, or ``point(x0,...,xD)`` with the
    latent point's coordinates (Lorentz for hyperbolic models), which ``--start``/``--goal`` accept back."""
    if spec is None:
        return ""
    if isinstance(spec, str):
        return spec
    x = point if point is not None else spec
    values = x.detach().reshape(-1).tolist() if hasattr(x, "detach") else list(x)
    return "point(" + ",".join(repr(float(v)) for v in values) + ")"


def classes_with_data(model) -> list[str]:
    """Taxonomy classes that anchor training points, in taxonomy (depth-first) order."""
    have = set(model.start_nodes) | set(model.end_nodes)
    return [n for n in depth_first_order(model.dataset.taxonomy) if n in have]
