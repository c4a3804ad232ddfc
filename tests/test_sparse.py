"""The sparse GP (Titsias' collapsed bound, gphdm.models.sparse) against the exact GP: its defining
identities, its gradients, its posterior, its curvature preconditioner, and a sparse model end to end."""

import math

import pytest
import torch

import gphdm
import gphdm.models.sparse as sparse
from gphdm.datasets import hand_grasps
from gphdm.errors import GPHDMError
from gphdm.kernels import make_kernel
from gphdm.manifolds import make_manifold
from gphdm.models.latents import chart_coords
from gphdm.models.posterior import ExactGP
from gphdm.models.sparse import SparseGP

F64 = torch.float64
GEOMETRIES = ("hyperbolic", "euclidean")


def _problem(geometry, n=40, seed=0):
    M = make_manifold(geometry, 2)
    g = torch.Generator().manual_seed(seed)
    X = M.random(n, generator=g, scale=1.5)
    Y = torch.randn(n, 3, generator=g, dtype=F64)
    k = make_kernel(M)
    k.lengthscale = 0.7
    k.outputscale = 1.3
    return M, X, Y, k


def _sparse_at(M, Z):
    gp = SparseGP(Z.shape[0])
    gp.prepare(M, Z.shape[0])
    with torch.no_grad():
        gp.coords.copy_(chart_coords(M, Z))
    return gp


def _central_difference(f, flat, i, h=1e-6):
    """(f(flat[i] + h) - f(flat[i] - h)) / 2h, flat a view of a parameter's data (restored after)."""
    old = float(flat[i])
    with torch.no_grad():
        flat[i] = old + h
        fp = float(f())
        flat[i] = old - h
        fm = float(f())
        flat[i] = old
    return (fp - fm) / (2 * h)


def _dense_bound(k, X, Z, Y, s):
    """Titsias' bound written densely: log N(Y; 0, Q + s I) - tr(K - Q) / (2 s) per column, Q = K_fu K_uu^-1 K_uf
    (torch's multivariate normal and a plain solve, not the module's Woodbury and triangular factors)."""
    Kuu = k(Z) + sparse.INDUCING_JITTER * k.outputscale * torch.eye(Z.shape[0], dtype=F64)
    Kfu = k(X, Z)
    Q = Kfu @ torch.linalg.solve(Kuu, Kfu.T)
    Q = 0.5 * (Q + Q.T)
    dist = torch.distributions.MultivariateNormal(torch.zeros(X.shape[0], dtype=F64), Q + s * torch.eye(X.shape[0], dtype=F64))
    gap = torch.diagonal(k(X)).sum() - torch.diagonal(Q).sum()
    return sum(dist.log_prob(Y[:, c]) - gap / (2 * s) for c in range(Y.shape[1]))


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_bound_equals_the_exact_log_marginal_at_the_training_inputs(geometry, monkeypatch):
    """Z = X makes Q = K: the bound is the exact log marginal (to 1e-8 relative without K_uu's fixed jitter;
    with the shipped jitter the gap is that jitter's first-order effect, ~N eps / s relative, well under 1e-6)."""
    M, X, Y, k = _problem(geometry)
    s = torch.tensor(0.05, dtype=F64)
    exact = float(ExactGP().log_marginal(k, X, Y, s, "K").detach())
    gp = _sparse_at(M, X)
    with torch.no_grad():
        with_jitter = float(gp.log_marginal(k, X, Y, s, "K"))
        monkeypatch.setattr(sparse, "INDUCING_JITTER", 0.0)
        without = float(gp.log_marginal(k, X, Y, s, "K"))
    assert abs(without - exact) <= 1e-8 * abs(exact), (without, exact)
    assert abs(with_jitter - exact) <= 1e-6 * abs(exact), (with_jitter, exact)
    # per-column noises (the dynamics prior's groups)
    s3 = torch.tensor([0.05, 0.2, 0.01], dtype=F64)
    with torch.no_grad():
        exact3 = float(ExactGP().log_marginal(k, X, Y, s3, "K"))
        assert abs(float(gp.log_marginal(k, X, Y, s3, "K")) - exact3) <= 1e-8 * abs(exact3)


