"""``gphdm generate``: one motion from a saved model (mean prediction, conditional optimization, pullback-metric
geodesic or hyperbolic geodesic), written as CSV or NPZ."""

from __future__ import annotations

from gphdm.cli.context import METHOD_TITLES, Log, load_model, model_label, output_file, parse_endpoint
from gphdm.errors import GPHDMError


def quality_line(q: dict) -> str:
    """The quality figures of a motion (:func:`gphdm.metrics.motion_quality`) in one line."""
    return (f"quality: decoded MSJ {q['decoded_msj']:.4g}, mean variance {q['var_mean']:.3g}, distance to data "
            f"{q['data_distance']:.3f}, outside joint ranges {100 * q['outside_range']:.1f} %, end poses / class "
            f"spread {q['start_pose_ratio']:.2f} and {q['goal_pose_ratio']:.2f}, dynamics log-density per step "
            f"{q['dynamics_logpdf']:.2f}")


def _method_options(args) -> dict:
    """The method's own options from the command line (``--dynamics-noise``: conditional only)."""
    if args.dynamics_noise is None:
        return {}
    if args.method != "conditional":
        raise GPHDMError(f"--dynamics-noise is an option of --method conditional, not {args.method}")
    return {"dynamics_noise": args.dynamics_noise}


def _fitted_noise(motion) -> bool:
    """Whether a motion's path had the model's fitted dynamics noise (or no dynamics noise of its own)."""
    from gphdm.generation.conditional import FITTED_NOISE

    return motion.info.get("dynamics_noise_from", FITTED_NOISE) == FITTED_NOISE


def _all_pairs(args, options: dict) -> int:
    import sys
    import time
    from pathlib import Path

    from gphdm.generation.library import generate_library, library_pairs, worst_pairs

    for opt, given in (("--start", args.start), ("--goal", args.goal), ("--animate", args.animate)):
        if given is not None:
            raise GPHDMError(f"--all-pairs makes every pair: leave out {opt}")
    from gphdm.generation.methods import REGISTRY

    if not REGISTRY[args.method].needs_goal:
        aiming = ", ".join(n for n, m in REGISTRY.items() if m.needs_goal)
        raise GPHDMError(f"--all-pairs needs a method that aims at a goal ({aiming})")
    folder = Path(args.out)
    if folder.suffix.lower() in (".csv", ".npz"):
        raise GPHDMError(f"--out {folder}: with --all-pairs, --out is a folder (one CSV per pair and summary.csv)")
    log = Log("generate")
    model = load_model(args.model)
    pairs = library_pairs(model)
    done = sum((folder / f"{a}-{b}.csv").exists() for a, b in pairs)
    log(f"{METHOD_TITLES[args.method]} library: {len(pairs)} ordered pairs of {args.steps} points with "
        f"{model_label(model)}" + (f"; {done} already in {folder}, kept" if done else ""))
    early = []

    def on_pair(row, reused):
        if not reused and row["converged"] is False:
            early.append(f"{row['start']}-{row['goal']}")

    t0 = time.perf_counter()
    rows = generate_library(model, args.method, folder, pairs=pairs, steps=args.steps, progress=sys.stderr.isatty(),
                            on_pair=on_pair, timing=args.timing, **options)
    took = time.perf_counter() - t0
    if early:
        log(f"warning: {len(early)} of {len(pairs)} paths stopped before converging: {', '.join(early[:8])}"
            + (" ..." if len(early) > 8 else "") + " (summary.csv, column stop_reason)")
    log("done")
    made = [r for r in rows if r["seconds"] == r["seconds"]]
    per = f", {took / len(made):.2f} s per pair" if made else ""
    print(f"wrote {len(rows)} motions and {folder / 'summary.csv'} in {took:.0f} s{per}")
    for field, label in (("var_mean", "highest mean variance"), ("decoded_msj", "highest decoded MSJ"),
                         ("outside_range", "most decoded values outside the joint ranges")):
        worst = worst_pairs(rows, field)
        print(f"worst pairs, {label}: " + ", ".join(f"{r['start']}->{r['goal']} {r[field]:.3g}" for r in worst))
    return 0


