"""A generated motion's time axis: its points placed along the decoded joint-space arc length.

A method returns a latent path whose spacing is the optimizer's (the pullback's spline term spreads its
points evenly along the latent curve, not along the motion), so the decoded motion's speed is an artefact.
:func:`retime` keeps the path and moves its points along it:

1. the raw path, a piecewise geodesic through its M points, is refined (``REFINE`` points per segment) and
   decoded by the posterior mean; the decoded arc length s is summed along the refinement;
2. the k-th of M output points (normalized time tau_k = k / (M - 1)) is put where the decoded arc length
   is sigma(tau_k) s_total, by geodesic interpolation between the two refinement points around it, so it
   lies on the raw path and the ends stay where they are;
3. its time is tau_k times a duration: the median length, in frames of the training data, of the training
   motions between the motion's two classes (of all training motions when there are none, or when the ends
   are latent points); the datasets record no frame rate, so the unit is a training frame.

The speed profile sigma: ``"data"``, the training motions' own (their decoded arc length against
normalized time, averaged over the motions: human reaches follow a bell-shaped speed, near minimum jerk);
``"uniform"``, sigma(tau) = tau (constant decoded speed); ``"raw"`` keeps the method's spacing (time still
assigned evenly over the duration).
"""

from __future__ import annotations

import torch

from gphdm.errors import GPHDMError

__all__ = ["TIMINGS", "speed_profile", "duration", "retime"]

TIMINGS = ("data", "uniform", "raw")
#: Refinement points per segment of the raw path when its decoded arc length is measured.
REFINE = 16
#: Normalized times at which the training motions' profile is tabulated.
PROFILE_GRID = 201


def speed_profile(model) -> torch.Tensor:
    """sigma [PROFILE_GRID]: the training motions' decoded arc-length fraction at normalized times
    linspace(0, 1), averaged over the motions (each motion's fraction by linear interpolation; a motion that
    does not move in joint space is left out)."""
    grid = torch.linspace(0.0, 1.0, PROFILE_GRID, dtype=torch.float64)
    mean = _decoded_mean(model, model.latent)
    rows, offset = [], 0
    for T in model.lengths:
        Y = mean[offset:offset + T].cpu()
        offset += T
        if T < 2:
            continue
        s = torch.cat([torch.zeros(1, dtype=torch.float64), (Y[1:] - Y[:-1]).norm(dim=1).cumsum(0)])
        if float(s[-1]) <= 0.0:
            continue
        rows.append(_interp(grid, torch.linspace(0.0, 1.0, T, dtype=torch.float64), s / s[-1]))
    if not rows:
        return grid.clone()
    return torch.stack(rows).mean(0)


def duration(model, start: str, goal: str) -> tuple[float, str]:
    """(frames, how): the median T - 1 of the training motions from class ``start`` to ``goal`` (the labels a
    motion records), else of all training motions."""
    pairs = [T - 1 for T, a, b in zip(model.lengths, model.start_nodes, model.end_nodes) if a == start and b == goal]
    pool = pairs or [T - 1 for T in model.lengths]
    frames = float(torch.tensor(pool, dtype=torch.float64).median())
    how = (f"the median of the {len(pairs)} training motion(s) {start} -> {goal}" if pairs else
           f"the median of all {len(pool)} training motions (none from {start or '?'} to {goal or '?'})")
    return frames, how


def _decoded_mean(model, X: torch.Tensor) -> torch.Tensor:
    """The posterior mean [M, Dy] at X (centered: arc lengths need no data mean), without the variance
    that ``model.predict`` also computes (an N x N triangular solve per point)."""
    with torch.no_grad():
        return model.posterior().mean(X)


def _interp(x: torch.Tensor, xp: torch.Tensor, fp: torch.Tensor) -> torch.Tensor:
    """np.interp for increasing xp."""
    idx = torch.searchsorted(xp, x).clamp(1, xp.numel() - 1)
    x0, x1, f0, f1 = xp[idx - 1], xp[idx], fp[idx - 1], fp[idx]
    w = torch.where(x1 > x0, (x - x0) / (x1 - x0), torch.zeros_like(x))
    return f0 + w * (f1 - f0)


def _refine(manifold, path: torch.Tensor, refine: int) -> torch.Tensor:
    """[(M - 1) refine + 1, A]: ``refine`` evenly spaced points on each geodesic segment, and the last point."""
    pieces = [manifold.geodesic(path[i], path[i + 1], refine + 1)[:-1] for i in range(path.shape[0] - 1)]
    return torch.cat(pieces + [path[-1:]])


def retime(model, latent: torch.Tensor, timing: str, start: str = "", goal: str = "") -> tuple[torch.Tensor, torch.Tensor, dict]:
    """(latent [M, A], time [M] in training frames, info) of the path ``latent`` retimed by ``timing`` (see
    the module). ``start`` and ``goal``: the motion's labels (for its duration)."""
    if timing not in TIMINGS:
        raise GPHDMError(f"unknown timing {timing!r}; valid timings: {', '.join(TIMINGS)}")
    M = latent.shape[0]
    frames, how = duration(model, start, goal)
    tau = torch.linspace(0.0, 1.0, M, dtype=torch.float64)
    time = tau * frames
    info = {"timing": timing, "duration_frames": frames, "duration_from": how, "time_unit": "training frames"}
    if timing == "raw" or M < 3:
        return latent, time, info
    manifold = model.manifold
    with torch.no_grad():
        fine = _refine(manifold, latent, REFINE)
        Y = _decoded_mean(model, fine)
        s = torch.cat([torch.zeros(1, dtype=Y.dtype, device=Y.device), (Y[1:] - Y[:-1]).norm(dim=1).cumsum(0)]).cpu()
        total = float(s[-1])
        if total <= 0.0:
            info["timing_note"] = "the decoded path does not move: kept the method's spacing"
            return latent, time, info
        if timing == "data":
            sigma = _interp(tau, torch.linspace(0.0, 1.0, PROFILE_GRID, dtype=torch.float64), speed_profile(model))
        else:
            sigma = tau
        target = sigma * total
        j = (torch.searchsorted(s, target, right=True) - 1).clamp(0, s.numel() - 2)
        seg = (s[j + 1] - s[j])
        f = torch.where(seg > 0, (target - s[j]) / torch.where(seg > 0, seg, torch.ones_like(seg)), torch.zeros_like(seg))
        f = f.clamp(0.0, 1.0).to(latent.dtype).to(latent.device)[:, None]
        a, b = fine[j.to(fine.device)], fine[(j + 1).to(fine.device)]
        out = manifold.exp(a, f * manifold.log(a, b))
        out[0], out[-1] = latent[0], latent[-1]
    info["decoded_length"] = total
    return out, time, info
