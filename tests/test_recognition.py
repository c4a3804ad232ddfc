"""New motions in a trained model (gphdm.recognition): embedding, recognition from the first frames, completion,
and their command-line forms.

The models: a 2-D GPHDM trained to convergence (fit()'s own rule) and a 2-D GPHLVM (fit()'s default cap,
where it ends unconverged; it serves the code paths without dynamics) on the first motion of six grasps of
the built-in data; the second motion of each grasp is never seen in training.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import gphdm
from gphdm.cli.main import main
from gphdm.datasets import hand_grasps, save
from gphdm.errors import GPHDMError
from gphdm.recognition.embedding import embedding_objective

pytestmark = pytest.mark.slow  # the module trains its models to convergence (about a minute)

CLASSES = ["La", "ET", "PE", "St", "MW", "Ri"]


@pytest.fixture(scope="module")
def data():
    ds = hand_grasps()
    first = [ds.end_nodes.index(c) for c in CLASSES]
    second = [len(ds.end_nodes) - 1 - ds.end_nodes[::-1].index(c) for c in CLASSES]
    return ds, ds.subset(first), second


@pytest.fixture(scope="module")
def models(data):
    _, train, _ = data
    out = {}
    for name, dynamics in (("GPHDM", True), ("GPHLVM", False)):
        m = gphdm.GPHDM(2, dynamics=dynamics)
        m.fit(train, seed=0, progress=False, threads=1)  # one thread: the same fit on every machine
        # the GPHDM converges (372 iterations); the GPHLVM, used only for the no-dynamics paths, ends at the cap
        assert m.fit_info["converged"] or not dynamics, m.fit_info["stop_reason"]
        out[name] = m
    return out


def _moved(model, X, scale, seed=0, smooth=False):
    """X moved along random local directions: the same shift for every point (smooth) or one per point."""
    g = torch.Generator().manual_seed(seed)
    n = 1 if smooth else X.shape[0]
    u = torch.randn(n, model.latent_dim, generator=g, dtype=torch.float64).expand(X.shape[0], -1)
    u = scale * u / u.norm(dim=1, keepdim=True)
    return model.manifold.exp(X, torch.einsum("tad,td->ta", model.manifold.basis(X), u))


# ---------------------------------------------------------------------------------------- the objective
@pytest.mark.parametrize("name,noise", [("GPHDM", None), ("GPHDM", "model"), ("GPHDM", 0.3), ("GPHLVM", None)])
def test_embedding_objective_matches_an_independent_computation_for_two_frames(models, data, name, noise):
    """beta1 log p(Y*|X*) + beta2 log p(X*|X) at two frames, from the model's kernels and training data by
    dense solves: the joint predictive density by hand (mean and covariance from the GP formulas), the
    dynamics step's density from the dynamics GP conditioned on the training steps with the new-motion noise
    (default: the training steps' variance per latent dimension; "model": the fitted noise; 0.3: that
    fraction of the steps' variance), the first point's N_H(mu0, I) from the wrapped normal."""
    from gphdm.distributions import standard_wrapped_log_prob
    from gphdm.models.dynamics import local_steps
    from gphdm.recognition.embedding import EMBED_STEP_NOISE

    m = models[name]
    ds, _, second = data
    Y = ds.trajectories[second[2]][:2]
    X = m.latents[2][[5, 9]]
    Yc = Y - m.y_mean
    # likelihood by hand: K, k*, k** from the kernel, solved densely
    Xt = m.latent.detach()
    K = m.kernel_y(Xt).detach() + m.noise_y.detach() * torch.eye(Xt.shape[0], dtype=torch.float64)
    ks = m.kernel_y(X, Xt).detach()
    mean = ks @ torch.linalg.solve(K, m.Y)
    cov = m.kernel_y(X).detach() - ks @ torch.linalg.solve(K, ks.T) + m.noise_y.detach() * torch.eye(2, dtype=torch.float64)
    mvn = torch.distributions.MultivariateNormal(torch.zeros(2, dtype=torch.float64), covariance_matrix=cov)
    loglik = sum(float(mvn.log_prob(Yc[:, j] - mean[:, j])) for j in range(Y.shape[1]))
    if m.dynamics:
        X_in, X_out = Xt[m.step_src], Xt[m.step_dst]
        targets = local_steps(m.manifold, X_in, X_out)  # the training steps
        fitted = m.noise_x.detach()
        fraction = EMBED_STEP_NOISE if noise is None else noise
        s2 = fitted if noise == "model" else torch.maximum(fitted, fraction * targets.var(0))
        Kx, kx = m.kernel_x(X_in).detach(), m.kernel_x(X[:1], X_in).detach()
        step = local_steps(m.manifold, X[:1], X[1:])[0]
        lp = 0.0
        for d in range(m.latent_dim):
            A = Kx + s2[d] * torch.eye(X_in.shape[0], dtype=torch.float64)
            smean = float(kx @ torch.linalg.solve(A, targets[:, d]))
            svar = float(m.kernel_x(X[:1]).detach() - kx @ torch.linalg.solve(A, kx.T)) + float(s2[d])
            lp += -0.5 * (float(step[d]) - smean) ** 2 / svar - 0.5 * math.log(2 * math.pi * svar)
        r = float(step.norm())
        prior = float(standard_wrapped_log_prob(m.manifold, X[0])) + lp + (m.latent_dim - 1) * math.log(r / math.sinh(r))
        beta2, kwargs = 0.37, {"dynamics_weight": 0.37, "dynamics_noise": noise}
    else:
        prior = float(standard_wrapped_log_prob(m.manifold, X).sum())
        beta2, kwargs = m.resolved_dynamics_weight, {}
    expected = m.config["likelihood_weight"] * loglik + beta2 * prior
    with torch.no_grad():
        got = float(embedding_objective(m, X, Yc, list(range(Y.shape[1])), **kwargs))
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-8)


def test_the_embedding_prior_records_its_noise_and_refuses_what_a_model_cannot_use(models, data):
    """info names the new-motion noise and where it came from; the cached posterior follows the model's own
    (a new fraction, the same model); a dynamics weight or noise for a model without dynamics, and an unknown
    noise word, are refused with a message that names them."""
    from gphdm.recognition.embedding import embedding_prior

    m = models["GPHDM"]
    _, train, _ = data
    steps_var = m.dynamics_posterior().targets.var(0)
    emb = m.embed(train.trajectories[0][:8], uncertainty=False)
    assert emb.info["dynamics_noise"] == pytest.approx(torch.maximum(m.noise_x.detach(), steps_var).tolist(), rel=1e-12)
    assert emb.info["dynamics_noise_from"] == "the training steps' variance x 1"
    a, b = embedding_prior(m, dynamics_noise=0.5), embedding_prior(m, dynamics_noise=0.25)
    assert torch.allclose(a.noise, 2 * b.noise) and a.dynamics is not b.dynamics
    assert embedding_prior(m, dynamics_noise="model").dynamics is m.dynamics_posterior()
    for kwargs, needle in (({"dynamics_noise": "fitted"}, "dynamics_noise must be"),
                           ({"dynamics_noise": -1.0}, "dynamics_noise")):
        with pytest.raises(GPHDMError, match=needle):
            m.embed(train.trajectories[0][:4], **kwargs)
    for kwargs in ({"dynamics_weight": 1.0}, {"dynamics_noise": 1.0}):
        with pytest.raises(GPHDMError, match=f"{next(iter(kwargs))} is for a model with a dynamics prior"):
            models["GPHLVM"].embed(train.trajectories[0][:4], **kwargs)


# ---------------------------------------------------------------------------------------- embedding
@pytest.mark.parametrize("how", ["automatic", "moved"])
@pytest.mark.parametrize("weight", ["model", "default"])
def test_embedding_a_training_motion_returns_its_fitted_latents(models, data, how, weight):
    """The MAP of a training motion, from the automatic start and from a start moved away (every point
    shifted 0.2 the same way, then, with the embedding's default prior, each by 0.05 at random), comes back
    to the fitted latents. Under the model's own dynamics weight and noise, under which they were fitted,
    every point to within 2e-3 (measured 1.7e-4). Under the embedding's default prior for a new motion (weight
    1, the noise at the training steps' variance: EMBED_STEP_NOISE) the MAP is another objective's: the median
    point within 5e-3 (measured 0.9-2.6e-3 on the six training motions), every point within 4 of the model's
    median steps (measured up to 2 of them on the machines of 2026-12-20, at the first frame: every motion
    starts at the rest pose, where the mapping GP cannot tell the motions' first points apart and the weak
    prior does not pin them; 3.3 on a fresh VM on 2026-12-24 from the moved start, at the fifth-last frame,
    where the motion comes to rest at its grasp and the same holds, the median there 2.8e-3; the start is 0.2,
    4.2 median steps, away). Under
    the model's weight the sharp dynamics prior makes the per-point noise start converge slowly (500
    iterations were not enough in a two-thread run), so that start is the shift alone."""
    m = models["GPHDM"]
    M = m.manifold
    _, train, _ = data
    X = m.latents[0]
    shifted = _moved(m, X, 0.2, smooth=True)
    init = None if how == "automatic" else shifted if weight == "model" else _moved(m, shifted, 0.05, seed=1)
    if init is not None:
        assert float(M.pointwise_dist(init, X).min()) > 0.1
    own = {"dynamics_weight": m.resolved_dynamics_weight, "dynamics_noise": "model"}
    emb = m.embed(train.trajectories[0], init=init, uncertainty=False, **(own if weight == "model" else {}))
    assert emb.info["converged"], emb.info["stop_reason"]
    off = M.pointwise_dist(emb.latent, X)
    if weight == "model":
        assert float(off.max()) < 2e-3
    else:
        step = float(M.pointwise_dist(m.latent[m.step_src], m.latent[m.step_dst]).median())
        assert float(off.median()) < 5e-3 and float(off.max()) < 4 * step, (off, step)
    assert m.recognize(train.trajectories[0]).predicted == train.end_nodes[0]


def test_an_embedding_of_a_motion_unlike_the_training_ones_stays_in_its_domain_and_says_so(models, data):
    """A training motion reversed with noise of 1x its joints' spread, embedded under the model's fitted dynamics
    noise at the weight 0.1 (the embedding's default before the new-motion noise): the objective rises away
    from the training latents (measured: unbounded, the last points went 9.8 from the origin, with 3x the noise
    26.1, where float64 Lorentz coordinates have lost every digit); bounded, every point is finite, within the
    radius limit, and those at it are counted. Under the default new-motion prior the same motion stays inside
    (measured 7.2 from the origin, the limit 8.3)."""
    from gphdm.recognition.embedding import EMBED_RADIUS_MARGIN, embedding_radius

    m = models["GPHDM"]
    ds, _, _ = data
    Y = ds.trajectories[0].numpy()
    noisy = Y[::-1].copy() + np.random.default_rng(0).standard_normal(Y.shape) * Y.std(0)
    emb = m.embed(noisy[:25], uncertainty=False, dynamics_noise="model", dynamics_weight=0.1)
    M = m.manifold
    far = M.pointwise_dist(emb.latent, M.origin(25, dtype=torch.float64))
    limit = embedding_radius(m)
    default = m.embed(noisy[:25], uncertainty=False)
    assert default.info["points_at_radius_limit"] == 0
    assert limit == pytest.approx(float(M.pointwise_dist(m.latent, M.origin(m.n_points, dtype=torch.float64)).max())
                                  + EMBED_RADIUS_MARGIN)
    assert torch.isfinite(emb.latent).all() and float(far.max()) <= limit
    assert emb.info["radius_limit"] == limit
    assert emb.info["points_at_radius_limit"] == int((far > 0.99 * limit).sum()) > 0
    assert float(M.constraint_violation(emb.latent).max()) < 1e-6


def test_embedding_with_half_the_joints_observed_lands_near_the_fitted_latents_and_predicts_the_rest(models, data):
    """Every other joint observed, under the model's own dynamics weight and noise (those its latents were
    fitted under), from a start shifted 0.2: the MAP within 5e-3 of the fitted latents, the hidden joints
    predicted to under 1 degree RMS."""
    m = models["GPHDM"]
    _, train, _ = data
    names = list(m.dataset.joint_names)
    observed = names[::2]
    X = m.latents[3]
    init = _moved(m, X, 0.2, smooth=True)
    emb = m.embed(train.trajectories[3], observed=observed, init=init, uncertainty=False,
                  dynamics_weight=m.resolved_dynamics_weight, dynamics_noise="model")
    assert emb.observed == observed
    assert float(m.manifold.pointwise_dist(emb.latent, X).max()) < 5e-3
    # the unobserved joints are predicted: close to the recorded ones (RMS under 1 degree)
    hidden = [j for j in range(len(names)) if names[j] not in observed]
    err = (emb.mean[:, hidden] - train.trajectories[3][:, hidden]).pow(2).mean().sqrt()
    assert math.degrees(float(err)) < 1.0


def test_embedding_columns_by_name_and_missing_joints_name_them(models, data):
    m = models["GPHDM"]
    _, train, _ = data
    names = list(m.dataset.joint_names)
    Y = train.trajectories[1][:6].numpy()
    shuffled = {names[j]: Y[:, j] for j in reversed(range(len(names)))}
    a = m.embed(Y, uncertainty=False)
    b = m.embed(shuffled, uncertainty=False)
    assert torch.allclose(a.latent, b.latent, atol=1e-12)
    other = {f"elbow{j}": Y[:, j] for j in range(3)} | {n: Y[:, j] for j, n in enumerate(names[3:], start=3)}
    with pytest.raises(GPHDMError) as exc:
        m.embed(other)
    msg = str(exc.value)
    assert "\n" not in msg and all(n in msg for n in names[:3]) and names[3] not in msg.split("(it has")[0]
    with pytest.raises(GPHDMError, match="columns"):
        m.embed(Y[:, :5])
    with pytest.raises(GPHDMError, match="unknown joint"):
        m.embed(Y, observed=["nope"])
    bad = Y.copy()
    bad[2, 4] = np.nan
    with pytest.raises(GPHDMError, match=f"frame 2 joint {names[4]}"):
        m.embed(bad)


def test_laplace_std_matches_second_differences_of_the_objective(models, data):
    """The Laplace covariance (central differences of the exact gradient) against the inverse of a Hessian
    from second differences of the objective's values alone, on a 3-frame embedding."""
    m = models["GPHDM"]
    ds, _, second = data
    Y = ds.trajectories[second[0]][:3]
    emb = m.embed(Y)
    X = emb.latent
    Yc = (Y - m.y_mean)
    V = m.manifold.basis(X)
    n = 3 * m.latent_dim

    def f(u):
        with torch.no_grad():
            P = m.manifold.exp(X, torch.einsum("tad,td->ta", V, u.reshape(3, -1)))
            return -float(embedding_objective(m, P, Yc, list(range(Y.shape[1]))))

    h = 1e-4
    H = np.zeros((n, n))
    E = torch.eye(n, dtype=torch.float64) * h
    for i in range(n):
        for j in range(n):
            H[i, j] = (f(E[i] + E[j]) - f(E[i] - E[j]) - f(-E[i] + E[j]) + f(-E[i] - E[j])) / (4 * h * h)
    cov = np.linalg.inv(0.5 * (H + H.T))
    assert emb.info["hessian_clamped"] == 0
    np.testing.assert_allclose(emb.std.reshape(-1).numpy(), np.sqrt(np.diag(cov)), rtol=1e-3)


# ---------------------------------------------------------------------------------------- recognition
@pytest.mark.parametrize("rule", ["flow", "forecast"])
@pytest.mark.parametrize("name", ["GPHDM", "GPHLVM"])
def test_recognition_probabilities_sum_to_one_and_change_with_the_prefix(models, data, name, rule):
    m = models[name]
    ds, _, second = data
    Y = ds.trajectories[second[0]]
    few, whole = m.recognize(Y[:4], rule=rule), m.recognize(Y, rule=rule)
    for rec in (few, whole):
        assert rec.info["rule"] == rule
        assert set(rec.probabilities) == set(CLASSES)
        assert sum(rec.probabilities.values()) == pytest.approx(1.0, abs=1e-12)
        assert all(p >= 0 for p in rec.probabilities.values())
        assert rec.predicted == max(rec.probabilities, key=rec.probabilities.get)
    assert max(abs(few.probabilities[c] - whole.probabilities[c]) for c in CLASSES) > 0.05


@pytest.mark.parametrize("rule", ["flow", "forecast"])
def test_a_held_out_motion_is_recognized_from_all_its_frames_on_most_grasps(models, data, rule):
    """The second motion of each grasp (never trained on), whole: its class on at least 4 of the 6 grasps
    (measured 6 of 6 for the GPHDM by the flow rule, 5 of 6 by the forecast rule; chance is 1 of 6)."""
    m = models["GPHDM"]
    ds, _, second = data
    right = sum(m.recognize(ds.trajectories[i], rule=rule).predicted == ds.end_nodes[i] for i in second)
    assert right >= 4


@pytest.mark.parametrize("name", ["GPHDM", "GPHLVM"])
def test_flow_density_matches_wrapped_normals_at_each_training_latent(models, name):
    """log p(x | c) of the flow rule against an independent sum: one WrappedNormal(x^m_t, s^2 I) per training
    latent, evaluated at x and averaged in numpy, at a random point, one far out and one on a training latent."""
    from gphdm.distributions import WrappedNormal
    from gphdm.recognition.recognize import flow_log_density

    m = models[name]
    M, X = m.manifold, m.latent
    g = torch.Generator().manual_seed(3)
    u = torch.randn(m.latent_dim, generator=g, dtype=torch.float64)
    points = [M.exp(X[5], M.from_local(X[5], 0.3 * u)), M.exp(X[5], M.from_local(X[5], 4.0 * u / u.norm())), X[17]]
    steps = torch.cat([M.pointwise_dist(a[:-1], a[1:]) for a in torch.split(X, m.lengths)])
    s2 = float(steps.median()) ** 2  # the median distance between consecutive training latents
    for x in points:
        density, bandwidth, _ = flow_log_density(m, x)
        assert bandwidth == pytest.approx(s2, rel=1e-12)
        by_class = {}
        for c, Xm in zip(m.end_nodes, torch.split(X, m.lengths)):
            logs = np.array([float(WrappedNormal(M, xt, s2 * torch.eye(m.latent_dim, dtype=torch.float64)).log_prob(x))
                             for xt in Xm])
            by_class.setdefault(c, []).append(np.log(np.mean(np.exp(logs - logs.max()))) + logs.max())
        for c, v in by_class.items():
            v = np.array(v)
            assert density[c] == pytest.approx(np.log(np.mean(np.exp(v - v.max()))) + v.max(), rel=1e-10, abs=1e-10)


def test_classify_scores_the_embedding_it_is_given_and_refuses_an_unknown_rule(models, data):
    """classify() reads the caller's embedding: the same prefix's embedding with its last point moved onto the
    end of another class's training motion is recognized as that class by the flow rule (its density peaks
    on its training latents), and the forecast rule changes its answer too; an unknown rule is refused."""
    import dataclasses

    from gphdm.recognition import classify

    m = models["GPHDM"]
    ds, train, second = data
    Y = ds.trajectories[second[1]][:15]
    rec = m.recognize(Y, rule="forecast")
    flow = classify(m, rec.embedding)
    assert flow.info["rule"] == "flow" and flow.info["bandwidth"] > 0
    for i, c in enumerate(train.end_nodes):
        if c in (flow.predicted, rec.predicted):
            continue
        moved = dataclasses.replace(rec.embedding, latent=torch.cat([rec.embedding.latent[:-1], m.latents[i][-1:]]))
        assert classify(m, moved).predicted == c
        assert classify(m, moved, "forecast").probabilities != rec.probabilities
    with pytest.raises(GPHDMError, match="rule must be one of 'flow', 'forecast'"):
        m.recognize(Y, rule="nearest")


def test_complete_continues_from_the_prefix_to_its_recognized_class(models, data):
    m = models["GPHDM"]
    ds, _, second = data
    Y = ds.trajectories[second[3]]
    rec = m.recognize(Y[:20])
    motion = m.complete(Y[:20], recognition=rec)
    assert motion.info["recognized"] == rec.predicted and motion.info["prefix_frames"] == 20
    assert torch.allclose(motion.latent[0], rec.embedding.latent[-1])
    assert len(motion) <= rec.horizons[rec.predicted] + 1
    geo = m.complete(Y[:20], method="geodesic", recognition=rec, steps=7)
    assert len(geo) == 7 and torch.allclose(geo.latent[-1], m.class_point(rec.predicted), atol=1e-10)
    with pytest.raises(GPHDMError, match="dynamics"):
        models["GPHLVM"].complete(Y[:20])


# ---------------------------------------------------------------------------------------- alignment
def _all_warping_costs(a, b, open_end):
    """Every monotone warping path's cost by exhaustive recursion (an independent DTW), as (cost, match)."""
    import functools

    cost = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1))
    n, m = cost.shape

    @functools.lru_cache(maxsize=None)
    def best(i, j):  # the cheapest path from (0, 0) to (i, j) and its pairs
        if i == 0 and j == 0:
            return cost[0, 0], ((0, 0),)
        options = [best(i2, j2) for i2, j2 in ((i - 1, j), (i, j - 1), (i - 1, j - 1)) if i2 >= 0 and j2 >= 0]
        c, pairs = min(options, key=lambda o: o[0])
        return c + cost[i, j], pairs + ((i, j),)

    ends = range(m) if open_end else [m - 1]
    c, pairs = min((best(n - 1, j) for j in ends), key=lambda o: o[0])
    match = np.zeros(n, dtype=int)
    for i, j in pairs:
        match[i] = max(match[i], j)
    return c, match


