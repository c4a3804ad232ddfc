"""Motion generation (paper Sec. IV, SPEC Sec. 5): expected pullback metric, curve energy, pullback and plain
geodesics, recursive mean prediction, conditional optimization, Motion files and error cases.

Fast tests use tiny models (one motion per grasp, a few training iterations). The ``slow`` tests use
GPHDMs (2-D and 3-D) trained on subsets of the built-in data, at fit()'s default cap (the mean-prediction
claim's: to the stopping rule; tests/trained.py: trained once per session, in parallel with the other test
models, and cached across sessions unless the training code changed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import gphdm
import gphdm.datasets
from gphdm.errors import GPHDMError
from gphdm.generation import Motion, curve_energy, expected_metric
from gphdm.generation.endpoints import class_point, class_points, resolve_point
from gphdm.generation.pullback import jacobian_moments, spline_energy

from processes import run_parallel
from trained import RULE_CAP

# pairs of grasp classes far apart in the taxonomy tree (graph distance 6 to 10)
FAR_PAIRS = [("La", "St"), ("Ri", "PS"), ("ET", "LD"), ("PE", "MW"), ("Qu", "TP")]


# ------------------------------------------------------------------------------------------- fixtures
_TINY: dict = {}


def tiny_model(geometry: str, dim: int, dynamics: bool = True):
    """A small model (19 motions, a few iterations), cached for the module."""
    key = (geometry, dim, dynamics)
    if key not in _TINY:
        ds = gphdm.datasets.hand_grasps(per_grasp=1)
        m = gphdm.GPHDM(dim, geometry=geometry, dynamics=dynamics)
        m.fit(ds, iterations=3, seed=0, progress=False)
        _TINY[key] = m
    return _TINY[key]


# the GPHDMs of the acceptance tests (tests/trained.py), by latent dimension
MODELS = {2: "gphdm-2d", 3: "gphdm-3d"}
# for conditional optimization: the GPHDM's Markov prior gives its paths a direction (paper Sec. V-B and
# its Fig. 6: the outward transition follows the training data, the reverse one avoids it), so the
# paper trains that model with the reversed motions added; ours, one motion per grasp and its reverse
REVERSED = {2: "gphdm-2d-reversed", 3: "gphdm-3d-reversed"}
# the acceptance tests: slow, and they use these models
ACCEPTANCE = [pytest.mark.slow, pytest.mark.trained(*MODELS.values(), *REVERSED.values())]


@pytest.fixture(scope="session")
def gphdms(trained_models):
    """{2: model, 3: model}: GPHDMs trained on the far pairs' ten grasps at fit()'s default cap (tests/trained.py)."""
    return {D: trained_models[n] for D, n in MODELS.items()}


@pytest.fixture(scope="session")
def reversed_gphdms(trained_models):
    """{2: model, 3: model}: the same with the ten grasps' reversed motions (hand_grasps(per_grasp=1, reverse=True))."""
    return {D: trained_models[n] for D, n in REVERSED.items()}


# ------------------------------------------------------------------------------- expected metric
def _fd_moments(model, x, eps=1e-3):
    """Independent mu_J (central differences of the mean) and Sigma_J (dense GP posterior covariance of
    the difference quotients) at one point x, along x -> Exp_x(+-eps V e_i)."""
    M = model.manifold
    D = model.latent_dim
    V = M.basis(x)
    P = torch.stack([M.exp(x, s * eps * V[:, i]) for i in range(D) for s in (1.0, -1.0)])
    mean, _ = model.predict_differentiable(P)
    mu = ((mean[0::2] - mean[1::2]) / (2 * eps)).T  # [Dy, D]
    post = model.posterior()
    C = post.covariance(P, model.kernel_y(P), post.cross(P))[0]  # joint posterior covariance of f at the 2D points
    A = torch.zeros(D, 2 * D, dtype=torch.float64)
    for i in range(D):
        A[i, 2 * i], A[i, 2 * i + 1] = 1 / (2 * eps), -1 / (2 * eps)
    return mu, A @ C @ A.T


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
@pytest.mark.parametrize("dim", [2, 3])
def test_expected_metric_matches_finite_differences(geometry, dim):
    model = tiny_model(geometry, dim)
    M = model.manifold
    gen = torch.Generator().manual_seed(3)
    X = torch.cat([M.random(5, scale=1.5, generator=gen), model.latent_matrix().detach()[[0, 7]]])
    mu, Sigma = jacobian_moments(model, X)
    G = expected_metric(model, X)
    Dy = model.Y.shape[1]
    prior = float(-model.kernel_y.k2_at_zero().detach())
    assert G.shape == (X.shape[0], dim, dim)
    for j in range(X.shape[0]):
        mu_fd, S_fd = _fd_moments(model, X[j])
        scale = float(mu_fd.detach().abs().max())
        assert torch.allclose(mu[j], mu_fd, atol=1e-4 * scale, rtol=0), (j, float((mu[j] - mu_fd).abs().max()), scale)
        assert torch.allclose(Sigma[j], S_fd, atol=1e-4 * prior, rtol=0), (j, Sigma[j], S_fd)
        G_fd = (mu_fd.T @ mu_fd + Dy * S_fd).detach()
        assert torch.allclose(G[j], G_fd, atol=1e-4 * float(G_fd.abs().max()), rtol=0)
    # symmetric positive definite; far from the data it is the prior's Dy (-k'(0)) I
    assert torch.allclose(G, G.transpose(-1, -2), atol=1e-12)
    assert (torch.linalg.eigvalsh(G) > 0).all()
    far = M.exp(M.origin(), M.from_local(M.origin(), torch.full((dim,), 30.0, dtype=torch.float64)))
    assert torch.allclose(expected_metric(model, far), Dy * prior * torch.eye(dim, dtype=torch.float64), rtol=1e-9)


