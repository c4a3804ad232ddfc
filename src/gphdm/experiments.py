"""The paper's Table I as a function: the four models per latent dimension, trained to convergence on one
dataset by the paper's protocol, over several seeds (paper Sec. V-A; docs/table-one.md).

    from gphdm.datasets import hand_grasps
    from gphdm.experiments import table_one
    table = table_one(hand_grasps(), latent_dims=(2, 3), seeds=(0, 1, 2))
    print(table.markdown())
    for c in table.criteria():
        print(c["criterion"], c["latent_dim"], c["holds"], c["figures"])

The protocol (``back_constraints=True``, the default): every model back-constrained, "We embed the
trajectories ... using back-constrained GPHLVM, GPHDM, GPLVM, and GPDM" (Sec. V-A), latents initialized by
the stress embedding of the start and end nodes with inner points along the geodesics, trained by
:func:`gphdm.training.fit` until its stopping rule (or its cap). ``back_constraints=False`` is the same
table with free latents.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

from gphdm._validate import integer
from gphdm.errors import GPHDMError
from gphdm.estimator import GPHDM
from gphdm.metrics import evaluate, format_mean_spread

#: The paper's order within a dimension block: (name, geometry, dynamics).
MODELS = (("GPLVM", "euclidean", False), ("GPDM", "euclidean", True),
          ("GPHLVM", "hyperbolic", False), ("GPHDM", "hyperbolic", True))
METRICS = ("stress", "msj", "mse")
_HEADERS = (("stress", "Stress ↓", 1.0), ("msj", "MSJ (×100) ↓", 100.0), ("mse", "MSE (×100) ↓", 100.0))
#: The paper's Table I (back-constrained, its recorded motions): (stress, MSJ x100, MSE x100) means.
#: Criterion (3)'s absolute bound: an MSE below (1 degree)^2 in radians^2, i.e. reconstruction RMS under one
#: degree (the training issue's decision; joint angles in radians, as the built-in data and the paper's).
MSE_ONE_DEGREE = (math.pi / 180.0) ** 2

PAPER_TABLE_ONE = {
    2: {"GPLVM": (0.21, 1.87, 0.50), "GPDM": (0.18, 0.04, 2.11), "GPHLVM": (0.09, 2.53, 1.26),
        "GPHDM": (0.10, 0.03, 2.03)},
    3: {"GPLVM": (0.14, 0.58, 0.29), "GPDM": (0.11, 0.02, 0.31), "GPHLVM": (0.09, 1.68, 0.32),
        "GPHDM": (0.07, 0.02, 0.32)},
}


def space_label(geometry: str, dim: int, markdown: bool = True, ascii: bool = False) -> str:
    """The paper's name of a latent space: R^D (Euclidean) or L^D (Lorentz), as unicode, mathtext or ASCII."""
    if ascii:
        return ("R" if geometry == "euclidean" else "L") + f"^{dim}"
    if not markdown:
        return r"$\mathbb{R}^{%d}$" % dim if geometry == "euclidean" else r"$\mathcal{L}^{%d}$" % dim
    sup = "".join("⁰¹²³⁴⁵⁶⁷⁸⁹"[int(c)] for c in str(dim))
    return ("ℝ" if geometry == "euclidean" else "𝓛") + sup


