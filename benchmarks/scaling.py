"""How one GPHDM training iteration scales with the number of points N (H^2 and H^3).

For N = 325, 650, 1300, 2600, 5200 (``--sizes``): built-in hand-grasp motions with about N points
(``hand_grasps(per_grasp=ceil(N / 673))``, then whole trajectories taken round-robin over the grasp
types until N is reached; the actual N is printed), a ``GPHDM(2)`` and a ``GPHDM(3)`` set up with
seed 0, and for each:

- the time of one training evaluation (one objective + gradient; an L-BFGS iteration is one or more; median of repeats,
  fewer at large N: a 5200 x 5200 float64 Cholesky alone is ~1.5 s here and its backward much more),
- the model's linear-algebra floor at the same N (the training benchmark's: a Cholesky factorization, a
  solve and a Cholesky inverse per matrix the model factors, ``training.floor_fn``; not autograd's
  Cholesky backward, which the model does not use), interleaved with the iteration, and the ratio
  evaluation / floor,
- the peak memory of one iteration (its first, untimed call);

then the exponent of time against N (least squares on log-log, over N >= 1300; target <= 3.2; taken
on the process CPU time, which with ``--threads 1`` does not move with the machine's load, and also
shown on the wall time),
the ratio target (<= 1.5 from N = 1300 up, the training benchmark's), and at the smallest N the share of an iteration that is
not kernel or Cholesky work (torch.profiler: the fixed per-iteration overhead).

    python benchmarks/scaling.py [--sizes 325 650 1300 2600 5200] [--dims 2 3] [--device cpu] [--quick]

``--gp sparse`` (or ``both``) adds the sparse GP (``GPHDM(2, gp="sparse", inducing=M)``, M = 128, 256, 512)
against the exact one for N = 1,346 to 40,000 (``--sparse-sizes``; the exact GP up to ``--exact-max``):
seconds per evaluation (objective + gradient), peak memory, the exponent in N; targets: M = 256 at
N = 20,000 <= 0.5 s and <= 4 GB, exponent <= 1.2.

    python benchmarks/scaling.py --gp sparse --threads 2
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
from training import evaluation_fn, floor_fn, make_model  # noqa: E402

FULL_SIZES = (325, 650, 1300, 2600, 5200)
QUICK_SIZES = (120, 240)
#: The sparse part's sizes: from the paper's scale to 30x it.
SPARSE_SIZES = (1346, 5000, 10000, 20000, 40000)
SPARSE_QUICK_SIZES = (120, 240)
BIG_N = 3000  # above: one timed call of each (they take minutes)


def reps_for(n: int, args) -> int:
    if args.repeats:
        return args.repeats
    if args.quick:
        return 1
    return 5 if n <= 700 else 3 if n <= 1400 else 2 if n <= 2800 else 1


def fit_exponent(ns, ts) -> float:
    if len(ns) < 2:
        return float("nan")
    slope, _ = np.polyfit(np.log(ns), np.log(ts), 1)
    return float(slope)


def run(args) -> list[common.Report]:
    """The parts that ``--gp`` selects: exact (the iteration against its floor), sparse, or both."""
    reports = run_exact(args) if args.gp in ("exact", "both") else []
    if args.gp in ("sparse", "both"):
        reports.append(run_sparse(args))
    return reports


def run_exact(args) -> list[common.Report]:
    device = common.setup_run(args)
    sizes = tuple(args.sizes) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)
    dims = tuple(args.dims)
    fit_from = args.fit_from if args.fit_from is not None else (0 if args.quick else 1300)
    rep = common.Report("Scaling: one GPHDM training iteration against N")
    results = {D: [] for D in dims}
    overhead = {}
    for n_target in sizes:
        dataset = common.hand_grasps_n(n_target)
        N = common.n_points(dataset)
        for D in dims:
            model, setup_s = make_model(dataset, D, device)
            it = evaluation_fn(model)
            ch = floor_fn(model, device)
            r = reps_for(N, args)
            if N <= BIG_N or r > 1:
                mem = common.peak_memory(it, device)  # also the iteration's warm-up call
                t = common.interleaved({"it": it, "chol": ch}, repeats=r, warmup=1, device=device)
            else:
                # calls of minutes: one timed call each, the iteration's peak memory taken during it
                box = {}
                mem = common.peak_memory(
                    lambda: box.setdefault("it", (common.time_once(it, device), common.last_cpu_time())), device)
                tc = common.time_once(ch, device)
                t = {"it": common.summarize([box["it"][0]], [box["it"][1]]),
                     "chol": common.summarize([tc], [common.last_cpu_time()])}
            res = {"N": N, "it": t["it"]["median"], "chol": t["chol"]["median"],
                   "it_cpu": t["it"]["cpu_median"], "chol_cpu": t["chol"]["cpu_median"],
                   "ratio": common.paired_ratio(t["it"], t["chol"]),
                   "ratio_cpu": common.paired_ratio(t["it"], t["chol"], key="cpu_all"), "mem": mem, "reps": r,
                   "setup": setup_s, "traj": len(dataset.trajectories)}
            results[D].append(res)
            if n_target == sizes[0]:
                headers, rows, other = common.iteration_breakdown(it, device)
                overhead[D] = (headers, rows, other)
            del model, it, ch
            print(f"[scaling] N={N} H^{D}: iteration {common.fmt_s(res['it'])}, floor "
                  f"{common.fmt_s(res['chol'])}, ratio {res['ratio']:.3g}", file=sys.stderr, flush=True)
    rows = []
    for D in dims:
        for res in results[D]:
            rows.append([f"H^{D}", res["N"], res["traj"], common.fmt_s(res["it"]), common.fmt_s(res["chol"]),
                         common.fmt_x(res["ratio"]), common.fmt_s(res["it_cpu"]), common.fmt_s(res["chol_cpu"]),
                         common.fmt_x(res["ratio_cpu"]), f"{common.fmt_bytes(res['mem']['peak_bytes'])} "
                         f"(+{common.fmt_bytes(res['mem']['delta_bytes'])})", res["reps"]])
    rep.table(["model", "N", "trajectories", "evaluation (wall)", "linear-algebra floor (wall)", "ratio (wall)",
               "evaluation (CPU)", "linear-algebra floor (CPU)", "ratio (CPU)",
               f"peak memory of an iteration ({results[dims[0]][0]['mem']['kind']}; rise)", "repeats"], rows,
              caption="Iteration: one objective + gradient (an L-BFGS evaluation); floor: the model's factorizations alone "
                      "(Cholesky, solve and Cholesky inverse per matrix), interleaved with it. Medians; ratios are medians of paired "
                      "ratios. CPU: the process's CPU time, which with one thread (--threads 1) is the work itself "
                      "and does not grow with the machine's load as the wall time does.")
    ex_rows = []
    for D in dims:
        sel = [r for r in results[D] if r["N"] >= fit_from * 0.97]
        ns = [r["N"] for r in sel]
        e_it = fit_exponent(ns, [r["it"] for r in sel])
        e_ch = fit_exponent(ns, [r["chol"] for r in sel])
        e_itc = fit_exponent(ns, [r["it_cpu"] for r in sel])
        e_chc = fit_exponent(ns, [r["chol_cpu"] for r in sel])
        ex_rows.append([f"H^{D}", f"{sel[0]['N'] if sel else '-'}..{sel[-1]['N'] if sel else '-'}", f"{e_itc:.3g}",
                        f"{e_chc:.3g}", f"{e_it:.3g}", f"{e_ch:.3g}"])
        ok = e_itc <= 3.2 if math.isfinite(e_itc) else None
        rep.target(f"H^{D}: exponent of evaluation time vs N <= 3.2 (N >= {fit_from}; CPU time, wall in the table)",
                   f"{e_itc:.3g} (wall {e_it:.3g})", ok)
        big = [r for r in results[D] if r["N"] >= fit_from * 0.97]
        worst = max((r["ratio"] for r in big), default=float("nan"))
        rep.target(f"H^{D}: evaluation / linear-algebra floor <= 1.5 for N >= {fit_from} (the training benchmark's target)",
                   ", ".join(f"{r['N']}: {r['ratio']:.3g}x" for r in big), worst <= 1.5 if big else None)
    rep.table(["model", "N range", "exponent: evaluation (CPU)", "exponent: floor (CPU)",
               "exponent: evaluation (wall)", "exponent: floor (wall)"], ex_rows,
              caption="Least-squares slope of log time against log N (the wall-time slopes also carry the changes "
                      "of the machine's load between sizes).")
    for D in dims:
        headers, rows, other = overhead[D]
        rep.table(headers, rows, caption=f"Fixed per-iteration overhead at the smallest N "
                                         f"({results[D][0]['N']}), H^{D}: where one iteration goes (torch.profiler).")
    return [rep]


def run_sparse(args) -> common.Report:
    """The sparse GP (gp="sparse", M inducing points) against the exact one, N from 1,346 to 40,000."""
    device = common.setup_run(args)
    sizes = tuple(args.sparse_sizes) if args.sparse_sizes else (SPARSE_QUICK_SIZES if args.quick else SPARSE_SIZES)
    inducing = tuple(args.inducing)
    rep = common.Report("Scaling: the sparse GP (Titsias' bound) against the exact GP, one GPHDM(2) evaluation")
    rows, series = [], {M: [] for M in inducing}
    for n_target in sizes:
        dataset = common.hand_grasps_n(n_target)
        N = common.n_points(dataset)
        kinds = [("exact", None)] if N <= args.exact_max else []
        kinds += [("sparse", M) for M in inducing]
        for gp, M in kinds:
            model, setup_s = make_model(dataset, 2, device, gp=gp, inducing=M)
            ev = evaluation_fn(model)
            r = reps_for(N, args) if gp == "exact" else (args.repeats or (1 if args.quick else 5))
            mem = common.peak_memory(ev, device)  # also the first warm-up call
            # sparse: one more warm-up; its first calls run on fresh memory (measured at N = 19,860, M = 256:
            # 0.8-0.9 s, then 0.5 s from the second call on)
            t = common.interleaved({"ev": ev}, repeats=r, warmup=0 if gp == "exact" else 1, device=device)["ev"]
            res = {"N": N, "s": t["median"], "cpu": t["cpu_median"], "peak": mem["peak_bytes"], "setup": setup_s}
            if gp == "sparse":
                series[M].append(res)
            rows.append([gp if M is None else f"sparse M={M}", N, common.fmt_s(res["s"]), common.fmt_s(res["cpu"]),
                         common.fmt_bytes(res["peak"]), f"{setup_s:.1f} s", r])
            print(f"[scaling sparse] N={N} {gp} M={M}: {common.fmt_s(res['s'])} per evaluation, "
                  f"peak {common.fmt_bytes(res['peak'])}", file=sys.stderr, flush=True)
            del model, ev
    rep.table(["GP", "N", "evaluation (wall)", "evaluation (CPU)", f"peak memory ({mem['kind']})", "set-up", "repeats"],
              rows, caption="One evaluation: the MAP objective and its gradient in every parameter (one L-BFGS "
                            "evaluation), medians. Peak memory of the process during the first call. Built-in "
                            "motions (hand_grasps with per_grasp ~ N / 673); the exact GP up to --exact-max points.")
    for M in inducing:
        sel = [r for r in series[M] if r["N"] >= 1300]
        e = fit_exponent([r["N"] for r in sel], [r["cpu"] for r in sel])
        rep.target(f"sparse M={M}: exponent of evaluation time vs N <= 1.2 (CPU time)", f"{e:.3g}",
                   e <= 1.2 if math.isfinite(e) else None)
    at = [r for r in series.get(256, []) if abs(r["N"] - 20000) <= 1000]
    if at:
        rep.target("sparse M=256 at N ~ 20,000: <= 0.5 s per evaluation (wall)", common.fmt_s(at[0]["s"]), at[0]["s"] <= 0.5)
        rep.target("sparse M=256 at N ~ 20,000: peak memory <= 4 GB", common.fmt_bytes(at[0]["peak"]),
                   at[0]["peak"] <= 4 * 2 ** 30)
    return rep


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--gp", choices=("exact", "sparse", "both"), default="exact",
                   help="exact: the iteration's scaling against its Cholesky floor; sparse: the sparse GP against the "
                        "exact one from 1,346 to 40,000 points; both")
    p.add_argument("--sparse-sizes", type=int, nargs="+", default=None, help="target numbers of points (sparse part)")
    p.add_argument("--inducing", type=int, nargs="+", default=[128, 256, 512], help="inducing points (sparse part)")
    p.add_argument("--exact-max", type=int, default=5400, help="largest N of the exact GP in the sparse part")
    p.add_argument("--sizes", type=int, nargs="+", default=None, help="target numbers of points")
    p.add_argument("--dims", type=int, nargs="+", default=[2, 3], help="latent dimensions (default 2 3)")
    p.add_argument("--fit-from", type=int, default=None, help="smallest N of the exponent fit (default 1300)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
