"""Recognizing a held-out motion from its first frames, and completing it (issue "New motions in").

    python benchmarks/recognition.py [--data builtin poses] [--fit-iterations 1000] [--threads 1]

Protocol: two folds per dataset. Every class ends exactly two motions on both datasets (the built-in
data and the motions towards the recorded poses); fold k holds out the k-th motion of every class (19
motions) and trains on the other 19, so each held-out motion's class is still in the training data and
no held-out frame shaped the model (fresh fits, shipped defaults, capped at ``--fit-iterations``, default
fit()'s own cap; each fit's stop is printed). Each held-out motion is recognized from its first 10, 25, 50,
75 and 100 % of frames (at least 2) by :meth:`GPHDM.recognize` (its default rule, "flow") for a 2-D GPHDM,
a 2-D GPHLVM and a 2-D GPDM, the GPHDM's embedding also by the "forecast" rule (row "GPHDM forecast";
:func:`gphdm.recognition.classify` on the same embedding, accuracy only), and by a
model-free baseline: the nearest training motion under dynamic time warping (DTW, Euclidean frame cost in
joint space) between the prefix and each training motion's prefix of the same fraction. Figures: top-1
accuracy (chance: 1 / 19), the mean tree distance between predicted and true class, and the completion
error: joint RMS (degrees) of the predicted rest against the held-out rest, both resampled to the truth's
frames (:meth:`GPHDM.complete`: mean prediction for the models with dynamics, the geodesic for the
GPHLVM; the DTW baseline's rest is its nearest motion's rest after the matched frame).

``--quick``: six motions of three classes, 5 fit iterations, two fractions (a smoke run).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

from gphdm.recognition.alignment import dtw  # noqa: E402

FRACTIONS = (0.1, 0.25, 0.5, 0.75, 1.0)
COMPLETE_AT = (0.25, 0.5, 0.75)
MODELS = {  # name: GPHDM keyword arguments (2-D; the shipped defaults otherwise)
    "GPHDM": {"geometry": "hyperbolic", "dynamics": True},
    "GPHLVM": {"geometry": "hyperbolic", "dynamics": False},
    "GPDM": {"geometry": "euclidean", "dynamics": True},
}


def parser():
    p = common.base_parser(__doc__.splitlines()[0])
    p.add_argument("--data", nargs="+", choices=("builtin", "poses"), default=["builtin", "poses"],
                   help="datasets (poses needs the recorded poses beside the checkout)")
    p.add_argument("--models", nargs="+", choices=tuple(MODELS), default=list(MODELS))
    p.add_argument("--fit-iterations", type=int, default=1000, help="cap of each fold's fit (default 1000, fit()'s own)")
    p.add_argument("--models-dir", default=str(Path.home() / ".cache" / "gphdm-bench"),
                   help="where the fold models are kept (trained when missing)")
    return p


# -- the model-free baseline ----------------------------------------------------------------------------
def prefix_length(T: int, fraction: float) -> int:
    return max(2, int(math.ceil(fraction * T)))


def dtw_nearest(train, prefix: np.ndarray, fraction: float) -> tuple[int, int]:
    """(training motion index, its frame matched to the prefix's end) of the DTW-nearest training prefix."""
    best = (math.inf, -1, -1)
    for i, Y in enumerate(train.trajectories):
        Y = Y.numpy()
        d, match = dtw(prefix, Y[:prefix_length(len(Y), fraction)], open_end=False)
        j = int(match[-1])
        best = min(best, (d, i, j))
    return best[1], best[2]


# -- helpers --------------------------------------------------------------------------------------------
def resample(Y: np.ndarray, n: int) -> np.ndarray:
    """[n, Dy]: Y's rows linearly interpolated at n evenly spaced times over its duration."""
    if len(Y) == 1:
        return np.repeat(Y, n, 0)
    t_old, t_new = np.linspace(0.0, 1.0, len(Y)), np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(t_new, t_old, Y[:, j]) for j in range(Y.shape[1])], 1)


def rms_degrees(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean((a - b) ** 2))))


def folds(data) -> list[tuple[list[int], list[int]]]:
    """(train, held out) indices: fold k holds out the k-th motion of every class."""
    by_class: dict[str, list[int]] = {}
    for i, c in enumerate(data.end_nodes):
        by_class.setdefault(c, []).append(i)
    k_max = max(len(v) for v in by_class.values())
    out = []
    for k in range(min(k_max, 2)):
        held = sorted(v[k] for v in by_class.values() if len(v) > k)
        out.append(([i for i in range(len(data)) if i not in held], held))
    return out