def markdown_table(rows: list[dict], caption: str, extra=None) -> str:
    """Table I as markdown: ``rows`` have 'name', 'geometry', 'latent_dim' and the metric summaries; the
    lowest printed mean of each metric in each latent dimension in bold. ``extra(row) -> {header: text}``
    adds columns."""
    extra_headers = list(extra(rows[0])) if extra is not None and rows else []
    lines = [caption, "", "| Model | " + " | ".join([h for _, h, _ in _HEADERS] + extra_headers) + " |",
             "|---|" + "---:|" * (len(_HEADERS) + len(extra_headers))]
    dims = sorted({r["latent_dim"] for r in rows})
    for D in dims:
        block = [r for r in rows if r["latent_dim"] == D]
        if len(dims) > 1:
            lines.append(f"| *latent dimension {D}* |" + " |" * (len(_HEADERS) + len(extra_headers)))
        best = {}  # the printed mean of the lowest value (ties as printed are all bold)
        for key, _, scale in _HEADERS:
            finite = [r for r in block if r[key].get("mean") is not None and math.isfinite(r[key]["mean"])]
            low = min(finite, key=lambda r: r[key]["mean"]) if finite else None
            best[key] = None if low is None else format_mean_spread(low[key], scale).split(" ± ")[0]
        for r in block:
            cells = []
            for key, _, scale in _HEADERS:
                text = format_mean_spread(r[key], scale)
                if best[key] is not None and text.split(" ± ")[0] == best[key]:
                    text = f"**{text}**"
                cells.append(text)
            if extra is not None:
                cells += list(extra(r).values())
            lines.append(f"| {r['name']} {space_label(r['geometry'], D)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


class TableOne:
    """The result of :func:`table_one`: one row per model, latent dimension and seed (``runs``), their
    aggregate over seeds (``rows``), the settings, and the paper's criteria (:meth:`criteria`)."""

    def __init__(self, runs: list[dict], settings: dict, models: dict | None = None):
        self.runs = runs
        self.settings = settings
        #: the trained models, by (name, latent dimension, seed)
        self.models = dict(models or {})

    @classmethod
    def from_models(cls, models: dict, max_iterations: int | None = None) -> "TableOne":
        """The table of models trained elsewhere: ``models`` maps (name, latent dimension, seed) to a fitted
        model (name one of GPLVM, GPDM, GPHLVM, GPHDM), all on one dataset by one protocol; the seconds
        are each model's ``fit_info["seconds"]``. ``max_iterations`` None: the cap the models' training
        records name, where they name one and the same (else the protocol says the cap is not known)."""
        if not models:
            raise GPHDMError("from_models needs at least one model")
        first = next(iter(models.values()))
        data = first.dataset
        bc = {bool(m.config["back_constraints"]) for m in models.values()}
        bc_kernel = {m.config["back_constraint_kernel"] for m in models.values()}
        weights = {str(m.config["dynamics_weight"]) for m in models.values()}
        names = {name for name, _, _ in MODELS}
        if any(key[0] not in names for key in models):
            raise GPHDMError(f"from_models: model names must be among {sorted(names)}, not {sorted({k[0] for k in models} - names)}")
        if len(bc) > 1 or len(bc_kernel) > 1 or any(m.n_points != first.n_points for m in models.values()):
            raise GPHDMError("from_models: the models must share one dataset and one protocol")
        if max_iterations is None:
            caps = {(m.fit_info or {}).get("max_iterations") for m in models.values()}
            max_iterations = caps.pop() if len(caps) == 1 else None
        runs = [_run_record(m, name, seed, (m.fit_info or {}).get("seconds", math.nan))
                for (name, D, seed), m in models.items()]
        settings = {"dataset": data.name, "n_points": int(data.n_points), "n_trajectories": len(data),
                    "latent_dims": sorted({D for _, D, _ in models}), "seeds": sorted({s for _, _, s in models}),
                    "back_constraints": bc.pop(), "back_constraint_kernel": bc_kernel.pop(), "max_iterations": max_iterations,
                    "dynamics_weight": weights.pop() if len(weights) == 1 else "mixed"}
        return cls(runs, settings, models)

    @property
    def rows(self) -> list[dict]:
        """Per model and latent dimension: each metric's mean over seeds and its spread (the standard
        deviation over seeds; with one seed, the model's own spread over points or trajectories), the
        seeds that converged, the training seconds."""
        out = []
        for D in self.settings["latent_dims"]:
            for name, geometry, dynamics in MODELS:
                runs = [r for r in self.runs if r["latent_dim"] == D and r["name"] == name]
                if not runs:
                    continue
                row = {"name": name, "geometry": geometry, "dynamics": dynamics, "latent_dim": D,
                       "seeds": [r["seed"] for r in runs], "converged": sum(bool(r["converged"]) for r in runs),
                       "iterations": [r["iterations"] for r in runs], "seconds": [r["train_seconds"] for r in runs]}
                for key in METRICS:
                    means = [r[key]["mean"] for r in runs]
                    spread = statistics.stdev(means) if len(means) > 1 else runs[0][key]["std"]
                    row[key] = {"mean": statistics.fmean(means), "std": spread, "per_seed": means}
                out.append(row)
        return out

    def criteria(self) -> list[dict]:
        """The paper's claims, per latent dimension, on the seeds' means: (1) stress of the hyperbolic
        models below their Euclidean twins; (2) MSJ of the dynamical models at least 10x below both
        models without dynamics; (3), back-constrained only, MSE of GPHDM at most 3x GPHLVM's or below
        ``MSE_ONE_DEGREE`` (RMS under one degree, for joint angles in radians: where both models
        reconstruct to a fraction of a degree the ratio measures the noise, not the model; the training
        issue's decision). With free latents a model without a prior can drive its MSE to the noise floor,
        so the ratio says nothing there.

        Each criterion has ``holds`` (on the figures), ``fits_converged`` ("k of n": the fits of the models
        it compares) and ``verdict``: "holds" or "fails" when every one of those fits converged, else
        "holds at the cap" / "fails at the cap" (the figures of fits that stopped at their iteration cap
        are not those of the optimum)."""
        found, rows = [], self.rows
        for D in self.settings["latent_dims"]:
            r = {row["name"]: row for row in rows if row["latent_dim"] == D}
            if set(r) != {m[0] for m in MODELS}:
                continue
            m = {name: {k: row[k]["mean"] for k in METRICS} for name, row in r.items()}

            def add(criterion, names, holds, figures):
                runs = [x for x in self.runs if x["latent_dim"] == D and x["name"] in names]
                k = sum(bool(x["converged"]) for x in runs)
                verdict = ("holds" if holds else "fails") + ("" if k == len(runs) else " at the cap")
                found.append({"criterion": criterion, "latent_dim": D, "holds": bool(holds), "figures": figures,
                              "fits_converged": f"{k} of {len(runs)}", "verdict": verdict})

            for hyp, euc in (("GPHLVM", "GPLVM"), ("GPHDM", "GPDM")):
                add(f"stress {hyp} < {euc}", (hyp, euc), m[hyp]["stress"] < m[euc]["stress"],
                    f"{m[hyp]['stress']:.4g} vs {m[euc]['stress']:.4g}")
            jerk_with = max(m["GPDM"]["msj"], m["GPHDM"]["msj"])  # the rougher of the two with dynamics
            jerk_without = min(m["GPLVM"]["msj"], m["GPHLVM"]["msj"])  # the smoother of the two without
            add("MSJ of GPDM and GPHDM <= MSJ of GPLVM and GPHLVM / 10", ("GPDM", "GPHDM", "GPLVM", "GPHLVM"),
                10 * jerk_with <= jerk_without,
                f"x100: GPDM {100 * m['GPDM']['msj']:.4g}, GPHDM {100 * m['GPHDM']['msj']:.4g}, "
                f"GPLVM {100 * m['GPLVM']['msj']:.4g}, GPHLVM {100 * m['GPHLVM']['msj']:.4g}")
            if self.settings["back_constraints"]:
                ratio = m["GPHDM"]["mse"] / m["GPHLVM"]["mse"] if m["GPHLVM"]["mse"] > 0 else math.inf
                paper = (f"; the paper: {PAPER_TABLE_ONE[D]['GPHDM'][2] / PAPER_TABLE_ONE[D]['GPHLVM'][2]:.2g}"
                         if D in PAPER_TABLE_ONE else "")
                add("MSE GPHDM <= 3 x MSE GPHLVM, or RMS < 1 degree", ("GPHDM", "GPHLVM"),
                    ratio <= 3.0 or m["GPHDM"]["mse"] < MSE_ONE_DEGREE,
                    f"ratio {ratio:.3g} (x100: {100 * m['GPHDM']['mse']:.4g} vs {100 * m['GPHLVM']['mse']:.4g}{paper})")
        return found

    def protocol(self) -> str:
        """The protocol in one sentence (tables and reports state it)."""
        s = self.settings
        kernel = s.get("back_constraint_kernel", "data")
        latents = ("free latents (no back-constraints)" if not s["back_constraints"] else
                   "back-constrained latents (the paper's protocol, Sec. V-A)" if kernel == "data" else
                   "taxonomy-based back-constraints (the paper's protocol, Sec. V-A, with the GPHLVM authors' "
                   "map: data kernel times taxonomy class kernel)")
        seeds = ", ".join(str(v) for v in s["seeds"])
        cap = "cap not known" if s["max_iterations"] is None else f"cap {s['max_iterations']} iterations"
        return (f"{latents}, stress initialization of the start and end points with inner points on the geodesics, "
                f"each model trained until fit()'s stopping rule ({cap}), "
                f"seed{'s' if len(s['seeds']) > 1 else ''} {seeds}, dynamics weight {s['dynamics_weight']}"
                + ("" if s.get("gp", "exact") == "exact"
                   else f", sparse GP ({s.get('inducing') or 'default'} inducing points; not the paper's exact GP)"))

    def markdown(self) -> str:
        """Table I as markdown: mean ± spread of stress, MSJ x100 and MSE x100, the seeds converged, seconds."""
        return markdown_table(self.rows, self.caption(), extra=_extra_columns)

    def caption(self) -> str:
        s = self.settings
        n = len(s["seeds"])
        spread = "standard deviation over the seeds" if n > 1 else \
            "spread over anchored point pairs (stress) and trajectories (MSJ, MSE)"
        converged = sum(r["converged"] for r in self.runs)
        return (f"Table I on {s['dataset']} ({s['n_trajectories']} trajectories, {s['n_points']} samples): "
                f"{self.protocol()}; mean ± {spread}; {converged} of {len(self.runs)} fits converged. "
                f"Bold: the lowest mean in each latent dimension.")

    def to_dict(self) -> dict:
        return {"settings": self.settings, "protocol": self.protocol(), "rows": self.rows, "runs": self.runs,
                "criteria": self.criteria()}


def _run_record(model, name: str, seed: int, seconds: float) -> dict:
    """One fit's line of the table: its metrics (:func:`gphdm.metrics.evaluate`) and how training ended."""
    res = evaluate(model)
    info = model.fit_info or {}
    res.update(name=name, seed=int(seed), train_seconds=float(seconds), iterations=int(model.fitted_iterations),
               converged=bool(info.get("converged")), stop_reason=info.get("stop_reason", "no training record"),
               final_objective=float(info.get("final_objective", math.nan)),
               dynamics_weight=float(model.resolved_dynamics_weight))
    return res


def _extra_columns(row: dict) -> dict:
    n = len(row["seeds"])
    return {"converged": f"{row['converged']}/{n}",
            "seconds": f"{statistics.fmean(row['seconds']):.0f}"}


def protocol_kernel(back_constraints: bool, back_constraint_kernel: str | None = None) -> str:
    """The back-constraint map's kernel of the Table I protocol: the one given, else "taxonomy" (the GPHLVM
    authors' map, the closest reading of the paper) with back-constraints and "data" (unused) without."""
    if back_constraint_kernel is not None:
        return back_constraint_kernel
    return "taxonomy" if back_constraints else "data"


def table_one(dataset, latent_dims=(2, 3), back_constraints: bool = True, seeds=(0,), max_iterations=None,
              dynamics_weight="balanced", models_dir=None, log=None, on_fit=None, fit_kwargs=None,
              back_constraint_kernel: str | None = None, gp: str = "exact", inducing: int | None = None) -> TableOne:
    """Train the four models of the paper for each latent dimension and seed, and evaluate them.

    Parameters
    ----------
    dataset : a :class:`gphdm.datasets.Dataset`
    latent_dims : the latent dimensions D (one block of four models each)
    back_constraints : True (the paper's protocol) or False (free latents)
    back_constraint_kernel : "taxonomy" (the default with back-constraints: an RBF of the joint angles times
        the graph Matérn kernel of the samples' taxonomy classes, the GPHLVM authors' map, the closest reading
        of the paper's protocol; :class:`gphdm.GPHDM`) or "data" (the RBF alone); None: "taxonomy" with
        back-constraints, "data" (unused) without
    seeds : the seeds of the initialization (the dataset is the same for all)
    max_iterations : fit()'s cap (None: its default); each model stops earlier when converged
    dynamics_weight : beta2 of every model ("balanced": Dy/D with dynamics, 1 without)
    gp, inducing : every model's GP ("exact", the paper's; or "sparse" with ``inducing`` points, :class:`gphdm.GPHDM`)
    models_dir : a folder to save each trained model in, as ``<model>_d<D>_s<seed>.pt`` (None: not saved)
    log : called with a line of text before and after each model's training (None: silent)
    on_fit : called as on_fit(model, result) after each model (e.g. to report its training record)
    fit_kwargs : further keyword arguments of :meth:`GPHDM.fit` (e.g. ``threads``, ``callback``)
    """
    dims = [integer(D, "latent dimension", 1) for D in dict.fromkeys(latent_dims)]
    seeds = [integer(s, "seed", 0) for s in dict.fromkeys(seeds)]
    if not dims or not seeds:
        raise GPHDMError("table_one needs at least one latent dimension and one seed")
    back_constraint_kernel = protocol_kernel(back_constraints, back_constraint_kernel)
    # the model class validates the protocol's options (before any training)
    bc_kernel = GPHDM(dims[0], back_constraints=back_constraints, back_constraint_kernel=back_constraint_kernel,
                      gp=gp, inducing=inducing).config["back_constraint_kernel"]
    from gphdm.training.fit import DEFAULT_MAX_ITERATIONS

    cap = DEFAULT_MAX_ITERATIONS if max_iterations is None else integer(max_iterations, "max_iterations", 1)
    settings = {"dataset": dataset.name, "n_points": int(dataset.n_points), "n_trajectories": len(dataset),
                "latent_dims": dims, "seeds": seeds, "back_constraints": bool(back_constraints),
                "back_constraint_kernel": bc_kernel,
                "max_iterations": cap, "dynamics_weight": dynamics_weight, "gp": gp, "inducing": inducing}
    runs, models = [], {}
    for D in dims:
        for seed in seeds:
            for name, geometry, dynamics in MODELS:
                model = GPHDM(D, geometry=geometry, dynamics=dynamics, back_constraints=back_constraints,
                              dynamics_weight=dynamics_weight, back_constraint_kernel=bc_kernel, gp=gp,
                              inducing=inducing)
                if log is not None:
                    log(f"training {name} {space_label(geometry, D, ascii=True)}, seed {seed}")
                t = time.perf_counter()
                model.fit(dataset, max_iterations=cap, seed=seed, **{"progress": False, **(fit_kwargs or {})})
                seconds = time.perf_counter() - t
                res = _run_record(model, name, seed, seconds)
                models[(name, D, seed)] = model
                if models_dir is not None:
                    fname = f"{name.lower()}_d{D}_s{seed}.pt"
                    model.save(Path(models_dir) / fname)
                    res["file"] = fname
                runs.append(res)
                if on_fit is not None:
                    on_fit(model, res)
                if log is not None:
                    log(f"{name} {space_label(geometry, D, ascii=True)}, seed {seed}: "
                        f"{'converged' if res['converged'] else 'NOT converged'} after {res['iterations']} iterations, "
                        f"{seconds:.1f} s; stress {format_mean_spread(res['stress'])}, "
                        f"MSJ x100 {format_mean_spread(res['msj'], 100)}, MSE x100 {format_mean_spread(res['mse'], 100)}")
    return TableOne(runs, settings, models)
