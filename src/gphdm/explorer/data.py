"""What the explorer page needs from a trained model, as plain JSON-ready values.

The page decodes the pose under the pointer itself, exactly: the GP posterior mean
k(x*, X) alpha + mean(Y) (docs/math.md Sec. 4) from the training latents X, the weights alpha and the
kernel's profile. The profile k(rho) = s^2 exp(r(rho) - rho^2 / (2 l^2)) is given by its residual r on a
table of distances with its derivative (a cubic Hermite interpolant in the page; closed-form kernels
have r = 0 or log(rho / sinh rho), tabulated the same way). The predictive standard deviation
sqrt(k** - |L^-1 k*|^2) is computed exactly too (``std="exact"``), from the Cholesky factor L of the
likelihood's kernel matrix: N (N + 1) / 2 numbers in the page (~10 MB at N = 1,346), so above
:data:`EXACT_STD_MAX` points (``std="auto"``) or with ``std="grid"`` it is interpolated bilinearly from
a grid over each panel instead, and its largest error at the cells' centres (the worst place for a
bilinear interpolant) against ``model.predict`` is measured here and shown on the page. The panels'
shading (the std) always comes from that grid.

Panels: a 2-D model has one, its latent plane (the Poincare disk, or the Euclidean plane). A 3-D model
has the ball (the Poincare ball, or R^3) in an orthographic view that the user rotates by dragging
(:func:`ball_view`), and beside it the three coordinate planes through the origin, which carry the std's
shading and grid (a grid for every orientation of the rotated view would need G^3 predictions); all
linked: a point hovered in one is marked in all.

Embedded motions (``embedded=``): each is embedded with ``model.embed`` and drawn with a band of discs,
at each frame the geodesic ball whose radius is the largest of the frame's Laplace standard deviations
(in the point's local chart, geodesic units; :func:`std_balls`); the page plays the decoded posterior
mean at the embedded latents.
"""

from __future__ import annotations

import base64
import math

import numpy as np
import torch

from gphdm.errors import GPHDMError
from gphdm.plotting import class_colors, class_keys
from gphdm.plotting.hand import DEFAULT_VIEW, HAND_GEOMETRY, joint_roles

#: Distance step of the kernel-profile table (the interpolant's error is O(step^4), ~1e-12 here).
PROFILE_STEP = 0.01
#: Hyperbolic models: the hover region reaches this far (geodesic distance) beyond the farthest
#: training latent; the page's panels show the disk up to there.
VIEW_MARGIN = 0.75
#: ``std="auto"`` computes the std exactly in the page up to this many training points (the factor's
#: size grows as N^2: ~20 MB of page at this N), from the grid above it.
EXACT_STD_MAX = 2000
STD_MODES = ("auto", "exact", "grid")
#: The 3-D ball's first view: turned this far about the vertical, then tilted this far toward the viewer
#: (degrees; see :func:`ball_view`).
BALL_AZIMUTH, BALL_ELEVATION = -35.0, 20.0
#: Dragging the ball across the width of its view turns it by this angle (radians).
BALL_DRAG_TURN = math.pi


def _b64(a) -> str:
    """Little-endian float64 bytes, base64 (the page decodes them into a Float64Array)."""
    return base64.b64encode(np.ascontiguousarray(np.asarray(a, dtype="<f8")).tobytes()).decode("ascii")


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(round(255 * float(c))):02x}" for c in rgb[:3])


def _display(model, X: torch.Tensor) -> np.ndarray:
    """Panel coordinates of latent points: Poincare coordinates (hyperbolic) or the points (Euclidean)."""
    return model.manifold.to_poincare(X).detach().cpu().numpy()


def _from_display(model, P: np.ndarray) -> torch.Tensor:
    return model.manifold.from_poincare(torch.as_tensor(P, dtype=torch.float64, device=model.device))


