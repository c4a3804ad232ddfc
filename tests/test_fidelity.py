"""The paper's Table I criteria at the shipped defaults (slow): the four 2-D models trained as ``gphdm compare``
trains them (fit()'s stopping rule under its default cap, the 'balanced' dynamics weight, seed 0), by the
paper's protocol (back-constrained), with the taxonomy-based back-constraints (the map's RBF times a class
kernel, as the GPHLVM authors' code) and with free latents, on what CI affords (tests/trained.py: the eight
grasps' forward motions, one per grasp, 278 samples). The full table, 2-D and 3-D on both datasets and
several seeds, is made by ``gphdm compare`` (docs/table-one.md).

The MSE ratio GPHDM / GPHLVM is a criterion of the back-constrained protocol alone (the Table I issue's
decision): a free-latent model without a prior on its trajectories drives its MSE towards the noise floor,
so the ratio says nothing there."""

import pytest

from gphdm.experiments import MODELS as PAPER_MODELS
from gphdm.experiments import TableOne

#: protocol: (back_constraints, back_constraint_kernel)
PROTOCOLS = {"bc": (True, "data"), "tax": (True, "taxonomy"), "free": (False, "data")}
KEYS = {(name, p): f"table-{name.lower()}-2d-{p}" for name, _, _ in PAPER_MODELS for p in PROTOCOLS}
pytestmark = [pytest.mark.slow, pytest.mark.trained(*KEYS.values())]


def _table(trained_models, protocol) -> TableOne:
    table = TableOne.from_models({(name, 2, 0): trained_models[KEYS[(name, protocol)]] for name, _, _ in PAPER_MODELS})
    print(f"\n{table.markdown()}")
    for c in table.criteria():
        print(f"  {c['criterion']}: {c['verdict']} ({c['fits_converged']} fits converged; {c['figures']})")
    return table


@pytest.fixture(scope="module")
def tables(trained_models):
    return {p: _table(trained_models, p) for p in PROTOCOLS}


def test_models_are_what_their_names_say(trained_models):
    for (name, protocol), key in KEYS.items():
        m = trained_models[key]
        assert (m.name.split(" ")[0], m.latent_dim, m.config["back_constraints"],
                m.config["back_constraint_kernel"]) == (name, 2, *PROTOCOLS[protocol])
        assert m.config["dynamics_weight"] == "balanced" and m.fit_info["stop_reason"]
        assert m.fit_info["max_iterations"] == 1000, (key, m.fit_info)  # fit()'s documented default cap


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_each_verdict_says_whether_the_fits_it_compares_converged(tables, protocol):
    """A criterion's verdict is "holds"/"fails" only when every fit it compares converged, else "... at the
    cap", and its count of converged fits is the models' own records'."""
    table = tables[protocol]
    for c in table.criteria():
        names = [n for n, _, _ in PAPER_MODELS if n in c["criterion"] or c["criterion"].startswith("MSJ")]
        k = sum(bool(table.models[(n, 2, 0)].fit_info["converged"]) for n in names)
        assert c["fits_converged"] == f"{k} of {len(names)}", c
        assert c["verdict"] == ("holds" if c["holds"] else "fails") + ("" if k == len(names) else " at the cap"), c


@pytest.mark.xfail(strict=True, reason=(
    "on the 278 CI samples 3 of the 12 Table I fits reach the stopping rule within fit()'s default cap "
    "(GPDM with the taxonomy map, GPHDM free and with the taxonomy map; measured 2026-12-18): the models "
    "without dynamics creep towards interpolating the data (docs/training.md), so their criteria hold 'at "
    "the cap'"))
def test_every_table_one_fit_converges_under_the_default_cap(trained_models):
    unconverged = [key for key in KEYS.values() if not trained_models[key].fit_info["converged"]]
    assert not unconverged, unconverged


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_hyperbolic_models_keep_the_tree_better(tables, protocol):
    for c in tables[protocol].criteria():
        if c["criterion"].startswith("stress"):
            assert c["holds"], c


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_dynamics_make_latent_trajectories_ten_times_smoother(tables, protocol):
    (c,) = [c for c in tables[protocol].criteria() if c["criterion"].startswith("MSJ")]
    assert c["holds"], c


@pytest.mark.parametrize("protocol", ["bc", "tax"])
def test_dynamics_cost_little_reconstruction_with_back_constraints(tables, protocol):
    (c,) = [c for c in tables[protocol].criteria() if c["criterion"].startswith("MSE")]
    assert c["holds"], c
    assert not any(c["criterion"].startswith("MSE") for c in tables["free"].criteria())
