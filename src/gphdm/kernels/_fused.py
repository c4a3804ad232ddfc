"""One-pass CPU Gram matrices of the stationary kernels (numba), the fast path of :class:`_Gram`.

The plain torch path (``gphdm.kernels.stationary.log_kappa`` on a precomputed q) makes some forty
passes over every N x M array in the forward and backward of one Gram matrix; each pass at
N = M = 1,346 moves 14 MB, so the elementwise work cost several times the Cholesky factorizations
it feeds. These loops compute the same quantities entry by entry, in one pass each way:

- forward: q = (1/2)|x - z|_G^2 (with the same refinement of nearly coincident points as
  :meth:`gphdm.manifolds.Manifold.half_chordal_sq`), rho and dq/drho, the residual r(rho) (zero, the
  closed form of H^3, or the quintic Hermite spline), K = sigma^2 exp(r - rho^2 / 2 l^2) and
  d log K / dq;
- backward: dL/dq = g K d log K / dq, and the sums that the outputscale, the lengthscale and the
  spline coefficients need (the coefficients' gradient is a weighted histogram over the intervals).

The torch path stays the reference: the tests compare both on random, far and coincident points.
"""

from __future__ import annotations

import math


try:  # numba is a dependency; without it (or off the CPU) the torch path is used
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

AVAILABLE = numba is not None

#: Residual kinds: zero (H^1, R^D), the closed form log(rho / sinh rho) of H^3, the spline of every other H^D.
ZERO, H3, SPLINE = 0, 1, 2
#: Geometries.
LORENTZ, EUCLIDEAN = 0, 1

_POOL = None
_POOL_SIZE = 0


