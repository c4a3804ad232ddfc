"""``gphdm embed`` and ``gphdm recognize``: a recorded motion in a trained model (:mod:`gphdm.recognition`)."""

from __future__ import annotations

import csv
import io
import json
import math

from gphdm.cli.context import Log, json_clean, load_model, model_label, output_file
from gphdm.errors import GPHDMError


def read_motion(path: str) -> dict:
    """{joint name: [T] values} of a trajectory CSV (a header of joint names, one row per frame)."""
    from gphdm.datasets.io import read_trajectory

    names, values = read_trajectory(path)
    return {name: values[:, j] for j, name in enumerate(names)}


def _observed(text):
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise GPHDMError(f"--observed {text!r}: no joint names (give them comma-separated)")
    return names


def embedding_notes(log, info: dict, what: str) -> None:
    if not info.get("converged"):
        log(f"warning: the {what} did not converge: {info.get('stop_reason')}")
    if info.get("jitter_count"):
        log(f"note: the {what} needed Cholesky jitter {info['max_jitter']:.2g} ({info['jitter_count']} time(s))")
    if info.get("dynamics_noise_fallback"):
        log(f"note: the new motion's dynamics prior uses {info['dynamics_noise_from']}: {info['dynamics_noise_fallback']}")
    if info.get("dynamics_prior_jitter"):
        log(f"note: the new motion's dynamics prior (the dynamics GP at {info['dynamics_noise_from']}) needed "
            f"Cholesky jitter {info['dynamics_prior_jitter']:.2g}")
    if info.get("points_at_radius_limit"):
        log(f"warning: {info['points_at_radius_limit']} point(s) of the {what} ended at the edge of its domain "
            f"({info['radius_limit']:.3g} from the origin): the motion is unlike the training motions there")
    if info.get("hessian_clamped"):
        log(f"note: {info['hessian_clamped']} eigenvalue(s) of the Laplace Hessian were not positive and were raised "
            "to a floor (those directions' std is a bound, not an estimate)")


def cmd_embed(args, signals) -> int:
    out = output_file(args.out, (".csv",))
    motion = read_motion(args.motion)
    model = load_model(args.model)
    log = Log("embed")
    emb = model.embed(motion, observed=_observed(args.observed))
    embedding_notes(log, emb.info, "embedding")
    A, D = emb.latent.shape[1], emb.std.shape[1]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", *[f"x{i}" for i in range(A)], *[f"std{d}" for d in range(D)], "loglik"])
    for t in range(len(emb)):
        w.writerow([t, *[repr(float(v)) for v in emb.latent[t]], *[repr(float(v)) for v in emb.std[t]],
                    repr(float(emb.loglik[t]))])
    from gphdm._files import atomic_write_text

    atomic_write_text(out, buf.getvalue())
    i = emb.info
    print(f"wrote {out}: {len(emb)} frames embedded in {model_label(model)} ({len(emb.observed)} of "
          f"{len(model.dataset.joint_names)} joints observed), {i['iterations']} iterations, "
          f"{'converged' if i['converged'] else 'NOT converged'}; mean log-likelihood per frame "
          f"{float(emb.loglik.mean()):.3f}")
    return 0


def cmd_recognize(args, signals) -> int:
    motion = read_motion(args.motion)
    model = load_model(args.model)
    T = len(next(iter(motion.values())))
    frames = max(1, int(math.ceil(args.fraction * T)))
    prefix = {name: values[:frames] for name, values in motion.items()}
    log = Log("recognize")
    rec = model.recognize(prefix, observed=_observed(args.observed), rule=args.rule)
    info = rec.embedding.info
    if args.json:
        print(json.dumps(json_clean({"file": str(args.motion), "frames": frames, "of_frames": T,
                                     "predicted": rec.predicted, "probabilities": rec.probabilities,
                                     "horizons": rec.horizons, "info": rec.info}), indent=2, allow_nan=False))
        return 0
    embedding_notes(log, info, "embedding")
    print(f"{model_label(model)}: {args.motion}, first {frames} of {T} frames: {rec.predicted}")
    for c, p in rec.top(args.top):
        print(f"  {c:>12s}  {p:.3f}")
    if args.rule == "forecast":
        print(f"  (rule: forecast; the rollout: {rec.info['forecast']})")
    else:
        print(f"  (rule: flow; kernel width {math.sqrt(rec.info['bandwidth']):.3g}, {rec.info['bandwidth_from']})")
    return 0
