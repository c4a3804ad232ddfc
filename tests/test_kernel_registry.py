"""Kernels by name: a new kernel is one Profile subclass and one registry entry, and it trains, saves and
loads through the torch path (the fused loops do not know it)."""

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

import gphdm
from gphdm.datasets import hand_grasps
from gphdm.errors import GPHDMError, ModelFileError
from gphdm.kernels import registry
from gphdm.kernels import Profile, StationaryKernel, make_kernel, register_kernel
from gphdm.kernels.stationary import use_fused
from gphdm.manifolds import Euclidean, Lorentz

ALPHA = 1.5


class RationalQuadraticProfile(Profile):
    """(1 + rho^2 / (2 alpha l^2))^-alpha, a scale mixture of Gaussians (positive definite on R^D): the
    residual r = -alpha log(1 + rho^2 / (2 alpha l^2)) + rho^2 / (2 l^2), which the fused loops do not know."""

    residual_kind = None
    residual_uses_lengthscale = True

    def __init__(self, dim):
        self.dim = dim

    def coefficients(self, rho_max, l):
        return None

    def residual(self, rho, sinh_rho, l, coeffs):
        u = rho * rho / (2 * ALPHA * l * l)
        r = -ALPHA * torch.log1p(u) + rho * rho / (2 * l * l)
        dr = -rho / (l * l * (1 + u)) + rho / (l * l)
        return r, dr

    def dlogk_dq_at_zero(self, l):
        return -1.0 / l**2


def rational_quadratic(manifold, lengthscale, outputscale):
    if not isinstance(manifold, Euclidean):
        raise GPHDMError("the rational-quadratic test kernel is defined on R^D only")
    return StationaryKernel(manifold, RationalQuadraticProfile(manifold.dim), lengthscale, outputscale)


@pytest.fixture
def rq(monkeypatch):
    """The test kernel registered as 'test-rq' for one test (the registry restored afterwards)."""
    monkeypatch.setitem(registry.KERNELS, "test-rq", rational_quadratic)
    return "test-rq"


def test_registered_kernel_matches_its_closed_form_through_torch(rq):
    k = make_kernel(Euclidean(2), rq, lengthscale=0.7, outputscale=1.9)
    g = torch.Generator().manual_seed(0)
    X = torch.randn(9, 2, generator=g, dtype=torch.float64)
    Z = torch.cat([torch.randn(5, 2, generator=g, dtype=torch.float64), X[:2] + 1e-9])  # near-coincident rows
    assert not use_fused(X, k.profile)
    d2 = ((X[:, None, :] - Z[None, :, :]) ** 2).sum(-1)
    expected = 1.9 * (1 + d2 / (2 * ALPHA * 0.49)) ** -ALPHA
    assert torch.allclose(k(X, Z), expected, rtol=1e-12, atol=0)
    # the hand-written backward against finite differences, in the points and both hyperparameters
    Xg, Zg = X.clone().requires_grad_(), Z.clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda a, b: k(a, b), (Xg, Zg), eps=1e-6, atol=1e-7)
    W = torch.randn(9, 7, generator=g, dtype=torch.float64)
    (k(X, Z) * W).sum().backward()
    for raw in (k.raw_lengthscale, k.raw_outputscale):
        with torch.no_grad():
            grad, h = float(raw.grad), 1e-6
            raw += h
            up = float((k(X, Z) * W).sum())
            raw -= 2 * h
            down = float((k(X, Z) * W).sum())
            raw += h
        assert grad == pytest.approx((up - down) / (2 * h), rel=1e-7)


def test_model_takes_a_registered_kernel_by_name_and_keeps_it_in_its_file(rq, tmp_path, monkeypatch):
    data = hand_grasps(per_grasp=1).subset(range(3))
    m = gphdm.GPHDM(2, geometry="euclidean", kernel="Test-RQ")
    assert m.config["kernel"] == rq
    assert isinstance(m.kernel_y.profile, RationalQuadraticProfile) and isinstance(m.kernel_x.profile, RationalQuadraticProfile)
    m.fit(data, max_iterations=15, seed=0, progress=False)
    assert m.fit_info["gram"].startswith("torch reference")  # the record says the fused loops did not run
    # the likelihood the model computes is the Gaussian log-density under this kernel, written out here
    from gphdm.models.objective import map_objective_terms

    X = m.latent_matrix().detach()
    with torch.no_grad():
        loglik = float(map_objective_terms(m, X)["loglik"])
        l, s2, noise = float(m.kernel_y.lengthscale), float(m.kernel_y.outputscale), float(m.noise_y)
    Y = m.Y.numpy()
    d2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1).numpy()
    C = s2 * (1 + d2 / (2 * ALPHA * l * l)) ** -ALPHA + noise * np.eye(len(Y))
    expected = sum(multivariate_normal(np.zeros(len(Y)), C).logpdf(Y[:, j]) for j in range(Y.shape[1]))
    assert loglik == pytest.approx(expected, rel=1e-9)
    m.save(tmp_path / "rq.pt")
    back = gphdm.load(tmp_path / "rq.pt")
    assert back.config["kernel"] == rq and isinstance(back.kernel_y.profile, RationalQuadraticProfile)
    assert torch.allclose(back.predict(X[:5])[0], m.predict(X[:5])[0], rtol=1e-12, atol=1e-14)
    monkeypatch.delitem(registry.KERNELS, rq)  # another session that did not register it
    with pytest.raises(ModelFileError, match="test-rq.*register_kernel"):
        gphdm.load(tmp_path / "rq.pt")


def test_kernel_names_are_checked_where_they_are_given(rq):
    with pytest.raises(GPHDMError, match="kernel must be one of 'heat', 'test-rq', got 'matern'"):
        gphdm.GPHDM(2, kernel="matern")
    with pytest.raises(GPHDMError, match="R\\^D only"):
        gphdm.GPHDM(2, kernel=rq)  # its builder refuses the hyperbolic latent space
    with pytest.raises(GPHDMError, match="already registered"):
        register_kernel("heat", rational_quadratic)
    with pytest.raises(GPHDMError, match="callable"):
        register_kernel("other", 3)

    class SplineThatSaysItUsesL(RationalQuadraticProfile):
        closed_form = False
    with pytest.raises(GPHDMError, match="closed-form residuals"):
        StationaryKernel(Euclidean(2), SplineThatSaysItUsesL(2))
    registry.KERNELS["test-rq"] = lambda manifold, l, s: StationaryKernel(Euclidean(manifold.dim + 1), RationalQuadraticProfile(3), l, s)
    with pytest.raises(GPHDMError, match="built on"):
        make_kernel(Euclidean(2), rq)


def test_the_default_kernel_is_each_geometrys_squared_exponential():
    h = make_kernel(Lorentz(2))
    e = make_kernel(Euclidean(3), "heat")
    assert type(h).__name__ == "HeatKernel" and h.dim == 2
    assert type(e).__name__ == "RBFKernel" and e.dim == 3
    assert gphdm.GPHDM(2).config["kernel"] == "heat"
