"""Training: the iteration against its linear-algebra floor, and the shipped fit against the direct one.

1. On the built-in dataset (``hand_grasps()``, N ~ 1,300 points), an H^2 GPHDM (``GPHDM(2)``, set up
   with seed 0): one objective + gradient (what each L-BFGS evaluation costs, as in ``fit``), the
   model's linear-algebra floor (the factorizations it needs, timed alone on SPD matrices of the same
   sizes: for the likelihood one Cholesky, one solve with the Dy columns and one Cholesky inverse of
   N x N; for the dynamics prior the same once per latent dimension on the S x S matrix of the
   steps' inputs; plain ``torch.linalg.cholesky`` / ``cholesky_solve`` / ``cholesky_inverse``), and one
   plain Cholesky of N x N. Interleaved round-robin, medians after a warm-up. Target: iteration /
   floor <= 1.5. A profile of the iteration shows where the time goes.
2. With ``--fit`` (the default unless ``--quick``): each model of ``--models`` (default the 2-D and 3-D
   GPHDM, the 2-D GPHLVM and the 2-D GPHDM with the taxonomy back-constraints) fitted from the same
   set-up model (seed 0) by the shipped fit (``fit()``'s default, the dynamics preconditioner) and by
   the two-level option (``precondition="two-level"``), default stopping rule and cap: the objective
   against wall time (a row per 10 s), and for each fit the time to within 0.1 % of the reference (the
   long run's objective from ``--reference``, else the best of the fits) and to the stopping rule.
   Targets (2-D GPHDM): within 0.1 % in <= 60 s, the stopping rule in <= 90 s.

    python benchmarks/training.py [--threads 2] [--repeats 7] [--per-grasp 2] [--max-iterations N] [--quick]
        [--models gphdm2 ...] [--reference benchmarks/results/long-runs.json]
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
    t = common.interleaved({"evaluation": ev, "floor": floor_fn(model, device), "cholesky": cholesky_fn(N, device)},
                           repeats=reps, warmup=1, device=device)
    r_floor = common.paired_ratio(t["evaluation"], t["floor"])
    r_chol = common.paired_ratio(t["evaluation"], t["cholesky"])
    r_floor_cpu = common.paired_ratio(t["evaluation"], t["floor"], key="cpu_all")
    # an L-BFGS iteration is one or more evaluations (its line search): their mean number over a short fit
    probe = GPHDM(2, device=device)
    probe.fit(dataset, max_iterations=5 if args.quick else 20, seed=0, progress=False, threads=args.threads)
    per_iteration = probe.fit_info["evaluations"] / max(probe.fit_info["iterations"], 1)
    S = int(model.step_src.shape[0])
    rep = common.Report(f"Training: one GPHDM(2) objective + gradient on the built-in data (N = {N}) vs its "
                        "linear-algebra floor")
    row = lambda name, s: [name, common.fmt_s(s["median"]), common.fmt_s(s["min"]), common.fmt_s(s["max"])]
    rep.table(["measured", "median", "min", "max"],
              [row("one objective + gradient (an L-BFGS evaluation)", t["evaluation"]),
               row(f"linear-algebra floor: Cholesky + solve + inverse of {N} x {N}, and {model.latent_dim} x of "
                   f"{S} x {S}", t["floor"]),
               row(f"one plain Cholesky of {N} x {N}", t["cholesky"]),
               ["ratio evaluation / floor (median of paired ratios)", common.fmt_x(r_floor), "", ""],
               ["ratio evaluation / floor, process CPU time (with --threads 1: the work itself, less the "
                "machine's load)", common.fmt_x(r_floor_cpu), "", ""],
               ["ratio evaluation / one Cholesky", common.fmt_x(r_chol), "", ""],
               [f"evaluations per L-BFGS iteration (mean over the first {probe.fit_info['iterations']} of a fit)",
                f"{per_iteration:.2f}", "", ""],
               ["ratio iteration / floor (evaluations per iteration x evaluation / floor)",
                common.fmt_x(per_iteration * r_floor), "", ""]],
              caption=f"{len(dataset.trajectories)} trajectories, Dy = {model.Y.shape[1]}; median of {reps} "
                      "interleaved repeats after one warm-up.")
    headers, rows, _ = common.iteration_breakdown(ev, device)
    rep.table(headers, rows, caption="Where one evaluation goes (torch.profiler):")
    rep.target("evaluation / linear-algebra floor <= 1.5", common.fmt_x(r_floor), r_floor <= 1.5)
    rep.target("iteration / linear-algebra floor <= 1.5 (the training issue's target)",
               common.fmt_x(per_iteration * r_floor), per_iteration * r_floor <= 1.5)
    return rep


#: The models of the fit comparison: (label, latent_dim, dynamics, GPHDM keywords).
FIT_MODELS = {
    "gphdm2": ("GPHDM 2-D", 2, True, {}),
    "gphdm3": ("GPHDM 3-D", 3, True, {}),
    "gphlvm2": ("GPHLVM 2-D", 2, False, {}),
    "gphdm2-taxonomy": ("GPHDM 2-D, taxonomy back-constraints", 2, True,
                        {"back_constraints": True, "back_constraint_kernel": "taxonomy"}),
    "gphdm3-taxonomy": ("GPHDM 3-D, taxonomy back-constraints", 3, True,
                        {"back_constraints": True, "back_constraint_kernel": "taxonomy"}),
    "gphlvm2-taxonomy": ("GPHLVM 2-D, taxonomy back-constraints", 2, False,
                         {"back_constraints": True, "back_constraint_kernel": "taxonomy"}),
}
#: The fits compared: the shipped one (fit()'s default, the direct fit with the dynamics preconditioner) first,
#: then the options: the two-level preconditioner, and a coarse stage on every 3rd frame first.
FITS = {"shipped (dynamics preconditioner)": {"precondition": "dynamics"},
        "two-level option": {"precondition": "two-level"},
        "coarse-to-fine option (every 3rd frame first)": {"precondition": "dynamics", "coarse": 3}}


def timed_fit(start, spec: dict, cap, dataset=None):
    """(model, [(seconds, objective)] per iteration on all points) of ``fit`` from a copy of the set-up model
    ``start``; with ``spec["coarse"]`` a new fit of the same model on ``dataset`` (the same seed, so the same
    start), its clock running from the coarse stage's beginning."""
    import copy

    trace = []
    t0 = time.perf_counter()
    record = lambda it, rec: trace.append((time.perf_counter() - t0, rec["objective"]))  # noqa: E731
    if spec.get("coarse"):
        model = type(start)(**start.config, device=start.device)
        model.fit(dataset, max_iterations=cap, seed=0, progress=False, callback=record, **spec)
    else:
        model = copy.deepcopy(start)
        model.fit(None, max_iterations=cap, progress=False, callback=record, **spec)
    return model, trace


