"""The slow directions of a fit: the preconditioned Hessian's lowest curvatures, and what they move.

At a saved model's parameters (``--model PATH``; or the 2-D GPHDM fitted ``--iterations`` on the
built-in data), Lanczos with full reorthogonalization (``--steps``) on the Hessian of the loss (the
negated objective), Hessian-vector products from central differences of the gradient, in the metric of
the shipped preconditioner: the dynamics curvature P = L L' on the latents (``gphdm.models.curvature``)
and |H_ii| on each hyperparameter, i.e. the operator L^-1 H L^-T, started at the preconditioned
gradient. Reports the Ritz values (a negative one: the point is not near a minimum), and for the lowest
Ritz vectors and the Krylov Newton step the fraction of their P-norm in each family of moves: the
hyperparameters; the whole configuration's isometries; each trajectory's isometries; each trajectory's
time warps (its points slid along its own tangent by sin(k pi s), k = 1..3); each trajectory's smooth
deformations (each chart coordinate moved by 1, s, sin(k pi s), k <= 6); each trajectory's end points
moved with it (linear profiles). Then the Newton step tried at 1, 1/2, 1/4, 1/8 of its length.

    python benchmarks/slow_directions.py --model model.pt --steps 120 [--threads 1]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

F64 = torch.float64


class Metric:
    """P = blockdiag(L_d L_d' on the latent block, |H_ii| on the hyperparameters) and its square roots."""

    def __init__(self, lat, rows, dims, factors, hyper_diag):
        self.lat, self.rows, self.dims, self.factors, self.hd = lat, rows, dims, factors, hyper_diag

    def _latent(self, v, op):
        a, b = self.lat
        out = v.clone()
        Q = v[a:b].view(self.rows, self.dims)
        out[a:b] = torch.cat([op(self.factors[d], Q[:, d : d + 1]) for d in range(self.dims)], 1).reshape(-1)
        return out

    def _hyper(self, out, v, power):
        for j, h in self.hd.items():
            out[j] = v[j] * h ** power
        return out

    def inv_sqrt_t(self, z):  # L^-T z
        out = self._latent(z, lambda L, q: torch.linalg.solve_triangular(L.T, q, upper=True))
        return self._hyper(out, z, -0.5)

    def inv_sqrt(self, y):  # L^-1 y
        out = self._latent(y, lambda L, q: torch.linalg.solve_triangular(L, q, upper=False))
        return self._hyper(out, y, -0.5)

    def mul(self, u):  # P u
        out = self._latent(u, lambda L, q: L @ (L.T @ q))
        return self._hyper(out, u, 1.0)


def families(model, n, lat, hyper_idx) -> dict:
    """Each family of interpretable moves as a list of parameter-space vectors."""
    from gphdm.models.latents import chart_coords

    N, D = model.n_points, model.latent_dim
    X = model.latent_matrix().detach()
    v0 = chart_coords(model.manifold, X)
    U = getattr(model.latent_map, "basis", None)

    def lat_dir(dv):
        u = torch.zeros(n, dtype=F64)
        u[lat[0] : lat[1]] = (dv if U is None else U.T @ dv).reshape(-1)
        return u

    A = D + 1 if model.geometry == "hyperbolic" else D
    gens = []
    if model.geometry == "hyperbolic":
        for i in range(1, A):
            G = torch.zeros(A, A, dtype=F64)
            G[0, i] = G[i, 0] = 1.0
            gens.append(G)
    for i in range(A - D, A):
        for j in range(i + 1, A):
            G = torch.zeros(A, A, dtype=F64)
            G[i, j], G[j, i] = -1.0, 1.0
            gens.append(G)

    def iso(G, sel, h=1e-6):
        dv = torch.zeros(N, D, dtype=F64)
        plus, minus = X[sel] @ torch.linalg.matrix_exp(h * G).T, X[sel] @ torch.linalg.matrix_exp(-h * G).T
        dv[sel] = (chart_coords(model.manifold, plus) - chart_coords(model.manifold, minus)) / (2 * h)
        return lat_dir(dv)

    offsets = [0]
    for T in model.lengths:
        offsets.append(offsets[-1] + T)
    trajs = [torch.arange(offsets[i], offsets[i + 1]) for i in range(len(model.lengths))]
    fam = {"hyperparameters": [], "global isometry": [iso(G, torch.arange(N)) for G in gens],
           "per-trajectory isometries": [iso(G, r) for r in trajs for G in gens],
           "per-trajectory time warps": [], "per-trajectory smooth deformations": [], "ends moved with the trajectory": []}
    for j in hyper_idx:
        e = torch.zeros(n, dtype=F64)
        e[j] = 1.0
        fam["hyperparameters"].append(e)
    for r in trajs:
        v, T = v0[r], len(r)
        tangent = torch.zeros_like(v)
        if T > 2:
            tangent[1:-1] = 0.5 * (v[2:] - v[:-2])
        tangent[0], tangent[-1] = v[min(1, T - 1)] - v[0], v[-1] - v[max(T - 2, 0)]
        s = torch.linspace(0, 1, T, dtype=F64)
        for k in (1, 2, 3):
            dv = torch.zeros(N, D, dtype=F64)
            dv[r] = tangent * torch.sin(k * math.pi * s)[:, None]
            fam["per-trajectory time warps"].append(lat_dir(dv))
        for d in range(D):
            for shape in [torch.ones_like(s), s] + [torch.sin(k * math.pi * s) for k in range(1, 7)]:
                dv = torch.zeros(N, D, dtype=F64)
                dv[r, d] = shape
                fam["per-trajectory smooth deformations"].append(lat_dir(dv))
            for shape in (s, 1 - s):
                dv = torch.zeros(N, D, dtype=F64)
                dv[r, d] = shape
                fam["ends moved with the trajectory"].append(lat_dir(dv))
    return fam


def projector(V, metric):
    """fraction(u): the share of u's P-norm in the span of the vectors V (P-orthogonal projection); P V and
    V'PV computed once for every u."""
    V = torch.stack(V, 1)
    PV = torch.stack([metric.mul(V[:, i]) for i in range(V.shape[1])], 1)
    G = V.T @ PV

    def fraction(u):
        c = PV.T @ u
        return float(c @ torch.linalg.lstsq(G, c).solution) / float(u @ metric.mul(u))

    return fraction


def analyse(model, steps: int) -> dict:
    from gphdm.models.curvature import dynamics_curvature
    from gphdm.training.fit import flat_parameters, make_closure, set_flat_parameters, trainable

    closure = make_closure(model)
    x0 = flat_parameters(model).clone()
    f0, g0, _ = closure(x0)
    n, i, lat, hyper_idx = x0.numel(), 0, None, []
    for name, p in trainable(model):
        if name.startswith("latent_map."):
            lat, rows, dims = (i, i + p.numel()), p.shape[0], p.shape[1]
        else:
            hyper_idx += list(range(i, i + p.numel()))
        i += p.numel()
    evaluations = [0]

    def hvp(w):
        h = 1e-4 / float(w.abs().max())
        evaluations[0] += 2
        return (closure(x0 + h * w)[1] - closure(x0 - h * w)[1]) / (2 * h)

    factors = dynamics_curvature(model)
    set_flat_parameters(model, x0)
    hd = {}
    for j in hyper_idx:
        e = torch.zeros(n, dtype=F64)
        e[j] = 1.0
        hd[j] = abs(float(hvp(e)[j])) + 1e-8
    metric = Metric(lat, rows, dims, factors, hd)
    op = lambda z: metric.inv_sqrt(hvp(metric.inv_sqrt_t(z)))
    t0 = time.perf_counter()
    gz = metric.inv_sqrt(g0)
    Q, alpha, beta = [gz / gz.norm()], [], []
    for k in range(steps):
        w = op(Q[-1])
        alpha.append(float(w @ Q[-1]))
        for _ in range(2):
            for q in Q:
                w = w - float(w @ q) * q
        beta.append(float(w.norm()))
        if k == steps - 1 or beta[-1] < 1e-12:
            break
        Q.append(w / beta[-1])
    m = len(alpha)
    T = torch.diag(torch.tensor(alpha, dtype=F64)) + torch.diag(torch.tensor(beta[: m - 1], dtype=F64), 1) \
        + torch.diag(torch.tensor(beta[: m - 1], dtype=F64), -1)
    theta, S = torch.linalg.eigh(T)
    Qm = torch.stack(Q[:m], 1)
    e1 = torch.zeros(m, dtype=F64)
    e1[0] = 1.0
    y = torch.linalg.solve(T, e1) * float(gz.norm())
    newton = metric.inv_sqrt_t(-(Qm @ y))
    fam = {k: projector(V, metric) for k, V in families(model, n, lat, hyper_idx).items() if V}
    lowest = []
    for j in range(min(5, m)):
        u = metric.inv_sqrt_t(Qm @ S[:, j])
        lowest.append({"theta": float(theta[j]), "residual": abs(beta[m - 1] * float(S[-1, j])),
                       "fractions": {k: frac(u) for k, frac in fam.items()}})
    trials = []
    for t in (1.0, 0.5, 0.25, 0.125):
        f, _, _ = closure(x0 + t * newton)
        trials.append((t, -f))
    set_flat_parameters(model, x0)
    return {"objective": -f0, "steps": m, "evaluations": evaluations[0], "seconds": time.perf_counter() - t0,
            "ritz": theta.tolist(), "lowest": lowest, "predicted_gain": 0.5 * float(gz.norm()) * float(y[0]),
            "newton_fractions": {k: frac(newton) for k, frac in fam.items()}, "newton_trials": trials}


def run(args) -> list[common.Report]:
    common.setup_run(args)
    import gphdm

    if args.model:
        model = gphdm.load(args.model)
    else:
        from gphdm.datasets import hand_grasps

        data = hand_grasps(per_grasp=1).subset(range(3)) if args.quick else hand_grasps(seed=0)
        model = gphdm.GPHDM(2).fit(data, max_iterations=20 if args.quick else args.iterations, progress=False)
    r = analyse(model, 8 if args.quick else args.steps)
    rep = common.Report(f"Slow directions of {model.name} on {model.n_points} points at iteration {model.fitted_iterations} "
                        f"(objective {r['objective']:.6g})")
    rep.add(f"{r['steps']} Lanczos steps ({r['evaluations']} gradient evaluations, {r['seconds']:.0f} s). Ritz values, "
            f"lowest first: {', '.join(f'{t:.4g}' for t in r['ritz'][:10])}; largest {r['ritz'][-1]:.4g}.")
    names = list(r["newton_fractions"])
    rows = [[f"{lo['theta']:.4g} (residual {lo['residual']:.2g})"] + [f"{100 * lo['fractions'][k]:.1f} %" for k in names]
            for lo in r["lowest"]]
    rows.append([f"Krylov Newton step (predicted gain {r['predicted_gain']:.3g})"]
                + [f"{100 * r['newton_fractions'][k]:.1f} %" for k in names])
    rep.table(["direction"] + names, rows, caption="Share of each direction's P-norm in each family of moves.")
    rep.add("Newton step tried: " + ", ".join(f"t = {t:g}: objective {f:.6g}" for t, f in r["newton_trials"]))
    rep.target("no negative curvature within the Lanczos basis (a point near a minimum, not on a slope)",
               f"lowest Ritz value {r['ritz'][0]:.3g}", r["ritz"][0] >= 0)
    return [rep]


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="a saved model (default: fit the 2-D GPHDM on the built-in data)")
    p.add_argument("--iterations", type=int, default=1000, help="iterations of that fit (default 1000, fit()'s cap)")
    p.add_argument("--steps", type=int, default=120, help="Lanczos steps (default 120)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), "cpu")


if __name__ == "__main__":
    main()