def _view_radius(model, P: np.ndarray) -> float:
    """Half-width of every panel in display coordinates."""
    r = float(np.linalg.norm(P, axis=1).max()) if P.size else 0.0
    if model.manifold.bounded_display:  # the Poincare ball: a margin in geodesic distance
        d = 2.0 * math.atanh(min(r, 1 - 1e-12)) + VIEW_MARGIN  # geodesic distance from the origin
        return math.tanh(d / 2.0)
    return 1.15 * max(r, 1e-6)


def kernel_table(model, rho_max: float) -> dict:
    """The likelihood kernel's residual r(rho) and dr/drho on [0, rho_max] (see the module)."""
    kernel, M = model.kernel_y, model.manifold
    n = int(math.ceil(rho_max / PROFILE_STEP)) + 1
    with torch.no_grad():
        rho = torch.arange(n, dtype=torch.float64) * PROFILE_STEP
        q = M.q_of_dist(rho)
        r_rho, w = M.radial(q)
        coeffs = kernel.spline(float(rho[-1]))
        r, dr = kernel.profile.residual(r_rho, w, kernel.lengthscale, coeffs)
        r = torch.as_tensor(r, dtype=torch.float64).expand(n).clone()
        dr = torch.as_tensor(dr, dtype=torch.float64).expand(n).clone()
    return {"step": PROFILE_STEP, "n": n, "r": _b64(r), "dr": _b64(dr),
            "outputscale": float(kernel.outputscale.detach()), "lengthscale": float(kernel.lengthscale.detach())}


def rotation_x(angle: float) -> np.ndarray:
    """Rotation about the view's horizontal axis: positive turns the ball's front downward."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle: float) -> np.ndarray:
    """Rotation about the view's vertical axis: positive turns the ball's front to the right."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def ball_view(model, radius: float) -> dict:
    """The 3-D view's projection: view coordinates q = R p of display coordinates p (q0 right, q1 up,
    q2 toward the viewer; drawn orthographically, q2 dropped), R at first ``rotation_x(elevation)
    rotation_y(azimuth)``; a drag by (dx, dy) CSS pixels on a view w pixels wide turns it to
    ``rotation_x(t dy) rotation_y(t dx) R``, t = ``turn`` / w; the view's half-width in display
    coordinates: the boundary sphere and a margin (hyperbolic), the panels' radius (Euclidean)."""
    R = rotation_x(math.radians(BALL_ELEVATION)) @ rotation_y(math.radians(BALL_AZIMUTH))
    return {"rotation": R.tolist(), "turn": BALL_DRAG_TURN,
            "half_width": 1.04 * model.manifold.display_radius if model.manifold.bounded_display else radius}


