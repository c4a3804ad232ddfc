"""``gphdm plot``: a figure of a saved model, its latent space or its latent-versus-taxonomy distance error."""

from __future__ import annotations

from gphdm.cli.context import load_model, model_label, output_file


def model_colors(model) -> dict:
    """One colour per class of the model, the same in every figure of it: the classes its trajectories
    are coloured by (:func:`gphdm.plotting.class_keys`; the rest node is drawn black as 'start')."""
    from gphdm.plotting import class_colors, class_keys

    return class_colors(class_keys(model.end_nodes, model.start_nodes)[0])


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


def save_motion_animation(model, motion, path, title=None):
    """The decoded ``motion`` as an animated hand beside its latent path (.gif, or .mp4 with ffmpeg)."""
    from gphdm.plotting.animation import animate_motion, save_animation

    anim = animate_motion(motion.mean, motion.joint_names, motion.latent, model.latents, model.geometry,
                          model.end_nodes, start_nodes=model.start_nodes, colors=model_colors(model),
                          title=title or f"{motion.method}: {motion.start} → {motion.goal}")
    return save_animation(anim, path)


def cmd_plot(args, signals) -> int:
    from gphdm.plotting import save_figure

    out = output_file(args.out, (".png", ".pdf"))
    model = load_model(args.model)
    fig = latent_figure(model) if args.kind == "latent" else distance_error_figure(model)
    save_figure(fig, out)
    print(f"wrote {out} ({args.kind} of {model_label(model)})")
    return 0
