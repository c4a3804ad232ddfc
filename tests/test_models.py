"""The four models: every log-density term against an independent dense computation, gradients,
training invariants, prediction, files and metrics."""

import json
import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

import gphdm
from gphdm.datasets import Dataset, hand_grasps
from gphdm.distributions import WrappedNormal
from gphdm.errors import GPHDMError, NumericalError
from gphdm.metrics import evaluate, mean_squared_jerk
from gphdm.models.gp import cholesky_with_jitter, gaussian_log_likelihood

from old_formats import as_format_3

F64 = torch.float64


@pytest.fixture(scope="module")
def small():
    return hand_grasps(per_grasp=1).subset(range(5))


def _model(small, geometry="hyperbolic", dynamics=True, D=2, **kw):
    m = gphdm.GPHDM(D, geometry=geometry, dynamics=dynamics, **kw)
    m.setup(small, seed=0)
    # move away from the initialization's symmetric state a little
    with torch.no_grad():
        if not m.config["back_constraints"]:
            m.latent_map.coords.add_(0.05 * torch.randn(m.latent_map.coords.shape, dtype=F64))
    return m


# -- the Gaussian likelihood ------------------------------------------------------------------
def test_gaussian_log_likelihood_matches_scipy_and_gradients():
    A = torch.randn(30, 30, dtype=F64)
    K = A @ A.T / 30 + 0.5 * torch.eye(30, dtype=F64)
    Y = torch.randn(30, 4, dtype=F64)
    ref = sum(multivariate_normal(np.zeros(30), K.numpy()).logpdf(Y[:, d].numpy()) for d in range(4))
    assert abs(gaussian_log_likelihood(K, Y).item() - ref) < 1e-9 * abs(ref)
    Kr, Yr = K.clone().requires_grad_(True), Y.clone().requires_grad_(True)
    gaussian_log_likelihood(Kr, Yr).backward()
    Ka, Ya = K.clone().requires_grad_(True), Y.clone().requires_grad_(True)
    L = torch.linalg.cholesky(Ka)
    naive = -0.5 * (4 * 2 * torch.log(L.diagonal()).sum() + (Ya * torch.cholesky_solve(Ya, L)).sum() + 120 * math.log(2 * math.pi))
    naive.backward()
    # the symmetric part of the gradient is what a symmetric K sees
    sym = lambda G: 0.5 * (G + G.T)
    assert torch.allclose(sym(Kr.grad), sym(Ka.grad), atol=1e-10)
    assert torch.allclose(Yr.grad, Ya.grad, atol=1e-10)


def test_cholesky_jitter_and_errors():
    v = torch.randn(20, 3, dtype=F64)
    K = v @ v.T  # rank 3: singular
    L, jitter = cholesky_with_jitter(K)
    assert jitter > 0 and torch.isfinite(L).all()
    with pytest.raises(NumericalError, match="non-finite"):
        cholesky_with_jitter(torch.full((3, 3), float("nan"), dtype=F64))
    with pytest.raises(NumericalError, match="failed even with jitter"):
        cholesky_with_jitter(-torch.eye(4, dtype=F64), "test matrix")


# -- the dynamics prior against a loop over trajectories -----------------------------------------
@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_dynamics_prior_matches_loop(small, geometry):
    m = _model(small, geometry)
    M, k = m.manifold, m.kernel_x
    X = m.latent_matrix().detach()
    inputs, targets, first = [], [], []
    offset = 0
    for T in m.lengths:
        traj = X[offset: offset + T]
        first.append(traj[0])
        for t in range(T - 1):
            x, z = traj[t], traj[t + 1]
            u = M.log(x[None], z[None])[0]
            V = M.basis(x)
            G = torch.diag(M.metric_diag(x))
            inputs.append(x)
            targets.append(V.T @ G @ u)  # local coordinates, from the explicit basis
        offset += T
    inputs, targets = torch.stack(inputs), torch.stack(targets)
    S = inputs.shape[0]
    # kernel from the scalar profile of the pairwise geodesic distance, entry by entry
    D = torch.stack([M.pointwise_dist(inputs[i].expand(S, -1), inputs) for i in range(S)])
    K = k.k_rho(D).detach().numpy()
    ref = 0.0
    for d in range(M.dim):
        cov = K + m.noise_x[d].item() * np.eye(S)
        ref += multivariate_normal(np.zeros(S), cov).logpdf(targets[:, d].numpy())
    wn = WrappedNormal(M, M.origin(), torch.eye(M.dim, dtype=F64))
    ref += float(sum(wn.log_prob(x[None])[0] for x in first))
    r = targets.norm(dim=-1).numpy()
    if geometry == "hyperbolic":
        ref += (M.dim - 1) * np.log(r / np.sinh(r)).sum()
    from gphdm.models.dynamics import dynamics_log_prior

    terms = dynamics_log_prior(M, m.gp_x, k, m.noise_x, X, m.step_src, m.step_dst, m.step_first)
    ours = float((terms["first"] + terms["gp"] + terms["volume"]).detach())
    assert abs(ours - ref) < 1e-8 * abs(ref)