def std_balls(model, latent: torch.Tensor, radius: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Display-coordinate centres [T, D] and radii [T] of the geodesic balls of radii ``radius`` [T] about
    latent points [T, A]. In the Poincare ball, the ball of geodesic radius r about the point p is a
    Euclidean ball whose diameter lies on the line through the origin and p, its ends at signed geodesic
    distances 2 atanh|p| +- r from the origin along p / |p|; in R^D the ball is itself."""
    P = _display(model, latent)
    r = radius.detach().cpu().numpy()
    if not model.manifold.bounded_display:
        return P, r
    rho = np.linalg.norm(P, axis=1)
    d0 = 2.0 * np.arctanh(rho)
    far, near = np.tanh((d0 + r) / 2.0), np.tanh((d0 - r) / 2.0)  # signed, along p / |p|
    direction = P / np.maximum(rho, np.finfo(np.float64).tiny)[:, None]  # 0 at the origin, where far = -near
    return direction * ((far + near) / 2.0)[:, None], (far - near) / 2.0


def embedding_line(info: dict) -> str:
    """Whether an embedding converged, in one line (the page and ``gphdm explore`` show it)."""
    text = (f"converged in {info['iterations']} iterations" if info.get("converged")
            else f"NOT converged: stopped after {info['iterations']} iterations ({info.get('stop_reason')})")
    if info.get("hessian_clamped"):
        text += (f"; {info['hessian_clamped']} Laplace Hessian eigenvalue(s) raised to a floor (the std there is "
                 "a bound, not an estimate)")
    return text


def _planes(D: int) -> list[tuple[int, int]]:
    return [(0, 1)] if D == 2 else [(0, 1), (0, 2), (1, 2)]


def _std_at(model, P: np.ndarray, chunk: int = 2048) -> np.ndarray:
    out = []
    for s in range(0, P.shape[0], chunk):
        _, var = model.predict(_from_display(model, P[s:s + chunk]))
        out.append(var.sqrt().cpu().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def std_grids(model, radius: float, grid: int) -> tuple[list[dict], float]:
    """One grid of the predictive std per panel, and the largest bilinear error at the cell centres."""
    D = model.latent_dim
    ticks = np.linspace(-radius, radius, grid)
    mids = 0.5 * (ticks[1:] + ticks[:-1])
    bounded = model.manifold.bounded_display
    inside = (lambda P: (P * P).sum(1) < radius * radius) if bounded else (lambda P: np.ones(len(P), bool))
    panels, worst = [], 0.0
    for a, b in _planes(D):
        def plane(u, v):
            U, V = np.meshgrid(u, v, indexing="xy")
            P = np.zeros((U.size, D))
            P[:, a], P[:, b] = U.ravel(), V.ravel()
            return P

        P = plane(ticks, ticks)
        # every node the page's shading may touch: the view disk and a ring of cells around it; a node on
        # or beyond the ball's boundary (infinitely far from the data) has the prior std, its limit there
        r2 = (P * P).sum(1)
        ok = r2 < (radius + 2.0 * (ticks[1] - ticks[0])) ** 2 if bounded else inside(P)
        std = np.full(P.shape[0], np.nan)
        finite = ok & (r2 < model.manifold.display_radius ** 2 - 1e-9) if bounded else ok
        std[finite] = _std_at(model, P[finite])
        std[ok & ~finite] = math.sqrt(float(model.kernel_y.outputscale.detach()))
        S = std.reshape(grid, grid)  # [row = v index, column = u index]
        # the bilinear interpolant at the cell centres against the exact std there
        C = plane(mids, mids)
        corners = (S[:-1, :-1] + S[:-1, 1:] + S[1:, :-1] + S[1:, 1:]) / 4.0
        valid = np.isfinite(corners).ravel() & inside(C)
        if valid.any():
            exact = _std_at(model, C[valid])
            worst = max(worst, float(np.abs(corners.ravel()[valid] - exact).max()))
        panels.append({"axes": [a, b], "std": _b64(std)})
    return panels, worst


def _motion_entry(model, motion, start: str, goal: str, method: str) -> dict:
    return {"start": start, "goal": goal, "method": method,
            "points": _display(model, motion.latent).round(12).tolist(),
            "mean": _b64(motion.mean.numpy()), "std": _b64(motion.var.clamp_min(0).sqrt().numpy()),
            "frames": int(motion.latent.shape[0]), "info": motion.info_line() if motion.info else ""}


def _embedded_entry(model, label: str, emb) -> dict:
    centres, radii = std_balls(model, emb.latent, emb.std.max(1).values)
    return {"label": label, "points": _display(model, emb.latent).round(12).tolist(),
            "latent_std": emb.std.cpu().numpy().round(12).tolist(),
            "band": {"centres": centres.round(12).tolist(), "radii": radii.round(12).tolist()},
            "mean": _b64(emb.mean.cpu().numpy()), "std": _b64(emb.var.clamp_min(0).sqrt().cpu().numpy()),
            "loglik": _b64(emb.loglik.cpu().numpy()), "frames": len(emb),
            "converged": bool(emb.info["converged"]), "info": embedding_line(emb.info)}


def _packed_factor(post) -> str | None:
    """The rows of the lower Cholesky factor, concatenated (row i: i + 1 numbers), or None when the
    posterior has no single factor (a GP other than the exact one)."""
    factors = getattr(post, "factors", None)
    if not factors or len(factors) != 1:
        return None
    L = factors[0].cpu().numpy()
    return _b64(L[np.tril_indices(L.shape[0])])


def explorer_data(model, pairs=(), methods=("pullback",), steps: int = 40, grid: int = 61, std: str = "auto",
                  on_motion=None, embedded=None, on_embedding=None) -> dict:
    """Everything the page shows, for a trained model: training trajectories by class, the decoder
    (training latents, weights, kernel table), the std grids and their error, one motion per
    (pair, method), and the embedded motions. ``on_motion(motion, start, goal, method)`` is called for
    each motion made (the CLI saves them and counts); a pair that a method cannot make is listed with its
    error under ``"failed"``. ``embedded``: a mapping label -> recorded motion (what ``model.embed``
    takes: a [T, Dy] array in the model's joint order, or joint name -> [T] values), each embedded and
    drawn with its std band; ``on_embedding(embedding, label)`` is called for each."""
    model._require_fitted()
    if model.latent_dim not in (2, 3):
        raise GPHDMError(f"the explorer shows 2-D and 3-D latent spaces; this model has D = {model.latent_dim}")
    if grid < 3:
        raise GPHDMError(f"grid must be at least 3 points per side, got {grid}")
    if std not in STD_MODES:
        raise GPHDMError(f"std must be one of {', '.join(STD_MODES)}, got {std!r}")
    post = model.posterior()
    factor = None
    if std == "exact" or (std == "auto" and post.inputs.shape[0] <= EXACT_STD_MAX):
        factor = _packed_factor(post)
        if factor is None and std == "exact":
            raise GPHDMError(f"std='exact' needs the exact GP's Cholesky factor; this model's GP is {model.gp_y.describe()}")
    X = model.latent  # the training latents (the decoder's points are the posterior's inputs, below)
    P = _display(model, X)
    radius = _view_radius(model, P)
    M = model.manifold
    with torch.no_grad():
        o = M.origin(1, dtype=X.dtype, device=X.device)
        far = max(float(M.pointwise_dist(P_, o.expand_as(P_)).max()) for P_ in (X, post.inputs))
        edge = _from_display(model, np.array([[radius] + [0.0] * (model.latent_dim - 1)]))
        view = float(M.pointwise_dist(edge, o))
    keys, reversed_flags = class_keys(model.end_nodes, model.start_nodes)
    colors = {k: _hex(c) for k, c in class_colors(keys).items()}
    trajectories = [{"class": k, "reversed": bool(f), "points": p.round(10).tolist()}
                    for k, f, p in zip(keys, reversed_flags, np.split(P, np.cumsum(model.lengths)[:-1]))]
    panels, std_error = std_grids(model, radius, grid)
    motions, failed = [], []
    for start, goal in pairs:
        for method in methods:
            try:
                motion = model.generate(method, start, goal=goal, steps=steps)
            except GPHDMError as exc:
                failed.append({"start": start, "goal": goal, "method": method, "error": str(exc)})
                continue
            motions.append(_motion_entry(model, motion, start, goal, method))
            if on_motion is not None:
                on_motion(motion, start, goal, method)
    embeddings = []
    for label, recorded in (embedded or {}).items():
        emb = model.embed(recorded)
        embeddings.append(_embedded_entry(model, str(label), emb))
        if on_embedding is not None:
            on_embedding(emb, str(label))
    return {
        "model": model.name, "geometry": model.geometry, "latent_dim": model.latent_dim,
        "n_points": int(X.shape[0]), "joint_names": list(model.dataset.joint_names),
        "joint_roles": joint_roles(model.dataset.joint_names),
        "hand": HAND_GEOMETRY, "view": list(DEFAULT_VIEW),
        "radius": radius, "classes": colors, "trajectories": trajectories,
        "decoder": {"latent": _b64(post.inputs.cpu().numpy()), "ambient": int(X.shape[1]),
                    "weights": _b64(post.weights.cpu().numpy()),
                    "y_mean": _b64(model.y_mean.cpu().numpy()), "kernel": kernel_table(model, far + view + 1.0),
                    "cholesky": factor},
        "std": "exact" if factor is not None else "grid",
        "grid": {"size": grid, "panels": panels, "std_error": std_error},
        "ball": ball_view(model, radius) if model.latent_dim == 3 else None,
        "motions": motions, "failed": failed, "embedded": embeddings,
    }
