"""Timing of motion generation on the built-in GPHDM 2-D (issue "Motion generation").

Usage::

    python benchmarks/generation.py [MODEL_PATH] [--iterations K] [--threads T]

Without MODEL_PATH a GPHDM 2-D is trained quickly (``--train-iterations``, default 100) on
``gphdm.datasets.hand_grasps()``. Prints one table: the time of one pullback-geodesic optimization step
(objective E + lam E_spline, its gradient, one Riemannian Adam step) for a 50-point path, of a full
300-step optimization (target: < 30 s), of the expected metric at 50 points, of one conditional
optimization step and of a 50-point mean prediction.
"""

from __future__ import annotations

import argparse
import time

import torch


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    import geoopt

    import gphdm
    import gphdm.datasets
    from gphdm.generation.conditional import conditional_objective
    from gphdm.generation.geodesic import geodesic_path
    from gphdm.generation.mean_prediction import mean_prediction
    from gphdm.generation.pullback import (_spline_coeffs, curve_energy, expected_metric, pullback_geodesic,
                                           spline_energy)

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", help="a trained model file (default: train a GPHDM 2-D quickly)")
    ap.add_argument("--train-iterations", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=300, help="pullback optimization steps to time")
    ap.add_argument("--steps", type=int, default=50, help="points per path")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--start", default="La")
    ap.add_argument("--goal", default="St")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    rows = []
    if args.model:
        model = gphdm.load(args.model)
        source = args.model
    else:
        t = time.perf_counter()
        model = gphdm.GPHDM(2)
        model.fit(gphdm.datasets.hand_grasps(), iterations=args.train_iterations, seed=0, progress=False)
        rows.append((f"train GPHDM 2-D, {args.train_iterations} iterations", time.perf_counter() - t))
        source = f"trained here ({args.train_iterations} iterations)"
    M = model.manifold
    a, b = model.class_point(args.start), model.class_point(args.goal)
    model.posterior()
    path0 = geodesic_path(model, a, b, args.steps)
    coeffs = _spline_coeffs(model, path0, model.posterior().inputs)

    rows.append((f"expected metric at {args.steps} points (no grad)",
                 _best_of(lambda: expected_metric(model, path0, coeffs), 5)))

    geo = geoopt.Lorentz() if model.geometry == "hyperbolic" else geoopt.Euclidean(ndim=1)
    inner = geoopt.ManifoldParameter(path0[1:-1].clone(), manifold=geo)
    opt = geoopt.optim.RiemannianAdam([inner], lr=0.02)

    def one_step():
        path = torch.cat([path0[:1], inner, path0[-1:]])
        loss = curve_energy(model, path, coeffs) + 1.0 * spline_energy(M, path)
        (g,) = torch.autograd.grad(loss, [inner])
        inner.grad = g
        opt.step()
        opt.zero_grad(set_to_none=True)

    one_step()  # warm up
    rows.append((f"one pullback step, {args.steps}-point path", _best_of(one_step, 10)))

    t = time.perf_counter()
    pullback_geodesic(model, a, b, steps=args.steps, iterations=args.iterations, rtol=0)  # all steps
    total = time.perf_counter() - t
    rows.append((f"pullback geodesic, {args.iterations} steps (target < 30 s)", total))

    if model.dynamics:
        X = path0.clone().requires_grad_(True)

        def cond_step():
            f = conditional_objective(model, X)
            torch.autograd.grad(f, [X])

        cond_step()
        rows.append((f"one conditional step (objective + gradient), {args.steps} points", _best_of(cond_step, 5)))
        t = time.perf_counter()
        mean_prediction(model, a, steps=args.steps)
        rows.append((f"mean prediction, {args.steps} points", time.perf_counter() - t))

    print(f"model: {model.name} D={model.latent_dim}, {model.n_points} points, {source}; "
          f"torch threads: {torch.get_num_threads()}")
    width = max(len(r[0]) for r in rows)
    print(f"| {'measurement'.ljust(width)} | seconds |")
    print(f"|{'-' * (width + 2)}|---------|")
    for name, sec in rows:
        print(f"| {name.ljust(width)} | {sec:7.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
