"""gphdm.experiments: Table I's aggregation over seeds and the paper's criteria, on hand-made runs (fast);
table_one itself on a tiny dataset."""

import math
import statistics

import pytest

from gphdm.errors import GPHDMError
from gphdm.experiments import MODELS, TableOne, table_one


def _run(name, seed, stress, msj, mse, D=2):
    s = lambda v: {"mean": v, "std": 0.5 * v, "n": 3}
    return {"name": name, "seed": seed, "latent_dim": D, "stress": s(stress), "msj": s(msj), "mse": s(mse),
            "converged": seed == 0, "iterations": 10 + seed, "train_seconds": 1.0 + seed, "stop_reason": "x"}


FIGURES = {  # (stress, msj, mse) per seed
    "GPLVM": [(1.4, 3e-2, 2e-2), (1.2, 2e-2, 3e-2)],
    "GPDM": [(1.3, 4e-4, 1e-2), (1.1, 5e-4, 2e-2)],
    "GPHLVM": [(0.6, 2.5e-2, 3e-3), (0.7, 3e-2, 2e-3)],
    "GPHDM": [(0.5, 3e-4, 6e-3), (0.6, 2e-4, 8e-3)],
}


def _table(figures=FIGURES, bc=True):
    runs = [_run(name, seed, *f) for name, per_seed in figures.items() for seed, f in enumerate(per_seed)]
    settings = {"dataset": "toy", "n_points": 10, "n_trajectories": 2, "latent_dims": [2], "seeds": [0, 1],
                "back_constraints": bc, "max_iterations": 1000, "dynamics_weight": "balanced"}
    return TableOne(runs, settings)


def test_rows_are_the_means_and_standard_deviations_over_seeds():
    t = _table()
    assert [r["name"] for r in t.rows] == [m[0] for m in MODELS]
    for r in t.rows:
        for k, key in enumerate(("stress", "msj", "mse")):
            per = [f[k] for f in FIGURES[r["name"]]]
            assert r[key]["mean"] == pytest.approx(statistics.fmean(per), rel=1e-15)
            assert r[key]["std"] == pytest.approx(abs(per[0] - per[1]) / math.sqrt(2), rel=1e-12)
        assert r["converged"] == 1 and r["seeds"] == [0, 1]
    text = t.markdown()
    assert "| GPHDM 𝓛² | **0.55 ± 0.071** |" in text and "| 1/2 |" in text
    assert "standard deviation over the seeds" in text and "1 of 2" not in text and "4 of 8 fits converged" in text


def test_criteria_verdicts_follow_the_figures():
    verdicts = {c["criterion"]: c["holds"] for c in _table().criteria()}
    # GPHDM MSE mean 7e-3 vs GPHLVM 2.5e-3: ratio 2.8
    assert verdicts == {"stress GPHLVM < GPLVM": True, "stress GPHDM < GPDM": True,
                        "MSJ of GPDM and GPHDM <= MSJ of GPLVM and GPHLVM / 10": True,
                        "MSE GPHDM <= 3 x MSE GPHLVM, or RMS < 1 degree": True}
    worse = dict(FIGURES, GPHDM=[(1.5, 3e-3, 6e-3), (1.5, 3e-3, 9.1e-3)])
    verdicts = {c["criterion"]: c["holds"] for c in _table(worse).criteria()}
    assert verdicts["stress GPHDM < GPDM"] is False  # 1.5 > 1.2
    assert verdicts["MSJ of GPDM and GPHDM <= MSJ of GPLVM and GPHLVM / 10"] is False  # 3e-3 * 10 > 2.5e-2
    assert verdicts["MSE GPHDM <= 3 x MSE GPHLVM, or RMS < 1 degree"] is False  # 7.55e-3 / 2.5e-3 > 3, and 7.55e-3 > (1 degree)^2
    assert verdicts["stress GPHLVM < GPLVM"] is True
    free = {c["criterion"] for c in _table(bc=False).criteria()}
    assert not any(c.startswith("MSE") for c in free) and len(free) == 3


def test_criterion_three_holds_below_one_degree_and_every_verdict_says_whether_its_fits_converged():
    """Criterion (3) also holds when GPHDM reconstructs to RMS under one degree ((pi/180)^2 rad^2), whatever
    the ratio; a verdict on fits that stopped at their cap says "at the cap" and counts the converged ones
    (the hand-made runs: seed 0 converged, seed 1 not)."""
    tiny = dict(FIGURES, GPHLVM=[(0.6, 2.5e-2, 1e-5), (0.7, 3e-2, 1e-5)], GPHDM=[(0.5, 3e-4, 2e-4), (0.6, 2e-4, 2e-4)])
    (c,) = [c for c in _table(tiny).criteria() if c["criterion"].startswith("MSE")]
    assert c["holds"] and "ratio 20" in c["figures"], c  # 2e-4 < 3.05e-4 although 20 x GPHLVM's
    just_above = dict(tiny, GPHDM=[(0.5, 3e-4, 3.1e-4), (0.6, 2e-4, 3.1e-4)])
    (c,) = [c for c in _table(just_above).criteria() if c["criterion"].startswith("MSE")]
    assert not c["holds"], c
    for c in _table().criteria():
        n = 4 if c["criterion"].startswith("MSJ") else 2  # models compared, two seeds each, one converged
        assert c["fits_converged"] == f"{n} of {2 * n}" and c["verdict"].endswith(" at the cap"), c
    runs = [dict(r, converged=True) for r in _table().runs]
    done = TableOne(runs, _table().settings).criteria()
    assert all(c["verdict"] == ("holds" if c["holds"] else "fails") and c["fits_converged"].split(" of ")[0]
               == c["fits_converged"].split(" of ")[1] for c in done), done


