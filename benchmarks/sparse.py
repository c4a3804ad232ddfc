"""The sparse GP as a user meets it: exact against sparse at the paper's scale, a fit on 20,000 samples,
and generation on that model (issue "Past the exact GP").

    python benchmarks/sparse.py [--threads 2] [--fit-iterations 1000] [--big 20000] [--inducing 256]
                                [--models-dir DIR] [--parts compare big]

- ``compare``: on the built-in data (``hand_grasps()``, 1,346 samples), a 2-D GPHDM with the exact GP and
  with the sparse GP (``--inducing`` points), the same seed and the shipped fit, each to the stopping
  rule capped at ``--fit-iterations``: the objective, stress, MSJ and MSE of each (``gphdm.metrics.evaluate``)
  and their relative differences, the RMS difference of the two posterior means at the training data
  (degrees), whether each fit converged. Targets: within 10 %, and 0.5 degree.
- ``big``: a sparse 2-D GPHDM on ``--big`` built-in samples (``hand_grasps(per_grasp=k)``), fit to the rule
  (capped at ``--fit-iterations``): wall time, iterations, whether it converged (target: to the rule in
  <= 15 minutes); then each generation method on three far class pairs, 50 points (target <= 5 s each).

Models are kept in ``--models-dir`` (trained when missing). Every figure of a fit that ended at its cap
says so.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--models-dir", default=str(Path.home() / ".cache" / "gphdm-bench"),
                   help="where the trained models are kept (trained when missing)")
    p.add_argument("--fit-iterations", type=int, default=1000, help="cap of each fit (default 1000)")
    p.add_argument("--big", type=int, default=20000, help="samples of the large data set (default 20,000)")
    p.add_argument("--inducing", type=int, default=256, help="inducing points per GP (default 256)")
    p.add_argument("--pairs", type=int, default=3, help="class pairs generated on the large model (default 3)")
    p.add_argument("--parts", nargs="+", choices=("compare", "big"), default=["compare", "big"])
    return p


def trained(path: Path, make, dataset, cap: int, log_name: str):
    """(model, seconds of its fit or None when loaded) for ``path``: loaded, or made, fitted and saved."""
    import gphdm

    if path.exists():
        return gphdm.load(path), None
    model = make()
    t = time.perf_counter()
    model.fit(dataset, max_iterations=cap, seed=0, progress=False)
    seconds = time.perf_counter() - t
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    info = model.fit_info
    print(f"[sparse] {log_name}: {info['iterations']} iterations in {seconds:.0f} s, converged {info['converged']}",
          file=sys.stderr, flush=True)
    return model, seconds


def status(model) -> str:
    info = model.fit_info or {}
    it = info.get("iterations", model.fitted_iterations)
    return f"converged ({it} iterations)" if info.get("converged") else f"at the cap ({it} iterations), not converged"


def compare(args, rep: common.Report) -> None:
    import torch

    from gphdm import GPHDM
    from gphdm.datasets import hand_grasps
    from gphdm.metrics import evaluate

    ds = hand_grasps()
    cap = args.fit_iterations if not args.quick else 5
    if args.quick:
        ds = ds.subset(range(6))
    root = Path(args.models_dir)
    tag = "quick-" if args.quick else ""
    models = {
        "exact": trained(root / f"{tag}sparse-bench-exact-{cap}.pt", lambda: GPHDM(2), ds, cap, "exact fit"),
        "sparse": trained(root / f"{tag}sparse-bench-sparse{args.inducing}-{cap}.pt",
                          lambda: GPHDM(2, gp="sparse", inducing=args.inducing), ds, cap, "sparse fit"),
    }
    scores = {k: evaluate(m) for k, (m, _) in models.items()}
    rows = []
    for k, (m, sec) in models.items():
        s = scores[k]
        rows.append([k if k == "exact" else f"sparse M={args.inducing}", m.n_points, f"{m.history[-1]['objective']:.3f}",
                     f"{s['stress']['mean']:.4f}", f"{100 * s['msj']['mean']:.4f}", f"{100 * s['mse']['mean']:.4f}",
                     status(m), "loaded" if sec is None else f"{sec:.0f} s",
                     f"{(m.fit_info or {}).get('seconds', float('nan')):.0f} s"])
    rep.table(["GP", "N", "objective", "stress", "MSJ x100", "MSE x100", "fit", "this run", "fit time (record)"], rows,
              caption="2-D GPHDM, built-in data, seed 0, the shipped fit (preconditioned L-BFGS). The objective is each "
                      "model's own (the sparse one is a lower bound on the exact marginal).")
    ex, sp = models["exact"][0], models["sparse"][0]
    with torch.no_grad():
        rms = float(((ex.predict(ex.latent)[0] - sp.predict(sp.latent)[0]) ** 2).mean().sqrt())
        rms_own = float(((sp.predict(sp.latent)[0] - (sp.Y + sp.y_mean)) ** 2).mean().sqrt())
    both = "both fits converged" if all((m.fit_info or {}).get("converged") for m in (ex, sp)) else \
        "NOT both converged: figures at the cap"
    for key, label in (("stress", "stress"), ("msj", "MSJ"), ("mse", "MSE")):
        a, b = scores["exact"][key]["mean"], scores["sparse"][key]["mean"]
        rel = abs(b - a) / abs(a) if a else float("nan")
        rep.target(f"sparse M={args.inducing} {label} within 10 % of the exact ({both})", f"{100 * rel:.1f} %",
                   rel <= 0.10 if math.isfinite(rel) else None)
    deg = math.degrees(rms)
    rep.target(f"posterior means at the training data within 0.5 degree RMS, exact vs sparse, each at its own latents "
               f"({both})", f"{deg:.2f} deg (sparse vs its data: {math.degrees(rms_own):.2f} deg)", deg <= 0.5)


def big(args, rep: common.Report) -> None:
    from gphdm import GPHDM
    from gphdm.datasets import hand_grasps

    n = args.big if not args.quick else 300
    per_grasp = max(1, math.ceil(n / 673.0))
    ds = hand_grasps(per_grasp=per_grasp)
    cap = args.fit_iterations if not args.quick else 5
    root = Path(args.models_dir)
    tag = "quick-" if args.quick else ""
    model, sec = trained(root / f"{tag}sparse-bench-big{per_grasp}-sparse{args.inducing}-{cap}.pt",
                         lambda: GPHDM(2, gp="sparse", inducing=args.inducing), ds, cap, f"fit on {ds.n_points} samples")
    info = model.fit_info
    minutes = info["seconds"] / 60
    rep.target(f"sparse M={args.inducing} 2-D GPHDM on {model.n_points} samples fitted to the stopping rule in <= 15 "
               f"minutes", f"{status(model)} in {minutes:.1f} min (objective {info['final_objective']:.3f})",
               bool(info["converged"]) and minutes <= 15)
    hist = model.history
    wanted = {1, 50, 100, 200, 300, 500, 700} | set(range(1000, info["iterations"] + 1, 1000))
    marks = [h for h in hist if h["iteration"] in wanted or h is hist[0] or h is hist[-1]]
    kept = "" if not hist or hist[0]["iteration"] <= 1 else (
        f"; a model file keeps the last {len(hist):,} iterations' records, so the table starts at {hist[0]['iteration']:,}")
    rep.table(["iteration", "objective", "stress"], [[h["iteration"], f"{h['objective']:.3f}", f"{h.get('stress', float('nan')):.4f}"]
                                                    for h in marks],
              caption=f"The large fit's objective by iteration ({status(model)}{kept}).")
    from generation import far_pairs

    pairs = far_pairs(model, args.pairs if not args.quick else 1)
    t = time.perf_counter()
    model.posterior(), model.dynamics_posterior()
    rep.add(f"The posteriors of the {model.n_points}-sample model factored in {time.perf_counter() - t:.2f} s (once).")
    rows, worst = [], {}
    for start, goal in pairs:
        for method in ("pullback", "conditional", "mean", "geodesic"):
            t = time.perf_counter()
            motion = model.generate(method, start, goal=None if method == "mean" else goal, steps=50)
            s = time.perf_counter() - t
            worst[method] = max(worst.get(method, 0.0), s)
            rows.append([f"{start} -> {goal}", method, f"{s:.2f} s", motion.info.get("converged", "-"),
                         motion.info.get("stop_reason", "")])
    rep.table(["pair", "method", "seconds (first call, posterior factored)", "converged", "stop reason"], rows,
              caption=f"50-point motions on the {model.n_points}-sample sparse model ({status(model)}).")
    for method in ("pullback", "conditional", "mean"):
        rep.target(f"{method} on the {model.n_points}-sample sparse model <= 5 s per 50-point path (worst of "
                   f"{len(pairs)})", f"{worst[method]:.2f} s", worst[method] <= 5.0)


def run(args) -> list[common.Report]:
    common.setup_run(args)
    rep = common.Report("The sparse GP: exact against sparse, a large fit, generation on it")
    if "compare" in args.parts:
        compare(args, rep)
    if "big" in args.parts:
        big(args, rep)
    return [rep]


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
