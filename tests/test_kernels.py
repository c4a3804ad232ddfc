"""Heat kernels against closed forms, scipy quadrature and an independent high-precision recursion."""

import math

import mpmath as mp
import numpy as np
import pytest
import torch
from scipy.integrate import quad

from gphdm.errors import GPHDMError
from gphdm.kernels import HeatKernel, RBFKernel
from gphdm.manifolds import Euclidean, Lorentz

F64 = torch.float64


# -- independent references -------------------------------------------------------------------
def _h2_raw(rho, l):
    """int_rho^inf s exp(-s^2 / 2l^2) / sqrt(cosh s - cosh rho) ds, QUADPACK with the (s - rho)^-1/2 weight."""

    def f(s):
        d = s - rho
        if rho == 0.0:
            return s * math.exp(-s * s / (2 * l * l)) * math.sqrt(s) / (math.sqrt(2.0) * math.sinh(0.5 * s)) if s > 0 else 0.0
        den = math.sinh(rho) if d <= 0 else 2.0 * math.sinh(0.5 * (s + rho)) * math.sinh(0.5 * d) / d
        return s * math.exp(-s * s / (2 * l * l)) / math.sqrt(den)

    v, _ = quad(f, rho, rho + 40 * l + 40, weight="alg", wvar=(-0.5, 0), epsabs=0, epsrel=1e-13, limit=1000)
    return v


def h2_reference(rho, l):
    return _h2_raw(rho, l) / _h2_raw(0.0, l)


mp.mp.dps = 30


def _F(c, l):
    return mp.re(mp.exp(-mp.acosh(c) ** 2 / (2 * l * l)))


def _h2_c(c, l):
    g = lambda cc: _F(cc, l) * mp.acosh(cc) / (l * l * mp.sqrt(cc * cc - 1))
    return 2 * mp.quad(lambda w: g(c + w * w), [0, 0.5, 2, mp.inf])


def recursion_reference(D, rho, l):
    """k_{D+2} ~ -(1/sinh rho) d/drho k_D = -d/dc k_D, evaluated by mpmath differentiation in c."""
    if D % 2:
        m = (D - 1) // 2
        f = lambda c: (-1) ** m * mp.diff(lambda cc: _F(cc, l), c, m)
    else:
        m = (D - 2) // 2
        f = lambda c: (-1) ** m * mp.diff(lambda cc: _h2_c(cc, l), c, m)
    c0 = mp.mpf(1) + mp.mpf("1e-25")
    return float(mp.re(f(mp.cosh(mp.mpf(rho)) if rho > 0 else c0)) / mp.re(f(c0)))


# -- values -------------------------------------------------------------------------------------
@pytest.mark.parametrize("l", [0.1, 0.25, 0.5, 1.0, 2.0, 5.0])
def test_h2_matches_scipy_quad(l):
    k = HeatKernel(2, lengthscale=l)
    rhos = np.concatenate([[0.0, 1e-9, 1e-4, 0.013], np.linspace(0.05, 20.0, 45)])
    values = k.k_rho(torch.tensor(rhos, dtype=F64)).detach().numpy()
    for rho, v in zip(rhos, values):
        ref = h2_reference(float(rho), l)
        if ref > 1e-100:
            assert abs(v - ref) < 1e-10, (rho, v, ref)
            assert abs(v - ref) / ref < 1e-8, (rho, v, ref)


