"""Cost of one GPHDM training iteration against the Cholesky floor (issue 'The four models').

On the built-in dataset (``gphdm.datasets.hand_grasps()``, 38 motions, 1,346 points), an H^2 GPHDM
(``GPHDM(2)``, set up with seed 0): the time of one full training iteration (objective, backward,
geoopt RiemannianAdam step, as in ``gphdm.training.fit``) divided by the time of one Cholesky
factorization of a 1,300 x 1,300 SPD matrix plus its backward (torch autograd), both measured
interleaved in the same run (median of paired ratios). Target <= 4. A profile of one iteration
shows where the time goes. Optionally (``--fit-iterations K``) the wall time of a K-iteration
``model.fit`` (set-up included, reported apart), with the metrics of the result.

    python benchmarks/training.py [--device cpu] [--repeats 7] [--fit-iterations 1000] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402


def make_model(dataset, latent_dim: int, device, seed: int = 0, **kw):
    """(model, optimizer, setup seconds): a set-up GPHDM and the optimizer that fit() would build."""
    import geoopt
    from gphdm import GPHDM

    model = GPHDM(latent_dim, device=device, **kw)
    t = time.perf_counter()
    model.setup(dataset, seed=seed)
    common.sync(device)
    setup_s = time.perf_counter() - t
    opt = geoopt.optim.RiemannianAdam([p for p in model.parameters() if p.requires_grad], lr=0.05)
    return model, opt, setup_s


def iteration_fn(model, optimizer):
    """One training iteration: objective, backward, Riemannian Adam step (fit()'s core)."""
    def step():
        optimizer.zero_grad(set_to_none=True)
        loss = model.loss()
        loss.backward()
        optimizer.step()
        return loss
    return step


def cholesky_fn(n: int, device, seed: int = 0):
    """Cholesky of an n x n SPD matrix plus its backward (torch autograd), a fixed random cotangent."""
    g = torch.Generator(device=device).manual_seed(seed)
    B = torch.randn(n, n, generator=g, dtype=torch.float64, device=device)
    A = B @ B.T / n + torch.eye(n, dtype=torch.float64, device=device)
    G = torch.randn(n, n, generator=g, dtype=torch.float64, device=device).tril()
    Ar = A.clone().requires_grad_(True)

    def f():
        Ar.grad = None
        L = torch.linalg.cholesky(Ar)
        (L * G).sum().backward()
        return Ar.grad
    return f


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    from gphdm.datasets import hand_grasps

    reps = common.repeats(args, full=7, quick=1)
    dataset = common.hand_grasps_n(200) if args.quick else hand_grasps(seed=0)
    N = common.n_points(dataset)
    chol_n = N if args.quick else args.chol_n
    model, opt, setup_s = make_model(dataset, 2, device)
    it = iteration_fn(model, opt)
    ch = cholesky_fn(chol_n, device)
    t = common.interleaved({"iteration": it, "cholesky": ch}, repeats=reps, warmup=1, device=device)
    ratio = common.paired_ratio(t["iteration"], t["cholesky"])
    mem = common.peak_memory(it, device)
    rep = common.Report(f"Training: one GPHDM(2) iteration on the built-in data (N = {N}) vs the Cholesky floor")
    rep.table(["measured", "median", "min", "max"],
              [["one training iteration (objective + backward + RiemannianAdam step)",
                common.fmt_s(t["iteration"]["median"]), common.fmt_s(t["iteration"]["min"]),
                common.fmt_s(t["iteration"]["max"])],
               [f"Cholesky {chol_n} x {chol_n} + backward (torch autograd)", common.fmt_s(t["cholesky"]["median"]),
                common.fmt_s(t["cholesky"]["min"]), common.fmt_s(t["cholesky"]["max"])],
               ["ratio iteration / Cholesky (median of paired ratios)", common.fmt_x(ratio), "", ""]],
              caption=f"{len(dataset.trajectories)} trajectories, {N} points, Dy = {model.Y.shape[1]}; "
                      f"median of {reps} interleaved repeats; set-up (initialization) took {common.fmt_s(setup_s)}; "
                      f"peak memory of one iteration: {common.fmt_bytes(mem['peak_bytes'])} {mem['kind']} "
                      f"(+{common.fmt_bytes(mem['delta_bytes'])} over the resident set before it).")
    headers, rows, _ = common.iteration_breakdown(it, device)
    rep.table(headers, rows, caption="Where one iteration goes (torch.profiler; the likelihood has one N x N "
                                     "GP, the dynamics prior D = 2 GPs on the N - 38 steps sharing one Gram matrix):")
    rep.target("iteration / (Cholesky + backward) <= 4", common.fmt_x(ratio), ratio <= 4.0)
    if args.fit_iterations:
        rep.add(_fit(dataset, device, args.fit_iterations))
    return [rep]


def _fit(dataset, device, iterations: int) -> str:
    from gphdm import GPHDM
    from gphdm.metrics import evaluate

    model = GPHDM(2, device=device)
    t0 = time.perf_counter()
    model.setup(dataset, seed=0)
    t1 = time.perf_counter()
    c1 = time.process_time()
    model.fit(None, iterations=iterations, seed=0, lr=0.05, progress=False)  # continues from the set-up model
    common.sync(device)
    t2 = time.perf_counter()
    cpu = time.process_time() - c1
    m = evaluate(model)
    return common.markdown_table(
        ["fit", "set-up", "iterations", "total wall", "per iteration (wall)", "per iteration (CPU)", "final stress",
         "MSJ", "MSE"],
        [["GPHDM(2).fit, lr 0.05, seed 0", common.fmt_s(t1 - t0), f"{iterations}", common.fmt_s(t2 - t0),
          common.fmt_s((t2 - t1) / iterations), common.fmt_s(cpu / iterations), f"{m['stress']['mean']:.4g}",
          f"{m['msj']['mean']:.3g}", f"{m['mse']['mean']:.3g}"]])


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--chol-n", type=int, default=1300, help="size of the Cholesky floor's matrix (default 1300)")
    p.add_argument("--fit-iterations", type=int, default=0,
                   help="also time a fit of this many iterations (default 0: skip; the issue's figure is 1000)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
