"""New motions in a trained model: embed a recording, recognize its class from its first frames, complete it.

- :func:`embed`: the latent trajectory of a new motion (the MAP of p(X* | Y*, model), with a Laplace
  uncertainty), for all joints or a subset (:mod:`gphdm.recognition.embedding`);
- :func:`recognize`: class probabilities from where the embedded motion is going under the dynamics
  prior, against each class's anchored end points (:mod:`gphdm.recognition.recognize`);
- :func:`complete`: the rest of a motion prefix, to its recognized class.

The paper does neither; GPy's ``infer_newX`` is the static analogue of :func:`embed`.
"""

from gphdm.recognition.embedding import Embedding, embed
from gphdm.recognition.recognize import Recognition, complete, recognize

__all__ = ["Embedding", "embed", "Recognition", "recognize", "complete"]
