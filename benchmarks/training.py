"""Training: the iteration against its linear-algebra floor, and fits to convergence against fixed-step Adam.

1. On the built-in dataset (``hand_grasps()``, N ~ 1,300 points), an H^2 GPHDM (``GPHDM(2)``, set up
   with seed 0): one objective + gradient (what each L-BFGS evaluation costs, as in ``fit``), the
   model's linear-algebra floor (the factorizations it needs, timed alone on SPD matrices of the same
   sizes: for the likelihood one Cholesky, one solve with the Dy columns and one Cholesky inverse of
   N x N; for the dynamics prior the same once per latent dimension on the S x S matrix of the
   steps' inputs; plain ``torch.linalg.cholesky`` / ``cholesky_solve`` / ``cholesky_inverse``), and one
   plain Cholesky of N x N. Interleaved round-robin, medians after a warm-up. Target: iteration /
   floor <= 1.5. A profile of the iteration shows where the time goes.
2. With ``--fit`` (the default unless ``--quick``): the 2-D and 3-D GPHDM and the 2-D GPHLVM fitted to
   convergence (``model.fit``, default stopping rule and cap), then the same initial model trained
   by the former optimizer, fixed-step Riemannian Adam (geoopt, lr 0.05, on the latent points), for 5x
   the iterations L-BFGS used: the converged objective must be at least as high (within 1e-4 relative).

    python benchmarks/training.py [--threads 1] [--repeats 7] [--per-grasp 2] [--max-iterations N] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402


def make_model(dataset, latent_dim: int, device, seed: int = 0, **kw):
    """(model, set-up seconds): a GPHDM set up on ``dataset`` as fit() would."""
    from gphdm import GPHDM

    model = GPHDM(latent_dim, device=device, **kw)
    t = time.perf_counter()
    model.setup(dataset, seed=seed)
    common.sync(device)
    return model, time.perf_counter() - t


def evaluation_fn(model):
    """One objective + gradient of every trainable parameter (one L-BFGS evaluation in fit())."""
    params = [p for p in model.parameters() if p.requires_grad]

    def ev():
        for p in params:
            p.grad = None
        loss = model.loss()
        loss.backward()
        model.invalidate()
        return loss
    return ev


def _spd(n: int, device, seed: int):
    g = torch.Generator(device=device).manual_seed(seed)
    B = torch.randn(n, n, generator=g, dtype=torch.float64, device=device)
    return B @ B.T / n + torch.eye(n, dtype=torch.float64, device=device)


def floor_fn(model, device):
    """The model's factorizations alone: Cholesky + solve + Cholesky inverse per GP matrix it factors."""
    N, Dy = model.Y.shape
    mats = [(_spd(N, device, 0), torch.randn(N, Dy, dtype=torch.float64, device=device))]
    if model.dynamics:
        S = int(model.step_src.shape[0])
        Kx = _spd(S, device, 1)
        mats += [(Kx, torch.randn(S, 1, dtype=torch.float64, device=device)) for _ in range(model.latent_dim)]

    def floor():
        for K, Y in mats:
            L = torch.linalg.cholesky(K)
            torch.cholesky_solve(Y, L)
            torch.cholesky_inverse(L)
    return floor


def cholesky_fn(n: int, device):
    A = _spd(n, device, 2)
    return lambda: torch.linalg.cholesky(A)


def iteration_report(args, device, dataset) -> common.Report:
    from gphdm import GPHDM

    reps = common.repeats(args, full=7, quick=1)
    model = GPHDM(2, device=device)
    model.setup(dataset, seed=0)
    N = model.n_points
    ev = evaluation_fn(model)
    t = common.interleaved({"iteration": ev, "floor": floor_fn(model, device), "cholesky": cholesky_fn(N, device)},
                           repeats=reps, warmup=1, device=device)
    r_floor = common.paired_ratio(t["iteration"], t["floor"])
    r_chol = common.paired_ratio(t["iteration"], t["cholesky"])
    r_floor_cpu = common.paired_ratio(t["iteration"], t["floor"], key="cpu_all")
    S = int(model.step_src.shape[0])
    rep = common.Report(f"Training: one GPHDM(2) objective + gradient on the built-in data (N = {N}) vs its "
                        "linear-algebra floor")
    row = lambda name, s: [name, common.fmt_s(s["median"]), common.fmt_s(s["min"]), common.fmt_s(s["max"])]
    rep.table(["measured", "median", "min", "max"],
              [row("one objective + gradient (an L-BFGS evaluation)", t["iteration"]),
               row(f"linear-algebra floor: Cholesky + solve + inverse of {N} x {N}, and {model.latent_dim} x of "
                   f"{S} x {S}", t["floor"]),
               row(f"one plain Cholesky of {N} x {N}", t["cholesky"]),
               ["ratio iteration / floor (median of paired ratios)", common.fmt_x(r_floor), "", ""],
               ["ratio iteration / floor, process CPU time (with --threads 1: the work itself, less the "
                "machine's load)", common.fmt_x(r_floor_cpu), "", ""],
               ["ratio iteration / one Cholesky", common.fmt_x(r_chol), "", ""]],
              caption=f"{len(dataset.trajectories)} trajectories, Dy = {model.Y.shape[1]}; median of {reps} "
                      "interleaved repeats after one warm-up.")
    headers, rows, _ = common.iteration_breakdown(ev, device)
    rep.table(headers, rows, caption="Where one evaluation goes (torch.profiler):")
    rep.target("iteration / linear-algebra floor <= 1.5", common.fmt_x(r_floor), r_floor <= 1.5)
    return rep