@pytest.mark.parametrize("geometry", GEOMETRIES)
@torch.no_grad()
def test_bound_is_below_the_exact_and_matches_its_dense_formula(geometry):
    M, X, Y, k = _problem(geometry, seed=1)
    s = torch.tensor(0.05, dtype=F64)
    exact = float(ExactGP().log_marginal(k, X, Y, s, "K"))
    previous = -math.inf
    for m in (3, 8, 20):
        Z = M.random(m, generator=torch.Generator().manual_seed(10 + m), scale=1.5)
        gp = _sparse_at(M, Z)
        bound = float(gp.log_marginal(k, X, Y, s, "K"))
        dense = float(_dense_bound(k, X, Z, Y, s))
        assert abs(bound - dense) <= 1e-9 * abs(dense), (m, bound, dense)
        assert bound < exact, (m, bound, exact)
    # adding inducing points never lowers the bound (Z nested: the first m of one set)
    Z = M.random(30, generator=torch.Generator().manual_seed(5), scale=1.5)
    for m in (2, 5, 10, 20, 30):
        bound = float(_sparse_at(M, Z[:m]).log_marginal(k, X, Y, s, "K"))
        assert bound >= previous - 1e-9 * abs(bound), (m, bound, previous)
        previous = bound
    assert previous < exact


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_bound_gradients_match_finite_differences(geometry):
    """d/dX, d/dZ (the chart parameters), d/d noise and d/d kernel hyperparameters by central differences."""
    M, X, Y, k = _problem(geometry, n=15, seed=2)
    Z = M.random(6, generator=torch.Generator().manual_seed(3), scale=1.5)
    gp = _sparse_at(M, Z)
    v = chart_coords(M, X).requires_grad_(True)
    raw_s = torch.tensor(math.log(0.05), dtype=F64, requires_grad=True)
    from gphdm.models.latents import from_chart

    def f():
        return gp.log_marginal(k, from_chart(M, v), Y, raw_s.exp(), "K")

    params = [v, gp.coords, raw_s] + list(k.parameters())
    value = f()
    grads = torch.autograd.grad(value, params)
    for p, g in zip(params, grads):
        flat = p.data.view(-1)
        for i in range(0, flat.numel(), max(1, flat.numel() // 5)):
            fd = _central_difference(f, flat, i)
            assert abs(fd - float(g.view(-1)[i])) <= 1e-5 * (1 + abs(fd)), (p.shape, i, fd, float(g.view(-1)[i]))


def test_statistics_backward_against_autograd_of_the_plain_formulas():
    """sparse._Statistics (A A' and A Y from L and K_fu in blocks of rows, hand-written backward) against
    autograd through the plain solve and products, on random inputs in three blocks, and by gradcheck
    (central differences), L entering through its lower triangle as a Cholesky factor does."""
    g = torch.Generator().manual_seed(7)
    N, M, C = 31, 6, 3
    B = torch.randn(M, M, generator=g, dtype=F64)
    L = torch.linalg.cholesky(B @ B.T + 0.1 * torch.eye(M, dtype=F64)).requires_grad_(True)
    K = torch.randn(N, M, generator=g, dtype=F64, requires_grad=True)
    Y = torch.randn(N, C, generator=g, dtype=F64, requires_grad=True)

    def plain(L, Y, K):
        At = torch.linalg.solve_triangular(torch.tril(L).T, K, upper=True, left=False)
        return 0.5 * (At.T @ At + (At.T @ At).T), At.T @ Y

    def blocked(L, Y, K):
        return sparse._Statistics.apply(torch.tril(L), Y, K[:10], K[10:20], K[20:])

    gP = torch.randn(M, M, generator=g, dtype=F64)
    gA = torch.randn(M, C, generator=g, dtype=F64)
    for f in (plain, blocked):
        P, AY = f(L, Y, K)
        f.out = (P.detach(), AY.detach(), torch.autograd.grad((P * gP).sum() + (AY * gA).sum(), (L, Y, K)))
    assert torch.allclose(plain.out[0], blocked.out[0], rtol=1e-13, atol=1e-13)
    assert torch.allclose(plain.out[1], blocked.out[1], rtol=1e-13, atol=1e-13)
    for a, b in zip(plain.out[2], blocked.out[2]):
        assert torch.allclose(a, b, rtol=1e-11, atol=1e-11 * float(a.abs().max())), float((a - b).abs().max())
    assert torch.autograd.gradcheck(blocked, (L, Y, K))


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_bound_summed_over_row_blocks_is_the_one_block_bound_with_its_gradients(geometry, monkeypatch):
    """The bound reduces K_fu in blocks of rows (sparse.BLOCK_BYTES): three blocks of 64, 64 and 22 rows give
    the one-block value and every gradient (the points' and the inducing points' charts, targets that are
    themselves differentiable as the dynamics prior's steps are, the noise, the kernel's hyperparameters) to
    rounding; and the targets' gradient matches central differences."""
    M, X, Y, k = _problem(geometry, n=150, seed=4)
    Z = M.random(6, generator=torch.Generator().manual_seed(6), scale=1.5)
    gp = _sparse_at(M, Z)
    v = chart_coords(M, X).requires_grad_(True)
    Yp = Y.clone().requires_grad_(True)
    raw_s = torch.tensor(math.log(0.05), dtype=F64, requires_grad=True)
    from gphdm.models.latents import from_chart

    params = [v, gp.coords, Yp, raw_s] + list(k.parameters())

    def f():
        return gp.log_marginal(k, from_chart(M, v), Yp, raw_s.exp(), "K")

    def value_and_grads(block_bytes):
        monkeypatch.setattr(sparse, "BLOCK_BYTES", block_bytes)
        value = f()
        return float(value.detach()), torch.autograd.grad(value, params)

    one, g_one = value_and_grads(2 ** 30)
    blocked, g_blocked = value_and_grads(1)  # rows = max(64, ...) = 64
    assert abs(blocked - one) <= 1e-12 * abs(one), (blocked, one)
    for p, a, b in zip(params, g_one, g_blocked):
        assert torch.allclose(a, b, rtol=1e-10, atol=1e-10 * float(a.abs().max())), (p.shape, (a - b).abs().max())
    flat = Yp.data.view(-1)
    for i in range(0, flat.numel(), 37):
        fd = _central_difference(f, flat, i)
        assert abs(fd - float(g_blocked[2].view(-1)[i])) <= 1e-5 * (1 + abs(fd)), (i, fd)


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_sparse_posterior_against_dense_formulas(geometry, monkeypatch):
    """Mean, marginal and joint covariance of q(u)'s predictive (the module's formulas, written densely with
    Sigma = (K_uu + K_uf K_fu / s)^-1); at Z = X they are the exact GP's."""
    M, X, Y, k = _problem(geometry, seed=4)
    s = torch.tensor(0.05, dtype=F64)
    Xs = M.random(7, generator=torch.Generator().manual_seed(9), scale=1.5)
    Z = M.random(12, generator=torch.Generator().manual_seed(8), scale=1.5)
    post = _sparse_at(M, Z).posterior(k, X, Y, s, "K")
    Kuu = k(Z) + sparse.INDUCING_JITTER * k.outputscale * torch.eye(12, dtype=F64)
    Kuf = k(Z, X)
    Sigma = torch.linalg.inv(Kuu + Kuf @ Kuf.T / s)
    Ksu = k(Xs, Z)
    mean = Ksu @ Sigma @ Kuf @ Y / s
    cov = k(Xs) - Ksu @ torch.linalg.solve(Kuu, Ksu.T) + Ksu @ Sigma @ Ksu.T
    assert torch.allclose(post.mean(Xs), mean, atol=1e-9, rtol=1e-9)
    assert torch.allclose(post.covariance(Xs, k(Xs), post.cross(Xs))[0], cov, atol=1e-9, rtol=1e-8)
    assert torch.allclose(post.variance(Xs)[:, 0], torch.diagonal(cov).clamp_min(0), atol=1e-9)
    exact = ExactGP().posterior(k, X, Y, s, "K")
    monkeypatch.setattr(sparse, "INDUCING_JITTER", 0.0)  # Z = X: K_uu's jitter is the only difference
    at_x = _sparse_at(M, X).posterior(k, X, Y, s, "K")
    assert torch.allclose(at_x.mean(Xs), exact.mean(Xs), atol=1e-8, rtol=1e-8)
    assert torch.allclose(at_x.variance(Xs), exact.variance(Xs), atol=1e-8)


def test_model_arguments_and_files(tmp_path):
    data = hand_grasps(per_grasp=1).subset(range(4))
    with pytest.raises(GPHDMError, match="needs gp='sparse'"):
        gphdm.GPHDM(2, inducing=10)
    with pytest.raises(GPHDMError, match="unknown gp"):
        gphdm.GPHDM(2, gp="approximate")
    m = gphdm.GPHDM(2, gp="sparse", inducing=20).fit(data, iterations=5, progress=False)
    assert m.gp_y.coords.shape == (20, 2) and m.gp_x.coords.shape == (20, 2)
    # the inducing points are trained: they moved from their farthest-point start
    start = gphdm.GPHDM(2, gp="sparse", inducing=20).setup(data)
    assert not torch.allclose(start.gp_y.coords, m.gp_y.coords)
    path = tmp_path / "sparse.pt"
    m.save(path)
    back = gphdm.load(path)
    assert back.config["gp"] == "sparse" and torch.equal(back.gp_y.coords, m.gp_y.coords)
    X = m.latent[:5]
    assert torch.allclose(back.predict(X)[0], m.predict(X)[0], atol=1e-12)
    # more inducing points than inputs: as many as there are
    m2 = gphdm.GPHDM(2, gp="sparse", inducing=10 ** 5).setup(data)
    assert m2.gp_y.coords.shape[0] == m2.n_points and m2.gp_x.coords.shape[0] == m2.step_src.shape[0]


@pytest.mark.parametrize("back_constraints", [False, True])
def test_sparse_dynamics_curvature_is_the_bounds_hessian_with_the_kernel_held(back_constraints):
    """The O(N M^2) preconditioner (banded plus low rank, by Woodbury) against autograd's Hessian of the
    sparse bound's Gaussian term in the latent parameters, steps as chart differences and K held; and its
    solve against its multiply."""
    from gphdm.models.curvature import SHIFT, curvature_operators

    data = hand_grasps(per_grasp=1).subset(range(3))
    m = gphdm.GPHDM(2, back_constraints=back_constraints, gp="sparse", inducing=15)
    m.setup(data, seed=0)
    lm = m.latent_map
    param = lm.coefficients if back_constraints else lm.coords
    J = lm.basis if back_constraints else torch.eye(m.n_points, dtype=F64)
    X = m.latent_matrix().detach()
    Z = m.gp_x.inducing_points().detach()
    Kfu = m.kernel_x(X[m.step_src], Z).detach()
    Kuu = m.kernel_x(Z).detach() + sparse.INDUCING_JITTER * m.kernel_x.outputscale.detach() * torch.eye(15, dtype=F64)
    Q = Kfu @ torch.linalg.solve(Kuu, Kfu.T)
    for d, op in enumerate(curvature_operators(m)):
        Kd = Q + m.noise_x.detach()[d] * torch.eye(Q.shape[0], dtype=F64)

        def term(c):
            v = J @ c
            steps = v[m.step_dst] - v[m.step_src]
            return m.resolved_dynamics_weight / m.n_points * 0.5 * steps @ torch.linalg.solve(Kd, steps)

        H = torch.autograd.functional.hessian(term, param.detach()[:, d].clone())
        eye = torch.eye(H.shape[0], dtype=F64)
        P = op.multiply(eye)
        P.diagonal().sub_(SHIFT * float(H.diagonal().mean()))
        assert torch.allclose(P, H, rtol=1e-7, atol=1e-7 * float(H.abs().max())), float((P - H).abs().max())
        R = torch.randn(H.shape[0], 3, dtype=F64)
        assert torch.allclose(op.solve(op.multiply(R)), R, rtol=1e-6, atol=1e-6)


def test_a_sparse_model_predicts_generates_and_evaluates():
    """Everything downstream reads the posterior's contract: prediction, the three generation methods, the
    metrics, the explorer's data (its decoder at the inducing points, its trajectories the training latents)."""
    from gphdm.explorer.data import explorer_data
    from gphdm.metrics import evaluate

    data = hand_grasps(per_grasp=1).subset(range(5))
    m = gphdm.GPHDM(2, gp="sparse", inducing=30).fit(data, iterations=20, progress=False)
    post = m.posterior()
    assert post.inputs.shape[0] == 30
    mean, var = m.predict(m.latent)
    assert mean.shape == (m.n_points, m.Y.shape[1]) and bool((var >= 0).all())
    scores = evaluate(m)
    assert math.isfinite(scores["mse"]["mean"]) and math.isfinite(scores["stress"]["mean"])
    start, goal = m.end_nodes[0], m.end_nodes[1]
    for method in ("geodesic", "pullback", "conditional", "mean"):
        motion = m.generate(method, start, goal=goal if method != "mean" else None, steps=12)
        assert torch.isfinite(torch.as_tensor(motion.mean)).all()
    page = explorer_data(m, steps=10, grid=5)
    assert page["n_points"] == m.n_points and sum(len(t["points"]) for t in page["trajectories"]) == m.n_points
    assert page["std"] == "grid"


def test_table_one_and_new_motions_on_sparse_models():
    """The paper's protocol with every model sparse (``compare --gp sparse``), and a new motion embedded and
    recognized on a sparse model."""
    from gphdm.experiments import table_one

    data = hand_grasps(per_grasp=1).subset(range(4))
    table = table_one(data, latent_dims=(2,), max_iterations=2, gp="sparse", inducing=12)
    assert table.settings["gp"] == "sparse" and "sparse GP" in table.caption()
    assert all(r["latent_dim"] == 2 for r in table.runs) and len(table.runs) == 4
    m = gphdm.GPHDM(2, gp="sparse", inducing=20).fit(data.subset(range(3)), iterations=10, progress=False)
    motion = data.trajectories[3]
    emb = m.embed(motion[:8], uncertainty=False)
    assert emb.latent.shape == (8, 3) and torch.isfinite(emb.latent).all()
    rec = m.recognize(motion[:8])
    assert abs(sum(rec.probabilities.values()) - 1.0) < 1e-9
