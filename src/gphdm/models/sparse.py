"""A sparse (inducing-point) GP beside the exact one: Titsias' collapsed variational bound.

For training inputs X [N, A], targets Y [N, C] and M inducing points Z on the latent manifold, with
Q = K_fu K_uu^-1 K_uf, each column y with noise variance s contributes (Titsias 2009, the variational free
energy, "VFE")

    F(y) = log N(y; 0, Q + s I) - 1/(2 s) tr(K_ff - Q)  <=  log N(y; 0, K_ff + s I),

a lower bound on the exact log marginal of Eq. (8) (Sec. II) and of each latent dimension's term of the
dynamics prior (Eq. (17), Sec. III-B); equal to it when Z are the training inputs. It replaces the exact
term of the MAP objective (Eq. (22), Sec. III-C) when the model is built with ``gp="sparse"``. Computed
from L = chol(K_uu + eps I), A = L^-1 K_uf [M, N] and, per noise group, L_B = chol(I + A A' / s):

    log N(y; 0, Q + s I) = -1/2 [log|B| + N log s + y'y / s - |L_B^-1 A y|^2 / s^2 + N log 2 pi],

O(N M^2) time and O(N M) memory (A A' and A Y summed over blocks of rows in one autograd node with a
hand-written backward: :class:`_Statistics`). The trace term is what makes it a bound (DTC drops it and
is not one; FITC replaces it by a heteroscedastic diagonal and is known to under-estimate the noise and to
overfit the inducing points, Bauer et al. 2016): VFE's identities (equality at Z = X, monotone under adding
points) are testable against the exact GP, which is why it is the choice here.

The posterior is the optimal q(u) of the bound: with Sigma = (K_uu + K_uf K_fu / s)^-1,
mean(x) = k_xu Sigma K_uf y / s and var(x) = k_xx - k_xu K_uu^-1 k_ux + k_xu Sigma k_ux.

The inducing points are parameters of the GP, in the exponential chart at the origin like the free
latents (:mod:`gphdm.models.latents`), initialized by farthest-point sampling of the initial training
inputs and trained with the model. ``eps`` = ``INDUCING_JITTER`` times the outputscale is part of the
approximation (fixed, so the objective stays smooth); a larger jitter, when K_uu + eps I still fails to
factor, is recorded like every other (:func:`gphdm.models.gp.record_jitter`).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from gphdm._validate import integer
from gphdm.errors import GPHDMError
from gphdm.models.gp import cholesky_with_jitter, noise_groups
from gphdm.models.latents import chart_coords, from_chart
from gphdm.models.posterior import GaussianProcess, Posterior

#: The number of inducing points when ``inducing`` is not given (per GP; at most the number of inputs).
DEFAULT_INDUCING = 256
#: The bytes of K_fu's rows that the bound reduces at a time (:meth:`SparseGP._statistics`).
BLOCK_BYTES = 8 * 2 ** 20
#: K_uu's fixed diagonal jitter, relative to the kernel's outputscale.
INDUCING_JITTER = 1e-8


def farthest_points(manifold, X: torch.Tensor, m: int) -> torch.Tensor:
    """Indices of ``m`` rows of X [N, A] by greedy farthest-point sampling, starting from the row farthest from
    the first one (an extreme point); deterministic."""
    with torch.no_grad():
        n = X.shape[0]
        d = manifold.pointwise_dist(X, X[:1].expand_as(X))
        chosen = [int(torch.argmax(d))]
        d = manifold.pointwise_dist(X, X[chosen[0]].expand_as(X))
        for _ in range(min(m, n) - 1):
            i = int(torch.argmax(d))
            chosen.append(i)
            d = torch.minimum(d, manifold.pointwise_dist(X, X[i].expand_as(X)))
    return torch.as_tensor(chosen, dtype=torch.long)


class _Statistics(torch.autograd.Function):
    """(A A', A Y) [M, M], [M, C] from L [M, M] (lower), Y [N, C] and K_fu [N, M] given as blocks of rows,
    A = L^-1 K_uf. The forward forms A' = K_fu L^-T block by block (one triangular solve each; see
    :meth:`SparseGP._statistics` for why) and sums A'' A' and A'' Y. With G_P and G_AY the gradients of the
    outputs and S = G_P + G_P', the gradient with respect to A' is A' S + Y G_AY', so

        dK_fu = (A' S + Y G_AY') L^-1 = K_fu (L^-T S L^-1) + Y (G_AY' L^-1),   dY = A' G_AY = K_fu (L^-T G_AY),
        dL = -tril(L^-T (S A A' + G_AY (A Y)')),

    the last from dA' = -A' dL' L^-T and (A' S + Y G_AY')' A' = S A A' + G_AY (A Y)'. The M x M factors
    (L^-T S L^-1, L^-T G_AY, dL) are formed once for all blocks; each block's backward is then one
    N_b x M x M product. The first two read K_fu instead of solving with A' S, so A' need not be kept: their
    rounding is relative to |K_fu| |L^-T S L^-1|, at most cond(L) times the product's, ~1e-11 relative for
    cond(K_uu) ~ 1e10 (a gradient; the forward's A A', which must stay positive semi-definite to rounding,
    keeps the solve). Autograd through the solve and the products made four N x M x M operations, and copies
    and sums of N x M arrays besides."""

    @staticmethod
    def forward(ctx, L, Y, *blocks):
        P = AY = None
        a = 0
        for Kfu in blocks:
            At = torch.linalg.solve_triangular(L, Kfu.T, upper=False).T  # [N_b, M], K_fu's own layout
            Pb, AYb = At.T @ At, At.T @ Y[a:a + Kfu.shape[0]]
            P, AY = (Pb, AYb) if P is None else (P + Pb, AY + AYb)
            a += Kfu.shape[0]
        P = 0.5 * (P + P.T)
        ctx.save_for_backward(L, Y, P, AY, *blocks)
        return P, AY

    @staticmethod
    def backward(ctx, gP, gAY):
        L, Y, P, AY, *blocks = ctx.saved_tensors
        S = gP + gP.T
        R = torch.linalg.solve_triangular(L.T, gAY, upper=True)  # L^-T G_AY
        gL = gY = None
        if ctx.needs_input_grad[0]:
            gL = -torch.tril(torch.linalg.solve_triangular(L.T, S @ P + gAY @ AY.T, upper=True))
        if ctx.needs_input_grad[1]:
            gY = torch.cat([K @ R for K in blocks])
        gK = [None] * len(blocks)
        if any(ctx.needs_input_grad[2:]):
            W = torch.linalg.solve_triangular(L.T, torch.linalg.solve_triangular(L.T, S, upper=True).T, upper=True)
            a = 0
            for i, K in enumerate(blocks):  # W = L^-T S L^-1 (symmetric)
                gK[i] = torch.addmm(Y[a:a + K.shape[0]] @ R.T, K, W) if ctx.needs_input_grad[2 + i] else None
                a += K.shape[0]
        return (gL, gY, *gK)


class SparsePosterior(Posterior):
    """The VFE posterior (the module's docstring): factors L of K_uu + eps I and L_B,g of I + A A' / s_g."""

    def __init__(self, kernel, inducing, targets, noise, chol_uu, chol_b, weights):
        self.kernel, self.inputs, self.targets, self.noise = kernel, inducing, targets, noise
        self.chol_uu, self.chol_b = chol_uu, chol_b
        self.weights = weights  # [M, C]

    def reduce(self, cross, group=0):
        W1 = torch.linalg.solve_triangular(self.chol_uu, cross.T, upper=False)
        W2 = torch.linalg.solve_triangular(self.chol_b[group], W1, upper=False)
        return [(1.0, W1), (-1.0, W2)]


class SparseGP(GaussianProcess):
    """Titsias' collapsed bound with ``inducing`` inducing points (default ``DEFAULT_INDUCING``)."""

    name = "sparse"

    def __init__(self, inducing: int | None = None):
        super().__init__()
        self.n_inducing = DEFAULT_INDUCING if inducing is None else integer(inducing, "inducing", 1)
        self.manifold = None
        self.coords = None

    def describe(self) -> str:
        m = self.n_inducing if self.coords is None else self.coords.shape[0]
        return f"sparse (Titsias VFE bound, {m} inducing points)"

    def prepare(self, manifold, n_inputs: int, device=None) -> None:
        m = min(self.n_inducing, int(n_inputs))
        self.manifold = manifold
        if self.coords is None or self.coords.shape[0] != m:
            self.coords = nn.Parameter(torch.zeros(m, manifold.dim, dtype=torch.float64, device=device))

    def initialize(self, X0: torch.Tensor) -> None:
        idx = farthest_points(self.manifold, X0, self.coords.shape[0])
        with torch.no_grad():
            self.coords.copy_(chart_coords(self.manifold, X0[idx.to(X0.device)]))

    def inducing_points(self) -> torch.Tensor:
        """Z [M, A] on the manifold (differentiable in the parameter)."""
        if self.coords is None:
            raise RuntimeError("SparseGP.prepare() was not called (no data attached)")
        return from_chart(self.manifold, self.coords)

    def _chol_uu(self, kernel, Z, what):
        """L = chol(K_uu + eps I) (differentiable)."""
        Kuu = kernel(Z)
        eps = INDUCING_JITTER * kernel.outputscale
        Kuu = 0.5 * (Kuu + Kuu.T) + eps * torch.eye(Z.shape[0], dtype=Z.dtype, device=Z.device)
        L, _ = cholesky_with_jitter(Kuu, f"{what} (inducing points)")
        return L

    def factor(self, kernel, Z, X, what):
        """(L, A') with L = chol(K_uu + eps I) and A' = K_fu L^-T [N, M] (differentiable)."""
        L = self._chol_uu(kernel, Z, what)
        return L, torch.linalg.solve_triangular(L, kernel(X, Z).T, upper=False).T

    def _statistics(self, kernel, Z, X, Y, what):
        """(L, A A', A Y) with A = L^-1 K_uf formed explicitly: A A' is then positive semi-definite to
        rounding. The cheaper L^-1 (K_uf K_fu) L^-T is not: with inducing points closer than the lengthscale
        K_uu's condition number reaches ~1e10, its rounding errors exceed the dynamics noise and I + A A' / s
        fails to factor (measured: a 2-D GPHDM on the built-in data, M = 256, stopped at iteration 317 on a
        failed line search after 16 jitter escalations).

        K_fu in blocks of ``BLOCK_BYTES`` of its rows, reduced by one autograd node (:class:`_Statistics`):
        the memory is still O(N M), but in arrays of a few MB, which the C allocator mostly reuses from one
        evaluation to the next, and which stay in cache. Whole N x M arrays are fresh pages at every
        evaluation: at N = 19,860, M = 256 ~200,000 page faults per evaluation, and turning glibc's mmap off
        for the process took that evaluation from 0.63 s to 0.45 s (2026-12-20,
        benchmarks/results/scaling-sparse-2026-12-20.md); in 8 MB blocks 18,000-50,000 faults."""
        L = self._chol_uu(kernel, Z, what)
        rows = max(64, BLOCK_BYTES // (8 * Z.shape[0]))
        AAt, AY = _Statistics.apply(L, Y, *kernel.row_blocks(X, Z, rows))
        return L, AAt, AY

    def log_marginal(self, kernel, X, Y, noise, what):
        N, C = Y.shape
        Z = self.inducing_points()
        _, AAt, AY = self._statistics(kernel, Z, X, Y, what)
        eye = torch.eye(Z.shape[0], dtype=X.dtype, device=X.device)
        trace_gap = kernel.diag(X).sum() - torch.diagonal(AAt).sum()  # tr(K_ff - Q) >= 0
        value = X.new_zeros(())
        for s, cols in noise_groups(noise, C):
            Yc = Y[:, cols]
            c = Yc.shape[1]
            LB, _ = cholesky_with_jitter(eye + AAt / s, f"{what} (sparse bound)")
            b = torch.linalg.solve_triangular(LB, AY[:, cols], upper=False) / s
            logdet = 2.0 * torch.log(torch.diagonal(LB)).sum() + N * torch.log(s)
            quad = (Yc * Yc).sum() / s - (b * b).sum()
            value = value - 0.5 * (c * logdet + quad + N * c * math.log(2.0 * math.pi)) - 0.5 * c * trace_gap / s
        return value

    def posterior(self, kernel, X, Y, noise, what):
        if noise.dim() == 1 and noise.shape[0] != Y.shape[1]:
            raise GPHDMError(f"{what}: {noise.shape[0]} noise variances for {Y.shape[1]} target columns")
        with torch.no_grad():
            X, Y, noise = X.detach(), Y.detach(), noise.detach()
            Z = self.inducing_points().detach()
            L, AAt, AY = self._statistics(kernel, Z, X, Y, what)
            eye = torch.eye(Z.shape[0], dtype=X.dtype, device=X.device)
            chol_b, weights = [], []
            for s, cols in noise_groups(noise, Y.shape[1]):
                LB, _ = cholesky_with_jitter(eye + AAt / s, f"{what} (sparse posterior)")
                b = torch.linalg.solve_triangular(LB, AY[:, cols], upper=False) / s
                w = torch.linalg.solve_triangular(L.T, torch.linalg.solve_triangular(LB.T, b, upper=True), upper=True)
                chol_b.append(LB)
                weights.append(w)
        return SparsePosterior(kernel, Z, Y, noise, L, chol_b, torch.cat(weights, 1))
