"""Generation as a user runs it: the quality figures of every method on far class pairs, their time, and
the paper's Sec. V-B claims checked against the plain geodesic (issue "Generation that is measured").

    python benchmarks/generation.py [--models-dir DIR] [--fit-iterations 1000] [--pairs 10] [--threads T]

Models (trained with the shipped defaults, to convergence capped at ``--fit-iterations``, and kept in
``--models-dir`` for the next run): a 2-D and a 3-D GPHDM on the built-in data, and a 2-D and a 3-D
GPHDM on one motion per grasp with the reversed motions (grasp back to rest; the paper's Fig. 6 setting,
where conditional optimization and mean prediction from a grasp are judged); with ``--models
gphdm-2d-poses gphdm-3d-poses``, a 2-D and a 3-D GPHDM on the motions towards the 94 recorded poses
(``--data poses``; they need the shared data folder beside the checkout). Pairs: ``--pairs`` ordered
class pairs at tree distance >= 5, spread over the taxonomy (each class at most once as a start and once
as a goal). Methods: pullback (50 points), conditional (40), geodesic (the baseline, as many points as
the method it is compared to), mean prediction from the start class (50 points at most; it cannot aim).
Figures: :func:`gphdm.metrics.motion_quality`. Timings: medians after one warm-up, end to end
(``model.generate``, the model's posterior already factored; its set-up time is its own row).
``--quick``: two tiny models (a few iterations on six motions), one pair, one repeat.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

STEPS = {"pullback": 50, "conditional": 40, "mean": 50}
MODELS = {  # name: (latent dim, hand_grasps keyword arguments, or "poses": the recorded-pose motions)
    "gphdm-2d": (2, {}),
    "gphdm-3d": (3, {}),
    "gphdm-2d-reversed": (2, {"per_grasp": 1, "reverse": True}),
    "gphdm-3d-reversed": (3, {"per_grasp": 1, "reverse": True}),
    "gphdm-2d-poses": (2, "poses"),
    "gphdm-3d-poses": (3, "poses"),
}
DEFAULT_MODELS = ("gphdm-2d", "gphdm-3d", "gphdm-2d-reversed", "gphdm-3d-reversed")
TARGETS = {"pullback": 3.0, "conditional": 3.0, "mean": 1.0}


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--models-dir", default=str(Path.home() / ".cache" / "gphdm-bench"),
                   help="where the trained models are kept (trained when missing)")
    p.add_argument("--fit-iterations", type=int, default=1000, help="cap of each model's fit (default 1000)")
    p.add_argument("--pairs", type=int, default=10, help="class pairs (default 10)")
    p.add_argument("--models", nargs="+", choices=tuple(MODELS), default=list(DEFAULT_MODELS),
                   help="which models (default: the four on the built-in data; the -poses ones need the recorded "
                        "poses beside the checkout)")
    return p


def far_pairs(model, n: int, min_distance: float = 5.0) -> list[tuple[str, str]]:
    """``n`` ordered pairs at tree distance >= ``min_distance``, farthest first, each class at most once
    as a start and once as a goal, and never a pair and its reverse."""
    from gphdm.generation.library import library_pairs

    tax = model.dataset.taxonomy
    ranked = sorted((p for p in library_pairs(model) if tax.distance(*p) >= min_distance),
                    key=lambda p: (-tax.distance(*p), p))
    chosen, starts, goals = [], set(), set()
    for a, b in ranked:
        if a in starts or b in goals or (b, a) in chosen:
            continue
        chosen.append((a, b))
        starts.add(a)
        goals.add(b)
        if len(chosen) == n:
            break
    return chosen


def _models(args):
    import torch

    import gphdm
    from gphdm.datasets import hand_grasps

    folder = Path(args.models_dir)
    folder.mkdir(parents=True, exist_ok=True)
    out, notes = {}, []
    names = ("gphdm-2d", "gphdm-2d-reversed") if args.quick else tuple(args.models)
    for name in names:
        D, data_kw = MODELS[name]
        if args.quick:
            data_kw = {"per_grasp": 1, **({"reverse": True} if "reversed" in name else {})}
        path = folder / (f"{name}-quick.pt" if args.quick else f"{name}-{args.fit_iterations}.pt")
        if path.exists():
            model = gphdm.load(path)
            notes.append(f"{name}: loaded {path}")
        else:
            data = _poses_motions() if data_kw == "poses" else hand_grasps(**data_kw)
            if args.quick:
                data = data.subset(range(6 if "reversed" not in name else 12))
            model = gphdm.GPHDM(D)
            model.fit(data, max_iterations=3 if args.quick else args.fit_iterations, seed=0, progress=False,
                      threads=torch.get_num_threads())
            model.save(path)
            notes.append(f"{name}: trained here in {model.fit_info['seconds']:.0f} s")
        fi = model.fit_info or {}
        notes[-1] += (f" ({model.n_points} points; {'converged' if fi.get('converged') else 'NOT converged'} after "
                      f"{fi.get('iterations')} iterations, objective {fi.get('final_objective', float('nan')):.3f})")
        out[name] = model
    return out, notes


def _poses_motions():
    """The motions towards the recorded grasp poses (``--data poses``), from the shared folder."""
    from gphdm.datasets import from_grasp_poses

    folder = common.require_hand_grasps_dir()
    return from_grasp_poses(folder / "grasp_dataset.npz", folder / "hand_grasps_closure.csv")


def _generate(model, method, a, b, steps):
    t = time.perf_counter()
    if method == "mean":
        motion = model.generate("mean", a, steps=steps)
    else:
        motion = model.generate(method, a, goal=b, steps=steps)
    return motion, time.perf_counter() - t


def _msj_with(model, motion, timing: str) -> float:
    """The motion's decoded MSJ with another time axis (its raw path retimed; no new optimization)."""
    from gphdm.generation import decode
    from gphdm.metrics import motion_quality

    raw = motion.latent_raw if motion.latent_raw is not None else motion.latent
    again = decode(model, raw, motion.method, motion.start, motion.goal, info=dict(motion.info), timing=timing)
    return motion_quality(model, again)["decoded_msj"]


