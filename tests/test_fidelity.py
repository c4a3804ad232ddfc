"""The paper's Table I criteria at convergence (slow): the four 2-D models trained as ``gphdm compare
--iterations 12000`` trains them (fit()'s stopping rule under a cap that the rule reaches first, the 'balanced'
dynamics weight, seed 0), by the paper's protocol (back-constrained), with the taxonomy-based back-constraints
(the map's RBF times a class kernel, as the GPHLVM authors' code) and with free latents, on what CI affords
(tests/trained.py: the eight grasps' forward motions, one per grasp, 278 samples). The full table, 2-D and 3-D
on both datasets and several seeds, is made by ``gphdm compare`` (docs/table-one.md).

The MSE ratio GPHDM / GPHLVM is a criterion of the back-constrained protocol alone (the Table I issue's
decision): a free-latent model without a prior on its trajectories drives its MSE towards the noise floor,
so the ratio says nothing there."""

import pytest

from gphdm.experiments import MODELS as PAPER_MODELS
from gphdm.experiments import TableOne
from trained import RULE_CAP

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
        assert m.fit_info["max_iterations"] == RULE_CAP, (key, m.fit_info)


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


def test_every_table_one_fit_reaches_the_stopping_rule(trained_models):
    """Every criterion below is a verdict on converged fits ("holds"/"fails", not "... at the cap"): at fit()'s
    default cap of 1,000 iterations 9 of these 12 fits stopped at the cap (the models without dynamics creep
    towards interpolating the data, docs/training.md); the rule stops them at 478-7,173 (measured 2026-12-24)."""
    unconverged = {key: trained_models[key].fit_info["stop_reason"] for key in KEYS.values()
                   if not trained_models[key].fit_info["converged"]}
    assert not unconverged, unconverged


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
def test_hyperbolic_models_keep_the_tree_better(tables, protocol):
    for c in tables[protocol].criteria():
        if c["criterion"].startswith("stress"):
            assert c["holds"], c


@pytest.mark.parametrize("protocol", ["bc", "tax", pytest.param("free", marks=pytest.mark.xfail(strict=True, reason=(
    "with free latents at convergence the GPDM's latent MSJ x100 is 6.27, GPHLVM's 25.8 (4.1x, not 10x; "
    "measured 2026-12-24): at fit()'s cap of 1,000 it was 0.24, mid-creep, and the criterion held 'at the cap'. "
    "The back-constrained protocols, the paper's, hold at convergence (GPDM 0.34 and 1.1e-4)")))])
def test_dynamics_make_latent_trajectories_ten_times_smoother(tables, protocol):
    (c,) = [c for c in tables[protocol].criteria() if c["criterion"].startswith("MSJ")]
    assert c["holds"], c


@pytest.mark.parametrize("protocol", ["bc", "tax"])
def test_dynamics_cost_little_reconstruction_with_back_constraints(tables, protocol):
    (c,) = [c for c in tables[protocol].criteria() if c["criterion"].startswith("MSE")]
    assert c["holds"], c
    assert not any(c["criterion"].startswith("MSE") for c in tables["free"].criteria())


SECOND_GENERATOR = {name: f"table-{name.lower()}-2d-tax-preshaped" for name, _, _ in PAPER_MODELS}


@pytest.mark.trained(*SECOND_GENERATOR.values())
def test_table_one_criteria_hold_on_motions_of_a_second_generator(grasp_poses_npz, trained_models):
    """The orderings are not a property of the generator the models were designed on: the same eight grasps'
    motions by the second generator (gphdm.datasets.preshaped: skewed speed profiles, a grip preshape, other
    start poses, correlated noise) towards the recorded poses, the default protocol, every fit at the stopping
    rule: every criterion holds (measured 2026-12-24 over seeds 0-2 in 2-D and 3-D with gphdm compare, all
    72 fits of the three datasets converged and every criterion held; docs/table-one.md)."""
    models = {(name, 2, 0): trained_models[key] for name, key in SECOND_GENERATOR.items()}
    assert all(m.fit_info["converged"] for m in models.values()), {k: m.fit_info["stop_reason"] for k, m in models.items()}
    assert all(m.config["back_constraint_kernel"] == "taxonomy" for m in models.values())
    table = TableOne.from_models(models)
    print(f"\n{table.markdown()}")
    criteria = table.criteria()
    assert len(criteria) == 4, criteria
    for c in criteria:
        assert c["verdict"] == "holds", c
