"""Exact Gaussian-process marginal likelihoods with a hand-written backward pass (paper Eq. (8), Sec. II).

log N(Y; 0, K) = -1/2 [Dy log|K| + tr(K^-1 Y Y^T) + N Dy log 2 pi] over the Dy columns of Y.
The gradient dK = 1/2 (alpha alpha^T - Dy K^-1), alpha = K^-1 Y, comes from one Cholesky factor and
one Cholesky inverse: about three forward factorizations in all, where autograd through
``torch.linalg.cholesky`` costs about eight. The noise variance is added inside (no extra N x N
copy in the autograd graph), one factorization per distinct noise (the dynamics prior has one
per latent dimension).
"""

from __future__ import annotations

import contextlib
import math

import torch

from gphdm.errors import NumericalError

JITTERS = (0.0, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2)


class JitterRecord:
    """What :func:`cholesky_with_jitter` had to add while a :func:`record_jitter` block was open, and the
    posterior variances that came out below 0 by rounding and were clamped to 0 (``clamped``, and the most
    negative value, ``most_negative``)."""

    def __init__(self):
        self.count = 0
        self.max = 0.0
        self.where: set[str] = set()
        self.clamped = 0
        self.most_negative = 0.0

    def note(self, jitter: float, what: str) -> None:
        self.count += 1
        self.max = max(self.max, float(jitter))
        self.where.add(what)

    def note_clamp(self, count: int, most_negative: float) -> None:
        self.clamped += int(count)
        self.most_negative = min(self.most_negative, float(most_negative))


def note_clamped_variances(raw: torch.Tensor) -> torch.Tensor:
    """``raw`` (posterior variances) clamped at 0, the clamped entries counted in every open
    :func:`record_jitter` block."""
    negative = raw < 0
    if _RECORDS and bool(negative.any()):
        count, low = int(negative.sum()), float(raw.detach().min())
        for rec in _RECORDS:
            rec.note_clamp(count, low)
    return raw.clamp_min(0.0)


_RECORDS: list[JitterRecord] = []


@contextlib.contextmanager
def record_jitter():
    """Collect every jitter added to a kernel matrix inside the block (training, prediction)."""
    rec = JitterRecord()
    _RECORDS.append(rec)
    try:
        yield rec
    finally:
        _RECORDS.remove(rec)


@contextlib.contextmanager
def separate_jitter():
    """Like :func:`record_jitter`, but the jitter added inside is hidden from the blocks already open
    (the training preconditioner's factorizations, reported apart from the objective's)."""
    saved = list(_RECORDS)
    _RECORDS.clear()
    rec = JitterRecord()
    _RECORDS.append(rec)
    try:
        yield rec
    finally:
        _RECORDS.clear()
        _RECORDS.extend(saved)


def _finite(A: torch.Tensor) -> bool:
    """No NaN or inf in A (one reduction: a non-finite entry makes the sum non-finite)."""
    return bool(torch.isfinite(A.sum()))


def cholesky_with_jitter(K: torch.Tensor, what: str = "kernel matrix"):
    """Lower Cholesky factor of K, adding escalating jitter (relative to the mean diagonal) on failure.

    Returns (L, jitter). A jitter is reported to every open :func:`record_jitter` block (never silent).
    Raises :class:`NumericalError` naming ``what`` if even 1e-2 fails or K has non-finite entries.
    """
    if not _finite(K):
        raise NumericalError(f"{what} has non-finite entries (NaN or inf): the parameters diverged")
    L, info = torch.linalg.cholesky_ex(K)
    if int(info) == 0:
        return L, 0.0
    return _with_jitter(K, K.detach().diagonal(), what)


def _with_jitter(K, diag, what):
    scale = diag.mean().abs().clamp_min(1e-300)
    eye = torch.eye(K.shape[-1], dtype=K.dtype, device=K.device)
    for rel in JITTERS[1:]:
        jitter = float(rel * scale)
        L, info = torch.linalg.cholesky_ex(K + jitter * eye)
        if int(info) == 0:
            for rec in _RECORDS:
                rec.note(jitter, what)
            return L, jitter
    raise NumericalError(f"Cholesky factorization of the {what} failed even with jitter {JITTERS[-1]:g} x mean diagonal")