def cmd_generate(args, signals) -> int:
    import torch

    from gphdm.metrics import motion_quality, motion_summary

    options = _method_options(args)
    if args.all_pairs:
        return _all_pairs(args, options)
    if args.start is None:
        raise GPHDMError("--start CLASS is needed (or --all-pairs for every pair of classes)")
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
    from gphdm.generation.methods import REGISTRY

    if REGISTRY[args.method].needs_goal and goal is None:
        raise GPHDMError(f"--method {args.method} needs --goal CLASS")
    same = goal is not None and (start == goal if isinstance(start, str) and isinstance(goal, str) else
                                 isinstance(start, torch.Tensor) and isinstance(goal, torch.Tensor)
                                 and start.shape == goal.shape and bool(torch.equal(start, goal)))
    if same:
        raise GPHDMError(f"--start and --goal are the same ({args.start!r}): a path from a point to itself is that "
                         "point; pick two different classes or points (or --method mean without --goal)")
    if not REGISTRY[args.method].needs_goal and goal is not None:
        log(f"note: {METHOD_TITLES[args.method]} cannot aim; --goal only stops the path once it gets close")
    log(f"{METHOD_TITLES[args.method]} from {args.start}" + (f" to {args.goal}" if goal is not None else "")
        + f", {args.steps} points, with {model_label(model)}")
    motion = model.generate(args.method, start, goal=goal, steps=args.steps, timing=args.timing, **options)
    motion.save(out)
    s = motion_summary(model, motion)
    if motion.stopped_early:
        log(f"warning: {args.method} stopped early: {motion.info_line()}")
    elif motion.info.get("came_to_rest"):
        i = motion.info
        log(f"warning: {METHOD_TITLES[args.method]} came to rest after {i['points']} points, "
            f"{i.get('rest_distance_to_class', float('nan')):.3g} from class {i.get('rest_nearest_class')}: {i['stop_reason']}")
    elif not REGISTRY[args.method].needs_goal:  # a free rollout: where and why it stopped
        log(f"note: {motion.info.get('stop_reason')}")
    if model.prediction_jitter:
        log(f"note: the model's kernel matrices needed Cholesky jitter {model.prediction_jitter:.2g} for prediction")
    if motion.info.get("variances_clamped"):
        log(f"note: {motion.info['variances_clamped']} posterior variance(s) came out below 0 by rounding (lowest "
            f"{motion.info['most_negative_variance']:.2g}) and were set to 0")
    if motion.info.get("frechet_unconverged"):
        log(f"note: {motion.info['frechet_unconverged']} class point(s) (Frechet means) stopped at their iteration cap, "
            f"last step {motion.info['frechet_last_step']:.2g}")
    stages = motion.info.get("stages") or []
    if len(stages) > 1:
        early = sum(not st["converged"] for st in stages[:-1])
        own = "the model's" if _fitted_noise(motion) else "the path's"
        log(f"note: the path was optimized in {len(stages)} stages, the first {len(stages) - 1} with the dynamics "
            f"noise raised (from {max(stages[0]['noise']):.2g} down to {own} {max(stages[-1]['noise']):.2g}); "
            f"the motion is the last stage's" + (f"; {early} earlier stage(s) stopped at their cap" if early else ""))
    if not _fitted_noise(motion):
        log(f"note: the path's dynamics prior has {motion.info['dynamics_noise_from']} as its noise, not the model's "
            f"fitted noise (--dynamics-noise)")
    if motion.info.get("off_data_points"):
        raw = motion.latent_raw if motion.latent_raw is not None else motion.latent
        log(f"note: {motion.info['off_data_points']} of {len(raw)} path points lie off the data (the dynamics GP's "
            f"variance there above half its prior), up to {motion.info['farthest_from_data']:.3g} from the nearest "
            "training latent: the conditional objective charges steps there by the prior variance, not the dynamics "
            "noise (docs/math.md, 'Conditional optimization')")
    if motion.info.get("preconditioner_failures"):
        log(f"note: {motion.info['preconditioner_failures']} rebuild(s) of the path optimizer's preconditioner failed; "
            "the scalar L-BFGS scaling was used until the next")
    if animate is not None:
        from gphdm.cli.plot import save_motion_animation

        save_motion_animation(model, motion, animate)
        log(f"wrote {animate}")
    log("done")
    print(f"wrote {out}: {s['points']} points of {len(motion.joint_names)} joints, latent path length "
          f"{s['latent_length']:.3f}, predictive std mean {s['std_mean']:.4f} / max {s['std_max']:.4f}")
    print(quality_line(motion_quality(model, motion)))
    return 0
