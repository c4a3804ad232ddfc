"""Scalar functions written to be exact and differentiable at their removable singularities."""

from __future__ import annotations

import math

import torch


def sinhc(r: torch.Tensor) -> torch.Tensor:
    """sinh(r) / r, with value 1 and finite gradients at r = 0."""
    small = r.abs() < 1e-4
    rs = torch.where(small, torch.ones_like(r), r)
    r2 = r * r
    return torch.where(small, 1.0 + r2 / 6.0 + r2 * r2 / 120.0, torch.sinh(rs) / rs)


def inv_sinhc(r: torch.Tensor) -> torch.Tensor:
    """r / sinh(r), with value 1 and finite gradients at r = 0 (0 for large r, no overflow)."""
    small = r.abs() < 1e-4
    rs = torch.where(small, torch.ones_like(r), r).abs()
    r2 = r * r
    # r / sinh r = 2 r exp(-r) / (1 - exp(-2r)), stable for large r
    big = 2.0 * rs * torch.exp(-rs) / (-torch.expm1(-2.0 * rs))
    return torch.where(small, 1.0 - r2 / 6.0 + 7.0 * r2 * r2 / 360.0, big)


def log_sinhc(r: torch.Tensor) -> torch.Tensor:
    """log(sinh(r) / r) for r >= 0, exact for tiny and huge r."""
    small = r < 1e-3
    rs = torch.where(small, torch.ones_like(r), r)
    r2 = r * r
    big = rs + torch.log(-torch.expm1(-2.0 * rs)) - math.log(2.0) - torch.log(rs)
    return torch.where(small, r2 / 6.0 - r2 * r2 / 180.0, big)


def log_sinh(r: torch.Tensor) -> torch.Tensor:
    """log(sinh(r)) for r > 0 without overflow."""
    return r + torch.log(-torch.expm1(-2.0 * r)) - math.log(2.0)


def safe_sqrt(x: torch.Tensor) -> torch.Tensor:
    """sqrt(max(x, 0)) whose gradient at 0 is 0 instead of inf."""
    pos = x > 0
    return torch.where(pos, torch.sqrt(torch.where(pos, x, torch.ones_like(x))), torch.zeros_like(x))


def safe_norm(v: torch.Tensor) -> torch.Tensor:
    """Euclidean norm over the last axis whose gradient at v = 0 is 0 instead of NaN."""
    return safe_sqrt((v * v).sum(-1))
