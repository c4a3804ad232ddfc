"""The paper's Sec. V-B claims about generation, checked as a user would, on a model trained with the
shipped fit to the training stopping rule, against the plain geodesic as a baseline that the methods can
lose to (issues "Generation that is measured" and "Generated motions a robot could play"):

- the pullback geodesic has a lower mean predictive variance and a lower decoded (joint-space) jerk than
  the plain geodesic between the same class points, and each of its ends decodes nearer its own class's
  training poses than any other class's;
- the conditional path has a higher dynamics log-density per step than the geodesic and stays near the
  data (mean distance to the nearest training latent at most the geodesic's);
- mean prediction rolled out from a class's point follows that class's training motion (here the
  reversed one, grasp back to rest): its DTW distance to the motions that start at the class is below the
  plain geodesic's from the class to the rest class.

The model (tests/trained.py, "gphdm-2d-reversed-converged"): eight grasps spread over the taxonomy, one
motion each and its reverse, as the paper's Fig. 6 model, fitted to the stopping rule (7,596 iterations,
objective 170.042 on the 2026-12-24 VM; until then these tests ran on the same model at fit()'s default
cap of 1,000 iterations, 163.165, a fit in mid-creep whose claims moved with the machine's rounding: the
figures of those days are in each test's docstring). Every figure is printed (``pytest -s``). The
conditional path's figures also move with torch's thread count on one machine (the optimizer reaches
different local optima on St->ET: dynamics log-density -10,920 with this suite's threads, -4,020 with one
thread; data distance 0.0396 and 0.0965), so its tests bound what held under both.
"""

from __future__ import annotations

import pytest

from gphdm.metrics import motion_quality

NAME = "gphdm-2d-reversed-converged"
PAIRS = [("La", "St"), ("Ri", "PS"), ("ET", "LD"), ("PE", "MW"), ("St", "ET")]
STEPS = {"pullback": 50, "conditional": 40, "mean": 50}

pytestmark = [pytest.mark.slow, pytest.mark.trained(NAME)]


@pytest.fixture(scope="module")
def figures(trained_models):
    """{(method, a, b): (quality of the method's motion, quality of the geodesic baseline, its info, the motion)}."""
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
                                   motion_quality(model, base, reference=ref), motion.info, motion)
    return out


def _report(figures, method, field):
    rows = [(a, b, base[field], q[field]) for (m, a, b), (q, base, *_) in figures.items() if m == method]
    print(f"\n{method}: {field} (pair, geodesic, {method}):", [(a, b, f"{g:.4g}", f"{v:.4g}") for a, b, g, v in rows])
    return rows


def test_claims_model_reached_the_training_rule(trained_models):
    """The premise of every claim here: the model stopped by the training rule, not at its cap (tests/trained.py
    caps it at 12,000 iterations; on the 2026-12-24 VM the rule stopped it at 7,596). A machine whose fit ends at
    the cap fails here, so that its claims are read as a capped model's."""
    info = trained_models[NAME].fit_info
    assert info["converged"] and info["stop_reason"].startswith("converged"), info["stop_reason"]


def test_pullback_ends_decode_to_the_class_poses(trained_models, figures):
    """Each decoded end is nearer its class's training poses (their mean) than any other class's: on this
    data a class's poses coincide (its motion's end and its reverse's start), so there is no spread to
    measure against."""
    import gphdm

    model = trained_models[NAME]
    classes = sorted({n for pair in PAIRS for n in pair} | set(model.start_nodes) | set(model.end_nodes))
    poses = {c: gphdm.metrics.class_poses(model, c) for c in classes}
    centres = {c: p.mean(0) for c, p in poses.items() if p.shape[0]}
    report = []
    for (m, a, b), (*_, motion) in figures.items():
        if m != "pullback":
            continue
        for node, y in ((a, motion.mean[0]), (b, motion.mean[-1])):
            others = min(float((y - c).norm()) for n, c in centres.items() if n != node)
            report.append((node, float((y - centres[node]).norm()), others))
    print("\npullback: decoded ends (class, distance to its poses' mean, to the nearest other class's):",
          [(n, f"{d:.3g}", f"{o:.3g}") for n, d, o in report])
    assert all(d < o for _, d, o in report), report


