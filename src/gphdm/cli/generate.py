"""``gphdm generate``: one motion from a saved model (mean prediction, conditional optimization, pullback-metric
geodesic or hyperbolic geodesic), written as CSV or NPZ."""

from __future__ import annotations

from gphdm.cli.context import METHOD_TITLES, Log, load_model, model_label, output_file, parse_endpoint
from gphdm.errors import GPHDMError


def cmd_generate(args, signals) -> int:
    import torch

    from gphdm.metrics import motion_summary

    out = output_file(args.out, (".csv", ".npz"))
    animate = None
    if args.animate is not None:
        from gphdm.plotting.animation import check_animation_path

        try:
            animate = check_animation_path(output_file(args.animate, (".gif", ".mp4"), "--animate"))
        except GPHDMError as exc:
            raise GPHDMError(f"--animate {exc}") from None
    log = Log("generate")
    model = load_model(args.model)
    start = parse_endpoint(model, args.start, "--start")
    goal = None
    if args.goal is not None:
        goal = parse_endpoint(model, args.goal, "--goal")
    if args.method != "mean" and goal is None:
        raise GPHDMError(f"--method {args.method} needs --goal CLASS")
    same = goal is not None and (start == goal if isinstance(start, str) and isinstance(goal, str) else
                                 isinstance(start, torch.Tensor) and isinstance(goal, torch.Tensor)
                                 and start.shape == goal.shape and bool(torch.equal(start, goal)))
    if same:
        raise GPHDMError(f"--start and --goal are the same ({args.start!r}): a path from a point to itself is that "
                         "point; pick two different classes or points (or --method mean without --goal)")
    if args.method == "mean" and goal is not None:
        log("note: mean prediction cannot aim; --goal only stops the path once it gets close")
    log(f"{METHOD_TITLES[args.method]} from {args.start}" + (f" to {args.goal}" if goal is not None else "")
        + f", {args.steps} points, with {model_label(model)}")
    motion = model.generate(args.method, start, goal=goal, steps=args.steps)
    motion.save(out)
    s = motion_summary(model, motion)
    if motion.stopped_early:
        log(f"warning: {args.method} stopped early: {motion.info_line()}")
    elif args.method == "mean":
        log(f"note: {motion.info.get('stop_reason')}")
    if model.prediction_jitter:
        log(f"note: the model's kernel matrices needed Cholesky jitter {model.prediction_jitter:.2g} for prediction")
    if animate is not None:
        from gphdm.cli.plot import save_motion_animation

        save_motion_animation(model, motion, animate)
        log(f"wrote {animate}")
    log("done")
    print(f"wrote {out}: {s['points']} points of {len(motion.joint_names)} joints, latent path length "
          f"{s['latent_length']:.3f}, predictive std mean {s['std_mean']:.4f} / max {s['std_max']:.4f}")
    return 0
