"""``gphdm demo``: the whole job on the built-in hand-grasp data: train, evaluate, generate with every method,
plot, and write a self-contained ``report.html`` (its prose is :func:`gphdm.cli.report.demo_report`)."""

from __future__ import annotations

import time

from gphdm.cli import context
from gphdm.cli.context import (DEFAULT_MAX_ITERATIONS, DEMO_QUICK_ITERATIONS, METHOD_TITLES, METHODS, Log, fit_model,
                               output_folder, write_json)
from gphdm.cli.plot import distance_error_figure, label_colors, latent_figure, model_colors
from gphdm.errors import GPHDMError
from gphdm.metrics import format_mean_spread as fmt_pm


def _pick_joint(model, start_pose, goal_pose) -> int:
    """The joint that moves most between the two poses (the most telling one to plot)."""
    import torch

    if start_pose is None or goal_pose is None:
        return 0
    return int(torch.argmax((torch.as_tensor(goal_pose) - torch.as_tensor(start_pose)).abs()))


def _method_options(method: str, quick: bool, iterations: int | None = None) -> dict:
    """Options for ``model.generate``: the registry's smaller budgets under ``--quick``
    (:mod:`gphdm.generation.methods`), or ``iterations`` for a method that has such a budget."""
    from gphdm.generation.methods import REGISTRY

    budget = REGISTRY[method].quick_options
    wanted = dict(budget) if quick else {}
    if iterations is not None and "iterations" in budget:
        wanted["iterations"] = int(iterations)
    return wanted


