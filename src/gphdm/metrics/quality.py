"""How good a generated motion is, in the terms of the paper's Sec. V-B claims (docs/math.md Sec. 6).

:func:`motion_quality` gives, for one motion of a trained model:

- ``decoded_msj``: the mean squared jerk of the decoded joint trajectory (joint space, the MSJ of
  Table I with Euclidean joint-space step lengths as speeds; NaN below 5 points);
- ``var_mean``: the mean predictive variance along the path;
- ``data_distance``: the mean over the path's points of the geodesic distance to the nearest training
  latent;
- ``outside_range``: the fraction of decoded values (points x joints) outside the training range of
  their joint widened by ``RANGE_MARGIN`` of that range on each side;
- ``start_pose_ratio``, ``goal_pose_ratio``: the decoded end pose's distance to the mean training pose
  of its class, divided by the class's spread (the RMS distance of its poses to their mean); NaN for
  an end that is not a class or a class with one pose;
- ``dynamics_logpdf``: the dynamics prior's conditional log-density of the path's steps, per step:
  log N(x~_{t+1}; m~(x_t), Sigma~(x_t)) + (D - 1) log(|u| / sinh |u|) (as in Eq. (24), Sec. IV-A); NaN
  for a model without dynamics;
- ``dtw_to_class`` (when ``reference`` is a class): the smallest dynamic-time-warping distance between the
  decoded motion and the training motions that start at that class (joint space, per aligned pair).

A class's training poses are the first samples of the motions that start there and the last samples of
those that end there.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from gphdm.manifolds import Euclidean
from gphdm.metrics.core import mean_squared_jerk

__all__ = ["motion_quality", "class_poses", "dtw_distance", "QUALITY_FIELDS", "RANGE_MARGIN"]

#: The margin of the joint ranges, as a fraction of each range.
RANGE_MARGIN = 0.05
QUALITY_FIELDS = ("decoded_msj", "var_mean", "data_distance", "outside_range", "start_pose_ratio",
                  "goal_pose_ratio", "dynamics_logpdf")


def class_poses(model, node: str) -> torch.Tensor:
    """[K, Dy] training poses of a class (see the module); empty when it anchors none."""
    poses = [t[0] for t, s in zip(model.dataset.trajectories, model.start_nodes) if s == node]
    poses += [t[-1] for t, e in zip(model.dataset.trajectories, model.end_nodes) if e == node]
    if not poses:
        return torch.zeros(0, model.Y.shape[1], dtype=torch.float64)
    return torch.stack([torch.as_tensor(p, dtype=torch.float64) for p in poses])


def _pose_ratio(model, node, pose) -> float:
    if not isinstance(node, str) or node not in set(model.start_nodes) | set(model.end_nodes):
        return float("nan")
    P = class_poses(model, node)
    if P.shape[0] < 2:
        return float("nan")
    centre = P.mean(0)
    spread = float(((P - centre) ** 2).sum(1).mean().sqrt())
    if spread == 0.0:
        return float("nan")
    return float((pose - centre).norm()) / spread


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Dynamic time warping between trajectories a [n, d] and b [m, d] with Euclidean costs, divided by
    the length of the optimal alignment (a mean cost per aligned pair)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    n, m = len(a), len(b)
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    acc = np.full((n + 1, m + 1), np.inf)
    steps = np.zeros((n + 1, m + 1))
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            prev = ((acc[i - 1, j - 1], steps[i - 1, j - 1]), (acc[i - 1, j], steps[i - 1, j]),
                    (acc[i, j - 1], steps[i, j - 1]))
            best = min(prev, key=lambda p: p[0])
            acc[i, j] = best[0] + cost[i - 1, j - 1]
            steps[i, j] = best[1] + 1
    return float(acc[n, m] / steps[n, m])


def _dynamics_logpdf(model, X: torch.Tensor) -> float:
    if not model.dynamics or X.shape[0] < 2:
        return float("nan")
    M = model.manifold
    with torch.no_grad():
        m, var = model.dynamics_step(X[:-1])
        u = M.log(X[:-1], X[1:])
        ut = M.to_local(X[:-1], u)
        logn = -0.5 * (((ut - m) ** 2) / var + torch.log(2 * math.pi * var)).sum(-1)
        r = torch.sqrt((ut * ut).sum(-1))
        return float((logn + M.volume_log_ratio(r)).mean())


def motion_quality(model, motion, reference: str | None = None) -> dict:
    """The figures of the module for ``motion`` (a :class:`gphdm.generation.Motion` of ``model``)."""
    X = model.check_latent_points(motion.latent, "motion.latent")
    Yd = torch.as_tensor(motion.mean, dtype=torch.float64)
    var = torch.as_tensor(motion.var, dtype=torch.float64).reshape(-1)
    train_y = model.Y + model.y_mean
    lo, hi = train_y.min(0).values, train_y.max(0).values
    pad = RANGE_MARGIN * (hi - lo)
    outside = ((Yd < lo - pad) | (Yd > hi + pad)).to(torch.float64).mean()
    with torch.no_grad():
        near = model.manifold.dist(X, model.latent).min(1).values
    out = {
        "decoded_msj": mean_squared_jerk(Euclidean(Yd.shape[1]), Yd) if Yd.shape[0] >= 5 else float("nan"),
        "var_mean": float(var.mean()),
        "data_distance": float(near.mean()),
        "outside_range": float(outside),
        "start_pose_ratio": _pose_ratio(model, motion.start, Yd[0]),
        "goal_pose_ratio": _pose_ratio(model, motion.goal, Yd[-1]),
        "dynamics_logpdf": _dynamics_logpdf(model, X),
    }
    if reference is not None:
        refs = [t for t, s in zip(model.dataset.trajectories, model.start_nodes) if s == reference]
        out["dtw_to_class"] = min((dtw_distance(Yd.numpy(), np.asarray(t)) for t in refs), default=float("nan"))
    return out
