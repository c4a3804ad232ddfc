"""``gphdm compare``: the paper's Table I and Fig. 4 on one dataset, by the paper's protocol
(:func:`gphdm.experiments.table_one`; docs/table-one.md).

For each latent dimension D and seed, the four models GPLVM (euclidean, no dynamics), GPDM (euclidean,
dynamics), GPHLVM (hyperbolic, no dynamics) and GPHDM (hyperbolic, dynamics) are trained to convergence
(back-constrained by default, free latents with ``--free-latents``), evaluated with
:func:`gphdm.metrics.evaluate`, and written as

- ``table.md``: one row per model, mean ± spread of stress, MSJ ×100 and MSE ×100 (as the paper; the
  spread is over the seeds when there are several), the seeds that converged and the training seconds,
  the best (lowest) mean of each dimension's block in bold, then the paper's criteria and whether they hold;
- ``table.json``: every number, per seed, with the protocol, the settings and the criteria;
- ``models.png`` / ``models.pdf``: the latent spaces of the first seed side by side, one row per
  dimension (Fig. 4);
- ``<model>_d<D>_s<seed>.pt``: the trained models (``gphdm.load``).
"""

from __future__ import annotations

from gphdm.cli import context
from gphdm.cli.context import Log, atomic_write_text, output_folder, say, write_json
from gphdm.errors import GPHDMError


def criteria_markdown(criteria: list[dict]) -> str:
    lines = ["| criterion | D | verdict | fits converged | figures |", "|---|---:|---|---|---|"]
    lines += [f"| {c['criterion']} | {c['latent_dim']} | {c['verdict'] if c['holds'] else '**' + c['verdict'] + '**'} "
              f"| {c['fits_converged']} | {c['figures']} |" for c in criteria]
    return "\n".join(lines) + "\n"


def cmd_compare(args, signals) -> int:
    from gphdm.cli.context import training_report
    from gphdm.datasets import resolve_source
    from gphdm.experiments import protocol_kernel, space_label, table_one
    from gphdm.plotting import plot_latent_grid, save_figure

    log = Log("compare")
    out = output_folder(args.out)
    dims = list(dict.fromkeys(args.latent_dims))
    seeds = list(dict.fromkeys(args.seeds))
    back_constraints = not args.free_latents
    if args.free_latents and args.back_constraint_kernel is not None:
        raise GPHDMError(f"--back-constraint-kernel {args.back_constraint_kernel} needs back-constraints, "
                         "not --free-latents")
    kernel = protocol_kernel(back_constraints, args.back_constraint_kernel)
    protocol = ("free latents" if not back_constraints else "back-constrained with the data kernel's map"
                if kernel == "data" else "taxonomy-based back-constraints, the paper protocol")
    dataset = resolve_source(args.data)
    if context.THREADS_NOTE:
        log(f"note: {context.THREADS_NOTE}")
    log(f"data {dataset.name}: {len(dataset)} trajectories, {dataset.n_points} samples of {dataset.dim} joints; "
        f"{4 * len(dims) * len(seeds)} models ({protocol}), "
        f"each to convergence (at most {args.iterations} iterations), seed{'s' if len(seeds) > 1 else ''} "
        + ", ".join(map(str, seeds)))

    def poll(it, rec):
        signals.poll()

    def report(model, result):
        for line in training_report(model):
            log("  " + line)

    table = table_one(dataset, latent_dims=dims, back_constraints=back_constraints, seeds=seeds,
                      back_constraint_kernel=kernel, gp=args.gp, inducing=args.inducing,
                      max_iterations=args.iterations, dynamics_weight=args.dynamics_weight, models_dir=out, log=log,
                      on_fit=report, fit_kwargs={"threads": context.THREADS_GIVEN, "callback": poll})
    unconverged = [f"{r['name']} D={r['latent_dim']} seed {r['seed']}" for r in table.runs if not r["converged"]]
    if unconverged:
        log(f"note: {len(unconverged)} of {len(table.runs)} fits reached the cap before converging: "
            + ", ".join(unconverged))
    criteria = table.criteria()
    text = table.markdown() + ("\nThe paper's criteria (docs/table-one.md), on the means over seeds:\n\n"
                               + criteria_markdown(criteria) if criteria else "")
    atomic_write_text(out / "table.md", text)
    write_json(out / "table.json", {"dataset": dataset.name, **table.to_dict()})
    first = seeds[0]
    panels = [{"latents": m.latents, "geometry": m.geometry, "end_nodes": m.end_nodes, "start_nodes": m.start_nodes,
               "title": f"{name} {space_label(m.geometry, D, markdown=False)}"}
              for (name, D, seed), m in table.models.items() if seed == first]
    fig = plot_latent_grid(panels, ncols=4, title=f"Latent spaces on {dataset.name} (seed {first})")
    save_figure(fig, out / "models.png")
    save_figure(fig, out / "models.pdf")
    log("wrote table.md, table.json, models.png, models.pdf and the models")
    say(text.rstrip("\n"))
    return 0