def cmd_demo(args, signals) -> int:
    import torch

    import gphdm
    from gphdm.cli.report import demo_report
    from gphdm.datasets import hand_grasps
    from gphdm.metrics import class_distance_matrices, class_pose, evaluate, motion_quality, motion_summary
    from gphdm.metrics.summaries import _rms
    from gphdm.plotting import plot_filmstrip, plot_joint, plot_path, save_figure
    from gphdm.taxonomy import depth_first_order

    log = Log("demo")
    iterations = args.iterations or (DEMO_QUICK_ITERATIONS if args.quick else DEFAULT_MAX_ITERATIONS)
    per_grasp = 1 if args.quick else 2
    timings = {}

    # data ------------------------------------------------------------------------------------------
    dataset = hand_grasps(seed=args.seed, per_grasp=per_grasp)
    have = set(dataset.end_nodes) | set(dataset.start_nodes)
    for option, cls in (("--start", args.start), ("--goal", args.goal)):
        if cls not in have:
            shown = ", ".join(n for n in depth_first_order(dataset.taxonomy) if n in have)
            raise GPHDMError(f"{option} {cls!r}: not a grasp class of the built-in data (classes: {shown})")
    if args.start == args.goal:
        raise GPHDMError(f"--start and --goal are both {args.start!r}: pick two different classes")
    out = output_folder(args.out)
    if context.THREADS_NOTE:
        log(f"note: {context.THREADS_NOTE}")
    log(f"data {dataset.name}: {len(dataset)} motions of {len(set(dataset.end_nodes))} grasp types, "
        f"{dataset.n_points} samples of {dataset.dim} joints")

    # train -----------------------------------------------------------------------------------------
    model = gphdm.GPHDM(2, geometry="hyperbolic", dynamics=True, dynamics_weight=args.dynamics_weight)
    model.attach(dataset)
    beta2 = model.resolved_dynamics_weight
    log(f"training {model.name} (hyperbolic, D=2, dynamics weight {beta2:g}) to convergence (at most {iterations} "
        f"iterations), seed {args.seed}")
    t = time.perf_counter()
    fit_model(model, dataset, iterations, args.seed, log)
    timings["train_s"] = time.perf_counter() - t
    model.save(out / "model.pt")
    last = model.history[-1]
    log(f"trained in {timings['train_s']:.1f} s (objective {last['objective']:.6g}); wrote model.pt")

    # evaluate --------------------------------------------------------------------------------------
    metrics = evaluate(model)
    log(f"metrics: stress {fmt_pm(metrics['stress'], 1, 3)}, MSJ x100 {fmt_pm(metrics['msj'], 100, 3)}, "
        f"MSE x100 {fmt_pm(metrics['mse'], 100, 3)}")

    # figures of the model --------------------------------------------------------------------------
    fig = latent_figure(model, title=f"GPHDM latent space (Poincaré disk), {iterations} iterations")
    save_figure(fig, out / "latent.png")
    save_figure(fig, out / "latent.pdf")
    A, B, classes = class_distance_matrices(model)
    save_figure(distance_error_figure(model), out / "distance_error.png")
    off = [abs(A[i, j] - B[i, j]) for i in range(len(classes)) for j in range(len(classes)) if i != j]
    log("wrote latent.png, latent.pdf, distance_error.png")

    # motions ---------------------------------------------------------------------------------------
    start_pose, goal_pose = class_pose(model, args.start), class_pose(model, args.goal)
    joint = _pick_joint(model, start_pose, goal_pose)
    names = list(dataset.joint_names)
    goal_idx = [i for i, e in enumerate(model.end_nodes) if e == args.goal]
    start_idx = [i for i, e in enumerate(model.end_nodes) if e == args.start]
    lat = model.latents
    # a method that cannot aim (mean prediction): start it halfway along a training motion that ends at the goal
    mid_traj = goal_idx[0] if goal_idx else None
    mid_point = lat[mid_traj][lat[mid_traj].shape[0] // 2] if mid_traj is not None else args.start
    refs_goal = [dataset.trajectories[i] for i in goal_idx]
    refs_start = [torch.flip(dataset.trajectories[i], dims=[0]) for i in start_idx]
    motions, summaries, failures = {}, {}, {}
    from gphdm.generation.methods import REGISTRY

    for method in METHODS:
        aims = REGISTRY[method].needs_goal
        t = time.perf_counter()
        opts = _method_options(method, quick=bool(args.quick), iterations=args.generation_iterations)
        try:
            if not aims:
                motion = model.generate(method, mid_point, goal=args.goal, steps=args.steps, **opts)
            else:
                motion = model.generate(method, args.start, goal=args.goal, steps=args.steps, **opts)
        except Exception as exc:  # noqa: BLE001 - one failed method should not lose the rest of the demo
            what = str(exc) if isinstance(exc, GPHDMError) else f"{type(exc).__name__}: {exc}"
            failures[method] = " ".join(what.split())
            log(f"warning: {METHOD_TITLES[method]} failed: {failures[method]}")
            continue
        dt = time.perf_counter() - t
        motions[method] = motion
        motion.save(out / f"motion_{method}.csv")
        s = motion_summary(model, motion)
        m0, m1 = motion.mean[0], motion.mean[-1]
        s["seconds"] = dt
        if not aims and mid_traj is not None:
            traj = dataset.trajectories[mid_traj]
            s["start_rms"] = _rms(m0, traj[traj.shape[0] // 2])
        else:
            s["start_rms"] = _rms(m0, start_pose)
        s["goal_rms"] = _rms(m1, goal_pose)
        s["quality"] = motion_quality(model, motion)
        summaries[method] = s
        if not aims and mid_traj is not None:
            title = f"{METHOD_TITLES[method].capitalize()} from the middle of a {args.goal} motion"
            refs = [r[r.shape[0] // 2:] for r in refs_goal]  # from the same phase as the start point
            labels = [f"{args.goal} (training, second half)"] * len(refs)
        elif not aims:
            title = f"{METHOD_TITLES[method].capitalize()} from {args.start}"
            refs, labels = refs_start, [f"{args.start} (reversed)"] * len(refs_start)
        else:
            title = f"{METHOD_TITLES[method].capitalize()}: {args.start} → {args.goal}"
            refs = refs_start + refs_goal
            labels = [f"{args.start} (reversed)"] * len(refs_start) + [f"{args.goal}"] * len(refs_goal)
        palette = model_colors(model)
        save_figure(plot_path(lat, model.geometry, model.end_nodes, [motion.latent], path_labels=[METHOD_TITLES[method]],
                              title=title, start_nodes=model.start_nodes, colors=palette), out / f"path_{method}.png")
        save_figure(plot_joint(motion.mean, motion.var, joint, names, references=refs, labels=labels,
                               colors=label_colors(labels, palette),
                               title=f"{METHOD_TITLES[method]}: {names[joint]}"), out / f"joint_{method}.png")
        log(f"{METHOD_TITLES[method]}: {s['points']} points in {dt:.1f} s, latent length {s['latent_length']:.3f}, "
            f"predictive std mean {s['std_mean']:.4f}; wrote motion_{method}.csv, path_{method}.png, joint_{method}.png")

    strip = [(m, motions[m]) for m in ("pullback", "geodesic") if m in motions]
    if strip:
        save_figure(plot_filmstrip([m.mean for _, m in strip], names, n_frames=7,
                                   labels=[METHOD_TITLES[k] for k, _ in strip],
                                   title=f"Decoded hand motion {args.start} → {args.goal}"), out / "filmstrip.png")
        log("wrote filmstrip.png")
    if "pullback" in motions:
        from gphdm.cli.plot import save_motion_animation

        save_motion_animation(model, motions["pullback"], out / "motion.gif",
                              title=f"{METHOD_TITLES['pullback'].capitalize()}: {args.start} → {args.goal}")
        log("wrote motion.gif")

    # metrics.json + report --------------------------------------------------------------------------
    timings["total_s"] = log.elapsed
    info = {"max_iterations": iterations, **(model.fit_info or {}), "seed": args.seed, "quick": bool(args.quick),
            "dynamics_weight": beta2, "stress_weight": float(model.stress_weight),
            "graph_radius": model.config["graph_radius"],
            "dataset": dataset.name, "n_points": dataset.n_points, "n_trajectories": len(dataset),
            "final_objective": last["objective"], **timings}
    write_json(out / "metrics.json", {**metrics, "training": info,
                                      "distance_error": {"mean": float(sum(off) / max(1, len(off))),
                                                         "max": float(max(off) if off else 0.0)},
                                      "generation": {"start": args.start, "goal": args.goal, "steps": args.steps,
                                                     "joint": names[joint], "motions": summaries,
                                                     "failures": failures}})
    demo_report(out, model, dataset, metrics, info, summaries, failures, args, names[joint], off, iterations)
    timings["total_s"] = log.elapsed
    log(f"wrote metrics.json and report.html; total {timings['total_s']:.1f} s")
    print(f"demo written to {out} (open {out / 'report.html'})")
    return 1 if failures else 0