def test_euclidean_gpdm_prior_is_the_classical_one(small):
    """Euclidean: steps are x_{t+1} - x_t, no volume term, x_1 ~ N(0, I) (Wang et al. 2008, offset form)."""
    m = _model(small, "euclidean")
    X = m.latent_matrix().detach().numpy()
    lengths = m.lengths
    src = np.concatenate([np.arange(o, o + T - 1) for o, T in zip(np.cumsum([0] + lengths[:-1]), lengths)])
    Xin, dX = X[src], X[src + 1] - X[src]
    l, s2 = m.kernel_x.lengthscale.item(), m.kernel_x.outputscale.item()
    sq = ((Xin[:, None] - Xin[None]) ** 2).sum(-1)
    K = s2 * np.exp(-sq / (2 * l * l))
    ref = sum(multivariate_normal(np.zeros(len(src)), K + m.noise_x[d].item() * np.eye(len(src))).logpdf(dX[:, d]) for d in range(2))
    firsts = X[np.cumsum([0] + lengths[:-1])]
    ref += multivariate_normal(np.zeros(2), np.eye(2)).logpdf(firsts).sum()
    from gphdm.models.dynamics import dynamics_log_prior

    t = dynamics_log_prior(m.manifold, m.gp_x, m.kernel_x, m.noise_x, m.latent_matrix().detach(), m.step_src, m.step_dst, m.step_first)
    assert abs(float((t["first"] + t["gp"] + t["volume"]).detach()) - ref) < 1e-8 * abs(ref)
    assert float(t["volume"]) == 0.0


def test_likelihood_term_matches_scipy(small):
    m = _model(small, "hyperbolic", dynamics=False)
    X = m.latent_matrix().detach()
    D = m.manifold.dist(X, X)
    K = m.kernel_y.k_rho(D).detach().numpy() + m.noise_y.item() * np.eye(X.shape[0])
    Y = m.Y.numpy()
    ref = sum(multivariate_normal(np.zeros(len(Y)), K).logpdf(Y[:, d]) for d in range(Y.shape[1]))
    assert abs(float(m.objective_terms()["loglik"].detach()) - ref) < 1e-8 * abs(ref)


def test_stress_term_matches_manual(small):
    m = _model(small)
    X = m.latent_matrix().detach()[m.anchor_index]
    nodes = m.anchor_nodes
    tax = small.taxonomy
    scale = 5.0 / tax.max_distance
    vals = []
    for i in range(len(nodes)):
        for j in range(i + 1, len(nodes)):
            dg = tax.distance(nodes[i], nodes[j]) * scale
            dl = float(m.manifold.pointwise_dist(X[i], X[j]))
            vals.append((dg - dl) ** 2)
    assert abs(float(m.objective_terms()["stress"].detach()) - np.mean(vals)) < 1e-10
    assert abs(evaluate_stress(m) - np.mean(vals)) < 1e-10


def evaluate_stress(m):
    m.invalidate()
    return gphdm.metrics.evaluate(m)["stress"]["mean"]


# -- gradients ---------------------------------------------------------------------------------
@pytest.mark.parametrize("geometry,dynamics,bc", [("hyperbolic", True, False), ("euclidean", True, False),
                                                   ("hyperbolic", False, False), ("hyperbolic", True, True)])