def class_signal(data, fraction: float, shuffles: int = 200) -> tuple[float, float, float, float]:
    """How much of the class the joint angles carry at ``fraction`` of a motion, with no model: (leave-one-out
    1-NN accuracy over all motions on the frame at that fraction, told the fraction; the ratio of the
    between-class to the within-class scatter of those frames; the same with the labels shuffled, mean over
    ``shuffles`` permutations; the frames' mean distance from their motion's first frame, degrees)."""
    labels = np.array(data.end_nodes)
    F = np.stack([Y.numpy()[prefix_length(len(Y), fraction) - 1] for Y in data.trajectories])
    first = np.stack([Y.numpy()[0] for Y in data.trajectories])
    D = np.linalg.norm(F[:, None] - F[None], axis=-1)
    np.fill_diagonal(D, np.inf)

    def ratio(lab):
        between = within = 0.0
        for c in set(lab):
            Fc = F[lab == c]
            between += len(Fc) * float(((Fc.mean(0) - F.mean(0)) ** 2).sum())
            within += float(((Fc - Fc.mean(0)) ** 2).sum())
        return between / within

    rng = np.random.default_rng(0)
    shuffled = float(np.mean([ratio(rng.permutation(labels)) for _ in range(shuffles)]))
    return (float((labels[D.argmin(1)] == labels).mean()), ratio(labels), shuffled,
            math.degrees(float(np.linalg.norm(F - first, axis=1).mean())))


def dataset(name: str, quick: bool):
    from gphdm.datasets import from_grasp_poses, hand_grasps

    if name == "builtin":
        data = hand_grasps()
    else:
        folder = common.require_hand_grasps_dir()
        data = from_grasp_poses(folder / "grasp_dataset.npz", folder / "hand_grasps_closure.csv")
    if quick:
        keep = sorted(set(data.end_nodes), key=data.end_nodes.index)[:3]
        data = data.subset([i for i, c in enumerate(data.end_nodes) if c in keep])
    return data


def fold_model(args, data_name, k, model_name, train, threads):
    import gphdm

    folder = Path(args.models_dir)
    folder.mkdir(parents=True, exist_ok=True)
    iters = 5 if args.quick else args.fit_iterations
    path = folder / f"recognition-{data_name}-fold{k}-{model_name}-{iters}{'-quick' if args.quick else ''}.pt"
    if path.exists():
        return gphdm.load(path), "loaded"
    model = gphdm.GPHDM(2, **MODELS[model_name])
    model.fit(train, max_iterations=iters, seed=0, progress=False, threads=threads)
    model.save(path)
    return model, "trained"


