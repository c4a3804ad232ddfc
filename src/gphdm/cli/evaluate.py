"""``gphdm evaluate``: the paper's Table I metrics (stress, MSJ, MSE) of a saved model, as a table or JSON."""

from __future__ import annotations

import json
import math

from gphdm.cli.context import json_clean, load_model, model_label, training_report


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
