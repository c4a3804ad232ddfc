"""``gphdm plot``: a figure of a saved model, its latent space or its latent-versus-taxonomy distance error."""

from __future__ import annotations

from gphdm.cli.context import load_model, model_label, output_file


def model_colors(model) -> dict:
    """One colour per grasp class of the model, the same in every figure of it: every class with data
    except the rest node (the most common start, drawn black as 'start'), unless a motion ends there
    from elsewhere only as a reversed motion (then it is coloured by its start)."""
    from collections import Counter

    from gphdm.plotting import class_colors

    rest = Counter(model.start_nodes).most_common(1)[0][0]
    classes = {e for s, e in zip(model.start_nodes, model.end_nodes) if e != rest}
    classes |= {s for s, e in zip(model.start_nodes, model.end_nodes) if e == rest and s != rest}
    return class_colors(classes)


def label_colors(labels, palette: dict) -> dict:
    """Colours of reference labels such as ``"La (reversed)"``: their class's colour."""
    return {lab: palette[lab.split(" ")[0]] for lab in labels if lab.split(" ")[0] in palette}


def latent_figure(model, title=None):
    from gphdm.plotting import plot_latent

    return plot_latent(model.latents, model.geometry, model.end_nodes, start_nodes=model.start_nodes,
                       title=title if title is not None else f"{model.name}, {model.geometry} D={model.latent_dim}",
                       colors=model_colors(model))


def distance_error_figure(model, title=None):
    from gphdm.metrics import class_distance_matrices
    from gphdm.plotting import plot_distance_error

    A, B, classes = class_distance_matrices(model)
    return plot_distance_error(A, B, classes, title=title if title is not None else
                               f"{model.name}: class-mean latent vs taxonomy distance")


def cmd_plot(args, signals) -> int:
    from gphdm.plotting import save_figure

    out = output_file(args.out, (".png", ".pdf"))
    model = load_model(args.model)
    fig = latent_figure(model) if args.kind == "latent" else distance_error_figure(model)
    save_figure(fig, out)
    print(f"wrote {out} ({args.kind} of {model_label(model)})")
    return 0
