"""Summaries of a trained model and of its generated motions: per-class latent and taxonomy distances, a class's
mean pose, the numbers that describe a motion (latent length and MSJ, predictive std), and an RMS difference."""

from __future__ import annotations

import math

import numpy as np
import torch

from gphdm.metrics.core import mean_squared_jerk
from gphdm.metrics.quality import class_poses
from gphdm.taxonomy import depth_first_order

__all__ = ["class_distance_matrices", "class_pose", "motion_summary", "format_mean_spread"]


def class_distance_matrices(model):
    """Per pair of classes, the mean latent distance and the (rescaled) graph distance of their anchored
    points: ``(latent [K, K], graph [K, K], classes)``, classes in taxonomy order."""
    with torch.no_grad():
        X = model.latent_matrix().detach()[model.anchor_index]
        L = model.manifold.dist(X, X).cpu().numpy()
    G = model.graph_dist.detach().cpu().numpy()
    nodes = list(model.anchor_nodes)
    have = set(nodes)
    classes = [n for n in depth_first_order(model.dataset.taxonomy) if n in have]
    idx = {c: np.array([i for i, n in enumerate(nodes) if n == c]) for c in classes}
    K = len(classes)
    A, B = np.zeros((K, K)), np.zeros((K, K))
    for a, ca in enumerate(classes):
        for b, cb in enumerate(classes):
            block = np.ix_(idx[ca], idx[cb])
            A[a, b] = L[block].mean()
            B[a, b] = G[block].mean()
    return A, B, classes


def class_pose(model, node: str):
    """The mean joint pose of a class: last samples of the trajectories ending there, first samples of
    those starting there (raw joint angles)."""
    poses = class_poses(model, node)
    return poses.mean(0) if poses.shape[0] else None


def motion_summary(model, motion) -> dict:
    """Numbers that describe a generated motion: latent length and MSJ, predictive std."""
    lat = torch.as_tensor(motion.latent, dtype=torch.float64)
    var = torch.as_tensor(motion.var, dtype=torch.float64).reshape(-1)
    steps = model.manifold.pointwise_dist(lat[1:], lat[:-1]) if lat.shape[0] > 1 else torch.zeros(0)
    std = var.clamp_min(0).sqrt()
    energy = getattr(motion, "energy", None)
    return {"points": int(lat.shape[0]), "latent_length": float(steps.sum()),
            "energy": float("nan") if energy is None else float(energy),
            "latent_msj": mean_squared_jerk(model.manifold, lat) if lat.shape[0] >= 5 else float("nan"),
            "std_mean": float(std.mean()), "std_max": float(std.max())}


def _rms(a, b) -> float:
    if a is None or b is None:
        return float("nan")
    d = torch.as_tensor(a, dtype=torch.float64) - torch.as_tensor(b, dtype=torch.float64)
    return float(torch.sqrt((d * d).mean()))


def format_mean_spread(summary: dict, scale: float = 1.0, digits: int = 2) -> str:
    """'mean ± spread' of a metric summary, with ``digits`` decimals, or ``digits`` significant digits for
    values below 0.1 (so that 4.1e-05 does not print as 0.00)."""
    m, s = summary.get("mean"), summary.get("std")
    if m is None or s is None or not (math.isfinite(m) and math.isfinite(s)):
        return "n/a"

    def one(v: float) -> str:
        return f"{v:.{digits}f}" if v == 0 or abs(v) >= 0.1 else f"{v:.{digits}g}"

    return f"{one(m * scale)} ± {one(s * scale)}"