def test_objective_gradient_matches_finite_differences(small, geometry, dynamics, bc):
    m = _model(small, geometry, dynamics, back_constraints=bc)
    loss = m.loss()
    m.zero_grad()
    loss.backward()
    eps = 1e-6
    for name, p in m.named_parameters():
        g = p.grad.detach().clone()
        if name == "latent":
            X = p.detach().clone()
            U = m.manifold.from_local(X, torch.randn(X.shape[0], m.latent_dim, dtype=F64))

            def at(s):
                with torch.no_grad():
                    p.copy_(m.manifold.exp(X, s * U))
                return float(m.loss().detach())

            num = (at(eps) - at(-eps)) / (2 * eps)
            with torch.no_grad():
                p.copy_(X)
            ana = float((g * U).sum())
        else:
            direction = torch.randn_like(p)
            base = p.detach().clone()

            def at(s):
                with torch.no_grad():
                    p.copy_(base + s * direction)
                return float(m.loss().detach())

            num = (at(eps) - at(-eps)) / (2 * eps)
            with torch.no_grad():
                p.copy_(base)
            ana = float((g * direction).sum())
        assert abs(num - ana) < 1e-5 * max(1.0, abs(ana)), (name, num, ana)


# -- training, prediction, files -----------------------------------------------------------------
def test_fit_keeps_latents_on_manifold_and_is_reproducible(small):
    a = gphdm.GPHDM(2).fit(small, iterations=15, seed=3, progress=False)
    b = gphdm.GPHDM(2).fit(small, iterations=15, seed=3, progress=False)
    assert a.manifold.constraint_violation(a.latent_matrix().detach()).max() < 1e-10
    for (n, p), (_, q) in zip(a.named_parameters(), b.named_parameters()):
        assert torch.equal(p, q), n
    c = gphdm.GPHDM(2).fit(small, iterations=15, seed=4, progress=False)
    assert not torch.equal(a.latent, c.latent)


def test_predict_save_load_round_trip(small, tmp_path):
    m = gphdm.GPHDM(3).fit(small, iterations=10, progress=False)
    X = m.latents[2]
    mean, var = m.predict(X)
    assert mean.shape == (X.shape[0], 24) and var.shape == (X.shape[0],)
    # the variances against the textbook formula k(x, x) - k_x^T (K + s^2 I)^-1 k_x, solved densely here
    # on the model's own kernel matrices, at the training latents X and at points far from all of them
    M, Xall = m.manifold, m.latent
    gen = torch.Generator().manual_seed(5)
    far = M.exp(M.origin(4), M.from_local(M.origin(4), 6.0 * torch.randn(4, M.dim, generator=gen, dtype=F64)))
    assert m.prediction_jitter == 0.0  # else the factorizations solved K + (s^2 + jitter) I
    src = Xall[m.step_src]
    for P in (X, far):
        with torch.no_grad():
            ks, kss = m.kernel_y(P, Xall), m.kernel_y(P).diagonal()
            A = m.kernel_y(Xall) + m.noise_y * torch.eye(Xall.shape[0], dtype=F64)
            var_ref = kss - (ks * torch.linalg.solve(A, ks.T).T).sum(1)
            _, v = m.predict(P)
            assert torch.allclose(v, var_ref, rtol=1e-8, atol=1e-10), (v, var_ref)
            ks, kss = m.kernel_x(P, src), m.kernel_x(P).diagonal()
            _, vs = m.dynamics_step(P)
            for d in range(M.dim):
                A = m.kernel_x(src) + m.noise_x[d] * torch.eye(src.shape[0], dtype=F64)
                ref = kss - (ks * torch.linalg.solve(A, ks.T).T).sum(1) + m.noise_x[d]
                assert torch.allclose(vs[:, d], ref, rtol=1e-8, atol=1e-10), (d, vs[:, d], ref)
    # far from the data the posterior falls back to the prior
    assert torch.allclose(m.predict(far)[1], m.kernel_y.outputscale.detach().expand(4), rtol=1e-3)
    # the posterior mean at the training latents is close to the data
    assert ((mean - small.trajectories[2]) ** 2).mean() < 0.1 * small.trajectories[2].var()
    path = tmp_path / "m.pt"
    m.save(path)
    loaded = gphdm.load(path)
    assert loaded.name == m.name and loaded.config == m.config
    m2, v2 = loaded.predict(X)
    assert torch.allclose(mean, m2, atol=1e-12) and torch.allclose(var, v2, atol=1e-12)
    assert loaded.dataset.joint_names == small.joint_names
    assert evaluate(loaded)["mse"]["mean"] == pytest.approx(evaluate(m)["mse"]["mean"], rel=1e-10)
    ms, vs = m.dynamics_step(X[:4])
    assert ms.shape == (4, 3) and vs.shape == (4, 3)


