"""``gphdm train``: fit a model to a dataset to convergence, with a checkpoint to resume from.

``cmd_train(args, signals)`` returns the exit status; an interrupt (SIGINT/SIGTERM) is delivered between
iterations, after which the checkpoint next to MODEL is written and :class:`~gphdm.cli.context.Interrupted`
carries the status to :func:`gphdm.cli.main.main`.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from gphdm.cli import context
from gphdm.cli.context import Interrupted, Log, check_writable, fit_model, output_file, save_model_or_fallback
from gphdm.cli.parser import LATENT_DIM
from gphdm.errors import GPHDMError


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
    graph_radius = None if radius_given in (None, "none") else radius_given
    given = {"geometry": args.geometry, "latent_dim": args.latent_dim,
             "dynamics": (False if args.no_dynamics else None),
             "back_constraints": (True if args.back_constraints else None),
             "back_constraint_kernel": args.back_constraint_kernel,
             "stress_weight": args.stress_weight, "graph_radius": None if radius_given is None else graph_radius,
             "likelihood_weight": args.likelihood_weight, "dynamics_weight": args.dynamics_weight,
             "gp": args.gp, "inducing": args.inducing}
    option = {"geometry": "--geometry", "latent_dim": "--latent-dim", "dynamics": "--no-dynamics",
              "back_constraints": "--back-constraints", "back_constraint_kernel": "--back-constraint-kernel",
              "stress_weight": "--stress-weight",
              "graph_radius": "--graph-radius", "likelihood_weight": "--likelihood-weight",
              "dynamics_weight": "--dynamics-weight", "gp": "--gp", "inducing": "--inducing"}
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
        # what was given; the rest: the model's own defaults
        options = {"latent_dim": LATENT_DIM, **{k: v for k, v in given.items() if v is not None}}
        if radius_given is not None:
            options["graph_radius"] = graph_radius
        model = gphdm.GPHDM(**options)
        log(f"data {dataset.name}: {len(dataset)} trajectories, {dataset.n_points} samples of {dataset.dim} joints")
        log(f"training {model.name} ({model.geometry}, D={model.latent_dim}) to convergence (at most "
            f"{args.iterations} iterations), seed {args.seed}; checkpoint {ckpt}")
    if context.THREADS_NOTE:
        log(f"note: {context.THREADS_NOTE}")
    before = _stamp(ckpt)
    signals.defer = True
    try:
        fit_model(model, dataset, args.iterations, args.seed, log, signals=signals, checkpoint_path=ckpt,
                  checkpoint_every=args.checkpoint_every or None, resume=args.resume,
                  coarse=None if args.resume else args.coarse)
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