@pytest.mark.parametrize("l", [0.2, 1.0, 4.0])
def test_h1_h3_closed_forms(l):
    rho = torch.tensor([0.0, 1e-12, 1e-5, 0.01, 0.5, 2.0, 9.0, 25.0], dtype=F64)
    k1 = HeatKernel(1, lengthscale=l, outputscale=2.0).k_rho(rho)
    assert torch.allclose(k1, 2.0 * torch.exp(-rho**2 / (2 * l * l)), rtol=1e-13, atol=0)
    k3 = HeatKernel(3, lengthscale=l).k_rho(rho)
    ratio = torch.where(rho > 0, rho / torch.sinh(rho.clamp_min(1e-300)), torch.ones_like(rho))
    assert torch.allclose(k3, ratio * torch.exp(-rho**2 / (2 * l * l)), rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("D", [4, 5])
@pytest.mark.parametrize("l", [0.5, 1.5])
def test_higher_dimensions_match_recursion(D, l):
    k = HeatKernel(D, lengthscale=l)
    rhos = [0.0, 0.01, 0.4, 1.3, 3.0, 5.0]
    values = k.k_rho(torch.tensor(rhos, dtype=F64)).detach().numpy()
    for rho, v in zip(rhos, values):
        ref = recursion_reference(D, rho, l)
        assert abs(v - ref) <= 1e-9 * abs(ref) + 1e-13, (D, rho, v, ref)


def test_gram_matches_quadrature_and_is_normalized():
    """Entries of the Gram matrix against scipy quad at distances computed here from the Lorentz
    coordinates (rho = arccosh(x0 z0 - <xs, zs>)); k(X, Z) against k(Z, X)^T; the diagonal is sigma^2."""
    l, s2 = 0.7, 1.7
    k = HeatKernel(2, lengthscale=l, outputscale=s2)
    M = Lorentz(2)
    X, Z = M.random(50, scale=1.0), M.random(30, scale=1.0)
    K = k(X).detach()
    Kxz = k(X, Z).detach()
    Xn, Zn = X.numpy(), Z.numpy()
    rng = np.random.default_rng(0)
    for (A, B, G) in [(Xn, Xn, K), (Xn, Zn, Kxz)]:
        for i, j in zip(rng.integers(0, A.shape[0], 12), rng.integers(0, B.shape[0], 12)):
            c = A[i, 0] * B[j, 0] - A[i, 1:] @ B[j, 1:]
            rho = float(np.arccosh(max(c, 1.0)))
            ref = s2 * h2_reference(rho, l)
            assert abs(float(G[i, j]) - ref) < 1e-9, (i, j, rho, float(G[i, j]), ref)
    assert torch.allclose(Kxz, k(Z, X).detach().T, rtol=1e-13, atol=1e-300)
    assert torch.allclose(K.diagonal(), torch.full((50,), s2, dtype=F64), rtol=1e-14)


@pytest.mark.parametrize("D", [1, 2, 3, 4])
def test_gram_spd_and_symmetric(D):
    M = Lorentz(D)
    X = M.random(300, scale=1.5)
    for l in [0.3, 1.0, 2.0]:
        K = HeatKernel(D, lengthscale=l)(X).detach()
        assert torch.equal(K, K.T) or (K - K.T).abs().max() < 1e-15
        # positive definite: a Cholesky factorization with a negligible jitter succeeds
        torch.linalg.cholesky(K + 1e-9 * torch.eye(300, dtype=F64))
        assert torch.linalg.eigvalsh(K).min() > -1e-9


def test_far_points_gram():
    M = Lorentz(2)
    o = M.origin(40)
    v = torch.randn(40, 2, dtype=F64)
    v = v / v.norm(dim=-1, keepdim=True) * 12.0
    X = M.exp(o, M.from_local(o, v))
    K = HeatKernel(2, lengthscale=2.0)(X)
    assert torch.isfinite(K).all()
    assert torch.allclose(K.diagonal(), torch.ones(40, dtype=F64))


# -- gradients ----------------------------------------------------------------------------------
@pytest.mark.parametrize("D", [2, 3, 4])
def test_gradients_match_finite_differences(D):
    M = Lorentz(D)
    X = M.random(12, scale=1.0)
    Z = M.random(9, scale=1.0)
    k = HeatKernel(D, lengthscale=0.8, outputscale=1.3)
    W = torch.randn(12, 9, dtype=F64)

    def f(Xv, Zv):
        return (k(Xv, Zv) * W).sum()

    Xr, Zr = X.clone().requires_grad_(True), Z.clone().requires_grad_(True)
    f(Xr, Zr).backward()
    # directional derivative along a tangent direction, by central differences on the manifold
    U = M.from_local(X, torch.randn(12, D, dtype=F64))
    eps = 1e-5
    num = (f(M.exp(X, eps * U), Z) - f(M.exp(X, -eps * U), Z)) / (2 * eps)
    ana = (Xr.grad * U).sum()
    assert abs(num.item() - ana.item()) < 1e-7 * max(1.0, abs(ana.item()))
    # hyperparameters
    for p in (k.raw_lengthscale, k.raw_outputscale):
        k.zero_grad()
        f(X, Z).backward()
        g = p.grad.item()
        with torch.no_grad():
            p += eps
            up = f(X, Z).item()
            p -= 2 * eps
            dn = f(X, Z).item()
            p += eps
        assert abs((up - dn) / (2 * eps) - g) < 1e-7 * max(1.0, abs(g))


@pytest.mark.parametrize("D", [2, 3])
def test_gradients_finite_on_diagonal(D):
    M = Lorentz(D)
    X = M.random(100, scale=1.0)
    X = torch.cat([X, X[:5]])  # exact duplicates too
    Xr = X.clone().requires_grad_(True)
    k = HeatKernel(D)
    K = k(Xr)
    (K * torch.randn_like(K)).sum().backward()
    assert torch.isfinite(Xr.grad).all()
    assert torch.isfinite(k.raw_lengthscale.grad) and torch.isfinite(k.raw_outputscale.grad)


@pytest.mark.parametrize("D", [2, 3, 5])
def test_profile_derivatives(D):
    k = HeatKernel(D, lengthscale=0.9)
    rho = torch.tensor([0.05, 0.3, 1.0, 2.5, 6.0], dtype=F64)
    h = 1e-6
    num = (k.k_rho(rho + h) - k.k_rho(rho - h)) / (2 * h)
    assert torch.allclose(k.dk_over_rho(rho) * rho, num, rtol=1e-6, atol=1e-12)
    # k''(0) by a central second difference of the (even) profile
    h = 1e-3
    num2 = 2 * (k.k_rho(torch.tensor(h, dtype=F64)) - k.k_rho(torch.tensor(0.0, dtype=F64))) / h**2
    assert abs(k.k2_at_zero().item() - num2.item()) < 1e-5 * abs(num2.item())
    assert abs(k.dk_over_rho(torch.tensor(0.0, dtype=F64)).item() - k.k2_at_zero().item()) < 1e-9


def test_rbf_kernel():
    X, Z = torch.randn(10, 3, dtype=F64), torch.randn(7, 3, dtype=F64)
    k = RBFKernel(3, lengthscale=0.7, outputscale=2.0)
    ref = 2.0 * torch.exp(-torch.cdist(X, Z) ** 2 / (2 * 0.49))
    assert torch.allclose(k(X, Z), ref, rtol=1e-12)
    assert abs(k.k2_at_zero().item() + 2.0 / 0.49) < 1e-12
    Xr = X.clone().requires_grad_(True)
    (k(Xr, Z) * torch.arange(70, dtype=F64).reshape(10, 7)).sum().backward()
    Xa = X.clone().requires_grad_(True)
    (ref.new_tensor(2.0) * torch.exp(-((Xa[:, None] - Z[None]) ** 2).sum(-1) / (2 * 0.49)) * torch.arange(70, dtype=F64).reshape(10, 7)).sum().backward()
    assert torch.allclose(Xr.grad, Xa.grad, rtol=1e-10)


def test_parameters_positive_and_validated():
    k = HeatKernel(2, lengthscale=0.5, outputscale=3.0)
    assert abs(k.lengthscale.item() - 0.5) < 1e-15 and abs(k.outputscale.item() - 3.0) < 1e-14
    k.lengthscale = 2.0
    assert abs(k.lengthscale.item() - 2.0) < 1e-15
    with pytest.raises(GPHDMError, match="lengthscale"):
        HeatKernel(2, lengthscale=-1.0)
    with pytest.raises(GPHDMError, match="latent dimension"):
        HeatKernel(0)
    assert {n for n, _ in k.named_parameters()} == {"raw_lengthscale", "raw_outputscale"}


# -- the graph Matérn kernel (the taxonomy-based back-constraints' class kernel) ------------------
def _random_tree_laplacian(n, rng):
    A = np.zeros((n, n))
    for child in range(1, n):
        parent = int(rng.integers(child))
        A[parent, child] = A[child, parent] = 1.0
    return np.diag(A.sum(1)) - A


@pytest.mark.parametrize("nu, lengthscale", [(2.5, 1.5), (0.5, 0.3), (1.5, 4.0)])
def test_graph_matern_is_the_matrix_power_of_the_shifted_laplacian(nu, lengthscale):
    """k = (2 nu / kappa^2 I + L)^(-nu), scaled to mean variance 1, against scipy's matrix power."""
    from scipy.linalg import fractional_matrix_power

    from gphdm.kernels.graph import graph_matern_kernel

    L = _random_tree_laplacian(12, np.random.default_rng(3))
    ref = np.real(fractional_matrix_power(2 * nu / lengthscale ** 2 * np.eye(12) + L, -nu))
    ref = ref / np.mean(np.diag(ref))
    K = graph_matern_kernel(L, nu, lengthscale).numpy()
    assert np.allclose(K, ref, atol=1e-12, rtol=1e-10)
    assert np.allclose(K, K.T, atol=0) and np.linalg.eigvalsh(K).min() > 0


def test_graph_matern_on_one_edge_closed_form():
    """Two nodes: L has eigenvalues 0 and 2 (eigenvectors (1, 1)/sqrt 2, (1, -1)/sqrt 2)."""
    from gphdm.kernels.graph import graph_matern_kernel

    nu, kappa = 2.5, 1.5
    a, b = (2 * nu / kappa ** 2) ** -nu, (2 * nu / kappa ** 2 + 2) ** -nu
    K = graph_matern_kernel(np.array([[1.0, -1.0], [-1.0, 1.0]]), nu, kappa)
    assert torch.allclose(K, torch.tensor([[1.0, (a - b) / (a + b)], [(a - b) / (a + b), 1.0]], dtype=torch.float64),
                          atol=1e-14)
    with pytest.raises(GPHDMError, match="symmetric"):
        graph_matern_kernel(np.array([[1.0, -1.0], [0.0, 1.0]]))


def test_a_new_profile_is_one_class_and_runs_through_torch():
    """A profile the fused loops do not know (``residual_kind`` None): the inverse multiquadric times the
    Gaussian, (1 + rho^2)^c exp(-rho^2 / (2 l^2)), on R^2. Its Gram matrix against the formula and its
    gradients against finite differences (no KeyError from the fused loops' table)."""
    from gphdm.kernels.profiles import Profile
    from gphdm.kernels.stationary import StationaryKernel, use_fused

    c = -0.7

    class InverseMultiquadricGaussian(Profile):
        def coefficients(self, rho_max, l):
            return None

        def residual(self, rho, sinh_rho, l, coeffs):
            return c * torch.log1p(rho * rho), 2 * c * rho / (1 + rho * rho)

        def dlogk_dq_at_zero(self, l):
            return 2 * c - 1.0 / l**2

    k = StationaryKernel(Euclidean(2), InverseMultiquadricGaussian(), lengthscale=0.8, outputscale=1.5)
    X = torch.randn(12, 2, dtype=torch.float64)
    Z = torch.randn(7, 2, dtype=torch.float64)
    assert not use_fused(X, k.profile)
    r2 = torch.cdist(X, Z) ** 2
    expected = 1.5 * (1 + r2) ** c * torch.exp(-r2 / (2 * 0.8**2))
    assert torch.allclose(k(X, Z), expected, rtol=1e-12, atol=1e-14)
    Xg = X.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: k(x, Z), (Xg,), eps=1e-6, atol=1e-7)
