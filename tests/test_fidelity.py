"""The orderings of the paper's Table I on the built-in data (slow): the four 2-D models trained with the
same budget and seed (tests/trained.py: 60 iterations at lr 0.05; dynamics prior weighted by Dy/D as in
``gphdm compare``). The full table, 2-D and 3-D on both datasets, is made by ``gphdm compare``.

Measured with longer budgets (``gphdm compare --iterations N``, built-in data, 2-D): the stress and MSJ
orderings keep holding, but the MSE ratio GPHDM / GPHLVM grows with the budget (about 2x at 60
iterations, 3.8x at 100, 16x at 200), because the GPHLVM, free of any prior on its trajectories, keeps
fitting the data ever closer while the GPHDM's MSE falls slowly."""

import pytest

import trained
from gphdm.metrics import evaluate

MODELS = {"GPLVM": "gplvm-2d", "GPDM": "gpdm-2d", "GPHLVM": "gphlvm-2d", "GPHDM": "gphdm-2d"}
pytestmark = [pytest.mark.slow, pytest.mark.trained(*MODELS.values())]


@pytest.fixture(scope="module")
def table(trained_models):
    out = {}
    for name, key in MODELS.items():
        r = evaluate(trained_models[key])
        out[name] = {k: r[k]["mean"] for k in ("stress", "msj", "mse")}
    print("\n2-D Table I (mean stress, MSJ, MSE):", out)
    return out


def test_models_are_what_their_names_say(trained_models):
    for name, key in MODELS.items():
        m = trained_models[key]
        assert (m.name, m.latent_dim) == (name, 2)
        assert m.fitted_iterations == trained.ITERATIONS


def test_hyperbolic_models_keep_the_tree_better(table):
    s = {k: v["stress"] for k, v in table.items()}
    assert s["GPHLVM"] < s["GPLVM"], s
    assert s["GPHDM"] < s["GPDM"], s


def test_dynamics_make_latent_trajectories_ten_times_smoother(table):
    j = {k: v["msj"] for k, v in table.items()}
    assert max(j["GPDM"], j["GPHDM"]) * 10 <= min(j["GPLVM"], j["GPHLVM"]), j


def test_dynamics_cost_little_reconstruction_accuracy(table):
    e = {k: v["mse"] for k, v in table.items()}
    assert e["GPHDM"] <= 3 * e["GPHLVM"], e