@pytest.mark.parametrize("geometry", ["hyperbolic", "euclidean"])
def test_posteriors_match_dense_closed_forms(small, geometry):
    """Posterior mean, variance and joint covariance of both GPs against dense solves of the textbook
    formulas (k* (K + s I)^-1 Y; k** - k* (K + s I)^-1 k*^T) at random, far and near-training points."""
    m = _model(small, geometry)
    M = m.manifold
    gen = torch.Generator().manual_seed(3)
    X = m.latent_matrix().detach()
    far = M.exp(M.origin(3), M.from_local(M.origin(3), 3.0 * torch.randn(3, M.dim, generator=gen, dtype=F64)))
    near = M.exp(X[:3], M.from_local(X[:3], 1e-7 * torch.randn(3, M.dim, generator=gen, dtype=F64)))
    rand = M.exp(M.origin(4), M.from_local(M.origin(4), 0.5 * torch.randn(4, M.dim, generator=gen, dtype=F64)))
    P = torch.cat([rand, far, near])
    steps = M.to_local(X[m.step_src], M.log(X[m.step_src], X[m.step_dst])).detach()
    cases = [(m.posterior(), m.kernel_y, X, m.Y, m.noise_y.detach().expand(m.Y.shape[1])),
             (m.dynamics_posterior(), m.kernel_x, X[m.step_src], steps, m.noise_x.detach())]
    for post, kernel, inputs, targets, noise in cases:
        with torch.no_grad():
            K, ks, kss = kernel(inputs), kernel(P, inputs), kernel(P)
            eye = torch.eye(K.shape[0], dtype=F64)
            for c in range(targets.shape[1]):
                A = K + noise[c] * eye
                mean_ref = ks @ torch.linalg.solve(A, targets[:, c])
                cov_ref = kss - ks @ torch.linalg.solve(A, ks.T)
                g = 0 if post.n_groups == 1 else c
                assert torch.allclose(post.mean(P)[:, c], mean_ref, rtol=1e-8, atol=1e-10)
                assert torch.allclose(post.covariance(P, kss, ks)[g], cov_ref, rtol=1e-7, atol=1e-10)
                assert torch.allclose(post.variance(P)[:, g], cov_ref.diagonal().clamp_min(0), rtol=1e-7, atol=1e-10)
    # the model's predict and dynamics_step are the posteriors (plus the data mean, plus the step noise)
    mean, var = m.predict(P)
    assert torch.allclose(mean, m.posterior().mean(P) + m.y_mean) and torch.allclose(var, m.posterior().variance(P)[:, 0])
    ms, vs = m.dynamics_step(P)
    assert torch.allclose(vs, m.dynamics_posterior().variance(P) + m.noise_x.detach())
    with pytest.raises(GPHDMError, match="unknown gp 'approximate'"):
        gphdm.GPHDM(2, gp="approximate")


def test_back_constrained_latents(small):
    m = gphdm.GPHDM(2, back_constraints=True).fit(small, iterations=5, progress=False)
    X = m.latent_matrix()
    assert m.manifold.constraint_violation(X.detach()).max() < 1e-10
    assert {n for n, _ in m.named_parameters()} >= {"latent_map.coefficients"}
    assert "latent_map.coords" not in dict(m.named_parameters())
    # the points are the paper's kernel map x_t = Exp_mu0(sum_m w_m k(y_t, y_m)) with the reported weights W
    lm = m.latent_map
    K = torch.exp(-torch.cdist(m.Y, m.Y) ** 2 / (2 * lm.lengthscale ** 2))
    v = m.manifold.to_local(m.manifold.origin(m.n_points), m.manifold.log(m.manifold.origin(m.n_points), X.detach()))
    assert torch.allclose(K @ lm.weights, v, atol=1e-9, rtol=0)
    assert torch.allclose(lm.basis.T @ lm.basis, torch.eye(lm.rank, dtype=torch.float64), atol=1e-10)
    assert 1 <= lm.rank <= m.n_points and float(lm.eigenvalues.min()) > 1e-8 * float(lm.eigenvalues.max())