def _plus_noise(K: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """A fresh copy of K + noise I (K itself untouched)."""
    A = K.detach().clone()
    A.diagonal().add_(noise.detach())
    return A


def _factor_with_noise(K: torch.Tensor, noise: torch.Tensor, what: str):
    """Cholesky factor of the symmetric K + noise I, factored in place in one fresh buffer (K is checked
    finite by the caller).

    The buffer is handed to LAPACK transposed: a symmetric row-major matrix is its own column-major
    transpose, so no layout copy is made (torch copies a row-major ``out`` through a column-major
    temporary, which cost as much as half the factorization at N ~ 1,300). The factor L is the
    column-major lower triangle, which the in-place inverse of the backward takes without a copy too
    (``torch.cholesky_solve`` still clones it: a few ms at N ~ 1,300).
    """
    A = _plus_noise(K, noise).mT
    info = torch.empty((), dtype=torch.int32, device=K.device)
    L, info = torch.linalg.cholesky_ex(A, out=(A, info))
    if int(info) == 0:
        return L, 0.0
    B = _plus_noise(K, noise)  # A was overwritten by the failed factorization
    return _with_jitter(B, B.diagonal().clone(), what)


def noise_groups(noise: torch.Tensor, n_columns: int):
    """Columns that share one noise variance: [(variance, column slice)]."""
    if noise.dim() == 0:
        return [(noise, slice(0, n_columns))]
    return [(noise[d], slice(d, d + 1)) for d in range(n_columns)]


class _GaussianLogLik(torch.autograd.Function):
    """sum over columns of log N(Y[:, c]; 0, K + s_c I), one factorization per distinct noise s_c."""

    @staticmethod
    def forward(ctx, K, Y, noise, what):
        N, D = Y.shape
        if not _finite(K):
            raise NumericalError(f"{what} has non-finite entries (NaN or inf): the parameters diverged")
        value = -0.5 * N * D * math.log(2.0 * math.pi)
        factors = []
        for s, cols in noise_groups(noise, D):
            L, _ = _factor_with_noise(K, s, what)
            Yc = Y[:, cols]
            alpha = torch.cholesky_solve(Yc, L)
            logdet = 2.0 * torch.log(torch.diagonal(L)).sum()
            value = value - 0.5 * (Yc.shape[1] * logdet + (Yc * alpha).sum())
            factors.append((L, alpha))
        ctx.factors = factors
        ctx.noise_shape = noise.shape
        ctx.D = D
        return torch.as_tensor(value, dtype=K.dtype, device=K.device)

    @staticmethod
    def backward(ctx, g):
        """dK = 1/2 sum_c (alpha_c alpha_c^T - K_c^-1), from one Cholesky inverse per factorization."""
        gK = gY = gnoise = None
        factors = ctx.factors
        if ctx.needs_input_grad[0] or ctx.needs_input_grad[2]:
            gnoise = []
            for L, alpha in factors:
                part = torch.cholesky_inverse(L, out=L)  # L is not needed again: invert in place
                part.mul_(-0.5 * alpha.shape[1])
                part.addmm_(alpha, alpha.T, alpha=0.5)
                gnoise.append(part.diagonal().sum())
                if gK is None:
                    gK = part
                else:
                    gK.add_(part)
            gK.mul_(g)
            gnoise = g * torch.stack(gnoise).reshape(ctx.noise_shape)
        if ctx.needs_input_grad[1]:
            gY = -g * torch.cat([alpha for _, alpha in factors], dim=1)
        ctx.factors = None
        return gK, gY, gnoise, None


def gaussian_log_likelihood(K: torch.Tensor, Y: torch.Tensor, what: str = "kernel matrix",
                            noise: torch.Tensor | None = None) -> torch.Tensor:
    """sum_d log N(Y[:, d]; 0, K + noise_d I) for K [N, N] and Y [N, Dy]; differentiable in all three.

    ``noise`` is one variance shared by every column (a 0-d tensor; one factorization), one per column
    ([Dy]; one factorization each), or None when K already holds the noise.
    """
    if noise is None:
        noise = torch.zeros((), dtype=K.dtype, device=K.device)
    return _GaussianLogLik.apply(K, Y, noise, what)


def with_noise(K: torch.Tensor, variance: torch.Tensor) -> torch.Tensor:
    """K + variance * I."""
    return K + variance * torch.eye(K.shape[-1], dtype=K.dtype, device=K.device)
