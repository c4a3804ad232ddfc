"""Which class a motion is heading for, from its first frames, and the rest of it.

The rule (:func:`recognize`), for a prefix of T frames:

1. Embed it (:func:`gphdm.recognition.embedding.embed`): its last latent point x_T.
2. Forecast where it goes: from x_T, recursive mean prediction with the dynamics GP (Eq. (24), Sec. IV-A;
   :func:`gphdm.generation.mean_prediction.mean_prediction`) gives the point m_h after h more steps, and
   the step variances summed along the way give its spread S_h (diagonal, in local coordinates; each
   step's predictive variance, noise included, added as if the steps were independent and the local
   frames parallel). A rollout that comes to rest stays where it stopped, and its variance keeps growing
   by the last step's per step (``info["forecast"]`` says so). A model without dynamics has no forecast:
   m = x_T, S = 0.
3. Score each class c that ends a training motion by the wrapped-Gaussian density of its anchored end
   points a (the fitted latents of the last frames of its training motions) around the forecast at its
   horizon h_c = max(median length of its training motions - T, 0):

       p(c | prefix) ∝ (1 / |A_c|) sum_{a in A_c} N_H(a; m_{h_c}, diag(S_{h_c} + tau^2)),

   with a uniform prior over the classes and tau^2 the spread of a class's end points: their pooled
   variance about their class means (per latent dimension) plus (s / 2)^2, s the median distance between
   neighbouring classes' mean end points (the resolution of the class layout: a forecast half-way to the
   nearest other class is as likely to mean either).

:func:`complete` continues the prefix from x_T to the recognized class's point: mean prediction (the
dynamics' own continuation, stopping once it reaches the class's neighbourhood) or any generation method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from gphdm.distributions import WrappedNormal
from gphdm.errors import GPHDMError
from gphdm.generation import generate
from gphdm.generation.endpoints import frechet_mean
from gphdm.generation.mean_prediction import mean_prediction
from gphdm.models.dynamics import local_steps
from gphdm.recognition.embedding import Embedding, embed
from gphdm.taxonomy import depth_first_order

__all__ = ["Recognition", "recognize", "complete", "goal_classes", "RECOGNITION_ITERATIONS"]

#: The cap on the prefix embedding's L-BFGS iterations when recognizing: the rule reads the embedding's last
#: point, which settles long before the whole trajectory meets the stopping rule (an embedding stopped by
#: the cap says so in ``info["embedding_converged"]``).
RECOGNITION_ITERATIONS = 100


@dataclass
class Recognition:
    """Class probabilities of a motion (or its first frames).

    probabilities : dict class -> probability (sum 1), most probable first
    predicted : the most probable class
    embedding : the prefix's :class:`~gphdm.recognition.embedding.Embedding`
    horizons : dict class -> the steps forecast for it
    info : frames, forecast (how the rollout ended), the embedding's iterations and convergence
    """

    probabilities: dict
    predicted: str
    embedding: Embedding
    horizons: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def top(self, k: int = 3) -> list[tuple[str, float]]:
        """The k most probable classes with their probabilities."""
        return list(self.probabilities.items())[: int(k)]

    def __repr__(self) -> str:
        return f"<Recognition: {self.predicted} ({self.probabilities[self.predicted]:.2f}) from {len(self.embedding)} frames>"


def goal_classes(model) -> dict[str, dict]:
    """{class: {"anchors": [K, A] fitted end latents, "length": median length}} of the classes that end a
    training motion, in taxonomy (depth-first) order."""
    X = model.latent
    ends = torch.as_tensor(model.lengths, device=X.device).cumsum(0) - 1
    by_class: dict[str, list[int]] = {}
    for i, c in enumerate(model.end_nodes):
        by_class.setdefault(c, []).append(i)
    out = {}
    for c in depth_first_order(model.dataset.taxonomy):
        if c in by_class:
            idx = by_class[c]
            lengths = sorted(model.lengths[i] for i in idx)
            out[c] = {"anchors": X[ends[idx]], "length": float(torch.tensor(lengths, dtype=torch.float64).median())}
    return out


def _median_step(model) -> float:
    X = model.latent
    if model.dynamics:
        return float(model.dynamics_posterior().targets.norm(dim=-1).median())
    src, dst = model.step_src, model.step_dst
    return float(local_steps(model.manifold, X[src], X[dst]).norm(dim=-1).median()) if src.numel() else 0.0


def _class_spread(model, classes: dict) -> float:
    """tau^2: the pooled per-dimension variance of the classes' end points about their means, plus (s / 2)^2
    with s the median distance from a class's mean end point to its nearest other class's."""
    M, D = model.manifold, model.latent_dim
    ss, dof, means = 0.0, 0, []
    for c in classes.values():
        A = c["anchors"]
        mu = frechet_mean(M, A)
        means.append(mu)
        if A.shape[0] > 1:
            ss += float((M.dist(mu[None], A) ** 2).sum())
            dof += A.shape[0] - 1
    pooled = ss / (D * dof) if dof else 0.0
    if len(means) < 2:
        return pooled + _median_step(model) ** 2
    d = M.dist(torch.stack(means), torch.stack(means))
    d.fill_diagonal_(float("inf"))
    s = float(d.min(1).values.median())
    return pooled + (0.5 * s) ** 2


def _forecast(model, x: torch.Tensor, horizon: int):
    """([horizon + 1] points, [horizon + 1, D] variances, how): the mean rollout from x and its summed step
    variances, h = 0..horizon."""
    D = model.latent_dim
    if not model.dynamics or horizon == 0:
        zeros = torch.zeros(horizon + 1, D, dtype=x.dtype, device=x.device)
        return [x] * (horizon + 1), zeros, "no dynamics: the last frame" if not model.dynamics else "no steps to forecast"
    path, info = mean_prediction(model, x, steps=horizon + 1, return_info=True)
    _, var = model.dynamics_step(path)
    points = list(path)
    spread = [torch.zeros(D, dtype=x.dtype, device=x.device)]
    for h in range(1, horizon + 1):
        spread.append(spread[-1] + var[min(h - 1, len(path) - 1)])
    points += [path[-1]] * (horizon + 1 - len(path))
    return points, torch.stack(spread), info["stop_reason"]


def recognize(model, motion, observed=None, iterations: int = RECOGNITION_ITERATIONS, dynamics_weight=None) -> Recognition:
    """Class probabilities of a motion or its first frames (see the module for the rule).

    ``motion``, ``observed`` and ``dynamics_weight`` as :func:`gphdm.recognition.embedding.embed`; classes
    are those that end a training motion.
    """
    model._require_fitted()
    classes = goal_classes(model)
    if not classes:
        raise GPHDMError("the model's training motions end at no class: nothing to recognize")
    emb = embed(model, motion, observed=observed, iterations=iterations, uncertainty=False,
                dynamics_weight=dynamics_weight)
    T = len(emb)
    horizons = {c: max(int(round(v["length"])) - T, 0) for c, v in classes.items()}
    points, spread, how = _forecast(model, emb.latent[-1], max(horizons.values()))
    tau2 = _class_spread(model, classes)
    scores = {}
    for c, v in classes.items():
        h = horizons[c]
        cov = torch.diag(spread[h] + tau2)
        logp = WrappedNormal(model.manifold, points[h], cov).log_prob(v["anchors"])
        scores[c] = float(torch.logsumexp(logp, 0)) - math.log(v["anchors"].shape[0])
    top = max(scores.values())
    weights = {c: math.exp(s - top) for c, s in scores.items()}
    total = sum(weights.values())
    probs = dict(sorted(((c, w / total) for c, w in weights.items()), key=lambda kv: -kv[1]))
    predicted = next(iter(probs))
    info = {"frames": T, "forecast": how, "class_spread": tau2, "embedding_iterations": emb.info["iterations"],
            "embedding_converged": emb.info["converged"], "embedding_stop_reason": emb.info["stop_reason"]}
    return Recognition(probabilities=probs, predicted=predicted, embedding=emb, horizons=horizons, info=info)


def complete(model, prefix, method: str = "mean", observed=None, steps: int | None = None, recognition=None,
             **kwargs):
    """The rest of a motion from its first frames: a :class:`~gphdm.generation.motion.Motion` from the
    prefix's embedded last point to its recognized class (its first point is that last point).

    ``method``: "mean" (mean prediction, stopping once it reaches the class's neighbourhood; needs
    dynamics) or any :func:`gphdm.generation.generate` method with the class as its goal. ``steps``:
    the points of the rest (default: the class's horizon + 1, at least 2). ``motion.info`` adds
    ``recognized``, ``probability``, ``prefix_frames`` and ``probabilities``. ``recognition``: the prefix's
    :class:`Recognition` when the caller has it (not recomputed).
    """
    rec = recognition if recognition is not None else recognize(model, prefix, observed=observed)
    c = rec.predicted
    n = int(steps) if steps is not None else max(rec.horizons[c], 1) + 1
    motion = generate(model, method, rec.embedding.latent[-1], goal=c, steps=n, **kwargs)
    motion.start = "prefix"
    motion.info.update(recognized=c, probability=rec.probabilities[c], prefix_frames=len(rec.embedding),
                       probabilities=dict(rec.probabilities))
    return motion
