"""The public model class: the four models of :mod:`gphdm.models` with training, generation and files.

This is the package's top layer: :class:`gphdm.models.gphdm.GPHDM` holds the model (configuration,
parameters, objective, posterior) and imports neither training nor generation; this subclass adds
``fit`` (:mod:`gphdm.training`), ``generate`` and ``class_point`` (:mod:`gphdm.generation`), ``embed``,
``recognize`` and ``complete`` (:mod:`gphdm.recognition`), and
:func:`load` builds it from a file (:mod:`gphdm.models.serialization`). ``gphdm.GPHDM`` is this class.
"""

from __future__ import annotations

import torch

from gphdm.generation import generate as _generate
from gphdm.generation.endpoints import class_point as _class_point
from gphdm.models import gphdm as _core
from gphdm.models import serialization
from gphdm import recognition
from gphdm.training import fit as _fit


class GPHDM(_core.GPHDM):
    __doc__ = _core.GPHDM.__doc__

    def fit(self, dataset=None, max_iterations: int | None = None, seed: int = 0, **kwargs) -> "GPHDM":
        """MAP training to convergence (L-BFGS); ``model.fit_info`` says how it ended.

        See :func:`gphdm.training.fit` for the stopping rule and every option.
        """
        return _fit(self, dataset, max_iterations=max_iterations, seed=seed, **kwargs)

    def class_point(self, node: str) -> torch.Tensor:
        """The mean latent point (Frechet mean) of the anchored points of a taxonomy class."""
        return _class_point(self, node)

    def generate(self, method: str, start, goal=None, steps: int = 50, timing: str = "data", **kwargs):
        """A new motion: method in {"mean", "conditional", "pullback", "geodesic"} (paper Sec. IV), timed by
        ``timing`` ("data", "uniform" or "raw": :mod:`gphdm.generation.timing`)."""
        return _generate(self, method, start, goal=goal, steps=steps, timing=timing, **kwargs)

    def embed(self, motion, observed=None, **kwargs):
        """The latent trajectory of a new motion [T, Dy], with its uncertainty (:func:`gphdm.recognition.embed`)."""
        return recognition.embed(self, motion, observed=observed, **kwargs)

    def recognize(self, motion, observed=None, **kwargs):
        """Class probabilities of a motion or its first frames (:func:`gphdm.recognition.recognize`)."""
        return recognition.recognize(self, motion, observed=observed, **kwargs)

    def complete(self, prefix, method: str = "mean", observed=None, steps: int | None = None, **kwargs):
        """The rest of a motion from its first frames, to its recognized class (:func:`gphdm.recognition.complete`)."""
        return recognition.complete(self, prefix, method=method, observed=observed, steps=steps, **kwargs)


def load(path) -> GPHDM:
    """Load a model written by :meth:`GPHDM.save` (or a training checkpoint)."""
    return serialization.load(path, GPHDM)