def test_pullback_variance_below_the_geodesic(figures):
    """The pullback path's mean predictive variance is below the geodesic's on all 5 pairs (both motions
    retimed alike, timing='data').

    On the model at the rule (2026-12-24) by 2x to 13x (St->ET 1.65e-4 against 6.76e-4, ET->LD 2.83e-5 against
    3.80e-4). On the former claims model, a fit at its 1,000-iteration cap whose figures moved with the
    machine's rounding, it was asserted on 4 of 5: on the machines of 2026-12-17 to 2026-12-20 it failed on
    St->ET only (6.93e-5 against the geodesic's 6.76e-5); on a fresh VM on 2026-12-24 it held on all 5 (St->ET
    3.56e-5 against 4.29e-5). With the methods' raw spacing it failed on Ri->PS and St->ET (1.6e-3 and 1.3e-4 against 1.2e-3 and 6.1e-5): with the
    likelihood noise at its floor the mean interpolates the data and the decoded speed is lowest where the
    mean relaxes to the data mean, away from the data; the expected metric's variance term penalizes the
    change of the variance along the path, not its level."""
    rows = _report(figures, "pullback", "var_mean")
    assert len(rows) == 5
    assert all(v < g for _, _, g, v in rows), rows


@pytest.mark.xfail(strict=True, reason=(
    "on the model at the rule (2026-12-24) it holds on 4 of 5 (decoded MSJ 4.4e-4 to 1.6e-3 against the "
    "geodesic's 5.9e-4 to 3.4e-3; La->St by 11 %) and fails on St->ET (1.22e-3 against 5.39e-4). On the former "
    "claims model at its 1,000-iteration cap it held on ET->LD only (3.45e-4 against 3.51e-4; St->ET 8.506e-4 "
    "against 8.502e-4; La->St, Ri->PS, PE->MW 6.6e-4 to 1.1e-3 against 7.8e-6 to 5.4e-4); with the raw spacing "
    "on none (8e-4 to 0.21 against 2e-5 to 6e-4). What fails is the path itself: it follows the latent "
    "trajectories where the geodesic decodes to a smooth blend. Not fixed (candidate: the spline weight)"))
def test_pullback_decoded_jerk_below_the_geodesic(figures):
    rows = _report(figures, "pullback", "decoded_msj")
    assert all(v < g for _, _, g, v in rows), rows


def test_pullback_decoded_jerk_below_the_geodesic_on_most_pairs(figures):
    """The claim of the strict xfail above, on at least 3 of the 5 pairs: measured 4 of 5 on the model at the
    rule (the margins: La->St 11 %, PE->MW 28 %, Ri->PS and ET->LD 2x), one pair below that as a bound for the
    one machine measured. It would fail on the former capped model (1 of 5) and on a path no smoother than the
    geodesic's (0 of 5)."""
    rows = _report(figures, "pullback", "decoded_msj")
    assert len(rows) == 5
    assert sum(v < g for _, _, g, v in rows) >= 3, rows


def test_conditional_reaches_its_rule(figures):
    """Every conditional path of the claims stops because the objective's change met the rule, within the
    default iteration cap (before the dynamics-noise continuation, 2026-12-19: 4 of 5; PE->MW still changed by
    1.6e-4 per 10 iterations at 1,000)."""
    rows = [(a, b, info["iterations"], info["stop_reason"]) for (m, a, b), (_, _, info, _) in figures.items()
            if m == "conditional"]
    print("\nconditional: (pair, iterations, stop reason):", rows)
    assert rows and all(stop.startswith("converged") for *_, stop in rows), rows


@pytest.mark.xfail(strict=True, reason=(
    "on the model at the rule (2026-12-24; every path converged, 131-345 iterations) it holds on 2 of 5 (ET->LD "
    "-380 against the geodesic's -2945, PE->MW -2278 / -11160) with this suite's threads, 3 of 5 with one thread "
    "(St->ET -4020 / -7583, against -10920 with the suite's), and fails on La->St (-2280 / -1538) and Ri->PS "
    "(-3149 / -1726). On the former claims model at its 1,000-iteration cap: "
    "with every path converged (2026-12-20: the dynamics-noise continuation; 5 of 5 by the rule in 303-589 "
    "iterations) it holds on 2 of 5 (La->St -1559 against the geodesic's -2481, ET->LD -523 / -2938) and fails on "
    "Ri->PS (-1656 / -298), PE->MW (-17700 / -11090) and St->ET (-11460 / -7660); on a fresh VM on 2026-12-24 (the "
    "claims model retrained there, a fit at its cap: its figures move with the machine's rounding) on 3 of 5, "
    "failing on Ri->PS (-3011 / -710) and St->ET (-10560 / -7518); before the continuation (4 of 5 "
    "converged, 2026-12-19, on the claims model of that day) it held on 4 of 5. The claim is judged on the retimed "
    "motion (timing='data'), whose spacing is not the one the optimizer chose, and per step, where the path's "
    "joint objective also has the observation term (the same converged paths are nearer the data than the "
    "geodesic on 2 to 5 of 5, by machine: test_conditional_stays_near_the_data). Not fixed"))