def in_row_blocks(n_rows: int, work, triangular: bool = False):
    """Run ``work(a, b)`` on row blocks [a, b) in torch's number of threads (the loops release the GIL).

    Returns the list of the blocks' results, in row order. The blocks are fixed by ``n_rows`` and
    the thread count, so the sums they return are added in the same order on every call.
    """
    global _POOL, _POOL_SIZE
    import torch

    threads = max(1, min(int(torch.get_num_threads()), 8))
    if threads == 1 or n_rows < 256:
        return [work(0, n_rows)]
    if _POOL is None or _POOL_SIZE < threads:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="gphdm-gram")
        _POOL_SIZE = threads
    if triangular:  # row i holds n - i entries: blocks of equal area
        edges = [n_rows - int(round(n_rows * math.sqrt(1.0 - t / threads))) for t in range(threads + 1)]
    else:
        edges = [n_rows * t // threads for t in range(threads + 1)]
    futures = [_POOL.submit(work, a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    return [f.result() for f in futures]


FASTMATH = {"contract", "arcp", "nsz", "afn"}

if AVAILABLE:
    _jit = numba.njit(cache=True, nogil=True, fastmath=FASTMATH)
    _inline = numba.njit(cache=True, nogil=True, inline="always", fastmath=FASTMATH)

    @_inline
    def _q_pair(X, Z, i, j, geometry, refine):
        A = X.shape[1]
        if geometry == LORENTZ:
            inner = -X[i, 0] * Z[j, 0]
            for a in range(1, A):
                inner += X[i, a] * Z[j, a]
            q = -inner - 1.0
            if q < refine * (X[i, 0] * X[i, 0]) * (Z[j, 0] * Z[j, 0]):
                # the polar form: 2 sinh^2((a - b)/2) + |x_s||z_s||theta - phi|^2 / 2, no cancellation
                nx = 0.0
                nz = 0.0
                for a in range(1, A):
                    nx += X[i, a] * X[i, a]
                    nz += Z[j, a] * Z[j, a]
                nx = math.sqrt(nx)
                nz = math.sqrt(nz)
                sx = nx if nx > 0.0 else 1.0
                sz = nz if nz > 0.0 else 1.0
                gap = 0.0
                for a in range(1, A):
                    t = X[i, a] / sx - Z[j, a] / sz
                    gap += t * t
                h = math.sinh(0.5 * (math.asinh(nx) - math.asinh(nz)))
                q = 2.0 * h * h + 0.5 * nx * nz * gap
        else:
            xx = 0.0
            zz = 0.0
            xz = 0.0
            for a in range(A):
                xx += X[i, a] * X[i, a]
                zz += Z[j, a] * Z[j, a]
                xz += X[i, a] * Z[j, a]
            q = 0.5 * xx + 0.5 * zz - xz
            if q < refine * (1.0 + xx) * (1.0 + zz):
                q = 0.0
                for a in range(A):
                    t = Z[j, a] - X[i, a]
                    q += t * t
                q *= 0.5
        return q if q > 0.0 else 0.0

    @_inline
    def _interval(rho, h, n):
        """(interval j of the spline, position s in it clipped to 1, unclipped position) at rho."""
        x = rho / h
        jf = math.floor(x)
        if jf < 0.0:
            jf = 0.0
        if jf > n - 1:
            jf = n - 1.0
        frac = x - jf
        return int(jf), (frac if frac < 1.0 else 1.0), frac

    @_inline
    def _residual(rho, w, kind, C, h):
        """(r, dr/drho) at rho."""
        if kind == ZERO:
            return 0.0, 0.0
        if kind == H3:
            r = math.log((rho + 1e-300) / (w + 1e-300))
            if rho < 1e-3:
                dr = -rho / 3.0 + rho * rho * rho / 45.0
            else:
                dr = 1.0 / rho - math.sqrt(1.0 + w * w) / w
            return r, dr
        j, s, frac = _interval(rho, h, C.shape[0])
        r = C[j, 5]
        dr = 5.0 * C[j, 5]
        for c in range(4, -1, -1):
            r = r * s + C[j, c]
            if c >= 1:
                dr = dr * s + c * C[j, c]
        if frac > 1.0:
            dr = 0.0
        return r, dr / h

    @_inline
    def _entry(X, Z, i, j, geometry, refine, kind, C, h, inv_l2, log_sigma2, dlogk0):
        q = _q_pair(X, Z, i, j, geometry, refine)
        if geometry == LORENTZ:
            w = math.sqrt(q * (q + 2.0))
            rho = math.log1p(q + w)
        else:
            rho = math.sqrt(2.0 * q)
            w = rho
        r, dr = _residual(rho, w, kind, C, h)
        k = math.exp(r - 0.5 * rho * rho * inv_l2 + log_sigma2)
        d = (dr - rho * inv_l2) / w if w > 0.0 else dlogk0
        return k, d, rho

    @_jit
    def gram_forward(X, Z, row0, symmetric, geometry, refine, kind, C, h, inv_l2, log_sigma2, dlogk0, K, dlogk, rho_out):
        """Fill rows X[row0:row0 + len(block)] of K, d log K / dq and rho ([N, M]).

        With ``symmetric`` (Z is X), only the entries j >= i are computed and mirrored: half the work.
        """
        M = Z.shape[0]
        for b in range(K.shape[0]):
            i = row0 + b
            for j in range(i if symmetric else 0, M):
                k, d, rho = _entry(X, Z, i, j, geometry, refine, kind, C, h, inv_l2, log_sigma2, dlogk0)
                K[b, j] = k
                dlogk[b, j] = d
                rho_out[b, j] = rho

    @_jit
    def mirror_upper(A):
        """Copy the upper triangle of the square A into its lower triangle, in place (by 32 x 32 tiles)."""
        n = A.shape[0]
        T = 32
        for i0 in range(0, n, T):
            for j0 in range(0, i0 + 1, T):
                for i in range(i0, min(i0 + T, n)):
                    for j in range(j0, min(j0 + T, i)):
                        A[i, j] = A[j, i]

    @_jit
    def gram_backward(G, K, dlogk, rho, kind, n_coeffs, h, gq, gC):
        """gq = G K dlogk on a block of rows; returns (sum G K, sum G K rho^2) over them and
        accumulates the spline coefficients' gradient gC [n, 6] (a weighted histogram)."""
        s_gk = 0.0
        s_gk_rho2 = 0.0
        for i in range(K.shape[0]):
            for j in range(K.shape[1]):
                gk = G[i, j] * K[i, j]
                gq[i, j] = gk * dlogk[i, j]
                r = rho[i, j]
                s_gk += gk
                s_gk_rho2 += gk * r * r
                if kind == SPLINE:
                    c0, s, _ = _interval(r, h, n_coeffs)
                    p = gk
                    for c in range(6):
                        gC[c0, c] += p
                        p *= s
        return s_gk, s_gk_rho2
