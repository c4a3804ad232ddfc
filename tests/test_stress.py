"""The stress term's one-pass CPU loop (gphdm.models._fused_stress) against the torch path and differences."""

from __future__ import annotations

import pytest
import torch

import gphdm.models.stress as stress_module
from gphdm.manifolds import make_manifold
from gphdm.models._fused_stress import AVAILABLE
from gphdm.models.latents import from_chart

F64 = torch.float64
CASES = [("hyperbolic", 2), ("hyperbolic", 3), ("euclidean", 2), ("euclidean", 3)]
pytestmark = pytest.mark.skipif(not AVAILABLE, reason="numba is not installed: the torch path is the only one")


def _anchors(geometry, dim, n=120, scale=2.0, seed=0):
    """Random anchored points in the exponential chart (charts up to ``scale``), taxonomy-like distances."""
    M = make_manifold(geometry, dim)
    g = torch.Generator().manual_seed(seed)
    v = (torch.rand(n, dim, generator=g, dtype=F64) * 2 - 1) * scale
    G = torch.randint(0, 9, (n, n), generator=g).to(F64)
    G = torch.triu(G, 1)
    return M, v, G + G.T


def _value_and_grad(M, v, G, fused, monkeypatch):
    monkeypatch.setattr(stress_module, "FUSED", fused)
    v = v.clone().requires_grad_(True)
    value = stress_module.stress(M, from_chart(M, v), G)
    (grad,) = torch.autograd.grad(value, v)
    return float(value.detach()), grad


@pytest.mark.parametrize("geometry,dim", CASES)
def test_fused_stress_equals_the_torch_path_on_random_far_and_coincident_points(geometry, dim, monkeypatch):
    """Value and chart gradient of the loop equal the torch reference's (stress_terms) to rounding: random
    points, points far from the origin (chart coordinates up to 6, distances to the origin up to 6 sqrt(D)),
    and a pair of coincident points (which contributes no gradient in either)."""
    for scale, seed in ((2.0, 0), (6.0, 1)):
        M, v, G = _anchors(geometry, dim, scale=scale, seed=seed)
        v[5] = v[4]
        fused, g_fused = _value_and_grad(M, v, G, True, monkeypatch)
        torch_, g_torch = _value_and_grad(M, v, G, False, monkeypatch)
        assert abs(fused - torch_) <= 1e-12 * abs(torch_), (scale, fused, torch_)
        assert torch.allclose(g_fused, g_torch, rtol=0, atol=1e-10 * float(g_torch.abs().max())), \
            (scale, float((g_fused - g_torch).abs().max()))


@pytest.mark.parametrize("geometry,dim", CASES)
def test_fused_stress_near_coincident_points_and_central_differences(geometry, dim, monkeypatch):
    """Two anchors 1e-9 apart in the chart (the refined q): value and gradient as the torch path's to
    the pair's own rounding (its direction x_i - x_j is known to ~eps |x| / 1e-9); and on random points
    the gradient matches central differences of the value."""
    M, v, G = _anchors(geometry, dim, n=40, seed=2)
    v[7] = v[6] + 1e-9
    fused, g_fused = _value_and_grad(M, v, G, True, monkeypatch)
    torch_, g_torch = _value_and_grad(M, v, G, False, monkeypatch)
    assert abs(fused - torch_) <= 1e-12 * abs(torch_)
    assert torch.allclose(g_fused, g_torch, rtol=0, atol=1e-6 * float(g_torch.abs().max()))
    M, v, G = _anchors(geometry, dim, n=40, seed=3)
    _, grad = _value_and_grad(M, v, G, True, monkeypatch)
    h = 1e-6
    for i in range(0, v.numel(), 7):
        vp, vm = v.clone(), v.clone()
        vp.view(-1)[i] += h
        vm.view(-1)[i] -= h
        fd = (float(stress_module.stress(M, from_chart(M, vp), G)) - float(stress_module.stress(M, from_chart(M, vm), G))) / (2 * h)
        assert abs(fd - float(grad.view(-1)[i])) <= 1e-6 * (1 + abs(fd)), (i, fd, float(grad.view(-1)[i]))


def test_fused_stress_is_the_same_in_one_and_two_threads(monkeypatch):
    """The rows are split over the threads (400 rows: two blocks) and the parts summed in a fixed order: the
    value and the gradient the same to rounding, and the gradient the torch path's."""
    M, v, G = _anchors("hyperbolic", 2, n=400, seed=4)
    old = torch.get_num_threads()
    try:
        out = []
        for threads in (1, 2):
            torch.set_num_threads(threads)
            out.append(_value_and_grad(M, v, G, True, monkeypatch))
    finally:
        torch.set_num_threads(old)
    reference = _value_and_grad(M, v, G, False, monkeypatch)
    for value, grad in out:
        assert abs(value - reference[0]) <= 1e-12 * abs(reference[0]), (value, reference[0])
        assert torch.allclose(grad, reference[1], rtol=0, atol=1e-10 * float(reference[1].abs().max()))
    assert torch.allclose(out[0][1], out[1][1], rtol=0, atol=1e-13 * float(out[0][1].abs().max()))


def test_fused_stress_is_not_twice_differentiable_and_says_so():
    M, v, G = _anchors("hyperbolic", 2, n=10, seed=5)
    v.requires_grad_(True)
    with pytest.raises(NotImplementedError, match="FUSED = False"):
        torch.autograd.grad(stress_module.stress(M, from_chart(M, v), G), v, create_graph=True)
