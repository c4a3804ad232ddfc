"""The Matérn kernel on the nodes of a graph (Borovitskiy et al. 2021, "Matérn Gaussian processes on graphs").

k = (2 nu / kappa^2 I + L)^(-nu) for the graph Laplacian L = D - A, computed in L's eigenbasis and scaled
so that the mean variance (the mean of the diagonal) is 1. It is the class kernel of the taxonomy-based
back-constraints (:mod:`gphdm.models.latents`), as in the GPHLVM authors' code (nu = 2.5, kappa = 1.5).
"""

from __future__ import annotations

import torch

from gphdm._validate import number
from gphdm.errors import GPHDMError

#: The class kernel's smoothness and lengthscale in the GPHLVM authors' taxonomy-based back-constraints.
GRAPH_MATERN_NU = 2.5
GRAPH_MATERN_LENGTHSCALE = 1.5


def graph_matern_kernel(laplacian, nu: float = GRAPH_MATERN_NU,
                        lengthscale: float = GRAPH_MATERN_LENGTHSCALE) -> torch.Tensor:
    """The [n, n] graph Matérn kernel of a symmetric graph Laplacian [n, n] (float64), mean variance 1."""
    L = torch.as_tensor(laplacian, dtype=torch.float64)
    if L.ndim != 2 or L.shape[0] != L.shape[1] or not torch.equal(L, L.T):
        raise GPHDMError(f"graph_matern_kernel: the Laplacian must be a symmetric square matrix, not of shape {tuple(L.shape)}")
    nu = number(nu, "graph Matérn nu", allow_zero=False)
    kappa = number(lengthscale, "graph Matérn lengthscale", allow_zero=False)
    lam, phi = torch.linalg.eigh(L)
    spectrum = (2.0 * nu / kappa ** 2 + lam.clamp_min(0.0)) ** (-nu)  # L is positive semidefinite
    K = (phi * spectrum) @ phi.T
    K = 0.5 * (K + K.T)
    return K / K.diagonal().mean()
