"""The ``gphdm`` subcommands: train, evaluate, generate, plot, demo (compare lives in :mod:`.compare`).

Each ``cmd_<name>(args, signals)`` takes the parsed arguments and returns the exit status; bad input
raises :class:`~gphdm.errors.GPHDMError`, which :func:`gphdm.cli.main.main` turns into one line on stderr.
Progress goes to stderr (one line per stage, with the elapsed time); results go to stdout.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

from gphdm._files import atomic_write_text  # noqa: F401  (re-exported for compare)
from gphdm.errors import GPHDMError

from gphdm.training.fit import DEFAULT_MAX_ITERATIONS  # noqa: E402

#: Every command trains to convergence, capped by the one default of fit(); --quick caps lower.
DEMO_QUICK_ITERATIONS = 60

#: Set by :func:`gphdm.cli.main.main` when it chose one thread for a busy machine (shown in the log).
THREADS_NOTE = ""

METHOD_TITLES = {"mean": "mean prediction", "conditional": "conditional optimization",
                 "pullback": "pullback-metric geodesic", "geodesic": "hyperbolic geodesic"}


# ---------------------------------------------------------------------------------- helpers
class Interrupted(Exception):
    """Raised by a command that handled an interrupt itself and already said what it did; carries the
    exit status (130 for SIGINT, 143 for SIGTERM). Defined here, not in ``main``, so that it is one class
    also when ``main`` runs as ``python -m gphdm.cli.main``."""

    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


class Log:
    """One line per stage on stderr: ``gphdm <command>: [  12.3 s] <message>``."""

    def __init__(self, command: str, stream=None):
        self.command = command
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def __call__(self, message: str) -> None:
        say(f"gphdm {self.command}: [{self.elapsed:7.1f} s] {message}", self.stream)


def say(text: str, stream=None) -> None:
    """Print a line, replacing what the stream's encoding cannot show (e.g. a plain-ASCII terminal)."""
    stream = stream if stream is not None else sys.stdout
    enc = getattr(stream, "encoding", None) or "utf-8"
    try:
        text.encode(enc)
    except (UnicodeEncodeError, LookupError):
        text = text.encode(enc, errors="replace").decode(enc, errors="replace")
    print(text, file=stream, flush=True)


def json_clean(obj):
    """``obj`` with NaN/inf floats as None, tensors and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): json_clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_clean(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        return json_clean(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented strict JSON (atomically)."""
    return atomic_write_text(path, json.dumps(json_clean(obj), indent=2, allow_nan=False) + "\n")


def output_folder(path, option: str = "--out") -> Path:
    """Create the folder ``path`` (and parents); a clear error if it is a file or cannot be made."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise GPHDMError(f"{option} {p}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GPHDMError(f"{option} {p}: cannot create the folder ({exc.strerror})") from None
    if not os.access(p, os.W_OK):
        raise GPHDMError(f"{option} {p}: the folder is not writable")
    return p


def check_writable(path: Path, option: str = "--out") -> None:
    """Refuse an output whose folder does not exist or cannot be written, before any work is done."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise GPHDMError(f"{option} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise GPHDMError(f"{option} {path}: the folder {parent} is not writable")


def save_model_or_fallback(model, out: Path, log) -> Path:
    """Save the trained model to ``out``; if that fails, to ./<name> (then ./gphdm-model-<pid>.pt) and say where."""
    try:
        model.save(out)
        return out
    except OSError as exc:
        for alt in (Path.cwd() / out.name, Path.cwd() / f"gphdm-model-{os.getpid()}.pt"):
            if alt.resolve() == out.resolve():
                continue
            try:
                model.save(alt)
            except OSError:
                continue
            log(f"could not write {out} ({exc.strerror or exc}); the trained model was saved to {alt} instead")
            return alt
        raise GPHDMError(f"--out {out}: could not write the model ({exc.strerror or exc}), nor a fallback copy in "
                         f"{Path.cwd()}") from None