def time_to(trace, target: float):
    """Seconds until the objective first reached ``target`` (None: never)."""
    return next((t for t, f in trace if f >= target), None)


def fit_report(args, device, dataset) -> list[common.Report]:
    import json

    from gphdm import GPHDM
    from gphdm.metrics import evaluate

    reference = json.loads(Path(args.reference).read_text()) if args.reference else {}
    reports = []
    for key in args.models:
        label, D, dyn, kw = FIT_MODELS[key]
        start = GPHDM(D, dynamics=dyn, device=device, **kw)
        start.setup(dataset, seed=0)
        fits = {name: timed_fit(start, spec, args.max_iterations, dataset) for name, spec in FITS.items()} if dyn else \
            {"shipped (no dynamics: no preconditioner)": timed_fit(start, {"precondition": "none"}, args.max_iterations)}
        ref = reference.get(key)
        ref_note = (f"the long run's objective {ref['objective']:.6g} ({ref['note']})" if ref else
                    "the best objective of the fits below (no --reference given for this model)")
        ref_value = ref["objective"] if ref else max(m.fit_info["final_objective"] for m, _ in fits.values())
        rep = common.Report(f"Fit to convergence on {dataset.name} ({common.n_points(dataset)} points): {label}")
        names = list(fits)
        horizon = max(tr[-1][0] for _, tr in fits.values())
        rows = []
        for k in range(1, int(horizon // 10) + 2):
            t = 10.0 * k
            rows.append([f"{t:.0f} s"] + [next((f"{f:.6g}" for s, f in reversed(tr) if s <= t), "-") for _, tr in fits.values()])
        rep.table(["wall time"] + names, rows, caption="Objective (higher is better) reached by each wall time, one row per 10 s.")
        summary = []
        for name, (model, tr) in fits.items():
            info, m = model.fit_info, evaluate(model)
            hit = time_to(tr, ref_value - 1e-3 * abs(ref_value))
            summary.append([name, "yes" if info["converged"] else "no (" + info["stop_reason"] + ")", info["iterations"],
                            info["evaluations"], common.fmt_s(info["seconds"]), f"{info['final_objective']:.6g}",
                            common.fmt_s(hit) if hit is not None else "not reached",
                            common.fmt_s(info["seconds"]) if info["converged"] else "not reached",
                            f"{m['stress']['mean']:.4g}", f"{100 * m['msj']['mean']:.3g}", f"{100 * m['mse']['mean']:.3g}"])
        rep.table(["fit", "converged", "iterations", "evaluations", "wall time", "objective",
                   "time to within 0.1 % of the reference", "time to the stopping rule", "stress", "MSJ x100", "MSE x100"],
                  summary, caption=f"Reference: {ref_note}. Seed 0, default stopping rule, cap "
                                   f"{args.max_iterations or 'default'}.")
        if key == "gphdm2" and dyn:
            shipped = fits[names[0]]
            hit = time_to(shipped[1], ref_value - 1e-3 * abs(ref_value))
            rep.target("2-D GPHDM: within 0.1 % of the reference in <= 60 s", common.fmt_s(hit) if hit else "not reached",
                       hit is not None and hit <= 60)
            info = shipped[0].fit_info
            rep.target("2-D GPHDM: the stopping rule in <= 90 s", common.fmt_s(info["seconds"]) if info["converged"]
                       else "not reached", bool(info["converged"]) and info["seconds"] <= 90)
        reports.append(rep)
    return reports


def run(args) -> list[common.Report]:
    device = common.setup_run(args)
    from gphdm.datasets import hand_grasps

    dataset = common.hand_grasps_n(200) if args.quick else hand_grasps(seed=0, per_grasp=args.per_grasp)
    reports = [iteration_report(args, device, dataset)]
    if args.fit and not args.quick:
        reports.extend(fit_report(args, device, dataset))
    return reports


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--per-grasp", type=int, default=2, help="motions per grasp of the built-in data (default 2)")
    p.add_argument("--max-iterations", type=int, default=None, help="cap of the fits (default: fit()'s own)")
    p.add_argument("--no-fit", dest="fit", action="store_false", help="only the iteration against its floor")
    p.add_argument("--models", nargs="+", default=["gphdm2", "gphdm3", "gphlvm2", "gphdm2-taxonomy"],
                   choices=sorted(FIT_MODELS), help="models of the fit comparison (default: 2-D and 3-D GPHDM, "
                   "2-D GPHLVM, 2-D GPHDM with the taxonomy back-constraints)")
    p.add_argument("--reference", default=None, help="JSON {model: {objective, note}}: the long runs' objectives "
                   "(benchmarks/results/long-runs.json) to time the fits against")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
