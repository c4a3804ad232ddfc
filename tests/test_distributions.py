"""The wrapped Gaussian integrates to one (independent Poincare-disk quadrature) and matches its moments."""

import math

import numpy as np
import pytest
import torch
from scipy import integrate
from scipy.stats import multivariate_normal

from gphdm.distributions import WrappedNormal, standard_wrapped_log_prob
from gphdm.manifolds import Euclidean, Lorentz

F64 = torch.float64


def test_wrapped_normal_integrates_to_one_in_h2():
    M = Lorentz(2)
    mu = M.exp(M.origin(), M.from_local(M.origin(), torch.tensor([0.6, -0.3], dtype=F64)))
    cov = torch.tensor([[0.3, 0.1], [0.1, 0.2]], dtype=F64)
    wn = WrappedNormal(M, mu, cov)

    # integrate the density over the Poincare disk with the hyperbolic area element 4 / (1 - |p|^2)^2
    def f(r, th):
        p = torch.tensor([[r * math.cos(th), r * math.sin(th)]], dtype=F64)
        x = M.from_poincare(p)
        return math.exp(wn.log_prob(x).item()) * 4.0 / (1.0 - r * r) ** 2 * r

    total, err = integrate.dblquad(lambda r, th: f(r, th), 0, 2 * math.pi, 0, 0.999, epsabs=1e-7, epsrel=1e-7)
    assert abs(total - 1.0) < 1e-4


def test_log_prob_against_scipy_and_volume_term():
    M = Lorentz(3)
    mu = M.random(1, scale=0.8)[0]
    A = torch.randn(3, 3, dtype=F64)
    cov = A @ A.T + 0.5 * torch.eye(3, dtype=F64)
    wn = WrappedNormal(M, mu, cov)
    x = M.random(20, scale=1.2)
    u = M.log(mu.expand_as(x), x)
    V = M.basis(mu)
    G = torch.diag(M.metric_diag(mu))
    ut = (V.T @ G @ u.T).T
    r = ut.norm(dim=-1)
    ref = multivariate_normal(np.zeros(3), cov.numpy()).logpdf(ut.numpy()) + 2 * np.log(r.numpy() / np.sinh(r.numpy()))
    assert np.allclose(wn.log_prob(x).numpy(), ref, rtol=1e-10)
    iso = WrappedNormal(M, M.origin(), torch.eye(3, dtype=F64))
    assert torch.allclose(standard_wrapped_log_prob(M, x), iso.log_prob(x), rtol=1e-12)


@pytest.mark.parametrize("geometry", [Lorentz(2), Euclidean(2)])
def test_samples_match_moments(geometry):
    M = geometry
    mu = M.random(1, scale=1.0)[0]
    cov = torch.tensor([[0.4, -0.15], [-0.15, 0.25]], dtype=F64)
    g = torch.Generator().manual_seed(3)
    x = WrappedNormal(M, mu, cov).sample(40000, generator=g)
    assert M.constraint_violation(x).max() < 1e-10
    ut = M.to_local(mu.expand_as(x), M.log(mu.expand_as(x), x))
    assert ut.mean(0).abs().max() < 0.015
    assert (torch.cov(ut.T) - cov).abs().max() < 0.015