def output_file(path, suffixes, option: str = "--out") -> Path:
    """Check an output file name: an allowed suffix, not a folder; return it as a Path."""
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise GPHDMError(f"{option} {p}: unsupported suffix {p.suffix or '(none)'!r} "
                         f"(use {' or '.join(suffixes)})")
    if p.exists() and p.is_dir():
        raise GPHDMError(f"{option} {p}: is a folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise GPHDMError(f"{option} {p}: {parent} is not a folder")
    return p


def load_model(path):
    """:func:`gphdm.load` with a message that names the argument."""
    import gphdm

    p = Path(path)
    if not p.exists():
        raise GPHDMError(f"MODEL {p}: no such model file")
    return gphdm.load(p)


def fit_model(model, dataset, iterations, seed, log, signals=None, checkpoint_path=None,
              checkpoint_every=None, resume=False):
    """``model.fit`` to convergence (capped by ``iterations``), with a tqdm bar when stderr is a terminal,
    else a log line every 25 iterations; then one line saying how training ended (and one per event
    that changed the course of the optimizer, if any).

    With ``signals`` (a :class:`gphdm.cli.main.Signals`), an interrupt is delivered between iterations.
    """
    tty = bool(getattr(sys.stderr, "isatty", lambda: False)())

    def callback(it, rec):
        if not tty and (it % 25 == 0 or it == iterations):
            log(f"  iteration {it}: objective {rec['objective']:.6g} (higher is better; log-likelihood "
                f"{rec['loglik']:.6g}, log p(X) {rec['log_prior_x']:.6g}, stress {rec['stress']:.4g}), "
                f"largest gradient entry {rec['gradient_max']:.2g}")
        if signals is not None:
            signals.poll()

    model.fit(dataset, max_iterations=iterations, seed=seed, progress=tty, callback=callback,
              checkpoint_path=checkpoint_path, checkpoint_every=checkpoint_every, resume=resume)
    for line in training_report(model):
        log(line)
    return model


def training_report(model) -> list[str]:
    """How the last fit ended, in one line, then one 'note:' line per silent-looking event (none if none)."""
    info = model.fit_info or {}
    if not info:
        return ["no training record in this model (written by an older gphdm)"]
    head = "converged" if info.get("converged") else "NOT converged"
    lines = [f"{head} after {info.get('iterations')} iterations ({info.get('evaluations')} evaluations, "
             f"{info.get('seconds', 0.0):.1f} s), objective {info.get('final_objective', float('nan')):.6g}: "
             f"{info.get('stop_reason')}"]
    if info.get("rollbacks"):
        lines.append(f"note: the line search failed {info['rollbacks']} time(s); the optimizer discarded its curvature "
                     "memory and restarted along the gradient")
    if info.get("lr_cuts"):
        lines.append(f"note: {info['lr_cuts']} trial step(s) had a non-finite objective and were halved")
    if info.get("jitter_count"):
        lines.append(f"note: Cholesky jitter was added {info['jitter_count']} time(s) during training "
                     f"(largest {info['max_jitter']:.2g})")
    return lines


def fmt_pm(summary: dict, scale: float = 1.0, digits: int = 2) -> str:
    """'mean ± std' of a metric summary, with ``digits`` decimals, or ``digits`` significant digits for
    values below 0.1 (so that 4.1e-05 does not print as 0.00)."""
    m, s = summary.get("mean"), summary.get("std")
    if m is None or s is None or not (math.isfinite(m) and math.isfinite(s)):
        return "n/a"

    def one(v: float) -> str:
        return f"{v:.{digits}f}" if v == 0 or abs(v) >= 0.1 else f"{v:.{digits}g}"

    return f"{one(m * scale)} ± {one(s * scale)}"


def model_label(model) -> str:
    sym = "H" if model.geometry == "hyperbolic" else "R"
    return f"{model.name} {sym}^{model.latent_dim}"


def classes_with_data(model) -> list[str]:
    """Taxonomy classes that anchor training points, in taxonomy (depth-first) order."""
    have = set(model.start_nodes) | set(model.end_nodes)
    return [n for n in taxonomy_order(model.dataset.taxonomy) if n in have]


def taxonomy_order(taxonomy) -> list[str]:
    """The nodes in depth-first order from the root (siblings stay next to each other)."""
    out, stack = [], [taxonomy.root]
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(reversed(taxonomy.children(n)))
    return out


def parse_endpoint(model, text, option: str):
    """A class name (with training data) or a latent point given as comma-separated coordinates."""
    import difflib

    import torch

    text = str(text).strip()
    classes = classes_with_data(model)
    if text in classes:
        return text
    try:
        values = [float(v) for v in text.split(",")] if ("," in text or _is_number(text)) else None
    except ValueError:
        values = None
    if values is not None:
        D = model.latent_dim
        t = torch.tensor(values, dtype=torch.float64)
        if not bool(torch.isfinite(t).all()):
            raise GPHDMError(f"{option} {text!r}: non-finite coordinates")
        if model.geometry == "hyperbolic" and len(values) == D:
            if float(t.norm()) >= 1.0:
                raise GPHDMError(f"{option} {text!r}: a Poincare-ball point must have norm < 1, got {float(t.norm()):.4g}")
            return model.manifold.from_poincare(t)
        if model.geometry == "hyperbolic" and len(values) == D + 1:
            return model.check_latent_points(t, option)
        if model.geometry == "euclidean" and len(values) == D:
            return t
        want = f"{D} Poincare-ball or {D + 1} Lorentz" if model.geometry == "hyperbolic" else f"{D}"
        raise GPHDMError(f"{option} {text!r}: a latent point of this {model.name} needs {want} coordinates, "
                         f"got {len(values)}")
    shown = ", ".join(classes)
    if text in model.dataset.taxonomy:
        raise GPHDMError(f"{option} {text!r}: taxonomy node without training data in this model "
                         f"(classes with data: {shown})")
    close = difflib.get_close_matches(text, classes, n=3, cutoff=0.4)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise GPHDMError(f"{option} {text!r}: unknown class (classes with data: {shown}){hint}")


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def class_distance_matrices(model):
    """Per pair of classes, the mean latent distance and the (rescaled) graph distance of their anchored
    points: ``(latent [K, K], graph [K, K], classes)``, classes in taxonomy order."""
    import numpy as np
    import torch

    with torch.no_grad():
        X = model.latent_matrix().detach()[model.anchor_index]
        L = model.manifold.dist(X, X).cpu().numpy()
    G = model.graph_dist.detach().cpu().numpy()
    nodes = list(model.anchor_nodes)
    have = set(nodes)
    classes = [n for n in taxonomy_order(model.dataset.taxonomy) if n in have]
    idx = {c: np.array([i for i, n in enumerate(nodes) if n == c]) for c in classes}
    K = len(classes)
    A, B = np.zeros((K, K)), np.zeros((K, K))
    for a, ca in enumerate(classes):
        for b, cb in enumerate(classes):
            block = np.ix_(idx[ca], idx[cb])
            A[a, b] = L[block].mean()
            B[a, b] = G[block].mean()
    return A, B, classes


def class_pose(model, node: str):
    """The mean joint pose of a class: last samples of the trajectories ending there, first samples of
    those starting there (raw joint angles)."""
    import torch

    poses = [t[-1] for t, e in zip(model.dataset.trajectories, model.end_nodes) if e == node]
    poses += [t[0] for t, s in zip(model.dataset.trajectories, model.start_nodes) if s == node]
    return torch.stack(poses).mean(0) if poses else None


def motion_summary(model, motion) -> dict:
    """Numbers that describe a generated motion: latent length and MSJ, predictive std."""
    import torch

    from gphdm.metrics.core import mean_squared_jerk

    lat = torch.as_tensor(motion.latent, dtype=torch.float64)
    var = torch.as_tensor(motion.var, dtype=torch.float64).reshape(-1)
    steps = model.manifold.pointwise_dist(lat[1:], lat[:-1]) if lat.shape[0] > 1 else torch.zeros(0)
    std = var.clamp_min(0).sqrt()
    energy = getattr(motion, "energy", None)
    return {"points": int(lat.shape[0]), "latent_length": float(steps.sum()),
            "energy": float("nan") if energy is None else float(energy),
            "latent_msj": mean_squared_jerk(model.manifold, lat) if lat.shape[0] >= 5 else float("nan"),
            "std_mean": float(std.mean()), "std_max": float(std.max())}


def _rms(a, b) -> float:
    import torch

    if a is None or b is None:
        return float("nan")
    d = torch.as_tensor(a, dtype=torch.float64) - torch.as_tensor(b, dtype=torch.float64)
    return float(torch.sqrt((d * d).mean()))


# ---------------------------------------------------------------------------------- train
def _stamp(path: Path):
    try:
        st = path.stat()
        return (st.st_ino, st.st_mtime_ns, st.st_size)
    except OSError:
        return None


def cmd_train(args, signals) -> int:
    import gphdm
    from gphdm.datasets import resolve_source

    log = Log("train")
    out = output_file(args.out, (".pt",))
    check_writable(out)
    ckpt = Path(str(out) + ".ckpt")
    radius_given = args.graph_radius
    graph_radius = 5.0 if radius_given is None else (None if radius_given == "none" else radius_given)
    given = {"geometry": args.geometry, "latent_dim": args.latent_dim,
             "dynamics": (False if args.no_dynamics else None),
             "back_constraints": (True if args.back_constraints else None),
             "stress_weight": args.stress_weight, "graph_radius": None if radius_given is None else graph_radius,
             "likelihood_weight": args.likelihood_weight, "dynamics_weight": args.dynamics_weight}
    option = {"geometry": "--geometry", "latent_dim": "--latent-dim", "dynamics": "--no-dynamics",
              "back_constraints": "--back-constraints", "stress_weight": "--stress-weight",
              "graph_radius": "--graph-radius", "likelihood_weight": "--likelihood-weight",
              "dynamics_weight": "--dynamics-weight"}
    if args.resume:
        if not ckpt.exists():
            raise GPHDMError(f"--resume: no checkpoint {ckpt} (train writes it next to MODEL; run without "
                             "--resume to start)")
        saved = gphdm.load(ckpt)
        cfg = dict(saved.config)
        if radius_given == "none" and cfg["graph_radius"] is not None:
            raise GPHDMError(f"--resume: {ckpt} holds a {saved.name} with graph_radius={cfg['graph_radius']!r}, but "
                             "--graph-radius asks for none")
        for key, value in given.items():
            if value is not None and key in cfg and cfg[key] != value and not (
                    isinstance(value, float) and isinstance(cfg[key], float) and math.isclose(cfg[key], value)):
                raise GPHDMError(f"--resume: {ckpt} holds a {saved.name} with {key}={cfg[key]!r}, but "
                                 f"{option[key]} asks for {value!r}")
        if args.data is not None:
            log(f"note: --data {args.data} is ignored with --resume (the checkpoint holds its data)")
        model = gphdm.GPHDM(**cfg)
        dataset = None
        done = saved.fitted_iterations
        if done >= args.iterations:
            log(f"{ckpt} already has {done} iterations (>= --iterations {args.iterations}): nothing to train")
        else:
            log(f"resuming {saved.name} (D={saved.latent_dim}) from {ckpt} at iteration {done} of {args.iterations}")
        del saved
    else:
        dataset = resolve_source(args.data if args.data is not None else "builtin")
        model = gphdm.GPHDM(
            latent_dim=args.latent_dim or 2, geometry=args.geometry or "hyperbolic",
            dynamics=not args.no_dynamics, back_constraints=bool(args.back_constraints),
            likelihood_weight=1.0 if args.likelihood_weight is None else args.likelihood_weight,
            dynamics_weight="balanced" if args.dynamics_weight is None else args.dynamics_weight,
            stress_weight=args.stress_weight, graph_radius=graph_radius)
        log(f"data {dataset.name}: {len(dataset)} trajectories, {dataset.n_points} samples of {dataset.dim} joints")
        log(f"training {model.name} ({model.geometry}, D={model.latent_dim}) to convergence (at most "
            f"{args.iterations} iterations), seed {args.seed}; checkpoint {ckpt}")
    if THREADS_NOTE:
        log(f"note: {THREADS_NOTE}")
    before = _stamp(ckpt)
    signals.defer = True
    try:
        fit_model(model, dataset, args.iterations, args.seed, log, signals=signals, checkpoint_path=ckpt,
                  checkpoint_every=args.checkpoint_every or None, resume=args.resume)
    except KeyboardInterrupt:
        signals.defer = False
        if ckpt.exists() and _stamp(ckpt) != before:
            print(f"gphdm train: interrupted at iteration {model.fitted_iterations}; checkpoint written to {ckpt}; "
                  "resume with --resume", file=sys.stderr, flush=True)
        else:
            print("gphdm train: interrupted before the first iteration; no checkpoint written", file=sys.stderr,
                  flush=True)
        raise Interrupted(signals.status) from None
    finally:
        signals.defer = False
    late = signals.pending
    signals.pending = False
    out = save_model_or_fallback(model, out, log)
    last = model.history[-1] if model.history else {}
    obj = f", objective {last['objective']:.6g}" if "objective" in last else ""
    log(f"done: {model.fitted_iterations} iterations{obj}")
    print(f"wrote {out} ({model.name}, {model.geometry} D={model.latent_dim}, {model.fitted_iterations} iterations "
          f"on {model.n_points} samples; checkpoint {ckpt})", flush=True)
    if late:
        print(f"gphdm train: interrupted after the last iteration; {out} was written", file=sys.stderr, flush=True)
        raise Interrupted(signals.status)
    return 0


# ---------------------------------------------------------------------------------- evaluate
def metrics_rows(res: dict) -> list[list[str]]:
    rows = []
    for key, label, scale in (("stress", "stress", 1.0), ("msj", "MSJ (x100)", 100.0), ("mse", "MSE (x100)", 100.0)):
        s = res[key]
        m, sd = s.get("mean"), s.get("std")
        fm = "n/a" if m is None or not math.isfinite(m) else f"{m * scale:.4f}"
        fs = "n/a" if sd is None or not math.isfinite(sd) else f"{sd * scale:.4f}"
        rows.append([label, fm, fs, str(s.get("n", ""))])
    return rows


def cmd_evaluate(args, signals) -> int:
    from gphdm.metrics import evaluate

    model = load_model(args.model)
    res = evaluate(model)
    if args.json:
        info = {"file": str(args.model), "fitted_iterations": model.fitted_iterations, "n_points": model.n_points,
                "n_trajectories": len(model.lengths), "training": model.fit_info,
                "prediction_jitter": model.prediction_jitter}
        print(json.dumps(json_clean({**res, **info}), indent=2, allow_nan=False))
        return 0
    print(f"{model_label(model)} ({model.geometry}), {model.fitted_iterations} iterations, {model.n_points} samples "
          f"in {len(model.lengths)} trajectories: {args.model}")
    for line in training_report(model):
        print(f"  training: {line}")
    if model.prediction_jitter:
        print(f"  note: prediction needed Cholesky jitter {model.prediction_jitter:.2g}")
    rows = [["metric", "mean", "std", "n"]] + metrics_rows(res)
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for k, r in enumerate(rows):
        print("  " + r[0].ljust(widths[0]) + "  " + "  ".join(c.rjust(w) for c, w in zip(r[1:], widths[1:])))
        if k == 0:
            print("  " + "-" * (sum(widths) + 6))
    return 0


# ---------------------------------------------------------------------------------- generate
def cmd_generate(args, signals) -> int:
    import torch

    out = output_file(args.out, (".csv", ".npz"))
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
    if model.prediction_jitter:
        log(f"note: the model's kernel matrices needed Cholesky jitter {model.prediction_jitter:.2g} for prediction")
    log("done")
    print(f"wrote {out}: {s['points']} points of {len(motion.joint_names)} joints, latent path length "
          f"{s['latent_length']:.3f}, predictive std mean {s['std_mean']:.4f} / max {s['std_max']:.4f}")
    return 0


# ---------------------------------------------------------------------------------- plot
def latent_figure(model, title=None):
    from gphdm.plotting import plot_latent

    return plot_latent(model.latents, model.geometry, model.end_nodes, start_nodes=model.start_nodes,
                       title=title if title is not None else f"{model.name}, {model.geometry} D={model.latent_dim}")


def distance_error_figure(model, title=None):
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


# ---------------------------------------------------------------------------------- demo
def _pick_joint(model, start_pose, goal_pose) -> int:
    """The joint that moves most between the two poses (the most telling one to plot)."""
    import torch

    if start_pose is None or goal_pose is None:
        return 0
    return int(torch.argmax((torch.as_tensor(goal_pose) - torch.as_tensor(start_pose)).abs()))


#: Smaller optimization budgets of the generation methods under ``demo --quick``.
_QUICK_METHOD_OPTIONS = {"pullback": {"iterations": 100}, "conditional": {"iterations": 80}}


def _method_options(method: str, quick: bool, iterations: int | None = None) -> dict:
    """Options for ``model.generate`` (only those the method's function accepts)."""
    import inspect

    wanted = dict(_QUICK_METHOD_OPTIONS.get(method, {})) if quick else {}
    if iterations is not None and method in _QUICK_METHOD_OPTIONS:
        wanted["iterations"] = int(iterations)
    if not wanted:
        return {}
    try:
        from gphdm.generation import conditional, pullback

        func = {"pullback": pullback.pullback_geodesic, "conditional": conditional.conditional_path}.get(method)
        accepted = set(inspect.signature(func).parameters) if func is not None else set()
    except (ImportError, AttributeError, ValueError, TypeError):
        return {}
    return {k: v for k, v in wanted.items() if k in accepted}


def cmd_demo(args, signals) -> int:
    import torch

    import gphdm
    from gphdm.datasets import hand_grasps
    from gphdm.metrics import evaluate
    from gphdm.plotting import plot_filmstrip, plot_joint, plot_path, save_figure

    log = Log("demo")
    iterations = args.iterations or (DEMO_QUICK_ITERATIONS if args.quick else DEFAULT_MAX_ITERATIONS)
    per_grasp = 1 if args.quick else 2
    timings = {}

    # data ------------------------------------------------------------------------------------------
    dataset = hand_grasps(seed=args.seed, per_grasp=per_grasp)
    have = set(dataset.end_nodes) | set(dataset.start_nodes)
    for option, cls in (("--start", args.start), ("--goal", args.goal)):
        if cls not in have:
            shown = ", ".join(n for n in taxonomy_order(dataset.taxonomy) if n in have)
            raise GPHDMError(f"{option} {cls!r}: not a grasp class of the built-in data (classes: {shown})")
    if args.start == args.goal:
        raise GPHDMError(f"--start and --goal are both {args.start!r}: pick two different classes")
    out = output_folder(args.out)
    if THREADS_NOTE:
        log(f"note: {THREADS_NOTE}")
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
    # mean prediction cannot aim: start it halfway along a training motion that ends at the goal
    mid_traj = goal_idx[0] if goal_idx else None
    mid_point = lat[mid_traj][lat[mid_traj].shape[0] // 2] if mid_traj is not None else args.start
    refs_goal = [dataset.trajectories[i] for i in goal_idx]
    refs_start = [torch.flip(dataset.trajectories[i], dims=[0]) for i in start_idx]
    motions, summaries, failures = {}, {}, {}
    for method in ("mean", "conditional", "pullback", "geodesic"):
        t = time.perf_counter()
        opts = _method_options(method, quick=bool(args.quick), iterations=args.generation_iterations)
        try:
            if method == "mean":
                motion = model.generate("mean", mid_point, goal=args.goal, steps=args.steps, **opts)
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
        if method == "mean" and mid_traj is not None:
            traj = dataset.trajectories[mid_traj]
            s["start_rms"] = _rms(m0, traj[traj.shape[0] // 2])
        else:
            s["start_rms"] = _rms(m0, start_pose)
        s["goal_rms"] = _rms(m1, goal_pose)
        summaries[method] = s
        if method == "mean" and mid_traj is not None:
            title = f"Mean prediction from the middle of a {args.goal} motion"
            refs = [r[r.shape[0] // 2:] for r in refs_goal]  # from the same phase as the start point
            labels = [f"{args.goal} (training, second half)"] * len(refs)
        elif method == "mean":
            title = f"Mean prediction from {args.start}"
            refs, labels = refs_start, [f"{args.start} (reversed)"] * len(refs_start)
        else:
            title = f"{METHOD_TITLES[method].capitalize()}: {args.start} → {args.goal}"
            refs = refs_start + refs_goal
            labels = [f"{args.start} (reversed)"] * len(refs_start) + [f"{args.goal}"] * len(refs_goal)
        save_figure(plot_path(lat, model.geometry, model.end_nodes, [motion.latent], path_labels=[METHOD_TITLES[method]],
                              title=title, start_nodes=model.start_nodes), out / f"path_{method}.png")
        save_figure(plot_joint(motion.mean, motion.var, joint, names, references=refs, labels=labels,
                               title=f"{METHOD_TITLES[method]}: {names[joint]}"), out / f"joint_{method}.png")
        log(f"{METHOD_TITLES[method]}: {s['points']} points in {dt:.1f} s, latent length {s['latent_length']:.3f}, "
            f"predictive std mean {s['std_mean']:.4f}; wrote motion_{method}.csv, path_{method}.png, joint_{method}.png")

    strip = [(m, motions[m]) for m in ("pullback", "geodesic") if m in motions]
    if strip:
        save_figure(plot_filmstrip([m.mean for _, m in strip], names, n_frames=7,
                                   labels=[METHOD_TITLES[k] for k, _ in strip],
                                   title=f"Decoded hand motion {args.start} → {args.goal}"), out / "filmstrip.png")
        log("wrote filmstrip.png")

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
    _demo_report(out, model, dataset, metrics, info, summaries, failures, args, names[joint], off, iterations)
    timings["total_s"] = log.elapsed
    log(f"wrote metrics.json and report.html; total {timings['total_s']:.1f} s")
    print(f"demo written to {out} (open {out / 'report.html'})")
    return 1 if failures else 0


_PAPER_GPHDM_L2 = {"stress": "0.10 ± 0.26", "msj": "0.03 ± 0.02", "mse": "2.03 ± 4.40"}


def _demo_report(out, model, dataset, metrics, info, summaries, failures, args, joint_name, off, iterations):
    from gphdm.cli.report import Report

    rep = Report("gphdm demo: a taxonomy-aware hyperbolic latent space of hand grasps",
                 subtitle=f"gphdm {__import__('gphdm').__version__} · {model.name} on {dataset.name}, "
                          f"{iterations} iterations, seed {args.seed}{' (--quick)' if args.quick else ''}")
    rep.paragraph(
        f"A 2-dimensional GPHDM (Gaussian process hyperbolic dynamical model) was trained by MAP with Riemannian "
        f"Adam on the built-in reach-to-grasp motions: {len(dataset)} motions of {len(set(dataset.end_nodes))} grasp "
        f"types of the Stival et al. hand-grasp taxonomy, {dataset.n_points} samples of the {dataset.dim} wrist and "
        f"finger joints. Every motion starts at the resting pose (the taxonomy root) and ends at its grasp; the "
        f"stress loss pulls these anchored start and end points to the taxonomy's graph distances, the hyperbolic "
        f"dynamics prior makes each latent trajectory a smooth curve, and the GP likelihood maps the latent points "
        f"back to joint angles. The dynamics prior is weighted by beta2 = {info['dynamics_weight']:g}"
        + (" (Dy/D, the 'balanced' weighting: the likelihood of 24 joint columns would otherwise outweigh the "
           "prior of 2 latent columns and the trajectories would become jagged)" if args.dynamics_weight == "balanced"
           else "") +
        f". Training took {info['train_s']:.0f} s; the whole demo {info['total_s']:.0f} s. "
        f"Files: `model.pt` (load with `gphdm.load`), `metrics.json`, one `motion_<method>.csv` per generated "
        f"motion (a row per point, a column per joint, radians).")
    rep.heading("Metrics", "metrics")
    rep.paragraph(
        "The paper's Table I measures: stress is the mean squared difference between the latent distance and the "
        "(rescaled) taxonomy distance over all pairs of anchored points (lower: the latent space keeps the tree); "
        "MSJ is the mean squared jerk of the latent trajectories, from second differences of the geodesic step "
        "lengths (lower: smoother trajectories); MSE is the reconstruction error of the decoded training "
        "trajectories in squared radians (lower: better fit). The paper's GPHDM on its recorded KIT data is shown "
        "for scale only: the built-in data are synthetic and differ from it.")
    rows = []
    for key, label, scale in (("stress", "stress", 1.0), ("msj", "MSJ (×100)", 100.0), ("mse", "MSE (×100)", 100.0)):
        rows.append([label, fmt_pm(metrics[key], scale, 3), str(metrics[key].get("n", "")), _PAPER_GPHDM_L2[key]])
    rep.table(["metric", "mean ± std", "n", "paper, GPHDM on L² (real data)"], rows)

    rep.heading("Latent space", "latent")
    rep.figure(out / "latent.png", "The learned latent space in the Poincaré disk.",
               "Each line is one training motion, drawn from its start (small circle, the resting pose near the "
               "origin) to its grasp (large circle), colored by grasp class. The stress term arranges the grasps "
               "like the taxonomy: classes under the same internal node lie next to each other, and the tree's "
               "branches fan out towards the rim of the disk, where hyperbolic space has room for exponentially "
               "many leaves. The dynamics prior keeps each trajectory a smooth curve from the center outwards.",
               pdf=out / "latent.pdf", anchor="fig-latent")
    mean_off = sum(off) / max(1, len(off))
    rep.figure(out / "distance_error.png", "Latent distance versus taxonomy distance, per pair of classes.",
               f"Entry (a, b) is |mean latent distance − graph distance| over the anchored points of classes a and "
               f"b (graph distances rescaled so that the largest is {model.config['graph_radius']}); classes are in "
               f"depth-first taxonomy order, so siblings are adjacent. Dark means the latent geometry reproduces the "
               f"tree; the diagonal shows the spread of a class's own points. Mean off-diagonal error "
               f"{mean_off:.3f}, largest {max(off) if off else 0:.3f}.", anchor="fig-distance-error")

    rep.heading("Generated motions", "motions")
    rep.paragraph(
        f"Four latent paths, each decoded by the GP into a joint trajectory with its predictive variance. Three of "
        f"them go from the {args.start} grasp to the {args.goal} grasp (two classes far apart in the taxonomy, as "
        f"in the paper's Fig. 3), each endpoint being the mean latent point of that class's anchored points; the "
        f"mean prediction cannot aim, so it starts in the middle of a training motion towards {args.goal}. The joint "
        f"plots show {joint_name}, the joint that differs most between the two grasps, with the mean ± 2σ band and "
        f"the training motions of both classes ({args.start} reversed, so that all curves run from {args.start} to "
        f"{args.goal}). 'Start/goal error' is the RMS difference (rad) between the decoded first/last pose and the "
        f"class's mean training pose.")
    rows = []
    fin = lambda v, f: f.format(v) if v is not None and math.isfinite(v) else "–"  # noqa: E731
    for m in ("mean", "conditional", "pullback", "geodesic"):
        if m in summaries:
            s = summaries[m]
            rows.append([METHOD_TITLES[m], str(s["points"]), fin(s["latent_length"], "{:.3f}"),
                         fin(100 * s["latent_msj"], "{:.4f}"), fin(s["energy"], "{:.4g}"),
                         fin(s["std_mean"], "{:.4f}"), fin(s["std_max"], "{:.4f}"), fin(s["start_rms"], "{:.3f}"),
                         fin(s["goal_rms"], "{:.3f}"), fin(s["seconds"], "{:.1f}")])
        else:
            rows.append([METHOD_TITLES[m], "failed"] + ["–"] * 8)
    rep.table(["method", "points", "latent length", "latent MSJ ×100", "pullback energy", "mean σ", "max σ",
               "start error", "goal error", "time [s]"], rows)
    rep.paragraph("'Pullback energy' is the discrete curve energy under the decoder's expected pullback metric "
                  "(what the pullback geodesic minimizes; computed for it and the plain geodesic); σ is the "
                  "predictive standard deviation of the decoded joints along the path.", cls="note")
    for m, why in failures.items():
        rep.paragraph(f"{METHOD_TITLES[m].capitalize()} failed: {why}", cls="note")
    texts = {
        "mean": ("Mean prediction (Eq. (24), Sec. IV-A): from the start point, each next point maximizes "
                 "the dynamics prior's wrapped conditional density. It follows the learned flow of the training "
                 "motions outwards and slows down where they end; it cannot aim at a goal (the goal only stops it "
                 "once it comes close)."),
        "conditional": ("Conditional optimization (Eq. (25), Sec. IV-A): the free points between the "
                        "fixed start and goal maximize the joint density of the decoded poses and the dynamics "
                        "prior, starting from the geodesic. The dynamics prior is directional (the training motions "
                        "all run outwards from rest), so a path between two grasps may be pulled towards the "
                        "training flow or away from the data."),
        "pullback": ("Pullback-metric geodesic (Eqs. (29)-(30), Sec. IV-B): the shortest "
                     "path under the expected metric of the decoder, which makes travel through regions without "
                     "data expensive (the decoder's variance term). It bends to stay on the data support, so its "
                     "decoded motion has low uncertainty and poses like the training grasps."),
        "geodesic": ("The plain hyperbolic geodesic: the shortest path in the Poincaré disk, blind to the data. It "
                     "cuts across the training trajectories and through empty regions, where the decoded poses "
                     "revert towards the data mean with a wide uncertainty band (the paper's Fig. 3)."),
    }
    for m in ("mean", "conditional", "pullback", "geodesic"):
        if m not in summaries:
            continue
        s = summaries[m]
        rep.figure(out / f"path_{m}.png", f"{METHOD_TITLES[m].capitalize()}: latent path.",
                   texts[m] + f" Latent length {s['latent_length']:.3f}, mean predictive σ {s['std_mean']:.4f}.",
                   anchor=f"fig-path-{m}")
        rep.figure(out / f"joint_{m}.png", f"{METHOD_TITLES[m].capitalize()}: decoded {joint_name}.",
                   f"The decoded {joint_name} over normalized time: generated mean (black) with ±2σ band (gray) next to "
                   f"the training motions. A narrow band that stays between the training curves means the path "
                   f"stayed where the model has data. Trajectory file: motion_{m}.csv.", anchor=f"fig-joint-{m}")
    if (out / "filmstrip.png").exists() and any(m in summaries for m in ("pullback", "geodesic")):
        rep.figure(out / "filmstrip.png", f"Hand poses along the motion from {args.start} to {args.goal}.",
                   "Seven evenly spaced poses of the decoded motions, drawn on a schematic KIT/MMM hand (wrist and "
                   "five fingers); the top row is the pullback geodesic, the bottom row the plain hyperbolic "
                   "geodesic. The pullback motion should pass through plausible poses from the start grasp to the "
                   "goal grasp; the hyperbolic geodesic's middle frames show the poses of the data-free region it "
                   "crosses.", anchor="fig-filmstrip")
    rep.heading("Reproduce", "reproduce")
    cmd = f"gphdm demo --out {out}" + (" --quick" if args.quick else "")
    for opt, value, default in (("--iterations", args.iterations, None), ("--seed", args.seed, 0),
                                ("--start", args.start, "La"), ("--goal", args.goal, "St"), ("--steps", args.steps, 40),
                                ("--dynamics-weight", args.dynamics_weight, "balanced"),
                                ("--generation-iterations", args.generation_iterations, None)):
        if value != default:
            cmd += f" {opt} {value}"
    text = f"`{cmd}`."
    if not args.quick and args.seed == 0:
        text += (f" The same model alone: `gphdm train --data builtin --out model.pt --iterations {iterations} "
                 f"--dynamics-weight {info['dynamics_weight']:g}`, then `gphdm generate model.pt --method pullback "
                 f"--start {args.start} --goal {args.goal} --out m.csv`.")
    rep.paragraph(text)
    rep.write(out / "report.html")
