"""Identities of the Lorentz and Euclidean geometries on random points, near and far from the origin."""

import math

import pytest
import torch

from gphdm.errors import GPHDMError
from gphdm.manifolds import Euclidean, Lorentz

F64 = torch.float64


def far_points(M, n, lo, hi, gen=None):
    """Points at distance uniformly in [lo, hi] from the origin, random directions."""
    o = M.origin(n)
    v = torch.randn(n, M.dim, dtype=F64, generator=gen)
    v = v / v.norm(dim=-1, keepdim=True) * (lo + (hi - lo) * torch.rand(n, 1, dtype=F64, generator=gen))
    return M.exp(o, M.from_local(o, v))


@pytest.fixture(params=[1, 2, 3, 5])
def lorentz(request):
    return Lorentz(request.param)


def test_points_on_manifold_and_far_distances(lorentz):
    M = lorentz
    x = far_points(M, 500, 10.0, 15.0)
    assert M.constraint_violation(x).max() < 1e-10
    d = M.pointwise_dist(x, M.origin(500))
    assert d.min() > 10.0 - 1e-9 and d.max() < 15.0 + 1e-9
    # distance from the origin is arccosh(x0) exactly
    assert torch.allclose(d, torch.acosh(x[:, 0]), rtol=1e-12)


