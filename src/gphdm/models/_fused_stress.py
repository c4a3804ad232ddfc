"""The stress term's sum and its gradient in one CPU pass over the anchored pairs, the fast path of
:func:`gphdm.models.stress.stress` (the loop, :func:`gphdm.kernels._fused.stress_rows`, lives beside the Gram
loops, whose pair distance it shares, so that numba's on-disk cache sees a change of either).

The torch path (``manifold.dist`` on all P x P pairs, then the upper triangle) makes some twenty passes over
P x P arrays each way; with a few thousand anchored points (the sparse GP's data sets: 1,140 at 19,860
samples) that was ~10 % of an evaluation, and its memory grows as P^2. This loop visits each pair i < j once:

    q = (1/2) <x_i - x_j, x_i - x_j>_G  (G: the Lorentz metric on H^D, the identity on R^D),
    d = 2 asinh(sqrt(q / 2)) on H^D (= arccosh(1 + q)), sqrt(2 q) on R^D,
    sum += (d_G - d)^2,   grad_i += -2 (d_G - d) (dd/dq) G (x_i - x_j),   grad_j -= the same,

with q as the Gram loops compute it (:func:`gphdm.kernels._fused._q_pair`: the inner product, and for
nearly coincident pairs the polar form without cancellation, as :meth:`gphdm.manifolds.Manifold.half_chordal_sq`).
The gradient in the ambient coordinates is taken along G (x_i - x_j), which differs from -G x_j (the
inner product's) by G x_i, normal to H^D at x_i, so the two agree on every tangent vector (the charts' and
back-constraint maps' Jacobians) while this one stays bounded as the points meet (dd/dq G (x_i - x_j) has
norm ~1); at q = 0 (coincident points, where d is not differentiable) the pair contributes no gradient,
as the torch path's safe square root gives. The torch path stays the reference.
"""

from __future__ import annotations

import numpy as np
import torch

from gphdm.kernels import _fused

AVAILABLE = _fused.AVAILABLE
LORENTZ, EUCLIDEAN = _fused.LORENTZ, _fused.EUCLIDEAN
REFINE = _fused.REFINE


def usable(X: torch.Tensor) -> bool:
    """Whether the loop computes the stress of X (CPU float64, numba present)."""
    return AVAILABLE and X.device.type == "cpu" and X.dtype == torch.float64


class FusedStress(torch.autograd.Function):
    """The mean of (d_G - d)^2 over the pairs i < j of the rows of X [P, A], P >= 2; the gradient is computed
    with the value (one pass) and scaled in the backward (not twice differentiable: an attempt says so)."""

    @staticmethod
    def forward(ctx, X, graph_dist, lorentz):
        Xn = X.detach().contiguous().numpy()
        XTn = np.ascontiguousarray(Xn.T)
        Dn = graph_dist.detach().contiguous().numpy()
        P, A = Xn.shape
        geometry = LORENTZ if lorentz else EUCLIDEAN

        def block(a, b):
            g = np.zeros((P, A))
            return _fused.stress_rows(Xn, XTn, Dn, a, b, geometry, REFINE, g), g

        parts = _fused.in_row_blocks(P, block, triangular=True)
        pairs = P * (P - 1) / 2
        total = sum(p[0] for p in parts)
        grad = sum(p[1] for p in parts)
        ctx.save_for_backward(torch.from_numpy(grad / pairs))
        return X.new_tensor(total / pairs)

    @staticmethod
    def backward(ctx, g):
        if torch.is_grad_enabled():  # create_graph: the saved gradient is a constant, so say so
            raise NotImplementedError("the stress term's one-pass loop has no second derivative; set "
                                      "gphdm.models.stress.FUSED = False for the torch path")
        (grad,) = ctx.saved_tensors
        return g * grad, None, None
