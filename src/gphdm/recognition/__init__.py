"""New motions in a trained model: embed a recording, recognize its class from its first frames, complete it.

- :func:`embed`: the latent trajectory of a new motion (the MAP of p(X* | Y*, model), with a Laplace
  uncertainty), for all joints or a subset (:mod:`gphdm.recognition.embedding`);
- :func:`recognize`: class probabilities of the embedded motion: by default the class whose training
  flow it has joined, or where the dynamics prior takes it (:mod:`gphdm.recognition.recognize`);
  :func:`classify` does the same for an embedding the caller has;
- :func:`complete`: the rest of a motion prefix, to its recognized class.

The paper does neither; GPy's ``infer_newX`` is the static analogue of :func:`embed`.
"""

from gphdm.recognition.embedding import Embedding, embed
from gphdm.recognition.recognize import Recognition, classify, complete, recognize

__all__ = ["Embedding", "embed", "Recognition", "recognize", "classify", "complete"]
