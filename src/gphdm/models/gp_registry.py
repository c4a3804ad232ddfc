"""The model's ``gp`` argument: the GP implementations by name (:mod:`gphdm.models.posterior`, :mod:`gphdm.models.sparse`)."""

from __future__ import annotations

from gphdm.errors import GPHDMError
from gphdm.models.posterior import ExactGP, GaussianProcess
from gphdm.models.sparse import SparseGP

#: The GP implementations by name.
GP_NAMES = ("exact", "sparse")


def make_gaussian_process(name: str, inducing: int | None = None) -> GaussianProcess:
    """The GP called ``name`` ("exact" or "sparse"; ``inducing``: a sparse GP's number of inducing points)."""
    key = str(name).strip().lower()
    if key == "exact":
        if inducing is not None:
            raise GPHDMError(f"GPHDM(inducing={inducing}) needs gp='sparse' (the exact GP has no inducing points)")
        return ExactGP()
    if key == "sparse":
        return SparseGP(inducing)
    raise GPHDMError(f"GPHDM(gp=...): unknown gp {name!r}; expected one of {list(GP_NAMES)}")