def _iterations(info: dict) -> str:
    """The iterations of a motion's optimizer, and each stage's where it ran in stages."""
    if "iterations" not in info:
        return "n/a"
    stages = info.get("stages") or []
    per = " (" + " + ".join(str(st["iterations"]) for st in stages) + ")" if len(stages) > 1 else ""
    return f"{info['iterations']}{per}"


def _root_point(model):
    return model.dataset.taxonomy.root


def run(args):
    import torch

    from gphdm.metrics import motion_quality

    common.setup_run(args)
    models, notes = _models(args)
    n_pairs = 1 if args.quick else args.pairs
    rep = common.Report("Generation: quality and time of every method (issue 15)")
    rep.add("Models: " + "; ".join(notes) + f". torch threads: {torch.get_num_threads()}.")
    rows, claims = [], []
    full_mean = []  # (model name, start class) whose mean rollout ran the full STEPS["mean"] points
    converged = {}  # (model name, method): [converged, paths]
    for name, model in models.items():
        pairs = far_pairs(model, n_pairs)
        methods = ("pullback", "conditional", "mean")
        tally = {}
        for a, b in pairs:
            for method in methods:
                steps = STEPS[method]
                motion, sec = _generate(model, method, a, b, steps)
                # the baseline: the plain geodesic with as many points, to the goal (mean: to the rest class)
                goal = _root_point(model) if method == "mean" else b
                geo, gsec = _generate(model, "geodesic", a, goal, motion.latent.shape[0] if method != "mean" else steps)
                ref = a if method == "mean" else None
                q, g = motion_quality(model, motion, reference=ref), motion_quality(model, geo, reference=ref)
                info = motion.info or {}
                if method == "mean" and motion.latent.shape[0] == steps:
                    full_mean.append((name, a))
                for kind, qq, s, inf, mo in ((method, q, sec, info, motion), ("geodesic", g, gsec, geo.info or {}, geo)):
                    label = f"{a}->{b}" if method != "mean" else (f"from {a}" if kind == "mean" else f"{a}->{goal}")
                    rows.append([name, label, kind + (" (vs mean)" if kind == "geodesic" and method == "mean" else ""),
                                 str(mo.latent.shape[0]),
                                 common.fmt_g(_msj_with(model, mo, "raw")), common.fmt_g(_msj_with(model, mo, "uniform")),
                                 common.fmt_g(qq["decoded_msj"]), common.fmt_g(qq["var_mean"]),
                                 common.fmt_g(qq["data_distance"]), f"{100 * qq['outside_range']:.1f}",
                                 common.fmt_g(qq["start_pose_ratio"]), common.fmt_g(qq["goal_pose_ratio"]),
                                 common.fmt_g(qq["dynamics_logpdf"]), common.fmt_g(qq.get("dtw_to_class", math.nan)),
                                 f"{s:.2f}", str(inf.get("converged")), _iterations(inf)])
                    if kind != "geodesic":
                        done = converged.setdefault((name, kind), [0, 0, 0, 0.0])
                        done[0] += bool(inf.get("converged"))
                        done[1] += 1
                        done[2] += bool(inf.get("off_data_points"))
                        done[3] = max(done[3], float(inf.get("farthest_from_data", 0.0)))
                if method == "pullback":
                    checks = (("variance below the geodesic's", q["var_mean"] < g["var_mean"]),
                              ("decoded MSJ below the geodesic's", q["decoded_msj"] < g["decoded_msj"]))
                elif method == "conditional":
                    checks = (("dynamics log-density above the geodesic's", q["dynamics_logpdf"] > g["dynamics_logpdf"]),
                              ("distance to the data at most the geodesic's", q["data_distance"] <= g["data_distance"]))
                else:
                    checks = (("DTW to the class's motions below the geodesic's", q["dtw_to_class"] < g["dtw_to_class"]),)
                for what, ok in checks:
                    key = (method, what)
                    hit, total, where = tally.get(key, (0, 0, []))
                    if any(isinstance(v, float) and math.isnan(v) for v in (q.get("dtw_to_class", 0.0), g.get("dtw_to_class", 0.0))):
                        continue  # no training motion starts at the class (a model without reversed motions)
                    tally[key] = (hit + bool(ok), total + 1,
                                  where + ([] if ok else [f"from {a}" if method == "mean" else f"{a}->{b}"]))
        for (method, what), (hit, total, where) in tally.items():
            if total:
                claims.append([name, method, what, f"{hit} / {total}", ", ".join(where) or "-"])
    rep.table(["model", "pair", "method", "points", "MSJ raw", "MSJ uniform", "MSJ data", "mean var", "dist. to data", "outside %", "start/spread",
               "goal/spread", "dyn. logpdf/step", "DTW to class", "seconds", "converged", "iterations"], rows,
              caption="Each method beside the plain geodesic between the same end points (for mean prediction: from "
                      "the start class to the rest class). Decoded MSJ with each time axis (gphdm.generation.timing: "
                      "the method's own spacing, constant decoded speed, the training motions' speed profile); every "
                      "other figure and the claims with the default, data. DTW: to the training motions that start at "
                      "the class.")
    rep.table(["model", "method", "converged (by the method's own rule)", "paths off the data", "farthest from the data"],
              [[n, m, f"{c} / {t}", f"{off} / {t}" if m == "conditional" else "n/a",
                common.fmt_g(far) if m == "conditional" else "n/a"] for (n, m), (c, t, off, far) in converged.items()],
              caption="Iterations: the optimizer's, all stages together; for the conditional path with the dynamics-"
                      "noise continuation also each stage's (gphdm.generation.conditional.conditional_path). Paths off "
                      "the data: conditional paths with a point where the dynamics GP's variance is above half its "
                      "prior (gphdm.generation.conditional.off_data); farthest: the largest distance of a conditional "
                      "path's point to its nearest training latent, over the pairs.")
    rep.table(["model", "method", "claim (paper Sec. V-B)", "holds on", "fails on"], claims)

    # timings: medians after a warm-up, end to end: pullback and conditional on the first (built-in) model;
    # mean prediction on a rollout that runs its full length (a rollout stops once the dynamics come to
    # rest, e.g. within a few points from a grasp of the built-in model, the end of its motions):
    # preferably on a reversed model, where a rollout from a grasp has a motion to follow
    name, model = next(iter(models.items()))
    a, b = far_pairs(model, 1)[0]
    model.invalidate()
    t = time.perf_counter()
    model.posterior()
    model.dynamics_posterior()
    setup = time.perf_counter() - t
    reps = common.repeats(args, 3)
    timing = [[f"posterior set-up (once per model, {name}, {model.n_points} points)", common.fmt_s(setup), "", ""]]
    ranked = sorted(full_mean, key=lambda nc: ("reversed" not in nc[0], list(models).index(nc[0])))
    mean_name, mean_from = ranked[0] if ranked else (next((n for n in models if "reversed" in n), name), a)
    if not ranked:
        rep.add("No mean rollout ran its full length (every one came to rest early): the mean prediction's time "
                "below is that of a shorter path.")
    for method in ("pullback", "conditional", "mean"):
        m = models[mean_name] if method == "mean" else model
        start = mean_from if method == "mean" else a
        steps = STEPS[method]
        made = {}

        def once():
            made["motion"] = _generate(m, method, start, b, steps)[0]

        med = common.time_median(once, repeats=reps, warmup=1)["median"]
        points = made["motion"].latent.shape[0]
        ok = med <= TARGETS[method]
        where = f"from {start}" if method == "mean" else f"{a}->{b}"
        timing.append([f"{method}, {points} points, {where} ({mean_name if method == 'mean' else name}, "
                       f"N = {m.n_points})", common.fmt_s(med), f"<= {TARGETS[method]:g} s", common.verdict(ok)])
        rep.target(f"{method} path of {points} points at N = {m.n_points} <= {TARGETS[method]:g} s",
                   common.fmt_s(med), ok)
    rep.table(["generation (median after a warm-up)", "seconds", "target", ""], timing)
    return [rep]


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    common.emit(run(args), args.device)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
