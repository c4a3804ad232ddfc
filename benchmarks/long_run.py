"""Where the fit goes: one long run of the shipped fit, recorded every K iterations, and its curve.

The 2-D GPHDM (``--bc taxonomy``: with the taxonomy back-constraints) on the built-in data, seed 0, the
shipped ``fit`` and stopping rule up to ``--cap`` iterations; every ``--every`` iterations a record of the
objective, each of its weighted terms per sample (likelihood, dynamics prior, minus the stress term,
hyperparameter priors), the stress, every hyperparameter (raw, as optimized), the root-mean-square move of
the latent chart coordinates since the last record and the largest gradient entry. ``--out`` writes the
records as JSON (rewritten at every record, so an interrupted run keeps what it had); ``--plot PNG``
draws the objective and its terms against the iteration from such a file (``--from JSON``, no fit).

    python benchmarks/long_run.py --cap 8000 --out long-run.json [--bc taxonomy] [--threads 1]
    python benchmarks/long_run.py --from long-run.json --plot docs/images/long-run.png
    python benchmarks/long_run.py --cap 1500 --noise-floors 1e-4,1e-4 --out F.json   # GPyTorch's floors
    python benchmarks/long_run.py --cap 3000 --coarse 3 --out F.json   # coarse to fine, then all points
    python benchmarks/long_run.py --cap 12000 --out F.json --save M.pt    # to the rule; the model kept
    python benchmarks/long_run.py --floor-continuation 100:800,10:2000 --cap 12000 --out F.json

``--noise-floors Y,X`` replaces the noise floors (sigma^2 = floor + exp(raw); gphdm's are 1e-4 of each GP's
target variance, gphdm.models.gphdm.NOISE_FLOOR) by these absolute ones for the likelihood (Y) and the
dynamics prior (X; ``-`` keeps gphdm's), the initial noises kept where the model puts them (or at twice the floor, if that is
higher): e.g. 1e-4,1e-4, the bound of GPyTorch's Gaussian likelihood, which the GPHLVM authors' code uses
on the centered joint angles (radians). The experiment of docs/training.md, "The noise floors".

``--floor-continuation K:N,...`` fits in stages, each with both noise floors K times gphdm's for at most N
iterations (or to the rule), from the last stage's point with a fresh L-BFGS memory, then with gphdm's own
floors (the shipped objective, its noise priors untouched) to the rule; ``--cap`` caps the iterations of all
stages together. Each stage starts with its noise variances where the last one left them (raised to twice
its floor where they are below). The rows' ``iteration`` counts over all stages, ``stage`` is K (1: gphdm's);
the result's ``stages`` has each stage's iterations, seconds, objective and stop. The experiment of
docs/training.md, "A noise-floor continuation".
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402


def hyperparameters(model) -> dict:
    """Every trainable parameter that is not a latent one, as a list of floats."""
    return {n: p.detach().reshape(-1).tolist() for n, p in model.named_parameters()
            if p.requires_grad and not n.startswith("latent_map")}


def set_noise_floors(model, floor_y: float, floor_x: float | None) -> None:
    """Absolute noise floors for a model that ``setup`` has initialized (see the module docstring): the
    floor moved, the initial noise variance (and the noise prior's location, which is the initial raw
    noise) kept, or raised to twice the floor."""
    for noise, floor in ((model.likelihood_noise, floor_y), (getattr(model, "dynamics_noise", None), floor_x)):
        if floor is None or noise is None:
            continue
        variance = max(float(noise.variance.detach().max()), 2.0 * floor)
        noise.initialize(variance, floor)
    model.invalidate()


def continue_with_floors(model, multiple: float, base: dict) -> None:
    """Both noise floors at ``multiple`` x ``base`` (gphdm's floors of this model, by noise name), the noise
    variances kept (raised to twice the floor where below it, for a multiple above 1), the noise priors as
    ``setup`` put them; the fit's record and L-BFGS memory reset for a new stage."""
    import torch

    for name, floor0 in base.items():
        noise, floor = getattr(model, name), multiple * floor0
        variance = noise.variance.detach().clone()
        if multiple > 1:
            variance = torch.clamp(variance, min=2.0 * floor)
        with torch.no_grad():
            noise.raw.copy_(torch.log(torch.clamp(variance - floor, min=1e-300)))
            noise.floor.fill_(floor)
    model.invalidate()
    model.fitted_iterations, model.history, model.optimizer_state = 0, [], None


def long_run(dataset, bc: str, cap: int, every: int, out=None, threads=None, floors=None, coarse=None,
             save=None, continuation=None) -> dict:
    import torch

    import gphdm
    from gphdm.models.latents import chart_coords

    kw = {} if bc == "none" else {"back_constraints": True, "back_constraint_kernel": bc}
    model = gphdm.GPHDM(2, **kw)
    rows, last, stages = [], {}, []
    t0 = time.perf_counter()
    done = {"before": 0, "stage": None}  # iterations of the earlier stages; the stage's floor multiple

    def record(it, rec):
        if it % every and it != 1:
            return
        it += done["before"]
        with torch.no_grad():
            v = chart_coords(model.manifold, model.latent_matrix().detach())
        move = float(((v - last["v"]) ** 2).sum(1).mean().sqrt()) if "v" in last else None
        last["v"] = v
        N = model.n_points
        rows.append({"iteration": it, **({} if done["stage"] is None else {"stage": done["stage"]}),
                     "seconds": time.perf_counter() - t0, "objective": rec["objective"],
                     "stress": rec["stress"], "gradient_max": rec["gradient_max"], "rms_move": move,
                     "weighted": {"likelihood": model.config["likelihood_weight"] * rec["loglik"] / N,
                                  "dynamics": model.resolved_dynamics_weight * rec["log_prior_x"] / N,
                                  "minus_stress": -model.stress_weight * rec["stress"] / N,
                                  "hyperparameter_priors": rec["log_prior_theta"] / N},
                     "hyperparameters": hyperparameters(model)})
        if out:
            Path(out).write_text(json.dumps({"model": model.name, "rows": rows}))

    if continuation is not None:
        model.setup(dataset, seed=0)
        base = {n: float(getattr(model, n).floor) for n in ("likelihood_noise", "dynamics_noise")}
        for multiple, n in [*continuation, (1.0, None)]:
            left = cap - done["before"]
            if left <= 0:
                break
            continue_with_floors(model, multiple, base)
            done["stage"], started = multiple, time.perf_counter()
            model.fit(None, max_iterations=left if n is None else min(n, left), callback=record, threads=threads)
            info = model.fit_info
            done["before"] += info["iterations"]
            stages.append({"floor_multiple": multiple, "iterations": info["iterations"],
                           "seconds": time.perf_counter() - started, "objective": info["final_objective"],
                           "converged": info["converged"], "stop_reason": info["stop_reason"]})
    elif floors is None:
        model.fit(dataset, seed=0, max_iterations=cap, callback=record, threads=threads, coarse=coarse)
    else:  # the same start, the floors moved, then the same fit
        model.setup(dataset, seed=0)
        model.fitted_iterations, model.history = 0, []
        set_noise_floors(model, *floors)
        model.fit(None, max_iterations=cap, callback=record, threads=threads)
    result = {"model": model.name, "points": model.n_points, "fit_info": model.fit_info, "rows": rows,
              **({"stages": stages} if continuation is not None else {}),
              "noise_floors": {k: float(getattr(model, n).floor) for k, n in (("y", "likelihood_noise"), ("x", "dynamics_noise"))},
              "machine": common.machine_line("cpu")}
    if out:
        Path(out).write_text(json.dumps(result))
    if save:
        model.save(save)
    return result


def plot(result: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["rows"] if r["iteration"] >= 100] or result["rows"]  # past the first fast climb
    it = [r["iteration"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].plot(it, [r["objective"] for r in rows], color="k")
    axes[0].set(xlabel="L-BFGS iteration", ylabel="objective (per sample)",
                title=f"{result['model']}, {result.get('points', '?')} points: objective")
    axes[0].axvline(1000, color="0.6", ls="--", lw=1)
    axes[0].text(1000, axes[0].get_ylim()[0], " default cap", color="0.4", va="bottom", fontsize=8)
    for key, label in (("likelihood", "likelihood"), ("dynamics", "dynamics prior"), ("minus_stress", "- stress term")):
        axes[1].plot(it, [r["weighted"][key] - rows[0]["weighted"][key] for r in rows], label=label)
    axes[1].set(xlabel="L-BFGS iteration", ylabel=f"change since iteration {rows[0]['iteration']}",
                title="weighted terms (per sample)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> list[common.Report]:
    common.setup_run(args)
    if args.from_json:
        result = json.loads(Path(args.from_json).read_text())
    else:
        from gphdm.datasets import hand_grasps

        data = hand_grasps(per_grasp=1).subset(range(3)) if args.quick else hand_grasps(seed=0)
        result = long_run(data, args.bc, 20 if args.quick else args.cap, 5 if args.quick else args.every,
                          args.out, args.threads, args.noise_floors, args.coarse, args.save, args.floor_continuation)
    if args.plot:
        plot(result, args.plot)
    rows = result["rows"]
    rep = common.Report(f"Long run: {result['model']} on {result.get('points', '?')} points")
    rep.table(["iteration", "seconds", "objective", "likelihood", "dynamics", "- stress", "stress", "RMS move"],
              [[r["iteration"], f"{r['seconds']:.0f}", f"{r['objective']:.4f}", f"{r['weighted']['likelihood']:.2f}",
                f"{r['weighted']['dynamics']:.2f}", f"{r['weighted']['minus_stress']:.2f}", f"{r['stress']:.3f}",
                "-" if r["rms_move"] is None else f"{r['rms_move']:.3f}"] for r in rows],
              caption="Weighted terms per sample, as the objective; RMS move: of the latent chart coordinates "
                      "since the previous record.")
    if result.get("stages"):
        rep.table(["floors (x gphdm's)", "iterations", "seconds", "objective", "converged", "stop"],
                  [[f"{s['floor_multiple']:g}", s["iterations"], f"{s['seconds']:.0f}", f"{s['objective']:.4f}",
                    s["converged"], s["stop_reason"]] for s in result["stages"]],
                  caption="The noise-floor continuation's stages (the last: gphdm's floors, the shipped objective).")
    info = result.get("fit_info")
    if info:
        rep.add(f"Stopped: {info['stop_reason']} ({info['iterations']} iterations, {info['seconds']:.0f} s).")
        rep.target("the long run reaches the stopping rule within its cap", info["stop_reason"], bool(info["converged"]))
    return [rep]


def floors(text: str) -> tuple[float, float | None]:
    """``Y,X``: two positive numbers; X may be ``-`` (the dynamics prior's floor left as gphdm sets it)."""
    import argparse

    try:
        y, x = text.split(",")
        y, x = float(y), None if x.strip() == "-" else float(x)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers Y,X (X may be -), got {text!r}") from None
    if not (y > 0 and (x is None or x > 0)):
        raise argparse.ArgumentTypeError(f"floors must be positive, got {text!r}")
    return y, x


def continuation_plan(text: str) -> list[tuple[float, int]]:
    """``K:N,...``: floor multiples above 1, decreasing, each with a positive iteration cap."""
    import argparse

    try:
        plan = [(float(k), int(n)) for k, n in (item.split(":") for item in text.split(","))]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K:N,... (a floor multiple and an iteration cap), got {text!r}") from None
    ks = [k for k, _ in plan]
    if not all(k > 1 for k in ks) or ks != sorted(ks, reverse=True) or len(set(ks)) != len(ks) or any(n < 1 for _, n in plan):
        raise argparse.ArgumentTypeError(f"floor multiples must be above 1 and decreasing, caps positive, got {text!r}")
    return plan


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--bc", default="none", choices=["none", "data", "taxonomy"], help="back-constraints (default none)")
    p.add_argument("--cap", type=int, default=8000, help="iterations at most (default 8000)")
    p.add_argument("--every", type=int, default=100, help="record every this many iterations (default 100)")
    p.add_argument("--out", default=None, help="write the records (JSON) here")
    p.add_argument("--save", default=None, metavar="PT", help="save the fitted model here (gphdm.load reads it)")
    p.add_argument("--from", dest="from_json", default=None, help="read the records from this JSON instead of fitting")
    p.add_argument("--plot", default=None, help="draw the curve into this PNG")
    p.add_argument("--noise-floors", default=None, type=floors, metavar="Y,X",
                   help="absolute noise-variance floors of the likelihood and the dynamics prior (X may be -; default: gphdm's)")
    p.add_argument("--coarse", type=int, default=None, metavar="K",
                   help="fit(coarse=K): a coarse stage on every K-th frame first (its seconds counted; the rows "
                        "are the stage on all points)")
    p.add_argument("--floor-continuation", default=None, type=continuation_plan, metavar="K:N,...",
                   help="stages with both noise floors K x gphdm's for at most N iterations each, then gphdm's floors "
                        "to the rule (the module docstring)")
    return p


def main(argv=None):
    p = parser()
    args = p.parse_args(argv)
    moved = [n for n, v in (("--coarse", args.coarse), ("--noise-floors", args.noise_floors),
                            ("--floor-continuation", args.floor_continuation)) if v is not None]
    if len(moved) > 1:
        p.error(f"{' and '.join(moved)} do not combine (each sets up the fit its own way)")
    if args.save and args.from_json:
        p.error("--save keeps a model this run fits; with --from nothing is fitted")
    common.emit(run(args), "cpu")


if __name__ == "__main__":
    main()
