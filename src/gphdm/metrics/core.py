"""Stress, MSJ and MSE of a trained model, each as mean and standard deviation (paper Table I).

- stress: over the anchored point pairs, (d_G - d_latent)^2 (Eq. (23), Sec. III-D, same rescaling as training);
- MSJ of one latent trajectory: 1/(N-4) sum_{t=4..N} (v_t - 2 v_{t-1} + v_{t-2})^2, v_t = d(x_t, x_{t-1}),
  over trajectories of at least 5 points;
- MSE: per training trajectory, the mean over samples and joints of (decoded mean - data)^2.
"""

from __future__ import annotations

import torch

from gphdm.models.stress import stress_terms


def _summary(values: torch.Tensor) -> dict:
    v = values.detach().to(torch.float64).reshape(-1)
    if v.numel() == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(unbiased=False)), "n": int(v.numel())}


def stress_values(model) -> torch.Tensor:
    """(d_G - d_latent)^2 for every pair of anchored points."""
    with torch.no_grad():
        X = model.latent_matrix()
        return stress_terms(model.manifold, X[model.anchor_index], model.graph_dist)


def mean_squared_jerk(manifold, X: torch.Tensor) -> float:
    """MSJ of one latent trajectory X [T, A] (T >= 5), with geodesic step lengths as velocities."""
    T = X.shape[0]
    if T < 5:
        return float("nan")
    v = manifold.pointwise_dist(X[1:], X[:-1])  # v_2..v_T
    jerk = v[2:] - 2 * v[1:-1] + v[:-2]  # t = 4..T
    return float((jerk * jerk).sum() / (T - 4))


def reconstruction_errors(model) -> torch.Tensor:
    """The MSE of each training trajectory's decoded posterior mean against its data."""
    post = model.posterior()
    with torch.no_grad():
        mean = post.mean(model.latent)
        err = ((mean - model.Y) ** 2).mean(-1)
    return torch.stack([e.mean() for e in torch.split(err, model.lengths)])


def evaluate(model) -> dict:
    """{"stress": {mean, std, n}, "msj": {...}, "mse": {...}} of a trained model (paper Table I)."""
    model._require_fitted()
    msj = [mean_squared_jerk(model.manifold, x) for x in model.latents if x.shape[0] >= 5]
    return {
        "model": model.name,
        "geometry": model.geometry,
        "latent_dim": model.latent_dim,
        "stress": _summary(stress_values(model)),
        "msj": _summary(torch.tensor(msj, dtype=torch.float64)),
        "mse": _summary(reconstruction_errors(model)),
    }
