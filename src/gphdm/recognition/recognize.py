"""Which class a motion is heading for, from its first frames, and the rest of it.

Two rules (:func:`recognize`'s ``rule``), for a prefix of T frames, both starting from its embedding
(:func:`gphdm.recognition.embedding.embed`), whose last latent point is x_T; both put a uniform prior on the
classes that end a training motion.

``rule="flow"`` (the default): which class's training flow the embedded prefix has joined. Each class c has
the fitted latents of its training motions m (points x^m_1..x^m_{n_m}); its density at x_T is a kernel
density estimate with the wrapped Gaussian of Eq. (7) as the kernel,

    p(x_T | c) = (1 / |M_c|) sum_{m in M_c} (1 / n_m) sum_t N_H(x_T; x^m_t, s^2 I),

s the median distance between consecutive training latents (the flows' own resolution: a point between
two of its frames is as near the flow as the frames are to each other; a model whose motions have no
steps uses the class-layout spread tau^2 below instead; ``info["bandwidth"]`` is s^2 and
``info["bandwidth_from"]`` says which). So the class
posterior p(c | prefix) ∝ p(x_T | c). A prefix still in the region every motion starts from spreads its
probability over the classes; one that has turned towards a class's flow concentrates it there.

``rule="forecast"``: where the dynamics say it goes.

1. Forecast: from x_T, recursive mean prediction with the dynamics GP (Eq. (24), Sec. IV-A;
   :func:`gphdm.generation.mean_prediction.mean_prediction`) gives the point m_h after h more steps, and
   the step variances summed along the way give its spread S_h (diagonal, in local coordinates; each
   step's predictive variance, noise included, added as if the steps were independent and the local
   frames parallel). A rollout that comes to rest stays where it stopped, and its variance keeps growing
   by the last step's per step (``info["forecast"]`` says so). A model without dynamics has no forecast:
   m = x_T, S = 0.
2. Score each class c that ends a training motion by the wrapped-Gaussian density of its anchored end
   points a (the fitted latents of the last frames of its training motions) around the forecast at its
   horizon h_c = max(median length of its training motions - T, 0):

       p(c | prefix) ∝ (1 / |A_c|) sum_{a in A_c} N_H(a; m_{h_c}, diag(S_{h_c} + tau^2)),

   with tau^2 the spread of a class's end points: their pooled variance about their class means (per
   latent dimension) plus (s / 2)^2, s the median distance between neighbouring classes' mean end points
   (the resolution of the class layout: a forecast half-way to the nearest other class is as likely to
   mean either).

Measured (``benchmarks/recognition.py``, held-out built-in motions, two folds, 2-D GPHDMs at fit()'s
default cap, the embedding's default prior for a new motion; benchmarks/results/recognition-2026-12-20-noise.md):
top-1 accuracy from 10 / 25 / 50 / 75 / 100 % of a motion 0.05 / 0.03 / 0.76 / 0.95 / 0.87 by the flow rule,
0.05 / 0.05 / 0.68 / 0.79 / 0.71 by the forecast rule on the same embeddings (a DTW nearest neighbour in
joint space: 0.08 / 0.13 / 0.66 / 1.00 / 1.00); the same held with the embedding's earlier prior (the
fitted dynamics noise, weight 0.1: 0.63 against 0.50 from half a motion; benchmarks/results/recognition-2026-12-20.md)
and on the recorded-pose motions, which did not choose the rule. The forecast's rollout from an embedded
point, under a dynamics noise at its floor, follows one training flow to its end and can miss the class
whose flow the point is on.

:func:`complete` continues the prefix from x_T to the recognized class's point: mean prediction (the
dynamics' own continuation, stopping once it reaches the class's neighbourhood) or any generation method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from gphdm._validate import choice
from gphdm.distributions import WrappedNormal
from gphdm.errors import GPHDMError
from gphdm.generation import generate
from gphdm.generation.endpoints import frechet_mean
from gphdm.generation.mean_prediction import mean_prediction
from gphdm.models.dynamics import local_steps
from gphdm.recognition.embedding import Embedding, embed
from gphdm.taxonomy import depth_first_order

__all__ = ["Recognition", "recognize", "complete", "goal_classes", "flow_log_density", "classify", "RULES",
           "RECOGNITION_ITERATIONS"]

#: The cap on the prefix embedding's L-BFGS iterations when recognizing: the rule reads the embedding's last
#: point, which settles long before the whole trajectory meets the stopping rule (an embedding stopped by
#: the cap says so in ``info["embedding_converged"]``).
RECOGNITION_ITERATIONS = 100
#: The recognition rules (see the module), the default first.
RULES = ("flow", "forecast")


@dataclass
class Recognition:
    """Class probabilities of a motion (or its first frames).

    probabilities : dict class -> probability (sum 1), most probable first
    predicted : the most probable class
    embedding : the prefix's :class:`~gphdm.recognition.embedding.Embedding`
    horizons : dict class -> the steps forecast for it
    info : rule, frames, the rule's record (flow: bandwidth s^2 and where it came from; forecast: how the
        rollout ended, class_spread), the embedding's iterations and convergence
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