@pytest.mark.parametrize("open_end", [True, False])
def test_dtw_matches_an_exhaustive_search_of_warping_paths(open_end):
    from gphdm.recognition.alignment import dtw

    rng = np.random.default_rng(3)
    for n, m in ((1, 1), (1, 4), (4, 1), (5, 7), (7, 5), (6, 6)):
        a, b = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
        cost, match = dtw(a, b, open_end=open_end)
        ref_cost, ref_match = _all_warping_costs(a, b, open_end)
        assert cost == pytest.approx(ref_cost, rel=1e-12)
        np.testing.assert_array_equal(match, ref_match)


# ---------------------------------------------------------------------------------------- kernels
def test_fixed_hyperparameters_gives_the_same_gram_matrices_and_notices_a_change(models):
    m = models["GPHDM"]
    k = m.kernel_y
    X = m.latent[:40]
    Z = _moved(m, m.latent[40:90], 0.5)
    with torch.no_grad():
        plain = k(X, Z).clone()
        with k.fixed_hyperparameters():
            first, again = k(X, Z).clone(), k(X, Z).clone()
            old = float(k.lengthscale)
            k.lengthscale = 1.3 * old
            changed = k(X, Z).clone()
            k.lengthscale = old
        fresh_changed = None
        k.lengthscale = 1.3 * old
        fresh_changed = k(X, Z).clone()
        k.lengthscale = old
    torch.testing.assert_close(first, plain, rtol=1e-10, atol=1e-14)
    assert torch.equal(first, again)
    torch.testing.assert_close(changed, fresh_changed, rtol=1e-10, atol=1e-14)


