"""The orderings of the paper's Table I on the built-in data (slow): the four free-latent 2-D models
trained with the same cap and seed (tests/trained.py; dynamics prior weighted by Dy/D, the default).
The full table, 2-D and 3-D on both datasets, is made by ``gphdm compare``.

Free latents: the stress and MSJ criteria only. The MSE ratio GPHDM / GPHLVM is a criterion of the
back-constrained protocol alone (the Table I issue's decision): a free-latent model without a prior on
its trajectories drives its MSE towards the noise floor, so the ratio grows with the budget and says
nothing (measured with the former optimizer: about 2x at 60 iterations, 3.8x at 100, 16x at 200; with
L-BFGS capped at 60 iterations 3.9x)."""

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