def test_sample_classes_are_the_motions_grasps():
    from gphdm.models.latents import sample_classes

    assert sample_classes([2, 3, 1], ["rest", "St", "La"], ["St", "rest", "La"], "rest") == \
        ["St", "St", "St", "St", "St", "La"]


def test_taxonomy_back_constraints_are_the_data_kernel_times_the_class_kernel(small, tmp_path):
    """K_bc = K_rbf * K_class (the class kernel the graph Matérn of each sample's grasp): the map's basis
    spans the range of that product, and the model keeps it through a file."""
    from gphdm.kernels.graph import graph_matern_kernel
    from gphdm.models.latents import BackConstrainedLatents

    m = gphdm.GPHDM(2, back_constraints=True, back_constraint_kernel="taxonomy").fit(small, iterations=3, progress=False)
    assert m.name == "GPHDM (taxonomy back-constrained)"
    tax, lm = small.taxonomy, m.latent_map
    Kg = graph_matern_kernel(tax.laplacian()).numpy()
    grasp = np.concatenate([[tax.index(e)] * len(t) for t, e in zip(small.trajectories, small.end_nodes)])
    K = torch.exp(-torch.cdist(m.Y, m.Y) ** 2 / (2 * lm.lengthscale ** 2)) * torch.as_tensor(Kg[np.ix_(grasp, grasp)])
    lam, U = torch.linalg.eigh(K)
    U = U[:, lam > 1e-8 * lam.max()]
    assert lm.rank == U.shape[1]
    assert torch.allclose(U @ (U.T @ lm.basis), lm.basis, atol=1e-9)  # the same range
    v = lm.basis @ lm.coefficients.detach()
    assert torch.allclose(K @ lm.weights, v, atol=1e-9)  # v = K W with the reported weights
    m.save(tmp_path / "t.pt")
    back = gphdm.load(tmp_path / "t.pt")
    assert back.config["back_constraint_kernel"] == "taxonomy"
    assert torch.allclose(back.latent_matrix().detach(), m.latent_matrix().detach(), atol=1e-12)
    # classes that the class kernel keeps apart are mapped independently: each basis vector lives in one class
    blocks = torch.as_tensor(grasp[:, None] == grasp[None, :], dtype=F64)
    apart = BackConstrainedLatents(m.manifold, m.Y, m.latent_matrix().detach(), lm.lengthscale, blocks)
    support = [set(grasp[(apart.basis[:, j].abs() > 1e-10).numpy()]) for j in range(apart.rank)]
    assert all(len(s) == 1 for s in support)
    with pytest.raises(GPHDMError, match="needs back_constraints=True"):
        gphdm.GPHDM(2, back_constraint_kernel="taxonomy")
    with pytest.raises(GPHDMError, match="must be one of 'data', 'taxonomy'"):
        gphdm.GPHDM(2, back_constraints=True, back_constraint_kernel="classes")