def test_table_one_trains_the_four_models_per_dimension_and_seed(tmp_path):
    from gphdm.datasets import hand_grasps

    data = hand_grasps(per_grasp=1).subset(range(4))
    lines = []
    t = table_one(data, latent_dims=(2,), seeds=(0, 3), max_iterations=2, models_dir=tmp_path, log=lines.append)
    assert sorted(t.models) == sorted((n, 2, s) for n, _, _ in MODELS for s in (0, 3))
    assert all(m.config["back_constraints"] and m.fitted_iterations == 2 for m in t.models.values())
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n.lower()}_d2_s{s}.pt" for n, _, _ in MODELS
                                                                for s in (0, 3))
    assert len(t.runs) == 8 and not any(r["converged"] for r in t.runs) and len(lines) == 16
    # the two seeds start from different initializations
    a, b = t.models[("GPHDM", 2, 0)].latent, t.models[("GPHDM", 2, 3)].latent
    assert not a.allclose(b)
    again = TableOne.from_models({k: m for k, m in t.models.items() if k[2] == 0}, max_iterations=2)
    assert [r["stress"] for r in again.runs] == [r["stress"] for r in t.runs if r["seed"] == 0]
    # without max_iterations, the cap is the one the training records name, or "not known" if they differ
    assert all(m.fit_info["max_iterations"] == 2 for m in t.models.values())
    assert "(cap 2 iterations)" in TableOne.from_models({k: m for k, m in t.models.items() if k[2] == 0}).protocol()
    other = t.models[("GPLVM", 2, 3)]
    other.fit_info = {**other.fit_info, "max_iterations": 5}
    mixed = TableOne.from_models(t.models)
    assert mixed.settings["max_iterations"] is None and "(cap not known)" in mixed.protocol()
    with pytest.raises(GPHDMError, match="at least one"):
        table_one(data, latent_dims=(), seeds=(0,))
    with pytest.raises(GPHDMError, match="model names"):
        TableOne.from_models({("GPX", 2, 0): t.models[("GPHDM", 2, 0)]})


def test_table_one_with_taxonomy_back_constraints_says_so():
    from gphdm.datasets import hand_grasps

    data = hand_grasps(per_grasp=1).subset(range(3))
    t = table_one(data, latent_dims=(2,), max_iterations=1)  # the default protocol: the taxonomy-based map
    assert all(m.config["back_constraint_kernel"] == "taxonomy" for m in t.models.values())
    assert t.settings["back_constraint_kernel"] == "taxonomy" and "taxonomy-based back-constraints" in t.protocol()
    assert TableOne.from_models(t.models).settings["back_constraint_kernel"] == "taxonomy"
    assert "taxonomy" not in table_one(data, latent_dims=(2,), max_iterations=1, back_constraint_kernel="data").protocol()
    with pytest.raises(GPHDMError, match="one protocol"):
        TableOne.from_models({**t.models, ("GPHDM", 2, 1): table_one(data, latent_dims=(2,), max_iterations=1,
                                                                   seeds=(1,), back_constraint_kernel="data"
                                                                   ).models[("GPHDM", 2, 1)]})
    with pytest.raises(GPHDMError, match="needs back_constraints=True"):
        table_one(data, latent_dims=(2,), back_constraints=False, back_constraint_kernel="taxonomy")


def test_the_papers_table_is_the_papers(paper_tex):
    """PAPER_TABLE_ONE against Table I of the paper's source, when it lies beside the checkout."""
    import re

    from gphdm.experiments import PAPER_TABLE_ONE

    tex = paper_tex
    found = {}
    for name, space, D, cells in re.findall(r"\\ac\{(gp\w+)\} \$\\(euclideanspace|lorentz)\{?\^?\{?(\d)\}?\$ (&.*?)\\\\",
                                            tex.read_text(encoding="utf-8")):
        means = [float(v) for v in re.findall(r"(\d+\.\d+)\s*\\pm", cells)]
        found.setdefault(int(D), {})[name.upper()] = tuple(means)
    assert found == PAPER_TABLE_ONE
