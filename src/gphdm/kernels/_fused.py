"""One-pass CPU Gram matrices of the stationary kernels (numba), the fast path of :class:`_Gram`; and the
stress term's pass over the anchored pairs (:func:`stress_rows`, for :mod:`gphdm.models._fused_stress`), which
shares their pair distance :func:`_q_pair`.

The plain torch path (``gphdm.kernels.stationary.log_kappa`` on a precomputed q) makes some forty
passes over every N x M array in the forward and backward of one Gram matrix; each pass at
N = M = 1,346 moves 14 MB, so the elementwise work cost several times the Cholesky factorizations
it feeds. These loops compute the same quantities with one pass each way over the N x M arrays:

- forward: q = (1/2)|x - z|_G^2 (with the same refinement of nearly coincident points as
  :meth:`gphdm.manifolds.Manifold.half_chordal_sq`), rho and dq/drho, the residual r(rho) (zero, the
  closed form of H^3, or the quintic Hermite spline), K = sigma^2 exp(r - rho^2 / 2 l^2) and
  d log K / dq, row by row in short passes over a row buffer that LLVM vectorizes (exp and log are
  written out as polynomials, :func:`vexp` and :func:`vlog`: libm's are scalar calls, which made the
  forward 3x slower);
- backward: dL/dq = g K d log K / dq, and the sums that the outputscale, the lengthscale and the
  spline coefficients need (the coefficients' gradient is a weighted histogram over the intervals).

The torch path stays the reference: the tests compare both on random, far and coincident points.
"""

from __future__ import annotations

import math

import numpy as np


try:  # numba is a dependency; without it (or off the CPU) the torch path is used
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

AVAILABLE = numba is not None

#: The relative threshold below which q of a pair is recomputed without cancellation (as
#: :meth:`gphdm.manifolds.Manifold.half_chordal_sq`'s ``refine``).
REFINE = 1e-7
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

# constants of vexp / vlog
_LN2_HI = 6.93147180369123816490e-01  # ln 2 = _LN2_HI + _LN2_LO; _LN2_HI has 32 significant bits, so k _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_SHIFT = 6755399441055744.0  # 1.5 * 2^52: x + _SHIFT holds round(x) in its low mantissa bits
_SQRT2 = 1.4142135623730951
_MANTISSA = (1 << 52) - 1
_ONE_BITS = 1023 << 52  # the bits of 1.0
_TINY = 2.2250738585072014e-308  # the smallest normal float64
_TWO54 = 18014398509481984.0
#: Taylor coefficients of exp, highest first (1/13!, ..., 1/2, 1, 1), and of atanh(s) / s in z = s^2
#: (1/21, 1/19, ..., 1/3, 1): the polynomials of vexp and vlog.
_EXP_TAYLOR = np.array([1.0 / math.factorial(i) for i in range(13, -1, -1)])
_ATANH_SERIES = np.array([1.0 / (2 * i + 1) for i in range(10, -1, -1)])

