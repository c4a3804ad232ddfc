"""The four latent-variable models of the paper behind one class, :class:`GPHDM`."""

from gphdm.models.gphdm import MODEL_NAMES, GPHDM

__all__ = ["GPHDM", "MODEL_NAMES"]