def test_conditional_follows_the_dynamics_better_than_the_geodesic(figures):
    """Both motions retimed alike (timing='data'), so the conditional path's own spacing, which its optimizer
    chose for this density, is given up: not a claim that holds by construction. It failed on 2 of 5 with
    the unpreconditioned optimizer (La->St -2561 and St->ET -11866 against the geodesic's -2540 and -7911);
    with the dynamics' Gauss-Newton preconditioner (2026-12-18) it held on all 5 (La->St -1818, St->ET
    -6946) at the former 200-iteration cap, where no path had converged."""
    rows = _report(figures, "conditional", "dynamics_logpdf")
    assert all(v > g for _, _, g, v in rows), rows


def test_conditional_stays_near_the_data(figures):
    """The conditional path's mean distance to the training latents is at most the geodesic's on at least 3
    of the 5 pairs (both motions retimed alike, timing='data', every path converged).

    On the model at the rule (2026-12-24) it held on 5 of 5 with this suite's threads and on 4 of 5 with one
    thread (St->ET 0.0396 and 0.0965 against the geodesic's 0.0803: the optimizer ends in different optima
    there); the others by 15 % (PE->MW 0.0854 / 0.0999) to 4x (La->St 0.0202 / 0.0788). Bounded at 3, one below
    the least measured, on the one machine measured. On the former claims model, a fit at its 1,000-iteration
    cap, how many of the 5 was decided by its rounding, which machines ended differently (asserted on 2 then):
    on 2026-12-20 (CI's machine and the development VM then)
    it held on 4 of 5 and failed on La->St (0.0681 against the geodesic's 0.0667); on a fresh VM on
    2026-12-24 (the same code, the model retrained there) on 5 of 5, with ET->LD a tie to four digits
    (0.04915 against 0.04916), La->St 0.0532 against 0.0670; on a second fresh VM that day on 2 of 5 (Ri->PS
    0.0882 against 0.1146, ET->LD 0.0540 against 0.0564; failing La->St 0.0940 / 0.0670, PE->MW 0.1231 /
    0.1157, St->ET 0.0694 / 0.0615): on a capped model this claim moved with the machine. Before the
    continuation (2026-12-19) it held on 3 of 5 (ET->LD and PE->MW failed), which this bound passes; at the
    former 200-iteration cap with the dynamics curvature alone on 2 of 5 (it failed on Ri->PS, PE->MW and
    St->ET: the dynamics prior pulls some paths along the training flow and off the data between the two
    classes), which it fails, as it fails anything at 0 to 2 of 5."""
    rows = _report(figures, "conditional", "data_distance")
    assert len(rows) == 5
    assert sum(v <= g for _, _, g, v in rows) >= 3, rows


@pytest.mark.xfail(strict=True, reason=(
    "fails on all 5 pairs on the model at the rule (2026-12-24; DTW 0.110-0.78 against the geodesic's "
    "0.037-0.107, PE->MW nearest: 0.1101 / 0.1074) as on the former capped model, "
    "retimed alike (timing='data': DTW 0.081-0.47 against the geodesic's 0.042-0.12; "
    "with the raw spacing 0.11-0.43 against 0.034-0.15): "
    "a class point is where the arriving and the departing motions are both at rest, so the first-order "
    "dynamics' mean steps start near zero and the rollout is slow (on the benchmark's reversed 2-D model, "
    "50 points from ET cover 0.91 rad of the 2.32 rad joint change of ET's departing motion); it cannot "
    "know the phase of the motion from the pose alone. Not fixed (candidates: start a few steps into the "
    "class's departing motion, as the demo starts inside a motion; a second-order, velocity-carrying prior)"))
def test_mean_prediction_follows_the_class_motion(figures):
    rows = _report(figures, "mean", "dtw_to_class")
    assert all(v < g for _, _, g, v in rows), rows
