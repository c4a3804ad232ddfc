"""The predecessor experiment (GPHLVM on the 94 recorded grasp poses) against the paper code's figures.

``GPHDM(D, dynamics=False, stress_weight=5500 (D = 2) or 6000 (D = 3), graph_radius=5.0)`` fitted
to convergence (L-BFGS, at most 1,000 iterations: ``--iterations``) on ``gphdm.datasets.static_poses`` of the
shared data (``../shared/data/hand_grasps/``: 94 poses, each anchored at its grasp class), for
D = 2 and 3: seconds per iteration (the fit loop's wall time / iterations, set-up apart), peak
memory of the fit, and the final stress and MSE (``gphdm.metrics.evaluate``: means).

The paper code's figures on this machine (given with the issue; the paper's H^2 kernel is the
1,000-feature Monte-Carlo estimator, redrawn at every call):
2-D 2.0 s/iteration (4.1 GB), stress 0.140, MSE 0.00185; 3-D 0.0052 s/iteration, stress 0.0449,
MSE 0.00019. Targets: 2-D >= 100x faster per iteration; stress and MSE no worse.

    python benchmarks/predecessor.py [--iterations 1000] [--device cpu] [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

PAPER = {2: {"s_per_it": 2.0, "mem": "4.1 GB", "stress": 0.140, "mse": 0.00185},
         3: {"s_per_it": 0.0052, "mem": "n/a", "stress": 0.0449, "mse": 0.00019}}
STRESS_WEIGHT = {2: 5500.0, 3: 6000.0}


def fit_one(dataset, D: int, iterations: int, device, bare_repeats: int = 20) -> dict:
    from gphdm import GPHDM
    from gphdm.metrics import evaluate

    model = GPHDM(D, dynamics=False, stress_weight=STRESS_WEIGHT[D], graph_radius=5.0, device=device)
    t0 = time.perf_counter()
    model.setup(dataset, seed=0)
    common.sync(device)
    t1 = time.perf_counter()
    c1 = time.process_time()
    mem = common.peak_memory(lambda: model.fit(None, max_iterations=iterations, seed=0, progress=False), device)
    common.sync(device)
    t2 = time.perf_counter()
    done = model.fit_info["iterations"]
    cpu_per_it = (time.process_time() - c1) / done
    m = evaluate(model)
    # one evaluation outside fit() (no line search, history, finiteness checks): fit's bookkeeping
    import copy

    from training import evaluation_fn

    probe = copy.deepcopy(model)
    step = evaluation_fn(probe)
    bare = common.time_median(step, repeats=bare_repeats, warmup=2, device=device)["median"]
    headers, rows, _ = common.iteration_breakdown(step, device)
    top = common.profile_table(step, rows=10)
    return {"top": top, "cpu_per_it": cpu_per_it, "setup": t1 - t0, "loop": t2 - t1, "per_it": (t2 - t1) / done,
            "iterations": done, "evaluations": model.fit_info["evaluations"], "converged": model.fit_info["converged"],
            "mem": mem, "bare": bare,
            "breakdown": (headers, rows),
            "stress": m["stress"]["mean"], "mse": m["mse"]["mean"], "msj": m["msj"]["mean"], "n": model.n_points}


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    from gphdm.datasets import static_poses

    folder = common.require_hand_grasps_dir()
    dataset = static_poses(folder / "grasp_dataset.npz", folder / "hand_grasps_closure.csv")
    iterations = args.iterations or (20 if args.quick else 1000)
    rep = common.Report(f"Predecessor: GPHLVM on the {len(dataset.trajectories)} recorded grasp poses, "
                        f"trained to convergence (at most {iterations} iterations)")
    rows, res = [], {}
    for D in (2, 3):
        r = fit_one(dataset, D, iterations, device, bare_repeats=3 if args.quick else 20)
        res[D] = r
        p = PAPER[D]
        rows.append([f"{D}-D, this project ({r['iterations']} iterations, {r['evaluations']} evaluations, "
                     f"{'converged' if r['converged'] else 'not converged'})",
                     f"{common.fmt_s(r['per_it'])} (CPU {common.fmt_s(r['cpu_per_it'])})",
                     f"{common.fmt_x(p['s_per_it'] / r['per_it'])} (CPU {common.fmt_x(p['s_per_it'] / r['cpu_per_it'])})",
                     f"{common.fmt_bytes(r['mem']['peak_bytes'])} ({r['mem']['kind']}; "
                     f"+{common.fmt_bytes(r['mem']['delta_bytes'])})",
                     f"{r['stress']:.4g}", f"{r['mse']:.3g}", common.fmt_s(r["setup"])])
        rows.append([f"{D}-D, paper code (given)", common.fmt_s(p["s_per_it"]), "1x", p["mem"], f"{p['stress']:.4g}",
                     f"{p['mse']:.3g}", ""])
    rep.table(["model", "time / iteration", "speed-up vs paper code", "peak memory (fit)", "final stress (mean)",
               "final MSE (mean)", "set-up"], rows,
              caption=(f"stress_weight 5500 (2-D) / 6000 (3-D), graph_radius 5, seed 0; time per iteration "
                       f"= the fit loop's wall time / its iterations (set-up apart; in brackets its process CPU time, which with "
                       f"--threads 1 does not grow with the machine's load). Peak memory: the process's peak "
                       "during the fit (and its rise over the resident set before)."))
    rep.table(["model", "fit() time / iteration", "bare iteration (median)", "fit() bookkeeping share"],
              [[f"{D}-D", common.fmt_s(res[D]["per_it"]), common.fmt_s(res[D]["bare"]),
                f"{100 * max(res[D]['per_it'] - res[D]['bare'], 0) / res[D]['per_it']:.0f}%"] for D in (2, 3)],
              caption="The fit loop's time per L-BFGS iteration against one bare evaluation (objective + gradient) "
                      "on a copy of the trained model; the difference is the line search's extra evaluations and "
                      "fit()'s bookkeeping (history, finiteness checks).")
    for D in (2, 3):
        rep.table(*res[D]["breakdown"], caption=f"Where a bare {D}-D iteration goes (torch.profiler):")
    rep.table(*res[2]["top"], caption="The ops with the most self time in a bare 2-D iteration (torch.profiler):")
    if iterations < 1000 and not all(res[D]["converged"] for D in (2, 3)):
        rep.add(f"Capped at {iterations} iterations before convergence: stress and MSE are not comparable.")
    sp = PAPER[2]["s_per_it"] / res[2]["per_it"]
    rep.target("2-D >= 100x faster per iteration than the paper code", common.fmt_x(sp), sp >= 100)
    rep.target("2-D <= 20 ms per iteration", common.fmt_s(res[2]["per_it"]), res[2]["per_it"] <= 0.020)
    for D in (2, 3):
        ok_s = res[D]["stress"] <= PAPER[D]["stress"]
        ok_m = res[D]["mse"] <= PAPER[D]["mse"]
        full = iterations >= 1000 or res[D]["converged"]
        rep.target(f"{D}-D stress no worse than {PAPER[D]['stress']}", f"{res[D]['stress']:.4g}", ok_s if full else None)
        rep.target(f"{D}-D MSE no worse than {PAPER[D]['mse']}", f"{res[D]['mse']:.3g}", ok_m if full else None)
    return [rep]


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=None, help="cap on the fit's iterations (default 1000; 20 with --quick)")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