def flow_log_density(model, x: torch.Tensor) -> tuple[dict, float, str]:
    """({class: log p(x | c)}, s^2, how s was chosen) of the flow rule (see the module): the wrapped-Gaussian
    kernel density of each class's training latents at the point x [A]."""
    M, D = model.manifold, model.latent_dim
    step = _median_step(model)
    if step > 0:
        s2, how = step ** 2, "the median distance between consecutive training latents"
    else:
        s2, how = _class_spread(model, goal_classes(model)), "the class-layout spread (the motions have no steps)"
    by_class: dict[str, list[torch.Tensor]] = {}
    for c, X in zip(model.end_nodes, torch.split(model.latent, model.lengths)):
        d = M.dist(x[None], X)[0]
        logk = -0.5 * d * d / s2 - 0.5 * D * math.log(2 * math.pi * s2) + M.volume_log_ratio(d)
        by_class.setdefault(c, []).append(torch.logsumexp(logk, 0) - math.log(X.shape[0]))
    return ({c: float(torch.logsumexp(torch.stack(v), 0)) - math.log(len(v)) for c, v in by_class.items()},
            s2, how)


def _forecast_scores(model, classes: dict, x: torch.Tensor, horizons: dict) -> tuple[dict, dict]:
    """({class: log score}, info) of the forecast rule (see the module) from the embedded last point x."""
    points, spread, how = _forecast(model, x, max(horizons.values()))
    tau2 = _class_spread(model, classes)
    scores = {}
    for c, v in classes.items():
        h = horizons[c]
        cov = torch.diag(spread[h] + tau2)
        logp = WrappedNormal(model.manifold, points[h], cov).log_prob(v["anchors"])
        scores[c] = float(torch.logsumexp(logp, 0)) - math.log(v["anchors"].shape[0])
    return scores, {"forecast": how, "class_spread": tau2}


def recognize(model, motion, observed=None, iterations: int = RECOGNITION_ITERATIONS, dynamics_weight=None,
              rule: str = "flow", dynamics_noise=None) -> Recognition:
    """Class probabilities of a motion or its first frames (see the module for the rules): the prefix's
    embedding, classified by :func:`classify`.

    ``motion``, ``observed``, ``dynamics_weight`` and ``dynamics_noise`` as
    :func:`gphdm.recognition.embedding.embed`; classes
    are those that end a training motion. ``rule``: "flow" (default: the class whose training flow the
    embedded prefix has joined) or "forecast" (where the dynamics mean takes it).
    """
    model._require_fitted()
    rule = choice(rule, "rule", RULES)
    _goal_classes_or_error(model)
    emb = embed(model, motion, observed=observed, iterations=iterations, uncertainty=False,
                dynamics_weight=dynamics_weight, dynamics_noise=dynamics_noise)
    return classify(model, emb, rule)


def _goal_classes_or_error(model) -> dict[str, dict]:
    """:func:`goal_classes`, or an error when no training motion ends at a class."""
    classes = goal_classes(model)
    if not classes:
        raise GPHDMError("the model's training motions end at no class: nothing to recognize")
    return classes


def classify(model, embedding: Embedding, rule: str = "flow") -> Recognition:
    """The :class:`Recognition` of an embedded prefix (an :class:`~gphdm.recognition.embedding.Embedding`
    of ``model``) by ``rule`` ("flow" or "forecast", see the module)."""
    rule = choice(rule, "rule", RULES)
    classes = _goal_classes_or_error(model)
    T = len(embedding)
    horizons = {c: max(int(round(v["length"])) - T, 0) for c, v in classes.items()}
    info = {"rule": rule, "frames": T}
    if rule == "flow":
        density, s2, how = flow_log_density(model, embedding.latent[-1])
        scores = {c: density[c] for c in classes}
        info.update(bandwidth=s2, bandwidth_from=how)
    else:
        scores, more = _forecast_scores(model, classes, embedding.latent[-1], horizons)
        info.update(more)
    top = max(scores.values())
    weights = {c: math.exp(s - top) for c, s in scores.items()}
    total = sum(weights.values())
    probs = dict(sorted(((c, w / total) for c, w in weights.items()), key=lambda kv: -kv[1]))
    predicted = next(iter(probs))
    info.update(embedding_iterations=embedding.info["iterations"], embedding_converged=embedding.info["converged"],
                embedding_stop_reason=embedding.info["stop_reason"])
    return Recognition(probabilities=probs, predicted=predicted, embedding=embedding, horizons=horizons, info=info)


def complete(model, prefix, method: str = "mean", observed=None, steps: int | None = None, recognition=None,
             rule: str = "flow", **kwargs):
    """The rest of a motion from its first frames: a :class:`~gphdm.generation.motion.Motion` from the
    prefix's embedded last point to its recognized class (its first point is that last point).

    ``method``: "mean" (mean prediction, stopping once it reaches the class's neighbourhood; needs
    dynamics) or any :func:`gphdm.generation.generate` method with the class as its goal. ``steps``:
    the points of the rest (default: the class's horizon + 1, at least 2). ``motion.info`` adds
    ``recognized``, ``probability``, ``prefix_frames`` and ``probabilities``. ``recognition``: the prefix's
    :class:`Recognition` when the caller has it (not recomputed); else the prefix is recognized by ``rule``.
    """
    rec = recognition if recognition is not None else recognize(model, prefix, observed=observed, rule=rule)
    c = rec.predicted
    n = int(steps) if steps is not None else max(rec.horizons[c], 1) + 1
    motion = generate(model, method, rec.embedding.latent[-1], goal=c, steps=n, **kwargs)
    motion.start = "prefix"
    motion.info.update(recognized=c, probability=rec.probabilities[c], prefix_frames=len(rec.embedding),
                       probabilities=dict(rec.probabilities))
    return motion
