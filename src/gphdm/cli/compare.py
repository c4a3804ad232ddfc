"""``gphdm compare``: the paper's Table I and Fig. 4 on one dataset.

For each latent dimension D, the four models GPLVM (euclidean, no dynamics), GPDM (euclidean, dynamics),
GPHLVM (hyperbolic, no dynamics) and GPHDM (hyperbolic, dynamics) are trained with the same iterations,
seed and learning rate, evaluated with :func:`gphdm.metrics.evaluate`, and written as

- ``table.md``: one row per model, mean ± std of stress, MSJ ×100 and MSE ×100 (as the paper), the best
  (lowest) mean of each dimension's block in bold;
- ``table.json``: every number, with the settings and training times;
- ``models.png`` / ``models.pdf``: the latent spaces side by side, one row per dimension (Fig. 4);
- ``<model>_d<D>.pt``: the trained models (``gphdm.load``).
"""

from __future__ import annotations

import math
import time

from gphdm.cli import context
from gphdm.cli.context import Log, atomic_write_text, fit_model, fmt_pm, output_folder, say, write_json

#: The paper's order within a dimension block.
MODELS = (("GPLVM", "euclidean", False), ("GPDM", "euclidean", True),
          ("GPHLVM", "hyperbolic", False), ("GPHDM", "hyperbolic", True))

_METRICS = (("stress", "Stress ↓", 1.0), ("msj", "MSJ (×100) ↓", 100.0), ("mse", "MSE (×100) ↓", 100.0))


def space_label(geometry: str, dim: int, markdown: bool = True, ascii: bool = False) -> str:
    """The paper's name of a latent space: R^D (Euclidean) or L^D (Lorentz), as unicode, mathtext or ASCII."""
    if ascii:
        return ("R" if geometry == "euclidean" else "L") + f"^{dim}"
    if not markdown:
        return r"$\mathbb{R}^{%d}$" % dim if geometry == "euclidean" else r"$\mathcal{L}^{%d}$" % dim
    sup = "".join("⁰¹²³⁴⁵⁶⁷⁸⁹"[int(c)] for c in str(dim))
    return ("ℝ" if geometry == "euclidean" else "𝓛") + sup


def dynamics_weight(option, dynamics: bool, n_joints: int, latent_dim: int) -> float:
    """beta2 of one model: ``'balanced'`` gives Dy/D to models with dynamics and 1 to the others."""
    if option == "balanced":
        return n_joints / latent_dim if dynamics else 1.0
    return float(option)


def markdown_table(rows: list[dict], caption: str) -> str:
    """Table I as markdown: ``rows`` are evaluate() results plus 'name', 'geometry', 'latent_dim'."""
    lines = [caption, "", "| Model | " + " | ".join(h for _, h, _ in _METRICS) + " |",
             "|---|" + "---:|" * len(_METRICS)]
    dims = sorted({r["latent_dim"] for r in rows})
    for D in dims:
        block = [r for r in rows if r["latent_dim"] == D]
        if len(dims) > 1:
            lines.append(f"| *latent dimension {D}* | | | |")
        best = {}  # the printed mean of the lowest value (ties as printed are all bold)
        for key, _, scale in _METRICS:
            finite = [r for r in block if r[key].get("mean") is not None and math.isfinite(r[key]["mean"])]
            low = min(finite, key=lambda r: r[key]["mean"]) if finite else None
            best[key] = None if low is None else fmt_pm(low[key], scale).split(" ± ")[0]
        for r in block:
            cells = []
            for key, _, scale in _METRICS:
                text = fmt_pm(r[key], scale)
                if best[key] is not None and text.split(" ± ")[0] == best[key]:
                    text = f"**{text}**"
                cells.append(text)
            lines.append(f"| {r['name']} {space_label(r['geometry'], D)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def cmd_compare(args, signals) -> int:
    import gphdm
    from gphdm.datasets import resolve_source
    from gphdm.metrics import evaluate
    from gphdm.plotting import plot_latent_grid, save_figure

    log = Log("compare")
    out = output_folder(args.out)
    dims = list(dict.fromkeys(args.latent_dims))
    dataset = resolve_source(args.data)
    if context.THREADS_NOTE:
        log(f"note: {context.THREADS_NOTE}")
    log(f"data {dataset.name}: {len(dataset)} trajectories, {dataset.n_points} samples of {dataset.dim} joints; "
        f"{4 * len(dims)} models, each to convergence (at most {args.iterations} iterations), seed {args.seed}"
        + (", back-constrained" if args.back_constraints else ""))
    rows, panels = [], []
    for D in dims:
        for name, geometry, dynamics in MODELS:
            beta2 = dynamics_weight(args.dynamics_weight, dynamics, dataset.dim, D)
            model = gphdm.GPHDM(D, geometry=geometry, dynamics=dynamics, back_constraints=args.back_constraints,
                                dynamics_weight=beta2)
            log(f"training {name} {space_label(geometry, D, ascii=True)}")
            t = time.perf_counter()
            fit_model(model, dataset, args.iterations, args.seed, log)
            seconds = time.perf_counter() - t
            fname = f"{name.lower()}_d{D}.pt"
            model.save(out / fname)
            res = evaluate(model)
            res.update(name=name, file=fname, train_seconds=seconds, iterations=model.fitted_iterations,
                       dynamics_weight=beta2, converged=bool(model.fit_info["converged"]),
                       stop_reason=model.fit_info["stop_reason"],
                       final_objective=model.history[-1]["objective"] if model.history else None)
            rows.append(res)
            log(f"{name} {space_label(geometry, D, ascii=True)}: {seconds:.1f} s, stress {fmt_pm(res['stress'], 1)}, "
                f"MSJ x100 {fmt_pm(res['msj'], 100)}, MSE x100 {fmt_pm(res['mse'], 100)}; wrote {fname}")
            panels.append({"latents": model.latents, "geometry": geometry, "end_nodes": model.end_nodes,
                           "start_nodes": model.start_nodes,
                           "title": f"{name} {space_label(geometry, D, markdown=False)}"})
    caption = (f"Table I on {dataset.name} ({len(dataset)} trajectories, {dataset.n_points} samples): mean ± std "
               f"over anchored point pairs (stress), trajectories (MSJ) and trajectories (MSE); trained to "
               f"convergence ({sum(r['converged'] for r in rows)} of {len(rows)} converged within {args.iterations} "
               f"iterations), seed {args.seed}" + (", back-constrained" if args.back_constraints else "")
               + (", dynamics prior weighted by Dy/D ('balanced')" if args.dynamics_weight == "balanced"
                  else f", beta2 = {args.dynamics_weight:g}")
               + ". Bold: the lowest mean in each latent dimension.")
    atomic_write_text(out / "table.md", markdown_table(rows, caption))
    write_json(out / "table.json", {"dataset": dataset.name, "n_points": dataset.n_points,
                                    "n_trajectories": len(dataset), "iterations": args.iterations,
                                    "seed": args.seed, "max_iterations": args.iterations, "back_constraints": bool(args.back_constraints),
                                    "dynamics_weight": args.dynamics_weight,
                                    "latent_dims": dims, "models": rows})
    fig = plot_latent_grid(panels, ncols=4, title=f"Latent spaces on {dataset.name}, trained to convergence")
    save_figure(fig, out / "models.png")
    save_figure(fig, out / "models.pdf")
    log("wrote table.md, table.json, models.png, models.pdf")
    say((out / "table.md").read_text(encoding="utf-8").rstrip("\n"))
    return 0
