"""The paper's Sec. V-B claims about generation, checked as a user would, on a model trained with the
shipped defaults to convergence (fit()'s own cap), against the plain geodesic as a baseline that the
methods can lose to (issue "Generation that is measured"):

- the pullback geodesic has a lower mean predictive variance and a lower decoded (joint-space) jerk than
  the plain geodesic between the same class points;
- the conditional path has a higher dynamics log-density per step than the geodesic and stays near the
  data (mean distance to the nearest training latent at most the geodesic's);
- mean prediction rolled out from a class's point follows that class's training motion (here the
  reversed one, grasp back to rest): its DTW distance to the motions that start at the class is below the
  plain geodesic's from the class to the rest class.

The model (tests/trained.py, "gphdm-2d-reversed-default"): eight grasps spread over the taxonomy, one
motion each and its reverse, as the paper's Fig. 6 model. Every figure is printed (``pytest -s``).
"""

from __future__ import annotations

import pytest

from gphdm.metrics import motion_quality

NAME = "gphdm-2d-reversed-default"
PAIRS = [("La", "St"), ("Ri", "PS"), ("ET", "LD"), ("PE", "MW"), ("St", "ET")]
STEPS = {"pullback": 50, "conditional": 40, "mean": 50}

pytestmark = [pytest.mark.slow, pytest.mark.trained(NAME)]


@pytest.fixture(scope="module")
def figures(trained_models):
    """{(method, a, b): (quality of the method's motion, quality of the geodesic baseline)}."""
    model = trained_models[NAME]
    print(f"\n{NAME}: {model.n_points} points, fit_info {model.fit_info}")
    tax = model.dataset.taxonomy
    assert all(tax.distance(a, b) >= 5 for a, b in PAIRS)
    out = {}
    for a, b in PAIRS:
        for method in ("pullback", "conditional", "mean"):
            steps = STEPS[method]
            if method == "mean":
                motion = model.generate("mean", a, steps=steps)
                base = model.generate("geodesic", a, tax.root, steps=steps)
            else:
                motion = model.generate(method, a, b, steps=steps)
                base = model.generate("geodesic", a, b, steps=steps)
            ref = a if method == "mean" else None
            out[(method, a, b)] = (motion_quality(model, motion, reference=ref),
                                   motion_quality(model, base, reference=ref), motion.info)
    return out


def _report(figures, method, field):
    rows = [(a, b, base[field], q[field]) for (m, a, b), (q, base, _) in figures.items() if m == method]
    print(f"\n{method}: {field} (pair, geodesic, {method}):", [(a, b, f"{g:.4g}", f"{v:.4g}") for a, b, g, v in rows])
    return rows


def test_pullback_variance_below_the_geodesic(figures):
    rows = _report(figures, "pullback", "var_mean")
    assert all(v < g for _, _, g, v in rows), rows


def test_pullback_decoded_jerk_below_the_geodesic(figures):
    rows = _report(figures, "pullback", "decoded_msj")
    assert all(v < g for _, _, g, v in rows), rows


def test_conditional_follows_the_dynamics_better_than_the_geodesic(figures):
    rows = _report(figures, "conditional", "dynamics_logpdf")
    assert all(v > g for _, _, g, v in rows), rows


def test_conditional_stays_near_the_data(figures):
    rows = _report(figures, "conditional", "data_distance")
    assert all(v <= g for _, _, g, v in rows), rows


def test_mean_prediction_follows_the_class_motion(figures):
    rows = _report(figures, "mean", "dtw_to_class")
    assert all(v < g for _, _, g, v in rows), rows