def run(args):
    import torch

    threads = torch.get_num_threads()
    fractions = (0.25, 1.0) if args.quick else FRACTIONS
    complete_at = (0.25,) if args.quick else COMPLETE_AT
    report = common.Report("Recognition from the first frames, and completion")
    from gphdm.recognition import classify
    from gphdm.recognition.embedding import EMBED_DYNAMICS_WEIGHT, EMBED_STEP_NOISE
    report.add(f"embedding prior of a new motion (models with dynamics): weight {EMBED_DYNAMICS_WEIGHT:g}, dynamics "
               f"noise {EMBED_STEP_NOISE:g} x the training steps' variance (gphdm.recognition.embedding."
               "EMBED_DYNAMICS_WEIGHT, EMBED_STEP_NOISE; see the constants for what else was measured)")
    report.add(f"load before: {common.load_average()}; threads {threads}; fit cap "
               f"{5 if args.quick else args.fit_iterations} iterations; two folds per dataset (the module's protocol)")
    start = time.perf_counter()
    for data_name in args.data:
        data = dataset(data_name, args.quick)
        tax = data.taxonomy
        n_classes = len(set(data.end_nodes))
        rows = [*args.models, *(["GPHDM forecast"] if "GPHDM" in args.models else []), "DTW"]
        hits = {m: {f: [] for f in fractions} for m in rows}
        by_fold = {}  # (model, fold) -> {fraction: [hit, ...]}
        tree = {m: {f: [] for f in fractions} for m in rows}
        comp = {m: {f: [] for f in complete_at} for m in [*args.models, "DTW"]}
        seconds = {m: [] for m in args.models}
        capped = {m: 0 for m in args.models}  # prefix embeddings that ended at their iteration cap
        fit_notes = []
        for k, (train_idx, held_idx) in enumerate(folds(data)):
            train = data.subset(train_idx)
            for i in held_idx:  # the baseline
                Y, truth = data.trajectories[i].numpy(), data.end_nodes[i]
                for f in fractions:
                    T = prefix_length(len(Y), f)
                    j, end = dtw_nearest(train, Y[:T], f)
                    pred = train.end_nodes[j]
                    hits["DTW"][f].append(pred == truth)
                    by_fold.setdefault(("DTW", k), {}).setdefault(f, []).append(pred == truth)
                    tree["DTW"][f].append(tax.distance(pred, truth))
                    if f in complete_at:
                        rest = train.trajectories[j].numpy()[end:]
                        comp["DTW"][f].append(rms_degrees(resample(rest, len(Y) - T + 1), Y[T - 1:]))
            for name in args.models:
                print(f"[{time.perf_counter() - start:7.0f} s] {data_name} fold {k}: {name}", file=sys.stderr, flush=True)
                model, how = fold_model(args, data_name, k, name, train, threads)
                fi = model.fit_info or {}
                fit_notes.append(f"{data_name} fold {k} {name}: {how}, {model.n_points} points, "
                                 f"{'converged' if fi.get('converged') else 'NOT converged'} after {fi.get('iterations')} "
                                 f"iterations ({fi.get('stop_reason')})")
                for i in held_idx:
                    Y, truth = data.trajectories[i], data.end_nodes[i]
                    for f in fractions:
                        T = prefix_length(len(Y), f)
                        t0 = time.perf_counter()
                        rec = model.recognize(Y[:T])
                        seconds[name].append(time.perf_counter() - t0)
                        capped[name] += not rec.info["embedding_converged"]
                        hits[name][f].append(rec.predicted == truth)
                        by_fold.setdefault((name, k), {}).setdefault(f, []).append(rec.predicted == truth)
                        tree[name][f].append(tax.distance(rec.predicted, truth))
                        if name == "GPHDM":  # the other rule on the same embedding
                            other = classify(model, rec.embedding, "forecast").predicted
                            hits["GPHDM forecast"][f].append(other == truth)
                            by_fold.setdefault(("GPHDM forecast", k), {}).setdefault(f, []).append(other == truth)
                            tree["GPHDM forecast"][f].append(tax.distance(other, truth))
                        if f in complete_at:
                            method = "mean" if model.dynamics else "geodesic"
                            rest = model.complete(Y[:T], method=method, recognition=rec).mean.numpy()
                            comp[name][f].append(rms_degrees(resample(rest, len(Y) - T + 1), Y[T - 1:].numpy()))
        names = rows
        report.table(["model", *[f"{int(100 * f)} %" for f in fractions]],
                     [[m, *[f"{np.mean(hits[m][f]):.2f} ({np.mean(tree[m][f]):.2f})" for f in fractions]] for m in names],
                     caption=f"{data_name}: top-1 accuracy (mean tree distance to the true class) by the fraction of "
                             f"frames seen; {len(hits['DTW'][fractions[0]])} held-out motions, chance "
                             f"{1 / n_classes:.2f}")
        report.table(["model", "fold", *[f"{int(100 * f)} %" for f in fractions]],
                     [[m, str(k), *[f"{np.mean(v[f]):.2f}" for f in fractions]] for (m, k), v in sorted(by_fold.items())],
                     caption=f"{data_name}: top-1 accuracy per fold")
        report.table(["model", *[f"{int(100 * f)} %" for f in complete_at]],
                     [[m, *[f"{np.mean(comp[m][f]):.2f}" for f in complete_at]] for m in names if m in comp],
                     caption=f"{data_name}: completion error, joint RMS (degrees) of the predicted rest")
        signal = {f: class_signal(data, f) for f in fractions}
        report.table(["", *[f"{int(100 * f)} %" for f in fractions]],
                     [["1-NN on the frame (told the fraction)", *[f"{signal[f][0]:.2f}" for f in fractions]],
                      ["between / within-class scatter", *[f"{signal[f][1]:.2f}" for f in fractions]],
                      ["the same, labels shuffled", *[f"{signal[f][2]:.2f}" for f in fractions]],
                      ["distance from the first frame (degrees)", *[f"{signal[f][3]:.1f}" for f in fractions]]],
                     caption=f"{data_name}: how much of the class the joint angles carry at each fraction, no model "
                             "(the frame at the fraction of every motion; 1-NN leave-one-out over all motions)")
        if "GPHDM" in args.models:
            f_half, f_quarter = (0.25, 0.25) if args.quick else (0.5, 0.25)
            acc = {m: {f: float(np.mean(hits[m][f])) for f in fractions} for m in names}
            report.target(f"{data_name}: GPHDM accuracy from {int(100 * f_half)} % above the DTW baseline's",
                          f"{acc['GPHDM'][f_half]:.2f} vs {acc['DTW'][f_half]:.2f}", acc["GPHDM"][f_half] > acc["DTW"][f_half])
            report.target(f"{data_name}: GPHDM accuracy from {int(100 * f_quarter)} % at least 3x chance ({3 / n_classes:.2f})",
                          f"{acc['GPHDM'][f_quarter]:.2f}", acc["GPHDM"][f_quarter] >= 3.0 / n_classes)
        report.add("; ".join(f"{m}: median {np.median(seconds[m]):.2f} s per recognition, {capped[m]} of "
                             f"{len(seconds[m])} prefix embeddings ended at their cap (RECOGNITION_ITERATIONS)"
                             for m in args.models))
        report.add("\n".join(f"- {n}" for n in fit_notes))
    return [report]


def main(argv=None):
    args = parser().parse_args(argv)
    common.setup_run(args)
    common.emit(run(args), args.device)


if __name__ == "__main__":
    main()