def test_back_constrained_model_file_of_format_2_loads_with_its_points(small, tmp_path):
    """Format 2 kept the map's (row-sum scaled) matrix and weights; they are matched exactly in the eigenbasis."""
    m = gphdm.GPHDM(2, back_constraints=True).fit(small, iterations=3, progress=False)
    m.save(tmp_path / "m.pt")
    payload = as_format_3(torch.load(tmp_path / "m.pt", weights_only=True))
    K = torch.exp(-torch.cdist(m.Y, m.Y) ** 2 / (2 * m.latent_map.lengthscale ** 2))
    K = K / K.sum(1).mean()
    W = 0.3 * torch.randn(m.n_points, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    state = payload["state"]
    for key in ("basis", "eigenvalues", "coefficients"):
        del state[f"latent_map.{key}"]
    state["latent_map.kernel"], state["latent_map.weights"] = K, W
    payload["version"] = 2
    torch.save(payload, tmp_path / "old.pt")
    old = gphdm.load(tmp_path / "old.pt")
    o = old.manifold.origin(old.n_points)
    expected = old.manifold.exp(o, old.manifold.from_local(o, K @ W))
    assert torch.allclose(old.latent_matrix().detach(), expected, atol=1e-10, rtol=0)
    old.save(tmp_path / "again.pt")
    assert torch.allclose(gphdm.load(tmp_path / "again.pt").latent_matrix().detach(), expected, atol=1e-10, rtol=0)


def test_model_file_of_format_3_loads_with_its_priors_kernel_and_record_names(small, tmp_path):
    """Format 3 (before kernels had names and the noises owned their floors and priors) kept the noise
    floors and prior locations in the metadata and the record under older names (``rollbacks``,
    ``lr_cuts``): it loads as the default kernel, with the same objective, under today's names."""
    m = gphdm.GPHDM(2).fit(small, iterations=3, progress=False)
    m.save(tmp_path / "m.pt")
    payload = as_format_3(torch.load(tmp_path / "m.pt", weights_only=True))
    meta = json.loads(payload["meta"])
    assert "kernel" not in meta["config"] and "restarts" not in meta["fit_info"]  # as format 3 wrote them
    info = meta["fit_info"]
    info["rollbacks"], info["lr_cuts"] = info["rollbacks"] + 4, info["lr_cuts"] + 7
    payload["meta"] = json.dumps(meta)
    torch.save(payload, tmp_path / "old.pt")
    old = gphdm.load(tmp_path / "old.pt")
    assert old.config["kernel"] == "heat" and type(old.kernel_y).__name__ == "HeatKernel"
    assert (old.fit_info["restarts"], old.fit_info["nonfinite_trials"]) == (m.fit_info["restarts"] + 4, m.fit_info["nonfinite_trials"] + 7)
    assert "rollbacks" not in old.fit_info and "lr_cuts" not in old.fit_info
    for a, b in ((old.likelihood_noise, m.likelihood_noise), (old.dynamics_noise, m.dynamics_noise)):
        assert float(a.floor) == float(b.floor) > 0 and float(a.prior_loc) == float(b.prior_loc)
    assert old.kernel_x.outputscale_prior == m.kernel_x.outputscale_prior is not None
    assert float(old.objective_terms()["objective"].detach()) == float(m.objective_terms()["objective"].detach())
    X = m.latent_matrix().detach()[:6]
    assert torch.allclose(old.predict(X)[0], m.predict(X)[0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("dynamics", [False, True])
def test_back_constrained_training_needs_no_step_cut_or_restart(dynamics):
    """The back-constraint map in its orthonormal eigenbasis: its first iterations are finite and L-BFGS
    needs no step cut (a non-finite trial) and no restart (a failed line search) there."""
    ds = hand_grasps(per_grasp=1)
    m = gphdm.GPHDM(2, dynamics=dynamics, back_constraints=True)
    m.setup(ds)
    m.fit(ds, iterations=12, seed=0, progress=False)
    objectives = [h["objective"] for h in m.history]
    assert m.fitted_iterations == 12 and len(objectives) == 12
    assert all(math.isfinite(v) for v in objectives)
    assert m.fit_info["nonfinite_trials"] == 0 and m.fit_info["restarts"] == 0


def test_static_poses_need_dynamics_off(small):
    poses = Dataset([t[-1:] for t in small.trajectories], small.end_nodes, small.end_nodes, small.taxonomy,
                    small.joint_names, min_length=1)
    with pytest.raises(GPHDMError, match="at least 2 samples"):
        gphdm.GPHDM(2, dynamics=True).fit(poses, iterations=2, progress=False)
    m = gphdm.GPHDM(2, dynamics=False).fit(poses, iterations=3, progress=False)
    assert len(m.anchor_index) == 5


def test_msj_matches_manual():
    from gphdm.manifolds import Lorentz

    M = Lorentz(2)
    X = M.geodesic(M.origin(), M.random(1, scale=1.0)[0], 9)
    X = torch.cat([X[:6], M.exp(X[6:], M.from_local(X[6:], torch.full((3, 2), 0.1, dtype=F64)))])
    v = [float(M.pointwise_dist(X[t], X[t - 1])) for t in range(1, 9)]
    jerk = [(v[t] - 2 * v[t - 1] + v[t - 2]) ** 2 for t in range(2, 8)]
    assert abs(mean_squared_jerk(M, X) - sum(jerk) / (9 - 4)) < 1e-12


def test_argument_validation():
    with pytest.raises(GPHDMError, match="latent_dim"):
        gphdm.GPHDM(0)
    with pytest.raises(GPHDMError, match="geometry"):
        gphdm.GPHDM(2, geometry="spherical")
    with pytest.raises(GPHDMError, match="stress_weight"):
        gphdm.GPHDM(2, stress_weight=-1)
    with pytest.raises(GPHDMError, match="no data"):
        gphdm.GPHDM(2).predict(torch.zeros(1, 3, dtype=F64))


def test_kernels_own_their_priors_and_the_objective_survives_a_round_trip(small, tmp_path):
    from gphdm.kernels import HeatKernel
    from gphdm.kernels.priors import LogNormalPrior

    k = HeatKernel(2, lengthscale=0.5, outputscale=2.0)
    assert float(k.log_prior().detach()) == pytest.approx(float(LogNormalPrior(0.0, 1.0).log_prob(torch.tensor(math.log(0.5), dtype=F64))))
    k.outputscale_prior = LogNormalPrior(1.0, 2.0)
    manual = LogNormalPrior(0.0, 1.0).log_prob(torch.tensor(math.log(0.5), dtype=F64)) + LogNormalPrior(1.0, 2.0).log_prob(
        torch.tensor(math.log(2.0), dtype=F64))
    assert float(k.log_prior().detach()) == pytest.approx(float(manual), rel=1e-12)
    m = gphdm.GPHDM(2).fit(small, iterations=2, progress=False)
    assert m.kernel_y.outputscale_prior is not None and m.kernel_x.outputscale_prior is not None
    m.save(tmp_path / "m.pt")
    back = gphdm.load(tmp_path / "m.pt")
    assert float(back.objective_terms()["objective"].detach()) == float(m.objective_terms()["objective"].detach())


def test_geometry_is_named_once_whatever_name_it_was_given(small):
    """make_manifold accepted "lorentz" while the model's name table did not (a KeyError from GPHDM.name):
    every accepted name now becomes the canonical one in the configuration."""
    for given, canonical, name in ((" Lorentz", "hyperbolic", "GPHDM"), ("HYPERBOLIC", "hyperbolic", "GPHDM"),
                                   ("euclidean", "euclidean", "GPDM")):
        m = gphdm.GPHDM(2, geometry=given)
        assert m.config["geometry"] == canonical and m.name == name
        assert type(m.manifold).__name__ == ("Lorentz" if canonical == "hyperbolic" else "Euclidean")
    m = gphdm.GPHDM(2, geometry="lorentz").fit(small, iterations=2, progress=False)
    assert m.geometry == "hyperbolic" and m.latent_matrix().shape[1] == 3
    with pytest.raises(gphdm.GPHDMError, match="geometry must be 'hyperbolic'.*got 'poincare'"):
        gphdm.GPHDM(2, geometry="poincare")


def test_variances_clamped_at_zero_are_counted(small):
    """A posterior variance that rounding puts below 0 is clamped to 0 and counted in an open record_jitter
    block (generate puts the count in motion.info); variances at or above 0 are left and not counted."""
    from gphdm.models.gp import note_clamped_variances, record_jitter

    raw = torch.tensor([[0.5], [-1e-15], [0.0], [-3e-16]], dtype=F64)
    with record_jitter() as rec:
        out = note_clamped_variances(raw)
    assert torch.equal(out, torch.tensor([[0.5], [0.0], [0.0], [0.0]], dtype=F64))
    assert rec.clamped == 2 and rec.most_negative == -1e-15
    # the posterior's variance goes through it: with its prior variance replaced by 0, every entry is below 0
    m = gphdm.GPHDM(2).fit(small, iterations=3, progress=False)
    post = m.posterior()
    X = m.latent[:5]
    post.kernel = type("ZeroPrior", (), {"diag": staticmethod(lambda P: torch.zeros(P.shape[0], dtype=F64))})()
    with record_jitter() as rec:
        var = post.variance(X, cross=m.kernel_y(X, post.inputs))
    assert bool((var == 0).all()) and rec.clamped == var.numel() and rec.most_negative < 0