def adam_objective(model0, iterations: int, lr: float = 0.05) -> float:
    """The former optimizer: fixed-step Riemannian Adam on the latent points and the log-hyperparameters."""
    import copy

    import geoopt

    model = copy.deepcopy(model0)
    X = geoopt.ManifoldParameter(model.latent_matrix().detach().clone(), manifold=model.manifold.geoopt_manifold())
    hyper = [p for n, p in model.named_parameters() if p.requires_grad and n != "latent_map.coords"]
    opt = geoopt.optim.RiemannianAdam([X, *hyper], lr=lr)
    best = -float("inf")
    for _ in range(iterations):
        opt.zero_grad(set_to_none=True)
        terms = model.objective_terms(X)
        (-terms["objective"]).backward()
        opt.step()
        best = max(best, float(terms["objective"].detach()))
    with torch.no_grad():
        final = float(model.objective_terms(X)["objective"])
    return final, best


def fit_report(args, device, dataset) -> common.Report:
    import copy

    from gphdm import GPHDM
    from gphdm.metrics import evaluate

    rep = common.Report(f"Training to convergence on {dataset.name} ({common.n_points(dataset)} points), and the "
                        "former fixed-step Riemannian Adam with 5x the iterations")
    rows, ok_all = [], True
    for name, D, dyn in (("GPHDM", 2, True), ("GPHDM", 3, True), ("GPHLVM", 2, False)):
        model = GPHDM(D, dynamics=dyn, device=device)
        model.setup(dataset, seed=0)
        start = copy.deepcopy(model)
        model.fit(None, max_iterations=args.max_iterations, progress=False)
        info = model.fit_info
        m = evaluate(model)
        t = time.perf_counter()
        adam_final, adam_best = adam_objective(start, 5 * info["iterations"])
        adam_s = time.perf_counter() - t
        ok = info["final_objective"] >= adam_final - 1e-4 * abs(adam_final)
        ok_all &= ok
        rows.append([f"{name} {D}-D", "yes" if info["converged"] else "no", info["iterations"], info["evaluations"],
                     common.fmt_s(info["seconds"]), f"{info['final_objective']:.6g}", f"{m['stress']['mean']:.4g}",
                     f"{100 * m['msj']['mean']:.3g}", f"{100 * m['mse']['mean']:.3g}",
                     f"{adam_final:.6g} (best {adam_best:.6g}, {common.fmt_s(adam_s)})"])
        rep.add(f"{name} {D}-D stopped: {info['stop_reason']}")
    rep.table(["model", "converged", "iterations", "evaluations", "wall time", "objective", "stress", "MSJ x100",
               "MSE x100", "Adam, 5x the iterations: objective"], rows,
              caption="L-BFGS (history 20, strong Wolfe) from the stress initialization, seed 0, default stopping rule "
                      f"(cap {args.max_iterations or 'default'}); Adam from the same initial model.")
    rep.target("converged objective >= Adam's after 5x the iterations (1e-4 relative)", "see table", ok_all)
    return rep


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    from gphdm.datasets import hand_grasps

    dataset = common.hand_grasps_n(200) if args.quick else hand_grasps(seed=0, per_grasp=args.per_grasp)
    reports = [iteration_report(args, device, dataset)]
    if args.fit and not args.quick:
        reports.append(fit_report(args, device, dataset))
    return reports


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--per-grasp", type=int, default=2, help="motions per grasp of the built-in data (default 2)")
    p.add_argument("--max-iterations", type=int, default=None, help="cap of the fits (default: fit()'s own)")
    p.add_argument("--no-fit", dest="fit", action="store_false", help="only the iteration against its floor")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