# ---------------------------------------------------------------------------------------- command line
@pytest.fixture(scope="module")
def files(models, data, tmp_path_factory):
    ds, _, second = data
    folder = tmp_path_factory.mktemp("recognition")
    model = folder / "model.pt"
    models["GPHDM"].save(model)
    save(ds.subset([second[1]]), folder / "held")
    other = folder / "other.csv"
    Y = ds.trajectories[second[1]].numpy()
    header = ["shoulder", "elbow"] + list(ds.joint_names[2:])
    other.write_text(",".join(header) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in Y) + "\n")
    return model, folder / "held" / "trajectory_0000.csv", other


def _one_error(err):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("gphdm: error: ") and "Traceback" not in err, lines
    return lines[0]


def test_cli_recognize_prints_the_top_classes_and_json(files, capsys):
    model, motion, _ = files
    assert main(["recognize", str(model), str(motion), "--fraction", "0.5", "--top", "3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "first" in out[0] and len([ln for ln in out if ln.startswith("  ") and "rule:" not in ln]) == 3
    assert "(rule: flow; kernel width" in out[-1]
    assert main(["recognize", str(model), str(motion), "--rule", "forecast", "--top", "2"]) == 0
    assert "(rule: forecast; the rollout:" in capsys.readouterr().out.splitlines()[-1]
    assert main(["recognize", str(model), str(motion), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["frames"] == res["of_frames"] and sum(res["probabilities"].values()) == pytest.approx(1.0)


def test_cli_embed_writes_one_row_per_frame(files, tmp_path, capsys):
    model, motion, _ = files
    out = tmp_path / "latent.csv"
    assert main(["embed", str(model), str(motion), "--out", str(out)]) == 0
    rows = out.read_text().splitlines()
    T = len(motion.read_text().splitlines()) - 1
    assert rows[0].split(",") == ["frame", "x0", "x1", "x2", "std0", "std1", "loglik"] and len(rows) == T + 1
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["recognize", "{model}", "{other}"], "lacks 2 of the model's joints: RWx_joint, RWy_joint"),
    (["recognize", "{model}", "{motion}", "--fraction", "0"], "(0, 1]"),
    (["recognize", "{model}", "{motion}", "--fraction", "1.5"], "(0, 1]"),
    (["embed", "{model}", "{motion}", "--out", "{tmp}/x.txt"], ".csv"),
    (["embed", "{model}", "{tmp}/missing.csv", "--out", "{tmp}/x.csv"], "no such file"),
    (["recognize", "{model}", "{motion}", "--observed", "nope"], "unknown joint"),
])
def test_cli_errors_are_one_line_exit_2(files, tmp_path, capsys, argv, needle):
    model, motion, other = files
    argv = [a.format(model=model, motion=motion, other=other, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    line = _one_error(capsys.readouterr().err)
    assert needle in line


def test_embedding_notes_say_each_thing_that_went_differently():
    """Each record an embedding can carry (not converged, jitter in its factorizations or its new-motion dynamics
    prior, points at the radius limit, clamped Laplace eigenvalues) gives its own line; a clean one none."""
    from gphdm.cli.recognize import embedding_notes

    lines = []
    embedding_notes(lines.append, {"converged": True}, "embedding")
    assert lines == []
    embedding_notes(lines.append, {"converged": False, "stop_reason": "iteration cap (100)", "jitter_count": 2,
                                   "max_jitter": 1e-8, "dynamics_prior_jitter": 1e-9,
                                   "dynamics_noise_from": "the training steps' variance x 1",
                                   "points_at_radius_limit": 3, "radius_limit": 8.3, "hessian_clamped": 1}, "embedding")
    assert len(lines) == 5
    for needle in ("did not converge: iteration cap (100)", "Cholesky jitter 1e-08 (2 time(s))",
                   "dynamics prior (the dynamics GP at the training steps' variance x 1) needed Cholesky jitter 1e-09",
                   "3 point(s) of the embedding ended at the edge", "1 eigenvalue(s) of the Laplace Hessian"):
        assert sum(needle in line for line in lines) == 1, needle


def test_a_model_with_one_training_step_embeds_under_its_fitted_noise_and_says_so():
    """One training motion of two frames has one step and no steps' variance (torch's var of one row is NaN,
    which made the new-motion prior's factorization fail as "parameters diverged"): the embedding falls back
    to the fitted noise and its record says why; the conditional path's continuation has no stage, silently
    of torch warnings."""
    import warnings

    from gphdm.datasets.dataset import Dataset, ShortTrajectoryWarning
    from gphdm.generation.conditional import continuation_noises, training_steps_variance

    ds = hand_grasps(per_grasp=1)
    Y = ds.trajectories[0]
    with pytest.warns(ShortTrajectoryWarning):  # two frames: its jerk is undefined, and the dataset says so
        one = Dataset([Y[[0, -1]]], None, [ds.end_nodes[0]], ds.taxonomy, ds.joint_names)
    m = gphdm.GPHDM(2).fit(one, iterations=3, progress=False, threads=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert torch.equal(training_steps_variance(m.dynamics_posterior()), torch.zeros(2, dtype=torch.float64))
        assert continuation_noises(m) == []
    emb = m.embed(Y[:4], uncertainty=False)
    assert torch.isfinite(emb.latent).all()
    assert emb.info["dynamics_noise"] == pytest.approx(m.noise_x.detach().tolist(), rel=1e-12)
    assert emb.info["dynamics_noise_from"] == "the model's fitted noise"
    assert emb.info["dynamics_noise_fallback"] == "the model has one training step: no steps' variance to take"
    from gphdm.cli.recognize import embedding_notes

    lines = []
    embedding_notes(lines.append, emb.info, "embedding")
    assert [line for line in lines if "dynamics prior uses the model's fitted noise: the model has one training step"]