if AVAILABLE:
    _jit = numba.njit(cache=True, nogil=True, fastmath=FASTMATH)
    _inline = numba.njit(cache=True, nogil=True, inline="always", fastmath=FASTMATH)

    @_inline
    def _q_pair(X, ZT, i, j, geometry, refine):
        """q = (1/2)|x_i - z_j|_G^2 of row i of X and column j of ZT, nearly coincident pairs refined."""
        A = X.shape[1]
        if geometry == LORENTZ:
            inner = -X[i, 0] * ZT[0, j]
            for a in range(1, A):
                inner += X[i, a] * ZT[a, j]
            q = -inner - 1.0
            if q < refine * (X[i, 0] * X[i, 0]) * (ZT[0, j] * ZT[0, j]):
                # the polar form: 2 sinh^2((a - b)/2) + |x_s||z_s||theta - phi|^2 / 2, no cancellation
                nx = 0.0
                nz = 0.0
                for a in range(1, A):
                    nx += X[i, a] * X[i, a]
                    nz += ZT[a, j] * ZT[a, j]
                nx = math.sqrt(nx)
                nz = math.sqrt(nz)
                sx = nx if nx > 0.0 else 1.0
                sz = nz if nz > 0.0 else 1.0
                gap = 0.0
                for a in range(1, A):
                    t = X[i, a] / sx - ZT[a, j] / sz
                    gap += t * t
                h = math.sinh(0.5 * (math.asinh(nx) - math.asinh(nz)))
                q = 2.0 * h * h + 0.5 * nx * nz * gap
        else:
            xx = 0.0
            zz = 0.0
            xz = 0.0
            for a in range(A):
                xx += X[i, a] * X[i, a]
                zz += ZT[a, j] * ZT[a, j]
                xz += X[i, a] * ZT[a, j]
            q = 0.5 * xx + 0.5 * zz - xz
            if q < refine * (1.0 + xx) * (1.0 + zz):
                q = 0.0
                for a in range(A):
                    t = ZT[a, j] - X[i, a]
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
    def _horner(c, x):
        """sum_i c[i] x^(len(c) - 1 - i) (a constant-length loop: LLVM unrolls it)."""
        p = c[0]
        for i in range(1, c.shape[0]):
            p = p * x + c[i]
        return p

    @_jit
    def vexp(t, out, fb, ib, n):
        """out[:n] = exp(t[:n]) in passes that LLVM vectorizes (libm's exp is a scalar call).

        exp(x) = 2^k exp(r), x = k ln 2 + r with |r| <= ln(2)/2 (Cody-Waite: ln 2 in two parts),
        exp(r) by its Taylor polynomial to r^13 (truncation < 2e-17 relative), 2^k built in the
        exponent bits: ``fb`` and ``ib`` are one scratch buffer seen as float64 and as int64.
        Below -708 the result is 0 (exp(-708) = 3.3e-308), above 709 inf; NaN stays NaN.
        """
        for j in range(n):
            x = min(max(t[j], -708.0), 709.0)
            kd = x * _INV_LN2 + _SHIFT  # k, rounded, in the low mantissa bits
            k = kd - _SHIFT
            r = (x - k * _LN2_HI) - k * _LN2_LO
            p = _horner(_EXP_TAYLOR, r)
            out[j] = p
            fb[j] = kd
        for j in range(n):
            ib[j] = (ib[j] << 52) + _ONE_BITS
        for j in range(n):
            x = t[j]
            v = out[j] * fb[j]
            v = 0.0 if x < -708.0 else v
            v = math.inf if x > 709.0 else v
            out[j] = x if x != x else v

    @_jit
    def vlog(x, out, fb, ib, n):
        """out[:n] = log(x[:n]) for x >= 0, vectorized like :func:`vexp`: x = 2^e m with
        m in [sqrt(1/2), sqrt(2)), log m = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.172, by its
        series to s^21 (truncation < 1e-18 relative). log 0 = -inf, log of a negative NaN; inf and NaN
        pass through."""
        for j in range(n):
            v = x[j]
            tiny = v < _TINY  # subnormal: scale into the normal range first
            fb[j] = v * _TWO54 if tiny else v
            out[j] = -54.0 if tiny else 0.0
        for j in range(n):
            bits = ib[j]
            out[j] += float((bits >> 52) - 1023)
            ib[j] = (bits & _MANTISSA) | _ONE_BITS
        for j in range(n):
            m = fb[j]
            e = out[j]
            big = m > _SQRT2
            m = 0.5 * m if big else m
            e = e + 1.0 if big else e
            s = (m - 1.0) / (m + 1.0)
            z = s * s
            p = _horner(_ATANH_SERIES, z)
            v = (e * _LN2_HI + 2.0 * s * p) + e * _LN2_LO
            xv = x[j]
            v = -math.inf if xv == 0.0 else v
            v = math.nan if xv < 0.0 else v
            out[j] = xv if (xv != xv or xv == math.inf) else v

    @_jit
    def gram_forward(X, ZT, row0, symmetric, geometry, refine, kind, C, h, inv_l2, log_sigma2, dlogk0, K, dlogk, rho_out):
        """Fill rows X[row0:row0 + len(block)] of K, d log K / dq and rho ([N, M]); ZT is Z transposed.

        Row by row, in passes over a row buffer that LLVM vectorizes: q, then rho and w = dq/drho
        (log1p(y) = log(u) y / (u - 1) with u = fl(1 + y), accurate to a few ulp for small y), then
        the residual r(rho) and its slope (zero, the closed form of H^3, or the spline), the exponent
        and d log K / dq, then K = exp. Nearly coincident pairs get the refined q of :func:`_q_pair`.
        With ``symmetric`` (Z is X), only the entries j >= i are computed (mirrored by the caller).
        """
        M = ZT.shape[1]
        A = X.shape[1]
        nC = C.shape[0]
        q = np.empty(M)
        w = np.empty(M)
        rho = np.empty(M)
        t = np.empty(M)
        d = np.empty(M)
        k = np.empty(M)
        lim = np.empty(M)
        fb = np.empty(M)
        ib = fb.view(np.int64)
        for b in range(K.shape[0]):
            i = row0 + b
            j0 = i if symmetric else 0
            n = M - j0
            # q, and below lim[jj] the pair is nearly coincident (the test of _q_pair)
            near = 0
            if geometry == LORENTZ:
                xi0 = X[i, 0]
                thr = refine * xi0 * xi0
                for jj in range(n):
                    z0 = ZT[0, j0 + jj]
                    inner = -xi0 * z0
                    for a in range(1, A):
                        inner += X[i, a] * ZT[a, j0 + jj]
                    v = -inner - 1.0
                    q[jj] = v
                    lim[jj] = thr * z0 * z0
                    near += 1 if v < lim[jj] else 0
            else:
                xx = 0.0
                for a in range(A):
                    xx += X[i, a] * X[i, a]
                for jj in range(n):
                    zz = 0.0
                    xz = 0.0
                    for a in range(A):
                        zz += ZT[a, j0 + jj] * ZT[a, j0 + jj]
                        xz += X[i, a] * ZT[a, j0 + jj]
                    v = 0.5 * xx + 0.5 * zz - xz
                    q[jj] = v
                    lim[jj] = refine * (1.0 + xx) * (1.0 + zz)
                    near += 1 if v < lim[jj] else 0
            if near > 0:  # nearly coincident pairs (few): the refined q of _q_pair
                for jj in range(n):
                    if q[jj] < lim[jj]:
                        q[jj] = _q_pair(X, ZT, i, j0 + jj, geometry, refine)
            for jj in range(n):
                v = q[jj]
                q[jj] = v if v > 0.0 else 0.0
            if geometry == LORENTZ:
                for jj in range(n):
                    v = q[jj]
                    ww = math.sqrt(v * (v + 2.0))
                    w[jj] = ww
                    t[jj] = 1.0 + (v + ww)
                vlog(t, rho, fb, ib, n)
                for jj in range(n):  # rho = log1p(q + w)
                    y = q[jj] + w[jj]
                    u = t[jj]
                    rho[jj] = y if u == 1.0 else rho[jj] * (y / (u - 1.0))
            else:
                for jj in range(n):
                    v = math.sqrt(2.0 * q[jj])
                    rho[jj] = v
                    w[jj] = v
            if kind == H3:  # r = log(rho / sinh rho)
                for jj in range(n):
                    t[jj] = (rho[jj] + 1e-300) / (w[jj] + 1e-300)
                vlog(t, k, fb, ib, n)
            for jj in range(n):
                r_ = rho[jj]
                ww = w[jj]
                if kind == ZERO:
                    res = 0.0
                    dr = 0.0
                elif kind == H3:
                    res = k[jj]
                    dr = (-r_ / 3.0 + r_ * r_ * r_ / 45.0) if r_ < 1e-3 else 1.0 / r_ - math.sqrt(1.0 + ww * ww) / ww
                else:
                    c0, s, frac = _interval(r_, h, nC)
                    res = C[c0, 5]
                    dr = 5.0 * C[c0, 5]
                    res = res * s + C[c0, 4]  # Horner, unrolled (a loop here stops the vectorization)
                    dr = dr * s + 4.0 * C[c0, 4]
                    res = res * s + C[c0, 3]
                    dr = dr * s + 3.0 * C[c0, 3]
                    res = res * s + C[c0, 2]
                    dr = dr * s + 2.0 * C[c0, 2]
                    res = res * s + C[c0, 1]
                    dr = dr * s + C[c0, 1]
                    res = res * s + C[c0, 0]
                    dr = (dr if frac <= 1.0 else 0.0) / h
                t[jj] = res - 0.5 * r_ * r_ * inv_l2 + log_sigma2
                d[jj] = (dr - r_ * inv_l2) / ww if ww > 0.0 else dlogk0
            vexp(t, k, fb, ib, n)
            for jj in range(n):
                K[b, j0 + jj] = k[jj]
                dlogk[b, j0 + jj] = d[jj]
                rho_out[b, j0 + jj] = rho[jj]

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

    @_jit
    def stress_rows(X, XT, D, row0, row1, geometry, refine, grad):
        """sum over i in [row0, row1), j > i of (D_ij - d_ij)^2; adds the gradient into grad [P, A]. XT: X
        transposed (contiguous)."""
        P, A = X.shape
        total = 0.0
        for i in range(row0, row1):
            for j in range(i + 1, P):
                q = _q_pair(X, XT, i, j, geometry, refine)
                if geometry == LORENTZ:
                    d = 2.0 * math.asinh(math.sqrt(0.5 * q))
                    dd = 1.0 / math.sqrt(q * (q + 2.0)) if q > 0.0 else 0.0
                else:
                    d = math.sqrt(2.0 * q)
                    dd = 1.0 / d if d > 0.0 else 0.0
                r = D[i, j] - d
                total += r * r
                c = -2.0 * r * dd
                if c != 0.0:
                    for a in range(A):
                        g = c * (X[i, a] - X[j, a])
                        if geometry == LORENTZ and a == 0:
                            g = -g
                        grad[i, a] += g
                        grad[j, a] -= g
        return total
