"""A coarse stage before the fit on all points (``fit(..., coarse=k)``): the same model fitted on every k-th
frame of each trajectory, then carried over to all frames.

Why (docs/training.md, "Coarse to fine"): at the paper's scale the fit creeps for thousands of iterations
while the latent configuration rearranges; on every 3rd frame an iteration costs a quarter of one on all
of them, and the rearrangement made there carries over. The transfer:

- latents: each trajectory's exponential-chart coordinates (``gphdm.models.latents``) interpolated along
  its frame index by a cubic spline through the coarse frames (linear for two), the model's latent map
  then initialized at those points (free latents take them; back-constrained ones their nearest map
  values, as at initialization);
- hyperparameters: every non-latent parameter copied by name (the kernels', the likelihood noise, a sparse
  GP's inducing points where their number is the same), except the dynamics prior's: its targets, the
  latent steps, are about k times shorter on all frames, so its outputscale is divided by k^2 and its noise
  starts where ``setup`` puts it on all frames (copied, a noise at the coarse floor scaled by 1/k^2 is far
  below what the interpolated steps carry, and the first evaluation's dynamics term fell to -3,500).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.interpolate import CubicSpline

from gphdm._validate import integer
from gphdm.models.latents import chart_coords, from_chart

__all__ = ["coarse_frames", "coarse_dataset", "transfer"]


def coarse_frames(dataset, k: int) -> list[np.ndarray]:
    """Per trajectory, the frame indices of the coarse level: every ``k``-th frame from the first, and the
    last (its anchored end)."""
    k = integer(k, "coarse", 2)
    return [np.unique(np.r_[np.arange(0, len(t), k), len(t) - 1]) for t in dataset.trajectories]


def coarse_dataset(dataset, k: int):
    """The dataset on :func:`coarse_frames` (same classes, taxonomy and joints)."""
    from gphdm.datasets.dataset import Dataset

    frames = coarse_frames(dataset, k)
    return Dataset([np.asarray(t)[i] for t, i in zip(dataset.trajectories, frames)], dataset.start_nodes,
                   dataset.end_nodes, dataset.taxonomy, dataset.joint_names, name=f"{dataset.name} (every {k}th frame)")


def _interpolated_coords(coarse_model, dataset, frames) -> torch.Tensor:
    """Chart coordinates [N, D] on all frames from the coarse model's latents (module docstring)."""
    v = chart_coords(coarse_model.manifold, coarse_model.latent_matrix().detach()).cpu().numpy()
    out, start = [], 0
    for traj, idx in zip(dataset.trajectories, frames):
        part = v[start:start + len(idx)]
        start += len(idx)
        t = np.arange(len(traj))
        if len(idx) > 2:
            out.append(CubicSpline(idx, part, axis=0)(t))
        else:
            out.append(np.stack([np.interp(t, idx, part[:, d]) for d in range(part.shape[1])], 1))
    return torch.as_tensor(np.concatenate(out), dtype=torch.float64)


def transfer(coarse_model, model, dataset, k: int) -> None:
    """Carry ``coarse_model`` (fitted on :func:`coarse_dataset`) over to ``model``, set up on ``dataset``
    (module docstring)."""
    frames = coarse_frames(dataset, k)
    v = _interpolated_coords(coarse_model, dataset, frames).to(model.device)
    model._init_latent_parameters(from_chart(model.manifold, v))
    source = {n: p.detach() for n, p in coarse_model.named_parameters() if not n.startswith("latent_map")}
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.startswith("latent_map") or name == "dynamics_noise.raw" or name not in source:
                continue
            if source[name].shape == p.shape:
                p.copy_(source[name])
        if model.dynamics:
            model.kernel_x.outputscale = float(coarse_model.kernel_x.outputscale.detach()) / float(k) ** 2
    model.invalidate()