@pytest.mark.parametrize("lo,hi", [(0.0, 1e-6), (0.0, 3.0), (10.0, 15.0)])
def test_origin_distance_is_the_closed_form_over_any_batch_shape(lorentz, lo, hi):
    """origin_distance: arccosh(x0) on the hyperboloid (log(x0 + sqrt(x0^2 - 1)), the form exact near 1 through
    the spatial norm: asinh(|x_spatial|)), |x| in Euclidean space; the batch's shape is kept."""
    M = lorentz
    x = far_points(M, 60, lo, hi).reshape(3, 4, 5, -1)
    got = M.origin_distance(x)
    assert got.shape == (3, 4, 5)
    assert torch.allclose(got, torch.asinh(x[..., 1:].norm(dim=-1)), rtol=1e-10, atol=1e-15)
    E = Euclidean(M.dim)
    y = torch.randn(3, 4, M.dim, dtype=F64) * hi
    assert torch.allclose(E.origin_distance(y), y.norm(dim=-1), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("lo,hi,tol", [(0.0, 3.0, 1e-9), (10.0, 15.0, 1e-6)])
def test_exp_log_inverse(lorentz, lo, hi, tol):
    M = lorentz
    x = far_points(M, 400, lo, hi)
    ut = torch.randn(400, M.dim, dtype=F64) * 1.5
    z = M.exp(x, M.from_local(x, ut))
    assert M.constraint_violation(z).max() < 1e-10
    # Log(Exp(u)) = u, in local coordinates (the tangent space's own orthonormal frame)
    back = M.to_local(x, M.log(x, z))
    assert (back - ut).abs().max() < tol
    # Exp(Log(z)) = z, measured intrinsically
    assert M.pointwise_dist(M.exp(x, M.log(x, z)), z).max() < tol
    # |Log_x(z)| = dist(x, z)
    assert torch.allclose(M.norm(M.log(x, z), x), M.pointwise_dist(x, z), rtol=1e-9, atol=1e-9)


def test_exp_log_at_zero_and_near_pairs(lorentz):
    M = lorentz
    for lo, hi in [(0.0, 2.0), (10.0, 15.0)]:
        x = far_points(M, 300, lo, hi)
        assert M.log(x, x).abs().max() == 0.0
        assert torch.equal(M.exp(x, torch.zeros_like(x)), M.project_point(x))
        ut = torch.randn(300, M.dim, dtype=F64) * 1e-8
        z = M.exp(x, M.from_local(x, ut))
        d = M.pointwise_dist(x, z)
        # absolute accuracy at the resolution of the coordinates (eps * x0), relative 1e-6 near the origin
        err = (d - ut.norm(dim=-1)).abs()
        assert (err <= 1e-15 * x[:, 0] + 1e-6 * ut.norm(dim=-1)).all()
        dp = M.dist(x, z).diagonal()
        assert ((dp - ut.norm(dim=-1)).abs() <= 1e-15 * x[:, 0] + 1e-6 * ut.norm(dim=-1)).all()


def test_dist_matches_arccosh_for_moderate_distances(lorentz):
    M = lorentz
    x, z = far_points(M, 50, 0.0, 4.0), far_points(M, 60, 0.0, 4.0)
    ref = torch.acosh((-(x[:, None, :] * z[None, :, :] * M.metric_diag(x)).sum(-1)).clamp_min(1.0))
    d = M.dist(x, z)
    mask = ref > 1e-3
    assert torch.allclose(d[mask], ref[mask], rtol=1e-10)
    assert torch.allclose(d, M.dist(z, x).T)


def test_transport_preserves_inner_products_and_tangency(lorentz):
    M = lorentz
    for lo, hi in [(0.0, 3.0), (10.0, 12.0)]:
        x = far_points(M, 200, lo, hi)
        z = M.exp(x, M.from_local(x, torch.randn(200, M.dim, dtype=F64)))
        u = M.from_local(x, torch.randn(200, M.dim, dtype=F64))
        v = M.from_local(x, torch.randn(200, M.dim, dtype=F64))
        tu, tv = M.transport(x, z, u), M.transport(x, z, v)
        scale = 1.0 + x[:, 0] ** 2  # magnitude of the ambient products
        assert ((M.inner(tu, tv) - M.inner(u, v)).abs() / scale).max() < 1e-12
        assert ((M.inner(z, tu)).abs() / (scale * z[:, 0])).max() < 1e-12
        # transport of Log_x(z) is -Log_z(x)
        t = M.transport(x, z, M.log(x, z))
        assert (M.to_local(z, t) + M.to_local(z, M.log(z, x))).abs().max() < (1e-9 if hi < 5 else 1e-4)


def test_basis_orthonormal_and_projection(lorentz):
    M = lorentz
    x = far_points(M, 100, 0.0, 6.0)
    V = M.basis(x)
    G = torch.diag(M.metric_diag(x))
    eye = torch.eye(M.dim, dtype=F64)
    scale = (1.0 + x[:, 0] ** 2)[:, None, None]
    assert (((V.transpose(-1, -2) @ G @ V) - eye).abs() / scale).max() < 1e-12
    w = torch.randn(100, M.ambient_dim, dtype=F64)
    P = V @ V.transpose(-1, -2) @ G
    assert ((P @ w.unsqueeze(-1)).squeeze(-1) - M.proj(x, w)).abs().div(scale[..., 0]).max() < 1e-12
    # columns are the transported canonical basis
    o = M.origin(100)
    e = M.basis(o)
    for i in range(M.dim):
        col = M.transport(o, x, e[..., i])
        assert torch.allclose(col, V[..., i], atol=1e-10 * scale.max().item())
    # local coordinates: V^T G u and V u~ are inverse on tangent vectors
    u = M.proj(x, w)
    ut = (V.transpose(-1, -2) @ G @ u.unsqueeze(-1)).squeeze(-1)
    assert torch.allclose(M.to_local(x, u), ut, atol=1e-9)
    assert torch.allclose(M.from_local(x, ut), u, atol=1e-9)


def test_poincare_round_trip(lorentz):
    M = lorentz
    x = far_points(M, 100, 0.0, 8.0)
    p = M.to_poincare(x)
    assert (p.norm(dim=-1) < 1).all()
    assert torch.allclose(M.from_poincare(p), x, rtol=1e-9)


def test_gradients_finite_at_coincident_points(lorentz):
    M = lorentz
    x = far_points(M, 20, 0.0, 3.0).requires_grad_(True)
    u = torch.zeros_like(x, requires_grad=True)
    (M.exp(x, u).sum() + M.log(x, x.detach()).sum() + M.half_chordal_sq(x, x).sum()).backward()
    assert torch.isfinite(x.grad).all() and torch.isfinite(u.grad).all()


def test_euclidean_same_interface():
    M = Euclidean(3)
    x, z = torch.randn(10, 3, dtype=F64), torch.randn(12, 3, dtype=F64)
    assert torch.allclose(M.dist(x, z), torch.cdist(x, z))
    assert torch.allclose(M.exp(x, M.log(x, z[:10])), z[:10])
    assert torch.equal(M.basis(x)[0], torch.eye(3, dtype=F64))
    assert torch.equal(M.to_local(x, z[:10]), z[:10])
    assert M.volume_log_ratio(torch.tensor([1.0])).item() == 0.0


def test_volume_log_ratio_matches_closed_form():
    M = Lorentz(3)
    r = torch.tensor([1e-9, 1e-3, 0.5, 3.0, 40.0], dtype=F64)
    ref = torch.tensor([2 * math.log(v / math.sinh(v)) if v < 30 else 2 * (math.log(v) - v + math.log(2)) for v in r.tolist()], dtype=F64)
    assert torch.allclose(M.volume_log_ratio(r), ref, rtol=1e-12, atol=1e-15)


def test_check_points_errors():
    M = Lorentz(2)
    with pytest.raises(GPHDMError, match="shape"):
        M.check_points(torch.zeros(4, 2, dtype=F64), "start")
    with pytest.raises(GPHDMError, match="row 1"):
        M.check_points(torch.tensor([[1.0, 0, 0], [float("nan"), 0, 0]]), "X")
    with pytest.raises(GPHDMError, match="off the hyperbolic manifold"):
        M.check_points(torch.tensor([[2.0, 0.1, 0.0]]), "X")
    x = M.random(3)
    y = M.check_points(x + 1e-9)  # within tolerance: projected
    assert M.constraint_violation(y).max() < 1e-14
    with pytest.raises(GPHDMError, match="latent dimension"):
        Lorentz(0)


@pytest.mark.parametrize("geometry", ["hyperbolic", "lorentz", "euclidean"])
def test_point_from_values_reads_display_and_ambient_coordinates(geometry):
    """D display coordinates give the point whose to_poincare they are; ambient ones are checked on the
    manifold; a wrong count or a display point outside the ball is a GPHDMError naming the argument."""
    from gphdm.manifolds import make_manifold

    M = make_manifold(geometry, 2)
    p = torch.tensor([0.3, -0.4], dtype=torch.float64)
    x = M.point_from_values(p, "--start")
    torch.testing.assert_close(M.to_poincare(x), p, rtol=0, atol=1e-14)
    torch.testing.assert_close(M.point_from_values(x.clone(), "--start"), x, rtol=0, atol=1e-14)
    with pytest.raises(GPHDMError, match="--start: a latent point here needs"):
        M.point_from_values(torch.zeros(M.ambient_dim + 1, dtype=torch.float64), "--start")
    assert M.bounded_display == (geometry != "euclidean")
    if M.bounded_display:
        with pytest.raises(GPHDMError, match="--start: 2 numbers are read as Poincare-ball coordinates"):
            M.point_from_values(torch.tensor([0.8, 0.7], dtype=torch.float64), "--start")
        with pytest.raises(GPHDMError, match="off the hyperbolic manifold"):
            M.point_from_values(torch.tensor([1.0, 0.5, 0.5], dtype=torch.float64), "--start")
    else:
        far = torch.tensor([30.0, -40.0], dtype=torch.float64)
        torch.testing.assert_close(M.point_from_values(far, "--start"), far)