def test_expected_metric_batched_and_single_point():
    model = tiny_model("hyperbolic", 2)
    X = model.manifold.random(7, scale=1.0, generator=torch.Generator().manual_seed(0))
    G = expected_metric(model, X)
    G_small_chunks = expected_metric(model, X, chunk=3)
    scale = float(G.detach().abs().max())
    assert torch.allclose(G, G_small_chunks, rtol=0, atol=1e-11 * scale)
    assert torch.allclose(expected_metric(model, X[4]), G[4], rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_curve_energy_definition_and_gradient(geometry):
    model = tiny_model(geometry, 2)
    M = model.manifold
    path = M.geodesic(model.class_point("La"), model.class_point("St"), 12)
    v = M.to_local(path[:-1], M.log(path[:-1], path[1:]))
    G = expected_metric(model, path[:-1])
    ref = sum(float(v[i] @ G[i] @ v[i]) for i in range(11))
    assert math.isclose(float(curve_energy(model, path)), ref, rel_tol=1e-12)
    # on an evenly spaced geodesic the midpoints are the points themselves
    assert float(spline_energy(M, path)) < 1e-20
    # the energy is differentiable in the path (finite gradients, matching a directional difference)
    X = path.clone().requires_grad_(True)
    (g,) = torch.autograd.grad(curve_energy(model, X), [X])
    assert torch.isfinite(g).all()
    u = M.proj(path, torch.randn(path.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(1)))
    u[0] = u[-1] = 0
    h = 1e-5
    e_p = float(curve_energy(model, M.exp(path, h * u)))
    e_m = float(curve_energy(model, M.exp(path, -h * u)))
    assert math.isclose((e_p - e_m) / (2 * h), float((g * u).sum()), rel_tol=1e-4)


# --------------------------------------------------------------------------------- end points
def test_class_point_is_the_frechet_mean():
    model = tiny_model("hyperbolic", 3)
    M = model.manifold
    for node in ("La", model.dataset.taxonomy.root):
        P = class_points(model, node)
        x = class_point(model, node)
        assert float(M.constraint_violation(x)) < 1e-12
        grad = M.log(x.expand_as(P), P).mean(0)
        assert float(M.norm(grad, x)) < 1e-9
    assert torch.equal(model.class_point("La"), class_point(model, "La"))
    # a point given as an array or a [1, A] tensor is taken as is
    x = class_point(model, "St")
    assert torch.allclose(resolve_point(model, x.numpy(), "start"), x)
    assert torch.allclose(resolve_point(model, x[None], "start"), x)


def test_endpoint_errors():
    model = tiny_model("hyperbolic", 2)
    with pytest.raises(GPHDMError, match="unknown taxonomy class 'Nope'.*La"):
        model.class_point("Nope")
    with pytest.raises(GPHDMError, match="class TS has no data"):
        model.class_point("TS")
    with pytest.raises(GPHDMError, match="unknown taxonomy class 'Nope'"):
        model.generate("geodesic", "Nope", "La")
    with pytest.raises(GPHDMError, match="class TS has no data"):
        model.generate("pullback", "La", "TS")
    x = model.class_point("La").clone()
    x[1] += 0.5  # off the hyperboloid
    with pytest.raises(GPHDMError, match="start row 0 is off the hyperbolic manifold"):
        model.generate("geodesic", x, "St")
    with pytest.raises(GPHDMError, match="goal must have shape"):
        model.generate("geodesic", "La", torch.zeros(5, dtype=torch.float64))
    with pytest.raises(GPHDMError, match="non-finite"):
        model.generate("geodesic", "La", torch.tensor([float("nan"), 0.0, 0.0]))


# ------------------------------------------------------------------------------- dispatcher errors
def test_generate_argument_errors():
    model = tiny_model("euclidean", 2)
    with pytest.raises(GPHDMError, match="unknown generation method 'spline'.*mean, conditional, pullback, geodesic"):
        model.generate("spline", "La", "St")
    for bad in (1, 0, -3, 2.5, True, "50"):
        with pytest.raises(GPHDMError, match="steps must be an integer >= 2"):
            model.generate("geodesic", "La", "St", steps=bad)
    for method in ("conditional", "pullback", "geodesic"):
        with pytest.raises(GPHDMError, match=f"method '{method}' needs a goal"):
            model.generate(method, "La")
    with pytest.raises(GPHDMError, match="unknown option.*'bogus'"):
        model.generate("pullback", "La", "St", bogus=1)
    with pytest.raises(GPHDMError, match="via index 0"):
        model.generate("conditional", "La", "St", steps=10, via={0: "PE"})


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
@pytest.mark.parametrize("method", ["mean", "conditional"])
def test_dynamics_methods_need_dynamics(geometry, method):
    model = tiny_model(geometry, 2, dynamics=False)
    with pytest.raises(GPHDMError, match=f"method '{method}' needs a model with a dynamics prior"):
        model.generate(method, "La", "St", steps=5)


# ---------------------------------------------------------------------- every method, every model
@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
@pytest.mark.parametrize("dynamics", [True, False])
def test_all_methods_on_all_models(geometry, dynamics):
    model = tiny_model(geometry, 2, dynamics=dynamics)
    A = model.manifold.ambient_dim
    methods = ["geodesic", "pullback"] + (["mean", "conditional"] if dynamics else [])
    a, b = model.class_point("La"), model.class_point("PE")
    opts = {"pullback": {"iterations": 20}, "conditional": {"iterations": 10}, "mean": {}, "geodesic": {}}
    for method in methods:
        goal = None if method == "mean" else "PE"
        mo = model.generate(method, "La", goal, steps=9, **opts[method])
        assert isinstance(mo, Motion) and mo.method == method and mo.start == "La" and mo.goal == (goal or "")
        n = mo.latent.shape[0]
        assert mo.latent.shape == (n, A) and mo.mean.shape == (n, model.Y.shape[1]) and mo.var.shape == (n,)
        assert 2 <= n <= 9 and (n == 9 or method == "mean")
        assert float(model.manifold.constraint_violation(mo.latent).max()) < 1e-9
        # the decoded motion against the textbook posterior, solved densely here on the model's kernel
        # matrices (not through model.predict, which decoding calls)
        with torch.no_grad():
            X = model.latent
            ks = model.kernel_y(mo.latent, X)
            Kn = model.kernel_y(X) + model.noise_y * torch.eye(X.shape[0], dtype=torch.float64)
            mean_ref = ks @ torch.linalg.solve(Kn, model.Y) + model.y_mean
            var_ref = model.kernel_y(mo.latent).diagonal() - (ks * torch.linalg.solve(Kn, ks.T).T).sum(1)
        assert torch.allclose(mo.mean, mean_ref, rtol=1e-8, atol=1e-10) and torch.allclose(mo.var, var_ref, rtol=1e-7, atol=1e-10)
        assert mo.joint_names == list(model.dataset.joint_names)
        assert torch.allclose(mo.latent[0], a, atol=1e-12)
        if method != "mean":
            assert torch.allclose(mo.latent[-1], b, atol=1e-12)
    # a latent point works as an end point too, and its label keeps its coordinates, readable back
    from gphdm.cli.context import parse_endpoint

    mo = model.generate("geodesic", a, b, steps=4)
    assert mo.start.startswith("point(") and mo.goal.startswith("point(")
    assert torch.equal(parse_endpoint(model, mo.start, "--start"), a)


def test_conditional_keeps_via_points():
    model = tiny_model("hyperbolic", 2)
    via_point = model.class_point("IE")
    X = model.generate("conditional", "La", "St", steps=12, via={5: "IE"}, iterations=5, timing="raw").latent
    assert torch.equal(X[5], via_point)
    assert torch.equal(X[0], model.class_point("La")) and torch.equal(X[-1], model.class_point("St"))


def test_mean_prediction_stops_at_a_fixed_point():
    model = tiny_model("euclidean", 2)
    mo = model.generate("mean", "La", steps=40, tol=1e3)  # every step is shorter than tol
    assert mo.latent.shape[0] == 2


def test_mean_prediction_reports_steps_stopped_near_their_tolerance(monkeypatch):
    """A Newton step that stopped at the rounding floor (no decrease, gradient within 1e3 x the
    tolerance) is counted in motion.info and said in the stop reason, not passed off as solved; an
    unsolved one makes the motion not converged."""
    import gphdm.generation.mean_prediction as mp

    model = tiny_model("hyperbolic", 2)
    exact = mp.step_maximizer
    calls = []

    def third_near(m, var, dim):
        u, k, verdict = exact(m, var, dim)
        calls.append(verdict)
        return u, k, mp.NEAR if len(calls) == 3 else verdict

    monkeypatch.setattr(mp, "step_maximizer", third_near)
    mo = model.generate("mean", "La", steps=6, tol=1e-9, timing="raw")
    assert calls[:2] == ["solved", "solved"] and len(calls) >= 3, calls
    assert mo.info["steps_near_tolerance"] == 1 and mo.info["converged"], mo.info
    assert "1 step(s) stopped at the objective's rounding floor" in mo.info["stop_reason"], mo.info
    monkeypatch.setattr(mp, "step_maximizer", lambda m, var, dim: (*exact(m, var, dim)[:2], mp.UNSOLVED))
    mo = model.generate("mean", "La", steps=4, tol=1e-9, timing="raw")
    assert not mo.info["converged"] and "did not reach Newton's tolerance" in mo.info["stop_reason"], mo.info


def test_a_frechet_mean_at_its_cap_is_recorded_in_the_motion(monkeypatch):
    """Capped at one iteration, a class point's Frechet mean (the root: every motion's start, 19 anchored
    points) stops before its tolerance: generate says so in motion.info (count and last step); with the
    default cap it converges and nothing is added."""
    import gphdm.generation.endpoints as ep

    model = tiny_model("hyperbolic", 2)
    assert ep.class_points(model, "root").shape[0] > 2
    assert "frechet_unconverged" not in model.generate("geodesic", "root", "St", steps=5).info
    exact = ep.frechet_mean
    with ep.record_frechet_means() as rec:
        exact(model.manifold, ep.class_points(model, "root"), iterations=1)
    assert rec["unconverged"] == 1 and rec["last_step"] > 1e-12, rec
    monkeypatch.setattr(ep, "frechet_mean", lambda M, P, iterations=100, tol=1e-12: exact(M, P, 1, tol))
    info = model.generate("geodesic", "root", "St", steps=5).info
    assert info["frechet_unconverged"] == 1 and info["frechet_last_step"] > 1e-12, info


def test_mean_prediction_goal_is_optional_and_only_stops_it():
    model = tiny_model("hyperbolic", 2)
    free = model.generate("mean", "La", steps=6, timing="raw")  # the method's own points
    aimed = model.generate("mean", "La", "St", steps=6, timing="raw")  # far away: not reached, same path
    assert torch.equal(free.latent, aimed.latent) and aimed.goal == "St" and free.goal == ""
    near = model.generate("mean", "La", "St", steps=6, goal_tol=1e3, timing="raw")  # "reached" after one step
    assert near.latent.shape[0] == 2 and torch.equal(near.latent, free.latent[:2])


def test_pullback_records_the_objective_of_the_path_it_returns():
    """The recorded energy and spline term are those of the returned path, recomputed here (that the
    objective falls from the geodesic holds by construction: L-BFGS only accepts decreases; not asserted)."""
    from gphdm.generation.pullback import pullback_geodesic

    model = tiny_model("hyperbolic", 3)
    a, b = model.class_point("La"), model.class_point("St")
    path, info = pullback_geodesic(model, a, b, steps=15, iterations=40, return_info=True)
    with torch.no_grad():
        energy, spline = float(curve_energy(model, path)), float(spline_energy(model.manifold, path))
    assert math.isclose(info["energy"], energy, rel_tol=1e-9) and math.isclose(info["spline"], spline, rel_tol=1e-9, abs_tol=1e-15)
    assert min(info["history"]) == pytest.approx(energy + info["lam"] * spline, rel=1e-9)


# ---------------------------------------------------------------------------------------- Motion
def _motion():
    g = np.random.default_rng(0)
    return Motion(latent=torch.as_tensor(g.standard_normal((6, 3))), mean=torch.as_tensor(g.standard_normal((6, 4))),
                  var=torch.as_tensor(g.random(6)), joint_names=["a", "b", "c", "d"], method="pullback",
                  start="La", goal="St", energy=1.25)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_motion_round_trip(tmp_path, suffix):
    mo = _motion()
    path = tmp_path / f"sub/motion{suffix}"
    mo.save(path)
    back = Motion.load(path)
    assert torch.equal(back.latent, mo.latent) and torch.equal(back.mean, mo.mean) and torch.equal(back.var, mo.var)
    assert (back.joint_names, back.method, back.start, back.goal, back.energy) == (
        mo.joint_names, mo.method, mo.start, mo.goal, mo.energy)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left behind
    if suffix == ".csv":
        header = [line for line in path.read_text().splitlines() if not line.startswith("#")][0]
        assert header == "step,a,b,c,d,variance,x0,x1,x2"
    else:
        with np.load(path, allow_pickle=False) as z:
            assert set(z.files) >= {"latent", "mean", "var", "joint_names"}
    mo2 = Motion(latent=mo.latent, mean=mo.mean, var=mo.var, joint_names=mo.joint_names, method="mean", start="La")
    mo2.save(path)  # overwrites atomically
    again = Motion.load(path)
    assert again.energy is None and again.goal == "" and again.method == "mean"


def test_motion_file_errors(tmp_path):
    mo = _motion()
    with pytest.raises(GPHDMError, match="unsupported motion file suffix '.json'"):
        mo.save(tmp_path / "m.json")
    with pytest.raises(GPHDMError, match=r"suffix '\(none\)'"):
        mo.save(tmp_path / "m")
    with pytest.raises(GPHDMError, match="no such motion file"):
        Motion.load(tmp_path / "missing.csv")
    (tmp_path / "bad.csv").write_text("step,a,variance,x0\n0,1,2\n")
    with pytest.raises(GPHDMError, match="row 2 has 3 fields"):
        Motion.load(tmp_path / "bad.csv")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(GPHDMError, match="bad.npz"):
        Motion.load(tmp_path / "bad.npz")
    with pytest.raises(GPHDMError, match="same number of rows"):
        Motion(latent=torch.zeros(3, 2), mean=torch.zeros(4, 1), var=torch.zeros(3))


def test_generated_motion_saves(tmp_path):
    model = tiny_model("hyperbolic", 2)
    mo = model.generate("geodesic", "La", "St", steps=5)
    mo.save(tmp_path / "g.csv")
    back = Motion.load(tmp_path / "g.csv")
    assert torch.equal(back.mean, mo.mean) and back.joint_names == list(model.dataset.joint_names)
    assert back.energy == mo.energy


# --------------------------------------------------------------------- acceptance on trained GPHDMs
# The models are trained with the dynamics prior weighted by Dy/D (as the CLI's demo): with beta2 = 1
# the likelihood of 24 joint columns outweighs the prior of D latent columns, the latent trajectories
# become jagged and, measured on such models, the pullback geodesic's variance was above the plain
# geodesic's for 3 of 10 pairs and a 3-D class point fell into a data gap.
PULLBACK_STEPS = 50
CONDITIONAL_STEPS = 30
# three of the far pairs: at the default cap of 1,000 iterations the 3-D model's paths take 190-549
# iterations each (2026-12-19), the longest part of the suite's generation; the claims tests cover five
CONDITIONAL_PAIRS = FAR_PAIRS[:3]

# Generates the motions that the acceptance tests check, for one trained model, with the package's
# defaults; one process per model, so that the work runs on both cores at once. ``parts`` chooses
# "pullback" (with the plain geodesics) and "conditional" (with the plain geodesics).
_GENERATE = """
import json, sys, torch, gphdm
torch.set_num_threads(1)
model_path, out, parts, pairs, cond_pairs, steps_p, steps_c = sys.argv[1:8]
parts = parts.split(",")
model = gphdm.load(model_path)
M = model.manifold
index = {"pullback": [], "conditional": []}
for method, prefix, pair_list, steps in (("pullback", "p", pairs, steps_p), ("conditional", "c", cond_pairs, steps_c)):
    if method not in parts:
        continue
    for pair in pair_list.split(","):  # each with the plain geodesic between the same class points
        a, b = pair.split("-")
        for kind in ("geodesic", method):
            model.generate(kind, a, b, steps=int(steps)).save(f"{out}/{prefix}-{kind}-{a}-{b}.npz")
        index[method].append([a, b])
json.dump(index, open(f"{out}/index.json", "w"))
"""


def _generate_all(jobs: dict, tmp_path_factory) -> dict:
    """Run _GENERATE for {key: (model path, parts)} in parallel and load what it wrote."""
    import json

    outs = {k: tmp_path_factory.mktemp(f"motions-{k}") for k in jobs}
    pairs = ",".join(f"{a}-{b}" for a, b in FAR_PAIRS)
    cond = ",".join(f"{a}-{b}" for a, b in CONDITIONAL_PAIRS)
    run_parallel({k: [_GENERATE, str(path), str(outs[k]), parts, pairs, cond, str(PULLBACK_STEPS),
                       str(CONDITIONAL_STEPS)] for k, (path, parts) in jobs.items()}, "generating the {} test motions")
    result = {}
    for k, out in outs.items():
        index = json.loads((out / "index.json").read_text())
        load = lambda name: Motion.load(out / name)  # noqa: E731
        result[k] = {
            "pullback": {(a, b): (load(f"p-geodesic-{a}-{b}.npz"), load(f"p-pullback-{a}-{b}.npz"))
                         for a, b in index["pullback"]},
            "conditional": {(a, b): (load(f"c-geodesic-{a}-{b}.npz"), load(f"c-conditional-{a}-{b}.npz"))
                            for a, b in index["conditional"]},
        }
    return result


@pytest.fixture(scope="session")
def generated(trained_paths, tmp_path_factory):
    """{dim: {"pullback": {(a, b): (geodesic, pullback)}}}
    from the GPHDMs, and {dim: {"conditional": {(a, b): (geodesic, conditional)}}} under ("reversed", dim)
    from the GPHDMs trained with the reversed motions: the motions of the acceptance tests."""
    jobs = {D: (trained_paths[n], "pullback") for D, n in MODELS.items()}
    jobs.update({f"reversed-{D}d": (trained_paths[n], "conditional") for D, n in REVERSED.items()})
    out = _generate_all(jobs, tmp_path_factory)
    return {(("reversed", int(k.split("-")[1][0])) if isinstance(k, str) else k): v for k, v in out.items()}


def acceptance(test):
    for mark in reversed(ACCEPTANCE):
        test = mark(test)
    return test


def _assert_ends_at_class_points(model, path, geo, a, b):
    """``path`` starts and ends exactly where the plain geodesic ``geo`` (made in the same process) does,
    i.e. at the class points of ``a`` and ``b``."""
    assert torch.equal(path.latent[0], geo.latent[0]) and torch.equal(path.latent[-1], geo.latent[-1])
    assert torch.allclose(path.latent[0], model.class_point(a), rtol=0, atol=1e-12)
    assert torch.allclose(path.latent[-1], model.class_point(b), rtol=0, atol=1e-12)


@acceptance
def test_far_pairs_are_far(gphdms):
    tax = gphdms[2].dataset.taxonomy
    assert all(tax.distance(a, b) >= 7 for a, b in FAR_PAIRS)


@acceptance
@pytest.mark.parametrize("dim", [2, 3])
def test_pullback_motions_record_their_paths_energy_and_keep_their_ends(gphdms, generated, dim):
    """The energy a pullback motion records is its raw path's, recomputed here, and retiming keeps its ends
    at the class points. (That it is below the plain geodesic's holds by construction: the optimizer starts
    at the geodesic and only accepts decreases of E + lam E_spline; printed, not asserted.)"""
    model = gphdms[dim]
    report = []
    assert len(generated[dim]["pullback"]) == len(FAR_PAIRS)
    for (a, b), (geo, pull) in generated[dim]["pullback"].items():
        report.append((a, b, geo.energy, pull.energy))
        assert math.isclose(pull.energy, float(curve_energy(model, pull.latent_raw)), rel_tol=1e-9)
        _assert_ends_at_class_points(model, pull, geo, a, b)
    print(f"\n{dim}-D curve energy (pair, geodesic, pullback):", report)


# the mean-prediction claim on models fitted to the stopping rule (tests/trained.py: eight grasps, free
# latents; their records are asserted)
OUTWARD_MODELS = {2: "table-gphdm-2d-free", 3: "gphdm-3d-claims"}


@pytest.mark.slow
@pytest.mark.trained(*OUTWARD_MODELS.values())
@pytest.mark.parametrize("dim", [2, 3])
def test_mean_prediction_inside_an_outward_motion_keeps_moving_outward(trained_models, dim):
    """Started in the middle of a training trajectory whose second half moves outward (as the paper's
    lateral-grasp example: a reach goes from the root, near the origin, out to its leaf), the mean
    prediction of the rest of the motion moves outward at every step too, and covers at least half the
    training half's outward distance. On models fitted to the stopping rule (their records are asserted:
    the claim is not checked at a hand-picked budget; measured 2026-12-18: the predictions end within 4e-4
    of the training halves' ends in distance from the origin)."""
    model = trained_models[OUTWARD_MODELS[dim]]
    assert model.fit_info["max_iterations"] == RULE_CAP and model.fit_info["converged"], model.fit_info
    M = model.manifold
    r_of = lambda X: M.pointwise_dist(X, M.origin(X.shape[0]))  # noqa: E731

    def outward(t):
        r = r_of(t)[len(t) // 2:]
        return bool((r[1:] > r[:-1]).all()) and float(r[-1] - r[0]) > 0.3

    candidates = [i for i, t in enumerate(model.latents) if outward(t)]
    assert len(candidates) >= 3, (model.fit_info["stop_reason"], candidates)
    report = []
    for i in candidates[:: max(1, len(candidates) // 5)][:5]:
        traj = model.latents[i]
        h = len(traj) // 2
        mo = model.generate("mean", traj[h], steps=len(traj) - h)
        r, r_train = r_of(mo.latent), r_of(traj[h:])
        report.append((i, model.end_nodes[i], mo.latent.shape[0], float(r[0]), float(r[-1]), float(r_train[-1]),
                       float((r[1:] - r[:-1]).min()), mo.info.get("stop_reason")))
    print(f"\n{dim}-D mean prediction ({model.fit_info['stop_reason']}; trajectory, class, points, r start, r end, "
          "r train end, min dr, stop):", report)
    for i, _, points, r0, r1, rt, min_dr, stop in report:
        traj = model.latents[i]
        assert points == len(traj) - len(traj) // 2, report
        assert min_dr > 0, report
        assert r1 - r0 > 0.5 * (rt - float(r_of(traj[len(traj) // 2:][:1])[0])), report


@acceptance
@pytest.mark.parametrize("dim", [2, 3])
def test_conditional_keeps_its_ends_at_the_class_points(reversed_gphdms, generated, dim):
    model = reversed_gphdms[dim]
    assert len(generated[("reversed", dim)]["conditional"]) == len(CONDITIONAL_PAIRS)
    for (a, b), (geo, cond) in generated[("reversed", dim)]["conditional"].items():
        _assert_ends_at_class_points(model, cond, geo, a, b)


@acceptance
@pytest.mark.parametrize("dim", [2, 3])
def test_conditional_paths_reach_their_rule_under_the_default_cap(generated, dim):
    """The acceptance tests' conditional paths stop because the objective met the rule, not at the cap (before
    the dynamics-noise continuation, on these models: 2-D 0 of 3, 3-D 1 of 3 within the cap of 1,000)."""
    rows = [(a, b, cond.info["iterations"], cond.info["stop_reason"])
            for (a, b), (_, cond) in generated[("reversed", dim)]["conditional"].items()]
    print(f"\n{dim}-D conditional paths (pair, iterations, stop):", rows)
    assert rows and all(stop.startswith("converged") for *_, stop in rows), rows


def test_motion_info_says_how_it_was_made_and_round_trips(tmp_path):
    """Every motion carries method, iterations, converged and stop reason, in the object and in its files;
    a method stopped by its iteration cap says converged=False."""
    from gphdm.generation.motion import Motion

    model = tiny_model("hyperbolic", 2)
    mo = model.generate("pullback", "La", "St", steps=8, iterations=2)
    assert mo.info["method"] == "pullback" and mo.info["iterations"] == 2
    assert mo.info["converged"] is False and "iterations 2 reached" in mo.info["stop_reason"]
    assert mo.stopped_early
    for name in ("m.csv", "m.npz"):
        mo.save(tmp_path / name)
        assert Motion.load(tmp_path / name).info == mo.info
    geo = model.generate("geodesic", "La", "St", steps=5)
    assert geo.info["converged"] is True and not geo.stopped_early


@pytest.mark.parametrize("dim", [2, 3, 5])
def test_mean_prediction_step_is_the_exact_maximizer(dim):
    """Newton's answer against scipy's minimizer of the same objective written independently (with
    log(r / sinh r) from numpy), at random means, tiny means (r ~ 1e-6) and far ones (|m~| ~ 4)."""
    from scipy.optimize import minimize

    from gphdm.generation.mean_prediction import step_maximizer

    rng = np.random.default_rng(dim)
    for scale in (1e-6, 0.05, 0.5, 4.0):
        m = rng.normal(0, scale, dim)
        s = rng.uniform(0.2, 2.0, dim) * max(scale, 1e-3) ** 2

        def f(u):
            r = np.linalg.norm(u)
            vol = np.log(r / np.sinh(r)) if r > 1e-2 else -r * r / 6 + r ** 4 / 180 - r ** 6 / 2835
            return 0.5 * np.sum((u - m) ** 2 / s) - (dim - 1) * vol

        ref = minimize(f, m, method="Nelder-Mead", options={"xatol": 1e-13 * max(scale, 1e-6), "fatol": 1e-15,
                                                             "maxiter": 20000, "maxfev": 40000}).x
        u, k, verdict = step_maximizer(torch.tensor(m), torch.tensor(s), dim)
        assert verdict == "solved" and f(u.numpy()) <= f(ref) + 1e-12 * abs(f(ref)) + 1e-300
        assert np.allclose(u.numpy(), ref, rtol=1e-5, atol=1e-6 * scale)
        # the volume term pulls the step toward shorter (|u| < |m| in the isotropic case)
        if dim > 1 and scale >= 0.5:
            iso, _, _ = step_maximizer(torch.tensor(m), torch.full((dim,), float(s.mean())), dim)
            assert float(iso.norm()) < np.linalg.norm(m)


# ---------------------------------------------------------------------------------- motion quality
def test_motion_quality_figures_against_direct_computations():
    from scipy.stats import multivariate_normal

    from gphdm.datasets import hand_grasps
    from gphdm.metrics import dtw_distance, motion_quality

    # La and St, two motions each and their reverses: La anchors four poses, and motions start at La
    full = hand_grasps(reverse=True)
    keep = [k for k, (s, e) in enumerate(zip(full.start_nodes, full.end_nodes)) if {s, e} & {"La", "St"}]
    model = gphdm.GPHDM(2).fit(full.subset(keep), iterations=3, progress=False)
    mo = model.generate("geodesic", "La", "St", steps=12)
    q = motion_quality(model, mo, reference="La")
    Y = mo.mean.numpy()
    v = np.linalg.norm(np.diff(Y, axis=0), axis=1)
    jerk = v[2:] - 2 * v[1:-1] + v[:-2]
    assert q["decoded_msj"] == pytest.approx((jerk ** 2).sum() / (len(Y) - 4), rel=1e-12)
    assert q["var_mean"] == pytest.approx(float(mo.var.mean()), rel=1e-12)
    X = model.latent.numpy()
    P = mo.latent.numpy()
    inner = lambda a, b: -a[0] * b[0] + (a[1:] * b[1:]).sum()  # noqa: E731
    near = [min(np.arccosh(max(-inner(p, x), 1.0)) for x in X) for p in P]
    assert q["data_distance"] == pytest.approx(np.mean(near), rel=1e-7)  # (the naive arccosh loses digits)
    T = torch.cat(model.dataset.trajectories).numpy()
    lo, hi = T.min(0), T.max(0)
    pad = 0.05 * (hi - lo)
    assert q["outside_range"] == pytest.approx(((Y < lo - pad) | (Y > hi + pad)).mean())
    # per-step dynamics density, from scipy and the explicit volume term
    ref = []
    for t in range(len(P) - 1):
        m, var = model.dynamics_step(mo.latent[t:t + 1])
        ut = model.manifold.to_local(mo.latent[t:t + 1], model.manifold.log(mo.latent[t:t + 1], mo.latent[t + 1:t + 2]))
        r = float(ut.norm())
        ref.append(multivariate_normal(m[0].numpy(), np.diag(var[0].numpy())).logpdf(ut[0].numpy())
                   + (model.latent_dim - 1) * np.log(r / np.sinh(r)))
    assert q["dynamics_logpdf"] == pytest.approx(np.mean(ref), rel=1e-9)
    # the DTW figure is the smallest DTW distance to the training motions that start at La (the reversed ones)
    trajs = [t.numpy() for t in model.dataset.trajectories]
    starts = [t for t, s in zip(trajs, model.start_nodes) if s == "La"]
    assert len(starts) == 2
    assert q["dtw_to_class"] == pytest.approx(min(dtw_distance(Y, t) for t in starts), rel=1e-12)
    # the end poses over the class spread: La's poses are the last samples of the motions that end there and
    # the first of those that start there
    P = np.stack([t[-1] for t, e in zip(trajs, model.end_nodes) if e == "La"] + [t[0] for t in starts])
    c = P.mean(0)
    spread = np.sqrt(((P - c) ** 2).sum(1).mean())
    assert q["start_pose_ratio"] == pytest.approx(np.linalg.norm(Y[0] - c) / spread, rel=1e-12)
    t0 = model.dataset.trajectories[0].numpy()
    assert dtw_distance(t0, t0) == 0.0
    # against every monotone alignment of two short random sequences, enumerated (cost / pairs of the best)
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(5, 3))

    def paths(i, j):
        if (i, j) == (0, 0):
            yield [(0, 0)]
            return
        for di, dj in ((1, 1), (1, 0), (0, 1)):
            if i - di >= 0 and j - dj >= 0:
                for p in paths(i - di, j - dj):
                    yield p + [(i, j)]

    def total(p):
        return sum(np.linalg.norm(a[i] - b[j]) for i, j in p)

    best = min(paths(3, 4), key=total)
    assert dtw_distance(a, b) == pytest.approx(total(best) / len(best), rel=1e-12)
    assert dtw_distance(t0, t0) == 0.0 and dtw_distance(t0, np.repeat(t0, 2, axis=0)) == 0.0  # time-warped
    assert np.isnan(motion_quality(model, mo, reference="PE")["dtw_to_class"])  # no motion starts at PE


def test_motion_library_is_resumable(tmp_path):
    import csv

    from gphdm.datasets import hand_grasps
    from gphdm.generation.library import generate_library, library_pairs

    model = gphdm.GPHDM(2).fit(hand_grasps(per_grasp=1).subset([0, 1, 5, 6]), iterations=2, progress=False)
    pairs = library_pairs(model)
    assert len(pairs) == 4 * 3 and all(model.dataset.taxonomy.root not in p for p in pairs)
    seen = []

    def stop_after_five(row, reused):
        seen.append((row["start"], row["goal"], reused))
        if len(seen) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_library(model, "geodesic", tmp_path, steps=8, on_pair=stop_after_five)
    kept = {p: (tmp_path / f"{p[0]}-{p[1]}.csv").stat().st_mtime_ns for p in pairs[:5]}
    assert len(list(tmp_path.glob("*-*.csv"))) == 5
    seen.clear()
    rows = generate_library(model, "geodesic", tmp_path, steps=8, on_pair=lambda r, reused: seen.append(reused))
    assert seen == [True] * 5 + [False] * 7  # the first five were kept, not made again
    assert all((tmp_path / f"{a}-{b}.csv").stat().st_mtime_ns == t for (a, b), t in kept.items())
    with open(tmp_path / "summary.csv") as f:
        table = list(csv.DictReader(f))
    assert [(r["start"], r["goal"]) for r in table] == pairs and len(rows) == 12
    assert all(float(r["var_mean"]) >= 0 for r in table)
    with pytest.raises(gphdm.GPHDMError, match="not\\s+pullback"):
        generate_library(model, "pullback", tmp_path, steps=8)


def test_a_mean_rollout_that_comes_to_rest_says_where():
    """Far from every training latent the dynamics GP's mean step is ~0 (its prior mean): the rollout stops
    after one step, and the motion's info says it came to rest, where, and the nearest class; a rollout from
    inside a training trajectory does not report a rest it did not reach."""
    model = tiny_model("hyperbolic", 2)
    M = model.manifold
    o = M.origin(1, dtype=torch.float64)[0]
    far = M.exp(o, M.from_local(o[None], torch.tensor([[8.0, 0.0]], dtype=torch.float64))[0])
    motion = model.generate("mean", far, steps=20)
    info = motion.info
    assert info["came_to_rest"] is True and info["points"] == len(motion) == 2
    assert np.allclose(info["rest_point"], motion.latent[-1].tolist())
    assert info["rest_nearest_class"] in model.dataset.taxonomy.nodes and info["rest_distance_to_class"] > 3.0
    moving = model.generate("mean", model.latents[0][5], steps=6).info
    assert moving["came_to_rest"] is (moving["points"] < 6 and "rest" in moving["stop_reason"])


# ------------------------------------------------------------------------------------------- time axis
def _arc_fraction_on_raw_path(model, motion, refine=256):
    """Each retimed point's decoded arc-length fraction along the raw path, measured independently: the raw
    path refined much finer than retime() does, decoded, its chords summed, and each point located on it by
    its nearest refinement point."""
    M = model.manifold
    raw = motion.latent_raw
    fine = torch.cat([M.geodesic(raw[i], raw[i + 1], refine + 1)[:-1] for i in range(raw.shape[0] - 1)] + [raw[-1:]])
    Y, _ = model.predict(fine)
    s = torch.cat([torch.zeros(1, dtype=torch.float64), (Y[1:] - Y[:-1]).norm(dim=1).cumsum(0)])
    where = M.dist(motion.latent, fine).argmin(1)
    return (s[where] / s[-1]).numpy()


@pytest.mark.parametrize("timing", ["uniform", "data"])
def test_a_retimed_motion_follows_its_speed_profile(timing):
    from gphdm.generation.timing import PROFILE_GRID, speed_profile

    model = tiny_model("hyperbolic", 2)
    motion = model.generate("pullback", "La", goal="St", steps=25, timing=timing, iterations=20)
    tau = np.linspace(0.0, 1.0, len(motion))
    sigma = tau if timing == "uniform" else np.interp(tau, np.linspace(0, 1, PROFILE_GRID), speed_profile(model).numpy())
    assert np.abs(_arc_fraction_on_raw_path(model, motion) - sigma).max() < 1e-2
    assert motion.info["timing"] == timing and motion.time[-1] == pytest.approx(motion.info["duration_frames"])
    assert bool((motion.time[1:] > motion.time[:-1]).all())


def test_the_data_speed_profile_is_the_training_motions_mean_arc_length_fraction():
    """speed_profile against numpy: each training motion's decoded chord length, normalized, interpolated at
    the grid, averaged; it starts at 0, ends at 1 and never decreases."""
    from gphdm.generation.timing import PROFILE_GRID, speed_profile

    model = tiny_model("hyperbolic", 2)
    Y = model.predict(model.latent)[0].numpy()
    grid, rows, o = np.linspace(0, 1, PROFILE_GRID), [], 0
    for T in model.lengths:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Y[o:o + T], axis=0), axis=1))])
        rows.append(np.interp(grid, np.linspace(0, 1, T), s / s[-1]))
        o += T
    sigma = speed_profile(model).numpy()
    np.testing.assert_allclose(sigma, np.mean(rows, 0), atol=1e-12)
    assert sigma[0] == 0.0 and sigma[-1] == pytest.approx(1.0) and bool((np.diff(sigma) >= -1e-15).all())


@pytest.mark.parametrize("method", ["pullback", "geodesic"])
def test_retiming_keeps_the_path_and_its_ends(method):
    """Every retimed point lies on the raw path (on one of its geodesic segments: the distances through it add
    up), the ends are the raw ends, and 'raw' keeps the method's points."""
    model = tiny_model("hyperbolic", 2)
    kw = {"iterations": 20} if method == "pullback" else {}
    motion = model.generate(method, "Ri", goal="PS", steps=20, **kw)
    raw, M = motion.latent_raw, model.manifold
    for x in motion.latent:
        excess = [float(M.pointwise_dist(raw[i], x) + M.pointwise_dist(x, raw[i + 1]) - M.pointwise_dist(raw[i], raw[i + 1]))
                  for i in range(raw.shape[0] - 1)]
        assert min(excess) < 1e-9
    assert torch.equal(motion.latent[0], raw[0]) and torch.equal(motion.latent[-1], raw[-1])
    plain = model.generate(method, "Ri", goal="PS", steps=20, timing="raw", **kw)
    assert plain.latent_raw is None and torch.allclose(plain.latent, raw, atol=1e-12)
    with pytest.raises(GPHDMError, match="unknown timing"):
        model.generate(method, "Ri", goal="PS", steps=20, timing="slow")


def test_a_timed_motion_file_keeps_its_time(tmp_path):
    model = tiny_model("hyperbolic", 2)
    motion = model.generate("geodesic", "Ri", goal="PS", steps=9)
    for suffix in (".csv", ".npz"):
        back = Motion.load(motion.save(tmp_path / f"m{suffix}"))
        torch.testing.assert_close(back.time, motion.time)
        torch.testing.assert_close(back.mean, motion.mean)
        assert back.info["timing"] == "data"


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_dynamics_curvature_of_a_path_is_gauss_newton_of_the_step_residuals(geometry):
    """J_r' diag(1/var) J_r against the residuals' full Jacobian by torch.autograd.functional.jacobian (not the
    banded backward passes the function uses), at a path off the geodesic."""
    from gphdm.generation.conditional import dynamics_curvature_of_path
    from gphdm.models.dynamics import local_steps

    m = tiny_model(geometry, 2)
    M = m.manifold
    X = m.generate("geodesic", m.end_nodes[0], goal=m.end_nodes[3], steps=7, timing="raw").latent
    X = M.exp(X, M.from_local(X, 0.05 * torch.randn(7, 2, dtype=torch.float64)))
    V = M.basis(X)

    def residuals(u):
        P = M.exp(X, torch.einsum("tad,td->ta", V, u.reshape(7, 2)))
        mean, _ = m.dynamics_step(P[:-1], differentiable=True)
        return (local_steps(M, P[:-1], P[1:]) - mean).reshape(-1)

    J = torch.autograd.functional.jacobian(residuals, torch.zeros(14, dtype=torch.float64))
    var = m.dynamics_step(X[:-1])[1].reshape(-1)
    expected = J.T @ (J / var[:, None])
    got = dynamics_curvature_of_path(m, X)
    assert torch.allclose(got, expected, rtol=1e-9, atol=1e-9 * float(expected.abs().max()))


def _floor_noise_copy(model):
    """A copy of ``model`` with its dynamics noise at its floor (1e-4 of the steps' variance at
    initialization), the regime of the continuation in :func:`gphdm.generation.conditional.conditional_path`."""
    import copy

    m = copy.deepcopy(model)
    with torch.no_grad():
        m.dynamics_noise.raw.fill_(math.log(1e-14))
    m.invalidate()
    return m


def _exact_step_covariances(m, Xin):
    """The steps' joint conditional covariance at Xin [T, A], one [T, T] per latent dimension, noise included, by
    a dense solve against the training steps' kernel matrix (not the model's posterior, factors or reduction)."""
    X = m.latent
    S = X[m.step_src]
    noise = m.noise_x.detach()
    K, kx, kss = m.kernel_x(S).detach(), m.kernel_x(Xin, S).detach(), m.kernel_x(Xin).detach()
    eye_s, eye_t = torch.eye(S.shape[0], dtype=X.dtype), torch.eye(Xin.shape[0], dtype=X.dtype)
    return [kss - kx @ torch.linalg.solve(K + noise[d] * eye_s, kx.T) + noise[d] * eye_t for d in range(noise.shape[0])]


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
@pytest.mark.parametrize("floor", [False, True])
def test_dynamics_gauss_newton_is_j_sigma_inverse_j_with_the_joint_covariance(geometry, floor):
    """sum_d J_d' Sigma_d^-1 J_d against the residuals' full Jacobian by torch.autograd.functional.jacobian and
    the steps' joint covariance by a dense solve, at a path off the geodesic; with the noise at its floor it is
    far from the per-step-variance curvature (the steps' correlation matters there)."""
    from gphdm.generation.conditional import dynamics_curvature_of_path, dynamics_gauss_newton
    from gphdm.models.dynamics import local_steps

    m = tiny_model(geometry, 2)
    m = _floor_noise_copy(m) if floor else m
    M = m.manifold
    X = m.generate("geodesic", m.end_nodes[0], goal=m.end_nodes[3], steps=7, timing="raw").latent
    X = M.exp(X, M.from_local(X, 0.05 * torch.randn(7, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1))))
    V = M.basis(X)

    def residuals(u):
        P = M.exp(X, torch.einsum("tad,td->ta", V, u.reshape(7, 2)))
        mean, _ = m.dynamics_step(P[:-1], differentiable=True)
        return local_steps(M, P[:-1], P[1:]) - mean  # [6, 2]

    J = torch.autograd.functional.jacobian(residuals, torch.zeros(14, dtype=torch.float64))  # [6, 2, 14]
    expected = sum(J[:, d].T @ torch.linalg.solve(S, J[:, d]) for d, S in enumerate(_exact_step_covariances(m, X[:-1])))
    got = dynamics_gauss_newton(m, X)
    assert torch.allclose(got, expected, rtol=1e-7, atol=1e-7 * float(expected.abs().max()))
    per_step = dynamics_curvature_of_path(m, X)
    gap = float(((per_step - got).abs().max() / got.abs().max()).detach())
    assert gap > (1e-2 if floor else 0.0), gap


@pytest.mark.parametrize("factor", [None, 3.0])
def test_continuation_noises_step_down_from_the_steps_variance_to_the_models_noise(factor):
    """The stages' noises: the training steps' variance first (per dimension), each next ``factor`` smaller (10 by
    default), never below the model's noise, the last still above ``factor`` x the noise in some dimension; none
    for a model whose noise is within that of the steps' variance; a factor of at most 1 refused."""
    from gphdm.generation.conditional import CONTINUATION_FACTOR, continuation_noises
    from gphdm.models.dynamics import local_steps

    m = _floor_noise_copy(tiny_model("hyperbolic", 2))
    F = CONTINUATION_FACTOR if factor is None else factor
    X = m.latent
    v = local_steps(m.manifold, X[m.step_src], X[m.step_dst]).var(0)
    noise = m.noise_x.detach()
    stages = continuation_noises(m) if factor is None else continuation_noises(m, factor)
    assert len(stages) == math.ceil(math.log(float((v / noise).max())) / math.log(F) - 1 - 1e-12), (stages, v / noise)
    torch.testing.assert_close(stages[0], torch.maximum(v, noise))
    for a, b in zip(stages, stages[1:]):
        torch.testing.assert_close(b, torch.maximum(a / F, noise))
    assert bool((stages[-1] > F * noise).any())
    assert bool((stages[-1] / F <= F * noise).all())
    soft = _floor_noise_copy(tiny_model("hyperbolic", 2))
    with torch.no_grad():
        soft.dynamics_noise.raw.fill_(float(torch.log(v.max() * 2 / F)))
    soft.invalidate()
    assert continuation_noises(soft, F) == []
    with pytest.raises(GPHDMError, match="continuation factor must be above 1"):
        continuation_noises(m, 1.0)


def test_dynamics_posterior_with_the_models_noise_is_the_models():
    """The continuation's posterior built with the model's own noise predicts what the model's does."""
    from gphdm.generation.conditional import dynamics_posterior_with_noise

    m = tiny_model("hyperbolic", 2)
    own = m.dynamics_posterior()
    post, _ = dynamics_posterior_with_noise(m, own, m.noise_x.detach())
    x = m.latent[::7]
    torch.testing.assert_close(post.mean(x), own.mean(x), rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(post.variance(x), own.variance(x), rtol=1e-8, atol=1e-14)


def test_conditional_continuation_is_recorded_and_ends_at_the_models_objective():
    """On a model with its dynamics noise at the floor the path is optimized in stages whose noises fall to the
    model's own; the record lists each stage, the iterations add up, ``converged`` and the stop are the last
    stage's, and the objective returned is the model's (at the model's noise). Off, one stage."""
    from gphdm.generation.conditional import conditional_objective, conditional_path, continuation_noises

    m = _floor_noise_copy(tiny_model("hyperbolic", 2))
    a, b = m.end_nodes[0], m.end_nodes[3]
    s, g = class_point(m, a), class_point(m, b)
    X, info = conditional_path(m, s, g, steps=12, return_info=True)
    stages = info["stages"]
    assert len(stages) == len(continuation_noises(m)) + 1 >= 3, stages
    assert stages[-1]["noise"] == pytest.approx(m.noise_x.detach().tolist(), rel=1e-12)
    assert all(max(p["noise"]) > max(q["noise"]) for p, q in zip(stages, stages[1:])), stages
    assert info["iterations"] == sum(st["iterations"] for st in stages)
    assert info["converged"] == stages[-1]["converged"] and info["stop_reason"] == stages[-1]["stop_reason"]
    assert "stage(s) with the dynamics noise raised" in info["continuation"]
    assert info["objective"] == pytest.approx(float(conditional_objective(m, X).detach()), rel=1e-12)
    _, off = conditional_path(m, s, g, steps=12, return_info=True, continuation=False)
    assert len(off["stages"]) == 1 and off["continuation"] == "none (off)"
    _, finer = conditional_path(m, s, g, steps=12, return_info=True, continuation=3.0, iterations=5)
    assert len(finer["stages"]) == len(continuation_noises(m, 3.0)) + 1 > len(stages), finer["stages"]
    assert "down by 3 per stage" in finer["continuation"]
    _, short = conditional_path(m, s, g, steps=12, return_info=True, iterations=3)
    assert all(st["iterations"] <= 3 for st in short["stages"]) and len(short["stages"]) == len(stages), short["stages"]
    assert short["converged"] is False and short["stages"][-1]["stop_reason"].startswith("max_iterations 3"), short


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_off_data_counts_the_points_where_the_dynamics_gp_is_near_its_prior(geometry):
    """gphdm.generation.conditional.off_data against an independent computation: the dynamics GP's posterior
    variance by a dense solve against the training steps' kernel matrix (one per latent dimension, its own noise),
    the distance to the nearest training latent from the Lorentz inner product (arccosh) or the Euclidean norm.
    Training latents are on the data; points moved 0.01 off them too; points moved 8 away (several of the
    dynamics kernel's lengthscales) are off it."""
    from gphdm.generation.conditional import OFF_DATA_VARIANCE, off_data

    m = tiny_model(geometry, 2)
    M = m.manifold
    lat = m.latent.detach()
    g = torch.Generator().manual_seed(5)
    base = lat[::23][:6]
    dirs = torch.randn(base.shape[0], 2, generator=g, dtype=torch.float64)
    dirs = dirs / dirs.norm(dim=1, keepdim=True)
    near = M.exp(base, M.from_local(base, 0.01 * dirs))
    far = M.exp(base[:3], M.from_local(base[:3], 8.0 * dirs[:3]))
    X = torch.cat([base, near, far])
    got = off_data(m, X)

    Xin = lat[m.step_src]
    with torch.no_grad():
        K, k, kxx = m.kernel_x(Xin, Xin), m.kernel_x(X, Xin), m.kernel_x(X, X).diagonal()
        noise = m.noise_x.detach()
        var = torch.stack([kxx - (k * torch.linalg.solve(K + float(n) * torch.eye(K.shape[0], dtype=K.dtype), k.T).T).sum(1)
                           for n in noise], -1)
    expected_off = (var > OFF_DATA_VARIANCE * kxx[:, None]).any(-1)
    assert not bool(expected_off[:12].any()) and bool(expected_off[12:].all()), var / kxx[:, None]
    if geometry == "hyperbolic":
        inner = -X[:, None, 0] * lat[None, :, 0] + (X[:, None, 1:] * lat[None, :, 1:]).sum(-1)
        dist = torch.arccosh((-inner).clamp_min(1.0))
    else:
        dist = (X[:, None, :] - lat[None, :, :]).norm(dim=-1)
    assert got["off_data_points"] == int(expected_off.sum()) == 3, got
    assert got["farthest_from_data"] == pytest.approx(float(dist.min(1).values.max()), rel=1e-6, abs=1e-9), got
    assert got["farthest_from_data"] > 4.0, got


def test_conditional_dynamics_noise_sets_the_objectives_noise_and_says_so():
    """dynamics_noise=f puts max(f v_d, sigma_d^2) (v_d the training steps' variance) in the objective: the info
    names it, the objective returned is conditional_objective under a posterior with that noise (and not the
    model's), the continuation runs down to it (none at f = 1, within 10x of the steps' variance), and "model" is
    the default. Bad values are GPHDMErrors naming the argument."""
    from gphdm.generation.conditional import (conditional_objective, conditional_path, continuation_noises,
                                              dynamics_posterior_with_noise, training_steps_variance)

    m = _floor_noise_copy(tiny_model("hyperbolic", 2))
    s, g = class_point(m, m.end_nodes[0]), class_point(m, m.end_nodes[3])
    own = m.dynamics_posterior()
    v, sigma = training_steps_variance(own), own.noise.detach()
    X_model, i_model = conditional_path(m, s, g, steps=10, iterations=40, return_info=True)
    _, i_default = conditional_path(m, s, g, steps=10, iterations=40, return_info=True, dynamics_noise="model")
    assert i_model["dynamics_noise_from"] == "the model's fitted noise" and i_model == i_default
    assert i_model["dynamics_noise"] == pytest.approx(sigma.tolist(), rel=1e-12)
    for f in (1.0, 0.01):
        X, info = conditional_path(m, s, g, steps=10, iterations=40, return_info=True, dynamics_noise=f)
        noise = torch.maximum(f * v, sigma)
        assert info["dynamics_noise"] == pytest.approx(noise.tolist(), rel=1e-12)
        assert info["dynamics_noise_from"] == f"the training steps' variance x {f:g}"
        assert len(info["stages"]) == len(continuation_noises(m, noise=noise)) + 1
        assert info["stages"][-1]["noise"] == pytest.approx(noise.tolist(), rel=1e-12)
        post, _ = dynamics_posterior_with_noise(m, own, noise)
        assert info["objective"] == pytest.approx(float(conditional_objective(m, X, dynamics_posterior=post).detach()),
                                                  rel=1e-12)
        assert info["objective"] != pytest.approx(float(conditional_objective(m, X).detach()), rel=1e-6)
    assert len(conditional_path(m, s, g, steps=10, iterations=5, return_info=True, dynamics_noise=1.0)[1]["stages"]) == 1
    for bad in ("steps", 0, -1.0, float("nan"), True):
        with pytest.raises(GPHDMError, match="dynamics_noise"):
            conditional_path(m, s, g, steps=10, iterations=5, dynamics_noise=bad)


def test_conditional_info_says_how_much_of_the_path_is_off_the_data():
    """The conditional path's info carries off_data's figures for the path it returns (also for the starting
    path returned with iterations=0)."""
    from gphdm.generation.conditional import conditional_path, off_data

    m = tiny_model("hyperbolic", 2)
    s, g = class_point(m, m.end_nodes[0]), class_point(m, m.end_nodes[3])
    for iterations in (0, 30):
        X, info = conditional_path(m, s, g, steps=10, iterations=iterations, return_info=True)
        assert {k: info[k] for k in ("off_data_points", "farthest_from_data")} == off_data(m, X), info


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_chart_jacobians_match_finite_differences(geometry):
    """d w / d u' of w = V_x^T G Log_x(Exp_b(V_b u')) at u' = u, against central differences of that map
    (no autograd), for points moved well away from their base (where it is not the identity) and at the
    base itself (where it is)."""
    from gphdm.generation._path_optimizer import chart_jacobians

    M = tiny_model(geometry, 2).manifold
    g = torch.Generator().manual_seed(3)
    B = M.exp(M.origin(4, dtype=torch.float64), M.from_local(M.origin(4, dtype=torch.float64),
                                                               torch.randn(4, 2, generator=g, dtype=torch.float64)))
    V = M.basis(B)
    u = 0.8 * torch.randn(4, 2, generator=g, dtype=torch.float64)
    X = M.exp(B, torch.einsum("fad,fd->fa", V, u))

    def w(v):
        return M.to_local(X, M.log(X, M.exp(B, torch.einsum("fad,fd->fa", V, v))))

    h = 1e-6
    expected = torch.stack([(w(u + h * e) - w(u - h * e)) / (2 * h)
                            for e in torch.eye(2, dtype=torch.float64).expand(4, 2, 2).unbind(1)], -1)
    got = chart_jacobians(M, B, V, u)
    assert torch.allclose(got, expected, atol=1e-7), (got, expected)
    if geometry == "hyperbolic":
        assert float((expected - torch.eye(2, dtype=torch.float64)).abs().max()) > 0.05  # not the identity here
    torch.testing.assert_close(chart_jacobians(M, B, V, torch.zeros(4, 2, dtype=torch.float64)),
                               torch.eye(2, dtype=torch.float64).expand(4, 2, 2), atol=1e-12, rtol=0)


def test_observation_curvature_blocks_are_the_hessian_diagonal_blocks():
    """The blocks by colored forward differences against the Hessian of the observation term by central
    differences of its gradient, one point and one direction at a time (its exact diagonal blocks, up to
    the differences' error), projected onto the PSD cone the same way; at a path off the geodesic."""
    from gphdm.generation.conditional import observation_curvature_blocks, observation_log_prob

    m = tiny_model("hyperbolic", 2)
    M = m.manifold
    X = m.generate("geodesic", m.end_nodes[0], goal=m.end_nodes[3], steps=9, timing="raw").latent
    X = M.exp(X, M.from_local(X, 0.05 * torch.randn(9, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)))
    free = torch.arange(1, 8)
    V = M.basis(X[free])

    def grad(delta):
        d = delta.clone().requires_grad_(True)
        P = X.index_put((free,), M.exp(X[free], torch.einsum("fad,fd->fa", V, d)))
        return torch.autograd.grad(-observation_log_prob(m, P), [d])[0]

    h = 1e-5
    exact = torch.zeros(7, 2, 2, dtype=torch.float64)
    for i in range(7):
        for d in range(2):
            e = torch.zeros(7, 2, dtype=torch.float64)
            e[i, d] = h
            exact[i, :, d] = ((grad(e) - grad(-e)) / (2 * h))[i]
    exact = 0.5 * (exact + exact.transpose(1, 2))
    w, Q = torch.linalg.eigh(exact)
    expected = Q @ torch.diag_embed(w.clamp_min(0)) @ Q.transpose(1, 2)
    got = observation_curvature_blocks(m, X, free)
    scale = float(expected.abs().max())
    assert scale > 0
    assert float((got - expected).abs().max()) <= 0.05 * scale, (got, expected)
    assert bool((torch.linalg.eigvalsh(got) >= -1e-9 * scale).all())


@pytest.fixture(scope="module")
def small_reversed_gphdm():
    """A 2-D GPHDM on 12 motions of hand_grasps(per_grasp=1, reverse=True), 150 iterations (about 8 s)."""
    m = gphdm.GPHDM(2)
    m.fit(gphdm.datasets.hand_grasps(per_grasp=1, reverse=True).subset(range(12)), max_iterations=150, seed=0,
          progress=False)
    return m


def test_conditional_converges_by_its_rule_and_says_how(small_reversed_gphdm):
    """A 30-point conditional path between two grasps of a small model (its dynamics noise at the floor, so the
    path runs through the noise continuation's stages) converges with the default budget, each stage by its
    rule; its record says from which iteration the last stage's preconditioner had the observation term's
    curvature; and it reaches the optimum that the path without the continuation reaches on this model (there
    in 37 iterations against 241 in all: the continuation's price where it is not needed)."""
    mo = small_reversed_gphdm.generate("conditional", "La", goal="Qu", steps=30)
    info = mo.info
    assert info["converged"] and info["stop_reason"].startswith("converged"), info
    assert len(info["stages"]) >= 3 and all(st["converged"] for st in info["stages"]), info["stages"]
    assert info["iterations"] < 400, info
    first_of_last = info["iterations"] - info["stages"][-1]["iterations"]
    assert isinstance(info["observation_curvature_from"], int), info
    assert first_of_last <= info["observation_curvature_from"] <= info["iterations"], info
    assert "observation term's diagonal blocks" in info["preconditioner"], info
    direct = small_reversed_gphdm.generate("conditional", "La", goal="Qu", steps=30, continuation=False).info
    # converged by the rule or at the objective's precision floor (a fresh VM's rounding took the second route:
    # the last iteration changed it by 4e-13, relative): either is the optimizer's own "converged"
    assert direct["converged"] and direct["stop_reason"].startswith("converged"), direct
    assert info["objective"] == pytest.approx(direct["objective"], rel=1e-6), (info["objective"], direct["objective"])
